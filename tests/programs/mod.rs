//! Shared helpers of the fault-injection tests (`mod programs;` in tests/fault_*.rs).
//!
//! The purpose-made fault programs themselves are hidden roles of the rover binary
//! (`rover fault-crash | fault-hang | fault-sleep | supervise-test`, see
//! src/supervisor/test_roles.rs), since tests can only spawn CARGO_BIN_EXE_rover.
//! Here: spawning them, reading a supervisor's JSON event stream, scanning /proc for
//! leftover processes, sending signals.
#![allow(dead_code)]

pub mod journal_check;
pub mod up;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use serde_json::Value;

/// The rover binary under test.
pub fn rover() -> &'static str {
    env!("CARGO_BIN_EXE_rover")
}

/// A fresh directory, removed on drop (kept when the test panics, for the logs).
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        static N: AtomicU64 = AtomicU64::new(0);
        let p = std::env::temp_dir().join(format!(
            "rover-fault-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        } else {
            eprintln!("keeping {} for inspection", self.0.display());
        }
    }
}

/// Send a signal with kill(1) (no unsafe in tests).
pub fn signal(pid: u32, sig: &str) {
    let _ = Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(pid.to_string())
        .stderr(Stdio::null())
        .status();
}

fn environ_has(pid: u32, key: &str, value: &str) -> bool {
    let Ok(env) = std::fs::read(format!("/proc/{pid}/environ")) else {
        return false;
    };
    let want = format!("{key}={value}");
    env.split(|&b| b == 0).any(|kv| kv == want.as_bytes())
}

fn is_zombie(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit_once(')')
                .map(|(_, rest)| rest.trim_start().starts_with('Z'))
        })
        .unwrap_or(true)
}

/// Live (non-zombie) processes whose environment has `key=value`.
pub fn processes_with_env(key: &str, value: &str) -> Vec<u32> {
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        if environ_has(pid, key, value) && !is_zombie(pid) {
            out.push(pid);
        }
    }
    out
}

/// The processes a supervisor started for `run_dir` (they carry ROVER_RUN_DIR).
pub fn set_members(run_dir: &Path) -> Vec<u32> {
    processes_with_env("ROVER_RUN_DIR", &run_dir.display().to_string())
}

/// Wait until `f` holds, or the deadline passes; returns whether it held.
pub fn wait_until(deadline: Duration, mut f: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + deadline;
    loop {
        if f() {
            return true;
        }
        if Instant::now() >= end {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

pub fn pid_alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists() && !is_zombie(pid)
}

/// `rover supervise-test ...` with its JSON event stream.
pub struct Supervised {
    pub child: Child,
    pub run_dir: PathBuf,
    events: Receiver<Value>,
    pub seen: Vec<Value>,
}

impl Supervised {
    /// `roles`: e.g. `["fault-crash --code 3"]`; `flags`: extra supervise-test flags.
    pub fn start(run_dir: &Path, roles: &[&str], flags: &[&str]) -> Supervised {
        Supervised::start_env(run_dir, roles, flags, &[])
    }

    pub fn start_env(
        run_dir: &Path,
        roles: &[&str],
        flags: &[&str],
        env: &[(&str, &str)],
    ) -> Supervised {
        let mut cmd = Command::new(rover());
        cmd.arg("supervise-test").arg("--run-dir").arg(run_dir);
        for r in roles {
            cmd.arg("--role").arg(r);
        }
        cmd.args(flags)
            .stdout(Stdio::piped())
            .stderr(
                std::fs::File::create(run_dir.join("supervise-test.stderr"))
                    .map(Stdio::from)
                    .unwrap_or(Stdio::null()),
            )
            .envs(env.iter().copied());
        let mut child = cmd.spawn().expect("spawn rover supervise-test");
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if let Ok(v) = serde_json::from_str::<Value>(&line) {
                    if tx.send(v).is_err() {
                        break;
                    }
                }
            }
        });
        let mut s = Supervised {
            child,
            run_dir: run_dir.to_path_buf(),
            events: rx,
            seen: Vec::new(),
        };
        s.wait_event(Duration::from_secs(30), |e| e["event"] == "started")
            .expect("supervise-test did not start");
        s
    }

    /// Wait for the next event satisfying `pred` (events before it are kept in `seen`).
    pub fn wait_event(
        &mut self,
        deadline: Duration,
        pred: impl Fn(&Value) -> bool,
    ) -> Option<Value> {
        let end = Instant::now() + deadline;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            match self.events.recv_timeout(left) {
                Ok(v) => {
                    self.seen.push(v.clone());
                    if pred(&v) {
                        return Some(v);
                    }
                }
                Err(RecvTimeoutError::Timeout) | Err(RecvTimeoutError::Disconnected) => {
                    return None
                }
            }
        }
    }

    /// Events seen so far of kind `kind`.
    pub fn count(&self, kind: &str) -> usize {
        self.seen.iter().filter(|e| e["event"] == kind).count()
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGTERM the supervisor, then read up to its "stopped" event; returns the summary.
    pub fn stop(&mut self) -> Value {
        signal(self.pid(), "TERM");
        let summary = self
            .wait_event(Duration::from_secs(30), |e| e["event"] == "summary")
            .expect("no summary from supervise-test");
        self.wait_event(Duration::from_secs(30), |e| e["event"] == "stopped")
            .expect("supervise-test did not stop");
        let status = self.child.wait().unwrap();
        assert!(status.success(), "supervise-test exited with {status}");
        summary
    }
}

impl Drop for Supervised {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        for pid in set_members(&self.run_dir) {
            signal(pid, "KILL");
        }
    }
}
