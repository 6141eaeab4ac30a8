//! `rover up --resume RUN_DIR`: a SIGKILLed `rover up` leaves no process
//! behind and its mission is resumed from the journal with the run's own options;
//! a corrupted or truncated journal is recovered up to its last good record (and the
//! log and summary say so); a run directory that cannot be resumed is refused with
//! one clear error.

mod programs;

use std::path::Path;
use std::time::Duration;

use programs::journal_check::{check_run_dir, check_sim_journal, check_summary, log_lines};
use programs::up::{finish, run_to_end, spawn, spawn_new, stderr, wait_journal};
use programs::*;
use rover_executive::record::Record;
use rover_journal::{Journal, HEADER_LEN};

const RUNS: u64 = 12;
const SEED: u64 = 5;

/// Start a run, SIGKILL `rover up` itself once the journal holds `bytes`, check that
/// no child outlives it. Returns the journal's records at the kill.
fn start_and_kill_up(run_dir: &Path, bytes: u64) -> usize {
    let mut up = spawn_new(run_dir, RUNS, SEED, &[]);
    assert!(wait_journal(run_dir, bytes), "the mission did not start");
    signal(up.id(), "KILL");
    let _ = up.wait();
    assert!(
        wait_until(Duration::from_secs(20), || set_members(run_dir).is_empty()),
        "children outlived the killed supervisor: {:?}",
        set_members(run_dir)
    );
    Journal::<Record>::read(&run_dir.join("journal"))
        .unwrap()
        .records
        .len()
}

fn resume(run_dir: &Path) -> serde_json::Value {
    let d = run_dir.display().to_string();
    let up = spawn(run_dir, &["--resume", &d], &[]);
    finish(up, run_dir)
}

#[test]
fn a_killed_rover_up_is_resumed_with_its_own_options() {
    let d = TempDir::new("resume-clean");
    let run_dir = d.path().join("run");
    let before = start_and_kill_up(&run_dir, 3000);
    let summary = resume(&run_dir);
    assert_eq!(summary["resumed"], true, "{summary}");
    // The run's options came from run.json: its 12 runs, not the default 1.
    assert_eq!(summary["runs"].as_u64(), Some(RUNS), "{summary}");
    let facts = check_run_dir(&run_dir, RUNS);
    assert!(facts.records > before);
    check_summary(&summary, &facts);
    check_sim_journal(&run_dir);
    // The resumed executive said where it continued.
    assert!(log_lines(&run_dir, "executive", "executive resumed from the journal") >= 1);
}

/// Damage the journal of a killed run at `at(len, ends)` and resume.
/// Returns the steps the sim executed again (commands in its journal that the
/// executive's does not hold), as the summary reported them.
fn damaged_resume(tag: &str, damage: impl Fn(&mut Vec<u8>, &[u64]), expect_reason: &str) -> u64 {
    let d = TempDir::new(tag);
    let run_dir = d.path().join("run");
    start_and_kill_up(&run_dir, 4000);
    let jpath = run_dir.join("journal");
    let mut bytes = std::fs::read(&jpath).unwrap();
    let ends = record_ends(&bytes);
    assert!(ends.len() > 10, "too few records to damage");
    damage(&mut bytes, &ends);
    std::fs::write(&jpath, &bytes).unwrap();
    let expect = Journal::<Record>::read(&jpath).unwrap();
    assert!(!expect.is_clean());
    let summary = resume(&run_dir);
    let rec = &summary["journal_recovery"];
    assert_eq!(
        rec["records"].as_u64(),
        Some(expect.records.len() as u64),
        "{summary}"
    );
    assert_eq!(
        rec["truncated_bytes"].as_u64(),
        Some(expect.truncated_bytes),
        "{summary}"
    );
    let reason = rec["reason"].as_str().unwrap_or_default();
    assert!(reason.contains(expect_reason), "{reason}");
    // Said in the logs: by `rover up` before starting, by the executive when it cut.
    assert!(
        stderr(&run_dir).contains("recovering up to the last good record"),
        "{}",
        stderr(&run_dir)
    );
    assert!(
        log_lines(
            &run_dir,
            "executive",
            "journal recovered up to the last good record"
        ) >= 1
    );
    let facts = check_run_dir(&run_dir, RUNS);
    check_summary(&summary, &facts);
    check_sim_journal(&run_dir);
    // The summary says whether the sim's journal and the executive's disagree, and by
    // how many commands: counted here from the two files.
    let sim = Journal::<rover_sim::Executed>::read(&run_dir.join(rover_sim::SIM_JOURNAL)).unwrap();
    let exec = Journal::<Record>::read(&jpath).unwrap();
    let known: std::collections::HashSet<u64> = exec
        .records
        .iter()
        .filter_map(|r| match r {
            Record::Commanded { command_id, .. } => Some(*command_id),
            Record::Step(s) => Some(s.command_id),
            _ => None,
        })
        .collect();
    let lost = sim
        .records
        .iter()
        .filter(|e| !known.contains(&e.command_id))
        .count() as u64;
    let agreement = &summary["sim_journal"];
    assert_eq!(agreement["re_executed"].as_u64(), Some(lost), "{summary}");
    assert_eq!(
        agreement["sim_commands"].as_u64(),
        Some(sim.records.len() as u64)
    );
    assert_eq!(agreement["agrees"], lost == 0, "{summary}");
    lost
}

/// End offsets of the records of journal bytes (header excluded).
fn record_ends(bytes: &[u8]) -> Vec<u64> {
    let mut ends = Vec::new();
    let mut at = HEADER_LEN;
    while at + 8 <= bytes.len() {
        let len = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
        if at + 8 + len > bytes.len() {
            break;
        }
        at += 8 + len;
        ends.push(at as u64);
    }
    ends
}

#[test]
fn a_truncated_journal_is_resumed_from_its_last_good_record() {
    let _ = damaged_resume(
        "resume-torn",
        |b, ends| {
            // Cut in the middle of the last record: a torn write.
            let last_start = ends[ends.len() - 2] as usize;
            b.truncate(last_start + (b.len() - last_start) / 2);
        },
        "torn record",
    );
}

#[test]
fn a_corrupted_journal_is_resumed_from_the_record_before_the_damage() {
    let re_executed = damaged_resume(
        "resume-flip",
        |b, ends| {
            // Flip a bit in a record in the middle: everything from it on is lost,
            // and the steps in it are redone with fresh command ids.
            let k = ends.len() / 2;
            let at = ends[k] as usize + 9;
            b[at] ^= 0x10;
        },
        "checksum mismatch",
    );
    assert!(
        re_executed > 0,
        "half the journal lost, yet no step executed again"
    );
}

#[test]
fn resume_refuses_what_it_cannot_resume() {
    let d = TempDir::new("resume-refused");
    // No such directory.
    let missing = d.path().join("nope");
    let out = run_to_end(&["--resume", &missing.display().to_string()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no such run directory"), "{err}");
    // A directory without a journal.
    let empty = d.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = run_to_end(&["--resume", &empty.display().to_string()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("has no journal"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one clear line: {err}");

    // A finished run: resuming it with another mission is refused, and so is a fresh
    // start in its directory.
    let run_dir = d.path().join("run");
    let dir = run_dir.display().to_string();
    let summary = finish(spawn_new(&run_dir, 2, 1, &[]), &run_dir);
    assert_eq!(summary["runs"].as_u64(), Some(2));
    let other = concat!(env!("CARGO_MANIFEST_DIR"), "/missions/single-pru.toml");
    let out = run_to_end(&["--resume", &dir, other]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("it is a run of mission"), "{err}");
    let out = run_to_end(&["--run-dir", &dir, "--runs", "2"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--resume"), "{err}");
    // Options that would change the run cannot be given with --resume.
    let out = run_to_end(&["--resume", &dir, "--seed", "9"]);
    assert!(!out.status.success());
    // Resuming the finished run itself: nothing left to do, the same accounting.
    let same = finish(spawn(&run_dir, &["--resume", &dir], &[]), &run_dir);
    assert_eq!(same["runs"].as_u64(), Some(2));
    let facts = check_run_dir(&run_dir, 2);
    check_summary(&same, &facts);
}
