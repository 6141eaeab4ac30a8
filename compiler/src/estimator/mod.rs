//! Opportunity-cost estimators (paper section 5, "use a fast approximation scheme to
//! estimate the opportunity cost"; DESIGN section 4).
//!
//! Every estimator answers the same question in microseconds: for the rest of the plan
//! (`remaining`, the entries AFTER the activity about to start, summarised once) and a
//! resource vector `r`, what is the value-to-go `V*(remaining, r)`? The OC around the
//! resources now follows by differences, `OC(r_now, d) = V(r_now) - V(r_now - d)`,
//! which is what region selection compares at a few probe offsets `d`.
//!
//! None of them is built from the exact solution of the plan it is used on:
//! - [`learned`] (the paper's): a function approximation fitted offline to exact
//!   value-to-go samples of random plans drawn from the mission's activity types;
//! - [`lagrange`]: a Lagrangian split of the resources between the remaining
//!   activities using each activity type's value-when-alone curve (shadow prices).

pub mod lagrange;
pub mod learned;
pub mod types;

use rover_model::PlanEntry;
use serde::{Deserialize, Serialize};

pub use lagrange::LagrangeOc;
pub use learned::LearnedOc;
pub use types::TypeModel;

/// The remaining plan reduced to what estimators use: entries grouped by (activity
/// type, weight), so a 100-entry plan of 3 types costs 3 terms, not 100.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlanSummary {
    /// `(activity type, weight, count)`.
    pub groups: Vec<(usize, f64, usize)>,
    /// Number of entries.
    pub len: usize,
}

impl PlanSummary {
    pub fn new(remaining: &[PlanEntry]) -> PlanSummary {
        let mut groups: Vec<(usize, f64, usize)> = Vec::new();
        for e in remaining {
            match groups
                .iter_mut()
                .find(|g| g.0 == e.activity && g.1 == e.weight)
            {
                Some(g) => g.2 += 1,
                None => groups.push((e.activity, e.weight, 1)),
            }
        }
        PlanSummary {
            groups,
            len: remaining.len(),
        }
    }
}

/// Which estimator (the `ESTIMATOR` of `regions:N:ESTIMATOR`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EstimatorKind {
    Lagrange,
    Learned,
}

impl EstimatorKind {
    pub const ALL: [EstimatorKind; 2] = [EstimatorKind::Lagrange, EstimatorKind::Learned];

    pub fn name(self) -> &'static str {
        match self {
            EstimatorKind::Lagrange => "lagrange",
            EstimatorKind::Learned => "learned",
        }
    }

    pub fn parse(s: &str) -> Option<EstimatorKind> {
        EstimatorKind::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// A built estimator of either kind.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub enum Estimator {
    Lagrange(LagrangeOc),
    Learned(LearnedOc),
}

impl Estimator {
    pub fn kind(&self) -> EstimatorKind {
        match self {
            Estimator::Lagrange(_) => EstimatorKind::Lagrange,
            Estimator::Learned(_) => EstimatorKind::Learned,
        }
    }

    /// Shape check after deserialisation.
    pub fn check(&self, types: usize, k: usize) -> Result<(), String> {
        match self {
            Estimator::Lagrange(e) => e.check(types, k),
            Estimator::Learned(e) => e.check(types, k),
        }
    }

    /// Estimated `V*(remaining, r)` at grid point `r`.
    pub fn value_to_go(&self, remaining: &PlanSummary, r: &[usize]) -> f64 {
        match self {
            Estimator::Lagrange(e) => e.value_to_go(remaining, r),
            Estimator::Learned(e) => e.value_to_go(remaining, r),
        }
    }

    /// Estimated value-to-go at `r_now - probes[p]` (clamped at 0) into `out[p]`;
    /// returns the estimate at `r_now` itself.
    pub fn probe_values(
        &self,
        remaining: &PlanSummary,
        r_now: &[usize],
        probes: &[Vec<usize>],
        out: &mut [f64],
    ) -> f64 {
        match self {
            Estimator::Lagrange(e) => e.probe_values(remaining, r_now, probes, out),
            Estimator::Learned(e) => {
                let mut pt = [0usize; 4];
                let pt = &mut pt[..r_now.len()];
                for (o, d) in out.iter_mut().zip(probes) {
                    for ((p, &x), &y) in pt.iter_mut().zip(r_now).zip(d) {
                        *p = x.saturating_sub(y);
                    }
                    *o = e.value_to_go(remaining, pt);
                }
                e.value_to_go(remaining, r_now)
            }
        }
    }

    /// `out[p] = OC(r_now, probes[p])`: estimated value lost by the rest of the plan if
    /// the resources go from `r_now` down by `probes[p]` (clamped at 0).
    pub fn oc(
        &self,
        remaining: &PlanSummary,
        r_now: &[usize],
        probes: &[Vec<usize>],
        out: &mut [f64],
    ) {
        let v0 = self.probe_values(remaining, r_now, probes, out);
        for o in out.iter_mut() {
            *o = v0 - *o;
        }
    }
}
