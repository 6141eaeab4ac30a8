//! Extension missions through the real process set: `rover up M --policy
//! exact` on the renewable, abort and retry missions, and on a partially ordered plan
//! (run in the best fixed order, chosen at start). The Monte-Carlo mean of 400 runs
//! lies within 4 standard errors of the extended solver's exact value; the journal's
//! resource accounting follows the extension semantics (renewals clamped at the
//! capacity, aborts spending what was left, never negative); `--policy regions:N` is
//! refused; and a mission whose executive and sim are SIGKILLed mid-run still
//! completes every run with the same accounting and an unbiased mean.

mod e2e_common;
use e2e_common::*;

use std::path::Path;
use std::time::{Duration, Instant};

use rover_executive::record::ExtRecord;
use rover_executive::record::Record;

/// Journal invariants of an extension mission: per episode, every extension step
/// starts from the previous step's resources, ends at `min(before - used + renewed,
/// capacity)`, never above the capacity; aborted steps have quality 0 and renew
/// nothing; each (episode, position, level, attempt) is journaled once.
fn check_ext_journal(records: &[Record], mission: &Path) -> (u64, u64) {
    let rm = rover_model::wire::load(Some(mission)).unwrap();
    let cap = rm.ext.capacity.clone();
    let mut left = rm.mission.initial();
    let mut seen = std::collections::BTreeSet::new();
    let (mut steps, mut aborted) = (0u64, 0u64);
    for r in records {
        match r {
            Record::EpisodeStart { .. } => left = rm.mission.initial(),
            Record::Step(_) => panic!("a base step in an extension mission's journal"),
            Record::Ext(ExtRecord::Step(e)) => {
                let s = &e.step;
                assert!(
                    seen.insert((s.episode, s.position, s.level, e.attempt)),
                    "attempt journaled twice: {e:?}"
                );
                for k in 0..left.len() {
                    assert!(
                        s.used[k] <= left[k],
                        "used more than left: {e:?} (left {left:?})"
                    );
                    let want = (left[k] - s.used[k] + e.renewed[k]).min(cap[k]);
                    assert_eq!(s.resources_after[k], want, "accounting of {e:?}");
                    assert!(s.resources_after[k] <= cap[k]);
                }
                if s.status == rover_transport::msg::OutcomeStatus::Aborted as u32 {
                    aborted += 1;
                    assert_eq!(s.quality_out, 0);
                    assert!(e.renewed.iter().all(|&x| x == 0));
                }
                left = s.resources_after.clone();
                steps += 1;
            }
            Record::EpisodeEnd { resources_left, .. } => assert_eq!(resources_left, &left),
            _ => {}
        }
    }
    (steps, aborted)
}

fn check(mission: &str) -> serde_json::Value {
    let dir = run_dir(&format!("ext-{mission}"));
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
        "{mission}: mean {mean:.4} ± {se:.4}, exact extended value {ev:.4}, z = {:.2}; {}",
        (mean - ev) / se.max(1e-12),
        s["extensions"]
    );
    let rm = rover_model::wire::load(Some(&path)).unwrap();
    let exact = rover_solver::extended::solve(&rm.mission, &rm.ext)
        .unwrap()
        .value;
    assert!(
        (ev - exact).abs() < 1e-9,
        "summary's expected value {ev} vs {exact}"
    );
    assert_eq!(s["runs"].as_u64(), Some(400));
    assert!(
        (mean - ev).abs() <= 4.0 * se + 1e-9,
        "{mission}: mean {mean} vs expected {ev}, stderr {se}"
    );
    let records = journal(&dir);
    let (steps, aborted) = check_ext_journal(&records, &path);
    assert_eq!(s["decisions"].as_u64(), Some(steps));
    assert_eq!(s["extensions"]["attempts"].as_u64(), Some(steps));
    assert_eq!(s["extensions"]["aborted"].as_u64(), Some(aborted));
    s
}

#[test]
fn renewable_matches_the_exact_extended_value() {
    let s = check("ext-renewable");
    // The recharge is used (the base model would skip it).
    assert!(s["extensions"]["renewals"].as_u64().unwrap() > 0, "{s}");
}

#[test]
fn abort_matches_the_exact_extended_value() {
    let s = check("ext-abort");
    assert!(s["extensions"]["aborted"].as_u64().unwrap() > 0, "{s}");
}

#[test]
fn retry_matches_the_exact_extended_value() {
    let s = check("ext-retry");
    assert!(s["extensions"]["retries"].as_u64().unwrap() > 0, "{s}");
}

#[test]
fn unbounded_retries_match_the_exact_extended_value() {
    let s = check("ext-unbounded");
    // With no bound the executive retries beyond any fixed K the wire mission could
    // hold: one stationary row per level serves every attempt.
    assert!(s["extensions"]["retries"].as_u64().unwrap() > 0, "{s}");
}

/// With `--order fixed`, a partially ordered plan runs in one fixed order chosen at start by `rover up`: the
/// order reported is legal and is the best of every linear extension (each solved
/// exactly here, independently), the journal follows it, and the Monte-Carlo mean of
/// 400 runs lies within 4 standard errors of that order's exact value (the policy the
/// process set actually runs), which is reported next to the dynamic optimum.
#[test]
fn partial_order_runs_its_best_fixed_order() {
    use rover_solver::extended::structured::{self, Activities, Method};
    let dir = run_dir("ext-partial");
    let path = root().join("missions/ext-partial.toml");
    let s = up(
        &[
            path.to_str().unwrap(),
            "--policy",
            "exact",
            "--order",
            "fixed",
            "--runs",
            "400",
            "--seed",
            "11",
        ],
        &dir,
    );
    let po = &s["partial_order"];
    let order: Vec<usize> = po["positions"]
        .as_array()
        .unwrap_or_else(|| panic!("no partial_order in {s}"))
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    let (m, ext) = rover_model::mission::load(&path)
        .map(rover_model::Mission::into_parts)
        .unwrap();
    let porder = ext.order.clone().unwrap();
    let acts = Activities::new(&m, &ext).unwrap();
    let n = m.plan.len();
    let all = structured::linear_extensions(&porder, n, 5040).unwrap();
    assert!(all.contains(&order), "{order:?} is not a legal order");
    let value = |o: &[usize]| {
        structured::solve_order(&m, &acts, o, Method::Exact)
            .unwrap()
            .value
    };
    let run_value = value(&order);
    let best = all
        .iter()
        .map(|o| value(o))
        .fold(f64::NEG_INFINITY, f64::max);
    let dynamic = structured::solve_partial(&m, &acts, &porder).unwrap().value;
    assert!(
        (run_value - best).abs() < 1e-9,
        "{run_value} vs best {best}"
    );
    assert!(run_value <= dynamic + 1e-9);
    let (mean, se, ev) = (
        f(&s, "mean_reward"),
        f(&s, "stderr"),
        f(&s, "expected_value"),
    );
    eprintln!(
        "ext-partial: order {order:?}, mean {mean:.4} ± {se:.4}, exact value of the order {run_value:.4}, dynamic optimum {dynamic:.4}, file order {:.4}, z = {:.2}",
        value(&(0..n).collect::<Vec<_>>()),
        (mean - run_value) / se.max(1e-12)
    );
    assert!((ev - run_value).abs() < 1e-9, "summary {ev} vs {run_value}");
    assert!((f(po, "order_value") - run_value).abs() < 1e-9, "{po}");
    assert!((f(po, "dynamic_optimum") - dynamic).abs() < 1e-9, "{po}");
    assert_eq!(s["runs"].as_u64(), Some(400));
    assert!(
        (mean - run_value).abs() <= 4.0 * se + 1e-9,
        "mean {mean} vs {run_value}, stderr {se}"
    );
    // The journal runs the entries in that order, every position once per episode.
    let records = journal(&dir);
    let j = from_journal(&records);
    assert_eq!(j.rewards.len(), 400);
    assert_eq!(s["decisions"].as_u64(), Some(j.decisions));
    let want: Vec<u32> = order.iter().map(|&i| m.plan[i].activity as u32).collect();
    let mut seen = std::collections::HashMap::new();
    for r in &records {
        if let Record::Step(st) = r {
            assert_eq!(st.activity, want[st.position as usize], "{st:?}");
            *seen.entry(st.episode).or_insert(0u32) |= 1 << st.position;
        }
    }
    assert_eq!(seen.len(), 400);
    assert!(seen.values().all(|&m| m == (1 << n) - 1));
}

#[test]
fn regions_policy_is_refused_on_an_extension_file() {
    let path = root().join("missions/ext-retry.toml");
    let out = rover()
        .args(["up", path.to_str().unwrap(), "--policy", "regions:4"])
        .arg("--run-dir")
        .arg(run_dir("ext-regions"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--policy regions:N is not available"), "{err}");
}

fn ext_steps(dir: &Path) -> usize {
    journal_count(dir, |r| matches!(r, Record::Ext(_)))
}

/// SIGKILL the executive twice and the sim once in the middle of a retry mission:
/// the set restarts them, the executive resumes from its journal (attempts included),
/// every run completes once, the accounting holds and the mean stays unbiased.
#[test]
fn killed_mid_ext_mission_resumes_exactly() {
    let dir = run_dir("ext-kill");
    let path = root().join("missions/ext-retry.toml");
    let child = up_command(
        &[
            path.to_str().unwrap(),
            "--policy",
            "exact",
            "--runs",
            "300",
            "--seed",
            "5",
            "--timeout-s",
            "400",
        ],
        &dir,
    )
    .spawn()
    .unwrap();
    let kills = kill_at_progress(
        &dir,
        &[("executive", 150), ("sim", 400), ("executive", 700)],
        ext_steps,
        Duration::from_secs(300),
    );
    let out = child.wait_with_output().unwrap();
    let s = parse(&out);
    assert!(kills >= 3, "only {kills} kills landed");
    assert_eq!(s["runs"].as_u64(), Some(300));
    assert!(s["restarts"].as_u64().unwrap() >= 3, "{s}");
    let records = journal(&dir);
    let (steps, _) = check_ext_journal(&records, &path);
    let ends = records
        .iter()
        .filter(|r| matches!(r, Record::EpisodeEnd { .. }))
        .count();
    assert_eq!(ends, 300);
    assert_eq!(s["decisions"].as_u64(), Some(steps));
    let (mean, se, ev) = (
        f(&s, "mean_reward"),
        f(&s, "stderr"),
        f(&s, "expected_value"),
    );
    eprintln!("ext-retry with kills: mean {mean:.4} ± {se:.4}, exact {ev:.4}");
    assert!((mean - ev).abs() <= 4.0 * se + 1e-9);
}

/// A plan update on an extension mission: the compiler re-solves the extended plan
/// and publishes its library; the executive applies the update between activities
/// and completes with the extension accounting intact.
#[test]
fn an_uplink_on_an_extension_mission_is_applied() {
    let dir = run_dir("ext-uplink");
    let path = root().join("missions/ext-renewable.toml");
    let child = rover()
        .args(["up", path.to_str().unwrap(), "--policy", "exact"])
        .args(["--speed", "50", "--json", "--run-dir"])
        .arg(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while ext_steps(&dir) < 1 {
        assert!(start.elapsed() < Duration::from_secs(60), "never started");
        std::thread::sleep(Duration::from_millis(10));
    }
    let out = rover()
        .arg("uplink")
        .arg(root().join("tests/data/uplink-ext-renewable.toml"))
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
    assert_eq!(up["applied"], true, "{up}");
    assert_eq!(up["repaired"], false, "{up}");
    let s = parse(&child.wait_with_output().unwrap());
    assert_eq!(s["plan_updates"], 1, "{s}");
    assert!(s["library_refreshes"].as_u64().unwrap() >= 2, "{s}");
    let records = journal(&dir);
    check_ext_journal(&records, &path);
    let (at, plan) = records
        .iter()
        .find_map(|r| match r {
            Record::PlanChange {
                at_position, plan, ..
            } => Some((*at_position as usize, plan.clone())),
            _ => None,
        })
        .unwrap();
    assert_eq!(plan.len(), at + 3);
    let done = records
        .iter()
        .filter(|r| matches!(r, Record::ActivityDone { .. }))
        .count();
    assert_eq!(done, at + 3);
}
