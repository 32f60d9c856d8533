//! Writes a cloud of the training generator (DESIGN §3) as a binary PLY scan, without its
//! boundary or parameters: a test scan of any size for `pargcn parameterize SCAN`.
//!
//! `cargo run --release --example scan_ply -- INTERIOR DEGREE SEED OUT.ply`

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 4 {
        eprintln!("usage: scan_ply INTERIOR DEGREE SEED OUT.ply");
        std::process::exit(2);
    }
    let spec = pargcn::synth::CloudSpec {
        interior: args[0].parse().expect("INTERIOR is a count"),
        degree: args[1].parse().expect("DEGREE is an integer"),
        noise: 0.0,
    };
    let seed = args[2].parse().expect("SEED is an integer");
    let cloud = pargcn::synth::bezier_cloud(&spec, seed);
    std::fs::write(&args[3], pargcn::formats::ply::write_binary(&cloud.points))
        .expect("writing the PLY");
    println!("{} points written to {}", cloud.points.len(), args[3]);
}
