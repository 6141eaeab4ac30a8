//! `rover up` end to end: the real binary, four real processes; the summary must be
//! exactly what the journal says.

mod e2e_common;
use e2e_common::*;

#[test]
fn single_run_summary_matches_the_journal() {
    let dir = run_dir("single");
    let mission = root().join("missions/picture-demo.toml");
    let s = up(
        &[mission.to_str().unwrap(), "--runs", "3", "--seed", "7"],
        &dir,
    );
    let records = journal(&dir);
    let j = from_journal(&records);
    check_invariants(&records, &[600, 40]);
    assert_eq!(s["runs"].as_u64(), Some(3));
    assert_eq!(j.rewards.len(), 3);
    let mean = j.rewards.iter().sum::<f64>() / 3.0;
    assert!(
        (f(&s, "mean_reward") - mean).abs() < 1e-9,
        "summary {s} vs journal mean {mean}"
    );
    assert_eq!(s["decisions"].as_u64(), Some(j.decisions));
    assert_eq!(s["fallback_decisions"].as_u64(), Some(j.fallbacks));
    // picture-demo: 2 activities x 2 levels per run.
    assert_eq!(j.decisions, 12);
    for key in ["stderr", "expected_value", "restarts"] {
        assert!(s[key].is_number(), "summary lacks {key}: {s}");
    }
    for key in ["p50", "p99", "max"] {
        assert!(
            s["decision_latency_us"][key].is_number(),
            "latency lacks {key}: {s}"
        );
    }
    let on_disk: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(on_disk["mean_reward"], s["mean_reward"]);
    assert!(log(&dir, "controller").contains("switched to library epoch 1"));
}

#[test]
fn a_bad_mission_is_a_user_error() {
    let dir = run_dir("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\nquality_levels = 1\n").unwrap();
    let out = rover()
        .args(["up", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = rover()
        .args(["up", "--policy", "nonsense"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
}

#[test]
fn same_seed_same_rewards() {
    let mission = root().join("missions/picture-demo.toml");
    let a = run_dir("seed-a");
    let b = run_dir("seed-b");
    let sa = up(
        &[mission.to_str().unwrap(), "--runs", "20", "--seed", "3"],
        &a,
    );
    let sb = up(
        &[mission.to_str().unwrap(), "--runs", "20", "--seed", "3"],
        &b,
    );
    assert_eq!(
        from_journal(&journal(&a)).rewards,
        from_journal(&journal(&b)).rewards
    );
    assert_eq!(sa["mean_reward"], sb["mean_reward"]);
}
