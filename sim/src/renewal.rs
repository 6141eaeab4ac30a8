//! Extensions in the sim: the renewal of the outcome row a command drew.
//!
//! The wire mission's levels are copies of the real ones (one per attempt, see
//! `rover_model::wire`), so [`crate::truth::sample`] draws from the right
//! descriptor unchanged, and the hardware's own rule (a module that would spend more
//! than it was given is cut short: quality 0, what was left used) is the extension's
//! abort. What the sample does not say is which row was drawn, and so what it renews:
//! [`drawn_row`] repeats the draw (the same pure function of seed and command).
//!
//! A task-graph activity's wire rows are its frontier states and a command's module
//! is a wire choice (level and module, `rover_model::mission::task_graph::Choices`) whose
//! descriptor is a copy of the real module's, so the draw is unchanged too; the
//! renewal is looked up at the real (level, module) the choice names.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rover_model::wire::RoleMission;
use rover_transport::msg::{Command, Outcome, OutcomeStatus};

use crate::truth::splitmix;

/// Index (in the module's `outcomes`, file order) of the row `sample` draws for `cmd`
/// (already validated against the wire mission); `None` for skip.
pub fn drawn_row(rm: &RoleMission, seed: u64, cmd: &Command) -> Option<usize> {
    if cmd.module == 0 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(splitmix(seed ^ splitmix(cmd.command_id)));
    let level = rm
        .wire
        .activities
        .get(cmd.activity as usize)?
        .levels
        .get(cmd.level as usize)?;
    let module = level.modules.get(cmd.module as usize - 1)?;
    let u: f64 = rng.gen();
    let q = cmd.quality_in as usize;
    let rows: Vec<usize> = (0..module.outcomes.len())
        .filter(|&k| module.outcomes[k].from.contains(q))
        .collect();
    let mut acc = 0.0;
    for &k in &rows {
        acc += module.outcomes[k].p;
        if u < acc {
            return Some(k);
        }
    }
    rows.last().copied()
}

/// What `cmd` renews (base units, per resource): the drawn row's `renew` when the
/// module completed (`Ok`); nothing for a base mission, skip, a failure or an abort.
pub fn renewal(rm: &RoleMission, seed: u64, cmd: &Command, status: OutcomeStatus) -> Vec<u64> {
    let n = rm.mission.resources.len();
    if !rm.extended() || status != OutcomeStatus::Ok {
        return vec![0; n];
    }
    let a = cmd.activity as usize;
    let real = match rm.graph(a) {
        Some(g) => g.choices.decode(cmd.module as usize),
        None => rm
            .level_of_row(a, cmd.level as usize)
            .map(|(level, _attempt)| (level, cmd.module as usize)),
    };
    let Some((level, module)) = real else {
        return vec![0; n];
    };
    drawn_row(rm, seed, cmd)
        .and_then(|k| rm.ext.renew(a, level, module, k))
        .map(|v| v.to_vec())
        .unwrap_or_else(|| vec![0; n])
}

/// `out` (fresh or recorded: the sim journal does not keep renewals) with its renewal.
pub fn with_renewal(rm: &RoleMission, seed: u64, cmd: &Command, out: Outcome) -> Outcome {
    if !rm.extended() {
        return out;
    }
    let status = out.status().unwrap_or(OutcomeStatus::Rejected);
    out.with_renewed(&renewal(rm, seed, cmd, status))
}

/// The hardware's resources after an outcome: what the command was given, less the
/// use, plus the renewal up to the capacity.
pub fn left_after(rm: &RoleMission, cmd: &Command, out: &Outcome) -> Vec<u64> {
    (0..rm.mission.resources.len())
        .map(|i| {
            let cap = rm.ext.capacity.get(i).copied().unwrap_or(u64::MAX);
            cmd.resources_before[i]
                .saturating_sub(out.used[i])
                .saturating_add(out.renewed[i])
                .min(cap.max(cmd.resources_before[i]))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;
    use crate::truth::sample;
    use rover_transport::msg::{to_wire, PROTOCOL_VERSION};

    const RENEW: &str = include_str!("../../missions/ext-renewable.toml");

    fn cmd(rm: &RoleMission, id: u64, activity: u32, module: u32) -> Command {
        Command {
            version: PROTOCOL_VERSION,
            n_resources: rm.wire.resources.len() as u32,
            mission_hash: rm.hash,
            command_id: id,
            episode: 0,
            plan_position: 0,
            activity,
            level: 0,
            module,
            quality_in: 0,
            reserved: 0,
            resources_before: to_wire(&rm.mission.initial()),
        }
    }

    /// A graph choice draws from the real module's descriptor and renews what the
    /// real row renews.
    #[test]
    fn graph_choice_renews_the_real_row() {
        let text = include_str!("../../missions/ext-graph.toml")
            .replacen("initial = 30", "initial = 30\ncapacity = 40", 1)
            .replacen(
                "{ q = 2, p = 0.5, use = [40, 1] },",
                "{ q = 2, p = 0.5, use = [40, 1], renew = [0, 5] },",
                1,
            );
        let rm = rover_model::wire::parse(&text, "graph").unwrap();
        let g = rm.graph(0).unwrap();
        let scoop = g.choices.encode(0, 1).unwrap() as u32;
        let (mut renewed, mut total) = (0, 0);
        for id in 1..400 {
            let c = cmd(&rm, id, 0, scoop);
            let s = sample(&rm.wire, &Scenario::default(), 9, &c);
            let r = renewal(&rm, 9, &c, s.status);
            total += 1;
            if s.quality_out == 2 {
                assert_eq!(r, vec![0, 5]);
                renewed += 1;
            } else {
                assert_eq!(r, vec![0, 0]);
            }
        }
        assert!(
            renewed > 100 && renewed < total - 100,
            "{renewed} of {total}"
        );
    }

    /// The repeated draw is the sample's draw: same quality and use, every time.
    #[test]
    fn drawn_row_matches_sample() {
        let rm = rover_model::wire::parse(RENEW, "renew").unwrap();
        let sc = Scenario::default();
        let mut renewed = [0u64; 2];
        for id in 1..2000 {
            for (a, m) in [(0u32, 1u32), (0, 2), (1, 1)] {
                let c = cmd(&rm, id, a, m);
                let s = sample(&rm.wire, &sc, 5, &c);
                let k = drawn_row(&rm, 5, &c).unwrap();
                let row =
                    &rm.wire.activities[a as usize].levels[0].modules[m as usize - 1].outcomes[k];
                assert_eq!(s.quality_out as usize, row.q);
                assert_eq!(&s.used[..2], row.use_.as_slice());
                let r = renewal(&rm, 5, &c, s.status);
                if a == 1 {
                    renewed[usize::from(r[1] == 24)] += 1;
                } else {
                    assert_eq!(r, vec![0, 0]);
                }
            }
        }
        // Both solar-charge rows occur (p = 0.6 / 0.4).
        assert!(renewed[0] > 600 && renewed[1] > 1000, "{renewed:?}");
    }
}
