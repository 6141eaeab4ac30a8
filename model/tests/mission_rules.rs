//! One test per mission-file rule (docs/mission-format.md): a broken variant of a valid file
//! must be rejected with a problem that names the entry and says what is wrong.

use rover_model::mission::{parse_str, plan_from_str, MissionError};

const BASE: &str = r#"
name = "base"
quality_levels = 4

[[resource]]
name = "time"
unit = "s"
initial = 600
step = 10

[[resource]]
name = "energy"
unit = "Wh"
initial = 40

[[activity]]
name = "picture"
reward = [0.0, 2.0, 5.0, 9.0]

[[activity.level]]
name = "locate"

[[activity.level.module]]
name = "wide-scan"
outcomes = [
  { q = 2, p = 0.8, use = [60, 2] },
  { q = 1, p = 0.2, use = [90, 3] },
]

[[activity.level]]
name = "shoot"

[[activity.level.module]]
name = "high-res"
outcomes = [
  { from = [2, 3], q = 3, p = 0.9, use = [30, 4] },
  { from = [2, 3], q = 2, p = 0.1, use = [30, 4] },
  { from = [0, 1], q = 1, p = 1.0, use = [30, 4] },
]

[[activity.level.module]]
name = "low-res"
outcomes = [ { q = 1, p = 1.0, use = [10, 1] } ]

[[activity]]
name = "drive"
reward = [0, 1, 2, 3]

[[activity.level]]
name = "go"

[[activity.level.module]]
name = "fast"
outcomes = [ { q = 3, p = 0.5, use = [100, 10] }, { q = 2, p = 0.5, use = [100, 10] } ]

[[plan]]
activity = "picture"

[[plan]]
activity = "drive"
weight = 2.0
"#;

/// BASE with the first occurrence of `from` replaced by `to` (which must exist).
fn mutate(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "test bug: {from:?} not in BASE");
    BASE.replacen(from, to, 1)
}

fn problems(text: &str) -> Vec<String> {
    match parse_str(text, "t.toml") {
        Ok(_) => panic!("a broken file was accepted:\n{text}"),
        Err(e) => {
            assert!(!e.problems().is_empty());
            e.problems().iter().map(|p| p.to_string()).collect()
        }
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

#[test]
fn base_is_valid() {
    let m = parse_str(BASE, "t.toml").unwrap();
    assert_eq!(m.name, "base");
    assert_eq!(m.quality_levels, 4);
    assert_eq!(m.activities.len(), 2);
    assert_eq!(m.activities[0].levels[1].modules.len(), 2);
    assert_eq!(m.plan.len(), 2);
    assert_eq!(m.plan[0].weight, 1.0);
    assert_eq!(m.plan[1].activity, 1);
    assert_eq!(m.activities[1].reward, vec![0.0, 1.0, 2.0, 3.0]);
}

// ---- quality_levels ----
#[test]
fn quality_levels_too_small() {
    expect(
        &mutate("quality_levels = 4", "quality_levels = 1"),
        &["t.toml:3", "quality_levels", "2..=256", "got 1"],
    );
}
#[test]
fn quality_levels_too_large() {
    expect(
        &mutate("quality_levels = 4", "quality_levels = 257"),
        &["quality_levels", "got 257"],
    );
}
#[test]
fn quality_levels_missing() {
    expect(
        &mutate("quality_levels = 4", ""),
        &["missing required key `quality_levels`"],
    );
}
#[test]
fn quality_levels_float_rejected() {
    expect(
        &mutate("quality_levels = 4", "quality_levels = 4.0"),
        &["quality_levels", "integer", "float"],
    );
}

// ---- resources ----
#[test]
fn no_resources() {
    let text = mutate(
        "[[resource]]\nname = \"time\"\nunit = \"s\"\ninitial = 600\nstep = 10\n",
        "",
    )
    .replacen(
        "[[resource]]\nname = \"energy\"\nunit = \"Wh\"\ninitial = 40\n",
        "",
        1,
    );
    expect(&text, &["missing `resource`"]);
}
#[test]
fn too_many_resources() {
    let extra = "[[resource]]\nname = \"a\"\ninitial = 1\n[[resource]]\nname = \"b\"\ninitial = 1\n[[resource]]\nname = \"c\"\ninitial = 1\n[[resource]]\n";
    expect(
        &mutate(
            "[[resource]]\nname = \"time\"",
            &format!("{extra}name = \"time\""),
        ),
        &["1 to 4 [[resource]]", "found 5"],
    );
}
#[test]
fn initial_negative() {
    expect(
        &mutate("initial = 600", "initial = -5"),
        &[
            "resource \"time\"",
            "`initial`",
            "non-negative integer",
            "-5",
        ],
    );
}
#[test]
fn initial_float_rejected() {
    expect(
        &mutate("initial = 600", "initial = 600.0"),
        &["resource \"time\"", "`initial`", "float"],
    );
}
#[test]
fn initial_missing() {
    expect(
        &mutate("initial = 40\n", ""),
        &["resource \"energy\"", "missing required key `initial`"],
    );
}
#[test]
fn step_zero_rejected() {
    expect(
        &mutate("step = 10", "step = 0"),
        &["resource \"time\"", "`step` must be at least 1"],
    );
}
#[test]
fn step_float_rejected() {
    expect(
        &mutate("step = 10", "step = 2.5"),
        &["resource \"time\"", "`step`", "float"],
    );
}
#[test]
fn step_and_unit_defaults() {
    let m = parse_str(&mutate("unit = \"Wh\"\n", ""), "t.toml").unwrap();
    assert_eq!(m.resources[1].step, 1);
    assert_eq!(m.resources[1].unit, "");
    assert_eq!(m.resources[0].step, 10);
}
#[test]
fn resource_name_missing() {
    expect(
        &mutate("name = \"energy\"\n", ""),
        &["resource 2", "missing required key `name`"],
    );
}
#[test]
fn grid_too_large_rejected() {
    let text = mutate(
        "initial = 600\nstep = 10",
        "initial = 9223372036854775807\nstep = 1",
    )
    .replacen("initial = 40", "initial = 9223372036854775807", 1);
    expect(&text, &["grid", "too large"]);
}

// ---- rewards ----
#[test]
fn reward_wrong_length() {
    expect(
        &mutate("reward = [0.0, 2.0, 5.0, 9.0]", "reward = [0.0, 2.0, 5.0]"),
        &[
            "activity \"picture\"",
            "`reward` has 3 values",
            "quality_levels = 4",
        ],
    );
}
#[test]
fn reward_nan_rejected() {
    expect(
        &mutate(
            "reward = [0.0, 2.0, 5.0, 9.0]",
            "reward = [0.0, nan, 5.0, 9.0]",
        ),
        &["activity \"picture\"", "`reward` element 2", "finite"],
    );
}
#[test]
fn reward_infinite_rejected() {
    expect(
        &mutate("reward = [0, 1, 2, 3]", "reward = [0, 1, 2, inf]"),
        &["activity \"drive\"", "`reward` element 4", "finite"],
    );
}
#[test]
fn reward_string_rejected() {
    expect(
        &mutate("reward = [0, 1, 2, 3]", "reward = [0, 1, \"2\", 3]"),
        &["activity \"drive\"", "must be a number", "string"],
    );
}

// ---- outcome rows ----
const ROW2: &str = "activity \"picture\" / level \"locate\" / module \"wide-scan\" / outcome row 2";

#[test]
fn p_above_one() {
    expect(
        &mutate(
            "{ q = 1, p = 0.2, use = [90, 3] }",
            "{ q = 1, p = 1.2, use = [90, 3] }",
        ),
        &[ROW2, "`p` = 1.2 is outside [0, 1]"],
    );
}
#[test]
fn p_negative() {
    expect(
        &mutate(
            "{ q = 1, p = 0.2, use = [90, 3] }",
            "{ q = 1, p = -0.2, use = [90, 3] }",
        ),
        &[ROW2, "outside [0, 1]"],
    );
}
#[test]
fn p_nan() {
    expect(
        &mutate(
            "{ q = 1, p = 0.2, use = [90, 3] }",
            "{ q = 1, p = nan, use = [90, 3] }",
        ),
        &[ROW2, "`p` must be finite"],
    );
}
#[test]
fn p_missing() {
    expect(
        &mutate(
            "{ q = 1, p = 0.2, use = [90, 3] }",
            "{ q = 1, use = [90, 3] }",
        ),
        &[ROW2, "missing required key `p`"],
    );
}
#[test]
fn use_wrong_length() {
    expect(
        &mutate(
            "{ q = 1, p = 0.2, use = [90, 3] }",
            "{ q = 1, p = 0.2, use = [90] }",
        ),
        &[ROW2, "`use` has 1 values", "2 resource"],
    );
}
#[test]
fn use_negative() {
    expect(
        &mutate(
            "{ q = 1, p = 0.2, use = [90, 3] }",
            "{ q = 1, p = 0.2, use = [90, -3] }",
        ),
        &[ROW2, "`use` element 2", "non-negative", "-3"],
    );
}
#[test]
fn use_float_rejected() {
    expect(
        &mutate(
            "{ q = 1, p = 0.2, use = [90, 3] }",
            "{ q = 1, p = 0.2, use = [90.5, 3] }",
        ),
        &[ROW2, "`use` element 1", "float"],
    );
}
#[test]
fn q_out_of_range() {
    expect(
        &mutate(
            "{ q = 1, p = 0.2, use = [90, 3] }",
            "{ q = 4, p = 0.2, use = [90, 3] }",
        ),
        &[ROW2, "`q` = 4 is out of range 0..=3"],
    );
}
#[test]
fn q_float_rejected() {
    expect(
        &mutate(
            "{ q = 1, p = 0.2, use = [90, 3] }",
            "{ q = 1.0, p = 0.2, use = [90, 3] }",
        ),
        &[ROW2, "`q`", "float"],
    );
}

const HR: &str = "activity \"picture\" / level \"shoot\" / module \"high-res\"";

#[test]
fn from_reversed() {
    expect(
        &mutate("from = [0, 1]", "from = [1, 0]"),
        &[HR, "outcome row 3", "reversed"],
    );
}
#[test]
fn from_out_of_range() {
    expect(
        &mutate("from = [2, 3], q = 3", "from = [2, 4], q = 3"),
        &[HR, "outcome row 1", "out of range", "0..=3"],
    );
}
#[test]
fn from_single_index_out_of_range() {
    expect(
        &mutate("from = [0, 1]", "from = 7"),
        &[HR, "outcome row 3", "`from` 7 is out of range"],
    );
}
#[test]
fn from_single_index_accepted() {
    let text = mutate("{ from = [0, 1], q = 1, p = 1.0, use = [30, 4] }", "{ from = 0, q = 1, p = 1.0, use = [30, 4] },\n  { from = 1, q = 1, p = 1.0, use = [30, 4] }");
    let m = parse_str(&text, "t.toml").unwrap();
    let rows = &m.activities[0].levels[1].modules[0].outcomes;
    assert_eq!((rows[2].from.lo, rows[2].from.hi), (0, 0));
    assert_eq!((rows[3].from.lo, rows[3].from.hi), (1, 1));
    // Rows without `from` apply to every input quality.
    let wide = &m.activities[0].levels[0].modules[0].outcomes[0];
    assert_eq!((wide.from.lo, wide.from.hi), (0, 3));
}
#[test]
fn from_wrong_shape() {
    expect(
        &mutate("from = [0, 1]", "from = [0, 1, 2]"),
        &[HR, "outcome row 3", "3 elements"],
    );
    expect(
        &mutate("from = [0, 1]", "from = \"low\""),
        &[HR, "outcome row 3", "`from` must be"],
    );
}
#[test]
fn probabilities_do_not_sum_to_one() {
    expect(
        &mutate("q = 3, p = 0.9", "q = 3, p = 0.8"),
        &[HR, "input quality 2..=3", "sum to 0.9", "not 1"],
    );
}
#[test]
fn probabilities_sum_within_tolerance_accepted() {
    let text = mutate("q = 3, p = 0.9", "q = 3, p = 0.9000000000001");
    parse_str(&text, "t.toml").unwrap();
}
#[test]
fn uncovered_input_quality() {
    expect(
        &mutate("from = [0, 1]", "from = [0, 0]"),
        &[HR, "input quality 1:", "no outcome row applies"],
    );
}
#[test]
fn overlapping_from_sums_above_one() {
    expect(
        &mutate("from = [0, 1]", "from = [0, 2]"),
        &[HR, "input quality 2:", "sum to 2"],
    );
}
#[test]
fn empty_outcomes() {
    expect(
        &mutate(
            "outcomes = [ { q = 1, p = 1.0, use = [10, 1] } ]",
            "outcomes = []",
        ),
        &["module \"low-res\"", "`outcomes` is empty"],
    );
}
#[test]
fn outcomes_missing() {
    expect(
        &mutate("outcomes = [ { q = 1, p = 1.0, use = [10, 1] } ]", ""),
        &[
            "module \"low-res\"",
            "missing the module's descriptor",
            "`outcomes`",
        ],
    );
}

// ---- structure ----
#[test]
fn activity_without_levels() {
    let text = mutate("[[activity.level]]\nname = \"go\"\n\n[[activity.level.module]]\nname = \"fast\"\noutcomes = [ { q = 3, p = 0.5, use = [100, 10] }, { q = 2, p = 0.5, use = [100, 10] } ]\n", "");
    expect(&text, &["activity \"drive\"", "missing `level`"]);
}
#[test]
fn level_without_modules_is_allowed() {
    // Decision: legal (only the implicit skip; output quality 0), `rover check` warns.
    let text = mutate("[[activity.level.module]]\nname = \"fast\"\noutcomes = [ { q = 3, p = 0.5, use = [100, 10] }, { q = 2, p = 0.5, use = [100, 10] } ]\n", "");
    let m = parse_str(&text, "t.toml").unwrap();
    assert!(m.activities[1].levels[0].modules.is_empty());
    let w = rover_model::mission::validate::warnings(&m);
    assert!(
        w.iter()
            .any(|w| w.contains("level \"go\"") && w.contains("no modules")),
        "{w:?}"
    );
}
#[test]
fn too_many_modules() {
    let mut text = BASE.to_string();
    for i in 0..255 {
        text = text.replacen(
            "[[plan]]",
            &format!("[[activity.level.module]]\nname = \"m{i}\"\noutcomes = [ {{ q = 0, p = 1, use = [0, 0] }} ]\n\n[[plan]]"),
            1,
        );
    }
    // "drive"/"go" now has 256 declared modules.
    expect(
        &text,
        &[
            "activity \"drive\" / level \"go\"",
            "256 modules",
            "at most 255",
        ],
    );
}
#[test]
fn exactly_255_modules_accepted() {
    let mut text = BASE.to_string();
    for i in 0..254 {
        text = text.replacen(
            "[[plan]]",
            &format!("[[activity.level.module]]\nname = \"m{i}\"\noutcomes = [ {{ q = 0, p = 1, use = [0, 0] }} ]\n\n[[plan]]"),
            1,
        );
    }
    let m = parse_str(&text, "t.toml").unwrap();
    assert_eq!(m.activities[1].levels[0].modules.len(), 255);
}
#[test]
fn duplicate_resource() {
    expect(
        &mutate("name = \"energy\"", "name = \"time\""),
        &[
            "resource \"time\"",
            "duplicate resource name",
            "resource 2 repeats resource 1",
        ],
    );
}
#[test]
fn duplicate_activity() {
    expect(
        &mutate("name = \"drive\"", "name = \"picture\""),
        &[
            "activity \"picture\"",
            "duplicate activity name",
            "activity 2 repeats activity 1",
        ],
    );
}
#[test]
fn duplicate_level() {
    expect(
        &mutate("name = \"shoot\"", "name = \"locate\""),
        &[
            "activity \"picture\" / level \"locate\"",
            "duplicate level name",
        ],
    );
}
#[test]
fn duplicate_module() {
    expect(
        &mutate("name = \"low-res\"", "name = \"high-res\""),
        &[HR, "duplicate module name", "module 2 repeats module 1"],
    );
}
#[test]
fn same_level_name_in_different_activities_is_fine() {
    parse_str(&mutate("name = \"go\"", "name = \"locate\""), "t.toml").unwrap();
}
#[test]
fn module_named_skip_is_allowed_with_a_warning() {
    let m = parse_str(&mutate("name = \"low-res\"", "name = \"skip\""), "t.toml").unwrap();
    assert_eq!(m.activities[0].levels[1].module_name(2), "skip");
    let w = rover_model::mission::validate::warnings(&m);
    assert!(w.iter().any(|w| w.contains("called \"skip\"")), "{w:?}");
}
#[test]
fn empty_name_rejected() {
    expect(
        &mutate("name = \"drive\"", "name = \"\""),
        &["`name` must not be empty"],
    );
}
#[test]
fn default_level_and_module_names() {
    let m = parse_str(
        &mutate("name = \"go\"\n", "").replacen("name = \"fast\"\n", "", 1),
        "t.toml",
    )
    .unwrap();
    assert_eq!(m.activities[1].levels[0].name, "level 1");
    assert_eq!(m.activities[1].levels[0].modules[0].name, "module 1");
}
#[test]
fn mission_name_defaults_to_file_stem() {
    let m = parse_str(&mutate("name = \"base\"\n", ""), "missions/foo.toml").unwrap();
    assert_eq!(m.name, "foo");
}

// ---- unknown keys ----
#[test]
fn unknown_root_key() {
    expect(
        &mutate("quality_levels = 4", "quality_levels = 4\nqualtiy = 3"),
        &["t.toml:4", "unknown key `qualtiy`"],
    );
}
#[test]
fn unknown_resource_key() {
    expect(
        &mutate("step = 10", "step = 10\nsteps = 5"),
        &["resource \"time\"", "unknown key `steps`"],
    );
}
#[test]
fn unknown_activity_key() {
    expect(
        &mutate(
            "reward = [0, 1, 2, 3]",
            "reward = [0, 1, 2, 3]\nrewards = 1",
        ),
        &["activity \"drive\"", "unknown key `rewards`"],
    );
}
#[test]
fn unknown_level_key() {
    expect(
        &mutate("name = \"shoot\"", "name = \"shoot\"\noptional = true"),
        &[
            "activity \"picture\" / level \"shoot\"",
            "unknown key `optional`",
        ],
    );
}
#[test]
fn unknown_module_key() {
    expect(
        &mutate("name = \"low-res\"", "name = \"low-res\"\ncost = 3"),
        &["module \"low-res\"", "unknown key `cost`"],
    );
}
#[test]
fn unknown_outcome_row_key() {
    expect(
        &mutate(
            "{ q = 1, p = 0.2, use = [90, 3] }",
            "{ q = 1, prob = 0.2, use = [90, 3] }",
        ),
        &[ROW2, "unknown key `prob`"],
    );
}
#[test]
fn unknown_plan_key() {
    expect(
        &mutate("weight = 2.0", "weight = 2.0\nwieght = 3.0"),
        &["plan entry 2", "unknown key `wieght`"],
    );
}

// ---- plan ----
#[test]
fn unknown_plan_activity() {
    expect(
        &mutate("activity = \"drive\"", "activity = \"drvie\""),
        &[
            "plan entry 2",
            "unknown activity \"drvie\"",
            "\"picture\", \"drive\"",
        ],
    );
}
#[test]
fn empty_plan() {
    let text = &BASE[..BASE.find("[[plan]]").unwrap()];
    expect(text, &["missing `plan`"]);
    expect(&format!("plan = []\n{text}"), &["the plan is empty"]);
}
#[test]
fn weight_negative_rejected() {
    expect(
        &mutate("weight = 2.0", "weight = -1.0"),
        &["plan entry 2", "negative"],
    );
}
#[test]
fn weight_nan_rejected() {
    expect(
        &mutate("weight = 2.0", "weight = nan"),
        &["plan entry 2", "`weight` must be finite"],
    );
}
#[test]
fn weight_zero_and_integer_accepted() {
    let m = parse_str(&mutate("weight = 2.0", "weight = 0"), "t.toml").unwrap();
    assert_eq!(m.plan[1].weight, 0.0);
}

// ---- TOML types and syntax ----
#[test]
fn resource_as_value_rejected() {
    let text = format!(
        "resource = 3\n{}",
        BASE.replace("[[resource]]", "[[resourcex]]")
    );
    expect(&text, &["`resource` must be an array of tables"]);
}
#[test]
fn activity_as_plain_table_rejected() {
    let text = mutate(
        "[[activity]]\nname = \"picture\"",
        "[activity]\nname = \"picture\"",
    );
    // TOML itself refuses to mix [activity] with [[activity]]: a syntax-level problem.
    let ps = problems(&text);
    assert!(!ps.is_empty());
}
#[test]
fn name_wrong_type() {
    expect(
        &mutate("name = \"drive\"", "name = 5"),
        &["activity 2", "`name` must be a string", "integer 5"],
    );
}
#[test]
fn syntax_error_has_line() {
    let line = BASE.lines().position(|l| l == "initial = 40").unwrap() + 1;
    expect(
        &mutate("initial = 40", "initial = = 40"),
        &[&format!("t.toml:{line}: TOML syntax error")],
    );
}
#[test]
fn inline_outcome_tables_and_header_tables_are_equivalent() {
    let text = mutate(
        "outcomes = [ { q = 1, p = 1.0, use = [10, 1] } ]",
        "[[activity.level.module.outcomes]]\nq = 1\np = 1.0\nuse = [10, 1]",
    );
    let a = parse_str(&text, "t.toml").unwrap();
    let b = parse_str(BASE, "t.toml").unwrap();
    assert_eq!(a, b);
}

// ---- reporting ----
#[test]
fn every_problem_is_reported() {
    let text = mutate("quality_levels = 4", "quality_levels = 4\nbogus = 1")
        .replacen("step = 10", "step = 0", 1)
        .replacen(
            "{ q = 1, p = 0.2, use = [90, 3] }",
            "{ q = 1, p = 2, use = [90, 3] }",
            1,
        )
        .replacen("activity = \"drive\"", "activity = \"nope\"", 1);
    let ps = problems(&text);
    for needle in [
        "bogus",
        "`step` must be at least 1",
        "outside [0, 1]",
        "unknown activity \"nope\"",
    ] {
        assert!(
            ps.iter().any(|p| p.contains(needle)),
            "{needle} missing from {ps:#?}"
        );
    }
}
#[test]
fn sums_are_still_checked_next_to_other_row_problems() {
    let text = mutate("q = 3, p = 0.9", "q = 3, p = 0.8").replacen(
        "{ from = [0, 1], q = 1, p = 1.0, use = [30, 4] }",
        "{ from = [0, 1], q = 1, p = 1.0, use = [30, 4], note = 1 }",
        1,
    );
    expect(&text, &[HR, "outcome row 3", "unknown key `note`"]);
    expect(&text, &[HR, "input quality 2..=3", "sum to 0.9"]);
}
#[test]
fn problems_carry_line_numbers() {
    let text = mutate(
        "{ q = 1, p = 0.2, use = [90, 3] }",
        "{ q = 1, p = 0.2, use = [90, 3], x = 1 }",
    );
    let err = parse_str(&text, "t.toml").unwrap_err();
    let p = &err.problems()[0];
    let line = text.lines().position(|l| l.contains("x = 1")).unwrap() + 1;
    assert_eq!(p.line, Some(line));
    assert_eq!(p.entry, ROW2);
    assert!(p
        .to_string()
        .starts_with(&format!("t.toml:{line}: {ROW2}: unknown key `x`")));
}
#[test]
fn display_lists_every_problem() {
    let text = mutate("step = 10", "step = 0").replacen("initial = 40", "initial = -1", 1);
    let err = parse_str(&text, "t.toml").unwrap_err();
    let shown = err.to_string();
    assert_eq!(err.problems().len(), 2, "{shown}");
    for p in err.problems() {
        assert!(shown.contains(&p.to_string()));
    }
}
#[test]
fn unreadable_file_is_io_error() {
    let e = rover_model::mission::load(std::path::Path::new("/nonexistent/m.toml")).unwrap_err();
    assert!(matches!(e, MissionError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/m.toml"));
}

// ---- uplinked plan files ----
#[test]
fn plan_file_parses() {
    let m = parse_str(BASE, "t.toml").unwrap();
    let p = plan_from_str(
        "[[plan]]\nactivity = \"drive\"\n\n[[plan]]\nactivity = \"picture\"\nweight = 3\n",
        "p.toml",
        &m,
    )
    .unwrap();
    assert_eq!(p.len(), 2);
    assert_eq!((p[0].activity, p[0].weight), (1, 1.0));
    assert_eq!((p[1].activity, p[1].weight), (0, 3.0));
}
#[test]
fn plan_file_rejects_other_keys_and_unknown_activities() {
    let m = parse_str(BASE, "t.toml").unwrap();
    let e = plan_from_str(
        "quality_levels = 3\n[[plan]]\nactivity = \"fly\"\n",
        "p.toml",
        &m,
    )
    .unwrap_err();
    let shown: Vec<String> = e.problems().iter().map(|p| p.to_string()).collect();
    assert!(
        shown
            .iter()
            .any(|s| s.contains("p.toml:1") && s.contains("only [[plan]]")),
        "{shown:?}"
    );
    assert!(
        shown
            .iter()
            .any(|s| s.contains("plan entry 1") && s.contains("unknown activity \"fly\"")),
        "{shown:?}"
    );
    assert!(plan_from_str("", "p.toml", &m).is_err());
    assert!(plan_from_str("plan = []", "p.toml", &m).is_err());
}
