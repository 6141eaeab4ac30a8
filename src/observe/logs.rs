//! The per-role logs of a run directory (`logs/<role>.log`), parsed into lines.
//!
//! Every line a role writes through tracing has a fixed prefix (see `src/logging.rs`):
//! `<unix seconds>.<micros> <LEVEL> [<role> <pid>] <message and fields>`. Other lines
//! are the supervisor's start banners (`=== rover supervisor: starting ... ===`) and
//! anything a process printed raw (a panic). They are kept, stamped with the time of
//! the line before them in the same file (of the first stamped line when none is
//! before), so that merging by time keeps them where they were.

use std::path::{Path, PathBuf};

use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum Level {
    Trace,
    Debug,
    Info,
    Warn,
    Error,
}

impl Level {
    pub fn parse(s: &str) -> Option<Level> {
        Some(match s.to_ascii_uppercase().as_str() {
            "TRACE" => Level::Trace,
            "DEBUG" => Level::Debug,
            "INFO" => Level::Info,
            "WARN" | "WARNING" => Level::Warn,
            "ERROR" => Level::Error,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Level::Trace => "TRACE",
            Level::Debug => "DEBUG",
            Level::Info => "INFO",
            Level::Warn => "WARN",
            Level::Error => "ERROR",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogLine {
    /// Wall time, microseconds since the Unix epoch.
    pub t_us: u64,
    pub level: Level,
    pub role: String,
    /// `None` for a line without the tracing prefix.
    pub pid: Option<u32>,
    pub message: String,
    /// The line had the tracing prefix (its time is its own).
    pub stamped: bool,
}

impl LogLine {
    /// `1797847548.902077  WARN [compiler 11086] message`, as the roles write it.
    pub fn render(&self) -> String {
        let pid = self
            .pid
            .map(|p| p.to_string())
            .unwrap_or_else(|| "-".into());
        format!(
            "{}.{:06} {:>5} [{} {}] {}",
            self.t_us / 1_000_000,
            self.t_us % 1_000_000,
            self.level.name(),
            self.role,
            pid,
            self.message
        )
    }
}

/// Parse the tracing prefix of one line: (time us, level, role, pid, message).
pub fn parse_prefix(line: &str) -> Option<(u64, Level, &str, u32, &str)> {
    let (stamp, rest) = line.split_once(' ')?;
    let (secs, micros) = stamp.split_once('.')?;
    if micros.len() != 6 {
        return None;
    }
    let t_us = secs.parse::<u64>().ok()? * 1_000_000 + micros.parse::<u64>().ok()?;
    let rest = rest.trim_start();
    let (level, rest) = rest.split_once(' ')?;
    let level = Level::parse(level)?;
    let rest = rest.strip_prefix('[')?;
    let (who, message) = rest
        .split_once("] ")
        .or_else(|| Some((rest.strip_suffix(']')?, "")))?;
    let (role, pid) = who.rsplit_once(' ')?;
    Some((t_us, level, role, pid.parse().ok()?, message))
}

/// Parse the text of one role's log. Unstamped lines: see the module comment.
pub fn parse_log(role: &str, text: &str) -> Vec<LogLine> {
    let mut out: Vec<LogLine> = Vec::new();
    let mut leading = 0usize;
    for raw in text.lines() {
        if raw.is_empty() {
            continue;
        }
        match parse_prefix(raw) {
            Some((t_us, level, r, pid, message)) => {
                if out.len() == leading {
                    for l in &mut out[..leading] {
                        l.t_us = t_us;
                    }
                }
                out.push(LogLine {
                    t_us,
                    level,
                    role: r.to_string(),
                    pid: Some(pid),
                    message: message.to_string(),
                    stamped: true,
                });
            }
            None => {
                let t_us = out.last().map(|l| l.t_us).unwrap_or(0);
                if out.iter().all(|l| !l.stamped) {
                    leading += 1;
                }
                // Banners are the supervisor's; anything else raw is a process's
                // unformatted output (a panic message), worth an operator's eye.
                let level = if raw.starts_with("=== rover supervisor") {
                    Level::Info
                } else {
                    Level::Error
                };
                out.push(LogLine {
                    t_us,
                    level,
                    role: role.to_string(),
                    pid: None,
                    message: raw.to_string(),
                    stamped: false,
                });
            }
        }
    }
    out
}

/// The role log files of a run directory, sorted by role name.
pub fn log_files(run_dir: &Path) -> Vec<(String, PathBuf)> {
    let mut v: Vec<(String, PathBuf)> = std::fs::read_dir(run_dir.join("logs"))
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter_map(|e| {
                    let p = e.path();
                    let role = p.file_name()?.to_str()?.strip_suffix(".log")?.to_string();
                    Some((role, p))
                })
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Merge per-role lines by time; equal times keep the role order, then file order.
pub fn merge(per_role: Vec<Vec<LogLine>>) -> Vec<LogLine> {
    let mut all: Vec<(u64, usize, usize, LogLine)> = per_role
        .into_iter()
        .enumerate()
        .flat_map(|(r, lines)| {
            lines
                .into_iter()
                .enumerate()
                .map(move |(i, l)| (l.t_us, r, i, l))
        })
        .collect();
    all.sort_by_key(|(t, r, i, _)| (*t, *r, *i));
    all.into_iter().map(|(_, _, _, l)| l).collect()
}

/// Every line of every role log of `run_dir`, merged in time order.
pub fn read_all(run_dir: &Path) -> Vec<LogLine> {
    merge(
        log_files(run_dir)
            .into_iter()
            .map(|(role, p)| parse_log(&role, &std::fs::read_to_string(p).unwrap_or_default()))
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefix_and_raw_lines() {
        let text = "=== rover supervisor: starting `sim` (start #1) ===\n\
                    1797847548.909015  WARN [sim 11090] No config file was loaded\n\
                    1797847548.924389  INFO [sim 11090] sim ready on rover/x (seed 1)\n\
                    thread 'main' panicked at src/x.rs:1:1\n";
        let l = parse_log("sim", text);
        assert_eq!(l.len(), 4);
        assert_eq!(l[0].t_us, 1797847548909015);
        assert!(!l[0].stamped);
        assert_eq!(l[1].level, Level::Warn);
        assert_eq!(l[1].pid, Some(11090));
        assert_eq!(l[2].message, "sim ready on rover/x (seed 1)");
        assert_eq!(l[3].t_us, 1797847548924389);
        assert_eq!(l[3].level, Level::Error);
        assert_eq!(
            l[2].render(),
            "1797847548.924389  INFO [sim 11090] sim ready on rover/x (seed 1)"
        );
    }

    #[test]
    fn merge_orders_by_time() {
        let a = parse_log("a", "1.000002  INFO [a 1] two\n1.000004  INFO [a 1] four\n");
        let b = parse_log(
            "b",
            "1.000001  INFO [b 2] one\n1.000003  INFO [b 2] three\n",
        );
        let m: Vec<String> = merge(vec![a, b]).into_iter().map(|l| l.message).collect();
        assert_eq!(m, ["one", "two", "three", "four"]);
    }
}
