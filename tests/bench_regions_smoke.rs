//! Smoke test of `rover bench regions --json`: a small mission must produce every
//! named piece for every estimator, with ordered percentiles and ratios that are the
//! medians over the bounds. No wall-time thresholds.

use std::process::Command;

use serde_json::Value;

const PIECES: [&str; 4] = [
    "oc_estimate",
    "region_choice",
    "region_lookup",
    "policy_lookup",
];

fn num(v: &Value, k: &str, at: &str) -> f64 {
    v.get(k)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("{at}: missing number `{k}` in {v}"))
}

#[test]
fn small_mission_reports_every_piece_per_estimator() {
    let run = Command::new(env!("CARGO_BIN_EXE_rover"))
        .args([
            "bench",
            "regions",
            "--json",
            "--no-cache",
            "--regions",
            "4",
            "--samples",
            "50",
            "missions/picture-demo.toml",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("running rover bench regions");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "exit {}: {stderr}", run.status);
    let r: Value =
        serde_json::from_slice(&run.stdout).unwrap_or_else(|e| panic!("bad JSON ({e}): {stderr}"));
    assert_eq!(r["regions"], 4);
    let bounds = &r["bounds"];
    let oc_bound = num(bounds, "oc_estimate_ns", "bounds");
    let lookup_bound = num(bounds, "policy_lookup_ns", "bounds");
    assert_eq!(num(bounds, "region_lookup_ns", "bounds"), lookup_bound);
    let missions = r["missions"].as_array().expect("missions array");
    assert_eq!(missions.len(), 1);
    let m = &missions[0];
    assert_eq!(m["mission"], "picture-demo");
    assert!(m["queries"].as_u64().unwrap_or(0) > 0, "no queries: {m}");
    let names: Vec<&str> = m["estimators"]
        .as_array()
        .expect("estimators array")
        .iter()
        .map(|e| e["estimator"].as_str().expect("estimator name"))
        .collect();
    assert_eq!(names, ["learned", "lagrange", "curves"]);
    for e in m["estimators"].as_array().unwrap() {
        let at = e["estimator"].as_str().unwrap();
        for piece in PIECES {
            let t = &e[piece];
            let (p50, p99, max) = (
                num(t, "p50_ns", at),
                num(t, "p99_ns", at),
                num(t, "max_ns", at),
            );
            assert!(p50 > 0.0 && p50 <= p99 && p99 <= max, "{at}.{piece}: {t}");
            assert!(t["samples"].as_u64().unwrap_or(0) > 0, "{at}.{piece}: {t}");
        }
        assert_eq!(e["oc_estimate"]["samples"], 50, "{at}");
        let ratios = &e["ratios"];
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
        assert!(close(
            num(ratios, "oc_estimate_p50", at),
            num(&e["oc_estimate"], "p50_ns", at) / oc_bound
        ));
        assert!(close(
            num(ratios, "policy_lookup_p99", at),
            num(&e["policy_lookup"], "p99_ns", at) / lookup_bound
        ));
        for k in [
            "region_lookup_p50",
            "region_lookup_p99",
            "policy_lookup_p50",
            "oc_estimate_p99",
        ] {
            num(ratios, k, at);
        }
        assert_eq!(e["cached"], false, "{at}: --no-cache must train");
    }
}

#[test]
fn bad_mission_is_one_clear_error() {
    let run = Command::new(env!("CARGO_BIN_EXE_rover"))
        .args(["bench", "regions", "--json", "no-such-mission.toml"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("running rover bench regions");
    assert_eq!(run.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("no-such-mission.toml"), "{stderr}");
    assert!(run.stdout.is_empty());
}
