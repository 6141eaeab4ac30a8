//! `rover soak`: hundreds of random SIGKILLs into `rover up` runs over minutes.
//!
//! Runs `rover up --runs R --json` again and again in fresh run directories for
//! `--minutes`, and every `--kill-every-ms` (jittered 0.5x-1.5x) SIGKILLs a random
//! process of the set. Recovery time of a kill: from the kill to the first heartbeat
//! of the role's replacement process (its main loop running again). Prints kills,
//! restarts, recovery percentiles, fallback decisions and runs completed (`--json`).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rover_model::heartbeat::Beat;

use super::sys;

const ROLES: [&str; 4] = ["executive", "controller", "sim", "compiler"];

#[derive(clap::Args, Debug)]
pub struct Args {
    /// How long to soak.
    #[arg(long, default_value_t = 2.0)]
    minutes: f64,
    /// Mean interval between two kills.
    #[arg(long, default_value_t = 300)]
    kill_every_ms: u64,
    /// Episodes per `rover up`.
    #[arg(long, default_value_t = 30)]
    runs: u64,
    /// Seed of the kill schedule.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Directory of the run directories (default: a temporary one).
    #[arg(long)]
    dir: Option<PathBuf>,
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

fn pct(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let exe = std::env::current_exe().context("rover executable")?;
    let base = a
        .dir
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("rover-soak-{}", std::process::id())));
    std::fs::create_dir_all(&base).with_context(|| format!("creating {}", base.display()))?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(a.seed);
    let end = Instant::now() + Duration::from_secs_f64(a.minutes * 60.0);
    let (mut kills, mut restarts, mut fallback, mut decisions) = (0u64, 0u64, 0u64, 0u64);
    let (mut completed, mut failed, mut unrecovered) = (0u64, 0u64, 0u64);
    let mut recov_ms: Vec<f64> = Vec::new();
    let mut summary_kills = 0u64;
    let mut within_5se = 0u64;
    let (mut hangs, mut crashes, mut stuck) = (0u64, 0u64, 0u64);
    let (mut at_run_end, mut not_restarted, mut killed_while_stopping) = (0u64, 0u64, 0u64);
    let mut i = 0;
    let total_s = (a.minutes * 60.0).ceil() as u64;
    let bar = crate::progress::Bar::new(total_s, "soak (seconds)", a.json);
    let began = Instant::now();
    while Instant::now() < end {
        i += 1;
        bar.set(began.elapsed().as_secs().min(total_s));
        bar.message(&format!(
            "soak: run {i}, {kills} kills, {restarts} restarts"
        ));
        let run_dir = base.join(format!("run-{i}"));
        let mut up = Command::new(&exe)
            .args([
                "up",
                "--json",
                "--runs",
                &a.runs.to_string(),
                "--seed",
                &i.to_string(),
            ])
            .arg("--run-dir")
            .arg(&run_dir)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .context("spawning rover up")?;
        let up_pid = up.id();
        // Read stdout on a thread so a large summary never blocks `up`.
        let mut stdout = up.stdout.take().context("stdout")?;
        let reader = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = std::io::Read::read_to_string(&mut stdout, &mut s);
            s
        });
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
                let t = Instant::now();
                kills += 1;
                match recovery(&run_dir, role, pid, t, &mut up) {
                    Recovery::Recovered(d) => recov_ms.push(d.as_secs_f64() * 1e3),
                    Recovery::RunEnded => at_run_end += 1,
                    Recovery::TimedOut => {
                        unrecovered += 1;
                        tracing::error!("run {i}: {role} {pid} killed, no new {role} within 20 s");
                    }
                }
            }
        };
        let out = reader.join().unwrap_or_default();
        match serde_json::from_str::<serde_json::Value>(&out) {
            Ok(s) if status.success() => {
                completed += 1;
                restarts += s["restarts"].as_u64().unwrap_or(0);
                summary_kills += s["kills"].as_u64().unwrap_or(0);
                not_restarted += s["not_restarted"].as_u64().unwrap_or(0);
                hangs += s["hangs"].as_u64().unwrap_or(0);
                crashes += s["crashes"].as_u64().unwrap_or(0);
                stuck += s["stuck_services_removed"].as_u64().unwrap_or(0);
                killed_while_stopping += s["killed_while_stopping"].as_u64().unwrap_or(0);
                fallback += s["fallback_decisions"].as_u64().unwrap_or(0);
                decisions += s["decisions"].as_u64().unwrap_or(0);
                let (mean, se) = (s["mean_reward"].as_f64(), s["stderr"].as_f64());
                if let (Some(mean), Some(se), Some(ev)) = (mean, se, s["expected_value"].as_f64()) {
                    if (mean - ev).abs() <= 5.0 * se + 1e-9 {
                        within_5se += 1;
                    } else {
                        tracing::error!("run {i}: mean reward {mean} is more than 5 standard errors ({se}) from the expected value {ev}");
                    }
                }
                let _ = std::fs::remove_dir_all(&run_dir);
            }
            _ => {
                failed += 1;
                tracing::error!("run {} failed ({status}); kept {}", i, run_dir.display());
            }
        }
    }
    recov_ms.sort_by(f64::total_cmp);
    drop(bar);
    let report = serde_json::json!({
        "up_invocations": completed + failed,
        "runs_completed": completed,
        "runs_failed": failed,
        "episodes_per_run": a.runs,
        "kills": kills,
        "kills_seen_by_supervisor": summary_kills,
        "restarts": restarts,
        // Kills without a restart: the run was already ending. The supervisor saw
        // them as deaths it did not restart (`not_restarted`, includes hangs and
        // crashes) or as SIGKILLs during its final stop (`killed_while_stopping`).
        "kills_at_run_end": at_run_end,
        // Other deaths the supervisor restarted: hangs, crashes (a role that died by
        // itself, e.g. on an iceoryx2 service left stuck in creation by a kill,
        // removed as `stuck_services_removed`).
        "hangs": hangs,
        "crashes": crashes,
        "stuck_services_removed": stuck,
        "not_restarted": not_restarted,
        "killed_while_stopping": killed_while_stopping,
        // kills - (kills seen by the supervisor + kills while stopping): kills that
        // hit a process already exiting on the final SIGTERM (it died of that).
        "kills_unaccounted": kills.saturating_sub(summary_kills + killed_while_stopping),
        "unrecovered_kills": unrecovered,
        "recovery_ms": {"count": recov_ms.len(), "p50": pct(&recov_ms, 0.5), "p90": pct(&recov_ms, 0.9),
                        "p99": pct(&recov_ms, 0.99), "max": recov_ms.last().copied().unwrap_or(0.0)},
        "decisions": decisions,
        "fallback_decisions": fallback,
        "runs_mean_reward_within_5_se": within_5se,
    });
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "soak: {} kills ({} at a run's end), {} restarts, {}/{} runs completed, recovery p50 {:.1} ms p90 {:.1} ms p99 {:.1} ms max {:.1} ms, {} of {} decisions by fallback",
            kills, at_run_end, restarts, completed, completed + failed,
            pct(&recov_ms, 0.5), pct(&recov_ms, 0.9), pct(&recov_ms, 0.99),
            recov_ms.last().copied().unwrap_or(0.0), fallback, decisions
        );
    }
    Ok(if failed == 0 && unrecovered == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}
