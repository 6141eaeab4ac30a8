//! Driving a real `rover up` from a test: spawn (with extra flags and environment),
//! wait for it (liveness deadline only), read its JSON summary.
#![allow(dead_code)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

use super::{rover, set_members, wait_until};

/// Liveness deadline of one `rover up` in the fault tests (generous: loaded machine).
pub const UP_DEADLINE: Duration = Duration::from_secs(300);

/// `rover up --json --timeout-s 280 <args..>` with `env`, stderr to `<run_dir>.up.stderr`.
pub fn spawn(run_dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Child {
    Command::new(rover())
        .args(["up", "--json", "--timeout-s", "280"])
        .args(args)
        .envs(env.iter().copied())
        .stdout(Stdio::piped())
        .stderr(
            std::fs::File::create(stderr_path(run_dir))
                .map(Stdio::from)
                .unwrap_or(Stdio::null()),
        )
        .spawn()
        .expect("spawn rover up")
}

/// A new run: `--run-dir run_dir --runs N --seed S` plus `extra`.
pub fn spawn_new(run_dir: &Path, runs: u64, seed: u64, env: &[(&str, &str)]) -> Child {
    let (r, s) = (runs.to_string(), seed.to_string());
    let d = run_dir.display().to_string();
    spawn(run_dir, &["--run-dir", &d, "--runs", &r, "--seed", &s], env)
}

pub fn stderr_path(run_dir: &Path) -> PathBuf {
    run_dir.with_extension("up.stderr")
}

/// The stderr (log) of the `rover up` of `run_dir`.
pub fn stderr(run_dir: &Path) -> String {
    std::fs::read_to_string(stderr_path(run_dir)).unwrap_or_default()
}

/// Wait for `rover up` to finish, assert success, return its JSON summary; also
/// checks that no process of the set outlives it.
pub fn finish(mut up: Child, run_dir: &Path) -> serde_json::Value {
    let ok = wait_until(UP_DEADLINE, || matches!(up.try_wait(), Ok(Some(_))));
    if !ok {
        let _ = up.kill();
        let _ = up.wait();
        panic!(
            "rover up did not complete within {UP_DEADLINE:?} ({})",
            run_dir.display()
        );
    }
    let status = up.wait().unwrap();
    let mut out = String::new();
    up.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    assert!(
        status.success(),
        "rover up exited with {status}; see {}\n{}",
        run_dir.display(),
        stderr(run_dir)
    );
    assert!(
        wait_until(Duration::from_secs(20), || set_members(run_dir).is_empty()),
        "processes of the set outlived rover up: {:?}",
        set_members(run_dir)
    );
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("summary JSON: {e}\n{out}"))
}

/// Run `rover up <args..>` to completion (for quick error cases).
pub fn run_to_end(args: &[&str]) -> Output {
    Command::new(rover())
        .arg("up")
        .args(args)
        .output()
        .expect("run rover up")
}

/// Wait until the journal of `run_dir` is at least `bytes` long (mid-mission).
pub fn wait_journal(run_dir: &Path, bytes: u64) -> bool {
    wait_until(UP_DEADLINE, || {
        std::fs::metadata(run_dir.join("journal"))
            .map(|m| m.len() >= bytes)
            .unwrap_or(false)
    })
}
