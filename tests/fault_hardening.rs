//! What an adversarial test of the process set broke, each fixed and held here:
//! a role that never reaches its main loop, iceoryx2 leftovers of killed processes
//! (services stuck in creation, node directories no monitor refers to), a cleanup
//! that blocks, `--resume` of a live run, the message of a role that keeps failing,
//! a short kill storm (the long ones: `rover soak --storm`), the restart backoff under
//! outside kills, a resumed run's first decisions, `--timeout-s` as a hard limit, and
//! children exiting after their supervisor's SIGKILL.
//!
//! Timing: only generous liveness deadlines, never a wall time asserted.

mod programs;

use std::os::unix::fs::PermissionsExt;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use programs::*;

const LIVENESS: Duration = Duration::from_secs(60);

#[test]
fn a_role_that_never_reaches_its_main_loop_exhausts_its_budget() {
    // Each life lasts 1.2 s and never beats (like a role whose service open fails
    // with HangsInCreation after iceoryx2's 1 s creation timeout): never more than
    // one failure in the 1 s window, so only counting failed starts in a row stops it.
    let d = TempDir::new("nostart");
    let mut s = Supervised::start(
        d.path(),
        &["fault-crash --after-ms 1200 --silent --code 4"],
        &[
            "--initial-backoff-ms",
            "5",
            "--budget",
            "3",
            "--window-ms",
            "1000",
        ],
    );
    let e = s
        .wait_event(LIVENESS, |e| e["event"] == "gave_up")
        .unwrap_or_else(|| panic!("never gave up on a role that never started: {:?}", s.seen));
    assert_eq!(e["role"], "fault-crash");
    let exits: Vec<_> = s.seen.iter().filter(|e| e["event"] == "exited").collect();
    assert_eq!(exits.len(), 4, "{exits:?}");
    assert!(exits.iter().all(|e| e["cause"] == "Exited(4)"), "{exits:?}");
    // Lives of over a second each: the sliding window alone would never have tripped.
    assert!(exits
        .iter()
        .all(|e| e["uptime_ms"].as_u64().unwrap() >= 1000));
    let summary = s.stop();
    assert_eq!(summary["gave_up"], true);
    assert_eq!(summary["restarts"], 3);
}

/// The iceoryx2 layout, as iceoryx2's own configuration says.
struct Layout {
    node_dir: PathBuf,
    service_dir: PathBuf,
    prefix: String,
    service_suffix: String,
    tag_suffix: String,
    monitor_suffix: String,
}

/// rover's own iceoryx2 configuration (its private directory), where the set's nodes
/// and services live and where the supervisor cleans.
fn rover_config() -> &'static Config {
    rover_transport::ipc_config().expect("rover's iceoryx2 configuration")
}

fn layout() -> Layout {
    layout_of(rover_config())
}

fn layout_of(config: &Config) -> Layout {
    let g = &config.global;
    Layout {
        node_dir: PathBuf::from(g.node_dir().to_string()),
        service_dir: PathBuf::from(g.service_dir().to_string()),
        prefix: g.prefix.to_string(),
        service_suffix: g.service.static_config_storage_suffix.to_string(),
        tag_suffix: g.node.service_tag_suffix.to_string(),
        monitor_suffix: g.node.monitor_suffix.to_string(),
    }
}

/// A private directory for the sets of one test (`ROVER_IPC_DIR`) and the iceoryx2
/// configuration of its processes: what the test plants there no other set sees.
fn private_ipc(d: &TempDir) -> (PathBuf, Config) {
    use std::os::unix::fs::DirBuilderExt;
    let dir = d.path().join("ipc");
    std::fs::DirBuilder::new().mode(0o700).create(&dir).unwrap();
    let mut config = rover_config().clone();
    let root = format!("{}/iceoryx2/", dir.display());
    config
        .global
        .set_root_path(&iceoryx2::prelude::Path::new(root.as_bytes()).unwrap());
    (dir, config)
}

/// A standalone `rover fault-sleep --node NAME` (not supervised, run with `env`) and
/// its node id, once iceoryx2 lists it alive under `config`.
fn node_holder_in(
    name: &str,
    config: &Config,
    env: &[(&str, &std::path::Path)],
) -> (std::process::Child, u128) {
    let child = Command::new(rover())
        .args(["fault-sleep", "--node", name])
        .envs(env.iter().copied())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn fault-sleep");
    let mut id = None;
    assert!(
        wait_until(LIVENESS, || {
            Node::<ipc::Service>::list(config, |st| {
                if let NodeState::Alive(v) = &st {
                    if v.details()
                        .as_ref()
                        .is_some_and(|d| d.name().as_str() == name)
                    {
                        id = Some(v.id().value());
                    }
                }
                CallbackProgression::Continue
            })
            .unwrap();
            id.is_some()
        }),
        "node {name} never came up"
    );
    (child, id.unwrap())
}

/// The static file of a service: created for real once to learn its name on disk
/// (`<prefix><hash>.service`), then removed with the service.
fn service_file(l: &Layout, service: &str) -> PathBuf {
    let node = NodeBuilder::new()
        .config(rover_config())
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(service).unwrap();
    let port = node
        .service_builder(&name)
        .event()
        .open_or_create()
        .unwrap();
    let want = format!("service_name = \"{service}\"");
    let file = std::fs::read_dir(&l.service_dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| std::fs::read_to_string(p).is_ok_and(|t| t.contains(&want)))
        .expect("the service's static file");
    drop(port);
    drop(node);
    assert!(wait_until(LIVENESS, || !file.exists()));
    file
}

#[test]
fn a_service_left_in_creation_by_a_dead_creator_is_removed_before_the_restart() {
    let l = layout();
    let d = TempDir::new("stuck");
    let service = format!("rover/stuck-{}/probe", std::process::id());
    let file = service_file(&l, &service);
    // What a process SIGKILLed inside `open_or_create` leaves once its node is gone
    // (removed by a cleanup that could not tell the service was its): the service's
    // static file empty and still in iceoryx2's initial mode, tagged by no node, and
    // no process. Old, as after a storm.
    std::fs::write(&file, b"").unwrap();
    std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600)).unwrap();
    let status = Command::new("touch")
        .args(["-d", "-1 minute"])
        .arg(&file)
        .status()
        .unwrap();
    assert!(status.success());
    // It is stuck for real: every open fails, ours included.
    let node = NodeBuilder::new()
        .config(rover_config())
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(&service).unwrap();
    // (Unless another set's cleaner, of this very build, removed it already.)
    if let Err(err) = node.service_builder(&name).event().open_or_create() {
        assert!(format!("{err:?}").contains("HangsInCreation"), "{err:?}");
    }
    // A role of a set dies and is restarted: the cleanup before the restart removes
    // the stuck service (old, and no live node tags it), whoever's it was.
    let mut s = Supervised::start(d.path(), &["fault-sleep"], &[]);
    let pid = s.seen[0]["pids"][0][1].as_u64().unwrap() as u32;
    signal(pid, "KILL");
    s.wait_event(LIVENESS, |e| e["event"] == "restarted")
        .expect("no restart");
    assert!(
        !file.exists(),
        "the service stuck in creation was not removed"
    );
    let port = node.service_builder(&name).event().open_or_create();
    assert!(port.is_ok(), "{:?}", port.err());
    drop(port);
    s.stop();
}

#[test]
fn node_directories_no_monitor_refers_to_are_removed() {
    // A process killed while creating its node leaves its directory (details
    // half-written) and no monitor: iceoryx2 never lists it, nothing removed it.
    let l = layout();
    let d = TempDir::new("nodedir");
    let id: u128 = 0x5eed_0000_0000_0000_0000_0000_0000_0000 + std::process::id() as u128;
    let dir = l.node_dir.join(id.to_string());
    std::fs::create_dir_all(&dir).unwrap();
    let details = dir.join(format!("{}node.details", l.prefix));
    std::fs::write(&details, b"").unwrap();
    std::fs::set_permissions(&details, std::fs::Permissions::from_mode(0o600)).unwrap();
    // Older than any live creation (iceoryx2's creation timeout).
    let status = Command::new("touch")
        .args(["-d", "-1 minute"])
        .arg(&dir)
        .status()
        .unwrap();
    assert!(status.success());
    assert!(!l
        .node_dir
        .join(format!("{}{id}{}", l.prefix, l.monitor_suffix))
        .exists());
    // Killed a moment later: its monitor created, still write-only and empty (the
    // creator had not taken its lock yet). iceoryx2 lists it as neither alive nor
    // dead.
    let id2 = id + (1 << 100);
    let dir2 = l.node_dir.join(id2.to_string());
    std::fs::create_dir_all(&dir2).unwrap();
    std::fs::write(dir2.join(format!("{}node.details", l.prefix)), b"").unwrap();
    let monitor = l
        .node_dir
        .join(format!("{}{id2}{}", l.prefix, l.monitor_suffix));
    std::fs::write(&monitor, b"").unwrap();
    std::fs::set_permissions(&monitor, std::fs::Permissions::from_mode(0o200)).unwrap();
    for p in [&dir2, &monitor] {
        let status = Command::new("touch")
            .args(["-d", "-1 minute"])
            .arg(p)
            .status()
            .unwrap();
        assert!(status.success());
    }
    let mut s = Supervised::start(d.path(), &["fault-sleep"], &[]);
    let pid = s.seen[0]["pids"][0][1].as_u64().unwrap() as u32;
    signal(pid, "KILL");
    s.wait_event(LIVENESS, |e| e["event"] == "restarted")
        .expect("no restart");
    let gone = wait_until(Duration::from_secs(10), || {
        !dir.exists() && !dir2.exists() && !monitor.exists()
    });
    let left: Vec<String> = [&dir, &dir2, &monitor]
        .iter()
        .filter(|p| p.exists())
        .map(|p| p.display().to_string())
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&dir2);
    let _ = std::fs::remove_file(&monitor);
    assert!(gone, "unfinished node leftovers were left: {left:?}");
    s.stop();
}

/// `rover up` of many runs, running: (child, run dir) once its journal has grown.
fn live_up(d: &TempDir, runs: u64) -> (std::process::Child, PathBuf) {
    let run_dir = d.path().join("run");
    let up = up::spawn_new(&run_dir, runs, 3, &[]);
    assert!(
        up::wait_journal(&run_dir, 4096),
        "the run never journaled: {}",
        up::stderr(&run_dir)
    );
    (up, run_dir)
}

#[test]
fn resuming_a_run_that_is_still_going_is_refused_and_the_live_set_goes_on() {
    let d = TempDir::new("resume-live");
    let (up, run_dir) = live_up(&d, 300);
    let pids_before = set_members(&run_dir);
    let t0 = Instant::now();
    let out = Command::new(rover())
        .args(["up", "--json", "--resume"])
        .arg(&run_dir)
        .output()
        .unwrap();
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {err}");
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("rover: error:"))
        .collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains("still running"), "{err}");
    assert!(out.stdout.is_empty());
    // Refused before it started anything (a liveness bound, not a timing claim).
    assert!(took < Duration::from_secs(30), "{took:?}");
    // The live set did not notice: same processes, and it completes untouched.
    assert_eq!(set_members(&run_dir), pids_before);
    let s = up::finish(up, &run_dir);
    assert_eq!(s["runs"], 300);
    assert_eq!(s["restarts"], 0, "{s}");
    assert_eq!(s["hangs"], 0, "{s}");
}

#[test]
fn a_run_ended_by_a_failing_role_names_the_role_and_its_last_error() {
    let d = TempDir::new("failing-role");
    let scenario = d.path().join("scenario.toml");
    std::fs::write(&scenario, "this is [not a scenario\n").unwrap();
    let run_dir = d.path().join("run");
    let out = Command::new(rover())
        .args(["up", "--json", "--timeout-s", "280", "--runs", "2"])
        .arg("--run-dir")
        .arg(&run_dir)
        .arg("--scenario")
        .arg(&scenario)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let last = err
        .lines()
        .rfind(|l| l.starts_with("rover: error:"))
        .unwrap_or_else(|| panic!("no error line in {err}"));
    if out.status.code() == Some(1) {
        // Refused before the start: the role's own message, which is as good.
        assert!(last.contains("scenario"), "{last}");
        return;
    }
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(last.contains("the sim process keeps failing"), "{last}");
    assert!(last.contains("exit status"), "{last}");
    assert!(
        last.contains("its last error: rover: error: scenario"),
        "the sim's own error is missing: {last}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["failure"]["role"], "sim", "{summary}");
    let tail = summary["failure"]["log_tail"].as_array().unwrap();
    assert!(
        tail.iter()
            .any(|l| l.as_str().unwrap().contains("scenario")),
        "{summary}"
    );
}

#[test]
fn a_short_kill_storm_leaves_every_run_complete_within_its_timeout() {
    let d = TempDir::new("storm");
    let out = Command::new(rover())
        .args([
            "soak",
            "--storm",
            "--storms",
            "1",
            "--storm-s",
            "4",
            "--runs",
            "20",
            "--timeout-s",
            "120",
            "--seed",
            "7",
            "--baseline",
            "--json",
            "--dir",
        ])
        .arg(d.path())
        .stderr(Stdio::null())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let r: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
    assert!(out.status.success(), "{r}");
    assert!(r["kills"].as_u64().unwrap() >= 10, "{r}");
    assert!(r["runs_completed"].as_u64().unwrap() >= 1, "{r}");
    assert_eq!(r["runs_failed"], 0, "{r}");
    assert_eq!(r["runs_over_timeout"], 0, "{r}");
    assert_eq!(r["unrecovered_kills"], 0, "{r}");
    assert!(r["max_run_s"].as_f64().unwrap() <= 120.0, "{r}");
    assert_eq!(
        r["runs_mean_reward_within_5_se"], r["runs_completed"],
        "{r}"
    );
    // The same seeds without kills: the means agree within 5 standard errors.
    assert_eq!(r["baseline_runs"], r["runs_completed"], "{r}");
    assert_eq!(r["runs_outside_5_se_of_baseline"], 0, "{r}");
    // Restarts seen by the supervisors: kills of a set are recovered from.
    assert!(r["restarts"].as_u64().unwrap() >= 1, "{r}");
}

/// The set runs in a private directory (`ROVER_IPC_DIR`): the planted dead node,
/// whose cleanup blocks, is in no other set's node directory, and no rover node
/// cleans dead nodes when it is created any more, so no other set on the machine
/// stalls on it.
#[test]
fn a_cleanup_blocked_on_an_unsized_object_does_not_block_the_supervisor() {
    // A dead node tags a service whose shared dynamic config was left unsized and
    // write-only (a creator killed between creating and sizing it): iceoryx2 0.10
    // retries opening such an object every 1 ms without a bound, so the dead node's
    // cleanup never returns. A supervisor running that cleanup itself before a
    // restart stopped there (seen for 185 s).
    let d = TempDir::new("blocked");
    let (ipc_dir, config) = private_ipc(&d);
    let l = layout_of(&config);
    let env = [(rover_transport::IPC_DIR_ENV, ipc_dir.as_path())];
    let run_dir = d.path().join("run");
    std::fs::create_dir_all(&run_dir).unwrap();
    let mut s = Supervised::start_env(
        &run_dir,
        &["fault-sleep"],
        &[],
        &[(rover_transport::IPC_DIR_ENV, ipc_dir.to_str().unwrap())],
    );
    let service = format!("rover/blocked-{}/probe", std::process::id());
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(&service).unwrap();
    let port = node
        .service_builder(&name)
        .event()
        .open_or_create()
        .unwrap();
    let want = format!("service_name = \"{service}\"");
    let (file, text) = std::fs::read_dir(&l.service_dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find_map(|p| {
            let t = std::fs::read_to_string(&p).ok()?;
            t.contains(&want).then_some((p, t))
        })
        .expect("the service's static file");
    let hash = file
        .file_name()
        .unwrap()
        .to_str()
        .unwrap()
        .strip_prefix(&l.prefix)
        .unwrap()
        .strip_suffix(&l.service_suffix)
        .unwrap()
        .to_string();
    // `[unique_service_id]` payload_value (low 64 bits), unique_value (high 64 bits).
    let field = |key: &str| -> u128 {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.trim().trim_start_matches('=').trim().parse().ok())
            .unwrap_or_else(|| panic!("{key} in the static config:\n{text}"))
    };
    let id = (field("unique_value") << 64) | field("payload_value");
    let dynamic = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with(&format!("_{id}.dynamic")))
        })
        .expect("the service's dynamic config in /dev/shm");
    let (mut holder, node_id) = node_holder_in(
        &format!("blocked-user-{}", std::process::id()),
        &config,
        &env,
    );
    let tag = l
        .node_dir
        .join(node_id.to_string())
        .join(format!("{}{hash}{}", l.prefix, l.tag_suffix));
    std::fs::write(&tag, b"").unwrap();
    let _ = holder.kill();
    let _ = holder.wait();
    // The dynamic config as a killed creator leaves it: empty, write-only, fresh.
    std::fs::remove_file(&dynamic).unwrap();
    std::fs::write(&dynamic, b"").unwrap();
    std::fs::set_permissions(&dynamic, std::fs::Permissions::from_mode(0o200)).unwrap();
    let pid = s.seen[0]["pids"][0][1].as_u64().unwrap() as u32;
    signal(pid, "KILL");
    let restarted = s.wait_event(Duration::from_secs(20), |e| e["event"] == "restarted");
    // The unsized object is what holds the cleanup; once old enough it goes.
    let released = wait_until(Duration::from_secs(20), || !dynamic.exists());
    if !released {
        let _ = std::fs::remove_file(&dynamic);
    }
    assert!(
        restarted.is_some(),
        "the supervisor did not restart the role while its cleanup was blocked"
    );
    assert!(released, "the unsized object was never removed");
    let summary = s.stop();
    assert_eq!(summary["restarts"], 1, "{summary}");
    drop(port);
    drop(node);
}

#[test]
fn a_leftover_that_cannot_be_removed_is_said_once() {
    // A service left in creation by a dead creator (empty, iceoryx2's initial mode,
    // old, tagged by no node) that cannot be removed: immutable (`chattr +i`, as
    // root). Every cleanup pass (one before each restart) finds it again; it is said
    // once, in one line naming it and why.
    let d = TempDir::new("uncleanable");
    let (ipc_dir, config) = private_ipc(&d);
    let l = layout_of(&config);
    std::fs::create_dir_all(&l.service_dir).unwrap();
    std::fs::create_dir_all(&l.node_dir).unwrap();
    let hash = format!("{:040x}", 0x5eed_u128 << 64 | std::process::id() as u128);
    let file = l
        .service_dir
        .join(format!("{}{hash}{}", l.prefix, l.service_suffix));
    std::fs::write(&file, b"").unwrap();
    std::fs::File::options()
        .write(true)
        .open(&file)
        .unwrap()
        .set_modified(std::time::SystemTime::now() - Duration::from_secs(60))
        .unwrap();
    std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600)).unwrap();
    let immutable = Command::new("chattr")
        .arg("+i")
        .arg(&file)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !immutable || std::fs::remove_file(&file).is_ok() {
        eprintln!("skipped: cannot make a file impossible to remove here (needs root and chattr)");
        return;
    }
    let run_dir = d.path().join("run");
    std::fs::create_dir_all(&run_dir).unwrap();
    let mut s = Supervised::start_env(
        &run_dir,
        &["fault-sleep"],
        &[],
        &[(rover_transport::IPC_DIR_ENV, ipc_dir.to_str().unwrap())],
    );
    let mut pid = s.seen[0]["pids"][0][1].as_u64().unwrap() as u32;
    let kills = 3;
    for _ in 0..kills {
        signal(pid, "KILL");
        let e = s
            .wait_event(LIVENESS, |e| e["event"] == "restarted")
            .expect("no restart");
        pid = e["pid"].as_u64().unwrap() as u32;
    }
    let summary = s.stop();
    let _ = Command::new("chattr").arg("-i").arg(&file).status();
    let _ = std::fs::remove_file(&file);
    assert_eq!(summary["restarts"], kills, "{summary}");
    let log = std::fs::read_to_string(run_dir.join("supervise-test.stderr")).unwrap();
    let said: Vec<&str> = log.lines().filter(|l| l.contains(&hash)).collect();
    assert_eq!(
        said.len(),
        1,
        "said {} times:\n{}",
        said.len(),
        said.join("\n")
    );
    assert!(said[0].contains("cannot be removed"), "{}", said[0]);
    assert!(said[0].contains("Operation not permitted"), "{}", said[0]);
}

/// Every `Step` record of a run directory's journal, in order.
fn steps_of(run_dir: &std::path::Path) -> Vec<rover_executive::record::Step> {
    use rover_executive::record::Record;
    use rover_journal::Journal;
    let rec = Journal::<Record>::read(&run_dir.join("journal")).expect("readable journal");
    rec.records
        .into_iter()
        .filter_map(|r| match r {
            Record::Step(s) => Some(s),
            _ => None,
        })
        .collect()
}

#[test]
fn a_resumed_run_waits_for_the_published_library_before_deciding() {
    use rover_executive::record::DecisionSource;
    let d = TempDir::new("resume-library");
    let run_dir = d.path().join("run");
    let up = up::spawn_new(&run_dir, 60, 11, &[]);
    assert!(
        up::wait_journal(&run_dir, 30_000),
        "the run never journaled: {}",
        up::stderr(&run_dir)
    );
    // The whole set goes at once (SIGKILL of `rover up`: its children follow).
    signal(up.id(), "KILL");
    let mut up = up;
    let _ = up.wait();
    assert!(
        wait_until(LIVENESS, || set_members(&run_dir).is_empty()),
        "the set outlived its supervisor"
    );
    let before = steps_of(&run_dir);
    assert!(!before.is_empty());
    // The command sent last before the kill: its decision was journaled (`Commanded`)
    // before the kill, and its step is recorded after the resume with that decision.
    let commanded = {
        use rover_executive::record::Record;
        let rec = rover_journal::Journal::<Record>::read(&run_dir.join("journal"))
            .expect("readable journal");
        rec.records.into_iter().rev().find_map(|r| match r {
            Record::Commanded {
                episode,
                position,
                level,
                ..
            } => Some((episode, position, level)),
            _ => None,
        })
    };
    let first_epoch = before.iter().map(|s| s.epoch).max().unwrap();
    let d_arg = run_dir.display().to_string();
    let resumed = up::spawn(&run_dir, &["--resume", &d_arg], &[]);
    let summary = up::finish(resumed, &run_dir);
    assert_eq!(summary["runs"], 60, "{summary}");
    let after = steps_of(&run_dir);
    assert_eq!(
        &after[..before.len()],
        &before[..],
        "the journal's prefix changed"
    );
    // A command in flight at the kill keeps the decision journaled before it.
    let in_flight = |s: &rover_executive::record::Step| {
        let last = before.last().unwrap();
        (s.episode, s.position) == (last.episode, last.position)
            || Some((s.episode, s.position, s.level)) == commanded
    };
    let resumed_steps: Vec<_> = after[before.len()..]
        .iter()
        .filter(|s| !in_flight(s))
        .collect();
    assert!(resumed_steps.len() > 100);
    // Before the published library had arrived the resumed executive decided with
    // no fallback copy of its own (the most conservative module) and the controller
    // answered from the stored library, replaced ~100 ms later.
    let conservative = resumed_steps
        .iter()
        .filter(|s| s.source == DecisionSource::FallbackConservative)
        .count();
    assert_eq!(
        conservative, 0,
        "decisions without a library after the resume"
    );
    let from_store: Vec<_> = resumed_steps
        .iter()
        .filter(|s| s.source != DecisionSource::FallbackConservative && s.epoch <= first_epoch)
        .map(|s| (s.episode, s.position, s.level, s.epoch))
        .collect();
    assert!(
        from_store.is_empty(),
        "decisions after the resume from the stored library (epoch <= {first_epoch}) instead of the one published on resume: {:?}",
        &from_store[..from_store.len().min(8)]
    );
}

#[test]
fn outside_kills_do_not_grow_the_restart_backoff() {
    let d = TempDir::new("kill-backoff");
    let mut s = Supervised::start(
        d.path(),
        &["fault-sleep"],
        &["--initial-backoff-ms", "10", "--stable-after-ms", "60000"],
    );
    let mut pid = s.seen[0]["pids"][0][1].as_u64().unwrap() as u32;
    let mut afters = Vec::new();
    for n in 1..=5 {
        // Killed young, before it is stable: a crash would double the backoff each
        // time; an outside kill is not the role's doing.
        signal(pid, "KILL");
        let e = s
            .wait_event(LIVENESS, |e| {
                e["event"] == "restarted" && e["pid"].as_u64() != Some(pid as u64)
            })
            .unwrap_or_else(|| panic!("no restart #{n}"));
        afters.push(e["after_ms"].as_u64().unwrap());
        pid = e["pid"].as_u64().unwrap() as u32;
    }
    assert_eq!(afters, vec![10; 5]);
    let summary = s.stop();
    assert_eq!(summary["restarts"], 5, "{summary}");
}

/// After `rover up` is SIGKILLed, every child has exited within 1.5 s (a liveness
/// bound, generous on a loaded machine: the kernel's death signal ends them at once,
/// their parent watch within its 20 ms poll; measured 25-125 ms). Exited means a
/// zombie or gone: a zombie holds no memory, file or lock, and its reaping is up to
/// the init process it was handed to (seen taking ~1.9 s here).
fn children_exit_soon_after_the_supervisor_is_killed(env: &[(&str, &str)]) {
    let d = TempDir::new("kill-up");
    let run_dir = d.path().join("run");
    let mut up = up::spawn_new(&run_dir, 100_000, 3, env);
    assert!(
        up::wait_journal(&run_dir, 20_000),
        "the run never journaled: {}",
        up::stderr(&run_dir)
    );
    let children = set_members(&run_dir);
    assert_eq!(children.len(), 4, "{children:?}");
    let killed = Instant::now();
    signal(up.id(), "KILL");
    let gone = wait_until(Duration::from_millis(1500), || {
        children.iter().all(|&p| !pid_alive(p))
    });
    let took = killed.elapsed();
    let _ = up.wait();
    let left: Vec<u32> = children.iter().copied().filter(|&p| pid_alive(p)).collect();
    for &p in &left {
        signal(p, "KILL");
    }
    assert!(
        gone,
        "children still running {took:?} after the kill: {left:?}"
    );
    eprintln!("every child had exited {took:?} after the supervisor's SIGKILL");
}

#[test]
fn children_exit_soon_after_the_supervisor_is_killed_by_the_death_signal() {
    children_exit_soon_after_the_supervisor_is_killed(&[]);
}

#[test]
fn children_exit_soon_after_the_supervisor_is_killed_by_the_parent_watch_alone() {
    children_exit_soon_after_the_supervisor_is_killed(&[("ROVER_TEST_NO_PDEATHSIG", "1")]);
}

/// `--timeout-s` is a hard limit on the whole run: a run far too long for it ends
/// with exit 2 and the limit's message, its set stopped (the blocked-cleanup case:
/// the ignored test above).
#[test]
fn the_timeout_ends_a_run_that_cannot_finish_in_time() {
    let d = TempDir::new("timeout");
    let run_dir = d.path().join("run");
    let t0 = Instant::now();
    let out = Command::new(rover())
        .args(["up", "--json", "--runs", "1000000", "--timeout-s", "3"])
        .arg("--run-dir")
        .arg(&run_dir)
        .output()
        .unwrap();
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("did not complete within"), "{err}");
    // A liveness bound (3 s of limit, the stop's grace, a loaded machine).
    assert!(took < Duration::from_secs(60), "{took:?}");
    assert!(
        wait_until(Duration::from_secs(10), || set_members(&run_dir).is_empty()),
        "the set outlived the run: {:?}",
        set_members(&run_dir)
    );
}
