//! `rover bench regions [--json] [MISSION...]`: medians and p99 of the on-board
//! decision pieces of `regions:N` (OC estimate, region choice, region lookup, policy
//! lookup) per mission and estimator, as ratios of the bounds (OC estimate
//! under 10 us, region and policy lookup under 100 ns). Missions default to the
//! shipped benchmark missions; region stores come from the same cache as
//! `rover evaluate` (trained and cached on first use).

use crate::{errln, out, outln};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use crate::bench::regions::{self, Effort, Options};

/// The shipped benchmark missions.
const DEFAULT_MISSIONS: [&str; 4] = [
    "missions/sol-default.toml",
    "missions/sol-100.toml",
    "missions/tight-long.toml",
    "missions/risky.toml",
];

#[derive(clap::Args)]
pub struct Args {
    /// Mission files [default: the four shipped benchmark missions].
    pub missions: Vec<PathBuf>,
    /// Print the report as JSON on stdout (the table goes to stderr).
    #[arg(long)]
    pub json: bool,
    /// Regions of the libraries measured.
    #[arg(long, default_value_t = 16)]
    pub regions: usize,
    /// Likely start states measured per plan position.
    #[arg(long, default_value_t = 16)]
    pub per_position: usize,
    /// Samples of the microsecond pieces (OC estimate, region choice), one call each.
    #[arg(long, default_value_t = 4000)]
    pub samples: usize,
    /// Directory caching the region stores (shared with `rover evaluate`).
    #[arg(long, default_value = "target/region-cache")]
    pub cache: PathBuf,
    /// Build the region stores afresh and do not cache them.
    #[arg(long)]
    pub no_cache: bool,
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    if !(1..=256).contains(&a.regions) {
        return Err(super::user_error("--regions must be in 1..=256"));
    }
    if a.samples == 0 || a.per_position == 0 {
        return Err(super::user_error(
            "--samples and --per-position must be at least 1",
        ));
    }
    let paths: Vec<PathBuf> = if a.missions.is_empty() {
        DEFAULT_MISSIONS.iter().map(PathBuf::from).collect()
    } else {
        a.missions.clone()
    };
    let missions = paths
        .iter()
        .map(|p| Ok((p.clone(), super::solve::load_mission(p)?)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let opts = Options {
        regions: a.regions,
        cache: (!a.no_cache).then(|| a.cache.clone()),
        per_position: a.per_position,
        effort: Effort {
            slow_samples: a.samples,
            // 64 calls per sample put a 10 ns call at 640 ns per sample, far above the
            // clock's cost; 20 000 samples are 1.3 M calls.
            fast_samples: 20_000,
            fast_batch: 64,
        },
    };
    let report = regions::run(&missions, &opts, &mut |m| errln!("bench regions: {m}"))?;
    let table = regions::table(&report);
    if a.json {
        crate::cli::write_err(format_args!("{table}"));
        outln!(
            "{}",
            serde_json::to_string_pretty(&report).context("serialising the report")?
        )?;
    } else {
        out!("{table}")?;
    }
    Ok(ExitCode::SUCCESS)
}
