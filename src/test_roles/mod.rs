//! Tiny purpose-made programs for the fault tests (hidden subcommands of `rover`):
//! integration tests can only spawn the rover binary, so the misbehaving processes
//! are roles of it. They exist only in the test build (`cfg(test_hooks)`, see
//! `build.rs`): the binary `cargo build` makes cannot crash, hang or forge on purpose.
//!
//! - `rover fault-crash`: beats, then exits with `--code` after `--after-ms`
//!   (optionally only for the first `--times` starts, counted in `--count-file`).
//! - `rover fault-hang`: beats for `--after-ms`, then its main loop spins or sleeps
//!   forever without beating.
//! - `rover fault-sleep`: beats until SIGTERM, then exits 0 (`--ignore-term`: never).
//! - `rover supervise-test`: a supervisor of such roles that prints its events as JSON
//!   lines on stdout (tests read them), until SIGTERM/SIGINT or `--for-ms`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use rover_model::heartbeat;

use crate::supervisor::{RestartPolicy, RoleSpec, Supervisor, SupervisorEvent};

mod inject;

#[derive(clap::Subcommand, Debug)]
pub enum FaultCommand {
    #[command(hide = true, name = "fault-crash")]
    FaultCrash(CrashArgs),
    #[command(hide = true, name = "fault-hang")]
    FaultHang(HangArgs),
    #[command(hide = true, name = "fault-sleep")]
    FaultSleep(SleepArgs),
    #[command(hide = true, name = "supervise-test")]
    SuperviseTest(SuperviseArgs),
    #[command(hide = true, name = "fault-inject")]
    FaultInject(inject::InjectArgs),
}

#[derive(clap::Args, Debug)]
pub struct CrashArgs {
    #[arg(long, default_value_t = 50)]
    after_ms: u64,
    #[arg(long, default_value_t = 3)]
    code: u8,
    /// Crash only on the first N starts (then sleep like fault-sleep).
    #[arg(long)]
    times: Option<u64>,
    /// File counting the starts (required with --times).
    #[arg(long)]
    count_file: Option<PathBuf>,
    /// Die by SIGABRT instead of exiting.
    #[arg(long)]
    abort: bool,
    /// Never beat: die before reaching a main loop (like a role that cannot open
    /// its services).
    #[arg(long)]
    silent: bool,
}

#[derive(clap::Args, Debug)]
pub struct HangArgs {
    #[arg(long, default_value_t = 100)]
    after_ms: u64,
    /// `spin` (busy endless loop) or `sleep` (blocked forever).
    #[arg(long, default_value = "spin")]
    mode: String,
}

#[derive(clap::Args, Debug)]
pub struct SleepArgs {
    /// Ignore SIGTERM (only SIGKILL ends it).
    #[arg(long)]
    ignore_term: bool,
    /// After --quiet-after-ms, announce `quiet_for(quiet_ms)` and stay silent that long.
    #[arg(long)]
    quiet_ms: Option<u64>,
    #[arg(long, default_value_t = 100)]
    quiet_after_ms: u64,
    /// Hold an iceoryx2 node of this name (to test the cleanup of dead nodes).
    #[arg(long)]
    node: Option<String>,
}

#[derive(clap::Args, Debug)]
pub struct SuperviseArgs {
    #[arg(long)]
    run_dir: PathBuf,
    /// A role and its arguments, whitespace separated, e.g. "fault-crash --code 3".
    #[arg(long = "role", required = true)]
    roles: Vec<String>,
    #[arg(long, default_value_t = 10)]
    initial_backoff_ms: u64,
    #[arg(long, default_value_t = 1000)]
    max_backoff_ms: u64,
    #[arg(long, default_value_t = 500)]
    stable_after_ms: u64,
    #[arg(long, default_value_t = 10)]
    budget: u32,
    #[arg(long, default_value_t = 10_000)]
    window_ms: u64,
    /// 0 disables hang detection.
    #[arg(long, default_value_t = 1000)]
    hang_deadline_ms: u64,
    #[arg(long, default_value_t = 1000)]
    grace_ms: u64,
    /// Stop by itself after this long (default: only on a signal).
    #[arg(long)]
    for_ms: Option<u64>,
}

pub fn run(cmd: FaultCommand) -> anyhow::Result<ExitCode> {
    let name = match &cmd {
        FaultCommand::FaultCrash(_) => "fault-crash",
        FaultCommand::FaultHang(_) => "fault-hang",
        FaultCommand::FaultSleep(_) => "fault-sleep",
        FaultCommand::SuperviseTest(_) => "supervise-test",
        FaultCommand::FaultInject(_) => "fault-inject",
    };
    crate::logging::init(name);
    match cmd {
        FaultCommand::FaultCrash(a) => {
            crate::supervisor::watch_parent();
            crash(a)
        }
        FaultCommand::FaultHang(a) => {
            crate::supervisor::watch_parent();
            hang(a)
        }
        FaultCommand::FaultSleep(a) => {
            crate::supervisor::watch_parent();
            sleep(a)
        }
        FaultCommand::SuperviseTest(a) => supervise(a),
        FaultCommand::FaultInject(a) => inject::run(a),
    }
}

fn beat_for(d: Duration) {
    let until = Instant::now() + d;
    while Instant::now() < until {
        heartbeat::beat();
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn term_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, Arc::clone(&flag)).context("signal handler")?;
    }
    Ok(flag)
}

fn crash(a: CrashArgs) -> anyhow::Result<ExitCode> {
    if let Some(times) = a.times {
        let file = a
            .count_file
            .as_ref()
            .context("--times needs --count-file")?;
        let starts = std::fs::read_to_string(file)
            .ok()
            .and_then(|s| s.trim().parse::<u64>().ok())
            .unwrap_or(0)
            + 1;
        std::fs::write(file, starts.to_string()).context("count file")?;
        if starts > times {
            tracing::info!("start {starts} > {times}: behaving");
            return sleep(SleepArgs {
                ignore_term: false,
                quiet_ms: None,
                quiet_after_ms: 0,
                node: None,
            });
        }
    }
    if a.silent {
        std::thread::sleep(Duration::from_millis(a.after_ms));
    } else {
        beat_for(Duration::from_millis(a.after_ms));
    }
    tracing::info!("crashing now (code {})", a.code);
    if a.abort {
        std::process::abort();
    }
    Ok(ExitCode::from(a.code))
}

fn hang(a: HangArgs) -> anyhow::Result<ExitCode> {
    beat_for(Duration::from_millis(a.after_ms));
    tracing::info!("hanging now ({})", a.mode);
    let mut x: u64 = 0;
    loop {
        if a.mode == "sleep" {
            std::thread::sleep(Duration::from_secs(3600));
        } else {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    }
}

fn sleep(a: SleepArgs) -> anyhow::Result<ExitCode> {
    let stop = if a.ignore_term {
        for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
            // A handler that does nothing: the signal is ignored.
            signal_hook::flag::register(sig, Arc::new(AtomicBool::new(false)))
                .context("signal handler")?;
        }
        Arc::new(AtomicBool::new(false))
    } else {
        term_flag()?
    };
    let _node = match &a.node {
        Some(name) => {
            let node = rover_transport::create_named_node(name)?;
            tracing::info!("holding iceoryx2 node {}", node.id());
            Some(node)
        }
        None => None,
    };
    let started = Instant::now();
    let mut quiet_done = a.quiet_ms.is_none();
    while !stop.load(Ordering::Relaxed) {
        heartbeat::beat();
        if !quiet_done && started.elapsed() >= Duration::from_millis(a.quiet_after_ms) {
            let q = Duration::from_millis(a.quiet_ms.unwrap_or(0));
            tracing::info!("announcing quiet for {q:?}");
            heartbeat::quiet_for(q);
            std::thread::sleep(q);
            quiet_done = true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    tracing::info!("stopping on request");
    Ok(ExitCode::SUCCESS)
}

fn event_json(e: &SupervisorEvent) -> serde_json::Value {
    use serde_json::json;
    match e {
        SupervisorEvent::Exited {
            role,
            pid,
            status,
            cause,
            uptime,
        } => json!({"event": "exited", "role": role, "pid": pid, "status": status.to_string(),
                    "cause": format!("{cause:?}"), "uptime_ms": uptime.as_millis() as u64}),
        SupervisorEvent::HangDetected {
            role,
            pid,
            silent_for,
        } => json!({"event": "hang", "role": role, "pid": pid,
                    "silent_ms": silent_for.as_millis() as u64}),
        SupervisorEvent::Restarted {
            role,
            pid,
            attempt,
            after,
        } => json!({"event": "restarted", "role": role, "pid": pid, "attempt": attempt,
                    "after_ms": after.as_millis() as u64}),
        SupervisorEvent::SpawnFailed { role, error } => {
            json!({"event": "spawn_failed", "role": role, "error": error})
        }
        SupervisorEvent::GaveUp {
            role,
            failures,
            window,
        } => json!({"event": "gave_up", "role": role, "failures": failures,
                    "window_ms": window.as_millis() as u64}),
    }
}

fn supervise(a: SuperviseArgs) -> anyhow::Result<ExitCode> {
    use std::io::Write;
    let stop = crate::supervisor::install_signal_handlers();
    let roles = a
        .roles
        .iter()
        .map(|r| {
            let mut words = r.split_whitespace();
            let role: &'static str = Box::leak(
                words
                    .next()
                    .context("empty --role")?
                    .to_string()
                    .into_boxed_str(),
            );
            Ok(RoleSpec::new(role, words.map(String::from)))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let policy = RestartPolicy {
        initial_backoff: Duration::from_millis(a.initial_backoff_ms),
        max_backoff: Duration::from_millis(a.max_backoff_ms),
        stable_after: Duration::from_millis(a.stable_after_ms),
        budget: a.budget,
        window: Duration::from_millis(a.window_ms),
        hang_deadline: (a.hang_deadline_ms > 0).then(|| Duration::from_millis(a.hang_deadline_ms)),
        ..RestartPolicy::default()
    };
    let mut sup = Supervisor::start(&a.run_dir, roles, policy)?;
    let out = std::io::stdout();
    let print = |v: serde_json::Value| {
        let mut o = out.lock();
        let _ = writeln!(o, "{v}");
        let _ = o.flush();
    };
    let pids: Vec<_> = sup
        .pids()
        .iter()
        .map(|(r, p)| serde_json::json!([r, p]))
        .collect();
    print(serde_json::json!({"event": "started", "supervisor": std::process::id(), "pids": pids}));
    let started = Instant::now();
    let for_ms = a.for_ms.map(Duration::from_millis);
    while !stop.load(Ordering::Relaxed) && for_ms.is_none_or(|d| started.elapsed() < d) {
        for e in sup.poll() {
            print(event_json(&e));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let st = sup.stats().clone();
    let mut rec: Vec<u64> = st
        .recovery_times
        .iter()
        .map(|d| d.as_micros() as u64)
        .collect();
    rec.sort_unstable();
    print(serde_json::json!({
        "event": "summary", "restarts": st.restarts, "kills": st.kills, "hangs": st.hangs,
        "crashes": st.crashes, "gave_up": sup.gave_up(), "nodes_cleaned": st.nodes_cleaned,
        "recovery_us": rec,
    }));
    sup.stop(Duration::from_millis(a.grace_ms))?;
    print(serde_json::json!({"event": "stopped"}));
    Ok(ExitCode::SUCCESS)
}
