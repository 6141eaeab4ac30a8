//! One test per rule of the factored module descriptor (`docs/mission-format.md`:
//! `quality = [{ from, q, p }]` and `consumption = [{ from, p, use }]` instead of
//! `outcomes`): a broken variant of a valid file must be rejected with a problem that
//! names the file and line, the entry and what is wrong; and a valid one loads as its
//! product written out.

use rover_model::mission::parse_str;

const BASE: &str = r#"
name = "factored"
quality_levels = 4

[[resource]]
name = "time"
initial = 600
step = 10

[[resource]]
name = "energy"
initial = 40

[[activity]]
name = "picture"
reward = [0.0, 2.0, 5.0, 9.0]

[[activity.level]]
name = "locate"

[[activity.level.module]]
name = "wide-scan"
outcomes = [ { q = 2, p = 0.8, use = [60, 2] }, { q = 1, p = 0.2, use = [90, 3] } ]

[[activity.level]]
name = "shoot"

[[activity.level.module]]
name = "mosaic"
quality = [
  { from = [2, 3], q = 3, p = 0.7 },
  { from = [2, 3], q = 2, p = 0.3 },
  { from = [0, 1], q = 1, p = 1.0 },
]
consumption = [
  { p = 0.5, use = [120, 6] },
  { p = 0.5, use = [180, 8] },
]

[[plan]]
activity = "picture"
"#;

/// The mosaic module of BASE written out as its product, one input quality at a time.
const PRODUCT: &str = r#"outcomes = [
  { from = 0, q = 1, p = 0.5, use = [120, 6] },
  { from = 0, q = 1, p = 0.5, use = [180, 8] },
  { from = 1, q = 1, p = 0.5, use = [120, 6] },
  { from = 1, q = 1, p = 0.5, use = [180, 8] },
  { from = [2, 3], q = 3, p = 0.35, use = [120, 6] },
  { from = [2, 3], q = 3, p = 0.35, use = [180, 8] },
  { from = [2, 3], q = 2, p = 0.15, use = [120, 6] },
  { from = [2, 3], q = 2, p = 0.15, use = [180, 8] },
]
"#;

const MOSAIC: &str = "activity \"picture\" / level \"shoot\" / module \"mosaic\"";

fn mutate(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "test bug: {from:?} not in BASE");
    BASE.replacen(from, to, 1)
}

/// The text of BASE's mosaic module's two lists, to replace as a whole.
fn lists() -> &'static str {
    let start = BASE.find("quality = [").expect("quality list");
    let end = BASE.find("\n[[plan]]").expect("plan");
    &BASE[start..end]
}

fn problems(text: &str) -> Vec<String> {
    match parse_str(text, "t.toml") {
        Ok(_) => panic!("a broken file was accepted:\n{text}"),
        Err(e) => e.problems().iter().map(|p| p.to_string()).collect(),
    }
}

/// Some problem contains every needle.
#[track_caller]
fn expect(text: &str, needles: &[&str]) {
    let ps = problems(text);
    assert!(
        ps.iter().any(|p| needles.iter().all(|n| p.contains(n))),
        "no problem contains all of {needles:?}; problems:\n{}",
        ps.join("\n")
    );
}

/// 1-based line of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    text[..text.find(needle).expect("needle")]
        .matches('\n')
        .count()
        + 1
}

#[test]
fn factored_module_is_its_product() {
    let factored = parse_str(BASE, "t.toml").unwrap();
    let written = parse_str(&BASE.replacen(lists(), PRODUCT, 1), "t.toml").unwrap();
    let (f, w) = (
        &factored.activities[0].levels[1].modules[0],
        &written.activities[0].levels[1].modules[0],
    );
    // Same rows for every input quality, in the same order (the `from` ranges of the
    // product rows may be written differently).
    for q in 0..4 {
        let rows = |m: &rover_model::Module| {
            m.outcomes_from(q)
                .map(|o| (o.q, o.p.to_bits(), o.use_.to_vec()))
                .collect::<Vec<_>>()
        };
        assert_eq!(rows(f), rows(w), "input quality {q}");
    }
    assert_eq!(
        f.outcomes.len(),
        6,
        "2 x 2 rows from [2, 3], 1 x 2 from [0, 1]"
    );
    // The factored form uses no extension: a base mission.
    assert!(!factored.is_extended());
}

#[test]
fn consumption_may_depend_on_the_input_quality() {
    let text = mutate(
        "  { p = 0.5, use = [120, 6] },\n  { p = 0.5, use = [180, 8] },",
        "  { from = [0, 2], p = 1.0, use = [120, 6] },\n  { from = 3, p = 1.0, use = [180, 8] },",
    );
    let m = parse_str(&text, "t.toml").unwrap();
    let module = &m.activities[0].levels[1].modules[0];
    let uses: Vec<Vec<u64>> = module.outcomes_from(3).map(|o| o.use_.to_vec()).collect();
    assert_eq!(uses, vec![vec![180, 8], vec![180, 8]]);
    let uses: Vec<Vec<u64>> = module.outcomes_from(2).map(|o| o.use_.to_vec()).collect();
    assert_eq!(uses, vec![vec![120, 6], vec![120, 6]]);
}

// ---- the form of the module ----
#[test]
fn outcomes_and_factored_lists_never_mix() {
    let text = mutate(
        "consumption = [",
        "outcomes = [ { q = 1, p = 1.0, use = [1, 1] } ]\nconsumption = [",
    );
    expect(
        &text,
        &[
            &format!("t.toml:{}", line_of(&text, "quality = [")),
            MOSAIC,
            "`outcomes` and `quality` in one module",
            "never a mix",
        ],
    );
}
#[test]
fn quality_without_consumption() {
    let start = BASE.find("consumption = [").unwrap();
    let end = BASE.find("\n[[plan]]").unwrap();
    let text = BASE.replacen(&BASE[start..end], "", 1);
    expect(
        &text,
        &[
            &format!("t.toml:{}", line_of(&text, "quality = [")),
            MOSAIC,
            "`quality` without `consumption`",
        ],
    );
}
#[test]
fn consumption_without_quality() {
    let start = BASE.find("quality = [").unwrap();
    let end = BASE.find("consumption = [").unwrap();
    let text = BASE.replacen(&BASE[start..end], "", 1);
    expect(&text, &[MOSAIC, "`consumption` without `quality`"]);
}
#[test]
fn no_descriptor_at_all() {
    let text = BASE.replacen(lists(), "", 1);
    expect(
        &text,
        &[
            MOSAIC,
            "missing the module's descriptor",
            "`outcomes`",
            "`quality`",
        ],
    );
}
#[test]
fn empty_lists() {
    expect(
        &mutate(
            "  { p = 0.5, use = [120, 6] },\n  { p = 0.5, use = [180, 8] },\n",
            "",
        ),
        &[
            MOSAIC,
            "`consumption` is empty",
            "consumption rows { p, use }",
        ],
    );
    let start = BASE.find("  { from = [2, 3], q = 3").unwrap();
    let end = BASE.find("]\nconsumption").unwrap();
    expect(
        &BASE.replacen(&BASE[start..end], "", 1),
        &[MOSAIC, "`quality` is empty"],
    );
}
#[test]
fn lists_must_be_arrays_of_tables() {
    expect(
        &mutate("consumption = [", "consumption = 3\nunused = ["),
        &[MOSAIC, "`consumption` must be an array of tables"],
    );
    expect(
        &mutate("  { p = 0.5, use = [120, 6] },", "  7,"),
        &[MOSAIC, "`consumption` element 1 must be a table"],
    );
}

// ---- rows ----
#[test]
fn unknown_keys_in_rows() {
    let text = mutate(
        "{ from = [2, 3], q = 3, p = 0.7 }",
        "{ from = [2, 3], q = 3, p = 0.7, use = [1, 1] }",
    );
    expect(
        &text,
        &[
            &format!("t.toml:{}", line_of(&text, "use = [1, 1]")),
            &format!("{MOSAIC} / quality row 1"),
            "unknown key `use`",
            "`from`, `q`, `p`",
        ],
    );
    expect(
        &mutate(
            "{ p = 0.5, use = [120, 6] }",
            "{ p = 0.5, q = 1, use = [120, 6] }",
        ),
        &[
            &format!("{MOSAIC} / consumption row 1"),
            "unknown key `q`",
            "`from`, `p`, `use`",
        ],
    );
    // `renew` (renewable resources) belongs to outcome rows only.
    let renew = mutate(
        "{ p = 0.5, use = [120, 6] }",
        "{ p = 0.5, use = [120, 6], renew = [0, 0] }",
    );
    let e = parse_str(&renew, "t.toml").unwrap_err();
    assert!(
        e.lines()
            .iter()
            .any(|l| l.contains("consumption row 1") && l.contains("unknown key `renew`")),
        "{:?}",
        e.lines()
    );
}
#[test]
fn unknown_module_key() {
    expect(
        &mutate("consumption = [", "qualities = []\nconsumption = ["),
        &[
            MOSAIC,
            "unknown key `qualities`",
            "`quality`, `consumption`",
        ],
    );
}
#[test]
fn quality_row_needs_q_and_p() {
    let text = mutate(
        "{ from = [0, 1], q = 1, p = 1.0 }",
        "{ from = [0, 1], p = 1.0 }",
    );
    expect(
        &text,
        &[
            &format!("{MOSAIC} / quality row 3"),
            "missing required key `q`",
        ],
    );
    expect(
        &mutate(
            "{ from = [0, 1], q = 1, p = 1.0 }",
            "{ from = [0, 1], q = 1 }",
        ),
        &[
            &format!("{MOSAIC} / quality row 3"),
            "missing required key `p`",
        ],
    );
}
#[test]
fn consumption_row_needs_use_and_p() {
    expect(
        &mutate("{ p = 0.5, use = [120, 6] }", "{ p = 0.5 }"),
        &[
            &format!("{MOSAIC} / consumption row 1"),
            "missing required key `use`",
        ],
    );
    expect(
        &mutate("{ p = 0.5, use = [120, 6] }", "{ use = [120, 6] }"),
        &[
            &format!("{MOSAIC} / consumption row 1"),
            "missing required key `p`",
        ],
    );
}
#[test]
fn output_quality_out_of_range() {
    let text = mutate(
        "{ from = [2, 3], q = 3, p = 0.7 }",
        "{ from = [2, 3], q = 4, p = 0.7 }",
    );
    expect(
        &text,
        &[
            &format!("t.toml:{}", line_of(&text, "q = 4")),
            &format!("{MOSAIC} / quality row 1"),
            "output quality `q` = 4 is out of range 0..=3",
        ],
    );
}
#[test]
fn from_ranges_checked_in_both_lists() {
    expect(
        &mutate(
            "{ from = [2, 3], q = 3, p = 0.7 }",
            "{ from = [3, 2], q = 3, p = 0.7 }",
        ),
        &[&format!("{MOSAIC} / quality row 1"), "reversed"],
    );
    expect(
        &mutate(
            "{ p = 0.5, use = [120, 6] }",
            "{ from = [0, 4], p = 0.5, use = [120, 6] }",
        ),
        &[
            &format!("{MOSAIC} / consumption row 1"),
            "`from` [0, 4] is out of range",
            "0..=3",
        ],
    );
    expect(
        &mutate(
            "{ p = 0.5, use = [120, 6] }",
            "{ from = \"all\", p = 0.5, use = [120, 6] }",
        ),
        &[&format!("{MOSAIC} / consumption row 1"), "`from` must be"],
    );
}
#[test]
fn probability_outside_unit_interval() {
    expect(
        &mutate("{ p = 0.5, use = [120, 6] }", "{ p = 1.5, use = [120, 6] }"),
        &[
            &format!("{MOSAIC} / consumption row 1"),
            "`p` = 1.5 is outside [0, 1]",
        ],
    );
    expect(
        &mutate(
            "{ from = [2, 3], q = 3, p = 0.7 }",
            "{ from = [2, 3], q = 3, p = -0.1 }",
        ),
        &[&format!("{MOSAIC} / quality row 1"), "outside [0, 1]"],
    );
}
#[test]
fn use_arity_and_type() {
    let text = mutate("{ p = 0.5, use = [120, 6] }", "{ p = 0.5, use = [120] }");
    expect(
        &text,
        &[
            &format!("t.toml:{}", line_of(&text, "use = [120] }")),
            &format!("{MOSAIC} / consumption row 1"),
            "`use` has 1 values but the mission has 2 resource(s)",
        ],
    );
    expect(
        &mutate(
            "{ p = 0.5, use = [120, 6] }",
            "{ p = 0.5, use = [120, 6.0] }",
        ),
        &[
            &format!("{MOSAIC} / consumption row 1"),
            "`use` element 2",
            "integer",
        ],
    );
}

// ---- probability sums, each list on its own ----
#[test]
fn quality_sums_per_input_quality() {
    let text = mutate(
        "{ from = [2, 3], q = 2, p = 0.3 }",
        "{ from = [2, 3], q = 2, p = 0.2 }",
    );
    expect(
        &text,
        &[
            &format!("t.toml:{}", line_of(&text, "quality = [")),
            &format!("{MOSAIC} / input quality 2..=3"),
            "2 applicable quality row(s) sum to 0.8999999999999999, not 1",
        ],
    );
}
#[test]
fn quality_rows_must_cover_every_input_quality() {
    expect(
        &mutate(
            "{ from = [0, 1], q = 1, p = 1.0 }",
            "{ from = 0, q = 1, p = 1.0 }",
        ),
        &[
            &format!("{MOSAIC} / input quality 1:"),
            "no quality row applies",
        ],
    );
}
#[test]
fn consumption_sums_per_input_quality() {
    let text = mutate(
        "{ p = 0.5, use = [180, 8] }",
        "{ from = [1, 3], p = 0.5, use = [180, 8] }",
    );
    expect(
        &text,
        &[
            &format!("t.toml:{}", line_of(&text, "consumption = [")),
            &format!("{MOSAIC} / input quality 0:"),
            "1 applicable consumption row(s) sum to 0.5, not 1",
        ],
    );
    expect(
        &mutate(
            "{ p = 0.5, use = [180, 8] }",
            "{ from = [1, 3], p = 0.5, use = [180, 8] },\n  { from = 0, p = 0.25, use = [1, 1] }",
        ),
        &[
            &format!("{MOSAIC} / input quality 0:"),
            "consumption row(s) sum to 0.75",
        ],
    );
}
#[test]
fn every_problem_is_reported() {
    // A broken row in each list and a broken sum: all three reported at once.
    let text = mutate(
        "{ from = [2, 3], q = 3, p = 0.7 }",
        "{ from = [2, 3], q = 9, p = 0.7 }",
    )
    .replacen("{ p = 0.5, use = [120, 6] }", "{ p = 0.5, use = [120] }", 1)
    .replacen(
        "{ from = [0, 1], q = 1, p = 1.0 }",
        "{ from = [0, 1], q = 1, p = 0.5 }",
        1,
    );
    let ps = problems(&text);
    assert!(
        ps.iter()
            .any(|p| p.contains("quality row 1") && p.contains("out of range")),
        "{ps:?}"
    );
    assert!(
        ps.iter()
            .any(|p| p.contains("consumption row 1") && p.contains("`use` has 1")),
        "{ps:?}"
    );
    assert!(
        ps.iter()
            .any(|p| p.contains("input quality 0..=1") && p.contains("sum to 0.5")),
        "{ps:?}"
    );
}
