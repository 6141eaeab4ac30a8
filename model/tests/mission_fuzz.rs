//! Fuzzing the mission parser: random mutations of valid mission files
//! (byte flips, truncation, line deletion and duplication, random key insertion,
//! number substitution) must never panic, whatever they break. Everything a loaded
//! mission is then used for here (model hash, warnings, grid, plan files) must not
//! panic either.
//!
//! Cases: `ROVER_FUZZ_CASES` (default 10,000); the number of inputs that ran is printed
//! and written to `$CARGO_TARGET_TMPDIR/mission_fuzz_inputs.txt`.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use rover_model::mission::{self, parse_str, plan_from_str, validate};
use rover_model::Grid;

#[derive(Debug, Clone)]
enum Mutation {
    FlipByte {
        pos: usize,
        xor: u8,
    },
    Truncate {
        pos: usize,
    },
    DeleteLine {
        line: usize,
    },
    DuplicateLine {
        line: usize,
    },
    InsertKey {
        line: usize,
        key: String,
        value: usize,
    },
    ReplaceNumber {
        nth: usize,
        value: usize,
    },
}

const VALUES: &[&str] = &[
    "-1",
    "0",
    "1",
    "2",
    "3",
    "255",
    "256",
    "257",
    "2.5",
    "1.0",
    "0.5",
    "-0.0",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "9223372036854775807",
    "-9223372036854775808",
    "\"x\"",
    "\"\"",
    "[]",
    "[1, 2]",
    "[2, 1]",
    "[0, 300]",
    "[1.5, 2]",
    "{ q = 1 }",
    "{}",
    "true",
    "1979-05-27",
    "[[1]]",
    "\"skip\"",
    "[0, 0, 0]",
    "[-1, 5, 5]",
];
const KEYS: &[&str] = &[
    "name",
    "quality_levels",
    "resource",
    "activity",
    "plan",
    "unit",
    "initial",
    "step",
    "reward",
    "level",
    "module",
    "outcomes",
    "from",
    "q",
    "p",
    "use",
    "weight",
    // extension keys (rover_model::mission::extensions)
    "capacity",
    "renew",
    "abort",
    "retries",
    "after",
    "after_any",
    "id",
];

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), 1u8..=255).prop_map(|(pos, xor)| Mutation::FlipByte { pos, xor }),
        any::<usize>().prop_map(|pos| Mutation::Truncate { pos }),
        any::<usize>().prop_map(|line| Mutation::DeleteLine { line }),
        any::<usize>().prop_map(|line| Mutation::DuplicateLine { line }),
        (
            any::<usize>(),
            prop_oneof![
                proptest::sample::select(KEYS).prop_map(str::to_string),
                "[a-z_]{1,8}",
                Just("[[plan]]".to_string()),
                Just("[[activity.level]]".to_string()),
                Just("[[activity.level.module]]".to_string()),
                Just("[[resource]]".to_string()),
            ],
            0..VALUES.len()
        )
            .prop_map(|(line, key, value)| Mutation::InsertKey { line, key, value }),
        (any::<usize>(), 0..VALUES.len())
            .prop_map(|(nth, value)| Mutation::ReplaceNumber { nth, value }),
    ]
}

fn apply(text: &mut Vec<u8>, m: &Mutation) {
    let lines = |t: &Vec<u8>| -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        let mut start = 0;
        for (i, &b) in t.iter().enumerate() {
            if b == b'\n' {
                out.push((start, i + 1));
                start = i + 1;
            }
        }
        if start < t.len() {
            out.push((start, t.len()));
        }
        out
    };
    match m {
        Mutation::FlipByte { pos, xor } => {
            if !text.is_empty() {
                let i = pos % text.len();
                text[i] ^= xor;
            }
        }
        Mutation::Truncate { pos } => {
            let keep = pos % (text.len() + 1);
            text.truncate(keep);
        }
        Mutation::DeleteLine { line } => {
            let ls = lines(text);
            if !ls.is_empty() {
                let (a, b) = ls[line % ls.len()];
                text.drain(a..b);
            }
        }
        Mutation::DuplicateLine { line } => {
            let ls = lines(text);
            if !ls.is_empty() {
                let (a, b) = ls[line % ls.len()];
                let copy: Vec<u8> = text[a..b].to_vec();
                text.splice(b..b, copy);
            }
        }
        Mutation::InsertKey { line, key, value } => {
            let ls = lines(text);
            let at = if ls.is_empty() {
                0
            } else {
                ls[line % ls.len()].0
            };
            let ins = if key.starts_with('[') {
                format!("{key}\n")
            } else {
                format!("{key} = {}\n", VALUES[*value])
            };
            text.splice(at..at, ins.into_bytes());
        }
        Mutation::ReplaceNumber { nth, value } => {
            // Spans of maximal runs of ASCII digits (possibly with a dot).
            let mut spans = Vec::new();
            let mut i = 0;
            while i < text.len() {
                if text[i].is_ascii_digit() {
                    let s = i;
                    while i < text.len() && (text[i].is_ascii_digit() || text[i] == b'.') {
                        i += 1;
                    }
                    spans.push((s, i));
                } else {
                    i += 1;
                }
            }
            if !spans.is_empty() {
                let (a, b) = spans[nth % spans.len()];
                text.splice(a..b, VALUES[*value].bytes());
            }
        }
    }
}

/// Everything downstream code does with a freshly loaded mission, to catch panics in
/// code that trusts the validation.
/// Returns whether the text was still a valid mission.
fn exercise(text: &str, seed_mission: &rover_model::Mission) -> bool {
    let parsed = parse_str(text, "fuzz.toml");
    match &parsed {
        // Extensions are present only when some key is not neutral, and fit the model.
        Ok(m) => {
            if let Some(ext) = &m.extensions {
                assert!(ext.fits(m));
                assert!(!ext.is_none());
            }
        }
        Err(e) => assert!(!e.lines().is_empty()),
    }
    let valid = parsed.is_ok();
    match parsed {
        Ok(m) => {
            let _ = m.model_hash();
            let _ = validate::warnings(&m);
            let g = Grid::new(&m);
            assert_eq!(
                Some(g.len()),
                validate::grid_points(m.resources.iter().map(|r| (r.initial, r.step)))
            );
            assert!(m.quality_levels >= 2 && m.quality_levels <= 256);
            for e in &m.plan {
                assert!(e.activity < m.activities.len());
                assert!(e.weight.is_finite() && e.weight >= 0.0);
            }
            for a in &m.activities {
                assert_eq!(a.reward.len(), m.quality_levels);
                for l in &a.levels {
                    assert!(l.module_count() <= 256);
                    for md in &l.modules {
                        for q in 0..m.quality_levels {
                            let s: f64 = md.outcomes_from(q).map(|o| o.p).sum();
                            assert!((s - 1.0).abs() <= 1e-9, "sum {s}");
                        }
                        for o in &md.outcomes {
                            assert!(o.q < m.quality_levels && o.from.hi < m.quality_levels);
                            assert_eq!(o.use_.len(), m.resources.len());
                        }
                    }
                }
            }
            let _ = plan_from_str(text, "fuzz.toml", &m);
        }
        Err(e) => {
            assert!(!e.lines().is_empty());
            let _ = e.to_string();
        }
    }
    let _ = plan_from_str(text, "fuzz.toml", seed_mission);
    valid
}

fn seeds() -> Vec<String> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../missions");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    let mut out: Vec<String> = files
        .iter()
        .map(|f| std::fs::read_to_string(f).unwrap())
        .collect();
    // A plan-only file, so that plan_from_str also sees near-valid inputs.
    out.push(
        "[[plan]]\nactivity = \"drive\"\nweight = 2.0\n\n[[plan]]\nactivity = \"panorama\"\n"
            .into(),
    );
    out
}

static INPUTS: AtomicUsize = AtomicUsize::new(0);

#[test]
fn mutated_missions_never_panic() {
    let cases: u32 = std::env::var("ROVER_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000);
    let seeds = seeds();
    let seed_mission = mission::default_mission();
    let mut runner = TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    });
    let strategy = (0..seeds.len(), proptest::collection::vec(mutation(), 1..4));
    let still_valid = AtomicUsize::new(0);
    runner
        .run(&strategy, |(seed, muts)| {
            let mut bytes = seeds[seed].clone().into_bytes();
            for m in &muts {
                apply(&mut bytes, m);
            }
            let text = String::from_utf8_lossy(&bytes);
            INPUTS.fetch_add(1, Ordering::Relaxed);
            if exercise(&text, &seed_mission) {
                still_valid.fetch_add(1, Ordering::Relaxed);
            }
            Ok(())
        })
        .unwrap();
    let n = INPUTS.load(Ordering::Relaxed);
    println!(
        "mission parser fuzz: {n} mutated inputs ran ({} still valid), no panic",
        still_valid.load(Ordering::Relaxed),
    );
    // The checks on valid missions must actually have run.
    assert!(still_valid.load(Ordering::Relaxed) > 0);
    let _ = std::fs::write(
        Path::new(env!("CARGO_TARGET_TMPDIR")).join("mission_fuzz_inputs.txt"),
        format!("{n}\n"),
    );
    assert!(n >= cases as usize);
}

#[test]
fn invalid_utf8_file_is_a_problem_not_a_panic() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let path = dir.join("mission_fuzz_not_utf8.toml");
    std::fs::write(&path, b"name = \"\xff\xfe\"\n").unwrap();
    let e = mission::load(&path).unwrap_err();
    assert!(e.to_string().contains("not UTF-8"), "{e}");
}
