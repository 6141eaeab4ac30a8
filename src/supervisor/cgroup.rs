//! Kernel CPU and memory limits for roles of the set (`rover up --cpu-budget`,
//! `--mem-budget`).
//!
//! A budgeted role runs in a control group of its own, created by the supervisor
//! before anything is started and removed when the set is gone. Each controller is
//! taken from the unified (v2) hierarchy where it is enabled there (`cpu.max`,
//! `memory.max`), else from its v1 hierarchy (`cpu.cfs_quota_us`,
//! `memory.limit_in_bytes`); the groups are made under the group this process is in,
//! so whatever limits the machine already puts on us still hold.
//!
//! A child enters its groups between fork and exec ([`confine`]), so no instruction
//! of a budgeted role, restarted ones included, ever runs outside its limit; if it
//! cannot enter them, its spawn fails (and is retried like any failed spawn).
//!
//! Groups left by a supervisor that was killed (SIGKILL leaves no chance to clean
//! up; its children die with it by their parent-death signal) are swept by the next
//! [`CgroupSet::create`]: their names carry the supervisor's pid.

use std::collections::BTreeMap;
use std::ffi::CString;
use std::io;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Roles a budget may name.
pub const ROLES: [&str; 4] = ["compiler", "controller", "sim", "executive"];

/// Prefix of the groups' directory names: `rover-<supervisor pid>-<n>`.
const PREFIX: &str = "rover-";

/// The shortest CFS quota the kernel accepts, microseconds.
const MIN_QUOTA_US: u64 = 1000;
/// Shortest enforcement period: short enough that a role waking from a throttle
/// (a compiler's publishing loop behind its own solve) waits at most this long.
const MIN_PERIOD_US: u64 = 10_000;
/// Longest period the kernel accepts, microseconds.
const MAX_PERIOD_US: u64 = 1_000_000;
/// The smallest enforceable fraction of a core (shortest quota, longest period).
pub const MIN_FRACTION: f64 = MIN_QUOTA_US as f64 / MAX_PERIOD_US as f64;

/// Why a budget could not be parsed or applied.
#[derive(Debug, thiserror::Error)]
pub enum BudgetError {
    #[error("--{flag}: `{item}` is not ROLE=VALUE")]
    Syntax { flag: &'static str, item: String },
    #[error("--{flag}: unknown role `{role}` (roles: compiler, controller, sim, executive)")]
    UnknownRole { flag: &'static str, role: String },
    #[error("--{flag}: role `{role}` given twice")]
    Duplicate { flag: &'static str, role: String },
    #[error("--cpu-budget: {role}={value}: the fraction of a core must be a number in (0, 1]")]
    Fraction { role: String, value: String },
    #[error("--cpu-budget: {role}={value}: the kernel cannot enforce less than {MIN_FRACTION} of a core (a 1 ms quota per 1 s period)")]
    TooSmall { role: String, value: String },
    #[error("--mem-budget: {role}={value}: the limit must be a whole number of MB, at least 1")]
    Megabytes { role: String, value: String },
    #[error("--{flag}: no usable {controller} controller: {why}")]
    NoController {
        flag: &'static str,
        controller: &'static str,
        why: String,
    },
    #[error("--{flag}: cannot set up the {controller} group {}: {source}", path.display())]
    Setup {
        flag: &'static str,
        controller: &'static str,
        path: PathBuf,
        source: io::Error,
    },
}

/// Budgets per role: CPU as a fraction of one core, memory in MB.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Budgets {
    pub cpu: BTreeMap<String, f64>,
    pub mem: BTreeMap<String, u64>,
}

impl Budgets {
    /// Parse `--cpu-budget` and `--mem-budget` (`ROLE=VALUE,...`; empty or absent:
    /// none).
    pub fn parse(cpu: Option<&str>, mem: Option<&str>) -> Result<Budgets, BudgetError> {
        let mut b = Budgets::default();
        for (role, value) in items("cpu-budget", cpu)? {
            let f: f64 = value.parse().map_err(|_| BudgetError::Fraction {
                role: role.clone(),
                value: value.clone(),
            })?;
            if !(f > 0.0 && f <= 1.0) {
                return Err(BudgetError::Fraction { role, value });
            }
            if f < MIN_FRACTION {
                return Err(BudgetError::TooSmall { role, value });
            }
            if b.cpu.insert(role.clone(), f).is_some() {
                return Err(BudgetError::Duplicate {
                    flag: "cpu-budget",
                    role,
                });
            }
        }
        for (role, value) in items("mem-budget", mem)? {
            let mb: u64 = match value.parse() {
                Ok(mb) if mb >= 1 => mb,
                _ => return Err(BudgetError::Megabytes { role, value }),
            };
            if b.mem.insert(role.clone(), mb).is_some() {
                return Err(BudgetError::Duplicate {
                    flag: "mem-budget",
                    role,
                });
            }
        }
        Ok(b)
    }

    pub fn is_empty(&self) -> bool {
        self.cpu.is_empty() && self.mem.is_empty()
    }
}

fn items(flag: &'static str, s: Option<&str>) -> Result<Vec<(String, String)>, BudgetError> {
    let Some(s) = s else { return Ok(Vec::new()) };
    let mut out = Vec::new();
    for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
        let Some((role, value)) = item.split_once('=') else {
            return Err(BudgetError::Syntax {
                flag,
                item: item.to_string(),
            });
        };
        let (role, value) = (role.trim(), value.trim());
        if !ROLES.contains(&role) {
            return Err(BudgetError::UnknownRole {
                flag,
                role: role.to_string(),
            });
        }
        out.push((role.to_string(), value.to_string()));
    }
    Ok(out)
}

/// The CFS (quota, period) for a fraction of one core: the quota at least the
/// kernel's minimum, the period as short as that allows.
pub fn cfs(fraction: f64) -> (u64, u64) {
    let period =
        ((MIN_QUOTA_US as f64 / fraction).round() as u64).clamp(MIN_PERIOD_US, MAX_PERIOD_US);
    let quota = ((period as f64 * fraction).round() as u64).max(MIN_QUOTA_US);
    (quota, period)
}

/// Which hierarchy serves a controller.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Hierarchy {
    /// The unified hierarchy: groups are made in `base`.
    V2 { base: PathBuf },
    /// The controller's own v1 hierarchy: groups are made in `base`.
    V1 { base: PathBuf },
}

impl Hierarchy {
    fn base(&self) -> &Path {
        match self {
            Hierarchy::V2 { base } | Hierarchy::V1 { base } => base,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Hierarchy::V2 { .. } => "v2",
            Hierarchy::V1 { .. } => "v1",
        }
    }
}

/// One line of `/proc/self/mountinfo` that mounts a cgroup hierarchy.
#[derive(Debug, Clone)]
struct Mount {
    /// The mount's root inside the hierarchy.
    root: String,
    point: PathBuf,
    v2: bool,
    /// v1: the controllers of the hierarchy (from the super options).
    controllers: Vec<String>,
}

fn mounts() -> Vec<Mount> {
    let text = std::fs::read_to_string("/proc/self/mountinfo").unwrap_or_default();
    text.lines()
        .filter_map(|l| {
            let (pre, post) = l.split_once(" - ")?;
            let pre: Vec<&str> = pre.split(' ').collect();
            let post: Vec<&str> = post.split(' ').collect();
            let fstype = *post.first()?;
            let (v2, controllers) = match fstype {
                "cgroup2" => (true, Vec::new()),
                "cgroup" => (false, post.get(2)?.split(',').map(str::to_string).collect()),
                _ => return None,
            };
            Some(Mount {
                root: pre.get(3)?.to_string(),
                point: PathBuf::from(pre.get(4)?),
                v2,
                controllers,
            })
        })
        .collect()
}

/// This process's group path in each hierarchy, from `/proc/self/cgroup`: (v2 path,
/// v1 paths by controller).
fn own_groups() -> (Option<String>, BTreeMap<String, String>) {
    let text = std::fs::read_to_string("/proc/self/cgroup").unwrap_or_default();
    let mut v2 = None;
    let mut v1 = BTreeMap::new();
    for l in text.lines() {
        let mut f = l.splitn(3, ':');
        let (Some(_), Some(ctrls), Some(path)) = (f.next(), f.next(), f.next()) else {
            continue;
        };
        if ctrls.is_empty() {
            v2 = Some(path.to_string());
        } else {
            for c in ctrls.split(',') {
                v1.insert(c.to_string(), path.to_string());
            }
        }
    }
    (v2, v1)
}

/// The directory of group `path` under a mount whose root is `root`.
fn under(m: &Mount, path: &str) -> PathBuf {
    let rel = path
        .strip_prefix(m.root.trim_end_matches('/'))
        .unwrap_or(path)
        .trim_start_matches('/');
    if rel.is_empty() {
        m.point.clone()
    } else {
        m.point.join(rel)
    }
}

/// Find the hierarchy for `controller` (`cpu` or `memory`): v2 where the controller
/// is available to our group and can be enabled for its children, else v1.
pub fn find(controller: &'static str) -> Result<Hierarchy, String> {
    let ms = mounts();
    let (own_v2, own_v1) = own_groups();
    let mut why = Vec::new();
    if let (Some(m), Some(path)) = (ms.iter().find(|m| m.v2), own_v2.as_deref()) {
        let base = under(m, path);
        match v2_enable(&base, controller) {
            Ok(()) => return Ok(Hierarchy::V2 { base }),
            Err(e) => why.push(format!("v2 at {}: {e}", base.display())),
        }
    } else {
        why.push("no cgroup v2 hierarchy mounted".into());
    }
    match ms
        .iter()
        .find(|m| !m.v2 && m.controllers.iter().any(|c| c == controller))
    {
        Some(m) => {
            let base = own_v1
                .get(controller)
                .map(|p| under(m, p))
                .unwrap_or_else(|| m.point.clone());
            let file = match controller {
                "cpu" => "cpu.cfs_quota_us",
                _ => "memory.limit_in_bytes",
            };
            if !base.join(file).exists() {
                why.push(format!("v1 at {}: no {file}", base.display()));
            } else if !writable_dir(&base) {
                why.push(format!(
                    "v1 at {}: cannot create groups there",
                    base.display()
                ));
            } else {
                return Ok(Hierarchy::V1 { base });
            }
        }
        None => why.push(format!("no cgroup v1 {controller} hierarchy mounted")),
    }
    Err(why.join("; "))
}

fn writable_dir(p: &Path) -> bool {
    let c = match CString::new(p.as_os_str().as_bytes()) {
        Ok(c) => c,
        Err(_) => return false,
    };
    // SAFETY: access(2) reads the NUL-terminated path and touches nothing else.
    unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) == 0 }
}

/// v2: `controller` must be in our group's `cgroup.controllers`; then it is enabled
/// for our children (`cgroup.subtree_control`), which the kernel refuses in a
/// non-root group that holds processes itself.
fn v2_enable(base: &Path, controller: &str) -> Result<(), String> {
    let avail = std::fs::read_to_string(base.join("cgroup.controllers"))
        .map_err(|e| format!("cannot read cgroup.controllers: {e}"))?;
    if !avail.split_whitespace().any(|c| c == controller) {
        return Err(format!("the {controller} controller is not enabled there"));
    }
    let sub = base.join("cgroup.subtree_control");
    let on = std::fs::read_to_string(&sub).unwrap_or_default();
    if on.split_whitespace().any(|c| c == controller) {
        return Ok(());
    }
    std::fs::write(&sub, format!("+{controller}"))
        .map_err(|e| format!("cannot enable {controller} for child groups: {e}"))
}

/// The groups of one set. Dropping it removes them (the set's processes must be gone
/// by then: the supervisor is stopped or dropped first).
#[derive(Debug)]
pub struct CgroupSet {
    run_dir: PathBuf,
    /// Group directories, deepest first (removal order).
    dirs: Vec<PathBuf>,
    /// What is in force, per role (for the summary and the logs).
    pub budgets: Budgets,
    /// Hierarchy of each controller used.
    pub hierarchies: BTreeMap<&'static str, Hierarchy>,
}

struct Entry {
    run_dir: PathBuf,
    role: String,
    procs: Arc<Vec<CString>>,
    /// The role's CPU budget, a fraction of one core.
    cpu: Option<f64>,
}

/// The groups each budgeted role of each live set enters, looked up by [`confine`].
static REGISTRY: Mutex<Vec<Entry>> = Mutex::new(Vec::new());

impl CgroupSet {
    /// Find the controllers, sweep groups left by dead supervisors, create one group
    /// per budgeted role with its limits, and register them for [`confine`]. On any
    /// error nothing is left behind.
    pub fn create(run_dir: &Path, budgets: &Budgets) -> Result<CgroupSet, BudgetError> {
        let mut set = CgroupSet {
            run_dir: run_dir.to_path_buf(),
            dirs: Vec::new(),
            budgets: budgets.clone(),
            hierarchies: BTreeMap::new(),
        };
        if budgets.is_empty() {
            return Ok(set);
        }
        let mut wanted: Vec<(&'static str, &'static str)> = Vec::new();
        if !budgets.cpu.is_empty() {
            wanted.push(("cpu-budget", "cpu"));
        }
        if !budgets.mem.is_empty() {
            wanted.push(("mem-budget", "memory"));
        }
        for (flag, controller) in wanted {
            let h = find(controller).map_err(|why| BudgetError::NoController {
                flag,
                controller,
                why,
            })?;
            sweep(h.base());
            set.hierarchies.insert(controller, h);
        }
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let name = format!(
            "{PREFIX}{}-{}",
            std::process::id(),
            NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
        );
        let mut procs: BTreeMap<String, Vec<CString>> = BTreeMap::new();
        for (controller, h) in set.hierarchies.clone() {
            let flag = if controller == "cpu" {
                "cpu-budget"
            } else {
                "mem-budget"
            };
            let top = h.base().join(&name);
            let err = |path: &Path, source: io::Error| BudgetError::Setup {
                flag,
                controller,
                path: path.to_path_buf(),
                source,
            };
            mkdir(&top).map_err(|e| err(&top, e))?;
            set.dirs.insert(0, top.clone());
            if let Hierarchy::V2 { .. } = h {
                // Children of our group get the controller; ours must pass it on.
                std::fs::write(top.join("cgroup.subtree_control"), format!("+{controller}"))
                    .map_err(|e| err(&top, e))?;
            }
            let roles: Vec<String> = if controller == "cpu" {
                budgets.cpu.keys().cloned().collect()
            } else {
                budgets.mem.keys().cloned().collect()
            };
            for role in roles {
                let dir = top.join(&role);
                mkdir(&dir).map_err(|e| err(&dir, e))?;
                set.dirs.insert(0, dir.clone());
                let limits = if controller == "cpu" {
                    cpu_limits(&h, budgets.cpu[&role])
                } else {
                    mem_limits(&h, budgets.mem[&role])
                };
                for (file, value, required) in limits {
                    let path = dir.join(file);
                    if let Err(e) = std::fs::write(&path, &value) {
                        if required {
                            return Err(err(&path, e));
                        }
                    }
                }
                let procs_file = CString::new(dir.join("cgroup.procs").as_os_str().as_bytes())
                    .map_err(|_| err(&dir, io::Error::from(io::ErrorKind::InvalidInput)))?;
                procs.entry(role.clone()).or_default().push(procs_file);
                tracing::info!(
                    role,
                    "{controller} limit in force ({} group {})",
                    h.name(),
                    dir.display()
                );
            }
        }
        let mut reg = REGISTRY.lock().unwrap_or_else(|p| p.into_inner());
        reg.retain(|e| e.run_dir != set.run_dir);
        for (role, files) in procs {
            reg.push(Entry {
                run_dir: set.run_dir.clone(),
                cpu: budgets.cpu.get(&role).copied(),
                role,
                procs: Arc::new(files),
            });
        }
        Ok(set)
    }

    /// Peak memory use of each memory-budgeted role's group so far, bytes (all its
    /// processes, restarted ones included; page cache counted, as the limit does).
    pub fn memory_peaks(&self) -> BTreeMap<String, u64> {
        let mut out = BTreeMap::new();
        let Some(h) = self.hierarchies.get("memory") else {
            return out;
        };
        let file = match h {
            Hierarchy::V2 { .. } => "memory.peak",
            Hierarchy::V1 { .. } => "memory.max_usage_in_bytes",
        };
        for d in &self.dirs {
            let Some(role) = d.file_name().and_then(|n| n.to_str()) else {
                continue;
            };
            if !d.starts_with(h.base()) || !ROLES.contains(&role) {
                continue;
            }
            if let Some(v) = std::fs::read_to_string(d.join(file))
                .ok()
                .and_then(|s| s.trim().parse().ok())
            {
                out.insert(role.to_string(), v);
            }
        }
        out
    }
}

impl Drop for CgroupSet {
    fn drop(&mut self) {
        REGISTRY
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .retain(|e| e.run_dir != self.run_dir);
        for d in &self.dirs {
            remove_children(d);
            if let Err(e) = rmdir_retry(d, Duration::from_secs(2)) {
                tracing::warn!("cannot remove the group {}: {e}", d.display());
            }
        }
    }
}

fn cpu_limits(h: &Hierarchy, f: f64) -> Vec<(&'static str, String, bool)> {
    let (quota, period) = cfs(f);
    match h {
        Hierarchy::V2 { .. } => vec![("cpu.max", format!("{quota} {period}"), true)],
        Hierarchy::V1 { .. } => vec![
            ("cpu.cfs_period_us", period.to_string(), true),
            ("cpu.cfs_quota_us", quota.to_string(), true),
        ],
    }
}

fn mem_limits(h: &Hierarchy, mb: u64) -> Vec<(&'static str, String, bool)> {
    let bytes = (mb << 20).to_string();
    match h {
        Hierarchy::V2 { .. } => vec![
            ("memory.max", bytes, true),
            // No swapping past the limit where swap is accounted.
            ("memory.swap.max", "0".into(), false),
        ],
        Hierarchy::V1 { .. } => vec![
            ("memory.limit_in_bytes", bytes.clone(), true),
            ("memory.memsw.limit_in_bytes", bytes, false),
        ],
    }
}

fn mkdir(p: &Path) -> io::Result<()> {
    match std::fs::create_dir(p) {
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => Ok(()),
        r => r,
    }
}

/// Remove an empty group; the kernel may still count a just-reaped process for a
/// moment (EBUSY), so retry briefly.
fn rmdir_retry(p: &Path, patience: Duration) -> io::Result<()> {
    let start = Instant::now();
    loop {
        match std::fs::remove_dir(p) {
            Ok(()) => return Ok(()),
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
            Err(e) if start.elapsed() < patience && e.raw_os_error() == Some(libc::EBUSY) => {
                std::thread::sleep(Duration::from_millis(10))
            }
            Err(e) => return Err(e),
        }
    }
}

/// Remove the groups a role made inside its own (the compiler's exact solve has one,
/// see the compiler's `solve_group`): a group with children cannot be removed.
fn remove_children(dir: &Path) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            let sub = e.path();
            remove_children(&sub);
            if let Err(e) = rmdir_retry(&sub, Duration::from_secs(2)) {
                tracing::warn!("cannot remove the group {}: {e}", sub.display());
            }
        }
    }
}

/// Remove the groups of supervisors that no longer run (killed before they could).
fn sweep(base: &Path) {
    let Ok(rd) = std::fs::read_dir(base) else {
        return;
    };
    for e in rd.flatten() {
        let name = e.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix(PREFIX))
            .and_then(|n| n.split('-').next())
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if pid == std::process::id() || super::sys::alive(pid) {
            continue;
        }
        let top = e.path();
        let subs: Vec<PathBuf> = std::fs::read_dir(&top)
            .map(|rd| {
                rd.flatten()
                    .filter(|s| s.file_type().is_ok_and(|t| t.is_dir()))
                    .map(|s| s.path())
                    .collect()
            })
            .unwrap_or_default();
        let mut ok = true;
        for s in subs {
            remove_children(&s);
            ok &= std::fs::remove_dir(&s).is_ok();
        }
        if ok && std::fs::remove_dir(&top).is_ok() {
            tracing::info!("removed the groups {} of a dead supervisor", top.display());
        }
    }
}

/// Below this CPU budget a role's hang deadline grows (see [`hang_scale`]).
const HANG_FULL_FRACTION: f64 = 0.1;

/// How much longer than the set's hang deadline a role of the set in `run_dir` may
/// go without a heartbeat: 1 without a CPU budget or with at least
/// [`HANG_FULL_FRACTION`] of a core, else in inverse proportion to its budget. The
/// deadline is wall time, but a role at 0.005 of a core gets 15 ms of CPU in 3 s, less
/// than one of a compiler's OC re-estimates on a large mission: taken for hung, it
/// was killed in the middle of its work and restarted into the same starvation.
pub fn hang_scale(run_dir: &Path, role: &str) -> f64 {
    let reg = REGISTRY.lock().unwrap_or_else(|p| p.into_inner());
    reg.iter()
        .find(|e| e.run_dir == run_dir && e.role == role)
        .and_then(|e| e.cpu)
        .map_or(1.0, |f| (HANG_FULL_FRACTION / f).max(1.0))
}

/// Called where a role's process is spawned: if the role of the set in `run_dir` has
/// a budget, the child enters its groups before it execs.
pub fn confine(cmd: &mut Command, run_dir: &Path, role: &str) {
    let procs = {
        let reg = REGISTRY.lock().unwrap_or_else(|p| p.into_inner());
        match reg.iter().find(|e| e.run_dir == run_dir && e.role == role) {
            Some(e) => Arc::clone(&e.procs),
            None => return,
        }
    };
    // SAFETY: the closure runs between fork and exec. It makes only async-signal-safe
    // calls (getpid, open, write, close), formats the pid into a stack buffer and
    // reads the paths prepared (and kept alive by the Arc) before the fork; it
    // allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            for path in procs.iter() {
                enter(path)?;
            }
            Ok(())
        });
    }
}

/// Write our pid into a group's `cgroup.procs`. Runs in the forked child.
fn enter(procs: &CString) -> io::Result<()> {
    // SAFETY: getpid(2) has no arguments.
    let pid = unsafe { libc::getpid() };
    let mut buf = [0u8; 24];
    let mut n = buf.len();
    let mut v = pid as u64;
    loop {
        n -= 1;
        buf[n] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    // SAFETY: `procs` is a NUL-terminated path; open(2) reads it only.
    let fd = unsafe { libc::open(procs.as_ptr(), libc::O_WRONLY | libc::O_CLOEXEC) };
    if fd < 0 {
        return Err(io::Error::last_os_error());
    }
    let digits = &buf[n..];
    // SAFETY: writes `digits.len()` bytes from a live stack buffer to our own fd.
    let w = unsafe { libc::write(fd, digits.as_ptr().cast(), digits.len()) };
    let err = (w != digits.len() as isize).then(io::Error::last_os_error);
    // SAFETY: closes the fd opened above.
    unsafe { libc::close(fd) };
    match err {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_budgets_and_refuses_bad_ones() {
        let b = Budgets::parse(Some("compiler=0.02, controller=1"), Some("compiler=200")).unwrap();
        assert_eq!(b.cpu["compiler"], 0.02);
        assert_eq!(b.cpu["controller"], 1.0);
        assert_eq!(b.mem["compiler"], 200);
        for bad in [
            "pilot=0.5",
            "compiler=0",
            "compiler=1.5",
            "compiler=-0.1",
            "compiler=x",
            "compiler",
            "compiler=0.1,compiler=0.2",
            "compiler=NaN",
            "compiler=0.0005",
        ] {
            assert!(Budgets::parse(Some(bad), None).is_err(), "{bad}");
        }
        for bad in ["compiler=0", "compiler=1.5", "sim=-3", "nav=10"] {
            assert!(Budgets::parse(None, Some(bad)).is_err(), "{bad}");
        }
        assert!(Budgets::parse(Some(""), None).unwrap().is_empty());
    }

    #[test]
    fn a_starved_role_gets_a_longer_hang_deadline() {
        let dir = PathBuf::from("/nonexistent/rover-hang-scale-test");
        {
            let mut reg = REGISTRY.lock().unwrap();
            for (role, cpu) in [
                ("compiler", Some(0.005)),
                ("sim", Some(0.5)),
                ("controller", None),
            ] {
                reg.push(Entry {
                    run_dir: dir.clone(),
                    role: role.into(),
                    procs: Arc::new(Vec::new()),
                    cpu,
                });
            }
        }
        assert_eq!(hang_scale(&dir, "compiler"), 20.0);
        assert_eq!(hang_scale(&dir, "sim"), 1.0);
        assert_eq!(hang_scale(&dir, "controller"), 1.0);
        assert_eq!(hang_scale(&dir, "executive"), 1.0);
        REGISTRY.lock().unwrap().retain(|e| e.run_dir != dir);
    }

    #[test]
    fn cfs_quota_keeps_the_fraction_and_the_kernel_minimum() {
        for f in [1.0, 0.5, 0.1, 0.05, 0.02, 0.005, MIN_FRACTION] {
            let (q, p) = cfs(f);
            assert!(q >= MIN_QUOTA_US && (MIN_PERIOD_US..=MAX_PERIOD_US).contains(&p));
            assert!(((q as f64 / p as f64) - f).abs() / f < 0.01, "{f}: {q}/{p}");
        }
        assert_eq!(cfs(0.005), (1000, 200_000));
        assert_eq!(cfs(1.0), (10_000, 10_000));
    }

    #[test]
    fn group_paths_follow_the_mount_root() {
        let m = Mount {
            root: "/".into(),
            point: "/sys/fs/cgroup/memory".into(),
            v2: false,
            controllers: vec!["memory".into()],
        };
        assert_eq!(
            under(&m, "/a/b"),
            PathBuf::from("/sys/fs/cgroup/memory/a/b")
        );
        assert_eq!(under(&m, "/"), PathBuf::from("/sys/fs/cgroup/memory"));
        let nested = Mount {
            root: "/a".into(),
            ..m
        };
        assert_eq!(
            under(&nested, "/a/b"),
            PathBuf::from("/sys/fs/cgroup/memory/b")
        );
    }
}
