//! Fault injection into a real `rover up` ("Must show"): each process kind
//! SIGKILLed at random points of a mission, random kills of any process, a SIGSTOP
//! hang, a SIGKILLed supervisor followed by a resume in the same run directory. Each
//! asserts completion, the journal invariants (every plan step exactly once, resources
//! never negative), and that the summary's reward accounting is the journal's.
//!
//! Randomness is seeded (printed) so a failure can be replayed; timing only sets
//! *when* faults land, and the only time assertions are liveness deadlines.

mod programs;

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use programs::journal_check::{check_run_dir, check_summary};
use programs::*;
use rand::{Rng, SeedableRng};

/// Episodes per kill test: enough that the kills land mid-mission even on a quiet
/// machine, where one episode of the default sol takes about 0.1 s.
const KILL_RUNS: u64 = 60;
/// Episodes of the SIGSTOP test (see there).
const STOP_RUNS: u64 = 120;

const ROLES: [&str; 4] = ["executive", "controller", "sim", "compiler"];

fn spawn_up(run_dir: &Path, runs: u64, seed: u64) -> Child {
    Command::new(rover())
        .args(["up", "--json", "--timeout-s", "240"])
        .args(["--runs", &runs.to_string(), "--seed", &seed.to_string()])
        .arg("--run-dir")
        .arg(run_dir)
        .stdout(Stdio::piped())
        .stderr(
            std::fs::File::create(run_dir.with_extension("up.stderr"))
                .map(Stdio::from)
                .unwrap_or(Stdio::null()),
        )
        .spawn()
        .expect("spawn rover up")
}

/// The role a process of the set plays (from its command line), if it is one.
fn role_of(pid: u32) -> Option<&'static str> {
    let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    let arg1 = cmd.split(|&b| b == 0).nth(1)?;
    ROLES.iter().copied().find(|r| r.as_bytes() == arg1)
}

fn members_by_role(run_dir: &Path) -> Vec<(&'static str, u32)> {
    set_members(run_dir)
        .into_iter()
        .filter_map(|p| role_of(p).map(|r| (r, p)))
        .collect()
}

/// Wait for `rover up` to finish (liveness deadline), return its JSON summary.
fn finish(mut up: Child, run_dir: &Path) -> serde_json::Value {
    let ok = wait_until(Duration::from_secs(240), || {
        matches!(up.try_wait(), Ok(Some(_)))
    });
    if !ok {
        let _ = up.kill();
        panic!(
            "rover up did not complete within 240 s ({})",
            run_dir.display()
        );
    }
    let status = up.wait().unwrap();
    let mut out = String::new();
    up.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    assert!(
        status.success(),
        "rover up exited with {status}; see {}",
        run_dir.display()
    );
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("summary JSON: {e}\n{out}"))
}

/// A killer thread: every `every` (jittered), SIGKILL a random member among `roles`.
/// Returns (stop flag, kill counter, join handle).
fn killer(
    run_dir: &Path,
    roles: &'static [&'static str],
    every: Duration,
    seed: u64,
    max_kills: u64,
) -> (Arc<AtomicBool>, Arc<AtomicU64>, std::thread::JoinHandle<()>) {
    let stop = Arc::new(AtomicBool::new(false));
    let kills = Arc::new(AtomicU64::new(0));
    let (s, k, dir) = (Arc::clone(&stop), Arc::clone(&kills), run_dir.to_path_buf());
    let h = std::thread::spawn(move || {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        // Let the set connect first, then start killing.
        std::thread::sleep(Duration::from_millis(rng.gen_range(200..800)));
        while !s.load(Ordering::Relaxed) && k.load(Ordering::Relaxed) < max_kills {
            let jitter = rng.gen_range(0.5..1.5);
            std::thread::sleep(every.mul_f64(jitter));
            let members: Vec<_> = members_by_role(&dir)
                .into_iter()
                .filter(|(r, _)| roles.contains(r))
                .collect();
            if members.len() < roles.len() {
                continue; // one is being restarted: wait for the full set
            }
            let (role, pid) = members[rng.gen_range(0..members.len())];
            if s.load(Ordering::Relaxed) {
                break;
            }
            if pid_alive(pid) {
                signal(pid, "KILL");
                k.fetch_add(1, Ordering::Relaxed);
                eprintln!("killed {role} {pid}");
            }
        }
    });
    (stop, kills, h)
}

fn run_with_kills(
    tag: &str,
    roles: &'static [&'static str],
    runs: u64,
    every_ms: u64,
    max_kills: u64,
) {
    let seed = std::env::var("ROVER_FAULT_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos() as u64
        });
    eprintln!("{tag}: seed {seed} (ROVER_FAULT_SEED to replay the kill times)");
    let d = TempDir::new(tag);
    let run_dir = d.path().join("run");
    let up = spawn_up(&run_dir, runs, 7);
    let (stop, kills, h) = killer(
        &run_dir,
        roles,
        Duration::from_millis(every_ms),
        seed,
        max_kills,
    );
    let summary = {
        let s = finish(up, &run_dir);
        stop.store(true, Ordering::Relaxed);
        h.join().unwrap();
        s
    };
    let kills = kills.load(Ordering::Relaxed);
    eprintln!(
        "{tag}: {kills} kills, restarts {}, fallback decisions {}",
        summary["restarts"], summary["fallback_decisions"]
    );
    assert!(kills >= 1, "no kill landed (the run was too short?)");
    let n = |k: &str| summary[k].as_u64().unwrap();
    // Every kill was seen: as a death (`kills`), or, when it hit a process already
    // told to stop after the last episode, as `killed_while_stopping`. (One kill
    // may hit a process that had just exited on that SIGTERM.)
    assert!(
        n("kills") + n("killed_while_stopping") >= kills.saturating_sub(1),
        "{summary}"
    );
    // Every death was restarted, except those whose restart was still in its
    // backoff when the last episode ended (`not_restarted`).
    assert!(
        n("restarts") + n("not_restarted") >= n("kills") + n("hangs"),
        "{summary}"
    );
    let facts = check_run_dir(&run_dir, runs);
    check_summary(&summary, &facts);
    // Kills do not bias the reward: within 5 standard errors of the expected value.
    let (mean, se) = (
        summary["mean_reward"].as_f64().unwrap(),
        summary["stderr"].as_f64().unwrap(),
    );
    if let Some(ev) = summary["expected_value"].as_f64() {
        assert!(
            (mean - ev).abs() <= 5.0 * se + 1e-9,
            "mean {mean} vs expected {ev} (se {se})"
        );
    }
    // No process of the set outlives `rover up`.
    assert!(wait_until(Duration::from_secs(10), || set_members(
        &run_dir
    )
    .is_empty()));
}

#[test]
fn executive_killed_at_random_points() {
    run_with_kills("kill-executive", &["executive"], KILL_RUNS, 250, 4);
}

#[test]
fn controller_killed_at_random_points() {
    run_with_kills("kill-controller", &["controller"], KILL_RUNS, 250, 4);
}

#[test]
fn sim_killed_at_random_points() {
    run_with_kills("kill-sim", &["sim"], KILL_RUNS, 250, 4);
}

#[test]
fn compiler_killed_at_random_points() {
    run_with_kills("kill-compiler", &["compiler"], KILL_RUNS, 250, 4);
}

#[test]
fn any_process_killed_every_fraction_of_a_second() {
    run_with_kills(
        "kill-any",
        &["executive", "controller", "sim", "compiler"],
        // 40 kills about 150 ms apart need about 6 s of mission: 200 episodes of the
        // default sol, at about 0.05-0.1 s each on an idle machine.
        200,
        150,
        40,
    );
}

#[test]
fn a_sigstopped_controller_is_restarted_and_the_mission_completes() {
    let d = TempDir::new("stop-controller");
    let run_dir = d.path().join("run");
    // Enough episodes that the mission outlasts the supervisor's hang deadline (3 s)
    // after the stop: the executive keeps going on fallback decisions meanwhile.
    let up = spawn_up(&run_dir, STOP_RUNS, 3);
    let mut stopped = None;
    assert!(wait_until(Duration::from_secs(60), || {
        if let Some((_, pid)) = members_by_role(&run_dir)
            .into_iter()
            .find(|(r, _)| *r == "controller")
        {
            // Only once it has journaled some progress (mid-mission).
            if std::fs::metadata(run_dir.join("journal"))
                .map(|m| m.len() > 2000)
                .unwrap_or(false)
            {
                signal(pid, "STOP");
                stopped = Some(pid);
                return true;
            }
        }
        false
    }));
    let summary = finish(up, &run_dir);
    let pid = stopped.unwrap();
    assert!(!pid_alive(pid), "the stopped controller was not killed");
    assert!(summary["hangs"].as_u64().unwrap() >= 1, "{summary}");
    let facts = check_run_dir(&run_dir, STOP_RUNS);
    check_summary(&summary, &facts);
}

#[test]
fn a_killed_supervisor_leaves_no_orphans_and_the_mission_resumes() {
    let d = TempDir::new("resume");
    let run_dir = d.path().join("run");
    let runs = 12;
    let mut up = spawn_up(&run_dir, runs, 5);
    // Kill `rover up` itself mid-mission.
    assert!(wait_until(Duration::from_secs(60), || {
        std::fs::metadata(run_dir.join("journal"))
            .map(|m| m.len() > 3000)
            .unwrap_or(false)
    }));
    signal(up.id(), "KILL");
    let _ = up.wait();
    let killed_at = Instant::now();
    assert!(
        wait_until(Duration::from_secs(10), || set_members(&run_dir).is_empty()),
        "orphans after the supervisor was killed: {:?}",
        set_members(&run_dir)
    );
    eprintln!(
        "set gone {:?} after the supervisor kill",
        killed_at.elapsed()
    );
    let before =
        rover_journal::Journal::<rover_executive::record::Record>::read(&run_dir.join("journal"))
            .unwrap()
            .records
            .len();
    // `rover up --resume`: the executive continues from its journal, with the run's
    // own options (run.json).
    let up = Command::new(rover())
        .args(["up", "--json", "--timeout-s", "240", "--resume"])
        .arg(&run_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn rover up --resume");
    let summary = finish(up, &run_dir);
    let facts = check_run_dir(&run_dir, runs);
    assert!(facts.records > before);
    check_summary(&summary, &facts);
}
