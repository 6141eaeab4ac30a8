//! Fuzzing (proptest) of two input boundaries, with the input counts
//! printed (`cargo test --release --test fault_fuzz -- --nocapture`):
//!
//! - the executive's journal reader on a real journal of `Record`s: random bytes,
//!   random tails after a good header, truncations at every length, bit flips and
//!   byte edits. It never panics, refuses non-journals with a typed error, and
//!   otherwise recovers exactly a prefix of the records that were written; the
//!   executive's state replay of that prefix never panics either.
//! - message validation: valid messages of every kind with random fields overwritten
//!   (random, boundary and huge values). `validate` never panics, refuses every
//!   broken header, and whatever it accepts is in range for the mission (an oracle
//!   re-checks every index and amount).

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use rover_executive::record::{DecisionSource, Record, Step};
use rover_executive::state::State;
use rover_journal::{encode_record, Journal, HEADER_LEN};
use rover_model::{mission, Grid, Mission, MAX_RESOURCES};
use rover_transport::msg::{
    DecisionRequest, Expect, LibraryHeaderMsg, Outcome, OutcomeStatus, PlanUpdate, Progress,
    RunState, PROTOCOL_VERSION,
};

fn default_mission() -> Mission {
    mission::parse_str(mission::DEFAULT_MISSION, mission::DEFAULT_MISSION_ORIGIN).unwrap()
}

fn runner(cases: u32) -> TestRunner {
    TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    })
}

// ---------------------------------------------------------------- the journal

/// A plausible journal: a start, two episodes of commanded steps, a plan change.
fn records(m: &Mission) -> Vec<Record> {
    let n = m.resources.len();
    let mut out = vec![Record::Start {
        mission_hash: m.model_hash(),
        runs: 2,
    }];
    let mut id = 1;
    for episode in 0..2u64 {
        out.push(Record::EpisodeStart { episode });
        if episode == 1 {
            out.push(Record::PlanChange {
                episode,
                plan_version: 2,
                update_id: 7,
                at_position: 0,
                plan: m
                    .plan
                    .iter()
                    .map(|e| (e.activity as u32, e.weight))
                    .collect(),
            });
        }
        for (pos, e) in m.plan.iter().enumerate().take(3) {
            let levels = m.activities[e.activity].levels.len();
            for level in 0..levels {
                out.push(Record::Commanded {
                    episode,
                    position: pos as u32,
                    level: level as u32,
                    command_id: id,
                    module: 1,
                    quality_in: 0,
                    resources_before: m.initial(),
                    proposed: 1,
                    source: DecisionSource::Controller,
                    epoch: 1,
                    decision_ns: 1000 + id,
                });
                out.push(Record::Step(Step {
                    episode,
                    position: pos as u32,
                    activity: e.activity as u32,
                    level: level as u32,
                    command_id: id,
                    module: 1,
                    proposed: 1,
                    source: DecisionSource::FallbackLibrary,
                    epoch: 1,
                    quality_in: 0,
                    quality_out: 1,
                    status: OutcomeStatus::Ok as u32,
                    used: vec![1; n],
                    resources_after: m.initial(),
                    budget_after: vec![1; n],
                    decision_ns: 0,
                    step_ns: 5000,
                }));
                id += 1;
            }
            out.push(Record::ActivityDone {
                episode,
                position: pos as u32,
                activity: e.activity as u32,
                quality: 1,
                reward: 1.5,
            });
        }
        out.push(Record::EpisodeEnd {
            episode,
            reward: 4.5,
            resources_left: m.initial(),
        });
    }
    out
}

fn journal_bytes(recs: &[Record]) -> Vec<u8> {
    let dir = std::env::temp_dir().join(format!("rover-fuzz-journal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("journal");
    let _ = std::fs::remove_file(&path);
    {
        let (mut j, _) = Journal::<Record>::open(&path).unwrap();
        for r in recs {
            j.append(r).unwrap();
        }
    }
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    // The file is exactly the header plus the records as `encode_record` makes them.
    let encoded: usize = recs.iter().map(|r| encode_record(r).unwrap().len()).sum();
    assert_eq!(bytes.len(), HEADER_LEN + encoded);
    bytes
}

#[test]
fn fuzz_the_journal_reader_on_real_records() {
    let m = default_mission();
    let grid = Grid::new(&m);
    let recs = records(&m);
    let valid = journal_bytes(&recs);
    let header = valid[..HEADER_LEN].to_vec();
    let (inputs, accepted, damaged) = (AtomicU64::new(0), AtomicU64::new(0), AtomicU64::new(0));
    let len = valid.len();
    let strategy = prop_oneof![
        // Random bytes.
        proptest::collection::vec(any::<u8>(), 0..400),
        // A good header, then random bytes.
        proptest::collection::vec(any::<u8>(), 0..400).prop_map({
            let h = header.clone();
            move |tail| {
                let mut b = h.clone();
                b.extend(tail);
                b
            }
        }),
        // A truncation anywhere.
        (0..=len).prop_map({
            let v = valid.clone();
            move |cut| v[..cut].to_vec()
        }),
        // Bit flips and byte edits, then maybe a cut.
        (
            proptest::collection::vec((0..len, 0u8..8), 1..4),
            proptest::collection::vec((0..len, any::<u8>()), 0..3),
            prop_oneof![Just(len), 0..=len],
        )
            .prop_map({
                let v = valid.clone();
                move |(flips, edits, cut)| {
                    let mut b = v.clone();
                    for (at, bit) in flips {
                        b[at] ^= 1 << bit;
                    }
                    for (at, x) in edits {
                        b[at] = x;
                    }
                    b.truncate(cut);
                    b
                }
            }),
    ];
    runner(20_000)
        .run(&strategy, |bytes| {
            inputs.fetch_add(1, Ordering::Relaxed);
            let Ok(rec) = Journal::<Record>::read_bytes(Path::new("fuzz"), &bytes) else {
                return Ok(()); // refused with a typed error (not a journal, bad header)
            };
            accepted.fetch_add(1, Ordering::Relaxed);
            if !rec.is_clean() {
                damaged.fetch_add(1, Ordering::Relaxed);
                prop_assert!(rec.reason.is_some());
            }
            prop_assert!(rec.truncated_bytes <= bytes.len() as u64);
            // Whatever is recovered from our journal's bytes is a prefix of what was
            // written (a crc32 collision on random damage is ~2^-32 per record).
            if bytes.len() >= HEADER_LEN && bytes[..HEADER_LEN] == header[..] {
                let same_start = bytes.iter().zip(&valid).take_while(|(a, b)| a == b).count();
                if same_start >= HEADER_LEN {
                    prop_assert!(rec.records.len() <= recs.len());
                    prop_assert_eq!(&rec.records[..], &recs[..rec.records.len()]);
                }
            }
            // Replaying a recovered prefix never panics.
            let mut state = State::new(&m, &grid, 2);
            for r in rec.records.iter().filter(|r| recs.contains(r)) {
                state.apply(&m, &grid, r);
            }
            Ok(())
        })
        .unwrap();
    let n = inputs.load(Ordering::Relaxed);
    eprintln!(
        "journal reader fuzz: {n} inputs, {} accepted ({} of them recovered from damage), the rest refused",
        accepted.load(Ordering::Relaxed),
        damaged.load(Ordering::Relaxed)
    );
    assert!(n >= 20_000);
    assert!(damaged.load(Ordering::Relaxed) > 0);
}

// ---------------------------------------------------------------- messages

/// Values that stress a field: boundaries, small numbers, huge ones, random.
fn value() -> impl Strategy<Value = u64> {
    prop_oneof![
        Just(0u64),
        Just(1),
        0..8u64,
        0..2000u64,
        Just(u32::MAX as u64),
        Just(u64::MAX),
        any::<u64>(),
    ]
}

fn mutations(fields: usize) -> impl Strategy<Value = Vec<(usize, u64)>> {
    prop_oneof![
        proptest::collection::vec((0..fields, value()), 1..4),
        // Every field at once.
        proptest::collection::vec(value(), fields)
            .prop_map(|v| v.into_iter().enumerate().collect()),
    ]
}

struct Oracle<'a> {
    m: &'a Mission,
    hash: u64,
}

impl Oracle<'_> {
    fn module_ok(&self, activity: u32, level: u32, module: u32) -> bool {
        self.m
            .activities
            .get(activity as usize)
            .and_then(|a| a.levels.get(level as usize))
            .is_some_and(|l| (module as usize) < l.module_count())
    }
    fn level_ok(&self, activity: u32, level: u32) -> bool {
        self.m
            .activities
            .get(activity as usize)
            .is_some_and(|a| (level as usize) < a.levels.len())
    }
    fn amounts_ok(&self, n: u32, a: &[u64; MAX_RESOURCES]) -> bool {
        n as usize == self.m.resources.len()
            && a.iter()
                .enumerate()
                .all(|(i, &x)| match self.m.resources.get(i) {
                    Some(r) => x <= r.initial,
                    None => x == 0,
                })
    }
    fn header_ok(&self, version: u32, hash: u64) -> bool {
        version == PROTOCOL_VERSION && hash == self.hash
    }
}

fn count(name: &str, n: &AtomicU64, ok: &AtomicU64) {
    eprintln!(
        "message fuzz {name}: {} inputs, {} accepted (each re-checked in range)",
        n.load(Ordering::Relaxed),
        ok.load(Ordering::Relaxed)
    );
}

const CASES: u32 = 6000;

#[test]
fn fuzz_command_and_outcome_validation() {
    let m = default_mission();
    let hash = m.model_hash();
    let ex = Expect::new(&m, hash);
    let o = Oracle { m: &m, hash };
    let base = rover_transport::msg::forge::command(&m, hash, 5);
    assert!(base.validate(&ex).is_ok());
    let (n, ok) = (AtomicU64::new(0), AtomicU64::new(0));
    runner(CASES)
        .run(&mutations(12 + MAX_RESOURCES), |muts| {
            n.fetch_add(1, Ordering::Relaxed);
            let mut c = base;
            for (f, v) in muts {
                match f {
                    0 => c.version = v as u32,
                    1 => c.n_resources = v as u32,
                    2 => c.mission_hash = v,
                    3 => c.command_id = v,
                    4 => c.episode = v,
                    5 => c.plan_position = v as u32,
                    6 => c.activity = v as u32,
                    7 => c.level = v as u32,
                    8 => c.module = v as u32,
                    9 => c.quality_in = v as u32,
                    10 => c.reserved = v as u32,
                    11 => c.mission_hash ^= v & 1,
                    k => c.resources_before[k - 12] = v,
                }
            }
            if c.validate(&ex).is_ok() {
                ok.fetch_add(1, Ordering::Relaxed);
                prop_assert!(o.header_ok(c.version, c.mission_hash));
                prop_assert!(o.module_ok(c.activity, c.level, c.module));
                prop_assert!((c.quality_in as usize) < m.quality_levels);
                prop_assert!(o.amounts_ok(c.n_resources, &c.resources_before));
            }
            Ok(())
        })
        .unwrap();
    count("Command (sim side)", &n, &ok);

    let cmd = base;
    let good = Outcome::new(&cmd, OutcomeStatus::Ok, 1, &vec![1; m.resources.len()], 9);
    assert!(good.validate(&ex, &cmd).is_ok());
    let (n2, ok2) = (AtomicU64::new(0), AtomicU64::new(0));
    runner(CASES)
        .run(&mutations(8 + MAX_RESOURCES), |muts| {
            n2.fetch_add(1, Ordering::Relaxed);
            let mut x = good;
            for (f, v) in muts {
                match f {
                    0 => x.version = v as u32,
                    1 => x.status = v as u32,
                    2 => x.mission_hash = v,
                    3 => x.command_id = v,
                    4 => x.episode = v,
                    5 => x.quality_out = v as u32,
                    6 => x.n_resources = v as u32,
                    7 => x.sim_time_us = v,
                    k => x.used[k - 8] = v,
                }
            }
            if x.validate(&ex, &cmd).is_ok() {
                ok2.fetch_add(1, Ordering::Relaxed);
                prop_assert!(o.header_ok(x.version, x.mission_hash));
                prop_assert_eq!(x.command_id, cmd.command_id);
                prop_assert_eq!(x.episode, cmd.episode);
                prop_assert!((x.quality_out as usize) < m.quality_levels);
                prop_assert!(x.status().is_some());
                for i in 0..MAX_RESOURCES {
                    prop_assert!(x.used[i] <= cmd.resources_before[i]);
                }
            }
            Ok(())
        })
        .unwrap();
    count("Outcome (executive side)", &n2, &ok2);
}

#[test]
fn fuzz_decision_request_and_library_header_validation() {
    let m = default_mission();
    let hash = m.model_hash();
    let ex = Expect::new(&m, hash);
    let o = Oracle { m: &m, hash };
    let base = DecisionRequest::new(hash, 1, 1, 0, 0, 0, 0, &m.initial());
    assert!(base.validate(&ex).is_ok());
    let (n, ok) = (AtomicU64::new(0), AtomicU64::new(0));
    runner(CASES)
        .run(&mutations(9 + MAX_RESOURCES), |muts| {
            n.fetch_add(1, Ordering::Relaxed);
            let mut r = base;
            for (f, v) in muts {
                match f {
                    0 => r.version = v as u32,
                    1 => r.n_resources = v as u32,
                    2 => r.mission_hash = v,
                    3 => r.seq = v,
                    4 => r.plan_version = v,
                    5 => r.plan_position = v as u32,
                    6 => r.activity = v as u32,
                    7 => r.level = v as u32,
                    8 => r.quality = v as u32,
                    k => r.resources[k - 9] = v,
                }
            }
            if r.validate(&ex).is_ok() {
                ok.fetch_add(1, Ordering::Relaxed);
                prop_assert!(o.header_ok(r.version, r.mission_hash));
                prop_assert!(o.level_ok(r.activity, r.level));
                prop_assert!((r.quality as usize) < m.quality_levels);
                prop_assert!(o.amounts_ok(r.n_resources, &r.resources));
            }
            Ok(())
        })
        .unwrap();
    count("DecisionRequest (controller side)", &n, &ok);

    let good = LibraryHeaderMsg::new(1, hash, 3, 1, 4096, 0);
    let (n2, ok2) = (AtomicU64::new(0), AtomicU64::new(0));
    runner(CASES)
        .run(&(mutations(8), 0..10_000usize), |(muts, payload)| {
            n2.fetch_add(1, Ordering::Relaxed);
            let mut h = good;
            for (f, v) in muts {
                match f {
                    0 => h.version = v as u32,
                    1 => h.mode = v as u32,
                    2 => h.mission_hash = v,
                    3 => h.epoch = v,
                    4 => h.plan_version = v,
                    5 => h.blob_len = v,
                    6 => h.region = v as u32,
                    _ => h.reserved = v as u32,
                }
            }
            if h.validate(hash, payload).is_ok() {
                ok2.fetch_add(1, Ordering::Relaxed);
                prop_assert!(o.header_ok(h.version, h.mission_hash));
                prop_assert!(h.blob_len as usize <= payload);
                prop_assert!(h.mode == 1 || h.mode == 2);
            }
            Ok(())
        })
        .unwrap();
    count("LibraryHeaderMsg (controller side)", &n2, &ok2);
}

#[test]
fn fuzz_progress_and_plan_update_validation() {
    let m = default_mission();
    let hash = m.model_hash();
    let ex = Expect::new(&m, hash);
    let o = Oracle { m: &m, hash };
    let initial = m.initial();
    let base = Progress::new(
        hash,
        RunState::Running,
        0,
        0,
        3,
        1,
        0,
        0,
        &initial,
        &vec![0; initial.len()],
        &m.plan,
    )
    .unwrap();
    assert!(base.validate(&ex).is_ok());
    let (n, ok) = (AtomicU64::new(0), AtomicU64::new(0));
    runner(CASES)
        .run(&mutations(14), |muts| {
            n.fetch_add(1, Ordering::Relaxed);
            let mut p = base;
            for (f, v) in muts {
                match f {
                    0 => p.version = v as u32,
                    1 => p.state = v as u32,
                    2 => p.mission_hash = v,
                    3 => p.episode = v,
                    4 => p.episodes_done = v,
                    5 => p.runs = v,
                    6 => p.plan_position = v as u32,
                    7 => p.n_resources = v as u32,
                    8 => p.resources[(v % MAX_RESOURCES as u64) as usize] = v,
                    9 => p.budget[(v % MAX_RESOURCES as u64) as usize] = v / 3,
                    10 => p.plan.len = v as u32,
                    11 => p.plan.entries[(v % 8) as usize].activity = (v >> 3) as u32,
                    12 => p.plan.entries[(v % 8) as usize].weight = f64::from_bits(v),
                    _ => p.last_update_id = v,
                }
            }
            if let Ok(plan) = p.validate(&ex) {
                ok.fetch_add(1, Ordering::Relaxed);
                prop_assert!(o.header_ok(p.version, p.mission_hash));
                prop_assert!(p.run_state().is_some());
                prop_assert!(p.episodes_done <= p.runs);
                prop_assert!(o.amounts_ok(p.n_resources, &p.resources));
                prop_assert!(plan.iter().all(|e| e.activity < m.activities.len()));
                prop_assert!(p.plan_position as usize <= plan.len());
            }
            Ok(())
        })
        .unwrap();
    count("Progress (rover up, compiler side)", &n, &ok);

    let good = PlanUpdate::new(hash, 3, &m.plan).unwrap();
    assert!(good.validate(&ex).is_ok());
    let (n2, ok2) = (AtomicU64::new(0), AtomicU64::new(0));
    runner(CASES)
        .run(&mutations(7), |muts| {
            n2.fetch_add(1, Ordering::Relaxed);
            let mut u = good;
            for (f, v) in muts {
                match f {
                    0 => u.version = v as u32,
                    1 => u.mission_hash = v,
                    2 => u.update_id = v,
                    3 => u.plan.len = v as u32,
                    4 => u.plan.entries[(v % 8) as usize].activity = (v >> 3) as u32,
                    5 => u.plan.entries[(v % 8) as usize].weight = f64::from_bits(v),
                    _ => u.reserved = v as u32,
                }
            }
            if let Ok(plan) = u.validate(&ex) {
                ok2.fetch_add(1, Ordering::Relaxed);
                prop_assert!(o.header_ok(u.version, u.mission_hash));
                prop_assert!(u.update_id != 0);
                prop_assert!(plan.iter().all(|e| e.activity < m.activities.len()));
            }
            Ok(())
        })
        .unwrap();
    count("PlanUpdate (executive side)", &n2, &ok2);
}
