//! The generated benchmark mission files (`rover bench compile` writes them, and
//! bench/mdptoolbox_compare.py feeds them to `rover solve`) must take the mission
//! loader's fast path and load as exactly the mission they were written from, as the
//! full `toml_edit` loader reads them (issue 3: parsing these files was most of the
//! `rover solve` time on the horizon-3 Figure-2 instances).

use rover_bench::{figure2, scaling, toml_out::mission_toml};
use rover_model::mission::{parse_str_fast, parse_str_full};
use rover_model::Mission;

fn round_trips(m: &Mission, origin: &str) {
    let text = mission_toml(m);
    let full = parse_str_full(&text, origin).unwrap_or_else(|e| panic!("{origin}: {e}"));
    let fast = parse_str_fast(&text, origin)
        .unwrap_or_else(|| panic!("{origin}: the fast path gave up on a generated file"));
    assert_eq!(fast, full, "{origin}");
    assert_eq!(
        &fast, m,
        "{origin}: the file does not load as the mission written"
    );
    assert_eq!(fast.model_hash(), m.model_hash(), "{origin}");
}

#[test]
fn figure2_files_load_fast_and_exactly() {
    let fine = figure2::fine_mission();
    round_trips(&fine, "figure2-unit1.toml");
    for u in [2, 5, 10, 20, 40, 80] {
        round_trips(
            &figure2::coarse_mission(&fine, u),
            &format!("figure2-unit{u}.toml"),
        );
    }
}

#[test]
fn scaling_files_load_fast_and_exactly() {
    for (name, m) in scaling::instances() {
        round_trips(&m, &name);
    }
}
