//! Opportunity-cost estimators (paper section 5, "use a fast approximation scheme to
//! estimate the opportunity cost"; docs/regions.md).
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
//!   activities using each activity type's value-when-alone curve (shadow prices);
//! - [`curves`] (the default of `regions:N`): the exact value curves of the training
//!   plan suffixes nearest in composition, rescaled by value and by demand.

pub mod curves;
pub mod lagrange;
pub mod learned;
pub mod types;

use rover_model::PlanEntry;
use serde::{Deserialize, Serialize};

pub use curves::{CurvesOc, CurvesQuery, CurvesSettings, MAX_NEIGHBOURS};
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
    Curves,
    /// Not an estimator: "whichever of [`EstimatorKind::ALL`] keeps the most value on
    /// the training plans" (chosen per store, offline).
    Auto,
}

impl EstimatorKind {
    pub const ALL: [EstimatorKind; 3] = [
        EstimatorKind::Curves,
        EstimatorKind::Lagrange,
        EstimatorKind::Learned,
    ];

    pub fn name(self) -> &'static str {
        match self {
            EstimatorKind::Lagrange => "lagrange",
            EstimatorKind::Learned => "learned",
            EstimatorKind::Curves => "curves",
            EstimatorKind::Auto => "auto",
        }
    }

    pub fn parse(s: &str) -> Option<EstimatorKind> {
        EstimatorKind::ALL
            .into_iter()
            .chain([EstimatorKind::Auto])
            .find(|k| k.name() == s)
    }
}

/// A built estimator of either kind.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub enum Estimator {
    Lagrange(LagrangeOc),
    Learned(LearnedOc),
    Curves(CurvesOc),
    /// `curves` trained K times on independent training draws (K <=
    /// [`MAX_ENSEMBLE`]); the estimate is the mean of the members' estimates. One
    /// training draw keeps only a few curves per remaining length, so which plans were
    /// drawn moves the estimate (and the value kept) by about a percent on a long tight
    /// mission; the mean of K independent draws cuts that variance by about K, at K
    /// times the curve storage.
    CurvesEnsemble(Vec<CurvesOc>),
}

/// Most members of a [`Estimator::CurvesEnsemble`] (each is one term of a robust choice).
pub const MAX_ENSEMBLE: usize = MAX_NEIGHBOURS;

/// An estimator bound to one remaining plan: what does not depend on `r` is done once
/// (the neighbour curves, the weight shifts), so the many values one region choice
/// needs are cheap.
pub enum Prepared<'a> {
    Direct(&'a Estimator, &'a PlanSummary),
    Curves(CurvesQuery<'a>),
    /// One query per ensemble member.
    Ensemble(Vec<CurvesQuery<'a>>),
}

impl Prepared<'_> {
    pub fn value(&self, r: &[usize]) -> f64 {
        match self {
            Prepared::Direct(e, s) => e.value_to_go(s, r),
            Prepared::Curves(q) => q.value(r),
            Prepared::Ensemble(qs) => {
                qs.iter().map(|q| q.value(r)).sum::<f64>() / qs.len().max(1) as f64
            }
        }
    }

    /// [`value`](Self::value) at each of `points` (grid coordinates, the first `k` of
    /// each read) into `out`, bit for bit: the `curves` estimate reads them together
    /// ([`CurvesQuery::values_into`]).
    pub fn values_into(&self, points: &[[usize; 4]], k: usize, out: &mut Vec<f64>) {
        match self {
            Prepared::Curves(q) => q.values_into(points, out),
            _ => {
                out.clear();
                out.extend(points.iter().map(|p| self.value(&p[..k])));
            }
        }
    }

    /// Independent estimates this one is the weighted mean of (the neighbour curves of
    /// `curves`, the members of an ensemble; 1 for the other estimators). Robust region
    /// choices score each one.
    pub fn term_count(&self) -> usize {
        match self {
            Prepared::Direct(..) => 1,
            Prepared::Curves(q) => q.term_count().max(1),
            Prepared::Ensemble(qs) => qs.len().max(1),
        }
    }

    /// Weight of term `j` in [`value`](Self::value); the weights sum to 1.
    pub fn term_weight(&self, j: usize) -> f64 {
        match self {
            Prepared::Curves(q) if q.term_count() > 0 => q.term_weight(j),
            Prepared::Ensemble(qs) if !qs.is_empty() => 1.0 / qs.len() as f64,
            _ => 1.0,
        }
    }

    /// Term `j`'s own estimate of the value-to-go at `r`.
    pub fn term_value(&self, j: usize, r: &[usize]) -> f64 {
        match self {
            Prepared::Curves(q) if q.term_count() > 0 => q.term_value(j, r),
            Prepared::Ensemble(qs) if j < qs.len() => qs[j].value(r),
            _ => self.value(r),
        }
    }

    /// Whether a value costs enough to be worth caching (microseconds, not nanoseconds).
    pub fn is_slow(&self) -> bool {
        matches!(self, Prepared::Direct(Estimator::Lagrange(_), _))
    }
}

impl Estimator {
    pub fn kind(&self) -> EstimatorKind {
        match self {
            Estimator::Lagrange(_) => EstimatorKind::Lagrange,
            Estimator::Learned(_) => EstimatorKind::Learned,
            Estimator::Curves(_) | Estimator::CurvesEnsemble(_) => EstimatorKind::Curves,
        }
    }

    /// Shape check after deserialisation.
    pub fn check(&self, types: usize, k: usize) -> Result<(), String> {
        match self {
            Estimator::Lagrange(e) => e.check(types, k),
            Estimator::Learned(e) => e.check(types, k),
            Estimator::Curves(e) => e.check(types, k),
            Estimator::CurvesEnsemble(es) => {
                if es.is_empty() || es.len() > MAX_ENSEMBLE {
                    return Err(format!(
                        "curves ensemble has {} members (1..={MAX_ENSEMBLE})",
                        es.len()
                    ));
                }
                es.iter().try_for_each(|e| e.check(types, k))
            }
        }
    }

    /// Estimated `V*(remaining, r)` at grid point `r`.
    pub fn value_to_go(&self, remaining: &PlanSummary, r: &[usize]) -> f64 {
        match self {
            Estimator::Lagrange(e) => e.value_to_go(remaining, r),
            Estimator::Learned(e) => e.value_to_go(remaining, r),
            Estimator::Curves(e) => e.value_to_go(remaining, r),
            Estimator::CurvesEnsemble(es) => {
                es.iter().map(|e| e.value_to_go(remaining, r)).sum::<f64>() / es.len().max(1) as f64
            }
        }
    }

    /// Bind to a remaining plan (see [`Prepared`]).
    pub fn prepare<'a>(&'a self, remaining: &'a PlanSummary) -> Prepared<'a> {
        self.prepare_excluding(remaining, None)
    }

    /// [`prepare`](Self::prepare) for scoring on training plan `exclude`: estimators
    /// that keep training data (curves) must not use that plan's own.
    pub fn prepare_excluding<'a>(
        &'a self,
        remaining: &'a PlanSummary,
        exclude: Option<usize>,
    ) -> Prepared<'a> {
        match self {
            Estimator::Curves(e) => Prepared::Curves(e.query_excluding(remaining, exclude)),
            Estimator::CurvesEnsemble(es) => Prepared::Ensemble(
                es.iter()
                    .map(|e| e.query_excluding(remaining, exclude))
                    .collect(),
            ),
            _ => Prepared::Direct(self, remaining),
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
            Estimator::Learned(_) | Estimator::Curves(_) | Estimator::CurvesEnsemble(_) => {
                let q = self.prepare(remaining);
                let mut pt = [0usize; 4];
                let pt = &mut pt[..r_now.len()];
                for (o, d) in out.iter_mut().zip(probes) {
                    for ((p, &x), &y) in pt.iter_mut().zip(r_now).zip(d) {
                        *p = x.saturating_sub(y);
                    }
                    *o = q.value(pt);
                }
                q.value(r_now)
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
