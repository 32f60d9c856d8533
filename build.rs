//! Compiles `proto/pargcn/v1/pargcn.proto` into Rust with protox (pure Rust: no `protoc` on the
//! machines) and prost-build; `src/service/proto.rs` includes the result.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Only the HTTP service speaks protobuf: the library alone needs no generated code.
    if std::env::var_os("CARGO_FEATURE_SERVER").is_none() {
        return Ok(());
    }
    compile_proto()
}

#[cfg(feature = "server")]
fn compile_proto() -> Result<(), Box<dyn std::error::Error>> {
    let proto = "proto/pargcn/v1/pargcn.proto";
    println!("cargo:rerun-if-changed={proto}");
    let descriptors = protox::compile([proto], ["proto"])?;
    prost_build::Config::new().compile_fds(descriptors)?;
    Ok(())
}

#[cfg(not(feature = "server"))]
fn compile_proto() -> Result<(), Box<dyn std::error::Error>> {
    Ok(())
}
