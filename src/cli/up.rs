//! Placeholder: replaced by the command's owner.
use std::{path::PathBuf, process::ExitCode};

#[derive(clap::Args)]
pub struct Args {
    /// Mission file (TOML); the embedded default mission when absent.
    pub mission: Option<PathBuf>,
    /// Print JSON instead of human output.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    pub fn default_embedded() -> Args {
        Args {
            mission: None,
            json: false,
        }
    }
}

pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    Err(super::user_error("not implemented yet"))
}
