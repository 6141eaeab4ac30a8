//! `rover soak`: random SIGKILLs into repeated `rover up` runs.
//!
//! Two schedules:
//!
//! - the soak (default): `rover up --runs R --json` again and again in fresh run
//!   directories for `--minutes`, and every `--kill-every-ms` (jittered 0.5x-1.5x) a
//!   random process of the set is SIGKILLed once the set is complete again (each
//!   kill waits for the role's recovery before the next);
//! - the kill storm (`--storm`): `--storms` storms of `--storm-s` seconds each, in
//!   which a random child of the current `rover up` is SIGKILLed every
//!   `--kill-min-ms`..`--kill-max-ms` (uniform) whether the set has recovered or not,
//!   against repeated `rover up --timeout-s T` runs; after a storm the run in
//!   progress finishes undisturbed. Each run must complete within its `--timeout-s`.
//!
//! Recovery time of a kill: from the kill to the first heartbeat of the role's
//! replacement process (its main loop running again); in a storm, from the first of
//! the kills of a role that had not recovered yet. Percentiles by hdrhistogram.
//! Prints kills, restarts, recovery percentiles, fallback decisions, runs completed,
//! within 5 standard errors, and the longest run against its timeout (`--json`).

use crate::outln;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use hdrhistogram::Histogram;
use rand::{Rng, SeedableRng};
use rover_model::heartbeat::Beat;

use super::sys;

const ROLES: [&str; 4] = ["executive", "controller", "sim", "compiler"];

#[derive(clap::Args, Debug)]
pub struct Args {
    /// How long to soak (not with --storm).
    #[arg(long, default_value_t = 2.0)]
    minutes: f64,
    /// Mean interval between two kills (not with --storm).
    #[arg(long, default_value_t = 300)]
    kill_every_ms: u64,
    /// Episodes per `rover up`.
    #[arg(long, default_value_t = 30)]
    runs: u64,
    /// Seed of the kill schedule; the n-th `rover up` runs with seed `--seed + n - 1`.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Kill storms instead: a random child every --kill-min-ms..--kill-max-ms,
    /// recovered or not, for --storm-s, --storms times.
    #[arg(long)]
    storm: bool,
    #[arg(long, default_value_t = 8)]
    storms: u32,
    #[arg(long, default_value_t = 20.0)]
    storm_s: f64,
    #[arg(long, default_value_t = 30)]
    kill_min_ms: u64,
    #[arg(long, default_value_t = 100)]
    kill_max_ms: u64,
    /// `--timeout-s` of each `rover up` (a run must complete within it).
    #[arg(long, default_value_t = 70)]
    timeout_s: u64,
    /// After the kills, run every completed `rover up` again without kills (same
    /// seed, same runs) and compare the two Monte-Carlo means in standard errors of
    /// the killed run's mean.
    #[arg(long)]
    baseline: bool,
    /// Directory of the run directories (default: a temporary one).
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Keep the run directories of completed runs too (their logs show each
    /// restart); by default only a failed run's is kept.
    #[arg(long)]
    keep: bool,
    #[arg(long)]
    json: bool,
}

fn children_of(parent: u32) -> Vec<(&'static str, u32)> {
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        let Some((_, rest)) = stat.rsplit_once(')') else {
            continue;
        };
        let mut f = rest.split_whitespace();
        let state = f.next().unwrap_or("Z");
        let ppid: u32 = f.next().and_then(|p| p.parse().ok()).unwrap_or(0);
        if ppid != parent || state == "Z" {
            continue;
        }
        let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
            continue;
        };
        if let Some(arg1) = cmd.split(|&b| b == 0).nth(1) {
            if let Some(r) = ROLES.iter().find(|r| r.as_bytes() == arg1) {
                out.push((*r, pid));
            }
        }
    }
    out.sort_unstable();
    out
}

/// What became of a kill.
enum Recovery {
    /// A new process of the role beat after this long.
    Recovered(Duration),
    /// `rover up` ended first (the kill landed while the set was stopping).
    RunEnded,
    /// No new process within the bound.
    TimedOut,
}

/// Wait for a heartbeat of `role` from a pid other than `old` (bounded), or for
/// `rover up` to end.
fn recovery(run_dir: &Path, role: &str, old: u32, killed: Instant, up: &mut Child) -> Recovery {
    let hb = run_dir.join("heartbeat").join(role);
    while killed.elapsed() < Duration::from_secs(20) {
        if let Some(b) = Beat::read(&hb) {
            if b.pid != old {
                return Recovery::Recovered(killed.elapsed());
            }
        }
        if matches!(up.try_wait(), Ok(Some(_))) {
            return Recovery::RunEnded;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Recovery::TimedOut
}

/// Everything counted over the soak.
struct Tally {
    kills: u64,
    at_run_end: u64,
    unrecovered: u64,
    recovery_us: Histogram<u64>,
    completed: u64,
    failed: u64,
    over_timeout: u64,
    max_run_s: f64,
    run_s: Vec<f64>,
    restarts: u64,
    summary_kills: u64,
    not_restarted: u64,
    hangs: u64,
    crashes: u64,
    stuck: u64,
    killed_while_stopping: u64,
    fallback: u64,
    decisions: u64,
    within_5se: u64,
    outside_5se: u64,
    /// One line per `rover up`, for comparisons outside (an unstormed run of the
    /// same seed).
    per_run: Vec<serde_json::Value>,
    /// Keep completed runs' directories.
    keep: bool,
}

impl Tally {
    fn new(keep: bool) -> Tally {
        Tally {
            keep,
            kills: 0,
            at_run_end: 0,
            unrecovered: 0,
            // Fixed bounds (1 µs to 1 h): an auto-resizing histogram starts tracking
            // values up to 2 only, and `saturating_record` clamps to that instead of
            // growing, which made every recovery read as 2 µs.
            recovery_us: Histogram::new_with_bounds(1, 3_600_000_000, 3)
                .expect("static bounds are valid"),
            completed: 0,
            failed: 0,
            over_timeout: 0,
            max_run_s: 0.0,
            run_s: Vec::new(),
            restarts: 0,
            summary_kills: 0,
            not_restarted: 0,
            hangs: 0,
            crashes: 0,
            stuck: 0,
            killed_while_stopping: 0,
            fallback: 0,
            decisions: 0,
            within_5se: 0,
            outside_5se: 0,
            per_run: Vec::new(),
        }
    }

    fn recovered(&mut self, d: Duration) {
        self.recovery_us
            .saturating_record((d.as_micros() as u64).max(1));
    }

    fn ms(&self, q: f64) -> f64 {
        if self.recovery_us.is_empty() {
            return 0.0;
        }
        self.recovery_us.value_at_quantile(q) as f64 / 1e3
    }

    /// Account one finished `rover up`.
    fn finished(
        &mut self,
        i: u64,
        seed: u64,
        run_dir: &Path,
        status: ExitStatus,
        out: &str,
        took: Duration,
    ) {
        let secs = took.as_secs_f64();
        self.run_s.push(secs);
        self.max_run_s = self.max_run_s.max(secs);
        match serde_json::from_str::<serde_json::Value>(out) {
            Ok(s) if status.success() => {
                self.completed += 1;
                self.restarts += s["restarts"].as_u64().unwrap_or(0);
                self.summary_kills += s["kills"].as_u64().unwrap_or(0);
                self.not_restarted += s["not_restarted"].as_u64().unwrap_or(0);
                self.hangs += s["hangs"].as_u64().unwrap_or(0);
                self.crashes += s["crashes"].as_u64().unwrap_or(0);
                self.stuck += s["stuck_services_removed"].as_u64().unwrap_or(0);
                self.killed_while_stopping += s["killed_while_stopping"].as_u64().unwrap_or(0);
                self.fallback += s["fallback_decisions"].as_u64().unwrap_or(0);
                self.decisions += s["decisions"].as_u64().unwrap_or(0);
                self.per_run.push(serde_json::json!({
                    "seed": seed,
                    "run_s": secs,
                    "runs": s["runs"],
                    "mean_reward": s["mean_reward"],
                    "stderr": s["stderr"],
                    "expected_value": s["expected_value"],
                    "restarts": s["restarts"],
                    "fallback_decisions": s["fallback_decisions"],
                }));
                let (mean, se) = (s["mean_reward"].as_f64(), s["stderr"].as_f64());
                if let (Some(mean), Some(se), Some(ev)) = (mean, se, s["expected_value"].as_f64()) {
                    if (mean - ev).abs() <= 5.0 * se + 1e-9 {
                        self.within_5se += 1;
                    } else {
                        self.outside_5se += 1;
                        tracing::error!("run {i}: mean reward {mean} is more than 5 standard errors ({se}) from the expected value {ev}");
                    }
                }
                if !self.keep {
                    let _ = std::fs::remove_dir_all(run_dir);
                }
            }
            _ => {
                self.failed += 1;
                self.per_run.push(serde_json::json!({
                    "seed": seed, "run_s": secs, "failed": status.to_string(),
                }));
                tracing::error!(
                    "run {i} failed ({status}) after {secs:.1} s; kept {}",
                    run_dir.display()
                );
            }
        }
    }
}

/// One `rover up` in `run_dir`, its stdout read on a thread (a large summary never
/// blocks it).
fn start_up(
    exe: &Path,
    run_dir: &Path,
    runs: u64,
    seed: u64,
    timeout_s: Option<u64>,
) -> anyhow::Result<(Child, std::thread::JoinHandle<String>)> {
    let mut cmd = Command::new(exe);
    cmd.args([
        "up",
        "--json",
        "--runs",
        &runs.to_string(),
        "--seed",
        &seed.to_string(),
    ])
    .arg("--run-dir")
    .arg(run_dir);
    if let Some(t) = timeout_s {
        cmd.args(["--timeout-s", &t.to_string()]);
    }
    let mut up = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .context("spawning rover up")?;
    let mut stdout = up.stdout.take().context("stdout")?;
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut stdout, &mut s);
        s
    });
    Ok((up, reader))
}

fn soak(a: &Args, exe: &Path, base: &Path, t: &mut Tally) -> anyhow::Result<()> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(a.seed);
    let end = Instant::now() + Duration::from_secs_f64(a.minutes * 60.0);
    let mut i = 0;
    let total_s = (a.minutes * 60.0).ceil() as u64;
    let bar = crate::progress::Bar::new(total_s, "soak (seconds)", a.json);
    let began = Instant::now();
    while Instant::now() < end {
        i += 1;
        bar.set(began.elapsed().as_secs().min(total_s));
        bar.message(&format!(
            "soak: run {i}, {} kills, {} restarts",
            t.kills, t.restarts
        ));
        let run_dir = base.join(format!("run-{i}"));
        let t0 = Instant::now();
        let seed = a.seed + i - 1;
        let (mut up, reader) = start_up(exe, &run_dir, a.runs, seed, None)?;
        let up_pid = up.id();
        let status = loop {
            if let Some(st) = up.try_wait()? {
                break st;
            }
            let wait = Duration::from_millis(a.kill_every_ms).mul_f64(rng.gen_range(0.5..1.5));
            std::thread::sleep(wait);
            if up.try_wait()?.is_some() {
                continue;
            }
            let set = children_of(up_pid);
            if set.len() < ROLES.len() {
                continue; // a restart is in progress
            }
            let (role, pid) = set[rng.gen_range(0..set.len())];
            if sys::kill(pid, libc::SIGKILL).unwrap_or(false) {
                let killed = Instant::now();
                t.kills += 1;
                match recovery(&run_dir, role, pid, killed, &mut up) {
                    Recovery::Recovered(d) => t.recovered(d),
                    Recovery::RunEnded => t.at_run_end += 1,
                    Recovery::TimedOut => {
                        t.unrecovered += 1;
                        tracing::error!("run {i}: {role} {pid} killed, no new {role} within 20 s");
                    }
                }
            }
        };
        let out = reader.join().unwrap_or_default();
        t.finished(i, seed, &run_dir, status, &out, t0.elapsed());
    }
    Ok(())
}

/// Kills of a role not yet followed by a heartbeat of a process that was not killed:
/// (first kill, every pid of the role killed since). A beat of any of those pids is
/// stale (written before its process died), never a recovery.
type Pending = HashMap<&'static str, (Instant, Vec<u32>)>;

fn check_recoveries(run_dir: &Path, pending: &mut Pending, t: &mut Tally) {
    pending.retain(|role, (since, killed)| {
        let beat = Beat::read(&run_dir.join("heartbeat").join(role));
        match beat {
            Some(b) if !killed.contains(&b.pid) => {
                t.recovered(since.elapsed());
                false
            }
            _ => true,
        }
    });
}

fn storm(a: &Args, exe: &Path, base: &Path, t: &mut Tally) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.kill_min_ms > 0 && a.kill_min_ms <= a.kill_max_ms,
        "--kill-min-ms must be at least 1 and at most --kill-max-ms"
    );
    let mut rng = rand::rngs::StdRng::seed_from_u64(a.seed);
    let timeout = Duration::from_secs(a.timeout_s);
    let mut i = 0;
    for n in 0..a.storms {
        let storm_end = Instant::now() + Duration::from_secs_f64(a.storm_s);
        let kills_before = t.kills;
        tracing::info!("storm {}/{} ({} s)", n + 1, a.storms, a.storm_s);
        // Repeated runs until the storm is over; the last one finishes in calm.
        while Instant::now() < storm_end {
            i += 1;
            let run_dir = base.join(format!("run-{i}"));
            let t0 = Instant::now();
            let seed = a.seed + i - 1;
            let (mut up, reader) = start_up(exe, &run_dir, a.runs, seed, Some(a.timeout_s))?;
            let up_pid = up.id();
            let mut pending = Pending::new();
            let mut next_kill = Instant::now()
                + Duration::from_millis(rng.gen_range(a.kill_min_ms..=a.kill_max_ms));
            let status = loop {
                if let Some(st) = up.try_wait()? {
                    break st;
                }
                check_recoveries(&run_dir, &mut pending, t);
                let now = Instant::now();
                if t0.elapsed() > timeout + Duration::from_secs(15) {
                    // `rover up` overran its own limit: end it and count it.
                    let _ = up.kill();
                    break up.wait()?;
                }
                if now < storm_end && now >= next_kill {
                    next_kill =
                        now + Duration::from_millis(rng.gen_range(a.kill_min_ms..=a.kill_max_ms));
                    let set = children_of(up_pid);
                    if !set.is_empty() {
                        let (role, pid) = set[rng.gen_range(0..set.len())];
                        if sys::kill(pid, libc::SIGKILL).unwrap_or(false) {
                            t.kills += 1;
                            pending
                                .entry(role)
                                .or_insert_with(|| (now, Vec::new()))
                                .1
                                .push(pid);
                        }
                    }
                }
                std::thread::sleep(Duration::from_millis(2));
            };
            t.at_run_end += pending.len() as u64;
            let took = t0.elapsed();
            if took > timeout {
                t.over_timeout += 1;
            }
            let out = reader.join().unwrap_or_default();
            t.finished(i, seed, &run_dir, status, &out, took);
        }
        tracing::info!("storm {}: {} kills", n + 1, t.kills - kills_before);
    }
    Ok(())
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let exe = std::env::current_exe().context("rover executable")?;
    let base = a
        .dir
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("rover-soak-{}", std::process::id())));
    std::fs::create_dir_all(&base).with_context(|| format!("creating {}", base.display()))?;
    let mut t = Tally::new(a.keep);
    if a.storm {
        storm(&a, &exe, &base, &mut t)?;
    } else {
        soak(&a, &exe, &base, &mut t)?;
    }
    let (baseline_runs, baseline_outside_5se) = if a.baseline {
        compare_with_baseline(&a, &exe, &base, &mut t)?
    } else {
        (0, 0)
    };
    let n = t.run_s.len().max(1) as f64;
    let mean_run_s = t.run_s.iter().sum::<f64>() / n;
    let report = serde_json::json!({
        "mode": if a.storm { "storm" } else { "soak" },
        "storms": if a.storm { a.storms } else { 0 },
        "up_invocations": t.completed + t.failed,
        "runs_completed": t.completed,
        "runs_failed": t.failed,
        "runs_over_timeout": t.over_timeout,
        "timeout_s": if a.storm { Some(a.timeout_s) } else { None },
        "max_run_s": t.max_run_s,
        "mean_run_s": mean_run_s,
        "episodes_per_run": a.runs,
        "kills": t.kills,
        "kills_seen_by_supervisor": t.summary_kills,
        "restarts": t.restarts,
        // Kills without a restart seen: the run was already ending. The supervisor
        // saw them as deaths it did not restart (`not_restarted`, includes hangs and
        // crashes) or as SIGKILLs during its final stop (`killed_while_stopping`).
        "kills_at_run_end": t.at_run_end,
        // Other deaths the supervisor restarted: hangs, crashes (a role that died by
        // itself, e.g. on an iceoryx2 service left stuck in creation by a kill,
        // removed as `stuck_services_removed`).
        "hangs": t.hangs,
        "crashes": t.crashes,
        "stuck_services_removed": t.stuck,
        "not_restarted": t.not_restarted,
        "killed_while_stopping": t.killed_while_stopping,
        "unrecovered_kills": t.unrecovered,
        "recovery_ms": {"count": t.recovery_us.len(), "p50": t.ms(0.5), "p90": t.ms(0.9),
                        "p99": t.ms(0.99), "max": t.ms(1.0)},
        "decisions": t.decisions,
        "fallback_decisions": t.fallback,
        "runs_mean_reward_within_5_se": t.within_5se,
        "baseline_runs": baseline_runs,
        "runs_outside_5_se_of_baseline": baseline_outside_5se,
        "per_run": t.per_run,
    });
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&report)?)?;
    } else {
        println!(
            "{}: {} kills ({} at a run's end), {} restarts, {}/{} runs completed, recovery p50 {:.1} ms p90 {:.1} ms p99 {:.1} ms max {:.1} ms, longest run {:.1} s{}, {} of {} decisions by fallback",
            if a.storm { "storm" } else { "soak" },
            t.kills, t.at_run_end, t.restarts, t.completed, t.completed + t.failed,
            t.ms(0.5), t.ms(0.9), t.ms(0.99), t.ms(1.0), t.max_run_s,
            if a.storm { format!(" (timeout {} s)", a.timeout_s) } else { String::new() },
            t.fallback, t.decisions
        );
    }
    Ok(
        if t.failed == 0
            && t.unrecovered == 0
            && t.over_timeout == 0
            && t.outside_5se == 0
            && baseline_outside_5se == 0
        {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(2)
        },
    )
}

/// Rerun each stormed or soaked run's seed unkilled and compare the means: how many
/// runs were compared, and how many lie more than 5 standard errors from their
/// unkilled run (each run's JSON gets its baseline mean and distance).
fn compare_with_baseline(
    a: &Args,
    exe: &std::path::Path,
    base: &std::path::Path,
    t: &mut Tally,
) -> anyhow::Result<(u64, u64)> {
    let mut baseline_outside_5se = 0u64;
    let mut baseline_runs = 0u64;
    for r in t.per_run.iter_mut() {
        let (Some(seed), Some(mean), Some(se)) = (
            r["seed"].as_u64(),
            r["mean_reward"].as_f64(),
            r["stderr"].as_f64(),
        ) else {
            continue;
        };
        let run_dir = base.join(format!("baseline-{seed}"));
        let (mut up, reader) = start_up(exe, &run_dir, a.runs, seed, None)?;
        let status = up.wait().context("waiting for the baseline rover up")?;
        let out = reader.join().unwrap_or_default();
        let s: serde_json::Value = serde_json::from_str(&out).unwrap_or_default();
        let Some(base_mean) = s["mean_reward"].as_f64().filter(|_| status.success()) else {
            anyhow::bail!(
                "the baseline run of seed {seed} failed ({status}); kept {}",
                run_dir.display()
            );
        };
        if !a.keep {
            let _ = std::fs::remove_dir_all(&run_dir);
        }
        let z = if se > 0.0 {
            (mean - base_mean).abs() / se
        } else if mean == base_mean {
            0.0
        } else {
            f64::INFINITY
        };
        baseline_runs += 1;
        if z > 5.0 {
            baseline_outside_5se += 1;
            tracing::error!("seed {seed}: mean reward {mean} is {z:.2} standard errors from the unkilled run's {base_mean}");
        }
        r["baseline_mean_reward"] = serde_json::json!(base_mean);
        r["se_from_baseline"] = serde_json::json!(z);
    }
    Ok((baseline_runs, baseline_outside_5se))
}
