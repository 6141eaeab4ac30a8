//! The generated benchmark mission files (`rover bench compile` writes them, and
//! bench/mdptoolbox_compare.py feeds them to `rover solve`) load as exactly the
//! mission they were written from: the Figure-2 instances in the factored form (their
//! modules' product is the mission's outcome rows), the scaling ones as outcome rows.

use rover_bench::{figure2, scaling, toml_out};
use rover_model::mission::parse_str;
use rover_model::Mission;

fn loads_as(text: &str, m: &Mission, origin: &str) {
    let loaded = parse_str(text, origin).unwrap_or_else(|e| panic!("{origin}: {e}"));
    assert_eq!(
        &loaded, m,
        "{origin}: the file does not load as the mission written"
    );
    assert_eq!(loaded.model_hash(), m.model_hash(), "{origin}");
}

#[test]
fn figure2_files_load_exactly_in_both_forms() {
    for u in [1, 2, 5, 10, 20, 40, 80] {
        let (m, forms) = figure2::instance(u);
        let factored = toml_out::mission_toml_with(&m, |_, l, j| Some(&forms[l][j]));
        assert!(factored.contains("consumption = ["));
        loads_as(&factored, &m, &format!("figure2-unit{u}.toml"));
        let outcomes = toml_out::mission_toml(&m);
        assert!(outcomes.len() > factored.len());
        loads_as(&outcomes, &m, &format!("figure2-unit{u}-outcomes.toml"));
    }
    assert_eq!(
        figure2::coarse_mission(&figure2::fine_mission(), 1),
        figure2::fine_mission()
    );
}

#[test]
fn scaling_files_load_exactly() {
    for (name, m) in scaling::instances() {
        loads_as(&toml_out::mission_toml(&m), &m, &name);
    }
}
