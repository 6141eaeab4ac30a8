//! `rover bench ...`: benchmarks (never timed unit tests).
use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum Command {
    /// The paper's Figure 2 sweep and compiler scaling figures.
    Compile(super::bench_compile::Args),
    /// The latency measurement harness.
    Latency(super::bench_latency::Args),
}

pub fn run(c: Command) -> anyhow::Result<ExitCode> {
    match c {
        Command::Compile(a) => super::bench_compile::run(a),
        Command::Latency(a) => super::bench_latency::run(a),
    }
}
