//! The loader's fast path (model/src/mission/fast.rs) against the full `toml_edit`
//! loader: wherever the fast path accepts a file it must give the same `Mission` (and
//! model hash) as the full loader, and `parse_str` must give exactly what the full
//! loader gives (same mission, or the same problems). The mutated inputs of the
//! mission fuzzer are checked the same way in mission_fuzz.rs.

use std::path::{Path, PathBuf};

use rover_model::mission::{
    parse_extended_str, parse_extended_str_full, parse_str, parse_str_fast, parse_str_full,
};

fn toml_files(dir: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(dir);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// Both loaders on `text`; returns whether the fast path accepted it.
fn agree(text: &str, origin: &str) -> bool {
    let full = parse_str_full(text, origin);
    let fast = parse_str_fast(text, origin);
    if let Some(f) = &fast {
        let m = full.as_ref().unwrap_or_else(|e| {
            panic!("{origin}: fast path accepted what the full loader refuses: {e}")
        });
        assert_eq!(f, m, "{origin}: fast and full missions differ");
        assert_eq!(f.model_hash(), m.model_hash(), "{origin}");
    }
    match (parse_str(text, origin), &full) {
        (Ok(a), Ok(b)) => assert_eq!(&a, b, "{origin}"),
        (Err(a), Err(b)) => assert_eq!(a.lines(), b.lines(), "{origin}"),
        (a, b) => panic!("{origin}: parse_str {a:?} but the full loader {b:?}"),
    }
    match (
        parse_extended_str(text, origin),
        parse_extended_str_full(text, origin),
    ) {
        (Ok(a), Ok(b)) => assert_eq!(a, b, "{origin}"),
        (Err(a), Err(b)) => assert_eq!(a.lines(), b.lines(), "{origin}"),
        (a, b) => panic!("{origin}: parse_extended_str {a:?} but the full loader {b:?}"),
    }
    fast.is_some()
}

#[test]
fn shipped_missions_agree_and_plain_ones_take_the_fast_path() {
    let mut fast = 0;
    for path in toml_files("missions")
        .into_iter()
        .chain(toml_files("bench/missions"))
    {
        let text = std::fs::read_to_string(&path).unwrap();
        let origin = path.display().to_string();
        let took = agree(&text, &origin);
        // Every base mission we ship is plain TOML: the fast path must take it (else
        // the speed-up silently disappears); extension files are the full loader's.
        let is_ext = path
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("ext-"));
        assert_eq!(took, !is_ext, "{origin}");
        fast += usize::from(took);
    }
    assert!(fast >= 10, "only {fast} files took the fast path");
}

const BASE: &str = r#"# a comment
name = "demo"
quality_levels = 3

[[resource]]
name = "time"
unit = "s"
initial = 100
step = 10

[[activity]]
name = "pic"
reward = [0.0, 1, 2.5]

[[activity.level]]
name = "shoot"

[[activity.level.module]]
name = "m"
outcomes = [
  { from = [0, 1], q = 1, p = 0.5, use = [20] },
  { from = [0, 1], q = 2, p = 0.5, use = [30] }, # trailing comment
  { from = 2, q = 2, p = 1, use = [10] },
]

[[plan]]
activity = "pic"
weight = 2.0

[[plan]]
activity = "pic"
"#;

/// Variants of a small file: the plain ones must take the fast path and agree; the
/// others must fall back to the full loader (same result either way).
#[test]
fn syntax_variants_agree() {
    assert!(agree(BASE, "base.toml"));
    let plain: Vec<String> = vec![
        BASE.replace('\n', "\r\n"),
        BASE.replace("p = 0.5,", "p = 5e-1,"),
        BASE.replace("p = 0.5,", "p = +0.5,"),
        BASE.replace("weight = 2.0", "weight = 2"),
        BASE.replace("weight = 2.0", "weight = -0.0"),
        BASE.replace("use = [20] }", "use = [20,] }"),
        BASE.replace("  { from = 2", "\n  # a row\n\n\t{ from = 2"),
        BASE.replace("name = \"shoot\"\n", ""),
        BASE.replace("name = \"m\"\n", ""),
        BASE.replace("unit = \"s\"\n", ""),
        BASE.replace("step = 10\n", ""),
        BASE.replace("name = \"demo\"\n", ""),
        BASE.replace("name = \"time\"", "name = \"t\u{e9}\tx\""),
        BASE.trim_end().to_string(),
        format!("  {}", BASE.replace("\n[[", "\n  [[")),
    ];
    for (i, text) in plain.iter().enumerate() {
        assert!(
            agree(text, "plain.toml"),
            "plain variant {i} fell back:\n{text}"
        );
    }
    let fallback: Vec<String> = vec![
        // other TOML spellings of the same content: the full loader reads them
        BASE.replace("name = \"pic\"", "name = \"p\\u0069c\""),
        BASE.replace("name = \"time\"", "name = 'time'"),
        BASE.replace("initial = 100", "initial = 1_00"),
        BASE.replace("initial = 100", "initial = 0x64"),
        BASE.replace("[[resource]]", "[[ resource ]]"),
        BASE.replace("name = \"demo\"", "\"name\" = \"demo\""),
        BASE.replace("{ from = 2, q = 2, p = 1, use = [10] }", "{ from = 2, q = 2, p = 1, use = [\n10] }"),
        // invalid files: the full loader reports them
        BASE.replace("quality_levels = 3", "quality_levels = 3.0"),
        BASE.replace("quality_levels = 3", "quality_levels = 1"),
        BASE.replace("quality_levels = 3", "quality_levels = 300"),
        BASE.replace("p = 1,", "p = 0.9,"),
        BASE.replace("p = 1,", "p = 1.5,"),
        BASE.replace("p = 1,", "p = nan,"),
        BASE.replace("p = 1,", "p = 1e400,"),
        BASE.replace("from = 2,", "from = [2, 1],"),
        BASE.replace("from = 2,", "from = 3,"),
        BASE.replace("from = 2,", "from = [2],"),
        BASE.replace("from = 2,", "from = -2,"),
        BASE.replace("q = 2, p = 1", "q = 3, p = 1"),
        BASE.replace("use = [10]", "use = [10, 1]"),
        BASE.replace("use = [10]", "use = [-1]"),
        BASE.replace("use = [10]", "use = [1.0]"),
        BASE.replace("initial = 100", "initial = -100"),
        BASE.replace("step = 10", "step = 0"),
        BASE.replace("reward = [0.0, 1, 2.5]", "reward = [0.0, 1]"),
        BASE.replace("reward = [0.0, 1, 2.5]", "reward = [0.0, 1, \"x\"]"),
        BASE.replace("weight = 2.0", "weight = -1.0"),
        BASE.replace("activity = \"pic\"\nweight", "activity = \"nope\"\nweight"),
        BASE.replace("name = \"shoot\"", "name = \"  \""),
        BASE.replace("name = \"time\"", "name = \"\""),
        BASE.replace("step = 10", "step = 10\nstep = 10"),
        BASE.replace("step = 10", "step = 10\ncapacity = 200"),
        BASE.replace("name = \"shoot\"", "name = \"shoot\"\nabort = true"),
        BASE.replace("weight = 2.0", "weight = 2.0\nid = \"a\""),
        BASE.replace("use = [10] }", "use = [10], renew = [1] }"),
        BASE.replace("use = [10] }", "use = [10], }"),
        BASE.replace("use = [10] }", "use = [10], q = 2 }"),
        BASE.replace("quality_levels = 3", "quality_levels = 3\nextra = 1"),
        BASE.replace("[[activity.level]]", "[activity.level]"),
        BASE.replace("[[activity]]\n", ""),
        BASE.replace("weight = 2.0", "weight = 2.0 x"),
        BASE.replace("weight = 2.0", "weight = 02.0"),
        BASE.replace("weight = 2.0", "weight = 2."),
        BASE.replace("weight = 2.0", "weight = 1979-05-27"),
        BASE.replace("# a comment", "# a \u{7f} comment"),
        BASE.replace('\n', "\r"),
        format!("{BASE}[[plan]]\n"),
        BASE.replace("activity = \"pic\"\n", ""),
        format!("\u{feff}{BASE}"),
        format!("{BASE}\n[[activity.level.module]]\nname = \"m\"\noutcomes = [{{ q = 0, p = 1, use = [0] }}]\n"),
    ];
    for (i, text) in fallback.iter().enumerate() {
        assert!(
            !agree(text, "other.toml"),
            "variant {i} took the fast path:\n{text}"
        );
    }
}
