//! The supervisor against purpose-made misbehaving roles (item 1 and 6):
//! restart with backoff, budget exhaustion, hang detection (endless loop, SIGSTOP),
//! announced quiet periods, external kills, iceoryx2 cleanup of dead nodes, stop, and
//! no orphans after the supervisor itself is SIGKILLed.
//!
//! Timing: only generous liveness deadlines; backoffs are checked from the
//! supervisor's own events, never by the clock.

mod programs;

use std::time::Duration;

use programs::*;

const LIVENESS: Duration = Duration::from_secs(30);

#[test]
fn a_crashing_role_is_restarted_with_exponential_backoff() {
    let d = TempDir::new("backoff");
    let mut s = Supervised::start(
        d.path(),
        &["fault-crash --after-ms 0 --code 3"],
        &[
            "--initial-backoff-ms",
            "20",
            "--max-backoff-ms",
            "160",
            "--stable-after-ms",
            "60000",
            "--budget",
            "100",
            "--window-ms",
            "60000",
        ],
    );
    let mut afters = Vec::new();
    for n in 1..=6u64 {
        let e = s
            .wait_event(LIVENESS, |e| e["event"] == "restarted")
            .unwrap_or_else(|| panic!("restart {n} missing: {:?}", s.seen));
        assert_eq!(e["attempt"], n);
        afters.push(e["after_ms"].as_u64().unwrap());
    }
    assert_eq!(afters, vec![20, 40, 80, 160, 160, 160]);
    // Every death before a restart was reported, with the role's own exit code.
    let exits: Vec<_> = s.seen.iter().filter(|e| e["event"] == "exited").collect();
    assert!(exits.len() >= 6);
    assert!(exits.iter().all(|e| e["cause"] == "Exited(3)"), "{exits:?}");
    let summary = s.stop();
    assert!(summary["restarts"].as_u64().unwrap() >= 6);
    assert!(summary["crashes"].as_u64().unwrap() >= 6);
    assert_eq!(summary["gave_up"], false);
    // The log is appended across restarts: one start banner per start.
    let log = std::fs::read_to_string(d.path().join("logs/fault-crash.log")).unwrap();
    let banners = log
        .matches("rover supervisor: starting `fault-crash")
        .count();
    assert!(banners >= 7, "{banners} banners in\n{log}");
    assert!(log.contains("crashing now (code 3)"));
}

#[test]
fn budget_exhaustion_gives_up_and_the_rest_of_the_set_keeps_running() {
    let d = TempDir::new("budget");
    let mut s = Supervised::start(
        d.path(),
        &["fault-crash --after-ms 0 --abort", "fault-sleep"],
        &[
            "--initial-backoff-ms",
            "5",
            "--budget",
            "3",
            "--window-ms",
            "60000",
        ],
    );
    let e = s
        .wait_event(LIVENESS, |e| e["event"] == "gave_up")
        .expect("no gave_up");
    assert_eq!(e["role"], "fault-crash");
    assert_eq!(e["failures"], 4);
    assert_eq!(s.count("restarted"), 3, "{:?}", s.seen);
    // SIGABRT is a crash (counted), reported as such.
    assert!(s
        .seen
        .iter()
        .filter(|e| e["event"] == "exited")
        .all(|e| e["cause"] == format!("Signaled({})", 6)));
    // Nothing restarts it afterwards; the other role is untouched.
    assert!(s
        .wait_event(Duration::from_millis(500), |e| e["event"] == "restarted")
        .is_none());
    assert_eq!(set_members(d.path()).len(), 1);
    let summary = s.stop();
    assert_eq!(summary["gave_up"], true);
    assert_eq!(summary["restarts"], 3);
}

#[test]
fn a_role_that_crashes_a_few_times_then_behaves_stays_up() {
    let d = TempDir::new("recover");
    let count = d.path().join("starts");
    let role = format!(
        "fault-crash --after-ms 0 --code 9 --times 3 --count-file {}",
        count.display()
    );
    let mut s = Supervised::start(d.path(), &[role.as_str()], &["--initial-backoff-ms", "5"]);
    for _ in 0..3 {
        s.wait_event(LIVENESS, |e| e["event"] == "restarted")
            .expect("restart missing");
    }
    // The 4th start behaves: it is still running after a while, no further restart.
    assert!(s
        .wait_event(Duration::from_millis(700), |e| e["event"] == "restarted")
        .is_none());
    assert_eq!(set_members(d.path()).len(), 1);
    let summary = s.stop();
    assert_eq!(summary["restarts"], 3);
    assert_eq!(std::fs::read_to_string(&count).unwrap().trim(), "4");
    // Its recovery was observed through its first heartbeat after the restart.
    assert!(!summary["recovery_us"].as_array().unwrap().is_empty());
}

#[test]
fn an_endless_loop_is_detected_by_the_heartbeat_and_restarted() {
    let d = TempDir::new("spin");
    let mut s = Supervised::start(
        d.path(),
        &["fault-hang --after-ms 100 --mode spin"],
        &["--hang-deadline-ms", "400"],
    );
    let first = s.seen[0]["pids"][0][1].as_u64().unwrap();
    let hang = s
        .wait_event(LIVENESS, |e| e["event"] == "hang")
        .expect("hang not detected");
    assert_eq!(hang["pid"], first);
    // Detection needs silence strictly over the deadline; the event rounds it down to
    // whole milliseconds, so 400.3 ms reads as 400.
    assert!(hang["silent_ms"].as_u64().unwrap() >= 400);
    let exit = s.wait_event(LIVENESS, |e| e["event"] == "exited").unwrap();
    assert_eq!(exit["cause"], "Hung");
    let restart = s
        .wait_event(LIVENESS, |e| e["event"] == "restarted")
        .unwrap();
    assert_ne!(restart["pid"], first);
    assert!(!pid_alive(first as u32));
    let summary = s.stop();
    assert!(summary["hangs"].as_u64().unwrap() >= 1);
}

#[test]
fn a_sigstopped_role_is_detected_killed_and_restarted() {
    let d = TempDir::new("sigstop");
    let mut s = Supervised::start(d.path(), &["fault-sleep"], &["--hang-deadline-ms", "500"]);
    let first = s.seen[0]["pids"][0][1].as_u64().unwrap() as u32;
    // Let it beat (arms the detection), then freeze it.
    assert!(wait_until(LIVENESS, || d
        .path()
        .join("heartbeat/fault-sleep")
        .exists()));
    std::thread::sleep(Duration::from_millis(100));
    signal(first, "STOP");
    let hang = s
        .wait_event(LIVENESS, |e| e["event"] == "hang")
        .expect("SIGSTOP hang not detected");
    assert_eq!(hang["pid"], first);
    let restart = s
        .wait_event(LIVENESS, |e| e["event"] == "restarted")
        .unwrap();
    let second = restart["pid"].as_u64().unwrap() as u32;
    assert_ne!(second, first);
    assert!(wait_until(LIVENESS, || !pid_alive(first)));
    assert!(pid_alive(second));
    s.stop();
}

#[test]
fn an_announced_quiet_period_is_not_a_hang() {
    let d = TempDir::new("quiet");
    // Silent 2.5 s after announcing it, against a 1 s deadline: without the
    // announcement this is a hang (see the SIGSTOP test), with it it is not.
    let mut s = Supervised::start(
        d.path(),
        &["fault-sleep --quiet-ms 2500 --quiet-after-ms 100"],
        &["--hang-deadline-ms", "1000"],
    );
    let log = d.path().join("logs/fault-sleep.log");
    assert!(wait_until(LIVENESS, || std::fs::read_to_string(&log)
        .map(|l| l.contains("announcing quiet"))
        .unwrap_or(false)));
    std::thread::sleep(Duration::from_millis(3000));
    let summary = s.stop();
    assert_eq!(s.count("hang"), 0, "{:?}", s.seen);
    assert_eq!(summary["restarts"], 0);
}

#[test]
fn outside_sigkills_are_restarted_without_charging_the_budget() {
    let d = TempDir::new("extkill");
    let mut s = Supervised::start(d.path(), &["fault-sleep"], &["--budget", "1"]);
    let mut pid = s.seen[0]["pids"][0][1].as_u64().unwrap() as u32;
    for round in 0..4 {
        signal(pid, "KILL");
        let exit = s
            .wait_event(LIVENESS, |e| e["event"] == "exited")
            .unwrap_or_else(|| panic!("round {round}: no exit"));
        assert_eq!(exit["cause"], "Killed");
        assert_eq!(exit["pid"], pid);
        let r = s
            .wait_event(LIVENESS, |e| e["event"] == "restarted")
            .unwrap_or_else(|| panic!("round {round}: no restart"));
        pid = r["pid"].as_u64().unwrap() as u32;
    }
    let summary = s.stop();
    assert_eq!(summary["kills"], 4);
    assert_eq!(summary["restarts"], 4);
    assert_eq!(summary["gave_up"], false);
}

#[test]
fn dead_iceoryx2_nodes_are_cleaned_before_the_restart() {
    use iceoryx2::node::NodeView;
    use iceoryx2::prelude::*;
    let d = TempDir::new("iox");
    let name = format!("fault-node-{}", std::process::id());
    let role = format!("fault-sleep --node {name}");
    let mut s = Supervised::start(d.path(), &[role.as_str()], &[]);
    let pid = s.seen[0]["pids"][0][1].as_u64().unwrap() as u32;
    let count = |want_dead: bool| {
        let mut n = 0;
        let config = rover_transport::ipc_config().unwrap();
        Node::<rover_transport::IpcService>::list(config, |st| {
            let (dead, details) = match &st {
                NodeState::Alive(v) => (false, v.details().clone()),
                NodeState::Dead(v) => (true, v.details().clone()),
                _ => return CallbackProgression::Continue,
            };
            if dead == want_dead && details.map(|d| d.name().as_str() == name).unwrap_or(false) {
                n += 1;
            }
            CallbackProgression::Continue
        })
        .unwrap();
        n
    };
    assert!(
        wait_until(LIVENESS, || count(false) == 1),
        "node never came up"
    );
    signal(pid, "KILL");
    s.wait_event(LIVENESS, |e| e["event"] == "restarted")
        .expect("no restart");
    // The new incarnation's node is alive and the dead one is gone.
    assert!(wait_until(LIVENESS, || count(false) == 1));
    assert_eq!(count(true), 0, "the dead node was not cleaned");
    let summary = s.stop();
    assert!(summary["nodes_cleaned"].as_u64().unwrap() >= 1);
}

#[test]
fn stop_ends_every_child_even_one_that_ignores_sigterm() {
    let d = TempDir::new("stop");
    let mut s = Supervised::start(
        d.path(),
        &[
            "fault-sleep",
            "fault-sleep --ignore-term",
            "fault-hang --mode sleep",
        ],
        &["--grace-ms", "300", "--hang-deadline-ms", "0"],
    );
    assert!(wait_until(LIVENESS, || set_members(d.path()).len() == 3));
    s.stop();
    assert!(
        wait_until(Duration::from_secs(5), || set_members(d.path()).is_empty()),
        "left: {:?}",
        set_members(d.path())
    );
    // The one that handled SIGTERM said so in its log.
    let log = std::fs::read_to_string(d.path().join("logs/fault-sleep.log")).unwrap();
    assert!(log.contains("stopping on request"), "{log}");
}

fn sigkill_supervisor_leaves_no_orphans(env: &[(&str, &str)]) {
    let d = TempDir::new("orphans");
    let mut s = Supervised::start_env(
        d.path(),
        &[
            "fault-sleep",
            "fault-sleep --ignore-term",
            "fault-hang --mode sleep",
        ],
        &["--hang-deadline-ms", "0"],
        env,
    );
    assert!(wait_until(LIVENESS, || set_members(d.path()).len() == 3));
    // A stopped child too: it cannot run a watch thread, only the kernel can end it.
    let stopped = s.seen[0]["pids"][0][1].as_u64().unwrap() as u32;
    if env.is_empty() {
        signal(stopped, "STOP");
    }
    signal(s.pid(), "KILL");
    let _ = s.child.wait();
    assert!(
        wait_until(Duration::from_secs(10), || set_members(d.path()).is_empty()),
        "orphans left: {:?}",
        set_members(d.path())
    );
}

#[test]
fn a_sigkilled_supervisor_leaves_no_orphans() {
    sigkill_supervisor_leaves_no_orphans(&[]);
}

#[test]
fn the_parent_watch_alone_ends_orphans_without_the_death_signal() {
    sigkill_supervisor_leaves_no_orphans(&[("ROVER_TEST_NO_PDEATHSIG", "1")]);
}
