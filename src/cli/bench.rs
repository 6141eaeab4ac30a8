//! `rover bench ...`: benchmarks (never timed unit tests).
use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum Command {
    /// The paper's Figure 2 sweep and compiler scaling figures.
    Compile(super::bench_compile::Args),
    /// The process set under a compiler CPU budget: exact, regions and anytime.
    Budget(super::bench_budget::Args),
    /// The latency measurement harness.
    Latency(super::bench_latency::Args),
    /// On-board decision pieces of the region libraries: OC estimate, region choice,
    /// region lookup, policy lookup.
    Regions(super::bench_regions::Args),
    /// Bare answering process of a latency baseline (spawned by `bench latency`).
    #[command(hide = true)]
    LatencyPeer(crate::bench::peer::PeerArgs),
    /// Burn one core for a bounded time (the load of `bench latency`).
    #[command(hide = true)]
    LoadSpin(crate::bench::load::LoadArgs),
}

pub fn run(c: Command) -> anyhow::Result<ExitCode> {
    match c {
        Command::Budget(a) => super::bench_budget::run(a),
        Command::Compile(a) => super::bench_compile::run(a),
        Command::Latency(a) => super::bench_latency::run(a),
        Command::Regions(a) => super::bench_regions::run(a),
        Command::LatencyPeer(a) => crate::bench::peer::run::<crate::bench::exchange::Decision>(a),
        Command::LoadSpin(a) => crate::bench::load::run(a),
    }
}
