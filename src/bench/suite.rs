//! The whole `rover bench latency` run: idle modes, the loaded run, refresh and
//! the plan step, then the report (JSON struct + text table) and the plots.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;

use super::harness::{run_mode, Plan};
use super::lane::Lane;
use super::load::Load;
pub use super::options::Options;
use super::output::{Modes, Ratios, RefreshRow};
use super::report::Summary;
use super::wait::WaitMode;

#[derive(Debug, Serialize)]
pub struct Machine {
    pub cpus: usize,
    pub cpu_model: String,
    pub kernel: String,
    pub loadavg_at_start: String,
}

impl Machine {
    fn probe() -> Machine {
        let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default();
        Machine {
            cpus: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
            cpu_model: read("/proc/cpuinfo")
                .lines()
                .find_map(|l| {
                    l.strip_prefix("model name")
                        .map(|r| r.trim_start_matches([' ', '\t', ':']).to_string())
                })
                .unwrap_or_default(),
            kernel: read("/proc/sys/kernel/osrelease").trim().to_string(),
            loadavg_at_start: read("/proc/loadavg").trim().to_string(),
        }
    }
}

#[derive(Debug, Serialize)]
pub struct Loaded {
    pub load_processes: usize,
    #[serde(flatten)]
    pub modes: Modes,
}

#[derive(Debug, Serialize)]
pub struct Report {
    #[serde(flatten)]
    pub idle: Modes,
    pub refresh: Vec<RefreshRow>,
    pub step: Option<Summary>,
    /// The same paths with round trips spaced by `gap_us` (CPU per decision at a cadence).
    pub paced: Paced,
    pub loaded: Option<Loaded>,
    pub ratios: Ratios,
    pub config: Config,
    pub machine: Machine,
    pub out_dir: String,
    /// What could not be measured in this run, and why.
    pub notes: Vec<String>,
    /// Wall time of each part of the run.
    pub seconds: BTreeMap<&'static str, f64>,
}

#[derive(Debug, Serialize)]
pub struct Paced {
    pub gap_us: u64,
    #[serde(flatten)]
    pub modes: Modes,
}

#[derive(Debug, Serialize)]
pub struct Config {
    pub quick: bool,
    pub samples: usize,
    pub rounds: usize,
    pub warmup: usize,
    pub paced_samples: usize,
    pub spin_us: u64,
    pub loaded_samples: usize,
}

/// Run every mode, filling the back-to-back and paced reports; plots per path.
fn modes(
    ns: &str,
    plan: &Plan,
    opts: &Options,
    tag: &str,
    notes: &mut Vec<String>,
) -> Result<(Modes, Modes)> {
    let mut idle = Modes::default();
    let mut paced = Modes::default();
    let logs = opts.out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    for &mode in &opts.modes {
        // The decision path needs the real controller; if it cannot start, the
        // baselines are still measured and the report says why the path is missing.
        let mut decision = |ns: &str, m: WaitMode| -> Result<Option<Lane>> {
            match super::decision::lane(ns, m, plan.spin, &logs) {
                Ok(l) => Ok(Some(l)),
                Err(e) => {
                    notes.push(format!(
                        "{tag}{}: decision path not measured: {e:#}",
                        m.json_key()
                    ));
                    Ok(None)
                }
            }
        };
        let lanes = run_mode(&format!("{ns}{tag}"), mode, plan, &logs, &mut decision)?;
        idle.fill(mode, &lanes, false);
        paced.fill(mode, &lanes, true);
        for l in &lanes {
            let name = format!("{}{}-{}", tag, mode.json_key(), l.path);
            if let Err(e) = super::plot::histogram_svg(&opts.out, &name, &name, &l.rec) {
                notes.push(format!("plot {name}: {e:#}"));
            }
        }
    }
    Ok((idle, paced))
}

fn secs(t: Instant) -> f64 {
    (t.elapsed().as_secs_f64() * 10.0).round() / 10.0
}

pub fn run(opts: &Options) -> Result<Report> {
    let machine = Machine::probe();
    let ns = format!("lat{}", std::process::id());
    let mut notes = Vec::new();
    let mut seconds = BTreeMap::new();
    let logs = opts.out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let t = Instant::now();
    let (idle, paced) = if opts.refresh_only {
        (Modes::default(), Modes::default())
    } else {
        modes(&ns, &opts.plan, opts, "", &mut notes).context("idle run")?
    };
    seconds.insert("round_trips", secs(t));
    let (refresh, step) = if opts.round_trips_only {
        (Vec::new(), None)
    } else {
        let t = Instant::now();
        let refresh = super::refresh::run(&ns, opts, &mut notes);
        seconds.insert("refresh", secs(t));
        let t = Instant::now();
        let step = if opts.refresh_only {
            None
        } else {
            super::step::run(&ns, opts, &mut notes)
        };
        seconds.insert("step", secs(t));
        (refresh, step)
    };
    let loaded = match &opts.loaded {
        None => None,
        Some(lp) => {
            let t = Instant::now();
            let load = Load::start(machine.cpus, &opts.out.join("logs"))?;
            let (m, _) = modes(&ns, lp, opts, "loaded-", &mut notes).context("loaded run")?;
            let n = load.count();
            drop(load);
            seconds.insert("loaded", secs(t));
            Some(Loaded {
                load_processes: n,
                modes: m,
            })
        }
    };
    if let Err(e) = super::plot::refresh_svg(&opts.out, &refresh) {
        notes.push(format!("plot refresh: {e:#}"));
    }
    if let Some(s) = &step {
        if let Err(e) = super::plot::step_svg(&opts.out, s) {
            notes.push(format!("plot step: {e:#}"));
        }
    }
    let ratios = Ratios::from(&idle, &refresh);
    Ok(Report {
        idle,
        refresh,
        step,
        paced: Paced {
            gap_us: opts.plan.gap.as_micros() as u64,
            modes: paced,
        },
        loaded,
        ratios,
        config: Config {
            quick: opts.quick,
            samples: opts.plan.samples,
            rounds: opts.plan.rounds,
            warmup: opts.plan.warmup,
            paced_samples: opts.plan.paced_samples,
            spin_us: opts.plan.spin.as_micros() as u64,
            loaded_samples: opts.loaded.map(|l| l.samples).unwrap_or(0),
        },
        machine,
        out_dir: opts.out.display().to_string(),
        notes,
        seconds,
    })
}

/// The human table: one line per mode and path, then refresh, step and ratios.
pub fn table(r: &Report) -> String {
    let mut t = String::new();
    let m = &r.machine;
    let _ = writeln!(
        t,
        "rover bench latency  ({} cpus, {}, kernel {}, loadavg {})",
        m.cpus, m.cpu_model, m.kernel, m.loadavg_at_start
    );
    mode_head(
        &mut t,
        "round trips, back to back, idle machine (cpu = CPU us per round trip, requester / answerer)",
    );
    mode_rows(&mut t, &r.idle);
    mode_head(
        &mut t,
        &format!(
            "paced: one round trip every {} us (CPU cost of waiting between decisions)",
            r.paced.gap_us
        ),
    );
    mode_rows(&mut t, &r.paced.modes);
    if let Some(l) = &r.loaded {
        mode_head(
            &mut t,
            &format!(
                "loaded: {} spinner processes on {} cpus, back to back",
                l.load_processes, m.cpus
            ),
        );
        mode_rows(&mut t, &l.modes);
    }
    refresh_rows(&mut t, r);
    if let Some(s) = r.step {
        let _ = writeln!(
            t,
            "\nplan step end to end (decision, command, outcome, journal): p50 {:.1} us, p90 {:.1}, p99 {:.1}, max {:.1}, n={}",
            s.p50_us, s.p90_us, s.p99_us, s.max_us, s.count
        );
    }
    ratio_rows(&mut t, r);
    for n in &r.notes {
        let _ = writeln!(t, "note: {n}");
    }
    let _ = writeln!(t, "wall seconds per part: {:?}", r.seconds);
    let _ = writeln!(
        t,
        "reports: {}/report.json, <mode>-<path>.svg histograms, refresh.svg, step.svg",
        r.out_dir
    );
    t
}

/// The title and column heads of a table of round trips per wait mode and path.
fn mode_head(t: &mut String, title: &str) {
    let _ = writeln!(t, "\n{title}");
    let _ = writeln!(
        t,
        "{:<16} {:<14} {:>9} {:>9} {:>9} {:>9} {:>10} {:>8} {:>10} {:>10}",
        "mode",
        "path",
        "p50 us",
        "p90 us",
        "p99 us",
        "p99.9 us",
        "max us",
        "count",
        "cpu cli us",
        "cpu srv us"
    );
}

/// One line per wait mode and measured path: latency percentiles and CPU per round trip.
fn mode_rows(t: &mut String, modes: &Modes) {
    for mode in WaitMode::ALL {
        let rep = modes.mode(mode);
        let cpu = modes.cpu_per_decision.get(mode.json_key());
        let paths = [
            ("decision", rep.decision, cpu.and_then(|c| c.decision)),
            (
                "iceoryx2_raw",
                rep.iceoryx2_raw,
                cpu.and_then(|c| c.iceoryx2_raw),
            ),
            (
                "unix_socket",
                rep.unix_socket,
                cpu.and_then(|c| c.unix_socket),
            ),
            (
                "iceoryx2_dgram",
                rep.iceoryx2_raw_dgram,
                cpu.and_then(|c| c.iceoryx2_raw_dgram),
            ),
        ];
        for (name, s, c) in paths {
            let Some(s) = s else { continue };
            let (cc, cs) = c.map(|c| (c.client_us, c.server_us)).unwrap_or((0.0, 0.0));
            let _ = writeln!(
                t,
                "{:<16} {:<14} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>10.2} {:>8} {:>10.2} {:>10.2}",
                mode.json_key(),
                name,
                s.p50_us,
                s.p90_us,
                s.p99_us,
                s.p999_us,
                s.max_us,
                s.count,
                cc,
                cs
            );
        }
    }
}

/// The library refresh table: publish to the controller's first answer from it.
fn refresh_rows(t: &mut String, r: &Report) {
    if r.refresh.is_empty() {
        return;
    }
    let _ = writeln!(
        t,
        "\nlibrary refresh: publish -> controller's first answer from the new epoch"
    );
    let _ = writeln!(
        t,
        "{:>12} {:>9} {:>9} {:>9} {:>10} {:>6} {:>12} {:>12}",
        "bytes", "p50 us", "p90 us", "p99 us", "max us", "count", "switch us", "full us"
    );
    for row in &r.refresh {
        let s = row.latency;
        let _ = writeln!(
            t,
            "{:>12} {:>9.2} {:>9.2} {:>9.2} {:>10.2} {:>6} {:>12.2} {:>12.2}",
            row.bytes,
            s.p50_us,
            s.p90_us,
            s.p99_us,
            s.max_us,
            s.count,
            row.validate_in_process_us,
            row.validate_full_us
        );
    }
}

/// The ratios against their targets.
fn ratio_rows(t: &mut String, r: &Report) {
    let _ = writeln!(t, "\nratios (target):");
    let ratio = |t: &mut String, name: &str, x: &Option<super::output::Ratio>| match x {
        Some(x) => {
            let _ = writeln!(
                t,
                "  {name:<40} {:>8.3}  (<= {})  {}",
                x.value,
                x.target,
                if x.ok { "ok" } else { "MISSED" }
            );
        }
        None => {
            let _ = writeln!(t, "  {name:<40} not measured");
        }
    };
    let rs = &r.ratios;
    ratio(
        t,
        "busy decision p50 / raw iceoryx2 p50",
        &rs.busy_decision_p50_over_raw_p50,
    );
    ratio(
        t,
        "busy decision p99 / raw iceoryx2 p99",
        &rs.busy_decision_p99_over_raw_p99,
    );
    ratio(
        t,
        "blocking decision p50 / unix socket p50",
        &rs.blocking_decision_p50_over_uds_p50,
    );
    ratio(t, "refresh 10 MB p50 (us)", &rs.refresh_10mb_p50_us);
}
