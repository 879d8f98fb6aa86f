//! (being written)

use crate::CliResult;

#[derive(clap::Args)]
pub struct Args {}

pub fn run(_a: Args) -> CliResult {
    Err("not written yet".into())
}
