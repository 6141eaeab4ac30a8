//! The supervisor's event log, `RUN_DIR/events.jsonl`: one JSON line per thing the
//! supervisor saw or did (a role started, died, hung, was restarted, beat again),
//! stamped with the wall time. The role logs only say that a role was started again;
//! this is what puts kills, hangs, restarts and recovery times on a time line.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// File name in the run directory.
pub const EVENTS: &str = "events.jsonl";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Wall time, seconds since the Unix epoch.
    pub t: f64,
    /// `started`, `died`, `hung`, `restarted`, `recovered`, `gave_up`, `spawn_failed`.
    pub kind: String,
    pub role: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pid: Option<u32>,
    /// For `died`: `killed`, `hung`, `signal N`, `exit N`; otherwise a detail.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    /// For `recovered`: from the death being seen to the new process's first heartbeat.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovery_ms: Option<f64>,
}

pub fn now_unix() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_secs_f64()
}

/// Appends events to `events.jsonl`. Write failures are logged once and otherwise
/// ignored: the log is for the operator, the set must not stop over it.
pub struct EventLog {
    file: Option<std::fs::File>,
    warned: bool,
}

impl EventLog {
    pub fn open(run_dir: &Path) -> EventLog {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(run_dir.join(EVENTS));
        if let Err(e) = &file {
            tracing::warn!("cannot open {}: {e}", run_dir.join(EVENTS).display());
        }
        EventLog {
            file: file.ok(),
            warned: false,
        }
    }

    pub fn push(&mut self, ev: &Event) {
        let Some(f) = self.file.as_mut() else { return };
        let mut line = serde_json::to_string(ev).unwrap_or_default();
        line.push('\n');
        if let Err(e) = f.write_all(line.as_bytes()) {
            if !self.warned {
                self.warned = true;
                tracing::warn!("cannot write the supervisor's event log: {e}");
            }
        }
    }
}

/// Every complete line of `events.jsonl` (none when absent: runs before it).
pub fn read(run_dir: &Path) -> Vec<Event> {
    std::fs::read_to_string(run_dir.join(EVENTS))
        .map(|t| {
            t.lines()
                .filter_map(|l| serde_json::from_str(l).ok())
                .collect()
        })
        .unwrap_or_default()
}
