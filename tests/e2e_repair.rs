//! Plan repair on board through the real process set: an uplink during the
//! first activity of `missions/repair-order.toml` makes the rest of the plan
//! infeasible; the executive drops the activity that cannot start, reorders the rest
//! (value-curve rule: every order valued exactly), journals and reports it, and completes with resources never
//! negative. The repaired rest is worth more than the uplinked one, by exact
//! evaluation of each plan's optimal policy from the resources at the repair.

mod e2e_common;
use e2e_common::*;

use std::time::{Duration, Instant};

use rover_executive::record::ExtRecord;
use rover_executive::record::Record;
use rover_journal::Journal;

#[test]
fn an_infeasible_uplink_is_repaired() {
    let dir = run_dir("repair");
    let mission = root().join("missions/repair-order.toml");
    let child = rover()
        .args(["up", mission.to_str().unwrap(), "--policy", "exact"])
        .args(["--speed", "100", "--json", "--run-dir"])
        .arg(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Uplink while the first activity (calibrate, 8.8 s at --speed 100) is in flight.
    let start = Instant::now();
    loop {
        let commanded = Journal::<Record>::read(&dir.join("journal"))
            .map(|j| {
                j.records
                    .iter()
                    .any(|r| matches!(r, Record::Commanded { .. }))
            })
            .unwrap_or(false);
        if commanded {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "calibrate never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = rover()
        .arg("uplink")
        .arg(root().join("tests/data/uplink-repair.toml"))
        .args(["--json", "--run-dir"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let up: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(up["repaired"], true, "{up}");
    let s = parse(&child.wait_with_output().unwrap());

    // The summary lists the repair: what was dropped and why, the new order.
    let repairs = s["repairs"].as_array().unwrap();
    assert_eq!(repairs.len(), 1, "{s}");
    let r = &repairs[0];
    assert_eq!(r["at_position"], 1);
    assert_eq!(r["dropped"].as_array().unwrap().len(), 1);
    assert_eq!(r["dropped"][0]["activity"], "long-traverse");
    assert!(r["dropped"][0]["why"]
        .as_str()
        .unwrap()
        .contains("cannot start"));
    assert_eq!(r["reordered"], true);
    assert_eq!(
        r["before"],
        serde_json::json!(["filler", "long-traverse", "prime-target"])
    );
    assert_eq!(r["after"], serde_json::json!(["prime-target", "filler"]));
    assert_eq!(r["resources"], serde_json::json!([120]));
    // Exact values of the rest from 120 s: the uplinked order keeps a worst-case
    // reserve for prime-target and must skip the filler (10); repaired, the filler runs
    // on what prime-target actually left (10 + 0.5 * 3).
    let (before, after) = (f(r, "value_unrepaired"), f(r, "value_repaired"));
    eprintln!("repair: exact value of the rest {before:.4} unrepaired, {after:.4} repaired");
    assert!((before - 10.0).abs() < 1e-9, "{before}");
    assert!((after - 11.5).abs() < 1e-9, "{after}");

    // It completed: every step of the repaired plan once, resources never negative.
    let records = journal(&dir);
    check_invariants(
        &records
            .iter()
            .filter(|r| !matches!(r, Record::Ext(_)))
            .cloned()
            .collect::<Vec<_>>(),
        &[1000],
    );
    let done: Vec<u32> = records
        .iter()
        .filter_map(|r| match r {
            Record::ActivityDone { activity, .. } => Some(*activity),
            _ => None,
        })
        .collect();
    // calibrate (0), prime-target (1), filler (2); long-traverse (3) never ran.
    assert_eq!(done, vec![0, 1, 2]);
    assert!(records
        .iter()
        .any(|r| matches!(r, Record::Ext(ExtRecord::Repair(_)))));
    assert_eq!(s["runs"], 1);
    assert!(log(&dir, "executive").contains("plan repair: dropped position 2"));
}

/// A perturbation (the sim's truth departs from the descriptors) that leaves no
/// remaining activity able to start: the executive notices the unexplained outcome,
/// drops them at the next boundary with the reason, and the episode ends cleanly.
#[test]
fn a_perturbation_that_exhausts_the_plan_is_repaired() {
    let dir = run_dir("repair-perturb");
    let mission = root().join("missions/repair-order.toml");
    let scenario = root().join("tests/data/scenario-repair.toml");
    let s = up(
        &[
            mission.to_str().unwrap(),
            "--policy",
            "exact",
            "--runs",
            "3",
            "--scenario",
            scenario.to_str().unwrap(),
        ],
        &dir,
    );
    let repairs = s["repairs"].as_array().unwrap();
    assert_eq!(repairs.len(), 3, "one repair per episode: {s}");
    for r in repairs {
        assert_eq!(r["at_position"], 1);
        assert_eq!(r["resources"], serde_json::json!([31]));
        let dropped: Vec<&str> = r["dropped"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d["activity"].as_str().unwrap())
            .collect();
        assert_eq!(dropped, ["prime-target", "filler"]);
        assert_eq!(r["after"], serde_json::json!([]));
    }
    // Calibrate's reward only; nothing ran after it; resources never negative.
    assert!((f(&s, "mean_reward") - 20.0).abs() < 1e-9, "{s}");
    let records = journal(&dir);
    check_invariants(&records, &[1000]);
    let done = records
        .iter()
        .filter(|r| matches!(r, Record::ActivityDone { .. }))
        .count();
    assert_eq!(done, 3);
}
