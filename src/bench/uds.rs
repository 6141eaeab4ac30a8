//! The baseline a user would pick instead of shared memory: a Unix-domain stream
//! socket carrying the same number of bytes as the decision request/response, with
//! the same three waiting modes (busy: non-blocking reads in a loop; block:
//! blocking reads; spin: non-blocking reads for a bounded time, then one blocking
//! read).

use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use super::wait::WaitMode;

/// Where the peer listens for run `ns`.
pub fn socket_path(ns: &str) -> PathBuf {
    std::env::temp_dir().join(format!("rover-bench-{ns}.sock"))
}

/// A stream that reads whole messages under a waiting mode.
struct Wire {
    s: UnixStream,
    mode: WaitMode,
    spin: Duration,
    nonblocking: bool,
}

impl Wire {
    fn new(s: UnixStream, mode: WaitMode, spin: Duration) -> Result<Self> {
        let mut w = Self {
            s,
            mode,
            spin,
            nonblocking: false,
        };
        w.set_nonblocking(mode != WaitMode::Block)?;
        Ok(w)
    }

    fn set_nonblocking(&mut self, on: bool) -> Result<()> {
        if self.nonblocking != on {
            self.s.set_nonblocking(on).context("socket mode")?;
            self.nonblocking = on;
        }
        Ok(())
    }

    /// Fill `buf`; Ok(false) if the peer closed the socket before the first byte.
    fn read_msg(&mut self, buf: &mut [u8]) -> Result<bool> {
        let budget = self.mode.spin_budget(self.spin);
        let t0 = Instant::now();
        let mut got = 0;
        while got < buf.len() {
            match self.s.read(&mut buf[got..]) {
                Ok(0) if got == 0 => return Ok(false),
                Ok(0) => bail!("unix socket closed mid-message"),
                Ok(n) => got += n,
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    // Spin mode: out of budget, switch to a blocking read until the
                    // message is in, then back to polling for the next one.
                    if self.mode == WaitMode::Spin && budget.is_some_and(|b| t0.elapsed() >= b) {
                        self.set_nonblocking(false)?;
                    } else {
                        std::hint::spin_loop();
                    }
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e).context("unix socket read"),
            }
        }
        if self.mode == WaitMode::Spin {
            self.set_nonblocking(true)?;
        }
        Ok(true)
    }

    fn write_msg(&mut self, buf: &[u8]) -> Result<()> {
        let mut sent = 0;
        while sent < buf.len() {
            match self.s.write(&buf[sent..]) {
                Ok(n) => sent += n,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => {
                    std::hint::spin_loop()
                }
                Err(e) => return Err(e).context("unix socket write"),
            }
        }
        Ok(())
    }
}

/// The answering side (`rover bench latency-peer --kind uds`): accept one
/// connection, echo the sequence number in a `resp_len`-byte answer to every
/// `req_len`-byte request, return when the requester hangs up.
pub fn serve(
    path: &Path,
    req_len: usize,
    resp_len: usize,
    mode: WaitMode,
    spin: Duration,
) -> Result<()> {
    let _ = std::fs::remove_file(path);
    let listener = UnixListener::bind(path).with_context(|| format!("bind {}", path.display()))?;
    let (s, _) = listener.accept().context("accept")?;
    let _ = std::fs::remove_file(path);
    let mut w = Wire::new(s, mode, spin)?;
    let mut req = vec![0u8; req_len];
    let mut resp = vec![0u8; resp_len];
    while w.read_msg(&mut req)? {
        resp[..8].copy_from_slice(&req[..8]);
        w.write_msg(&resp)?;
    }
    Ok(())
}

pub struct UdsClient {
    w: Wire,
    req: Vec<u8>,
    resp: Vec<u8>,
}

impl UdsClient {
    pub fn connect(
        path: &Path,
        req_len: usize,
        resp_len: usize,
        mode: WaitMode,
        spin: Duration,
        timeout: Duration,
    ) -> Result<Self> {
        let t0 = Instant::now();
        let s = loop {
            match UnixStream::connect(path) {
                Ok(s) => break s,
                Err(e) if t0.elapsed() > timeout => {
                    return Err(e).with_context(|| format!("connect {}", path.display()))
                }
                Err(_) => std::thread::sleep(Duration::from_millis(5)),
            }
        };
        Ok(Self {
            w: Wire::new(s, mode, spin)?,
            req: vec![0u8; req_len],
            resp: vec![0u8; resp_len],
        })
    }

    pub fn round_trip(&mut self, seq: u64) -> Result<()> {
        self.req[..8].copy_from_slice(&seq.to_le_bytes());
        self.w.write_msg(&self.req)?;
        if !self.w.read_msg(&mut self.resp)? {
            bail!("unix socket peer hung up");
        }
        let mut got = [0u8; 8];
        got.copy_from_slice(&self.resp[..8]);
        if u64::from_le_bytes(got) != seq {
            bail!(
                "unix socket: answer {} to request {seq}",
                u64::from_le_bytes(got)
            );
        }
        Ok(())
    }
}
