//! A process the harness started (a peer, the controller, a load spinner), always
//! ended when its handle drops, even on an error path. Peers stop when their stdin
//! closes (so they also stop if the harness dies); anything else gets SIGTERM, then
//! SIGKILL after a grace period. Signals go through kill(1) so no unsafe FFI is
//! needed; each costs a millisecond or two, far from the measured batches.

use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

pub struct Proc {
    name: String,
    child: Child,
    stdin: Option<ChildStdin>,
}

impl Proc {
    /// Start `current_exe() args..`; its stderr goes to `log` (appended).
    pub fn spawn(name: &str, args: &[String], log: &Path) -> Result<Self> {
        let exe = std::env::current_exe().context("locating the rover executable")?;
        let err = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
            .with_context(|| format!("opening {}", log.display()))?;
        let mut child = Command::new(exe)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(err)
            .spawn()
            .with_context(|| format!("spawning {name}"))?;
        let stdin = child.stdin.take();
        Ok(Self {
            name: name.to_string(),
            child,
            stdin,
        })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Fail if the process has already exited (it would make every sample time out).
    pub fn check_alive(&mut self) -> Result<()> {
        match self.child.try_wait().context("waitpid")? {
            None => Ok(()),
            Some(st) => anyhow::bail!("{} exited early: {st}", self.name),
        }
    }

    fn signal(&self, sig: &str) -> Result<()> {
        let st = Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(self.pid().to_string())
            .stderr(Stdio::null())
            .status()
            .context("running kill")?;
        anyhow::ensure!(
            st.success(),
            "kill -{sig} {} ({}) failed",
            self.pid(),
            self.name
        );
        Ok(())
    }

    /// Freeze the process so a busy-polling server leaves the cores to the path
    /// being measured; `resume` undoes it.
    pub fn pause(&self) -> Result<()> {
        self.signal("STOP")
    }

    pub fn resume(&self) -> Result<()> {
        self.signal("CONT")
    }

    fn wait_for(&mut self, grace: Duration) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < grace {
            if let Ok(Some(_)) = self.child.try_wait() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        false
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        // A stopped process ignores everything but SIGKILL until continued.
        let _ = self.resume();
        drop(self.stdin.take());
        if self.wait_for(Duration::from_millis(500)) {
            return;
        }
        let _ = self.signal("TERM");
        if self.wait_for(Duration::from_millis(1500)) {
            return;
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Run `on_eof` when stdin reaches EOF (the harness closed it or died).
pub fn on_stdin_eof(on_eof: impl FnOnce() + Send + 'static) {
    std::thread::spawn(move || {
        let mut sink = [0u8; 64];
        let mut stdin = std::io::stdin();
        loop {
            match std::io::Read::read(&mut stdin, &mut sink) {
                Ok(0) | Err(_) => break,
                Ok(_) => {}
            }
        }
        on_eof();
    });
}
