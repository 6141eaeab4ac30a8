//! What an adversarial test of the process set broke, each case the way a hostile
//! operator or local user would try it: the set's IPC objects are private to its user,
//! a full output is an error and never a panic (and a role whose log cannot be written
//! keeps deciding), `rover journal` reports what a journal holds, and `--resume`
//! refuses a run whose `run.json` changed.

mod e2e_common;
mod programs;

use std::io::Read;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use e2e_common::role_pids;
use programs::up::{finish, spawn_new, wait_journal};
use programs::*;
use rover_executive::record::Record;
use rover_journal::{Journal, HEADER_LEN};

const MISSION: &str = "missions/risky.toml";

fn mission() -> String {
    format!("{}/{MISSION}", env!("CARGO_MANIFEST_DIR"))
}

fn run(args: &[&str]) -> Output {
    Command::new(rover())
        .args(args)
        .output()
        .expect("run rover")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// The files a process has mapped or open that are IPC objects: shared memory in
/// `/dev/shm` and anything under the private directory of the sets.
fn ipc_files_of(pid: u32, out: &mut Vec<PathBuf>) {
    let private = rover_transport::ipc_dir();
    let keep = |p: &Path| p.starts_with("/dev/shm") || p.starts_with(&private);
    if let Ok(maps) = std::fs::read_to_string(format!("/proc/{pid}/maps")) {
        for line in maps.lines() {
            if let Some(i) = line.find('/') {
                let p = PathBuf::from(line[i..].trim_end_matches(" (deleted)"));
                if keep(&p) {
                    out.push(p);
                }
            }
        }
    }
    if let Ok(fds) = std::fs::read_dir(format!("/proc/{pid}/fd")) {
        for fd in fds.flatten() {
            if let Ok(p) = std::fs::read_link(fd.path()) {
                if keep(&p) {
                    out.push(p);
                }
            }
        }
    }
}

/// Every file and directory under `dir`, `dir` included.
fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    out.push(dir.to_path_buf());
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            match e.file_type() {
                Ok(t) if t.is_dir() => walk(&e.path(), out),
                _ => out.push(e.path()),
            }
        }
    }
}

/// As user `nobody`: which of `paths` it could open for writing (`W`), read (`R`),
/// or, for a directory, list or create a file in (`L`, `C`). Nothing is written: an
/// open for writing that succeeds is the hole (16 bytes through it stopped every set),
/// and writing them would break every other set of this user.
fn probe_as_nobody(paths: &[PathBuf]) -> String {
    let script = r#"
for f in "$@"; do
  if [ -d "$f" ]; then
    ls "$f" >/dev/null 2>&1 && echo "L $f"
    ( : > "$f/.nobody-was-here" ) 2>/dev/null && { echo "C $f"; rm -f "$f/.nobody-was-here"; }
  else
    ( : 1<>"$f" ) 2>/dev/null && echo "W $f"
    ( : <"$f" ) 2>/dev/null && echo "R $f"
  fi
done
echo probed"#;
    let out = Command::new("/bin/sh")
        .arg("-c")
        .arg(script)
        .arg("sh")
        .args(paths)
        .uid(65534)
        .gid(65534)
        .current_dir("/")
        .output()
        .expect("run sh as nobody");
    let s = text(&out.stdout);
    assert!(
        s.contains("probed"),
        "the probe did not run: {}",
        text(&out.stderr)
    );
    s.replace("probed", "").trim().to_string()
}

/// No other user can write (or read) any IPC object of a running set: not the shared
/// memory its processes map, not iceoryx2's registrations, not the global management
/// segment whose corruption stopped every later `rover up`. And a second set still
/// starts after the attempt.
#[test]
fn no_other_user_can_touch_the_ipc_objects_of_a_set() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: needs root to act as another user");
        return;
    }
    let d = TempDir::new("ipc-private");
    let run_dir = d.path().join("run");
    let mut up = spawn_new(&run_dir, 100_000, 1, &[]);
    assert!(wait_journal(&run_dir, 2000), "the set did not start");
    let mut paths = Vec::new();
    for role in ["executive", "controller", "sim", "compiler"] {
        let pids = role_pids(&run_dir, role);
        assert!(!pids.is_empty(), "no {role} process");
        for pid in pids {
            ipc_files_of(pid, &mut paths);
        }
    }
    let shm = paths.iter().filter(|p| p.starts_with("/dev/shm")).count();
    assert!(shm > 0, "the set maps no shared memory? {paths:?}");
    walk(&rover_transport::ipc_dir(), &mut paths);
    paths.sort();
    paths.dedup();
    let holes = probe_as_nobody(&paths);
    signal(up.id(), "TERM");
    let _ = up.wait();
    assert!(
        holes.is_empty(),
        "user nobody could reach IPC objects of the set:\n{holes}"
    );
    // A second set starts and finishes after the attempt.
    let again = d.path().join("again");
    let summary = finish(spawn_new(&again, 2, 1, &[]), &again);
    assert_eq!(summary["runs"], 2, "{summary}");
}

/// `rover ARGS` with stdout and/or stderr on /dev/full (a full disk).
fn run_full(args: &[&str], stdout_full: bool, stderr_full: bool) -> (Option<i32>, String) {
    let full = || Stdio::from(std::fs::File::create("/dev/full").unwrap());
    let mut c = Command::new(rover());
    c.args(args);
    c.stdout(if stdout_full { full() } else { Stdio::null() });
    c.stderr(if stderr_full { full() } else { Stdio::piped() });
    let mut child = c.spawn().unwrap();
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        e.read_to_string(&mut err).unwrap();
    }
    (child.wait().unwrap().code(), err)
}

/// An output that cannot be written is a runtime failure (exit 2) with one error line,
/// never a panic (exit 101 and a backtrace).
#[test]
fn a_full_output_is_an_error_not_a_panic() {
    let m = mission();
    for args in [
        vec!["check", m.as_str()],
        vec!["check", m.as_str(), "--json"],
        vec!["solve", m.as_str(), "--json"],
        vec!["evaluate", m.as_str(), "--controller", "greedy"],
        vec!["--help"],
    ] {
        let (code, err) = run_full(&args, true, false);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        if args[0] != "--help" {
            assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
            assert!(err.contains("cannot write the output"), "{args:?}: {err}");
        }
    }
    // The error line itself cannot be written: still exit 2, not 101.
    let (code, _) = run_full(&["check", "/nonexistent/mission.toml"], false, true);
    assert_eq!(code, Some(2));
    // The same error with a working stderr: a user error.
    let (code, err) = run_full(&["check", "/nonexistent/mission.toml"], false, false);
    assert_eq!(code, Some(1), "{err}");
    // `rover up --json` with a full stdout: the set ran, the summary is on disk, and
    // the exit says the output failed.
    let d = TempDir::new("up-full");
    let run_dir = d.path().join("run");
    let rd = run_dir.display().to_string();
    let (code, err) = run_full(
        &["up", &m, "--runs", "2", "--json", "--run-dir", &rd],
        true,
        false,
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains("cannot write the output"), "{err}");
    assert!(run_dir.join("summary.json").is_file());
}

/// A tmpfs mounted on `dir` and filled up (unmounted on drop).
struct FullDisk(PathBuf);

impl FullDisk {
    fn mount(dir: &Path) -> Option<FullDisk> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
            .arg(dir)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            return None;
        }
        let disk = FullDisk(dir.to_path_buf());
        // Fill it: the write stops at ENOSPC.
        let _ = std::fs::write(dir.join("filler"), vec![0u8; 128 * 1024]);
        Some(disk)
    }
}

impl Drop for FullDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Every role's log on a full disk: the set still runs the mission to the end (the
/// log writer drops lines instead of panicking).
#[test]
fn roles_whose_log_disk_is_full_keep_deciding() {
    let d = TempDir::new("log-full");
    let run_dir = d.path().join("run");
    let Some(_disk) = FullDisk::mount(&run_dir.join("logs")) else {
        eprintln!("skipped: cannot mount a tmpfs here");
        return;
    };
    assert!(
        std::fs::write(run_dir.join("logs").join("probe"), b"x").is_err(),
        "the log disk is not full"
    );
    let summary = finish(
        spawn_new(&run_dir, 3, 1, &[("RUST_LOG", "debug")]),
        &run_dir,
    );
    assert_eq!(summary["runs"], 3, "{summary}");
    assert_eq!(
        summary["restarts"], 0,
        "a role died over its log: {summary}"
    );
    let records = Journal::<Record>::read(&run_dir.join("journal")).unwrap();
    let steps = records
        .records
        .iter()
        .filter(|r| matches!(r, Record::Step(_)))
        .count();
    assert_eq!(
        Some(steps as u64),
        summary["decisions"].as_u64(),
        "{summary}"
    );
    assert!(steps > 0);
}

fn journal_json(arg: &Path) -> serde_json::Value {
    let out = run(&["journal", &arg.display().to_string(), "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// End offsets of the records of journal bytes, read by hand from the documented
/// layout (length u32, crc u32, payload), independently of the journal code.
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

/// `rover journal` on a real run directory agrees with the run's summary and with the
/// file read by hand; on a damaged journal it gives the last good offset.
#[test]
fn rover_journal_reports_a_run_and_a_damaged_journal() {
    let d = TempDir::new("journal-cmd");
    let run_dir = d.path().join("run");
    let summary = finish(spawn_new(&run_dir, 3, 2, &[]), &run_dir);
    let j = journal_json(&run_dir);
    let jpath = run_dir.join("journal");
    let bytes = std::fs::read(&jpath).unwrap();
    let ends = record_ends(&bytes);
    assert_eq!(j["bytes"].as_u64(), Some(bytes.len() as u64));
    assert_eq!(j["last_good_offset"].as_u64(), Some(bytes.len() as u64));
    assert_eq!(*ends.last().unwrap(), bytes.len() as u64);
    let total: u64 = j["records"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(total, ends.len() as u64, "{j}");
    assert_eq!(j["records"]["start"], 1, "{j}");
    assert_eq!(j["records"]["episode_end"], 3, "{j}");
    assert_eq!(j["episodes"], 3, "{j}");
    assert_eq!(j["steps"], summary["decisions"], "{j} {summary}");
    assert_eq!(j["duplicates"], 0, "{j}");
    assert_eq!(j["damage"], serde_json::Value::Null, "{j}");

    // A bit flipped in the payload of the record in the middle: everything from that
    // record on is bad, and the last good offset is where it starts.
    let k = ends.len() / 2;
    let mut flipped = bytes.clone();
    flipped[ends[k - 1] as usize + 9] ^= 0x10;
    let broken = d.path().join("flipped.journal");
    std::fs::write(&broken, &flipped).unwrap();
    let j = journal_json(&broken);
    assert_eq!(j["last_good_offset"].as_u64(), Some(ends[k - 1]), "{j}");
    assert_eq!(
        j["truncated_bytes"].as_u64(),
        Some(bytes.len() as u64 - ends[k - 1]),
        "{j}"
    );
    assert!(j["damage"].as_str().is_some(), "{j}");
    // A torn tail: half of the last record.
    let torn = d.path().join("torn.journal");
    let cut = ends[ends.len() - 2] as usize + 5;
    std::fs::write(&torn, &bytes[..cut]).unwrap();
    let j = journal_json(&torn);
    assert_eq!(j["last_good_offset"].as_u64(), Some(ends[ends.len() - 2]));
    assert_eq!(j["bytes"].as_u64(), Some(cut as u64));
    // The human form says the same, and the file is untouched.
    let out = run(&["journal", &torn.display().to_string()]);
    assert!(out.status.success());
    let human = text(&out.stdout);
    assert!(human.contains("damaged"), "{human}");
    assert!(human.contains(&format!("last good offset  {}", ends[ends.len() - 2])));
    assert_eq!(std::fs::metadata(&torn).unwrap().len(), cut as u64);
    // Not a journal, no run directory: one error line, exit 1.
    let junk = d.path().join("junk");
    std::fs::write(&junk, b"not a journal at all").unwrap();
    for bad in [junk, d.path().join("missing"), d.path().to_path_buf()] {
        let out = run(&["journal", &bad.display().to_string(), "--json"]);
        assert_eq!(out.status.code(), Some(1), "{}", bad.display());
        assert_eq!(
            text(&out.stderr).lines().count(),
            1,
            "{}",
            text(&out.stderr)
        );
        assert!(out.stdout.is_empty());
    }
}

/// `--resume` refuses a run whose `run.json` was changed after it started (it used
/// the changed seed silently), and resumes the same file untouched.
#[test]
fn resume_refuses_a_changed_run_json() {
    let d = TempDir::new("runjson");
    let run_dir = d.path().join("run");
    let mut up = spawn_new(&run_dir, 200, 3, &[]);
    assert!(wait_journal(&run_dir, 3000), "the mission did not start");
    signal(up.id(), "KILL");
    let _ = up.wait();
    assert!(wait_until(Duration::from_secs(20), || set_members(
        &run_dir
    )
    .is_empty()));
    let opts = run_dir.join("run.json");
    let original = std::fs::read_to_string(&opts).unwrap();
    assert!(original.contains("\"seed\": 3"), "{original}");
    std::fs::write(&opts, original.replace("\"seed\": 3", "\"seed\": 4")).unwrap();
    let rd = run_dir.display().to_string();
    let out = run(&["up", "--resume", &rd, "--json"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(err.contains("run.json changed"), "{err}");
    assert_eq!(
        err.lines().filter(|l| l.contains("error")).count(),
        1,
        "{err}"
    );
    // Put back, it resumes and finishes the run.
    std::fs::write(&opts, &original).unwrap();
    let summary = finish(
        programs::up::spawn(&run_dir, &["--resume", &rd], &[]),
        &run_dir,
    );
    assert_eq!(summary["resumed"], true, "{summary}");
    assert_eq!(summary["runs"], 200, "{summary}");
}

/// `risky.toml` with `extra` more plan entries of its `drive` activity.
fn longer_plan(dir: &Path, extra: usize) -> PathBuf {
    let mut text = std::fs::read_to_string(mission()).unwrap();
    for _ in 0..extra {
        text.push_str("\n[[plan]]\nactivity = \"drive\"\n");
    }
    let p = dir.join(format!("plan-{extra}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// Input a role would refuse is refused by `rover check` and `rover up` alike, with
/// one clear line and exit 1, before any role starts (no run directory written); the
/// limits on input and state-space size are checked before anything is allocated.
#[test]
fn bad_input_is_refused_before_any_role_starts() {
    let d = TempDir::new("refused");
    let refused = |args: &[&str], needle: &str| {
        let out = run(args);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(
            err.lines().filter(|l| l.contains("error")).count(),
            1,
            "{args:?}: {err}"
        );
        err
    };
    let rd = d.path().join("run");
    let rds = rd.display().to_string();
    // A plan longer than the process set runs: `check` and `up` agree.
    let long = longer_plan(d.path(), 1100).display().to_string();
    refused(&["check", &long], "more than the 1024");
    refused(&["up", &long, "--run-dir", &rds], "more than the 1024");
    assert!(
        !rd.exists(),
        "rover up wrote a run directory for a refused plan"
    );
    // A week of ~100 activities a day passes.
    let week = longer_plan(d.path(), 700 - 12).display().to_string();
    assert!(run(&["check", &week]).status.success());
    // A garbage region store: the compiler's own message, before any role starts.
    let junk = d.path().join("junk.store");
    std::fs::write(&junk, vec![7u8; 4096]).unwrap();
    let m = mission();
    let js = junk.display().to_string();
    refused(
        &[
            "up",
            &m,
            "--policy",
            "regions:4",
            "--store",
            &js,
            "--run-dir",
            &rds,
        ],
        "not a library store",
    );
    assert!(!rd.exists());
    // Options that cannot work.
    refused(
        &["up", &m, "--deadline-us", "0", "--run-dir", &rds],
        "deadline-us",
    );
    refused(
        &["up", &m, "--timeout-s", "0", "--run-dir", &rds],
        "timeout-s",
    );
    assert!(!rd.exists());
    // A file past the size limit (sparse: nothing is written) is refused unread.
    let big = d.path().join("big.toml");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(rover_model::mission::limits::MAX_MISSION_BYTES + 1)
        .unwrap();
    let bs = big.display().to_string();
    refused(&["check", &bs], "bytes a mission file may have");
    refused(
        &["up", &bs, "--run-dir", &rds],
        "bytes a mission file may have",
    );
    // A small file with a huge state space.
    let huge = d.path().join("huge.toml");
    let text = std::fs::read_to_string(mission()).unwrap().replacen(
        "initial = 4800",
        "initial = 4800000000000",
        1,
    );
    std::fs::write(&huge, text).unwrap();
    let hs = huge.display().to_string();
    refused(&["check", &hs], "states per level");
    refused(&["solve", &hs], "states per level");
    refused(&["up", &hs, "--run-dir", &rds], "states per level");
    assert!(!rd.exists());
}

/// `rover uplink` to a run directory whose set is not running says so at once (it
/// waited the whole --timeout-s for an executive that was not there).
#[test]
fn uplink_without_a_running_set_is_refused_at_once() {
    let d = TempDir::new("uplink-none");
    let run_dir = d.path().join("run");
    finish(spawn_new(&run_dir, 1, 1, &[]), &run_dir);
    let plan = d.path().join("plan.toml");
    std::fs::write(&plan, "[[plan]]\nactivity = \"drive\"\n").unwrap();
    let out = run(&[
        "uplink",
        &plan.display().to_string(),
        "--run-dir",
        &run_dir.display().to_string(),
        "--timeout-s",
        "5",
    ]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("no process set is running"), "{err}");
}
