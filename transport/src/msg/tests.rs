//! Validation of every message against a small mission built in code.

use super::*;
use rover_model::mission::{
    ActivityType, Level, Module, Outcome as Row, PlanEntry, QualityRange, Resource,
};

fn mission() -> Mission {
    let module = Module {
        name: "m".into(),
        outcomes: vec![Row {
            from: QualityRange { lo: 0, hi: 2 },
            q: 2,
            p: 1.0,
            use_: [3, 1].into(),
        }],
    };
    Mission {
        name: "t".into(),
        quality_levels: 3,
        resources: vec![
            Resource {
                name: "time".into(),
                unit: "s".into(),
                initial: 10,
                step: 1,
            },
            Resource {
                name: "energy".into(),
                unit: "Wh".into(),
                initial: 5,
                step: 1,
            },
        ],
        activities: vec![ActivityType {
            name: "a".into(),
            reward: vec![0.0, 1.0, 2.0],
            levels: vec![Level {
                name: "l".into(),
                modules: vec![module],
            }],
        }],
        plan: vec![PlanEntry {
            activity: 0,
            weight: 1.0,
        }],
        extensions: None,
    }
}

const HASH: u64 = 0xabcd;

#[test]
fn decision_request_checks_every_field() {
    let m = mission();
    let ex = Expect::new(&m, HASH);
    let ok = DecisionRequest::new(HASH, 1, 1, 0, 0, 0, 2, &[10, 5]);
    assert_eq!(ok.validate(&ex), Ok(()));
    let mut bad = ok;
    bad.version = 9;
    assert!(matches!(bad.validate(&ex), Err(MsgError::Version { .. })));
    let mut bad = ok;
    bad.mission_hash = 1;
    assert!(matches!(
        bad.validate(&ex),
        Err(MsgError::MissionHash { .. })
    ));
    for f in [
        |r: &mut DecisionRequest| r.activity = 1,
        |r: &mut DecisionRequest| r.level = 1,
        |r: &mut DecisionRequest| r.quality = 3,
        |r: &mut DecisionRequest| r.resources[0] = 11,
        |r: &mut DecisionRequest| r.resources[2] = 1,
        |r: &mut DecisionRequest| r.n_resources = 3,
    ] {
        let mut bad = ok;
        f(&mut bad);
        assert!(
            matches!(bad.validate(&ex), Err(MsgError::OutOfRange { .. })),
            "{bad:?}"
        );
    }
}

#[test]
fn decision_response_module_must_exist_and_seq_match() {
    let m = mission();
    let ex = Expect::new(&m, HASH);
    let req = DecisionRequest::new(HASH, 7, 1, 0, 0, 0, 0, &[10, 5]);
    let ok = DecisionResponse::new(&req, DecisionStatus::Ok, 3, 0, 1);
    assert_eq!(ok.validate(&ex, &req), Ok(DecisionStatus::Ok));
    let mut bad = ok;
    bad.module = 2;
    assert!(bad.validate(&ex, &req).is_err());
    let mut bad = ok;
    bad.seq = 8;
    assert!(bad.validate(&ex, &req).is_err());
    let mut bad = ok;
    bad.status = 77;
    assert!(bad.validate(&ex, &req).is_err());
}

#[test]
fn outcome_never_uses_more_than_was_left() {
    let m = mission();
    let ex = Expect::new(&m, HASH);
    let mut cmd = forge::command(&m, HASH, 5);
    cmd.resources_before = to_wire(&[4, 1]);
    assert_eq!(cmd.validate(&ex), Ok(()));
    let ok = Outcome::new(&cmd, OutcomeStatus::Ok, 2, &[3, 1], 0);
    assert_eq!(ok.validate(&ex, &cmd), Ok(OutcomeStatus::Ok));
    let over = Outcome::new(&cmd, OutcomeStatus::Ok, 2, &[5, 1], 0);
    assert!(over.validate(&ex, &cmd).is_err());
    let mut other = ok;
    other.command_id = 6;
    assert!(other.validate(&ex, &cmd).is_err());
    let mut bad_cmd = cmd;
    bad_cmd.module = 2;
    assert!(bad_cmd.validate(&ex).is_err());
}

#[test]
fn plans_round_trip_and_refuse_bad_entries() {
    let m = mission();
    let ex = Expect::new(&m, HASH);
    let up = PlanUpdate::new(HASH, 3, &m.plan).unwrap();
    assert_eq!(up.validate(&ex).unwrap(), m.plan);
    let mut bad = up;
    bad.plan.entries[0].activity = 4;
    assert!(bad.validate(&ex).is_err());
    let mut bad = up;
    bad.plan.entries[0].weight = f64::NAN;
    assert!(bad.validate(&ex).is_err());
    let mut bad = up;
    bad.plan.len = MAX_PLAN as u32 + 1;
    assert!(bad.validate(&ex).is_err());
    let p = Progress::new(
        HASH,
        RunState::Running,
        0,
        0,
        1,
        1,
        0,
        1,
        &[3, 2],
        &[3, 2],
        &m.plan,
    )
    .unwrap();
    assert_eq!(p.validate(&ex).unwrap(), m.plan);
    let mut bad = p;
    bad.plan_position = 2;
    assert!(bad.validate(&ex).is_err());
}
