//! Fault-test hook: lets a test pause a role at a named point of its work, so that
//! the test can SIGKILL it exactly there (kills aimed at the phases of a role).
//!
//! The hooks exist only with this crate's `test-hooks` feature, which only the root
//! package's dev-dependencies turn on (so `cargo test` builds them in, `cargo build`
//! and `cargo install` do not). Without it [`point`] is an empty inline function and
//! nothing of the hook machinery, its variable's name included, is in the binary.
//!
//! `ROVER_TEST_PAUSE=role:point[:n][,role:point[:n]...]` in the environment of `rover up`
//! (inherited by every role). When the process whose `ROVER_ROLE` is `role` reaches
//! [`point`]`(point)` for the `n`-th time (default 1), it creates the marker file
//! `$ROVER_RUN_DIR/hook-<role>-<point>` holding its pid, logs one line and stops
//! there forever (without beating: if the test does not kill it, the supervisor's
//! hang detection does). The marker is created exclusively and never removed, so a
//! hook fires once per run directory: the restarted process goes on.
//!
//! In a test build without the variable, [`point`] is one relaxed atomic load.

use std::path::PathBuf;
#[cfg(feature = "test-hooks")]
use std::sync::atomic::{AtomicU64, Ordering};

/// The environment variable naming the pause points.
pub const ENV: &str = "ROVER_TEST_PAUSE";

#[cfg(feature = "test-hooks")]
struct Hook {
    point: String,
    nth: u64,
    seen: AtomicU64,
}

#[cfg(feature = "test-hooks")]
struct Hooks {
    role: String,
    run_dir: PathBuf,
    hooks: Vec<Hook>,
}

#[cfg(feature = "test-hooks")]
fn hooks() -> Option<&'static Hooks> {
    static HOOKS: std::sync::OnceLock<Option<Hooks>> = std::sync::OnceLock::new();
    HOOKS
        .get_or_init(|| {
            let spec = std::env::var(ENV).ok()?;
            let role = std::env::var("ROVER_ROLE").ok()?;
            let run_dir = PathBuf::from(std::env::var_os("ROVER_RUN_DIR")?);
            let hooks: Vec<Hook> = spec
                .split(',')
                .filter_map(|h| {
                    let mut f = h.trim().split(':');
                    let (r, p) = (f.next()?, f.next()?);
                    let nth = f.next().and_then(|n| n.parse().ok()).unwrap_or(1);
                    (r == role).then(|| Hook {
                        point: p.to_string(),
                        nth,
                        seen: AtomicU64::new(0),
                    })
                })
                .collect();
            (!hooks.is_empty()).then_some(Hooks {
                role,
                run_dir,
                hooks,
            })
        })
        .as_ref()
}

/// The marker file of a hook (what a test waits for).
pub fn marker(run_dir: &std::path::Path, role: &str, point: &str) -> PathBuf {
    run_dir.join(format!("hook-{role}-{point}"))
}

/// A named point of a role's work; pauses there if a test asked for it.
#[cfg(feature = "test-hooks")]
#[inline]
pub fn point(name: &str) {
    if let Some(h) = hooks() {
        pause_if_due(h, name);
    }
}

/// A named point of a role's work (no hooks in this build).
#[cfg(not(feature = "test-hooks"))]
#[inline(always)]
pub fn point(_name: &str) {}

#[cfg(feature = "test-hooks")]
#[cold]
fn pause_if_due(h: &Hooks, name: &str) {
    let Some(hook) = h.hooks.iter().find(|k| k.point == name) else {
        return;
    };
    if hook.seen.fetch_add(1, Ordering::Relaxed) + 1 != hook.nth {
        return;
    }
    let path = marker(&h.run_dir, &h.role, name);
    let Ok(mut f) = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&path)
    else {
        return; // fired already (by a predecessor of this process)
    };
    use std::io::Write;
    // (stderr: this crate does not log; the supervisor puts stderr in the role log)
    let _ = writeln!(
        std::io::stderr(),
        "rover test hook: {} paused at `{name}` (pid {})",
        h.role,
        std::process::id()
    );
    let _ = writeln!(f, "{}", std::process::id());
    let _ = f.sync_all();
    drop(f);
    loop {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}
