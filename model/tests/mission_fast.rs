//! The loader's fast path (model/src/mission/fast.rs) against the full `toml_edit`
//! loader: wherever the fast path accepts a file it must give the same `Mission` (and
//! model hash) as the full loader, and `parse_str` must give exactly what the full
//! loader gives (same mission, or the same problems). The mutated inputs of the
//! mission fuzzer are checked the same way in mission_fuzz.rs.

use std::path::{Path, PathBuf};

use std::fmt::Write;

use rover_model::mission::{
    load, parse_extended_str, parse_extended_str_full, parse_str, parse_str_fast,
    parse_str_fast_chunked, parse_str_full,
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
    // Cutting the text at module headers (fast/split.rs) never changes the result.
    for chunks in [2, 3, 7, 1000] {
        assert_eq!(
            parse_str_fast_chunked(text, origin, chunks),
            fast,
            "{origin}: {chunks} chunks"
        );
    }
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

/// BASE with more modules, levels and activity types, and entries of every kind after
/// the modules, so that cuts at module headers fall everywhere.
fn many_modules() -> String {
    let module = |name: &str| {
        format!(
            "\n[[activity.level.module]]\nname = \"{name}\"\noutcomes = [\n  \
             {{ from = [0, 1], q = 1, p = 0.5, use = [20] }},\n  \
             {{ from = [0, 1], q = 2, p = 0.5, use = [30] }},\n  \
             {{ from = 2, q = 2, p = 1, use = [10] }},\n]\n"
        )
    };
    let mut text = BASE.replacen("\n[[plan]]", &format!("{}\n[[plan]]", module("m2")), 1);
    text.push_str(&module("m3"));
    text.push_str("\n[[activity.level]]\nname = \"again\"\n");
    text.push_str(&module("m1"));
    text.push_str(&module("m2"));
    text.push_str("\n[[resource]]\nname = \"energy\"\ninitial = 5\n");
    text.push_str("\n[[activity]]\nname = \"other\"\nreward = [0, 1, 2]\n");
    text.push_str("[[activity.level]]\n");
    text.push_str(&module("a"));
    text.push_str("\n[[plan]]\nactivity = \"other\"\n");
    text.push_str(&module("b"));
    text
}

#[test]
fn cut_texts_agree() {
    let text = many_modules();
    // Two resources: the rows need two `use` amounts.
    let two = text
        .replace("use = [20]", "use = [20, 1]")
        .replace("use = [30]", "use = [30, 0]")
        .replace("use = [10]", "use = [10, 2]");
    assert!(agree(&two, "many.toml"), "{two}");
    // One resource: the fast path gives up on the rows, cut or not.
    assert!(!agree(&text, "many.toml"));
    for variant in [
        two.replace(
            "[[activity.level]]\nname = \"again\"",
            "[[activity.level]]\nname = \"shoot\"",
        ),
        two.replace("name = \"m3\"", "name = \"m\""),
        two.replace("name = \"m3\"\n", "name = \"m3\"\nname = \"x\"\n"),
        two.replace(
            "\n[[activity.level.module]]\nname = \"m3\"",
            "\n  [[activity.level.module]]\nname = \"m3\"",
        ),
        two.replace(
            "outcomes = [\n  {",
            "outcomes = [\n[[activity.level.module]]\n  {",
        ),
    ] {
        agree(&variant, "variant.toml");
    }
}

/// A generated file above the size from which the loader cuts it by default, through
/// `parse_str` and through `load` (the file is mapped, not read).
#[test]
fn big_generated_file_agrees() {
    let mut text = String::from("name = \"big\"\nquality_levels = 11\n\n[[resource]]\nname = \"time\"\ninitial = 5000\nstep = 3\n\n[[activity]]\nname = \"t\"\nreward = [0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]\n");
    for level in 0..3 {
        writeln!(text, "\n[[activity.level]]\nname = \"l{level}\"").unwrap();
        for module in 0..5 {
            writeln!(
                text,
                "\n[[activity.level.module]]\nname = \"m{module}\"\noutcomes = ["
            )
            .unwrap();
            for q in 0..11 {
                for k in 0..200u64 {
                    let use_ = 7 * k + 13 * module + q;
                    writeln!(text, "  {{ from = [{q}, {q}], q = {}, p = 0.005000000000000001, use = [{use_}] }},", (q + k) % 11).unwrap();
                }
            }
            text.push_str("]\n");
        }
    }
    text.push_str("\n[[plan]]\nactivity = \"t\"\n");
    assert!(text.len() > 1 << 20, "{} bytes", text.len());
    // Each input quality's 200 rows sum to 1 within the tolerance.
    let took = agree(&text, "big.toml");
    let path = std::env::temp_dir().join(format!("mission_fast_big_{}.toml", std::process::id()));
    std::fs::write(&path, &text).unwrap();
    let loaded = load(&path);
    std::fs::remove_file(&path).unwrap();
    assert_eq!(loaded.unwrap(), parse_str_full(&text, "big.toml").unwrap());
    assert!(took, "the big file fell back to the full loader");
}

/// Probabilities in the generated row spelling (read by the fast path's own decimal
/// conversion where it can) against `str::parse` in the full loader: every input
/// quality has a row `p = x` for a pseudo-random decimal `x` and a row `p = 1 - x`.
#[test]
fn generated_row_probabilities_agree() {
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let ql = 256;
    let mut rows = String::new();
    for q in 0..ql {
        let digits = 1 + next() % 24;
        let mut x = String::from("0.");
        for _ in 0..digits {
            x.push(char::from(b'0' + (next() % 10) as u8));
        }
        let x = match q {
            0 => "1".to_string(),
            1 => "0".to_string(),
            2 => "1.0".to_string(),
            3 => "0.0025000000000000005".to_string(),
            4 => "0.005000000000000001".to_string(),
            _ => x,
        };
        let rest = 1.0 - x.parse::<f64>().unwrap();
        writeln!(
            rows,
            "  {{ from = [{q}, {q}], q = {}, p = {x}, use = [{q}, 1] }},",
            q % 7
        )
        .unwrap();
        writeln!(
            rows,
            "  {{ from = [{q}, {q}], q = 0, p = {rest}, use = [3, {q}] }},"
        )
        .unwrap();
    }
    let text = format!(
        "quality_levels = {ql}\n[[resource]]\nname = \"a\"\ninitial = 10\n[[resource]]\nname = \"b\"\ninitial = 300\n\
         [[activity]]\nname = \"t\"\nreward = [{}]\n[[activity.level]]\n[[activity.level.module]]\noutcomes = [\n{rows}]\n\
         [[plan]]\nactivity = \"t\"\n",
        vec!["1"; ql].join(", ")
    );
    assert!(agree(&text, "probabilities.toml"), "{text}");
}

/// Variants of a small file: the plain ones must take the fast path and agree; the
/// others must fall back to the full loader (same result either way).
#[test]
fn syntax_variants_agree() {
    assert!(agree(BASE, "base.toml"));
    let plain: Vec<String> = vec![
        BASE.replace('\n', "\r\n"),
        BASE.replace("p = 0.5,", "p = 5e-1,"),
        BASE.replace("p = 0.5,", "p = 0.50000000000000000001,"),
        BASE.replace("q = 1, p = 0.5", "q = 1, p = 0.2")
            .replace("q = 2, p = 0.5", "q = 2, p = 0.8"),
        BASE.replace("{ from = [0, 1], q = 1", "{from = [0, 1], q = 1"),
        BASE.replace("p = 1, use", "p = 1.000, use"),
        BASE.replace("p = 0.5, use = [30]", "p = 0.5, use = [30, ]"),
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
        BASE.replace("from = [0, 1], q = 2", "from = [0, 01], q = 2"),
        BASE.replace("from = [0, 1], q = 2", "from = [0, 1], q = 02"),
        BASE.replace("p = 0.5, use = [30]", "p = 00.5, use = [30]"),
        BASE.replace("p = 0.5, use = [30]", "p = 0.5, use = [30, 1, 2, 3, 4]"),
        BASE.replace("p = 0.5, use = [30]", "p = 0.5, use = [99999999999999999999]"),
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
