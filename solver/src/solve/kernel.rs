//! The inner loop of backward induction: the value of one module over a contiguous
//! segment of resource states is a sum of shifted, scaled copies of rows of the next
//! level's values (`acc[t] = sum_o p_o * next[q_o][start + t - offset_o]`).
//!
//! Speed comes from register blocking: a block of `B` consecutive states stays in
//! vector registers while every outcome of every module is added into it (one load and
//! one FMA per `B/lanes` backups), the max/argmax over modules is taken in registers,
//! and only the winner is stored. The same generic code is compiled three times —
//! AVX-512F+FMA, AVX2+FMA and baseline — and the best one the CPU supports is picked
//! at run time (`is_x86_feature_detected!`), so no `-C target-cpu` flag is needed.
//! With FMA the sums round once per term instead of twice; values still agree with the
//! plain recursion to far better than 1e-9 (tests/solver_bruteforce.rs).

use std::sync::OnceLock;

/// One outcome prepared for the kernel: where its source row starts in the next
/// level's value array (`q_out * states - offset`) and its probability.
#[derive(Debug, Clone, Copy)]
pub struct Tap {
    pub base: isize,
    pub p: f64,
}

/// A module's outcomes on one line of the grid, the first state of the line where
/// it is admissible (`lo == len` if nowhere on this line), and a constant added to
/// its sum (`0` but for a separable terminal, where it is the expected reward term:
/// see `solve::single`). Its taps read `src` if given (a factored module's mixed
/// row, `solve::factor`), else the line's `next`.
#[derive(Debug, Clone, Copy)]
pub struct LineModule<'a> {
    pub taps: &'a [Tap],
    pub lo: usize,
    pub c: f64,
    pub src: Option<&'a [f64]>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Isa {
    Avx512,
    Avx2,
    Base,
}

fn isa() -> Isa {
    static ISA: OnceLock<Isa> = OnceLock::new();
    *ISA.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            if std::env::var_os("ROVER_NO_SIMD").is_none() {
                if is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("fma") {
                    return Isa::Avx512;
                }
                if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                    return Isa::Avx2;
                }
            }
        }
        Isa::Base
    })
}

/// Whether the kernels fuse each multiply-add (every instruction set but the
/// baseline): code that must reproduce their sums bit for bit rounds the same way.
pub(super) fn fused() -> bool {
    isa() != Isa::Base
}

/// Name of the instruction set the kernels run with (for benchmark reports).
pub fn isa_name() -> &'static str {
    match isa() {
        Isa::Avx512 => "avx512f+fma",
        Isa::Avx2 => "avx2+fma",
        Isa::Base => "baseline",
    }
}

/// Vector lanes of f64 of the selected instruction set.
pub fn isa_lanes() -> usize {
    match isa() {
        Isa::Avx512 => 8,
        Isa::Avx2 => 4,
        Isa::Base => 2,
    }
}

/// `acc[t] = sum over taps of p * next[base + start + t]` for `t in 0..acc.len()`.
///
/// Admission guarantees `base + start >= 0` and `base + start + acc.len() <= next.len()`
/// for every tap; slicing checks it anyway.
pub fn accumulate_outcomes(next: &[f64], taps: &[Tap], start: usize, acc: &mut [f64]) {
    match isa() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU supports avx512f and fma (checked by `isa()` at run time).
        Isa::Avx512 => unsafe { accumulate_avx512(next, taps, start, acc) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU supports avx2 and fma (checked by `isa()` at run time).
        Isa::Avx2 => unsafe { accumulate_avx2(next, taps, start, acc) },
        _ => accumulate_generic::<false, false, 16>(next, taps, start, acc),
    }
}

/// The best module at every state of one line: `row[t]`/`pol[t]` for the states
/// `line_start + t`, `t in 0..row.len()`. Module 0 (skip) is `next[line_start + t]`
/// (plus `skip_c` if given) and always admissible; `mods[j - 1]` is module `j`. A
/// module replaces the incumbent only if better by more than `tol` (lowest index wins
/// ties and near-ties).
pub fn best_line(
    next: &[f64],
    line_start: usize,
    skip_c: Option<f64>,
    mods: &[LineModule<'_>],
    tol: f64,
    row: &mut [f64],
    pol: &mut [u8],
) {
    match isa() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU supports avx512f and fma (checked by `isa()` at run time).
        Isa::Avx512 => unsafe { best_line_avx512(next, line_start, skip_c, mods, tol, row, pol) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU supports avx2 and fma (checked by `isa()` at run time).
        Isa::Avx2 => unsafe { best_line_avx2(next, line_start, skip_c, mods, tol, row, pol) },
        _ => best_line_generic::<false, false, 16>(next, line_start, skip_c, mods, tol, row, pol),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn accumulate_avx512(next: &[f64], taps: &[Tap], start: usize, acc: &mut [f64]) {
    accumulate_generic::<true, false, WIDE_AVX512>(next, taps, start, acc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn accumulate_avx2(next: &[f64], taps: &[Tap], start: usize, acc: &mut [f64]) {
    accumulate_generic::<true, true, WIDE_AVX2>(next, taps, start, acc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn best_line_avx512(
    next: &[f64],
    line_start: usize,
    skip_c: Option<f64>,
    mods: &[LineModule<'_>],
    tol: f64,
    row: &mut [f64],
    pol: &mut [u8],
) {
    best_line_generic::<true, false, WIDE_AVX512>(next, line_start, skip_c, mods, tol, row, pol)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn best_line_avx2(
    next: &[f64],
    line_start: usize,
    skip_c: Option<f64>,
    mods: &[LineModule<'_>],
    tol: f64,
    row: &mut [f64],
    pol: &mut [u8],
) {
    best_line_generic::<true, true, WIDE_AVX2>(next, line_start, skip_c, mods, tol, row, pol)
}

/// States per wide block: the accumulators of one block must stay in vector
/// registers while every tap of a module is added into them. AVX-512 has 32 registers
/// of 8 lanes (64 states = 8 registers); AVX2 has 16 of 4 lanes, where 64 states would
/// take all 16 and spill on every tap, so its blocks are 32 states (8 registers).
const WIDE_AVX512: usize = 64;
const WIDE_AVX2: usize = 32;

/// `a[t] = sum over taps of p * next[base + at + t]`, `t in 0..B`: the register block
/// of the kernel. With `AVX2` the accumulators are explicit 4-lane registers: left to
/// itself, LLVM compiled the `[f64; 32]` loop below for AVX2 to 2-lane (xmm) FMAs,
/// half the machine's width (measured on an AMD EPYC without AVX-512).
#[inline(always)]
fn sum_taps<const FMA: bool, const AVX2: bool, const B: usize>(
    next: &[f64],
    taps: &[Tap],
    at: usize,
    a: &mut [f64; B],
) {
    #[cfg(target_arch = "x86_64")]
    if AVX2 && B.is_multiple_of(4) && B <= 4 * AVX2_REGS {
        // SAFETY: `AVX2` is only set on the paths `best_line`/`accumulate_outcomes`
        // take after `isa()` found avx2 and fma on this CPU.
        unsafe { sum_taps_avx2::<B>(next, taps, at, a) };
        return;
    }
    for tap in taps {
        let s = (tap.base + at as isize) as usize;
        let src: &[f64; B] = next[s..s + B].try_into().expect("block");
        for t in 0..B {
            a[t] = madd::<FMA>(tap.p, src[t], a[t]);
        }
    }
}

/// Most accumulator registers an AVX2 block uses (16 ymm registers in all: the rest
/// hold the broadcast probability and the loads).
const AVX2_REGS: usize = 8;

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn sum_taps_avx2<const B: usize>(next: &[f64], taps: &[Tap], at: usize, a: &mut [f64; B]) {
    use std::arch::x86_64::{
        __m256d, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_set1_pd, _mm256_setzero_pd,
        _mm256_storeu_pd,
    };
    let k = B / 4;
    let mut acc: [__m256d; AVX2_REGS] = [_mm256_setzero_pd(); AVX2_REGS];
    for (r, reg) in acc.iter_mut().enumerate().take(k) {
        // SAFETY: `a` holds B = 4k doubles. The sums start from `a`, as in the
        // scalar path.
        *reg = unsafe { _mm256_loadu_pd(a.as_ptr().add(4 * r)) };
    }
    for tap in taps {
        let s = (tap.base + at as isize) as usize;
        // The bounds check of the scalar path, once per tap.
        let src = &next[s..s + B];
        let p = _mm256_set1_pd(tap.p);
        for (r, reg) in acc.iter_mut().enumerate().take(k) {
            // SAFETY: `src` holds B = 4k doubles, so lanes 4r..4r+4 are in bounds.
            let v = unsafe { _mm256_loadu_pd(src.as_ptr().add(4 * r)) };
            *reg = _mm256_fmadd_pd(p, v, *reg);
        }
    }
    for (r, reg) in acc.iter().enumerate().take(k) {
        // SAFETY: `a` holds B = 4k doubles.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr().add(4 * r), *reg) };
    }
}

/// `p * v + a`, fused when the instruction set has FMA (without it `mul_add` would be
/// a slow library call).
#[inline(always)]
fn madd<const FMA: bool>(p: f64, v: f64, a: f64) -> f64 {
    if FMA {
        p.mul_add(v, a)
    } else {
        p * v + a
    }
}

#[inline(always)]
fn accumulate_generic<const FMA: bool, const AVX2: bool, const B: usize>(
    next: &[f64],
    taps: &[Tap],
    start: usize,
    acc: &mut [f64],
) {
    let len = acc.len();
    let mut c = 0;
    while c + B <= len {
        let mut a = [0.0f64; B];
        sum_taps::<FMA, AVX2, B>(next, taps, start + c, &mut a);
        acc[c..c + B].copy_from_slice(&a);
        c += B;
    }
    let rest = &mut acc[c..];
    let n = rest.len();
    rest.fill(0.0);
    for tap in taps {
        let s = (tap.base + (start + c) as isize) as usize;
        for (a, v) in rest.iter_mut().zip(&next[s..s + n]) {
            *a = madd::<FMA>(tap.p, *v, *a);
        }
    }
}

/// Lines at least this long, with at least this many taps over all modules, are swept
/// module by module (see [`best_line_generic`]). With few taps (the separable last
/// level of a PRU: Figure 2, 5 modules x 5 costs) every module's sources fit in cache
/// anyway, and keeping the incumbent in registers wins (unit 1, in-process: 15.6-16.6
/// ms against 17.1-18.0 ms swept module by module).
const LONG_LINE: usize = 512;
const MANY_TAPS: usize = 64;

#[inline(always)]
fn best_line_generic<const FMA: bool, const AVX2: bool, const WIDE: usize>(
    next: &[f64],
    line_start: usize,
    skip_c: Option<f64>,
    mods: &[LineModule<'_>],
    tol: f64,
    row: &mut [f64],
    pol: &mut [u8],
) {
    let len = row.len();
    let taps: usize = mods.iter().map(|m| m.taps.len()).sum();
    if len < LONG_LINE || taps < MANY_TAPS {
        // Short lines (several resources): every module of a block in registers.
        blocks::<FMA, AVX2, WIDE, true>(next, line_start, skip_c, mods, 0, tol, row, pol);
        return;
    }
    // Long lines (one resource, or a long innermost resource): one module at a time
    // over the whole line, the incumbent kept in `row`/`pol`. A block of all modules
    // at once reads every tap's source window at once (Figure 2: 5 modules x 30 taps,
    // about 1 MB of rows spread over the durations), which spills out of L2 on every
    // block; one module's taps read 6 rows over its own duration spread, which stay
    // in L2 while the sweep moves along r. Per state, modules are still compared in
    // index order against the incumbent, so values and ties are the same.
    row.copy_from_slice(&next[line_start..line_start + len]);
    if let Some(c) = skip_c {
        row.iter_mut().for_each(|v| *v += c);
    }
    pol.fill(0);
    for j in 0..mods.len() {
        blocks::<FMA, AVX2, WIDE, false>(next, line_start, None, &mods[j..j + 1], j, tol, row, pol);
    }
}

/// The blocks of a line for the modules `mods` (numbered from `j0 + 1`); `FRESH`
/// starts from skip (`next`, decision 0), otherwise from the incumbent in `row`/`pol`.
// The same line state `block` and `scalar` take; a struct would touch the hot kernel's codegen.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn blocks<const FMA: bool, const AVX2: bool, const WIDE: usize, const FRESH: bool>(
    next: &[f64],
    line_start: usize,
    skip_c: Option<f64>,
    mods: &[LineModule<'_>],
    j0: usize,
    tol: f64,
    row: &mut [f64],
    pol: &mut [u8],
) {
    let len = row.len();
    // Blocks wholly below every module's admissible range change nothing.
    let mut c = if FRESH {
        0
    } else {
        let lo = mods.iter().map(|m| m.lo).min().unwrap_or(len);
        (lo / WIDE) * WIDE
    };
    #[cfg(target_arch = "x86_64")]
    if AVX2 && FRESH {
        while c + FRESH_AVX2 <= len {
            // SAFETY: `AVX2` is only set on the paths `best_line` takes after `isa()`
            // found avx2 and fma on this CPU.
            unsafe { fresh_block_avx2(next, line_start, skip_c, c, mods, tol, row, pol) };
            c += FRESH_AVX2;
        }
    }
    while c + WIDE <= len {
        block::<FMA, AVX2, WIDE, FRESH>(next, line_start, skip_c, c, mods, j0, tol, row, pol);
        c += WIDE;
    }
    while c + 8 <= len {
        block::<FMA, AVX2, 8, FRESH>(next, line_start, skip_c, c, mods, j0, tol, row, pol);
        c += 8;
    }
    if c < len {
        if len >= 8 {
            // The tail as one more block that overlaps the previous one: the states
            // computed twice get the same values (same sums in the same order, and a
            // module compared again with itself as incumbent does not replace it), and
            // short lines (31 points: 3 blocks + 7) no longer run a scalar tail.
            block::<FMA, AVX2, 8, FRESH>(
                next,
                line_start,
                skip_c,
                len - 8,
                mods,
                j0,
                tol,
                row,
                pol,
            );
        } else {
            scalar::<FRESH>(
                next,
                line_start,
                skip_c,
                c,
                len,
                mods,
                j0,
                tol,
                row,
                pol,
                madd::<FMA>,
            );
        }
    }
}

/// States per block of [`fresh_block_avx2`].
const FRESH_AVX2: usize = 16;

/// [`block`] for a fresh block (`FRESH`, `j0 = 0`) of 16 states with AVX2, with
/// everything in the 16 ymm registers: 4 accumulators, the 4 incumbent values and their
/// 4 decisions (held as doubles, so that one compare mask selects both), the
/// probability and the threshold. The generic block keeps 32 values and 32 byte
/// decisions and spilled them at every module, narrowing each compare mask to bytes
/// (the last levels of Figure 2, 5 modules of 5 taps, ran at a fifth of the
/// FMA rate). Same sums in the same order and the same comparisons as [`block`], so
/// the same values and decisions bit for bit.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn fresh_block_avx2(
    next: &[f64],
    line_start: usize,
    skip_c: Option<f64>,
    c: usize,
    mods: &[LineModule<'_>],
    tol: f64,
    row: &mut [f64],
    pol: &mut [u8],
) {
    use std::arch::x86_64::*;
    const B: usize = FRESH_AVX2;
    let at = line_start + c;
    let skip = &next[at..at + B];
    let k = _mm256_set1_pd(skip_c.unwrap_or(0.0));
    let mut best = [_mm256_setzero_pd(); 4];
    for (r, v) in best.iter_mut().enumerate() {
        // SAFETY: `skip` holds 16 doubles, lanes 4r..4r+4 are in bounds.
        let x = unsafe { _mm256_loadu_pd(skip.as_ptr().add(4 * r)) };
        // `next + 0.0` is `next` (also for -0.0 + 0.0 = 0.0, which compares equal).
        *v = if skip_c.is_some() {
            _mm256_add_pd(x, k)
        } else {
            x
        };
    }
    let mut arg = [_mm256_setzero_pd(); 4];
    let tol = _mm256_set1_pd(tol);
    for (j, m) in mods.iter().enumerate() {
        if m.lo >= c + B {
            continue;
        }
        let src = m.src.unwrap_or(next);
        let mut acc = [_mm256_set1_pd(m.c); 4];
        let whole = m.lo <= c;
        let inside = |tap: &Tap| {
            let s = tap.base + at as isize;
            s >= 0 && s as usize + B <= src.len()
        };
        if whole || m.taps.iter().all(inside) {
            for tap in m.taps {
                let s = (tap.base + at as isize) as usize;
                // The bounds check of the scalar path, once per tap.
                let v = &src[s..s + B];
                let p = _mm256_set1_pd(tap.p);
                for (r, a) in acc.iter_mut().enumerate() {
                    // SAFETY: `v` holds 16 doubles, lanes 4r..4r+4 are in bounds.
                    let x = unsafe { _mm256_loadu_pd(v.as_ptr().add(4 * r)) };
                    *a = _mm256_fmadd_pd(p, x, *a);
                }
            }
        }
        if !whole {
            // Admissible from inside the block: lanes below `lo` never win; where a
            // source block leaves `src`, the admissible lanes are summed one by one.
            let mut a = [0.0f64; B];
            for (r, v) in acc.iter().enumerate() {
                // SAFETY: `a` holds 16 doubles.
                unsafe { _mm256_storeu_pd(a.as_mut_ptr().add(4 * r), *v) };
            }
            if !m.taps.iter().all(inside) {
                for (t, x) in a.iter_mut().enumerate().skip(m.lo - c) {
                    *x = m.c;
                    for tap in m.taps {
                        let s = (tap.base + (at + t) as isize) as usize;
                        *x = tap.p.mul_add(src[s], *x);
                    }
                }
            }
            a[..m.lo - c].fill(f64::NEG_INFINITY);
            for (r, v) in acc.iter_mut().enumerate() {
                // SAFETY: `a` holds 16 doubles.
                *v = unsafe { _mm256_loadu_pd(a.as_ptr().add(4 * r)) };
            }
        }
        let jj = _mm256_set1_pd((j + 1) as f64);
        for r in 0..4 {
            let better = _mm256_cmp_pd::<_CMP_GT_OQ>(acc[r], _mm256_add_pd(best[r], tol));
            best[r] = _mm256_blendv_pd(best[r], acc[r], better);
            arg[r] = _mm256_blendv_pd(arg[r], jj, better);
        }
    }
    let out = &mut row[c..c + B];
    let mut d = [0i32; B];
    for r in 0..4 {
        // SAFETY: `out` holds 16 doubles and `d` 16 i32, lanes 4r..4r+4 are in bounds.
        unsafe {
            _mm256_storeu_pd(out.as_mut_ptr().add(4 * r), best[r]);
            _mm_storeu_si128(
                d.as_mut_ptr().add(4 * r).cast(),
                _mm256_cvttpd_epi32(arg[r]),
            );
        }
    }
    // Decisions are module indices below 256.
    for (p, x) in pol[c..c + B].iter_mut().zip(d) {
        *p = x as u8;
    }
}

/// States `c .. c + B` of the line, in registers.
///
/// A module admissible only from inside the block (`c < lo < c + B`) is still summed
/// for the whole block when every tap's source block lies inside `next` (the sums
/// below `lo` read other states' values and are discarded: those lanes are set to
/// `-inf` before the comparison, so they never win, exactly as if the module had been
/// skipped there); otherwise its admissible states are summed one by one. Either way
/// modules are compared in index order per state, so the tie rule stays exact.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn block<const FMA: bool, const AVX2: bool, const B: usize, const FRESH: bool>(
    next: &[f64],
    line_start: usize,
    skip_c: Option<f64>,
    c: usize,
    mods: &[LineModule<'_>],
    j0: usize,
    tol: f64,
    row: &mut [f64],
    pol: &mut [u8],
) {
    let at = line_start + c;
    let (mut best, mut arg): ([f64; B], [u8; B]) = if FRESH {
        let mut best: [f64; B] = next[at..at + B].try_into().expect("block");
        if let Some(k) = skip_c {
            best.iter_mut().for_each(|v| *v += k);
        }
        (best, [0u8; B])
    } else {
        (
            row[c..c + B].try_into().expect("block"),
            pol[c..c + B].try_into().expect("block"),
        )
    };
    for (j, m) in mods.iter().enumerate() {
        if m.lo >= c + B {
            continue;
        }
        let mut a = [m.c; B];
        let src = m.src.unwrap_or(next);
        let inside = |tap: &Tap| {
            let s = tap.base + at as isize;
            s >= 0 && s as usize + B <= src.len()
        };
        if m.lo <= c || m.taps.iter().all(inside) {
            sum_taps::<FMA, AVX2, B>(src, m.taps, at, &mut a);
        } else {
            for (t, acc) in a.iter_mut().enumerate().skip(m.lo - c) {
                for tap in m.taps {
                    let s = (tap.base + (at + t) as isize) as usize;
                    *acc = madd::<FMA>(tap.p, src[s], *acc);
                }
            }
        }
        if m.lo > c {
            a[..m.lo - c].fill(f64::NEG_INFINITY);
        }
        let jj = (j0 + j + 1) as u8;
        for t in 0..B {
            let better = a[t] > best[t] + tol;
            best[t] = if better { a[t] } else { best[t] };
            arg[t] = if better { jj } else { arg[t] };
        }
    }
    row[c..c + B].copy_from_slice(&best);
    pol[c..c + B].copy_from_slice(&arg);
}

/// States `from .. to` of the line one at a time (block tails and partial blocks).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn scalar<const FRESH: bool>(
    next: &[f64],
    line_start: usize,
    skip_c: Option<f64>,
    from: usize,
    to: usize,
    mods: &[LineModule<'_>],
    j0: usize,
    tol: f64,
    row: &mut [f64],
    pol: &mut [u8],
    madd: impl Fn(f64, f64, f64) -> f64,
) {
    for t in from..to {
        let at = line_start + t;
        let (mut best, mut arg) = if FRESH {
            (skip_c.map_or(next[at], |k| next[at] + k), 0u8)
        } else {
            (row[t], pol[t])
        };
        for (j, m) in mods.iter().enumerate() {
            if m.lo > t {
                continue;
            }
            let mut a = m.c;
            let src = m.src.unwrap_or(next);
            for tap in m.taps {
                a = madd(tap.p, src[(tap.base + at as isize) as usize], a);
            }
            if a > best + tol {
                best = a;
                arg = (j0 + j + 1) as u8;
            }
        }
        row[t] = best;
        pol[t] = arg;
    }
}
