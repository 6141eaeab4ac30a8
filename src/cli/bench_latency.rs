//! `rover bench latency`: the latency harness (docs/cli.md, `rover bench latency`).
//!
//! One run measures, on the same machine state, the decision round trip through the
//! real controller process, the raw iceoryx2 request/response floor and a
//! Unix-socket round trip (same payloads, same waiting), under busy polling,
//! blocking (WaitSet) and spin-then-block; back to back and paced; idle and with
//! every core loaded; plus library refresh per size and one plan step end to end.
//! Reports go to `--out` (default `target/bench-latency/`): report.json and one SVG
//! histogram per path.

use crate::{out, outln};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};

use crate::bench::harness::Plan;
use crate::bench::suite::{self, Options};
use crate::bench::wait::WaitMode;

#[derive(clap::Args)]
pub struct Args {
    /// Print the report as JSON on stdout (the table goes to stderr).
    #[arg(long)]
    pub json: bool,
    /// A short run (under a minute): 2 000 samples per path and mode, fewer refresh repetitions.
    #[arg(long)]
    pub quick: bool,
    /// Directory for report.json and the SVG histograms [default: target/bench-latency].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Back-to-back round trips per path and waiting mode (idle machine).
    #[arg(long)]
    pub samples: Option<usize>,
    /// Spin budget of the spin-then-block mode, microseconds.
    #[arg(long, default_value_t = 50)]
    pub spin_us: u64,
    /// Spacing of the paced round trips (CPU per decision at a realistic cadence), microseconds.
    #[arg(long, default_value_t = 1000)]
    pub gap_us: u64,
    /// Skip the run with every core loaded by spinner processes.
    #[arg(long)]
    pub no_load: bool,
    /// Measure only these waiting modes (repeatable) [default: all three].
    #[arg(long = "mode", value_enum)]
    pub modes: Vec<crate::bench::wait::WaitMode>,
    /// Skip the library refresh and plan step measurements.
    #[arg(long)]
    pub round_trips_only: bool,
    /// Measure only the library refresh (and, unless --no-load, nothing loaded).
    #[arg(long, conflicts_with = "round_trips_only")]
    pub refresh_only: bool,
}

pub fn run(a: Args) -> Result<ExitCode> {
    // --quick must finish within a minute even on a loaded 2-core machine, where a
    // busy-polling pair is preempted for milliseconds at a time (5 000 samples took
    // 108 s there); 2 000 still put 2 samples beyond the p99.9.
    let samples = a.samples.unwrap_or(if a.quick { 2_000 } else { 50_000 });
    if samples == 0 {
        return Err(super::user_error("--samples must be at least 1"));
    }
    let plan = Plan {
        samples,
        rounds: if a.quick { 5 } else { 10 },
        warmup: 200.min(samples),
        paced_samples: (samples / 20).clamp(10, if a.quick { 50 } else { 1000 }),
        gap: Duration::from_micros(a.gap_us),
        spin: Duration::from_micros(a.spin_us),
    };
    let loaded = Plan {
        samples: (samples / 10).max(10),
        paced_samples: 0,
        ..plan
    };
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from("target/bench-latency"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let modes = if a.modes.is_empty() {
        WaitMode::ALL.to_vec()
    } else {
        a.modes.clone()
    };
    let opts = Options {
        plan,
        loaded: (!a.no_load && !a.refresh_only).then_some(loaded),
        quick: a.quick,
        out: out.clone(),
        modes,
        round_trips_only: a.round_trips_only,
        refresh_only: a.refresh_only,
    };
    let report = suite::run(&opts)?;
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(out.join("report.json"), &json)
        .with_context(|| format!("writing {}", out.join("report.json").display()))?;
    let table = suite::table(&report);
    if a.json {
        crate::cli::write_err(format_args!("{table}"));
        outln!("{json}")?;
    } else {
        out!("{table}")?;
    }
    Ok(ExitCode::SUCCESS)
}
