//! A partially ordered plan run with the next entry chosen on board:
//! `rover up missions/ext-order.toml` (default `--order dynamic`) through the real
//! process set. The exact value of the order table's policy equals the partial-order
//! optimum (an independent DP, `structured::solve_partial`) and beats the best fixed
//! order (every linear extension solved here); the 400-run mean lies within 4
//! standard errors of it and clearly above the best fixed order; every journaled
//! choice is the table's answer at the journaled state, each entry runs once per
//! episode; and with the executive SIGKILLed mid-run the resumed executive keeps the
//! same rule (at most one choice per (episode, done set), nothing run twice).

mod e2e_common;
use e2e_common::*;

use std::path::Path;
use std::time::Duration;

use rover_executive::record::ExtRecord;
use rover_executive::record::OrderChoice;
use rover_executive::record::Record;
use rover_model::order_table::{OrderTable, ORDER_TABLE};
use rover_model::Grid;

/// Check every choice of the journal against the order table in `dir`, replaying the
/// budget from the steps; returns the number of choices of an entry.
fn check_choices(records: &[Record], dir: &Path) -> usize {
    let rm = rover_model::wire::load(Some(&dir.join("mission.toml"))).unwrap();
    let table = OrderTable::read(&dir.join(ORDER_TABLE), rm.hash).expect("the order table");
    let grid = Grid::new(&rm.wire);
    let start: Vec<usize> = grid.point(&rm.mission.initial());
    let mut budget = start.clone();
    let mut done = 0u64;
    let mut position: Option<usize> = None;
    let mut chosen = std::collections::HashSet::new();
    let mut count = 0;
    for r in records {
        match r {
            Record::EpisodeStart { .. } => {
                budget = start.clone();
                done = 0;
                position = None;
            }
            Record::Step(s) => {
                assert_eq!(
                    Some(s.position as usize),
                    position,
                    "a step off the chosen pair"
                );
                budget = s.budget_after.iter().map(|&b| b as usize).collect();
            }
            Record::Ext(ExtRecord::Order(OrderChoice {
                episode,
                done: d,
                entry,
                position: p,
                r,
                from_table,
                ..
            })) => {
                assert_eq!(*d, done, "choice at another done set than the journal's");
                assert!(
                    chosen.insert((*episode, *d)),
                    "two choices at episode {episode}, done set {d:#x}"
                );
                let flat = grid.flat(&budget);
                assert_eq!(*r as usize, flat, "choice read at another budget");
                assert!(from_table);
                match entry {
                    Some(e) => {
                        assert_eq!(table.next(done, flat), Some((*e as usize, *p as usize)));
                        assert_eq!(table.pair(*p as usize), Some((done, *e as usize)));
                        assert_eq!(done & (1 << e), 0, "entry {e} chosen twice");
                        done |= 1 << e;
                        count += 1;
                    }
                    None => assert_eq!(done, table.full()),
                }
                position = Some(*p as usize);
            }
            Record::EpisodeEnd { .. } => {
                assert_eq!(done, table.full(), "an episode ended with entries not run");
            }
            _ => {}
        }
    }
    count
}

/// The exact values, computed here: (partial-order optimum, best fixed order; beyond
/// 5,040 legal orders, the approximate order's value, which the band never falls
/// below).
fn exact_values(path: &Path) -> (f64, f64) {
    use rover_solver::extended::structured::{self, Activities, Method};
    let (m, ext) = rover_model::mission::load(path)
        .map(rover_model::Mission::into_parts)
        .unwrap();
    let po = ext.order.clone().unwrap();
    let acts = Activities::new(&m, &ext).unwrap();
    let optimum = structured::solve_partial(&m, &acts, &po).unwrap().value;
    let value = |o: &[usize]| {
        structured::solve_order(&m, &acts, o, Method::Exact)
            .unwrap()
            .value
    };
    let fixed = match structured::linear_extensions(&po, m.plan.len(), 5040) {
        Some(all) => all
            .iter()
            .map(|o| value(o))
            .fold(f64::NEG_INFINITY, f64::max),
        None => value(&structured::approximate_order(&m, &acts, &po).unwrap()),
    };
    (optimum, fixed)
}

#[test]
fn dynamic_order_beats_the_best_fixed_order() {
    let dir = run_dir("order-dynamic");
    let path = root().join("missions/ext-order.toml");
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
    let (optimum, fixed) = exact_values(&path);
    let po = &s["partial_order"];
    assert_eq!(po["run"], "dynamic", "{po}");
    let dynamic = f(po, "dynamic_value");
    assert!(
        (dynamic - optimum).abs() < 1e-9,
        "table {dynamic} vs optimum {optimum}"
    );
    assert!((f(po, "order_value") - fixed).abs() < 1e-9, "{po}");
    assert!(
        dynamic > fixed + 1.0,
        "the mission does not need the dynamic choice"
    );
    let (mean, se, ev) = (
        f(&s, "mean_reward"),
        f(&s, "stderr"),
        f(&s, "expected_value"),
    );
    eprintln!(
        "ext-order: mean {mean:.4} ± {se:.4}; exact dynamic {dynamic:.4}, best fixed {fixed:.4}; z = {:.2} vs dynamic, {:.2} vs fixed",
        (mean - dynamic) / se,
        (mean - fixed) / se
    );
    assert!((ev - dynamic).abs() < 1e-9);
    assert_eq!(s["runs"].as_u64(), Some(400));
    assert!(
        (mean - dynamic).abs() <= 4.0 * se,
        "mean {mean} vs {dynamic} ± {se}"
    );
    assert!(
        mean - fixed > 2.0 * se,
        "mean {mean} not above the fixed order {fixed}"
    );
    // More than one order ran: the choice really depends on the resources left.
    assert!(po["orders_run"].as_array().unwrap().len() >= 2, "{po}");
    let records = journal(&dir);
    let j = from_journal(&records);
    assert_eq!(j.rewards.len(), 400);
    check_invariants(
        &records,
        &rover_model::wire::load(Some(&dir.join("mission.toml")))
            .unwrap()
            .mission
            .initial(),
    );
    assert_eq!(check_choices(&records, &dir), 400 * 4);
}

/// Beyond the exact limit of the process set (2,304 pairs > 1,024 plan positions) the
/// banded approximation runs: its exact value lies between the approximate fixed
/// order it is built around and the exact optimum (solved here), and the mean agrees
/// with it.
#[test]
fn banded_order_table_runs_big_plans() {
    let dir = run_dir("order-big");
    let path = root().join("missions/ext-order-big.toml");
    let s = up(
        &[path.to_str().unwrap(), "--runs", "200", "--seed", "3"],
        &dir,
    );
    let (optimum, fixed) = exact_values(&path);
    let po = &s["partial_order"];
    assert!(
        po["dynamic_method"].as_str().unwrap().starts_with("banded"),
        "{po}"
    );
    let v = f(po, "dynamic_value");
    assert!(
        v >= fixed - 1e-9 && v <= optimum + 1e-9,
        "{fixed} <= {v} <= {optimum}"
    );
    assert!(po["pairs"].as_u64().unwrap() <= rover_transport::msg::MAX_PLAN as u64);
    let (mean, se) = (f(&s, "mean_reward"), f(&s, "stderr"));
    eprintln!("ext-order-big: mean {mean:.4} ± {se:.4}; banded {v:.4}, optimum {optimum:.4}, best fixed {fixed:.4}");
    assert!((mean - v).abs() <= 4.0 * se, "mean {mean} vs {v} ± {se}");
    let records = journal(&dir);
    assert_eq!(check_choices(&records, &dir), 200 * 10);
}

#[test]
fn fixed_order_is_still_available() {
    let dir = run_dir("order-fixed");
    let path = root().join("missions/ext-order.toml");
    let s = up(
        &[path.to_str().unwrap(), "--order", "fixed", "--runs", "20"],
        &dir,
    );
    let (_, fixed) = exact_values(&path);
    assert_eq!(s["partial_order"]["run"], "fixed");
    assert!((f(&s, "expected_value") - fixed).abs() < 1e-9, "{s}");
    assert!(!dir.join(ORDER_TABLE).exists());
}

fn choices(dir: &Path) -> usize {
    journal_count(dir, |r| matches!(r, Record::Ext(ExtRecord::Order(_))))
}

#[test]
fn killed_executive_resumes_the_same_order() {
    let dir = run_dir("order-kill");
    let path = root().join("missions/ext-order.toml");
    let child = up_command(
        &[
            path.to_str().unwrap(),
            "--policy",
            "exact",
            "--runs",
            "150",
            "--seed",
            "7",
            "--timeout-s",
            "400",
        ],
        &dir,
    )
    .spawn()
    .unwrap();
    let kills = kill_at_progress(
        &dir,
        &[("executive", 100), ("compiler", 250), ("executive", 401)],
        choices,
        Duration::from_secs(300),
    );
    let s = parse(&child.wait_with_output().unwrap());
    assert!(kills >= 3, "only {kills} kills landed");
    assert!(s["restarts"].as_u64().unwrap() >= 3, "{s}");
    assert_eq!(s["runs"].as_u64(), Some(150));
    let records = journal(&dir);
    let rm = rover_model::wire::load(Some(&dir.join("mission.toml"))).unwrap();
    check_invariants(&records, &rm.mission.initial());
    assert_eq!(check_choices(&records, &dir), 150 * 4);
    let (mean, se, ev) = (
        f(&s, "mean_reward"),
        f(&s, "stderr"),
        f(&s, "expected_value"),
    );
    eprintln!("ext-order with kills: mean {mean:.4} ± {se:.4}, exact {ev:.4}");
    assert!((mean - ev).abs() <= 4.0 * se);
}
