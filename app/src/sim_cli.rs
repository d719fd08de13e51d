//! `gsnav sim ...` and `gsnav bench sim` (filled in by the simulator work).

use anyhow::Result;

/// Simulator subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum SimCommand {}

pub fn run(cmd: &SimCommand) -> Result<()> {
    match *cmd {}
}

/// `gsnav bench sim`.
pub fn bench(_json: bool) -> Result<()> {
    anyhow::bail!("gsnav bench sim is not implemented yet")
}
