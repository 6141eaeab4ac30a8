//! `rover report RUN_DIR [-o FILE]`: one self-contained HTML page of a run.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use crate::observe::run_dir::RunDir;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Run directory written by `rover up`.
    pub run_dir: PathBuf,
    /// Output file (default RUN_DIR/report.html).
    #[arg(short = 'o', long)]
    pub output: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let run = RunDir::open(&args.run_dir)?;
    let logs = crate::observe::logs::read_all(&run.dir);
    let data = crate::report::data::build(&run, &logs)?;
    let html = crate::report::render(&data)?;
    let out = args.output.unwrap_or_else(|| run.dir.join("report.html"));
    std::fs::write(&out, html).with_context(|| format!("writing {}", out.display()))?;
    println!("{}", out.display());
    if run.live {
        // The page is written; the status says it is not the run's final report.
        return Err(crate::cli::user_error(format!(
            "{} is a live run: the report shows what is there so far ({})",
            run.dir.display(),
            run.progress_line()
        )));
    }
    Ok(ExitCode::SUCCESS)
}
