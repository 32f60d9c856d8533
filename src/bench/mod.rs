//! placeholder
#[derive(clap::Args)]
pub struct BenchArgs {}
pub fn main(_: &BenchArgs) -> Result<(), String> { Ok(()) }
