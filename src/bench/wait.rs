//! The three ways a side of a round trip waits for the other, as the harness names
//! them. Every path (the real decision service and both baselines) is measured
//! under the same mode so the comparison is about the transport, not the waiting.

use std::time::Duration;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitMode {
    /// Poll the port in a loop: lowest latency, one core per waiting side.
    Busy,
    /// Sleep in the kernel until the peer's event arrives (WaitSet / listener).
    Block,
    /// Poll for a bounded time (`--spin-us`), then block.
    Spin,
}

impl WaitMode {
    pub const ALL: [WaitMode; 3] = [WaitMode::Busy, WaitMode::Block, WaitMode::Spin];

    /// The key of this mode in the JSON report.
    pub fn json_key(self) -> &'static str {
        match self {
            WaitMode::Busy => "busy_poll",
            WaitMode::Block => "blocking",
            WaitMode::Spin => "spin_then_block",
        }
    }

    /// The spelling of `--wait` on the command line of the peers.
    pub fn arg(self) -> &'static str {
        match self {
            WaitMode::Busy => "busy",
            WaitMode::Block => "block",
            WaitMode::Spin => "spin",
        }
    }

    /// Whether the side that answers must be woken by an event (it may be asleep).
    pub fn needs_wakeup(self) -> bool {
        self != WaitMode::Busy
    }

    /// How long to poll before blocking; `None` blocks at once, `Some(MAX)` never blocks.
    pub fn spin_budget(self, spin: Duration) -> Option<Duration> {
        match self {
            WaitMode::Busy => Some(Duration::MAX),
            WaitMode::Block => None,
            WaitMode::Spin => Some(spin),
        }
    }
}
