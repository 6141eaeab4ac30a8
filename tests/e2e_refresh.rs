//! Library refreshes through the running set: a plan update (`rover uplink`) and a
//! perturbation scenario both make the OC estimate shift; the compiler's log shows
//! the refresh, the controller's log its switch, and the summary counts them.

mod e2e_common;
use e2e_common::*;

use std::time::{Duration, Instant};

fn refreshes(dir: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("refreshes.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// Every published epoch is logged by the compiler and switched to by the controller.
fn check_logged(dir: &std::path::Path, s: &serde_json::Value) {
    let list = refreshes(dir);
    assert_eq!(
        s["library_refreshes"].as_u64(),
        Some(list.len() as u64),
        "{s}"
    );
    let (compiler, controller) = (log(dir, "compiler"), log(dir, "controller"));
    for r in &list {
        let e = r["epoch"].as_u64().unwrap();
        assert!(
            compiler.contains(&format!("compiler refresh: published library epoch {e} ")),
            "no refresh line for epoch {e}"
        );
        assert!(
            controller.contains(&format!("controller switched to library epoch {e} ")),
            "controller never switched to epoch {e}:\n{controller}"
        );
    }
}

#[test]
fn a_plan_update_refreshes_the_exact_library() {
    let dir = run_dir("uplink");
    let mission = root().join("missions/picture-demo.toml");
    let child = rover()
        .args([
            "up",
            mission.to_str().unwrap(),
            "--policy",
            "exact",
            "--speed",
            "100",
            "--json",
            "--run-dir",
        ])
        .arg(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !log(&dir, "executive").contains("executive connected") {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "set never connected"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let plan = root().join("tests/data/uplink-picture-demo.toml");
    let out = rover()
        .arg("uplink")
        .arg(&plan)
        .arg("--run-dir")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "uplink failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = parse(&child.wait_with_output().unwrap());
    assert_eq!(s["plan_updates"].as_u64(), Some(1), "{s}");
    let list = refreshes(&dir);
    assert!(
        list.iter().any(|r| r["plan_version"] == 2),
        "no library for plan version 2: {list:?}"
    );
    assert!(s["library_switches"].as_u64().unwrap() >= 1, "{s}");
    check_logged(&dir, &s);
    // The whole updated plan ran: 1 activity before the update + 4 after, 2 levels each.
    let j = from_journal(&journal(&dir));
    assert_eq!((j.plan_changes, j.decisions), (1, 10));
    assert!(log(&dir, "executive").contains("executive applied plan update"));
}

/// A perturbation scenario changes the resources left at activity starts, and with
/// them where the OC estimate shifts region: the compiler chooses from the budget the
/// executive reports, so the perturbed run publishes another region sequence.
#[test]
fn a_perturbation_shifts_the_region_sequence() {
    let mission = root().join("tests/data/e2e-regions.toml");
    let m = mission.to_str().unwrap();
    let base = run_dir("regions-base");
    let s0 = up(
        &[m, "--policy", "regions:8", "--runs", "1", "--seed", "5"],
        &base,
    );
    let store = base.join("regions.store");
    assert!(store.is_file(), "the compiler saved no region store");
    let pert = run_dir("regions-pert");
    let scenario = root().join("tests/data/scenario-drive-energy.toml");
    let s1 = up(
        &[
            m,
            "--policy",
            "regions:8",
            "--runs",
            "1",
            "--seed",
            "5",
            "--store",
            store.to_str().unwrap(),
            "--scenario",
            scenario.to_str().unwrap(),
        ],
        &pert,
    );
    check_logged(&base, &s0);
    check_logged(&pert, &s1);
    let seq = |d: &std::path::Path| -> Vec<(u64, u64)> {
        refreshes(d)
            .iter()
            .map(|r| {
                (
                    r["position"].as_u64().unwrap(),
                    r["region"].as_u64().unwrap(),
                )
            })
            .collect()
    };
    // The budget the policies (and the compiler's OC estimate) see after each step:
    // the scenario must change it, or the sequences cannot differ (a perturbation of
    // activities the libraries skip, or a failure that changes only a quality, leaves
    // the resources as they were).
    let budgets = |d: &std::path::Path| -> Vec<(u32, u32, Vec<u64>)> {
        journal(d)
            .into_iter()
            .filter_map(|r| match r {
                rover_executive::record::Record::Step(s) => {
                    Some((s.position, s.level, s.budget_after))
                }
                _ => None,
            })
            .collect()
    };
    assert_ne!(
        budgets(&base),
        budgets(&pert),
        "the scenario did not change the budget at any step"
    );
    let (a, b) = (seq(&base), seq(&pert));
    assert!(
        a.len() >= 2,
        "the OC estimate never shifted region in the base run: {a:?}"
    );
    assert_ne!(
        a, b,
        "the perturbation did not change where the OC estimate shifted region"
    );
    assert!(s1["library_switches"].as_u64().unwrap() >= 1, "{s1}");
    assert!(
        log(&pert, "sim").contains("perturbations"),
        "sim did not load the scenario"
    );
}
