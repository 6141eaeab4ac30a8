//! The factored module descriptor (`docs/mission-format.md`): a module may give the
//! distribution of its output quality (`quality = [{ from, q, p }]`) and that of its
//! consumption (`consumption = [{ from, p, use }]`) instead of `outcomes`, the paper's
//! own model of a module (output quality and resources used independent given the
//! input quality). It means exactly its product written out as outcome rows, and the
//! loader hands the rest of the system that product ([`expand`]): a [`Module`] always
//! holds outcome rows, so the solver, the executive and the sim never see the form a
//! file was written in.
//!
//! The product's row order is fixed so that it is the order in which the rows would
//! be written out by hand: for each quality row in file order, each consumption row in
//! file order. For any one input quality the applicable product rows therefore come
//! quality row first, consumption row second, whatever `from` ranges the two lists
//! use; the solver sums a branch's rows in that order, so a factored file and its
//! product written out give the same bits (`model/tests/mission_factored.rs`).
//!
//! [`Module`]: super::Module

use super::{Outcome, QualityRange, Use};

/// One row of a factored module's `quality` list: output quality `q` with
/// probability `p` from the input qualities `from`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QualityRow {
    pub from: QualityRange,
    pub q: usize,
    pub p: f64,
}

/// One row of a factored module's `consumption` list: resources `use_` (base units,
/// resource order) with probability `p` from the input qualities `from`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConsumptionRow {
    pub from: QualityRange,
    pub p: f64,
    pub use_: Use,
}

/// A module written in the factored form.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Factored {
    pub quality: Vec<QualityRow>,
    pub consumption: Vec<ConsumptionRow>,
}

impl Factored {
    /// The outcome rows the factored form means: one row per pair of a quality row and
    /// a consumption row whose `from` ranges meet, `from` their intersection,
    /// `p = p_quality * p_consumption`, quality rows outermost (see the module comment).
    pub fn expand(&self) -> Vec<Outcome> {
        expand(&self.quality, &self.consumption)
    }
}

/// [`Factored::expand`] on the two lists.
pub fn expand(quality: &[QualityRow], consumption: &[ConsumptionRow]) -> Vec<Outcome> {
    let mut out = Vec::with_capacity(quality.len() * consumption.len());
    for qr in quality {
        for cr in consumption {
            let from = QualityRange {
                lo: qr.from.lo.max(cr.from.lo),
                hi: qr.from.hi.min(cr.from.hi),
            };
            if from.lo <= from.hi {
                out.push(Outcome {
                    from,
                    q: qr.q,
                    p: qr.p * cr.p,
                    use_: cr.use_,
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(lo: usize, hi: usize) -> QualityRange {
        QualityRange { lo, hi }
    }

    #[test]
    fn product_rows_meet_their_ranges_in_quality_major_order() {
        let quality = [
            QualityRow {
                from: range(0, 1),
                q: 1,
                p: 1.0,
            },
            QualityRow {
                from: range(2, 3),
                q: 3,
                p: 0.25,
            },
            QualityRow {
                from: range(2, 3),
                q: 2,
                p: 0.75,
            },
        ];
        let consumption = [
            ConsumptionRow {
                from: range(0, 2),
                p: 0.5,
                use_: Use::new(&[1]).unwrap(),
            },
            ConsumptionRow {
                from: range(0, 3),
                p: 0.5,
                use_: Use::new(&[2]).unwrap(),
            },
            ConsumptionRow {
                from: range(3, 3),
                p: 0.5,
                use_: Use::new(&[3]).unwrap(),
            },
        ];
        let rows: Vec<_> = expand(&quality, &consumption)
            .iter()
            .map(|o| (o.from.lo, o.from.hi, o.q, o.p, o.use_[0]))
            .collect();
        assert_eq!(
            rows,
            vec![
                (0, 1, 1, 0.5, 1),
                (0, 1, 1, 0.5, 2),
                (2, 2, 3, 0.125, 1),
                (2, 3, 3, 0.125, 2),
                (3, 3, 3, 0.125, 3),
                (2, 2, 2, 0.375, 1),
                (2, 3, 2, 0.375, 2),
                (3, 3, 2, 0.375, 3),
            ]
        );
    }
}
