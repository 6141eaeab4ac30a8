//! Errors of the mission-file loader.
//!
//! A broken mission file yields [`MissionError::Invalid`] holding *every* problem found
//! (not only the first), each naming the file, the entry (for example
//! `activity "picture" / level "shoot" / module "high-res" / outcome row 2`) and what is
//! wrong, plus the line number when the TOML parser knows it.

use std::fmt;

/// One broken rule in a mission (or plan) file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// The file (or other origin) the text came from.
    pub origin: String,
    /// 1-based line number in the file, when known.
    pub line: Option<usize>,
    /// The entry the problem is in, e.g. `activity "picture" / level "shoot"`;
    /// empty for the file as a whole.
    pub entry: String,
    /// What is wrong, in words an operations engineer can act on.
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.origin)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        f.write_str(": ")?;
        if !self.entry.is_empty() {
            write!(f, "{}: ", self.entry)?;
        }
        f.write_str(&self.message)
    }
}

/// Why a mission (or plan) file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum MissionError {
    /// The file could not be read.
    #[error("{path}: cannot read mission file: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The file was read but breaks one or more rules; nothing may be run.
    #[error("{}", DisplayProblems(.0))]
    Invalid(Vec<Problem>),
}

impl MissionError {
    /// Every problem found (empty for [`MissionError::Io`]).
    pub fn problems(&self) -> &[Problem] {
        match self {
            MissionError::Io { .. } => &[],
            MissionError::Invalid(problems) => problems,
        }
    }

    /// One line per problem (or the I/O error), as printed by `rover check`.
    pub fn lines(&self) -> Vec<String> {
        match self {
            MissionError::Io { .. } => vec![self.to_string()],
            MissionError::Invalid(problems) => problems.iter().map(|p| p.to_string()).collect(),
        }
    }
}

struct DisplayProblems<'a>(&'a [Problem]);

impl fmt::Display for DisplayProblems<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0.len() {
            0 => f.write_str("invalid mission file"),
            1 => write!(f, "{}", self.0[0]),
            n => {
                write!(f, "{n} problems:")?;
                for p in self.0 {
                    write!(f, "\n  {p}")?;
                }
                Ok(())
            }
        }
    }
}
