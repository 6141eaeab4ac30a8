//! `--policy exact | regions:N[:ESTIMATOR] | anytime[:N[:ESTIMATOR]]`.

use crate::estimator::EstimatorKind;

/// Regions of `--policy anytime` when no N is given.
pub const ANYTIME_REGIONS: usize = 16;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    Exact,
    Regions {
        n: usize,
        estimator: EstimatorKind,
    },
    /// The region library from the first decision; the exact policies of the
    /// remaining plan as soon as a background solve has them (`process/anytime.rs`).
    Anytime {
        n: usize,
        estimator: EstimatorKind,
    },
}

impl Policy {
    pub fn parse(s: &str) -> anyhow::Result<Policy> {
        if s == "exact" {
            return Ok(Policy::Exact);
        }
        if s == "anytime" {
            return Ok(Policy::Anytime {
                n: ANYTIME_REGIONS,
                estimator: crate::region::DEFAULT_ESTIMATOR,
            });
        }
        if let Some(rest) = s.strip_prefix("anytime:") {
            let (n, estimator) = crate::region::parse_name(&format!("regions:{rest}"))
                .map_err(|e| anyhow::anyhow!("`{s}`: {e}"))?
                .ok_or_else(|| anyhow::anyhow!("unknown policy `{s}`"))?;
            return Ok(Policy::Anytime { n, estimator });
        }
        match crate::region::parse_name(s)? {
            Some((n, estimator)) => Ok(Policy::Regions { n, estimator }),
            None => anyhow::bail!(
                "unknown policy `{s}` (exact, regions:N[:ESTIMATOR], anytime[:N[:ESTIMATOR]])"
            ),
        }
    }

    /// The regions part (regions and anytime modes).
    pub fn regions(&self) -> Option<(usize, EstimatorKind)> {
        match *self {
            Policy::Exact => None,
            Policy::Regions { n, estimator } | Policy::Anytime { n, estimator } => {
                Some((n, estimator))
            }
        }
    }
}

impl std::fmt::Display for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Policy::Exact => f.write_str("exact"),
            Policy::Regions { n, estimator } => write!(f, "regions:{n}:{}", estimator.name()),
            Policy::Anytime { n, estimator } => write!(f, "anytime:{n}:{}", estimator.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anytime_parses_with_and_without_regions() {
        let p = Policy::parse("anytime").unwrap();
        assert!(matches!(
            p,
            Policy::Anytime {
                n: ANYTIME_REGIONS,
                ..
            }
        ));
        let p = Policy::parse("anytime:8").unwrap();
        assert_eq!(p.regions().map(|r| r.0), Some(8));
        assert_eq!(Policy::parse(&p.to_string()).unwrap(), p);
        assert!(Policy::parse("anytime:0").is_err());
        assert!(Policy::parse("anytime:x").is_err());
        assert!(Policy::parse("sometimes").is_err());
    }
}
