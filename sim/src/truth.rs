//! The truth model: sample what a module does, from the mission's descriptors as
//! perturbed by the scenario. Sampling is a pure function of (seed, command id,
//! command), so a re-executed command (after a sim restart) gives the same outcome.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rover_model::{Mission, MAX_RESOURCES};
use rover_transport::msg::{Command, OutcomeStatus};

use crate::scenario::Scenario;

/// What a module did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sampled {
    pub status: OutcomeStatus,
    pub quality_out: u32,
    pub used: [u64; MAX_RESOURCES],
}

pub(crate) fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The clock resource: the one named "time" (else none).
pub fn clock_resource(mission: &Mission) -> Option<usize> {
    mission.resources.iter().position(|r| r.name == "time")
}

/// Execute `cmd` (already validated against `mission`).
pub fn sample(mission: &Mission, scenario: &Scenario, seed: u64, cmd: &Command) -> Sampled {
    let mut rng = ChaCha8Rng::seed_from_u64(splitmix(seed ^ splitmix(cmd.command_id)));
    let mut out = Sampled {
        status: OutcomeStatus::Ok,
        quality_out: 0,
        used: [0; MAX_RESOURCES],
    };
    if cmd.module == 0 {
        return out; // skip: uses nothing, quality 0
    }
    let activity = cmd.activity as usize;
    let level = &mission.activities[activity].levels[cmd.level as usize];
    let module = &level.modules[cmd.module as usize - 1];
    let n = mission.resources.len();
    let elapsed = clock_resource(mission)
        .map(|c| {
            mission.resources[c]
                .initial
                .saturating_sub(cmd.resources_before[c])
        })
        .unwrap_or(0);

    let u: f64 = rng.gen();
    let rows: Vec<_> = module.outcomes_from(cmd.quality_in as usize).collect();
    let mut acc = 0.0;
    let mut chosen = rows.last().copied();
    for row in &rows {
        acc += row.p;
        if u < acc {
            chosen = Some(row);
            break;
        }
    }
    let Some(row) = chosen else {
        return out; // a validated mission always has rows; stay safe anyway
    };
    out.quality_out = row.q as u32;
    for (i, &x) in row.use_.iter().enumerate().take(n) {
        out.used[i] = x;
    }
    for p in &scenario.perturb {
        if p.when
            .applies(activity, &module.name, cmd.plan_position, elapsed)
        {
            out.used[p.resource] = (out.used[p.resource] as f64 * p.factor).ceil() as u64;
        }
    }
    let fail_draw: f64 = rng.gen();
    if scenario.failure.iter().any(|f| {
        f.when
            .applies(activity, &module.name, cmd.plan_position, elapsed)
            && fail_draw < f.probability
    }) {
        out.status = OutcomeStatus::Failed;
        out.quality_out = 0;
    }
    // The hardware cannot spend what it does not have: the module is cut short.
    if (0..n).any(|i| out.used[i] > cmd.resources_before[i]) {
        out.status = OutcomeStatus::Aborted;
        out.quality_out = 0;
        for i in 0..n {
            out.used[i] = out.used[i].min(cmd.resources_before[i]);
        }
    }
    out
}
