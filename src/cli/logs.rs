//! `rover logs RUN_DIR [--follow] [--role R] [--level L] [--since T] [--grep S]`: the
//! per-role logs of a run merged in time order (`src/observe/logs.rs` says how lines
//! are read). `--follow` keeps printing what the roles write until the run is over.

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use crate::cli::user_error;
use crate::observe::logs::{self, Level, LogLine};

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Run directory written by `rover up`.
    pub run_dir: PathBuf,
    /// Keep printing new lines until the run is over (or Ctrl-C).
    #[arg(short, long)]
    pub follow: bool,
    /// Only these roles (repeat or comma-separate: executive, controller, sim, compiler).
    #[arg(long, value_delimiter = ',')]
    pub role: Vec<String>,
    /// Only lines at this level or above (trace, debug, info, warn, error).
    #[arg(long)]
    pub level: Option<String>,
    /// Only lines from this time on: Unix seconds (`1797847548.9`), a time ago
    /// (`30s`, `5m`, `2h`), or an offset from the first line of the run (`+1.5s`).
    #[arg(long)]
    pub since: Option<String>,
    /// Only lines containing this text.
    #[arg(long)]
    pub grep: Option<String>,
    /// One JSON object per line (`t_us`, `level`, `role`, `pid`, `message`).
    #[arg(long)]
    pub json: bool,
}

/// `--since`: absolute microseconds, or relative to now / to the first line.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Since {
    At(u64),
    Ago(u64),
    AfterStart(u64),
}

fn duration_us(s: &str) -> Option<u64> {
    let (num, mult) = if let Some(n) = s.strip_suffix("ms") {
        (n, 1e3)
    } else if let Some(n) = s.strip_suffix('s') {
        (n, 1e6)
    } else if let Some(n) = s.strip_suffix('m') {
        (n, 60e6)
    } else if let Some(n) = s.strip_suffix('h') {
        (n, 3600e6)
    } else {
        return None;
    };
    let v: f64 = num.parse().ok()?;
    (v >= 0.0 && v.is_finite()).then(|| (v * mult) as u64)
}

fn parse_since(s: &str) -> Option<Since> {
    if let Some(rest) = s.strip_prefix('+') {
        return duration_us(rest).map(Since::AfterStart);
    }
    if let Some(d) = duration_us(s) {
        return Some(Since::Ago(d));
    }
    let v: f64 = s.parse().ok()?;
    (v >= 0.0 && v.is_finite()).then(|| Since::At((v * 1e6) as u64))
}

struct Filter {
    roles: Vec<String>,
    level: Level,
    since_us: u64,
    grep: Option<String>,
}

impl Filter {
    fn keep(&self, l: &LogLine) -> bool {
        (self.roles.is_empty() || self.roles.iter().any(|r| *r == l.role))
            && l.level >= self.level
            && l.t_us >= self.since_us
            && self
                .grep
                .as_ref()
                .is_none_or(|g| l.message.contains(g.as_str()))
    }
}

fn print(out: &mut impl Write, l: &LogLine, json: bool) -> std::io::Result<()> {
    if json {
        writeln!(out, "{}", serde_json::to_string(l).unwrap_or_default())
    } else {
        writeln!(out, "{}", l.render())
    }
}

/// Follows one role's file: what was read so far, and the tail of a line not finished.
struct Tail {
    role: String,
    path: PathBuf,
    offset: u64,
    partial: String,
    last_t: u64,
}

impl Tail {
    /// New complete lines since the last call.
    fn poll(&mut self) -> Vec<LogLine> {
        let Ok(mut f) = std::fs::File::open(&self.path) else {
            return Vec::new();
        };
        let len = f.metadata().map(|m| m.len()).unwrap_or(0);
        if len < self.offset {
            self.offset = 0; // truncated or replaced: read it again
        }
        let mut buf = Vec::new();
        if f.seek(SeekFrom::Start(self.offset)).is_err() || f.read_to_end(&mut buf).is_err() {
            return Vec::new();
        }
        self.offset += buf.len() as u64;
        self.partial.push_str(&String::from_utf8_lossy(&buf));
        let Some(cut) = self.partial.rfind('\n') else {
            return Vec::new();
        };
        let complete: String = self.partial.drain(..=cut).collect();
        let mut lines = logs::parse_log(&self.role, &complete);
        for l in &mut lines {
            // A raw line at the head of a chunk takes the time of the chunk before.
            if !l.stamped && l.t_us < self.last_t {
                l.t_us = self.last_t;
            }
            self.last_t = self.last_t.max(l.t_us);
        }
        lines
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let dir = &args.run_dir;
    if !dir.join("logs").is_dir() {
        return Err(user_error(format!(
            "{} is not a run directory (no logs/)",
            dir.display()
        )));
    }
    let level = match &args.level {
        Some(l) => Level::parse(l).ok_or_else(|| {
            user_error(format!(
                "--level {l}: use one of trace, debug, info, warn, error"
            ))
        })?,
        None => Level::Trace,
    };
    let since = match &args.since {
        Some(s) => Some(parse_since(s).ok_or_else(|| {
            user_error(format!(
                "--since {s}: give Unix seconds, a time ago (30s, 5m, 2h) or +OFFSET from the first line"
            ))
        })?),
        None => None,
    };
    let mut tails: Vec<Tail> = logs::log_files(dir)
        .into_iter()
        .map(|(role, path)| Tail {
            role,
            path,
            offset: 0,
            partial: String::new(),
            last_t: 0,
        })
        .collect();
    for r in &args.role {
        if !tails.iter().any(|t| t.role == *r) {
            let known: Vec<&str> = tails.iter().map(|t| t.role.as_str()).collect();
            return Err(user_error(format!(
                "--role {r}: this run has logs of {}",
                known.join(", ")
            )));
        }
    }
    let first = logs::merge(tails.iter_mut().map(|t| t.poll()).collect());
    let start = crate::observe::timeline::start_us(&first);
    let now_us = crate::observe::events::now_unix() as u64 * 1_000_000;
    let filter = Filter {
        roles: args.role.clone(),
        level,
        since_us: match since {
            None => 0,
            Some(Since::At(t)) => t,
            Some(Since::Ago(d)) => now_us.saturating_sub(d),
            Some(Since::AfterStart(d)) => start + d,
        },
        grep: args.grep.clone(),
    };
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    for l in first.iter().filter(|l| filter.keep(l)) {
        if print(&mut out, l, args.json).is_err() {
            return Ok(ExitCode::SUCCESS); // a closed pipe (`| head`)
        }
    }
    out.flush().ok();
    if !args.follow {
        return Ok(ExitCode::SUCCESS);
    }
    let stop = crate::supervisor::install_signal_handlers();
    loop {
        // The run is over once `rover up` wrote the summary; one last read after it.
        let over = dir.join("summary.json").is_file();
        let new = logs::merge(tails.iter_mut().map(|t| t.poll()).collect());
        for l in new.iter().filter(|l| filter.keep(l)) {
            if print(&mut out, l, args.json).is_err() {
                return Ok(ExitCode::SUCCESS);
            }
        }
        if out.flush().is_err() {
            return Ok(ExitCode::SUCCESS);
        }
        if over || stop.load(std::sync::atomic::Ordering::Relaxed) {
            return Ok(ExitCode::SUCCESS);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn since_forms() {
        assert_eq!(
            parse_since("1797847548.5"),
            Some(Since::At(1797847548500000))
        );
        assert_eq!(parse_since("30s"), Some(Since::Ago(30_000_000)));
        assert_eq!(parse_since("5m"), Some(Since::Ago(300_000_000)));
        assert_eq!(parse_since("250ms"), Some(Since::Ago(250_000)));
        assert_eq!(parse_since("+1.5s"), Some(Since::AfterStart(1_500_000)));
        assert_eq!(parse_since("yesterday"), None);
        assert_eq!(parse_since("-3s"), None);
    }
}
