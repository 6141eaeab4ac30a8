//! Task graphs inside a PRU through the real process set: `rover up
//! missions/ext-graph.toml`. The controller serves the exact graph policy (the frontier
//! state is the decision row), the executive steps through the graph and the sim
//! executes. The Monte-Carlo mean of 400 runs lies within 4 standard errors of
//! `rover solve --json`'s exact value; the journal walks each graph activity from its
//! empty frontier through ready levels only, one level per step, with the input
//! qualities of the graph (min for `after`, max for `after_any`); and an executive
//! SIGKILLed with a command in flight in the middle of a graph (and the sim and the
//! executive killed again later) resumes with every command executed exactly once.

mod e2e_common;
use e2e_common::*;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::time::{Duration, Instant};

use rover_executive::record::Record;
use rover_executive::record::{ExtRecord, GraphStep};
use rover_journal::Journal;
use rover_model::wire::RoleMission;

fn mission_path() -> std::path::PathBuf {
    root().join("missions/ext-graph.toml")
}

/// What the journal of a graph mission showed.
#[derive(Debug, Default)]
struct GraphFacts {
    /// Level steps (graph and sequence levels).
    steps: u64,
    /// Commands per id, from the graph steps.
    commanded: BTreeMap<u64, GraphStep>,
    /// Commands per id, from the sequence levels (the traverse).
    sequence: BTreeMap<u64, rover_executive::record::ExtStep>,
    /// "sample" activities whose scoop succeeded (quality 2), by whether the drill ran.
    scoop_ok_drill_run: u64,
    scoop_ok_drill_skipped: u64,
    /// "sample" activities whose scoop failed and whose drill ran.
    scoop_failed_drill_run: u64,
}

/// Check the journal of an ext-graph run (see the module doc); panics on the first
/// violation.
fn check_graph_journal(records: &[Record], rm: &RoleMission) -> GraphFacts {
    let nq = rm.mission.quality_levels;
    let mut facts = GraphFacts::default();
    let mut left = rm.mission.initial();
    let mut seen = BTreeSet::new();
    // Per (episode, position): the graph steps so far.
    let mut open: Vec<GraphStep> = Vec::new();
    for r in records {
        match r {
            Record::EpisodeStart { .. } => {
                left = rm.mission.initial();
                open.clear();
            }
            Record::Step(_) => panic!("a base step in an extension mission's journal"),
            Record::Ext(ExtRecord::Graph(gst)) => {
                let s = &gst.ext.step;
                let g = rm
                    .graph(s.activity as usize)
                    .unwrap_or_else(|| panic!("graph step of a sequence activity: {gst:?}"));
                assert!(
                    seen.insert((s.episode, s.position, s.level)),
                    "level journaled twice: {gst:?}"
                );
                let want_from = open.last().map_or(0, |p| p.frontier_after);
                assert_eq!(gst.frontier, want_from, "frontier chain broken at {gst:?}");
                let (from, l) = (gst.frontier as usize, s.level as usize);
                assert!(g.states.ready(from, l), "level not ready: {gst:?}");
                assert_eq!(s.quality_in as usize, g.states.input(from, l), "{gst:?}");
                assert_eq!(
                    gst.frontier_after as usize,
                    g.states.succ[from][l * nq + s.quality_out as usize],
                    "{gst:?}"
                );
                if s.module == 0 {
                    assert_eq!(
                        (s.command_id, gst.choice),
                        (0, 0),
                        "a skip commanded: {gst:?}"
                    );
                } else {
                    assert_eq!(
                        g.choices.decode(gst.choice as usize),
                        Some((l, s.module as usize)),
                        "{gst:?}"
                    );
                    assert!(
                        facts.commanded.insert(s.command_id, gst.clone()).is_none(),
                        "command id {} journaled twice",
                        s.command_id
                    );
                }
                for (k, &have) in left.iter().enumerate() {
                    assert!(s.used[k] <= have, "used more than left: {gst:?}");
                    assert_eq!(s.resources_after[k], have - s.used[k], "{gst:?}");
                }
                left = s.resources_after.clone();
                facts.steps += 1;
                open.push(gst.clone());
            }
            Record::Ext(ExtRecord::Step(e)) => {
                let s = &e.step;
                assert!(rm.graph(s.activity as usize).is_none(), "{e:?}");
                assert!(seen.insert((s.episode, s.position, s.level)), "{e:?}");
                if s.command_id != 0 {
                    assert!(
                        facts.sequence.insert(s.command_id, e.clone()).is_none(),
                        "command id {} journaled twice",
                        s.command_id
                    );
                }
                left = s.resources_after.clone();
                facts.steps += 1;
            }
            Record::ActivityDone {
                activity, quality, ..
            } => {
                let Some(g) = rm.graph(*activity as usize) else {
                    continue;
                };
                let levels = rm.mission.activities[*activity as usize].levels.len();
                assert_eq!(open.len(), levels, "graph activity ended early: {open:?}");
                let end = open.last().unwrap().frontier_after as usize;
                assert!(g.states.finished(end));
                assert_eq!(*quality as usize, g.states.final_quality(end));
                if rm.mission.activities[*activity as usize].name == "sample" {
                    let q_of = |l: u32| open.iter().find(|p| p.ext.step.level == l).unwrap();
                    let (scoop, drill) = (q_of(0), q_of(1));
                    let drilled = drill.ext.step.module != 0;
                    match (
                        scoop.ext.step.module != 0,
                        scoop.ext.step.quality_out,
                        drilled,
                    ) {
                        (true, 2, true) => facts.scoop_ok_drill_run += 1,
                        (true, 2, false) => facts.scoop_ok_drill_skipped += 1,
                        (_, _, true) => facts.scoop_failed_drill_run += 1,
                        _ => {}
                    }
                }
                open.clear();
            }
            Record::EpisodeEnd { resources_left, .. } => assert_eq!(resources_left, &left),
            _ => {}
        }
    }
    facts
}

/// At most once at the sim: each command id executed once, and every commanded level
/// (graph or sequence) journaled the sim's outcome of that very command. Returns the
/// number of commands the sim executed.
fn check_sim_once(dir: &Path, facts: &GraphFacts) -> usize {
    let sim = Journal::<rover_sim::Executed>::read(&dir.join(rover_sim::SIM_JOURNAL))
        .expect("reading the sim journal");
    let mut by_id = BTreeMap::new();
    for e in &sim.records {
        assert!(
            by_id.insert(e.command_id, e).is_none(),
            "the sim executed command {} twice",
            e.command_id
        );
    }
    let steps = facts
        .commanded
        .iter()
        .map(|(id, g)| (id, &g.ext.step))
        .chain(facts.sequence.iter().map(|(id, e)| (id, &e.step)));
    for (id, s) in steps {
        let e = by_id
            .get(id)
            .unwrap_or_else(|| panic!("command {id} is not in the sim journal"));
        assert_eq!(
            (e.episode, e.quality_out),
            (s.episode, s.quality_out),
            "{id}"
        );
        assert_eq!(&e.used[..s.used.len()], &s.used[..], "command {id}");
    }
    sim.records.len()
}

/// The exact value `rover solve --json` reports for the mission.
fn solve_value() -> f64 {
    let out = rover()
        .args(["solve", mission_path().to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["extensions"], serde_json::json!(["task-graph"]), "{v}");
    f(&v, "value")
}

#[test]
fn graph_mission_matches_the_exact_value() {
    let dir = run_dir("graph-400");
    let path = mission_path();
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
    let exact = solve_value();
    let (mean, se, ev) = (
        f(&s, "mean_reward"),
        f(&s, "stderr"),
        f(&s, "expected_value"),
    );
    eprintln!(
        "ext-graph: mean {mean:.4} ± {se:.4}, exact {exact:.4}, z = {:.2}; {}",
        (mean - exact) / se.max(1e-12),
        s["extensions"]
    );
    assert!((ev - exact).abs() < 1e-9, "summary {ev} vs solve {exact}");
    assert_eq!(s["runs"].as_u64(), Some(400));
    assert!(
        (mean - exact).abs() <= 4.0 * se + 1e-9,
        "mean {mean} vs exact {exact}, stderr {se}"
    );
    let rm = rover_model::wire::load(Some(&path)).unwrap();
    let facts = check_graph_journal(&journal(&dir), &rm);
    assert_eq!(s["decisions"].as_u64(), Some(facts.steps));
    // 400 episodes x (3 + 3 + 3 + 1) levels, every one a decision.
    assert_eq!(facts.steps, 400 * 10);
    // The graph's point: the drill runs when the scoop failed and is skipped when it
    // worked (the sequence reading would always drill).
    eprintln!(
        "sample: scoop worked, drill skipped {} / run {}; scoop failed, drill run {}",
        facts.scoop_ok_drill_skipped, facts.scoop_ok_drill_run, facts.scoop_failed_drill_run
    );
    assert!(facts.scoop_ok_drill_skipped > 100, "{facts:?}");
    assert!(facts.scoop_failed_drill_run > 100, "{facts:?}");
    check_sim_once(&dir, &facts);
}

fn graph_steps(dir: &Path) -> usize {
    journal_count(dir, |r| matches!(r, Record::Ext(ExtRecord::Graph(_))))
}

/// The executive is paused by the test hook right after journaling its second
/// command (the second level of the first "sample" graph: its frontier is not
/// empty) and SIGKILLed there; later the sim and the executive are killed again at
/// random points. The set restarts them, the executive re-sends the command in flight
/// from the same frontier state, every command is executed once, every graph walk is
/// complete and the mean stays within 4 standard errors of the exact value.
#[test]
fn executive_killed_mid_graph_resumes_exactly() {
    let dir = run_dir("graph-kill");
    let path = mission_path();
    let child = up_command(
        &[
            path.to_str().unwrap(),
            "--policy",
            "exact",
            "--runs",
            "80",
            "--seed",
            "5",
            "--timeout-s",
            "400",
        ],
        &dir,
    )
    .env(rover_model::testhook::ENV, "executive:commanded:2")
    .spawn()
    .unwrap();
    let start = Instant::now();
    let marker = rover_model::testhook::marker(&dir, "executive", "commanded");
    let paused = loop {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "hook never fired"
        );
        if let Some(pid) = std::fs::read_to_string(&marker)
            .ok()
            .and_then(|s| s.trim().parse::<u32>().ok())
        {
            break pid;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    // The in-flight command is the journal's last record, mid-graph.
    let at_kill = journal(&dir);
    let Some(Record::Commanded {
        command_id: in_flight,
        position,
        ..
    }) = at_kill.last().cloned()
    else {
        panic!(
            "the last record at the hook is not a command: {:?}",
            at_kill.last()
        );
    };
    let before: Vec<&GraphStep> = at_kill
        .iter()
        .filter_map(|r| match r {
            Record::Ext(ExtRecord::Graph(g)) if g.ext.step.position == position => Some(g),
            _ => None,
        })
        .collect();
    assert!(
        before.last().is_some_and(|g| g.frontier_after != 0),
        "not mid-graph: {before:?}"
    );
    assert!(kill(paused), "SIGKILL of the paused executive");
    let kills = 1 + kill_at_progress(
        &dir,
        &[("sim", 300), ("executive", 550)],
        graph_steps,
        Duration::from_secs(300),
    );
    let s = parse(&child.wait_with_output().unwrap());
    assert!(kills >= 3, "only {kills} kills landed");
    assert_eq!(s["runs"].as_u64(), Some(80));
    assert!(s["restarts"].as_u64().unwrap() >= 3, "{s}");
    let records = journal(&dir);
    let rm = rover_model::wire::load(Some(&path)).unwrap();
    let facts = check_graph_journal(&records, &rm);
    // The command in flight at the kill finished once, as the next level of its graph.
    let resumed = &facts.commanded[&in_flight];
    assert_eq!(resumed.frontier, before.last().unwrap().frontier_after);
    let commanded_records = records
        .iter()
        .filter(|r| matches!(r, Record::Commanded { command_id, .. } if *command_id == in_flight))
        .count();
    assert_eq!(commanded_records, 1, "command {in_flight} commanded again");
    let executed = check_sim_once(&dir, &facts);
    assert_eq!(
        executed,
        facts.commanded.len() + facts.sequence.len(),
        "commands executed vs journaled"
    );
    let ends = records
        .iter()
        .filter(|r| matches!(r, Record::EpisodeEnd { .. }))
        .count();
    assert_eq!(ends, 80);
    assert_eq!(facts.steps, 80 * 10);
    assert_eq!(s["decisions"].as_u64(), Some(facts.steps));
    let (mean, se) = (f(&s, "mean_reward"), f(&s, "stderr"));
    let exact = solve_value();
    eprintln!("ext-graph with kills: mean {mean:.4} ± {se:.4}, exact {exact:.4}");
    assert!((mean - exact).abs() <= 4.0 * se + 1e-9);
}
