//! `--policy exact | regions:N[:ESTIMATOR]`.

use crate::estimator::EstimatorKind;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    Exact,
    Regions { n: usize, estimator: EstimatorKind },
}

impl Policy {
    pub fn parse(s: &str) -> anyhow::Result<Policy> {
        if s == "exact" {
            return Ok(Policy::Exact);
        }
        match crate::region::parse_name(s)? {
            Some((n, estimator)) => Ok(Policy::Regions { n, estimator }),
            None => anyhow::bail!("unknown policy `{s}` (exact, regions:N[:ESTIMATOR])"),
        }
    }
}

impl std::fmt::Display for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Policy::Exact => f.write_str("exact"),
            Policy::Regions { n, estimator } => write!(f, "regions:{n}:{}", estimator.name()),
        }
    }
}
