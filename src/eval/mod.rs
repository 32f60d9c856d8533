//! placeholder
#[derive(clap::Args)]
pub struct EvalArgs {}
pub fn main(_: &EvalArgs) -> Result<(), String> { Ok(()) }
