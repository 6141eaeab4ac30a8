//! The operator's commands on real runs: `rover report` (every plot present and drawn),
//! `rover export --mcap` (read back with the mcap crate, counts against the journal),
//! `rover logs` (merged in time order, filters), `rover top --once --json` against a
//! running set, and the one-line errors of bad input.

mod e2e_common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use e2e_common::{journal, rover, up};
use rover_executive::record::ExtRecord;
use rover_executive::record::Record;

/// One finished 3-episode run shared by the tests that only read it.
fn finished_run() -> &'static Path {
    static DIR: OnceLock<std::path::PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = e2e_common::run_dir("operator");
        up(&["--runs", "3"], &d);
        d
    })
}

fn run_rover(args: &[&str]) -> std::process::Output {
    rover().args(args).output().expect("spawning rover")
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit status 1 and exactly one line on stderr, containing `what`.
fn assert_user_error(o: &std::process::Output, what: &str) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(1), "stderr: {e}");
    assert_eq!(e.trim_end().lines().count(), 1, "one line expected: {e}");
    assert!(e.contains(what), "expected `{what}` in: {e}");
}

#[test]
fn report_has_every_plot_drawn() {
    let dir = finished_run();
    let out = dir.join("page.html");
    let o = run_rover(&["report", dir.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let html = std::fs::read_to_string(&out).unwrap();
    assert!(
        !html.contains("src=\"http") && !html.contains("href=\"http"),
        "nothing fetched"
    );
    assert!(!html.contains("<script"), "no script");
    let doc = scraper::Html::parse_document(&html);
    let sel = |s: &str| scraper::Selector::parse(s).unwrap();
    let mission = rover_model::mission::default_mission();
    // Per plot: the data marks it must hold at least (plotters draws line series as
    // <polyline>, filled bars as <rect>, points as <circle>, triangles as <polygon>;
    // the grid and axes are <line>s and are not counted).
    let episodes = 3;
    let mut ids: Vec<(String, &str, usize)> = (0..mission.resources.len())
        .map(|k| (format!("resources-{k}"), "polyline", episodes))
        .collect();
    ids.extend([
        ("modules".to_string(), "rect", mission.plan.len()),
        ("rewards".to_string(), "circle", episodes),
        ("latency".to_string(), "rect", 3),
        ("faults".to_string(), "polygon", 4),
    ]);
    for (id, mark, least) in &ids {
        let fig = doc
            .select(&sel(&format!("figure.plot#{id}")))
            .next()
            .unwrap_or_else(|| panic!("no plot {id}"));
        let svg = fig
            .select(&sel("svg"))
            .next()
            .unwrap_or_else(|| panic!("plot {id} has no svg"));
        let marks = svg.select(&sel(mark)).count();
        assert!(
            marks >= *least,
            "plot {id}: {marks} <{mark}>, expected at least {least}"
        );
    }
    // Exact mode has no regions plot.
    assert!(doc.select(&sel("figure#regions")).next().is_none());
    // The page's facts agree with the summary.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let text: String = doc
        .select(&sel("table.facts"))
        .next()
        .unwrap()
        .text()
        .collect();
    let mean = format!("{:.4}", summary["mean_reward"].as_f64().unwrap());
    assert!(text.contains(&mean), "mean {mean} not in {text}");
    let decisions = summary["decisions"].as_u64().unwrap().to_string();
    assert!(
        text.contains(&decisions),
        "decisions {decisions} not in {text}"
    );
}

/// Per channel, what the journal says the export must hold (counted here from the
/// journal records, independently of the exporter).
fn expected_counts(records: &[Record], dir: &Path) -> BTreeMap<String, u64> {
    let mut c: BTreeMap<String, u64> = BTreeMap::new();
    let mut add = |k: &str| *c.entry(k.to_string()).or_default() += 1;
    for r in records {
        match r {
            Record::Start { .. } | Record::EpisodeStart { .. } | Record::EpisodeEnd { .. } => {
                add("/episodes")
            }
            Record::Commanded { .. } => add("/commands"),
            Record::Step(_)
            | Record::Ext(ExtRecord::Step(_))
            | Record::Ext(ExtRecord::Graph(_)) => {
                add("/decisions");
                add("/outcomes");
            }
            Record::ActivityDone { .. } => add("/progress"),
            Record::PlanChange { .. }
            | Record::Ext(ExtRecord::Repair(_))
            | Record::Ext(ExtRecord::Order(_)) => add("/plan"),
        }
    }
    let lines = |f: &str| {
        std::fs::read_to_string(dir.join(f))
            .map(|t| t.lines().count() as u64)
            .unwrap_or(0)
    };
    c.insert("/library/refreshes".into(), lines("refreshes.jsonl"));
    c.insert("/restarts".into(), lines("events.jsonl"));
    c.retain(|_, n| *n > 0);
    c
}

#[test]
fn mcap_export_reads_back_with_the_journal_counts() {
    let dir = finished_run();
    let file = dir.join("run.mcap");
    let o = run_rover(&[
        "export",
        dir.to_str().unwrap(),
        "--mcap",
        file.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&file).unwrap();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut last = 0u64;
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a good message");
        assert!(m.log_time >= last, "log times in order");
        last = m.log_time;
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m.channel.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let s: serde_json::Value = serde_json::from_slice(&schema.data).expect("schema is JSON");
        assert_eq!(s["type"], "object");
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("message is JSON");
        assert!(v.is_object());
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(counts, expected_counts(&journal(dir), dir));
    // Wall-clock log times: within the hour around now (not offsets from zero).
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    assert!(
        last <= now && now - last < 3_600_000_000_000,
        "log time {last}, now {now}"
    );
}

fn stamp(line: &str) -> f64 {
    line.split(' ').next().unwrap().parse().unwrap()
}

#[test]
fn logs_merge_in_time_order_and_filter() {
    let dir = finished_run();
    let d = dir.to_str().unwrap();
    let o = run_rover(&["logs", d]);
    assert!(o.status.success(), "{}", stderr(&o));
    let all: Vec<String> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    let in_files: usize = ["compiler", "controller", "executive", "sim"]
        .iter()
        .map(|r| {
            e2e_common::log(dir, r)
                .lines()
                .filter(|l| !l.is_empty())
                .count()
        })
        .sum();
    assert_eq!(all.len(), in_files, "every line once");
    let t: Vec<f64> = all.iter().map(|l| stamp(l)).collect();
    assert!(t.windows(2).all(|w| w[0] <= w[1]), "time order");
    for role in ["compiler", "controller", "executive", "sim"] {
        assert!(
            all.iter().any(|l| l.contains(&format!("[{role} "))),
            "{role} missing"
        );
    }

    let o = run_rover(&["logs", d, "--role", "executive", "--grep", "done: reward"]);
    let ex: Vec<String> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(ex.len(), 3, "one `episode N done` per episode: {ex:?}");
    assert!(ex.iter().all(|l| l.contains("[executive ")));

    let o = run_rover(&["logs", d, "--level", "warn", "--json"]);
    for l in String::from_utf8(o.stdout).unwrap().lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert!(matches!(v["level"].as_str(), Some("WARN" | "ERROR")), "{v}");
    }
    // --since after the last line: nothing.
    let o = run_rover(&[
        "logs",
        d,
        "--since",
        &format!("{}", t.last().unwrap() + 1.0),
    ]);
    assert!(o.stdout.is_empty());
    assert_user_error(&run_rover(&["logs", d, "--level", "loud"]), "--level");
    assert_user_error(&run_rover(&["logs", d, "--role", "pilot"]), "--role pilot");
}

#[test]
fn bad_run_directories_are_one_line_errors() {
    let base = e2e_common::run_dir("operator-bad");
    std::fs::create_dir_all(&base).unwrap();
    let missing = base.join("nothing-here");
    for cmd in ["report", "export"] {
        let mut a = vec![cmd, missing.to_str().unwrap()];
        if cmd == "export" {
            a.extend(["--mcap", "/dev/null"]);
        }
        assert_user_error(&run_rover(&a), "not a run directory");
    }
    // Half-written: run.json but no journal yet.
    let src = finished_run();
    let half = base.join("half");
    std::fs::create_dir_all(&half).unwrap();
    for f in ["run.json", "mission.toml"] {
        std::fs::copy(src.join(f), half.join(f)).unwrap();
    }
    assert_user_error(
        &run_rover(&["report", half.to_str().unwrap()]),
        "half-written",
    );
    let garbled = base.join("run.json-garbled");
    std::fs::create_dir_all(&garbled).unwrap();
    std::fs::write(garbled.join("run.json"), "{\"format\": 1, \"missi").unwrap();
    assert_user_error(
        &run_rover(&["report", garbled.to_str().unwrap()]),
        "half-written",
    );

    // A journal of another mission.
    let foreign = base.join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    for f in ["run.json", "mission.toml"] {
        std::fs::copy(src.join(f), foreign.join(f)).unwrap();
    }
    {
        let (mut j, _) = rover_journal::Journal::<Record>::open(&foreign.join("journal")).unwrap();
        j.append(&Record::Start {
            mission_hash: 42,
            runs: 1,
        })
        .unwrap();
    }
    assert_user_error(
        &run_rover(&["report", foreign.to_str().unwrap()]),
        "another mission",
    );
    std::fs::write(foreign.join("journal"), b"NOTAJRNL-and-some-more-bytes").unwrap();
    assert_user_error(
        &run_rover(&["export", foreign.to_str().unwrap(), "--mcap", "/dev/null"]),
        "foreign journal",
    );

    // A live run: an executive holds the journal. The page is written, the status says so.
    let live = base.join("live");
    std::fs::create_dir_all(&live).unwrap();
    for f in ["run.json", "mission.toml", "journal"] {
        std::fs::copy(src.join(f), live.join(f)).unwrap();
    }
    std::fs::create_dir_all(live.join("logs")).unwrap();
    let held = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(live.join("journal"))
        .unwrap();
    held.lock().unwrap();
    let page = live.join("page.html");
    let o = run_rover(&[
        "report",
        live.to_str().unwrap(),
        "-o",
        page.to_str().unwrap(),
    ]);
    assert_user_error(&o, "live run");
    assert!(page.is_file(), "what is there is reported");
    drop(held);
    let o = run_rover(&[
        "report",
        live.to_str().unwrap(),
        "-o",
        page.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn top_once_json_sees_a_running_set() {
    let dir = e2e_common::run_dir("operator-top");
    let mut child = KillOnDrop(
        rover()
            .args(["up", "--runs", "1000000", "--json", "--run-dir"])
            .arg(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawning rover up"),
    );
    // Wait until the executive has made decisions (its journal grows).
    let start = Instant::now();
    let snapshot = loop {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the set did not start"
        );
        std::thread::sleep(Duration::from_millis(200));
        if !dir.join("set.json").is_file() {
            continue;
        }
        let o = run_rover(&["top", dir.to_str().unwrap(), "--once", "--json"]);
        if !o.status.success() {
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
        if v["sets"][0]["decisions"].as_u64().unwrap_or(0) > 0 {
            break v;
        }
    };
    let set_json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("set.json")).unwrap()).unwrap();
    let sets = snapshot["sets"].as_array().unwrap();
    assert_eq!(sets.len(), 1, "RUN_DIR picks one set");
    let s = &sets[0];
    assert_eq!(s["ns"], set_json["ns"]);
    assert_eq!(
        Path::new(s["run_dir"].as_str().unwrap())
            .canonicalize()
            .unwrap(),
        dir.canonicalize().unwrap()
    );
    assert_eq!(s["supervisor_pid"].as_u64(), Some(child.id() as u64));
    let roles = s["roles"].as_array().unwrap();
    let names: Vec<&str> = roles.iter().map(|r| r["role"].as_str().unwrap()).collect();
    for want in ["compiler", "controller", "executive", "sim"] {
        assert!(names.contains(&want), "{names:?}");
    }
    for r in roles {
        let pid = r["pid"].as_u64().unwrap();
        assert!(
            Path::new(&format!("/proc/{pid}")).exists(),
            "role pid {pid} alive"
        );
        assert_eq!(r["restarts"], 0);
        assert!(r["heartbeat_age_ms"].as_u64().is_some(), "{r}");
    }
    assert!(s["fallbacks"].as_u64().unwrap() <= s["decisions"].as_u64().unwrap());
    assert!(s["position"].as_u64().unwrap() <= s["plan_len"].as_u64().unwrap());
    assert_eq!(s["resources"].as_object().unwrap().len(), 3);
    assert!(s["decision_latency_us"]["p50"].as_f64().unwrap() > 0.0);
    // The whole list (no RUN_DIR) holds this set too.
    let o = run_rover(&["top", "--once", "--json"]);
    let all: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(all["sets"]
        .as_array()
        .unwrap()
        .iter()
        .any(|x| x["ns"] == s["ns"]));

    // Follow the live logs while the set stops.
    let follow = rover()
        .args([
            "logs",
            dir.to_str().unwrap(),
            "--follow",
            "--role",
            "executive",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning rover logs --follow");
    std::thread::sleep(Duration::from_millis(500));
    // Stop the set (SIGINT to the `rover up` this test started), then it is gone.
    sigint(child.id());
    let _ = child.wait();
    // `--follow` ends by itself once the run's summary is written.
    let out = follow.wait_with_output().expect("rover logs --follow");
    assert!(out.status.success(), "{}", stderr(&out));
    let lines = String::from_utf8(out.stdout).unwrap();
    assert!(lines.lines().all(|l| l.contains("[executive ")), "{lines}");
    assert!(
        lines.contains("episode 0 done") && lines.lines().count() > 3,
        "followed lines: {lines}"
    );
    let o = run_rover(&["top", dir.to_str().unwrap(), "--once", "--json"]);
    assert_user_error(&o, "no running process set");
}

/// A `rover up` this test started: SIGKILLed and reaped when the test fails before
/// stopping it (a million runs would go on for hours; its roles follow it by their
/// parent-death signal).
struct KillOnDrop(std::process::Child);

impl std::ops::Deref for KillOnDrop {
    type Target = std::process::Child;
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl std::ops::DerefMut for KillOnDrop {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

fn sigint(pid: u32) {
    let _ = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status();
}
