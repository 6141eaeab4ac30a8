//! What the estimators and the region compiler know about each activity TYPE of a
//! mission (never about the plan): its PRU on the grid, its value when run alone with
//! a budget `x` (the per-activity value curve), and how far one run of it can move the
//! resources (its worst-case box), from which the OC probe offsets are drawn.

use rover_model::{Grid, Mission};

use crate::pru::{discretise, Pru};
use crate::solve::solve_position;

/// Per-activity-type data shared by every estimator and by region selection.
#[derive(Debug, Clone)]
pub struct TypeModel {
    pub grid: Grid,
    pub prus: Vec<Pru>,
    /// `alone[a][x]`: optimal value of one run of type `a` (weight 1) with budget `x`
    /// (flat) and nothing after it.
    pub alone: Vec<Vec<f64>>,
    /// `reach[a][k]`: the most grid units of resource `k` one run of type `a` can use
    /// (sum over levels of the largest worst case), capped at the grid.
    pub reach: Vec<Vec<usize>>,
    /// `probes[a]`: resource decrements (grid vectors, not all zero) at which the OC of
    /// the rest of the plan is compared when type `a` is about to run.
    pub probes: Vec<Vec<Vec<usize>>>,
}

impl TypeModel {
    pub fn new(mission: &Mission, grid: &Grid) -> TypeModel {
        let prus = discretise(mission, grid);
        let zero = vec![0.0; grid.len()];
        let alone = prus
            .iter()
            .map(|p| solve_position(p, grid, 1.0, &zero).value0)
            .collect();
        let reach: Vec<Vec<usize>> = prus.iter().map(|p| type_reach(p, grid)).collect();
        let probes = reach.iter().map(|b| probe_offsets(b)).collect();
        TypeModel {
            grid: grid.clone(),
            prus,
            alone,
            reach,
            probes,
        }
    }

    pub fn types(&self) -> usize {
        self.prus.len()
    }

    /// Flat index of `r - d` with each coordinate clamped at 0 (a run cannot use more
    /// than is left, so a probe past 0 means "everything used").
    pub fn minus(&self, r: &[usize], d: &[usize]) -> usize {
        self.grid
            .strides
            .iter()
            .zip(r.iter().zip(d))
            .map(|(s, (&x, &y))| s * x.saturating_sub(y))
            .sum()
    }
}

fn type_reach(pru: &Pru, grid: &Grid) -> Vec<usize> {
    let k = grid.dims.len();
    let mut total = vec![0usize; k];
    for level in &pru.levels {
        let mut worst = vec![0usize; k];
        for m in &level.modules {
            for b in &m.branches {
                for (w, c) in worst.iter_mut().zip(&b.worst) {
                    *w = (*w).max(*c);
                }
            }
        }
        for (t, w) in total.iter_mut().zip(worst) {
            *t += w;
        }
    }
    total
        .iter()
        .zip(&grid.dims)
        .map(|(&t, &d)| t.clamp(1, d.saturating_sub(1).max(1)))
        .collect()
}

/// Probe offsets inside the box `[0, reach]`: along each resource alone at 1/4, 1/2,
/// 3/4 and all of the reach, and the same fractions on the diagonal. The OC-policy of
/// an activity only sees the rest-of-plan value inside this box, so a region whose
/// prototype matches these differences leads to nearly the same decisions.
fn probe_offsets(reach: &[usize]) -> Vec<Vec<usize>> {
    let k = reach.len();
    let fracs = [0.25, 0.5, 0.75, 1.0];
    let mut out: Vec<Vec<usize>> = Vec::new();
    let mut push = |v: Vec<usize>| {
        if v.iter().any(|&x| x > 0) && !out.contains(&v) {
            out.push(v);
        }
    };
    let scaled = |f: f64, b: usize| ((f * b as f64).round() as usize).min(b);
    for &f in &fracs {
        if k > 1 {
            for axis in 0..k {
                let mut v = vec![0; k];
                v[axis] = scaled(f, reach[axis]);
                push(v);
            }
        }
        push(reach.iter().map(|&b| scaled(f, b)).collect());
    }
    out
}
