//! `rover export RUN_DIR --mcap FILE`: the run as an MCAP recording.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use crate::observe::run_dir::RunDir;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Run directory written by `rover up`.
    pub run_dir: PathBuf,
    /// The MCAP file to write.
    #[arg(long, value_name = "FILE")]
    pub mcap: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let run = RunDir::open(&args.run_dir)?;
    let logs = crate::observe::logs::read_all(&run.dir);
    let file = std::fs::File::create(&args.mcap).map_err(|e| {
        crate::cli::user_error(format!("cannot create {}: {e}", args.mcap.display()))
    })?;
    let counts = crate::observe::mcap_export::export(&run, &logs, std::io::BufWriter::new(file))
        .with_context(|| format!("writing {}", args.mcap.display()))?;
    let total: u64 = counts.values().sum();
    eprintln!(
        "wrote {} ({total} messages: {}){}",
        args.mcap.display(),
        counts
            .iter()
            .map(|(c, n)| format!("{c} {n}"))
            .collect::<Vec<_>>()
            .join(", "),
        if run.live {
            "; the run is live: this is what is there so far"
        } else {
            ""
        }
    );
    Ok(ExitCode::SUCCESS)
}
