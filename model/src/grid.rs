//! The compiler's resource grid (docs/mission-format.md).
//!
//! Resource `i` is discretised as `0..=floor(initial_i / step_i)`; a consumption `use`
//! in base units costs `ceil(use / step)` grid units, and an actual amount `r` in base
//! units maps to the grid point `floor(r / step)`. Both roundings are conservative, so
//! a policy built on a coarse grid never overdraws.
//!
//! States are flattened row-major with the *last* resource innermost (contiguous).

use serde::{Deserialize, Serialize};

use crate::mission::Mission;

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Grid {
    /// Number of grid points per resource (`floor(initial/step) + 1`).
    pub dims: Vec<usize>,
    /// Step of each resource in base units.
    pub steps: Vec<u64>,
    /// Flattened stride of each resource (last resource has stride 1).
    pub strides: Vec<usize>,
}

impl Grid {
    pub fn new(mission: &Mission) -> Grid {
        let dims: Vec<usize> = mission
            .resources
            .iter()
            .map(|r| (r.initial / r.step) as usize + 1)
            .collect();
        let steps = mission.resources.iter().map(|r| r.step).collect();
        Grid::from_dims(dims, steps)
    }

    pub fn from_dims(dims: Vec<usize>, steps: Vec<u64>) -> Grid {
        let mut strides = vec![1; dims.len()];
        for i in (0..dims.len().saturating_sub(1)).rev() {
            strides[i] = strides[i + 1] * dims[i + 1];
        }
        Grid {
            dims,
            steps,
            strides,
        }
    }

    /// Number of resource vectors on the grid.
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Grid cost of a consumption in base units: `ceil(use/step)` per resource.
    pub fn cost(&self, use_: &[u64]) -> Vec<usize> {
        let mut c = vec![0; use_.len().min(self.steps.len())];
        self.cost_into(use_, &mut c);
        c
    }

    /// [`Grid::cost`] into `out` (one entry per resource), without allocating.
    #[inline]
    pub fn cost_into(&self, use_: &[u64], out: &mut [usize]) {
        for ((c, &u), &s) in out.iter_mut().zip(use_).zip(&self.steps) {
            *c = u.div_ceil(s) as usize;
        }
    }

    /// Grid point of an actual amount of resources (base units), clamped to the grid.
    pub fn point(&self, amounts: &[u64]) -> Vec<usize> {
        amounts
            .iter()
            .zip(&self.steps)
            .zip(&self.dims)
            .map(|((&a, &s), &d)| ((a / s) as usize).min(d - 1))
            .collect()
    }

    /// Flat index of a grid point.
    #[inline]
    pub fn flat(&self, point: &[usize]) -> usize {
        point.iter().zip(&self.strides).map(|(p, s)| p * s).sum()
    }

    /// Grid point of a flat index.
    pub fn unflat(&self, mut flat: usize) -> Vec<usize> {
        self.strides
            .iter()
            .map(|&s| {
                let p = flat / s;
                flat %= s;
                p
            })
            .collect()
    }
}
