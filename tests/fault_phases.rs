//! Kills aimed at phases: each process kind SIGKILLed exactly before,
//! during and after a decision, a command and a library refresh. The role is paused
//! at a named point by the test hook (`ROVER_TEST_PAUSE=role:point:n`, see
//! model/src/testhook.rs), which writes a marker file with its pid; the test then
//! SIGKILLs that pid. Each test asserts completion, the journal invariants (every
//! plan step exactly once, resources never negative), the reward accounting, and
//! at-most-once execution at the sim (every command id executed once, each step got
//! the outcome of its own command).

mod programs;

use std::path::Path;

use programs::journal_check::{check_run_dir, check_sim_journal, check_summary, log_lines};
use programs::up::{finish, spawn_new, UP_DEADLINE};
use programs::*;

const RUNS: u64 = 4;

/// Pid written in the hook's marker file, once it is there and complete.
fn paused_pid(run_dir: &Path, role: &str, point: &str) -> u32 {
    let marker = rover_model::testhook::marker(run_dir, role, point);
    let mut pid = None;
    assert!(
        wait_until(UP_DEADLINE, || {
            pid = std::fs::read_to_string(&marker)
                .ok()
                .and_then(|s| s.trim().parse::<u32>().ok());
            pid.is_some()
        }),
        "{role} never reached `{point}`"
    );
    pid.unwrap()
}

/// Run a mission with `role` paused at the `nth` `point`, SIGKILL it there; returns
/// the summary after checking every invariant.
fn kill_at(role: &str, point: &str, nth: u32) -> (serde_json::Value, TempDir) {
    let d = TempDir::new(&format!("phase-{role}-{point}"));
    let run_dir = d.path().join("run");
    let spec = format!("{role}:{point}:{nth}");
    let up = spawn_new(
        &run_dir,
        RUNS,
        3,
        &[(rover_model::testhook::ENV, spec.as_str())],
    );
    let pid = paused_pid(&run_dir, role, point);
    assert!(
        set_members(&run_dir).contains(&pid),
        "the paused pid {pid} is not a member of the set"
    );
    signal(pid, "KILL");
    let summary = finish(up, &run_dir);
    assert!(summary["kills"].as_u64().unwrap() >= 1, "{summary}");
    assert!(
        summary["restarts_by_role"][role].as_u64().unwrap() >= 1,
        "{summary}"
    );
    let facts = check_run_dir(&run_dir, RUNS);
    check_summary(&summary, &facts);
    check_sim_journal(&run_dir);
    assert_eq!(log_lines(&run_dir, role, "rover test hook"), 1);
    (summary, d)
}

/// The number in `... N <what>` of the executive's last "executive done" line.
fn executive_done_count(run_dir: &Path, what: &str) -> u64 {
    let log = std::fs::read_to_string(run_dir.join("logs/executive.log")).unwrap();
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains("executive done"))
        .expect("executive done line");
    let before = line.split(what).next().unwrap();
    before
        .split_whitespace()
        .last()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count of {what} in {line}"))
}

// ---- the executive ----

#[test]
fn executive_killed_before_a_decision() {
    kill_at("executive", "before-decision", 6);
}

#[test]
fn executive_killed_after_a_decision_before_its_command() {
    // The command is journaled but not sent: the restarted executive sends it.
    let (_, d) = kill_at("executive", "commanded", 6);
    assert!(log_lines(&d.path().join("run"), "executive", "re-sending command") >= 1);
}

#[test]
fn executive_killed_with_its_command_in_flight() {
    let (_, d) = kill_at("executive", "sent", 6);
    assert!(log_lines(&d.path().join("run"), "executive", "re-sending command") >= 1);
}

#[test]
fn executive_killed_after_the_outcome_before_journaling_it() {
    // The sim executed the command; the restarted executive re-sends it and the sim
    // answers the repeat with its recorded outcome (executed once: check_sim_journal).
    let (_, d) = kill_at("executive", "outcome", 6);
    let run_dir = d.path().join("run");
    assert!(log_lines(&run_dir, "sim", "is a repeat") >= 1);
}

#[test]
fn executive_killed_at_the_end_of_an_activity_and_of_an_episode() {
    kill_at("executive", "activity-done", 3);
    kill_at("executive", "episode-end", 2);
}

// ---- the controller ----

#[test]
fn controller_killed_during_a_decision() {
    // Mid-mission (the first requests can be the executive's start-up probes, which
    // just retry). While it is paused the executive decides by fallback past its
    // deadline; how many such decisions there are depends on timing, so it is only
    // printed.
    let (summary, _) = kill_at("controller", "decision", 30);
    eprintln!("fallback decisions: {}", summary["fallback_decisions"]);
}

#[test]
fn controller_killed_while_taking_in_a_library() {
    kill_at("controller", "library", 1);
}

// ---- the compiler (library refresh) ----

#[test]
fn compiler_killed_before_publishing_its_library() {
    kill_at("compiler", "before-publish", 1);
}

#[test]
fn compiler_killed_right_after_publishing_its_library() {
    kill_at("compiler", "published", 1);
}

// ---- the sim (commands in flight re-sent, answered once) ----

#[test]
fn sim_killed_with_a_command_in_flight_executes_it_once_after_restart() {
    // Received, not executed: the executive re-sends it to the restarted sim.
    let (_, d) = kill_at("sim", "received", 6);
    let run_dir = d.path().join("run");
    assert!(executive_done_count(&run_dir, "command resends") >= 1);
}

#[test]
fn sim_killed_after_executing_before_answering_answers_the_repeat_once() {
    // Executed and journaled by the sim, outcome not sent: the restarted sim answers
    // the re-sent command from its journal instead of executing it again.
    let (_, d) = kill_at("sim", "executed", 6);
    let run_dir = d.path().join("run");
    assert!(executive_done_count(&run_dir, "command resends") >= 1);
    assert!(log_lines(&run_dir, "sim", "is a repeat") >= 1);
}

#[test]
fn a_hook_that_fires_is_not_armed_again_in_the_restarted_process() {
    // (the marker file): the test above relies on it; here it is explicit.
    let (summary, d) = kill_at("sim", "received", 2);
    let run_dir = d.path().join("run");
    assert_eq!(
        summary["restarts_by_role"]["sim"].as_u64(),
        Some(1),
        "{summary}"
    );
    assert!(rover_model::testhook::marker(&run_dir, "sim", "received").is_file());
}
