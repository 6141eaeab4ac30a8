//! Smoke test of `rover bench latency`: a tiny run through the real processes must
//! produce the report shape (docs/cli.md) with sane numbers. No wall-time thresholds:
//! only counts, ordering of percentiles and the presence of every section.

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

const SAMPLES: u64 = 200;

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rover-latency-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn check_summary(where_: &str, s: &Value, expect_count: Option<u64>) {
    let f = |k: &str| -> f64 {
        s.get(k)
            .and_then(Value::as_f64)
            .unwrap_or_else(|| panic!("{where_}: missing number {k} in {s}"))
    };
    let count = s
        .get("count")
        .and_then(Value::as_u64)
        .unwrap_or_else(|| panic!("{where_}: no count in {s}"));
    if let Some(n) = expect_count {
        assert_eq!(count, n, "{where_}: count");
    }
    assert!(count > 0, "{where_}: no samples");
    let (p50, p90, p99, p999, max) = (
        f("p50_us"),
        f("p90_us"),
        f("p99_us"),
        f("p999_us"),
        f("max_us"),
    );
    assert!(p50 > 0.0, "{where_}: p50 {p50}");
    assert!(
        p50 <= p90 && p90 <= p99 && p99 <= p999 && p999 <= max,
        "{where_}: percentiles out of order: {s}"
    );
}

#[test]
fn tiny_run_reports_every_path_with_ordered_percentiles() {
    let out = out_dir("smoke");
    let run = Command::new(env!("CARGO_BIN_EXE_rover"))
        .args([
            "bench",
            "latency",
            "--quick",
            "--json",
            "--samples",
            &SAMPLES.to_string(),
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("running rover bench latency");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "exit {}: {stderr}", run.status);
    let r: Value =
        serde_json::from_slice(&run.stdout).unwrap_or_else(|e| panic!("bad JSON ({e}): {stderr}"));

    for mode in ["busy_poll", "blocking", "spin_then_block"] {
        for path in ["decision", "iceoryx2_raw", "unix_socket"] {
            let s = &r[mode][path];
            check_summary(&format!("{mode}.{path}"), s, Some(SAMPLES));
            let cpu = &r["cpu_per_decision"][mode][path];
            for k in ["client_us", "server_us", "total_us"] {
                let v = cpu[k]
                    .as_f64()
                    .unwrap_or_else(|| panic!("cpu {mode}.{path}.{k} missing: {cpu}"));
                assert!(v >= 0.0);
            }
            // The same paths under load and paced were measured too.
            check_summary(
                &format!("loaded.{mode}.{path}"),
                &r["loaded"][mode][path],
                None,
            );
            check_summary(
                &format!("paced.{mode}.{path}"),
                &r["paced"][mode][path],
                None,
            );
        }
    }

    let refresh = r["refresh"].as_array().expect("refresh rows");
    assert_eq!(refresh.len(), 4, "refresh sizes 10 kB..10 MB: {refresh:?}");
    let mut last = 0;
    for row in refresh {
        let bytes = row["bytes"].as_u64().expect("bytes");
        assert!(bytes > last, "sizes increase");
        last = bytes;
        check_summary(&format!("refresh {bytes}"), row, None);
    }
    assert!(last >= 10_000_000, "largest library is 10 MB");

    check_summary("step", &r["step"], None);
    for k in [
        "busy_decision_p50_over_raw_p50",
        "busy_decision_p99_over_raw_p99",
        "blocking_decision_p50_over_uds_p50",
    ] {
        assert!(
            r["ratios"][k]["value"].as_f64().is_some(),
            "ratio {k}: {}",
            r["ratios"]
        );
    }

    // The files the report promises.
    assert!(out.join("report.json").is_file());
    for mode in ["busy_poll", "blocking", "spin_then_block"] {
        for path in ["decision", "iceoryx2_raw", "unix_socket"] {
            let svg = out.join(format!("{mode}-{path}.svg"));
            let text =
                std::fs::read_to_string(&svg).unwrap_or_else(|e| panic!("{}: {e}", svg.display()));
            assert!(text.contains("<svg"), "{} is not an SVG", svg.display());
        }
    }
    for name in ["refresh", "step"] {
        let svg = out.join(format!("{name}.svg"));
        let text =
            std::fs::read_to_string(&svg).unwrap_or_else(|e| panic!("{}: {e}", svg.display()));
        assert!(text.contains("<svg"), "{} is not an SVG", svg.display());
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn zero_samples_is_a_user_error() {
    let out = out_dir("zero");
    let run = Command::new(env!("CARGO_BIN_EXE_rover"))
        .args(["bench", "latency", "--samples", "0", "--out"])
        .arg(&out)
        .output()
        .expect("running rover bench latency");
    assert_eq!(
        run.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let _ = std::fs::remove_dir_all(&out);
}
