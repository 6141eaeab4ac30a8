//! What every process role shares: its command line, its start-up (stop flag,
//! mission, namespace, run directory, node and waiter) and its stop flag.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use super::{create_node, IpcNode, Namespace, Role, TransportError, WaitMode, Waiter};
use rover_model::mission::{Mission, MissionError};
use rover_model::wire::RoleMission;

/// Options common to `rover executive|controller|sim|compiler`.
#[derive(clap::Args, Debug, Clone, PartialEq)]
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
    /// Waiting strategy: block (futex timed wait, default), busy or spin (poll for
    /// `--spin-us`, then block).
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
    /// A file using renewals, aborts, retries or a task graph gives its wire mission
    /// and hash (`rover_model::wire`): what every message and library is checked against.
    pub fn load_mission(&self) -> Result<(Mission, u64), MissionError> {
        let rm = self.load_role_mission()?;
        Ok((rm.wire, rm.hash))
    }

    /// The mission with its extensions and wire mission (`rover_model::wire`).
    pub fn load_role_mission(&self) -> Result<rover_model::wire::RoleMission, MissionError> {
        rover_model::wire::load(self.mission.as_deref())
    }
}

/// What every role sets up before its own work (see [`RoleArgs::start`]).
pub struct RoleStart {
    /// Raised by SIGINT or SIGTERM.
    pub stop: StopFlag,
    /// The mission with its extensions and wire mission.
    pub rm: RoleMission,
    pub ns: Namespace,
}

/// Why a role could not start.
#[derive(Debug, thiserror::Error)]
pub enum RoleStartError {
    #[error("installing signal handlers")]
    Signals(#[source] std::io::Error),
    #[error("loading the mission")]
    Mission(#[source] MissionError),
    #[error(transparent)]
    Namespace(TransportError),
    #[error("creating the run directory {0}")]
    RunDir(String, #[source] std::io::Error),
    #[error("creating the iceoryx2 node")]
    Node(#[source] TransportError),
    #[error("opening the {0}'s wake event")]
    Waiter(&'static str, #[source] TransportError),
}

impl RoleArgs {
    /// The start-up every role shares, in the order it needs it: the stop flag first
    /// (a signal during start-up is not lost), the mission, the namespace, the run
    /// directory.
    pub fn start(&self) -> Result<RoleStart, RoleStartError> {
        let stop = StopFlag::install().map_err(RoleStartError::Signals)?;
        let rm = self.load_role_mission().map_err(RoleStartError::Mission)?;
        let ns = self.namespace().map_err(RoleStartError::Namespace)?;
        std::fs::create_dir_all(&self.run_dir)
            .map_err(|e| RoleStartError::RunDir(self.run_dir.display().to_string(), e))?;
        Ok(RoleStart { stop, rm, ns })
    }
}

impl RoleStart {
    /// The role's iceoryx2 node in namespace `ns` and the waiter of its own wake
    /// event (separate from [`RoleArgs::start`] so that a role can take its locks, the
    /// executive's journal, before it shows up on the transport).
    pub fn open_node(
        role: Role,
        ns: &Namespace,
        args: &RoleArgs,
    ) -> Result<(IpcNode, Waiter), RoleStartError> {
        let node = create_node(role).map_err(RoleStartError::Node)?;
        let waiter = Waiter::open(&node, ns, role, args.wait, args.spin())
            .map_err(|e| RoleStartError::Waiter(role.name(), e))?;
        Ok((node, waiter))
    }
}

/// A role's command line, both ways: the supervisor renders it ([`to_args`]) and the
/// role parses it back (clap, the same derive that reads `rover ROLE ...`), so the two
/// cannot drift apart. Every field is rendered, defaults included, so the command line
/// in a run's `set.json` says everything the role was given.
///
/// [`to_args`]: RoleCommandLine::to_args
pub trait RoleCommandLine: clap::Args {
    /// The arguments as a command line (what follows `rover ROLE`).
    fn to_args(&self) -> Vec<String>;

    /// Parse a command line (what follows `rover ROLE`), as the role does.
    fn from_args<I, T>(args: I) -> Result<Self, clap::Error>
    where
        I: IntoIterator<Item = T>,
        T: Into<std::ffi::OsString> + Clone,
    {
        let cmd = Self::augment_args(clap::Command::new("role").no_binary_name(true));
        Self::from_arg_matches(&cmd.try_get_matches_from(args)?)
    }

    /// The arguments a role gets when none are given (clap's defaults).
    fn defaults() -> Self {
        Self::from_args(std::iter::empty::<std::ffi::OsString>())
            .expect("every role argument has a default or is optional")
    }
}

/// Render `--flag value`.
pub fn push_flag(v: &mut Vec<String>, flag: &str, value: impl std::fmt::Display) {
    v.push(flag.into());
    v.push(value.to_string());
}

/// Render `--flag path` when the path is set.
pub fn push_path(v: &mut Vec<String>, flag: &str, value: &Option<PathBuf>) {
    if let Some(p) = value {
        push_flag(v, flag, p.display());
    }
}

impl RoleCommandLine for RoleArgs {
    fn to_args(&self) -> Vec<String> {
        let mut v = Vec::new();
        push_path(&mut v, "--mission", &self.mission);
        push_flag(&mut v, "--ns", &self.ns);
        push_flag(&mut v, "--run-dir", self.run_dir.display());
        push_flag(&mut v, "--wait", self.wait);
        push_flag(&mut v, "--spin-us", self.spin_us);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn role_args_round_trip() {
        let defaults = RoleArgs::defaults();
        assert_eq!(defaults.mission, None);
        assert_eq!(RoleArgs::from_args(defaults.to_args()).unwrap(), defaults);
        let given = RoleArgs {
            mission: Some("dir with space/m.toml".into()),
            ns: "up-12-34".into(),
            run_dir: "/tmp/run".into(),
            wait: WaitMode::Spin,
            spin_us: 7,
        };
        assert_eq!(RoleArgs::from_args(given.to_args()).unwrap(), given);
        assert!(RoleArgs::from_args(["--wait", "sometimes"]).is_err());
    }
}
