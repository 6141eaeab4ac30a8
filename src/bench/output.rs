//! The report's shape: per waiting mode, one percentile summary per path;
//! then refresh rows, the plan step, CPU per decision, the paced and loaded runs,
//! and the ratios the outside checks hold the run to.

use std::collections::BTreeMap;

use serde::Serialize;

use super::cpu::CpuPerOp;
use super::lane::Lane;
use super::report::Summary;
use super::wait::WaitMode;

/// The three paths of one waiting mode. `decision` is absent only when the
/// controller could not be started (the error is in `notes`).
#[derive(Debug, Clone, Serialize, Default)]
pub struct ModeReport {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decision: Option<Summary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iceoryx2_raw: Option<Summary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unix_socket: Option<Summary>,
    /// Blocking only: raw iceoryx2 with its default service type (Unix-datagram
    /// event, what the process set used before the futex event).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iceoryx2_raw_dgram: Option<Summary>,
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct ModeCpu {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decision: Option<CpuPerOp>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iceoryx2_raw: Option<CpuPerOp>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unix_socket: Option<CpuPerOp>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iceoryx2_raw_dgram: Option<CpuPerOp>,
}

/// Latency and CPU of every mode of one run (idle or loaded, back to back or paced).
#[derive(Debug, Clone, Serialize, Default)]
pub struct Modes {
    pub busy_poll: ModeReport,
    pub blocking: ModeReport,
    pub spin_then_block: ModeReport,
    /// CPU microseconds per round trip, requester + answerer, keyed like the above.
    pub cpu_per_decision: BTreeMap<&'static str, ModeCpu>,
}

impl Modes {
    pub fn mode_mut(&mut self, m: WaitMode) -> &mut ModeReport {
        match m {
            WaitMode::Busy => &mut self.busy_poll,
            WaitMode::Block => &mut self.blocking,
            WaitMode::Spin => &mut self.spin_then_block,
        }
    }

    pub fn mode(&self, m: WaitMode) -> &ModeReport {
        match m {
            WaitMode::Busy => &self.busy_poll,
            WaitMode::Block => &self.blocking,
            WaitMode::Spin => &self.spin_then_block,
        }
    }

    /// Fill in mode `m` from its lanes; `paced` picks the spaced samples.
    pub fn fill(&mut self, m: WaitMode, lanes: &[Lane], paced: bool) {
        let mut cpu = ModeCpu::default();
        let rep = self.mode_mut(m);
        for l in lanes {
            let (s, c) = if paced {
                (l.paced.summary(), l.paced_cpu.per_op())
            } else {
                (l.rec.summary(), l.cpu.per_op())
            };
            if s.count == 0 {
                continue;
            }
            let (slot, cslot) = match l.path {
                "decision" => (&mut rep.decision, &mut cpu.decision),
                "iceoryx2_raw" => (&mut rep.iceoryx2_raw, &mut cpu.iceoryx2_raw),
                "iceoryx2_raw_dgram" => (&mut rep.iceoryx2_raw_dgram, &mut cpu.iceoryx2_raw_dgram),
                _ => (&mut rep.unix_socket, &mut cpu.unix_socket),
            };
            *slot = Some(s);
            *cslot = Some(c);
        }
        self.cpu_per_decision.insert(m.json_key(), cpu);
    }
}

/// One library size of the refresh measurement.
#[derive(Debug, Clone, Serialize)]
pub struct RefreshRow {
    pub bytes: usize,
    #[serde(flatten)]
    pub latency: Summary,
    /// The controller's validation work on arrival, timed in this process on a blob
    /// of this size: `LibraryView::parse_lazy` (metadata) plus the first block.
    pub validate_in_process_us: f64,
    /// `LibraryView::parse` (every block; what a library file from disk gets).
    pub validate_full_us: f64,
}

/// A measured ratio against its target (`ok` = within it).
#[derive(Debug, Clone, Serialize)]
pub struct Ratio {
    pub value: f64,
    pub target: f64,
    pub ok: bool,
}

impl Ratio {
    pub fn of(num: f64, den: f64, target: f64) -> Option<Ratio> {
        (den > 0.0).then(|| {
            let value = (num / den * 1000.0).round() / 1000.0;
            Ratio {
                value,
                target,
                ok: value <= target,
            }
        })
    }
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct Ratios {
    pub busy_decision_p50_over_raw_p50: Option<Ratio>,
    pub busy_decision_p99_over_raw_p99: Option<Ratio>,
    pub blocking_decision_p50_over_uds_p50: Option<Ratio>,
    pub refresh_10mb_p50_us: Option<Ratio>,
}

impl Ratios {
    pub fn from(idle: &Modes, refresh: &[RefreshRow]) -> Ratios {
        let busy = &idle.busy_poll;
        let block = &idle.blocking;
        let r =
            |d: &Option<Summary>, b: &Option<Summary>, f: fn(&Summary) -> f64, t: f64| match (d, b)
            {
                (Some(d), Some(b)) => Ratio::of(f(d), f(b), t),
                _ => None,
            };
        Ratios {
            busy_decision_p50_over_raw_p50: r(
                &busy.decision,
                &busy.iceoryx2_raw,
                |s| s.p50_us,
                1.5,
            ),
            busy_decision_p99_over_raw_p99: r(
                &busy.decision,
                &busy.iceoryx2_raw,
                |s| s.p99_us,
                3.0,
            ),
            blocking_decision_p50_over_uds_p50: r(
                &block.decision,
                &block.unix_socket,
                |s| s.p50_us,
                1.5,
            ),
            refresh_10mb_p50_us: refresh
                .iter()
                .filter(|r| r.bytes >= 10_000_000)
                .map(|r| Ratio {
                    value: r.latency.p50_us,
                    target: 1000.0,
                    ok: r.latency.p50_us < 1000.0,
                })
                .next(),
        }
    }
}
