//! Liveness heartbeat of a process role, watched by the supervisor (`rover up`).
//!
//! A role calls [`beat`] from its **main loop** (not from a side thread: a main loop
//! stuck in an endless loop or a SIGSTOPped process must stop beating) at least every
//! 100 ms, also while idle (wait with a timeout, then beat). The supervisor restarts a
//! role whose heartbeat has not advanced for its hang deadline. Before a long
//! computation on the main loop, [`quiet_for`] announces it so it is not taken for a
//! hang.
//!
//! The heartbeat is a 16-byte file named by the `ROVER_HEARTBEAT` environment variable
//! (set by the supervisor): `pid u32 | quiet_ms u32 | counter u64`, little endian.
//! Without the variable every call is a no-op. [`beat`] costs a clock read; it writes
//! the file at most every [`WRITE_EVERY`].

use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// Environment variable naming the heartbeat file.
pub const ENV: &str = "ROVER_HEARTBEAT";
/// Minimum interval between two writes of the file.
pub const WRITE_EVERY: Duration = Duration::from_millis(25);
/// Size of the heartbeat file.
pub const LEN: usize = 16;

struct Beater {
    file: File,
    origin: Instant,
    /// Milliseconds since `origin` of the last write, plus one (0: never written).
    last_write_ms: AtomicU64,
    counter: AtomicU64,
}

fn beater() -> Option<&'static Beater> {
    static BEATER: OnceLock<Option<Beater>> = OnceLock::new();
    BEATER
        .get_or_init(|| {
            let path = std::env::var_os(ENV)?;
            let file = std::fs::OpenOptions::new()
                .write(true)
                .create(true)
                .truncate(false)
                .open(PathBuf::from(path))
                .ok()?;
            Some(Beater {
                file,
                origin: Instant::now(),
                last_write_ms: AtomicU64::new(0),
                counter: AtomicU64::new(0),
            })
        })
        .as_ref()
}

fn write(b: &Beater, quiet: Duration) {
    let counter = b.counter.fetch_add(1, Ordering::Relaxed) + 1;
    let beat = Beat {
        pid: std::process::id(),
        quiet_ms: quiet.as_millis().min(u32::MAX as u128) as u32,
        counter,
    };
    // A failed write only makes the supervisor see a stale heartbeat, which is the
    // conservative outcome; nothing else to do here.
    let _ = b.file.write_all_at(&beat.to_bytes(), 0);
}

/// Advance the heartbeat (cheap; call it from the main loop at least every 100 ms).
pub fn beat() {
    let Some(b) = beater() else { return };
    let now_ms = b.origin.elapsed().as_millis() as u64 + 1;
    let last = b.last_write_ms.load(Ordering::Relaxed);
    if last != 0 && now_ms.saturating_sub(last) < WRITE_EVERY.as_millis() as u64 {
        return;
    }
    if b.last_write_ms
        .compare_exchange(last, now_ms, Ordering::Relaxed, Ordering::Relaxed)
        .is_ok()
    {
        write(b, Duration::ZERO);
    }
}

/// Announce that the main loop will not beat for up to `d` (a long computation).
/// The next [`beat`] ends the announcement.
pub fn quiet_for(d: Duration) {
    let Some(b) = beater() else { return };
    let now_ms = b.origin.elapsed().as_millis() as u64 + 1;
    b.last_write_ms.store(now_ms, Ordering::Relaxed);
    write(b, d);
}

/// One heartbeat as read back from the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Beat {
    /// Process that wrote it.
    pub pid: u32,
    /// Announced silence in milliseconds (0 when beating normally).
    pub quiet_ms: u32,
    /// Strictly increasing per process.
    pub counter: u64,
}

impl Beat {
    pub fn to_bytes(&self) -> [u8; LEN] {
        let mut b = [0u8; LEN];
        b[0..4].copy_from_slice(&self.pid.to_le_bytes());
        b[4..8].copy_from_slice(&self.quiet_ms.to_le_bytes());
        b[8..16].copy_from_slice(&self.counter.to_le_bytes());
        b
    }

    pub fn from_bytes(bytes: &[u8]) -> Option<Beat> {
        let b: &[u8; LEN] = bytes.get(..LEN)?.try_into().ok()?;
        Some(Beat {
            pid: u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            quiet_ms: u32::from_le_bytes([b[4], b[5], b[6], b[7]]),
            counter: u64::from_le_bytes([b[8], b[9], b[10], b[11], b[12], b[13], b[14], b[15]]),
        })
    }

    /// Read a heartbeat file (`None` if missing, short or unreadable).
    pub fn read(path: &Path) -> Option<Beat> {
        let bytes = std::fs::read(path).ok()?;
        Beat::from_bytes(&bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beat_bytes_round_trip() {
        let b = Beat {
            pid: 4242,
            quiet_ms: 1500,
            counter: u64::MAX - 3,
        };
        assert_eq!(Beat::from_bytes(&b.to_bytes()), Some(b));
        assert_eq!(Beat::from_bytes(&b.to_bytes()[..15]), None);
    }
}
