//! With `--policy exact` and the sim's truth equal to the descriptors, the mean
//! reward of 400 runs lies within 4 standard errors of the exact expected value, on
//! every shipped mission.

mod e2e_common;
use e2e_common::*;

fn check(mission: &str) {
    let dir = run_dir(&format!("exact-{mission}"));
    let path = root().join("missions").join(format!("{mission}.toml"));
    let s = up(
        &[
            path.to_str().unwrap(),
            "--policy",
            "exact",
            "--runs",
            "400",
            "--seed",
            "11",
        ],
        &dir,
    );
    let (mean, se, ev) = (
        f(&s, "mean_reward"),
        f(&s, "stderr"),
        f(&s, "expected_value"),
    );
    eprintln!(
        "{mission}: mean {mean:.4} ± {se:.4}, expected {ev:.4}, z = {:.2}",
        (mean - ev) / se.max(1e-12)
    );
    assert_eq!(s["runs"].as_u64(), Some(400));
    // A mission whose outcome never varies (se = 0) must hit the value exactly.
    assert!(
        (mean - ev).abs() <= 4.0 * se + 1e-9,
        "{mission}: mean {mean} vs expected {ev}, stderr {se}"
    );
    let records = journal(&dir);
    let j = from_journal(&records);
    assert_eq!(j.rewards.len(), 400);
    assert_eq!(s["decisions"].as_u64(), Some(j.decisions));
}

// One test per shipped base mission. The long plans (36 and 100 steps: 30k-100k
// journaled, fsync'd steps for 400 runs) take about 40 s together on an idle 2-core
// machine, minutes on a loaded one.
#[test]
fn picture_demo() {
    check("picture-demo");
}

#[test]
fn sol_default() {
    check("sol-default");
}

#[test]
fn single_pru() {
    check("single-pru");
}

#[test]
fn quality_dependency() {
    check("quality-dependency");
}

#[test]
fn risky() {
    check("risky");
}

#[test]
fn tight_long() {
    check("tight-long");
}

#[test]
fn sol_100() {
    check("sol-100");
}

// Extension missions (renewable resources, abort, retry keys) are checked against
// the extended solver's exact value by tests/e2e_ext.rs.

#[test]
fn repair_order() {
    check("repair-order");
}

// Partially ordered plans: ext-partial with `--order fixed` is checked against that
// order's exact value by tests/e2e_ext.rs (`partial_order_runs_its_best_fixed_order`);
// the on-board order choice (ext-order, ext-order-big) by tests/e2e_order.rs. Task
// graphs: ext-graph, 400 runs through the process set, by tests/e2e_graph.rs.

/// Missions added to missions/ later must be listed above.
#[test]
fn every_shipped_mission_has_a_test() {
    let listed = [
        "picture-demo",
        "sol-default",
        "single-pru",
        "quality-dependency",
        "risky",
        "tight-long",
        "sol-100",
        "ext-abort",
        "ext-renewable",
        "ext-retry",
        "repair-order",
        "ext-graph",
        "ext-partial",
        "ext-unbounded",
        "ext-order",
        "ext-order-big",
    ];
    for e in std::fs::read_dir(root().join("missions"))
        .unwrap()
        .flatten()
    {
        let name = e.file_name().into_string().unwrap();
        if let Some(n) = name.strip_suffix(".toml") {
            assert!(listed.contains(&n), "missions/{name} has no e2e_exact test");
        }
    }
}
