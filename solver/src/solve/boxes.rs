//! The admissible region of a module is a box `r[k] >= worst[k]` on the grid. With the
//! last resource innermost, the box is a set of contiguous row segments, which is what
//! lets the kernels work on slices instead of single states.

use rover_model::Grid;

/// A contiguous run of flat indices `start .. start + len` inside a box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segment {
    pub start: usize,
    pub len: usize,
}

/// Call `f` for every contiguous segment of the box `lo[k] <= r[k] < grid.dims[k]`,
/// in increasing flat order. Nothing is called if the box is empty.
pub fn for_each_segment(grid: &Grid, lo: &[usize], mut f: impl FnMut(Segment)) {
    let k = grid.dims.len();
    if k == 0 || lo.iter().zip(&grid.dims).any(|(l, d)| l >= d) {
        return;
    }
    let inner = k - 1;
    let len = grid.dims[inner] - lo[inner];
    // Odometer over the outer coordinates, starting at the box corner.
    let mut point: Vec<usize> = lo.to_vec();
    loop {
        let start = grid.flat(&point);
        f(Segment { start, len });
        // advance the outer coordinates
        let mut d = inner;
        loop {
            if d == 0 {
                return;
            }
            d -= 1;
            point[d] += 1;
            if point[d] < grid.dims[d] {
                break;
            }
            point[d] = lo[d];
        }
    }
}

/// Call `f(point, start)` for every line of the whole grid along the innermost
/// resource: `point` is the grid point of the line's first state (its last coordinate
/// is 0) and `start` its flat index; each line has `grid.dims.last()` states.
pub fn for_each_line(grid: &Grid, mut f: impl FnMut(&[usize], usize)) {
    let zeros = vec![0; grid.dims.len()];
    let mut point = zeros.clone();
    let inner = grid.dims.len().saturating_sub(1);
    let line = grid.dims.last().copied().unwrap_or(1);
    for_each_segment(grid, &zeros, |seg| {
        let mut flat = seg.start;
        for (p, s) in point.iter_mut().zip(&grid.strides).take(inner) {
            *p = flat / s;
            flat %= s;
        }
        debug_assert_eq!(seg.len, line);
        f(&point, seg.start);
    });
}
