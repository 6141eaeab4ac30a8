//! The extension keys (rover_model::mission::extensions): the loader reads them into
//! the mission's extensions, a file without them is a base mission (no extensions),
//! an uplinked plan refuses them one problem per key, and every validation rule of the
//! extension keys names its entry.

use std::path::Path;

use rover_model::mission::Extensions;
use rover_model::mission::{load, parse_str, plan_from_str};

const BASE: &str = r#"
quality_levels = 2
[[resource]]
name = "time"
initial = 10
[[resource]]
name = "energy"
initial = 5
CAPACITY
[[activity]]
name = "a"
reward = [0.0, 1.0]
[[activity.level]]
name = "l1"
LEVEL
[[activity.level.module]]
name = "m"
outcomes = [ { q = 1, p = 1.0, use = [2, 1] ROW } ]
[[plan]]
activity = "a"
"#;

fn text(capacity: &str, level: &str, row: &str) -> String {
    BASE.replace("CAPACITY", capacity)
        .replace("LEVEL", level)
        .replace("ROW", row)
}

fn messages(e: &rover_model::mission::MissionError) -> Vec<String> {
    e.problems().iter().map(|p| p.to_string()).collect()
}

#[test]
fn uplinked_plan_refuses_each_extension_key_once() {
    let m = parse_str(&text("", "", ""), "x.toml").expect("base file");
    let plan =
        "[[plan]]\nactivity = \"a\"\nid = \"one\"\n[[plan]]\nactivity = \"a\"\nafter = [\"one\"]\n";
    let e = plan_from_str(plan, "plan.toml", &m).expect_err("extension keys must be refused");
    let msgs = messages(&e);
    assert_eq!(msgs.len(), 2, "{msgs:#?}");
    for (key, entry) in [("id", "plan entry 1"), ("after", "plan entry 2")] {
        let hits: Vec<_> = msgs
            .iter()
            .filter(|l| l.contains(&format!("`{key}` is an extension key")) && l.contains(entry))
            .collect();
        assert_eq!(hits.len(), 1, "{key}: {msgs:#?}");
        assert!(hits[0].starts_with("plan.toml:"), "{}", hits[0]);
    }
}

#[test]
fn loader_reads_the_keys() {
    let t = text(
        "capacity = 9",
        "abort = true\nretries = 2",
        ", renew = [0, 3]",
    );
    let m = parse_str(&t, "x.toml").expect("valid extended file");
    let ext = m.extensions.clone().expect("the file uses extensions");
    assert!(m.is_extended() && ext.fits(&m));
    assert_eq!(ext.capacity, vec![10, 9]);
    assert_eq!(ext.renewable, vec![false, true]);
    let l = ext.level(0, 0);
    assert!(l.abort);
    assert_eq!(l.retries, 2);
    assert_eq!(ext.renew(0, 0, 1, 0), Some(&[0u64, 3][..]));
    assert_eq!(ext.renew(0, 0, 0, 0), None, "skip renews nothing");
    assert_eq!(ext.keys_used(), vec!["renewable", "abort", "retries"]);
    // The base part is what the loader gives for the file without the keys.
    let base = parse_str(&text("", "", ""), "x.toml").expect("base file");
    assert!(!base.is_extended());
    assert_eq!(m.base(), base);
}

#[test]
fn only_extension_files_have_extensions() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../missions");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("missions dir") {
        let path = entry.expect("entry").path();
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("")
            .to_string();
        if !name.ends_with(".toml") {
            continue;
        }
        let m = load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let ext = m.extensions();
        assert!(ext.fits(&m), "{name}");
        if name.starts_with("ext-") {
            assert!(m.is_extended(), "{name} should use an extension");
            assert!(!ext.is_none(), "{name}");
        } else {
            assert!(!m.is_extended(), "{name}");
            assert_eq!(*ext, Extensions::none(&m), "{name}");
            n += 1;
        }
    }
    assert!(n >= 3);
}

fn one_problem(t: &str, needle: &str) {
    let e = parse_str(t, "x.toml").expect_err("invalid");
    let m = messages(&e);
    assert_eq!(m.len(), 1, "{m:#?}");
    assert!(m[0].contains(needle), "{m:#?} should mention {needle:?}");
    assert!(m[0].starts_with("x.toml:"), "{}", m[0]);
}

#[test]
fn extension_values_are_validated() {
    one_problem(&text("capacity = 4", "", ""), "below `initial` = 5");
    one_problem(&text("capacity = -1", "", ""), "non-negative integer");
    one_problem(&text("", "", ", renew = [0, 3]"), "no `capacity`");
    one_problem(
        &text("capacity = 9", "", ", renew = [0]"),
        "`renew` has 1 values",
    );
    one_problem(
        &text("capacity = 9", "", ", renew = [0, 1.5]"),
        "`renew` element 2",
    );
    one_problem(&text("", "abort = 1", ""), "`abort` must be true or false");
    one_problem(&text("", "retries = 17", ""), "out of range 0..=16");
    one_problem(&text("", "retries = -2", ""), "non-negative integer");
    one_problem(&text("", "retry = 2", ""), "unknown key `retry`");
    one_problem(
        &text("capacity = 9223372036854775807", "", ""),
        "too large to index",
    );
}

#[test]
fn base_problems_come_first_and_still_name_entries() {
    let t = text("capacity = 9", "", ", renew = [0, 3]").replace("p = 1.0", "p = 0.5");
    let e = parse_str(&t, "x.toml").expect_err("probabilities do not sum to 1");
    assert!(e.to_string().contains("sum to 0.5"), "{e}");
}

/// A three-level activity and a three-entry plan for the task-graph, partial-order and
/// unbounded-retry keys (`L1`..`L3` are extra keys of the levels, `P1`..`P3` of the
/// plan entries).
const GRAPH: &str = r#"
quality_levels = 3
[[resource]]
name = "time"
initial = 10
[[activity]]
name = "a"
reward = [0.0, 1.0, 2.0]
[[activity.level]]
name = "x"
L1
[[activity.level.module]]
name = "m"
outcomes = [ { q = 1, p = 1.0, use = [1] } ]
[[activity.level]]
name = "y"
L2
[[activity.level.module]]
name = "m"
outcomes = [ { q = 2, p = 1.0, use = [2] } ]
[[activity.level]]
name = "z"
L3
[[activity.level.module]]
name = "m"
outcomes = [ { q = 2, p = 1.0, use = [1] } ]
[[plan]]
activity = "a"
P1
[[plan]]
activity = "a"
P2
[[plan]]
activity = "a"
P3
"#;

fn graph_text(levels: [&str; 3], plan: [&str; 3]) -> String {
    let mut t = GRAPH.to_string();
    for (k, v) in levels.iter().enumerate() {
        t = t.replace(&format!("L{}", k + 1), v);
    }
    for (k, v) in plan.iter().enumerate() {
        t = t.replace(&format!("P{}", k + 1), v);
    }
    t
}

#[test]
fn task_graph_partial_order_and_unbounded_keys_are_read() {
    let t = graph_text(
        ["retries = \"unbounded\"", "", "after_any = [\"x\", \"y\"]"],
        ["id = \"first\"", "id = \"second\"", "after = [\"first\"]"],
    );
    // A level with `retries` is not allowed in a task graph: move it to a plain file.
    let e = parse_str(&t, "x.toml").expect_err("retries inside a task graph");
    assert!(
        e.to_string().contains("not supported in a task graph"),
        "{e}"
    );
    let t = graph_text(
        ["", "", "after_any = [\"x\", \"y\"]"],
        ["id = \"first\"", "id = \"second\"", "after = [\"first\"]"],
    );
    let (m, ext) = parse_str(&t, "x.toml")
        .map(rover_model::Mission::into_parts)
        .expect("valid");
    assert!(ext.fits(&m));
    let g = ext.graphs[0].as_ref().expect("graph");
    assert_eq!(g.preds, vec![vec![], vec![], vec![0, 1]]);
    assert_eq!(g.join[2], rover_model::mission::Join::Any);
    let o = ext.order.as_ref().expect("partial order");
    assert_eq!(o.after, vec![vec![], vec![], vec![0]]);
    assert_eq!(o.ids[1].as_deref(), Some("second"));
    assert_eq!(ext.keys_used(), vec!["task-graph", "partial-order"]);
    let whole = parse_str(&t, "x.toml").expect("valid");
    assert_eq!(whole.extensions.as_ref(), Some(&ext));
    assert_eq!(whole.base(), m);
    // Unbounded retries in a sequence activity.
    let t = graph_text(["retries = \"unbounded\"", "", ""], ["", "", ""]);
    let (m, ext) = parse_str(&t, "x.toml")
        .map(rover_model::Mission::into_parts)
        .expect("valid");
    assert!(ext.fits(&m) && ext.activities[0][0].unbounded && ext.activities[0][0].may_retry(99));
    assert_eq!(ext.keys_used(), vec!["unbounded-retries"]);
    // An `id` alone only labels: the plan stays totally ordered.
    let t = graph_text(["", "", ""], ["id = \"a\"", "", ""]);
    let m = parse_str(&t, "x.toml").expect("valid");
    assert!(!m.is_extended(), "an `id` alone is a base mission");
}

#[test]
fn task_graph_and_plan_order_rules_name_their_entries() {
    let p = ["", "", ""];
    one_problem(
        &graph_text(["", "after = [\"z\"]", "after = [\"x\", \"y\"]"], p),
        "not earlier in the file",
    );
    one_problem(
        &graph_text(["", "after = [\"w\"]", "after = [\"x\", \"y\"]"], p),
        "unknown level \"w\"",
    );
    one_problem(
        &graph_text(["", "after = [\"x\", \"x\"]", "after = [\"y\"]"], p),
        "twice",
    );
    one_problem(
        &graph_text(["", "after = [1]", "after = [\"x\", \"y\"]"], p),
        "must be a name",
    );
    one_problem(
        &graph_text(["", "after = [\"x\"]", "after = [\"x\"]"], p),
        "only sink",
    );
    one_problem(
        &graph_text(
            [
                "",
                "after = [\"x\"]",
                "after = [\"y\"]\nafter_any = [\"x\"]",
            ],
            p,
        ),
        "not both",
    );
    one_problem(
        &graph_text(["", "", ""], ["", "", "after = [\"nope\"]"]),
        "unknown plan id \"nope\"",
    );
    one_problem(
        &graph_text(
            ["", "", ""],
            ["id = \"a\"", "id = \"a\"", "after = [\"a\"]"],
        ),
        "duplicate plan `id`",
    );
    one_problem(
        &graph_text(["", "", ""], ["after = [\"b\"]", "id = \"b\"", ""]),
        "not earlier in the file",
    );
    one_problem(
        &graph_text(["retries = \"forever\"", "", ""], p),
        "or \"unbounded\"",
    );
}
