//! libFuzzer target: a point file through the LAS reader (`pargcn::fuzz::reader_target`),
//! every allocation held to twice the input plus a constant (`bounded_alloc`). Run:
//! `RUSTC_BOOTSTRAP=1 cargo fuzz run las -s none corpus/las`.
//!
//! With `PARGCN_LAZ_CHILD` naming a pargcn binary (`fuzz/readers.sh` builds one), LAZ is
//! decompressed in its `laz-child`, as the server does (`formats::laz_child`): what is fuzzed
//! is then the reader as the server runs it, whose header checks run here and whose crashes
//! of `laz` are answers. Without it, `laz` runs in this process, and its stack overflow on a
//! corrupt GPS-time stream is found within minutes.
#![no_main]

#[path = "bounded_alloc.rs"]
mod bounded_alloc;

use libfuzzer_sys::fuzz_target;
use pargcn::formats::PointFormat;
use pargcn::formats::laz_child::{Isolation, isolate};

#[global_allocator]
static ALLOCATOR: bounded_alloc::Bounded = bounded_alloc::Bounded;

fuzz_target!(|data: &[u8]| {
    static CHILD: std::sync::Once = std::sync::Once::new();
    CHILD.call_once(|| {
        if let Some(exe) = std::env::var_os("PARGCN_LAZ_CHILD") {
            isolate(Isolation {
                command: vec![exe, "laz-child".into()],
                timeout: std::time::Duration::from_secs(10),
            });
        }
    });
    bounded_alloc::bounded(data.len(), || {
        pargcn::fuzz::reader_target(data, PointFormat::Las);
    });
});
