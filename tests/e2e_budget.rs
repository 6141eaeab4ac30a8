//! Roles under kernel limits (`rover up --cpu-budget`, `--mem-budget`) and the
//! anytime policy (`--policy anytime`): bad budgets are refused before anything
//! starts, a budgeted role killed is restarted inside the same groups, the groups go
//! with the set, and an anytime run under a small compiler budget switches from the
//! region library to the exact policies with a value inside the band they span.

mod e2e_common;
use e2e_common::*;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[test]
fn bad_budgets_are_refused_before_anything_starts() {
    let mission = root().join("missions/picture-demo.toml");
    for (flag, value, says) in [
        ("--cpu-budget", "pilot=0.5", "unknown role `pilot`"),
        ("--cpu-budget", "compiler=0", "(0, 1]"),
        ("--cpu-budget", "compiler=1.5", "(0, 1]"),
        ("--cpu-budget", "compiler", "not ROLE=VALUE"),
        ("--cpu-budget", "sim=0.5,sim=0.2", "given twice"),
        ("--mem-budget", "compiler=0", "whole number of MB"),
        ("--mem-budget", "nav=100", "unknown role `nav`"),
    ] {
        let dir = run_dir(&format!("budget-bad-{}", value.replace([',', '='], "_")));
        let out = rover()
            .args(["up", mission.to_str().unwrap(), flag, value, "--run-dir"])
            .arg(&dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{flag} {value}: {err}");
        let lines: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
        assert_eq!(lines.len(), 1, "{flag} {value}: {err}");
        assert!(lines[0].contains(says), "{flag} {value}: {err}");
        assert!(
            !dir.join("logs").exists(),
            "{flag} {value}: something was started"
        );
    }
}

/// This process's v1 group directory of `controller`, if it is mounted and ours to
/// create groups in (root).
fn v1_base(controller: &str) -> Option<PathBuf> {
    let cg = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let path = cg.lines().find_map(|l| {
        let mut f = l.splitn(3, ':');
        let (_, c, p) = (f.next()?, f.next()?, f.next()?);
        c.split(',').any(|x| x == controller).then(|| p.to_string())
    })?;
    let base = Path::new("/sys/fs/cgroup")
        .join(controller)
        .join(path.trim_start_matches('/'));
    let probe = base.join(format!("rover-e2e-probe-{}", std::process::id()));
    std::fs::create_dir(&probe).ok()?;
    std::fs::remove_dir(&probe).ok()?;
    Some(base)
}

/// The group dir of `controller` that process `pid` is in.
fn group_of(pid: u32, base: &Path, controller: &str) -> Option<PathBuf> {
    let cg = std::fs::read_to_string(format!("/proc/{pid}/cgroup")).ok()?;
    let path = cg.lines().find_map(|l| {
        let mut f = l.splitn(3, ':');
        let (_, c, p) = (f.next()?, f.next()?, f.next()?);
        c.split(',').any(|x| x == controller).then(|| p.to_string())
    })?;
    let name = Path::new(&path).strip_prefix("/").ok()?.to_path_buf();
    // Under the base: the base's own path is a prefix of ours.
    let root = Path::new("/sys/fs/cgroup").join(controller);
    let dir = root.join(name);
    dir.starts_with(base).then_some(dir)
}

fn ours(dir: &Path) -> Vec<PathBuf> {
    let me = format!("rover-{}-", std::process::id());
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with("rover-"))
                .filter(|e| !e.file_name().to_string_lossy().starts_with(&me))
                .map(|e| e.path())
                .collect()
        })
        .unwrap_or_default()
}

fn heartbeat_pid(dir: &Path, role: &str) -> Option<u32> {
    rover_model::heartbeat::Beat::read(&dir.join("heartbeat").join(role)).map(|b| b.pid)
}

#[test]
fn a_killed_budgeted_role_restarts_inside_its_limits_and_the_groups_go_with_the_set() {
    let (Some(cpu), Some(mem)) = (v1_base("cpu"), v1_base("memory")) else {
        eprintln!("skipped: no v1 cpu and memory hierarchy this test may create groups in");
        return;
    };
    let before_cpu = ours(&cpu);
    let dir = run_dir("budget-restart");
    let mission = root().join("missions/picture-demo.toml");
    let child = rover()
        .args([
            "up",
            mission.to_str().unwrap(),
            "--runs",
            "8",
            "--speed",
            "100",
            "--cpu-budget",
            "compiler=0.25,sim=0.5",
            "--mem-budget",
            "compiler=300",
            "--json",
            "--run-dir",
        ])
        .arg(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let wait_pid = |role: &str, not: Option<u32>| {
        let start = Instant::now();
        loop {
            if let Some(p) = heartbeat_pid(&dir, role).filter(|p| Some(*p) != not) {
                return p;
            }
            assert!(start.elapsed() < Duration::from_secs(60), "no {role}");
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let check = |pid: u32| {
        let c = group_of(pid, &cpu, "cpu").expect("the compiler is in no cpu group of ours");
        let quota: u64 = std::fs::read_to_string(c.join("cpu.cfs_quota_us"))
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        let period: u64 = std::fs::read_to_string(c.join("cpu.cfs_period_us"))
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert!(
            (quota as f64 / period as f64 - 0.25).abs() < 0.01,
            "{quota}/{period}"
        );
        let m = group_of(pid, &mem, "memory").expect("the compiler is in no memory group");
        let limit: u64 = std::fs::read_to_string(m.join("memory.limit_in_bytes"))
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert_eq!(limit, 300 << 20);
        c
    };
    let first = wait_pid("compiler", None);
    let group = check(first);
    assert!(group.to_string_lossy().contains("rover-"), "{group:?}");
    // The sim is budgeted too, the executive is not.
    let sim = wait_pid("sim", None);
    assert!(group_of(sim, &cpu, "cpu").is_some_and(|g| g.ends_with("sim")));
    let exec = wait_pid("executive", None);
    assert!(group_of(exec, &cpu, "cpu").is_none_or(|g| !g.to_string_lossy().contains("rover-")));
    // SAFETY: kill(2) with integers only.
    unsafe { libc::kill(first as i32, libc::SIGKILL) };
    let second = wait_pid("compiler", Some(first));
    assert_eq!(check(second), group, "restarted in another group");
    let up_pid = child.id();
    let out = child.wait_with_output().unwrap();
    let s = parse(&out);
    assert!(s["restarts"].as_u64().unwrap() >= 1, "{s}");
    assert_eq!(s["cpu_budget"]["compiler"].as_f64(), Some(0.25), "{s}");
    assert_eq!(s["cpu_budget"]["sim"].as_f64(), Some(0.5), "{s}");
    assert_eq!(s["mem_budget"]["compiler"].as_u64(), Some(300), "{s}");
    assert!(!group.exists(), "{group:?} left behind");
    let parent = group.parent().unwrap();
    assert!(!parent.exists(), "{parent:?} left behind");
    // Only this set's groups: other tests of this file run their own budgeted sets
    // at the same time, each under its supervisor's pid.
    let this_set = format!("rover-{up_pid}-");
    let after: Vec<PathBuf> = ours(&cpu)
        .into_iter()
        .filter(|p| !before_cpu.contains(p))
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(&this_set))
        })
        .collect();
    assert!(after.is_empty(), "groups left: {after:?}");
}

/// The region store built on the ground, at full speed, in `dir`.
fn ground_store(dir: &Path, mission: &Path, regions: usize) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let store = dir.join("ground.store");
    let out = rover()
        .args(["compile", mission.to_str().unwrap(), "--regions"])
        .arg(regions.to_string())
        .arg("-o")
        .arg(&store)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    store
}

/// Under a twentieth of a core the compiler's exact solve takes many decisions'
/// time; until it is done the region library answers, then the exact policies. The
/// run's mean reward lies in the band from the region policy's exact value to the
/// optimum (within 4 standard errors).
#[test]
fn anytime_under_a_small_compiler_budget_switches_to_exact() {
    if v1_base("cpu").is_none() && !Path::new("/sys/fs/cgroup/cgroup.controllers").exists() {
        eprintln!("skipped: no cpu controller this test may use");
        return;
    }
    let dir = run_dir("budget-anytime");
    let mission = root().join("missions/tight-long.toml");
    let store = ground_store(&dir, &mission, 8);
    let up_dir = dir.join("run");
    let s = up(
        &[
            mission.to_str().unwrap(),
            "--policy",
            "anytime:8",
            "--store",
            store.to_str().unwrap(),
            "--cpu-budget",
            "compiler=0.05",
            "--runs",
            "40",
            "--speed",
            "20000",
        ],
        &up_dir,
    );
    let share = f(&s, "exact_share");
    assert!(
        share > 0.0 && share < 1.0,
        "no switch from regions to exact: {s}"
    );
    assert!(f(&s, "first_exact_after_s") > 0.0, "{s}");
    let refreshes = std::fs::read_to_string(up_dir.join("refreshes.jsonl")).unwrap();
    let modes: Vec<String> = refreshes
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["mode"].to_string())
        .collect();
    assert_eq!(
        modes.first().map(String::as_str),
        Some("\"regions\""),
        "{refreshes}"
    );
    assert!(modes.iter().any(|m| m == "\"exact\""), "{refreshes}");
    let (lo, hi) = (
        f(&s["anytime_band"], "regions"),
        f(&s["anytime_band"], "optimal"),
    );
    assert!(lo <= hi + 1e-9, "{s}");
    let (mean, se) = (f(&s, "mean_reward"), f(&s, "stderr"));
    assert!(se > 0.0, "{s}");
    assert!(
        mean >= lo - 4.0 * se && mean <= hi + 4.0 * se,
        "mean {mean} ± {se} outside [{lo}, {hi}]"
    );
    assert_eq!(s["cpu_budget"]["compiler"].as_f64(), Some(0.05), "{s}");
}

/// Under a hundredth of a core the region phase lasts many activities, and a region
/// library is only as good as its region: the OC re-estimate at each activity must
/// still reach the decisions (a set that kept the start-up region for the whole
/// region phase skipped every activity of tight-long and scored 0). Anytime is never
/// worse than regions alone: its mean is within 4 standard errors of the region
/// policy's exact value or above it.
#[test]
fn anytime_under_a_tiny_compiler_budget_is_never_worse_than_regions() {
    if v1_base("cpu").is_none() && !Path::new("/sys/fs/cgroup/cgroup.controllers").exists() {
        eprintln!("skipped: no cpu controller this test may use");
        return;
    }
    let dir = run_dir("budget-anytime-tiny");
    let mission = root().join("missions/tight-long.toml");
    let store = ground_store(&dir, &mission, 4);
    let s = up(
        &[
            mission.to_str().unwrap(),
            "--policy",
            "anytime:4",
            "--store",
            store.to_str().unwrap(),
            "--cpu-budget",
            "compiler=0.01",
            "--runs",
            "8",
            "--speed",
            "20000",
        ],
        &dir.join("run"),
    );
    let regions = f(&s["anytime_band"], "regions");
    let (mean, se) = (f(&s, "mean_reward"), f(&s, "stderr"));
    assert!(
        mean >= regions - 4.0 * se,
        "anytime mean {mean} ± {se} below the regions-only value {regions}: {s}"
    );
    assert_eq!(s["cpu_budget"]["compiler"].as_f64(), Some(0.01), "{s}");
}
