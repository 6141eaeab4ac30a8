//! Every shipped mission file loads; the format document's example round-trips to the expected
//! structure; the embedded default is the file on disk; the model hash is stable.

use std::path::{Path, PathBuf};

use rover_model::mission::{self, default_mission, parse_str, DEFAULT_MISSION};
use rover_model::Grid;

fn missions_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../missions")
}

fn mission_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(missions_dir())
        .expect("missions/ exists")
        .map(|e| e.expect("readable dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        // ext-*.toml use extension keys: the base loader refuses them by design; they
        // are checked by model/tests/ext_parse.rs and solver/tests/ext_examples.rs.
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("ext-"))
        })
        .collect();
    files.sort();
    files
}

#[test]
fn every_shipped_mission_loads_and_starts_with_a_comment() {
    let files = mission_files();
    assert!(
        files.len() >= 7,
        "expected the shipped missions, found {files:?}"
    );
    for f in &files {
        let m = mission::load(f).unwrap_or_else(|e| panic!("{}:\n{e}", f.display()));
        assert!(!m.plan.is_empty());
        let text = std::fs::read_to_string(f).unwrap();
        assert!(
            text.starts_with("# "),
            "{} must start with a comment block",
            f.display()
        );
        let stem = f.file_stem().unwrap().to_string_lossy();
        assert_eq!(
            m.name,
            stem,
            "{}: `name` should match the file name",
            f.display()
        );
    }
}

#[test]
fn shipped_missions_have_the_promised_shape() {
    // (file, plan length range, resources, max grid points)
    let expect: &[(&str, std::ops::RangeInclusive<usize>, usize, usize)] = &[
        ("sol-default", 12..=20, 3, 100_000),
        ("sol-100", 100..=100, 3, 60_000),
        ("tight-long", 30..=40, 2, 20_000),
        ("risky", 8..=20, 2, 20_000),
        ("picture-demo", 2..=2, 2, 10_000),
        ("single-pru", 1..=1, 1, 1_000),
        ("quality-dependency", 2..=5, 2, 10_000),
    ];
    for (name, plan, resources, max_grid) in expect {
        let m = mission::load(&missions_dir().join(format!("{name}.toml"))).unwrap();
        assert!(
            plan.contains(&m.plan.len()),
            "{name}: plan length {}",
            m.plan.len()
        );
        assert_eq!(m.resources.len(), *resources, "{name}");
        let g = Grid::new(&m);
        assert!(g.len() <= *max_grid, "{name}: grid {}", g.len());
    }
    let d = default_mission();
    let used: std::collections::BTreeSet<usize> = d.plan.iter().map(|p| p.activity).collect();
    assert!(
        used.len() >= 4,
        "default sol uses {} activity types",
        used.len()
    );
    assert!((4..=8).contains(&d.quality_levels));
    let quality_dependent = d
        .activities
        .iter()
        .flat_map(|a| &a.levels)
        .flat_map(|l| &l.modules)
        .flat_map(|m| &m.outcomes)
        .any(|o| o.from.lo != 0 || o.from.hi != d.quality_levels - 1);
    assert!(quality_dependent);
}

#[test]
fn risky_mission_has_a_bimodal_module() {
    let m = mission::load(&missions_dir().join("risky.toml")).unwrap();
    let bimodal = m
        .activities
        .iter()
        .flat_map(|a| &a.levels)
        .flat_map(|l| &l.modules)
        .any(|md| {
            let uses: Vec<u64> = md.outcomes.iter().map(|o| o.use_[0]).collect();
            md.outcomes.len() == 2
                && md.outcomes.iter().all(|o| o.p == 0.5)
                && uses.iter().max() >= Some(&(4 * uses.iter().min().copied().unwrap_or(0)))
        });
    assert!(bimodal);
}

#[test]
fn embedded_default_is_the_file_on_disk() {
    let on_disk = std::fs::read_to_string(missions_dir().join("sol-default.toml")).unwrap();
    assert_eq!(on_disk, DEFAULT_MISSION);
    assert_eq!(default_mission().name, "sol-default");
}

#[test]
fn design_example_round_trips() {
    let m = mission::load(&missions_dir().join("picture-demo.toml")).unwrap();
    assert_eq!(m.name, "picture-demo");
    assert_eq!(m.quality_levels, 4);
    assert_eq!(m.resources.len(), 2);
    let (t, e) = (&m.resources[0], &m.resources[1]);
    assert_eq!(
        (t.name.as_str(), t.unit.as_str(), t.initial, t.step),
        ("time", "s", 600, 10)
    );
    assert_eq!(
        (e.name.as_str(), e.unit.as_str(), e.initial, e.step),
        ("energy", "Wh", 40, 1)
    );
    assert_eq!(m.activities.len(), 1);
    let a = &m.activities[0];
    assert_eq!(a.name, "picture");
    assert_eq!(a.reward, vec![0.0, 2.0, 5.0, 9.0]);
    assert_eq!(a.levels.len(), 2);
    assert_eq!(a.levels[0].name, "locate");
    assert_eq!(a.levels[0].module_count(), 2);
    assert_eq!(a.levels[0].module_name(0), "skip");
    assert_eq!(a.levels[0].module_name(1), "wide-scan");
    let scan = &a.levels[0].modules[0].outcomes;
    assert_eq!(scan.len(), 2);
    assert_eq!(
        (scan[0].from.lo, scan[0].from.hi, scan[0].q, scan[0].p),
        (0, 3, 2, 0.8)
    );
    assert_eq!(scan[0].use_, vec![60, 2]);
    assert_eq!(scan[1].use_, vec![90, 3]);
    let hr = &a.levels[1].modules[0];
    assert_eq!(a.levels[1].name, "shoot");
    assert_eq!(hr.name, "high-res");
    assert_eq!(hr.outcomes_from(3).count(), 2);
    assert_eq!(hr.outcomes_from(0).count(), 1);
    assert_eq!(
        (
            hr.outcomes[2].from.lo,
            hr.outcomes[2].from.hi,
            hr.outcomes[2].q
        ),
        (0, 1, 1)
    );
    // The factored module: its product, 3 quality rows x 2 consumption rows.
    let mosaic = &a.levels[1].modules[1];
    assert_eq!(mosaic.name, "mosaic");
    let from3: Vec<(usize, f64, Vec<u64>)> = mosaic
        .outcomes_from(3)
        .map(|o| (o.q, o.p, o.use_.to_vec()))
        .collect();
    assert_eq!(
        from3,
        vec![
            (3, 0.7 * 0.5, vec![120, 6]),
            (3, 0.7 * 0.5, vec![180, 8]),
            (2, 0.3 * 0.5, vec![120, 6]),
            (2, 0.3 * 0.5, vec![180, 8]),
        ]
    );
    assert_eq!(mosaic.outcomes_from(0).count(), 2);
    assert_eq!(m.plan.len(), 2);
    assert_eq!((m.plan[0].activity, m.plan[0].weight), (0, 1.0));
    assert_eq!((m.plan[1].activity, m.plan[1].weight), (0, 2.0));
    assert_eq!(Grid::new(&m).dims, vec![61, 41]);
}

const SMALL: &str = "quality_levels = 2\n[[resource]]\nname = \"t\"\ninitial = 5\n\
[[activity]]\nname = \"a\"\nreward = [0, 1]\n[[activity.level]]\n[[activity.level.module]]\n\
outcomes = [{ q = 1, p = 1, use = [2] }]\n[[plan]]\nactivity = \"a\"\n";

#[test]
fn model_hash_is_pinned() {
    // The encoding is explicit (hash.rs); this value must never change silently, since
    // policy libraries on disk carry it.
    let m = parse_str(SMALL, "small.toml").unwrap();
    assert_eq!(
        m.model_hash(),
        PINNED_SMALL_HASH,
        "{:#018x}",
        m.model_hash()
    );
}
const PINNED_SMALL_HASH: u64 = 0x2bac_d849_f173_852c;

#[test]
fn model_hash_ignores_plan_name_units_and_formatting() {
    let base = parse_str(SMALL, "small.toml").unwrap().model_hash();
    let variants = [
        SMALL.replace(
            "quality_levels = 2\n",
            "name = \"other\"\nquality_levels = 2\n",
        ),
        SMALL.replace("initial = 5\n", "initial = 5\nunit = \"s\"\n"),
        format!("{SMALL}[[plan]]\nactivity = \"a\"\nweight = 3.5\n"),
        SMALL.replace(
            "{ q = 1, p = 1, use = [2] }",
            "{ use = [2], p = 1.0, q = 1 }",
        ),
        format!("# a comment\n{SMALL}"),
    ];
    for v in &variants {
        assert_eq!(parse_str(v, "x.toml").unwrap().model_hash(), base, "{v}");
    }
}

#[test]
fn model_hash_changes_with_the_model() {
    let base = parse_str(SMALL, "small.toml").unwrap().model_hash();
    let variants = [
        SMALL
            .replace("quality_levels = 2", "quality_levels = 3")
            .replace("reward = [0, 1]", "reward = [0, 1, 2]"),
        SMALL.replace("initial = 5", "initial = 6"),
        SMALL.replace("initial = 5\n", "initial = 5\nstep = 2\n"),
        SMALL.replace("reward = [0, 1]", "reward = [0, 1.5]"),
        SMALL.replace("use = [2]", "use = [3]"),
        SMALL.replace("name = \"t\"", "name = \"time\""),
        SMALL.replace(
            "{ q = 1, p = 1, use = [2] }",
            "{ q = 1, p = 0.5, use = [2] }, { q = 0, p = 0.5, use = [2] }",
        ),
    ];
    for v in &variants {
        let m = parse_str(v, "x.toml").unwrap_or_else(|e| panic!("{v}\n{e}"));
        assert_ne!(m.model_hash(), base, "{v}");
    }
    // And the shipped missions all differ from each other.
    let hashes: std::collections::BTreeSet<u64> = mission_files()
        .iter()
        .map(|f| mission::load(f).unwrap().model_hash())
        .collect();
    assert_eq!(hashes.len(), mission_files().len());
}
