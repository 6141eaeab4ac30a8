//! The journal invariants (nothing lost, nothing run twice), checked on a finished run directory:
//! every plan step exactly once, resources never below zero (every step's resources
//! are the previous ones minus what it used, without underflow, within the
//! allocation), each command id executed once, and the reward accounting (activity
//! rewards add up to the episode reward; the mean matches the summary).
#![allow(dead_code)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use rover_executive::record::Record;
use rover_journal::Journal;
use rover_model::Mission;

#[derive(Debug, Default)]
pub struct JournalFacts {
    pub records: usize,
    pub episodes_ended: u64,
    pub steps: usize,
    pub rewards: Vec<f64>,
    pub mean_reward: f64,
}

/// Check every invariant; panics with a precise message on the first violation.
pub fn check_run_dir(run_dir: &Path, runs: u64) -> JournalFacts {
    let mission: Mission =
        rover_model::mission::load(&run_dir.join("mission.toml")).expect("mission.toml of the run");
    let rec = Journal::<Record>::read(&run_dir.join("journal")).expect("readable journal");
    assert!(
        rec.is_clean(),
        "journal has a damaged tail: {:?}",
        rec.reason
    );
    let initial: Vec<u64> = mission.resources.iter().map(|r| r.initial).collect();

    let mut facts = JournalFacts {
        records: rec.records.len(),
        ..JournalFacts::default()
    };
    // Plan in force per episode (plan changes replace it).
    let base_plan: Vec<usize> = mission.plan.iter().map(|p| p.activity).collect();
    let mut plan = base_plan.clone();
    let mut steps_seen: BTreeSet<(u64, u32, u32)> = BTreeSet::new();
    let mut done_seen: BTreeMap<(u64, u32), f64> = BTreeMap::new();
    let mut command_ids: BTreeSet<u64> = BTreeSet::new();
    let mut ended: BTreeSet<u64> = BTreeSet::new();
    let mut current: Option<u64> = None;
    let mut resources = initial.clone();
    let mut started = false;
    for (i, r) in rec.records.iter().enumerate() {
        match r {
            Record::Start { runs: r_runs, .. } => {
                assert!(!started || i == 0, "a second Start record at {i}");
                assert_eq!(*r_runs, runs, "Start.runs");
                started = true;
            }
            Record::EpisodeStart { episode } => {
                // A resumed executive may journal an EpisodeStart again only for the
                // episode in progress; never for an ended one.
                assert!(
                    !ended.contains(episode),
                    "episode {episode} restarted after its end"
                );
                if current != Some(*episode) {
                    assert!(
                        current.is_none() || ended.contains(&current.unwrap()),
                        "episode {episode} started before {current:?} ended"
                    );
                    current = Some(*episode);
                    resources = initial.clone();
                    plan = base_plan.clone();
                }
            }
            Record::PlanChange {
                episode, plan: p, ..
            } => {
                assert_eq!(Some(*episode), current);
                plan = p.iter().map(|(a, _)| *a as usize).collect();
            }
            Record::Commanded { .. } => {}
            // Extension steps and plan repairs: a repair replaces the plan.
            Record::Ext(rover_executive::record::ExtRecord::Repair(r)) => {
                plan = r.plan.iter().map(|(a, _)| *a as usize).collect();
            }
            Record::Ext(_) => {}
            Record::Step(s) => {
                assert_eq!(
                    Some(s.episode),
                    current,
                    "step outside its episode at record {i}"
                );
                assert!(
                    steps_seen.insert((s.episode, s.position, s.level)),
                    "step (episode {}, position {}, level {}) executed twice (record {i})",
                    s.episode,
                    s.position,
                    s.level
                );
                if s.command_id != 0 {
                    assert!(
                        command_ids.insert(s.command_id),
                        "command id {} executed twice",
                        s.command_id
                    );
                }
                let act = plan[s.position as usize];
                assert_eq!(s.activity as usize, act, "activity of step at record {i}");
                assert!((s.level as usize) < mission.activities[act].levels.len());
                assert_eq!(s.used.len(), resources.len());
                for (k, &have) in resources.iter().enumerate() {
                    let after = have.checked_sub(s.used[k]).unwrap_or_else(|| {
                        panic!(
                            "resource {k} below zero at record {i}: {have} - {}",
                            s.used[k]
                        )
                    });
                    assert_eq!(
                        s.resources_after[k], after,
                        "resource {k} accounting at record {i}"
                    );
                }
                resources = s.resources_after.clone();
                facts.steps += 1;
            }
            Record::ActivityDone {
                episode,
                position,
                activity,
                quality,
                reward,
            } => {
                assert_eq!(Some(*episode), current);
                let act = plan[*position as usize];
                assert_eq!(*activity as usize, act);
                let levels = mission.activities[act].levels.len() as u32;
                for l in 0..levels {
                    assert!(
                        steps_seen.contains(&(*episode, *position, l)),
                        "activity done without level {l} (episode {episode}, position {position})"
                    );
                }
                assert!(
                    done_seen.insert((*episode, *position), *reward).is_none(),
                    "activity (episode {episode}, position {position}) completed twice"
                );
                let _ = quality;
            }
            Record::EpisodeEnd {
                episode,
                reward,
                resources_left,
            } => {
                assert_eq!(Some(*episode), current);
                assert!(ended.insert(*episode), "episode {episode} ended twice");
                assert_eq!(
                    resources_left, &resources,
                    "resources left of episode {episode}"
                );
                for p in 0..plan.len() as u32 {
                    assert!(
                        done_seen.contains_key(&(*episode, p)),
                        "episode {episode} ended without plan step {p}"
                    );
                }
                let sum: f64 = done_seen
                    .iter()
                    .filter(|((e, _), _)| e == episode)
                    .map(|(_, r)| r)
                    .sum();
                assert!(
                    (sum - reward).abs() <= 1e-9 * (1.0 + reward.abs()),
                    "episode {episode}: activity rewards {sum} != episode reward {reward}"
                );
                facts.rewards.push(*reward);
            }
        }
    }
    assert!(started, "no Start record");
    facts.episodes_ended = ended.len() as u64;
    assert_eq!(facts.episodes_ended, runs, "episodes completed");
    facts.mean_reward = facts.rewards.iter().sum::<f64>() / facts.rewards.len().max(1) as f64;
    facts
}

/// The summary's accounting must be the journal's.
pub fn check_summary(summary: &serde_json::Value, facts: &JournalFacts) {
    assert_eq!(summary["runs"].as_u64().unwrap(), facts.episodes_ended);
    let mean = summary["mean_reward"].as_f64().unwrap();
    assert!(
        (mean - facts.mean_reward).abs() <= 1e-9 * (1.0 + mean.abs()),
        "summary mean {mean} vs journal {}",
        facts.mean_reward
    );
    assert_eq!(
        summary["journal_records"].as_u64().unwrap() as usize,
        facts.records
    );
}

/// At-most-once at the sim: every command id in `sim.journal` was executed once, and
/// every step of the executive's journal that carried a command got the sim's
/// recorded outcome of THAT command (same episode, quality and resources used).
/// Returns the number of commands the sim executed.
pub fn check_sim_journal(run_dir: &Path) -> usize {
    use rover_sim::Executed;
    let sim = Journal::<Executed>::read(&run_dir.join(rover_sim::SIM_JOURNAL))
        .expect("readable sim journal");
    let mut by_id: BTreeMap<u64, &Executed> = BTreeMap::new();
    for e in &sim.records {
        assert!(
            by_id.insert(e.command_id, e).is_none(),
            "the sim executed command id {} twice",
            e.command_id
        );
    }
    let rec = Journal::<Record>::read(&run_dir.join("journal")).expect("readable journal");
    for r in &rec.records {
        let Record::Step(s) = r else { continue };
        if s.command_id == 0 {
            continue;
        }
        let e = by_id.get(&s.command_id).unwrap_or_else(|| {
            panic!(
                "step with command id {} not in the sim journal",
                s.command_id
            )
        });
        assert_eq!(e.episode, s.episode, "episode of command {}", s.command_id);
        assert_eq!(
            e.quality_out, s.quality_out,
            "quality of command {}",
            s.command_id
        );
        assert_eq!(
            &e.used[..s.used.len()],
            &s.used[..],
            "resources used by command {}",
            s.command_id
        );
    }
    sim.records.len()
}

/// Count the lines of a role's log containing `needle`.
pub fn log_lines(run_dir: &Path, role: &str, needle: &str) -> usize {
    std::fs::read_to_string(run_dir.join("logs").join(format!("{role}.log")))
        .map(|s| s.lines().filter(|l| l.contains(needle)).count())
        .unwrap_or(0)
}
