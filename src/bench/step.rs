//! One plan step end to end (decision, command to the simulator, its outcome, the
//! journal append with its fsync), as the executive of a real `rover up` times it:
//! the whole process set runs the embedded mission and `--json` reports the
//! journaled per-step wall times (`step_us`).

use std::process::{Command, Stdio};

use anyhow::{Context, Result};
use serde::Deserialize;

use super::options::Options;
use super::report::Summary;

#[derive(Deserialize)]
struct UpPercentiles {
    count: u64,
    p50: f64,
    p90: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

#[derive(Deserialize)]
struct UpSummary {
    step_us: UpPercentiles,
}

pub fn run(_ns: &str, opts: &Options, notes: &mut Vec<String>) -> Option<Summary> {
    match measure(opts) {
        Ok(s) => Some(s),
        Err(e) => {
            notes.push(format!("plan step not measured: {e:#}"));
            None
        }
    }
}

fn measure(opts: &Options) -> Result<Summary> {
    let runs = if opts.quick { 2 } else { 10 };
    let run_dir = opts.out.join("logs").join("step-run");
    let _ = std::fs::remove_dir_all(&run_dir);
    let exe = std::env::current_exe().context("locating the rover executable")?;
    let out = Command::new(exe)
        .args([
            "up",
            "--json",
            "--runs",
            &runs.to_string(),
            "--timeout-s",
            "120",
            "--run-dir",
        ])
        .arg(&run_dir)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .context("running rover up")?;
    anyhow::ensure!(out.status.success(), "rover up exited with {}", out.status);
    let s: UpSummary = serde_json::from_slice(&out.stdout).context("reading rover up --json")?;
    let p = s.step_us;
    let r = |x: f64| (x * 100.0).round() / 100.0;
    Ok(Summary {
        p50_us: r(p.p50),
        p90_us: r(p.p90),
        p99_us: r(p.p99),
        p999_us: r(p.p999),
        max_us: r(p.max),
        count: p.count,
    })
}
