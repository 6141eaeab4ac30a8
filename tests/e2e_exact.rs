//! With `--policy exact` and the sim's truth equal to the descriptors, the mean
//! reward of 400 runs lies within 4 standard errors of the exact expected value, on
//! every shipped mission.

mod e2e_common;
use e2e_common::*;

fn check(mission: &str) {
    let dir = run_dir(&format!("exact-{mission}"));
    let path = root().join("missions").join(format!("{mission}.toml"));
    let s = up(&[path.to_str().unwrap(), "--policy", "exact", "--runs", "400", "--seed", "11"], &dir);
    let (mean, se, ev) = (f(&s, "mean_reward"), f(&s, "stderr"), f(&s, "expected_value"));
    eprintln!("{mission}: mean {mean:.4} ± {se:.4}, expected {ev:.4}, z = {:.2}", (mean - ev) / se.max(1e-12));
    assert_eq!(s["runs"].as_u64(), Some(400));
    assert!(se > 0.0, "{mission}: no spread in 400 runs?");
    assert!((mean - ev).abs() <= 4.0 * se, "{mission}: mean {mean} vs expected {ev}, stderr {se}");
    let records = journal(&dir);
    let j = from_journal(&records);
    assert_eq!(j.rewards.len(), 400);
    assert_eq!(s["decisions"].as_u64(), Some(j.decisions));
}

#[test]
fn exact_policy_matches_its_expected_value_on_every_shipped_mission() {
    let mut names: Vec<String> = std::fs::read_dir(root().join("missions"))
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().into_string().ok())
        .filter_map(|n| n.strip_suffix(".toml").map(str::to_string))
        .collect();
    names.sort();
    assert!(!names.is_empty());
    for n in names {
        check(&n);
    }
}
