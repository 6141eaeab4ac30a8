//! What every process role shares on its command line, and its stop flag.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use super::{Namespace, TransportError, WaitMode};
use crate::mission::{Mission, MissionError};

/// Options common to `rover executive|controller|sim|compiler`.
#[derive(clap::Args, Debug, Clone)]
pub struct RoleArgs {
    /// Mission file; the embedded default mission when absent.
    #[arg(long)]
    pub mission: Option<PathBuf>,
    /// Namespace of the process set (service names are `rover/<ns>/...`).
    #[arg(long, default_value = "default")]
    pub ns: String,
    /// Run directory (journal, library store, logs).
    #[arg(long, default_value = ".")]
    pub run_dir: PathBuf,
    /// Waiting strategy: block (futex timed wait, default), busy, spin (then block).
    #[arg(long, default_value = "block")]
    pub wait: WaitMode,
    /// Spin budget of `--wait spin`, microseconds.
    #[arg(long, default_value_t = 50)]
    pub spin_us: u64,
}

impl RoleArgs {
    pub fn namespace(&self) -> Result<Namespace, TransportError> {
        Namespace::new(&self.ns)
    }

    pub fn spin(&self) -> Duration {
        Duration::from_micros(self.spin_us)
    }

    /// Load the mission (file or embedded default) and its model hash.
    /// An extended file (issue 8) gives its wire mission and hash (`crate::ext_wire`):
    /// what every message and library is checked against.
    pub fn load_mission(&self) -> Result<(Mission, u64), MissionError> {
        let rm = self.load_role_mission()?;
        Ok((rm.wire, rm.hash))
    }

    /// The mission with its extensions and wire mission (`crate::ext_wire`).
    pub fn load_role_mission(&self) -> Result<crate::ext_wire::RoleMission, MissionError> {
        crate::ext_wire::load(self.mission.as_deref())
    }

    /// The arguments as a command line (for the supervisor).
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec![
            "--ns".into(),
            self.ns.clone(),
            "--run-dir".into(),
            self.run_dir.display().to_string(),
            "--wait".into(),
            self.wait.to_string(),
            "--spin-us".into(),
            self.spin_us.to_string(),
        ];
        if let Some(m) = &self.mission {
            v.push("--mission".into());
            v.push(m.display().to_string());
        }
        v
    }
}

/// A flag raised by SIGINT or SIGTERM. The signal also interrupts a blocking wait
/// (the futex wait returns EINTR), so the main loop sees it at once.
#[derive(Debug, Clone)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    pub fn install() -> std::io::Result<StopFlag> {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, Arc::clone(&flag))?;
        }
        Ok(StopFlag(flag))
    }

    pub fn stopped(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}
