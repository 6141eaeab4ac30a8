//! `rover up` runs four separate child processes whose command lines name their
//! roles, and SIGTERM stops the whole set cleanly.

mod e2e_common;
use e2e_common::*;

use std::time::{Duration, Instant};

fn children(pid: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else {
            continue;
        };
        // ppid is the 2nd field after the parenthesised command.
        let Some(rest) = stat.rsplit_once(") ").map(|x| x.1) else {
            continue;
        };
        let ppid: u32 = rest
            .split(' ')
            .nth(1)
            .and_then(|x| x.parse().ok())
            .unwrap_or(0);
        if ppid == pid {
            let cmd = std::fs::read(format!("/proc/{p}/cmdline")).unwrap_or_default();
            let cmd = cmd
                .split(|&b| b == 0)
                .map(|s| String::from_utf8_lossy(s).into_owned())
                .collect::<Vec<_>>()
                .join(" ");
            out.push((p, cmd));
        }
    }
    out
}

#[test]
fn four_role_processes_and_a_clean_sigterm() {
    let dir = run_dir("roles");
    let mission = root().join("missions/picture-demo.toml");
    let mut up = rover()
        .args([
            "up",
            mission.to_str().unwrap(),
            "--runs",
            "1000",
            "--speed",
            "20",
            "--run-dir",
        ])
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let mut kids = Vec::new();
    while start.elapsed() < Duration::from_secs(20) {
        kids = children(up.id());
        if kids.len() >= 4 && log(&dir, "executive").contains("executive connected") {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    for role in ["executive", "controller", "sim", "compiler"] {
        let n = kids
            .iter()
            .filter(|(_, c)| c.split(' ').nth(1) == Some(role))
            .count();
        assert_eq!(n, 1, "expected one `{role}` child, found {kids:?}");
    }
    assert_eq!(kids.len(), 4, "{kids:?}");
    unsafe_free_kill(up.id(), "TERM");
    let status = loop {
        if let Some(s) = up.try_wait().unwrap() {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(40),
            "rover up did not stop on SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(status.code(), Some(130), "exit status after SIGTERM");
    for (pid, cmd) in kids {
        assert!(
            !std::path::Path::new(&format!("/proc/{pid}")).exists() || zombie(pid),
            "{cmd} ({pid}) outlived the set"
        );
    }
    // The journal is intact (a clean stop never leaves a torn record).
    let _ = journal(&dir);
}

fn zombie(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| s.contains(") Z "))
        .unwrap_or(true)
}

fn unsafe_free_kill(pid: u32, sig: &str) {
    let ok = std::process::Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(pid.to_string())
        .status()
        .unwrap();
    assert!(ok.success());
}
