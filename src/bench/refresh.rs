//! Library refresh: from the compiler side sending a new library (the blob already
//! built in the loaned shared-memory sample, as the compiler process does) to the
//! controller's first decision answered from it (the answer's epoch), per library
//! size. The controller validates the new sample's metadata where it lies (header,
//! metadata checksum, bounds, fit) and switches between two decisions; the one
//! 16 KiB block the first decision reads is verified before it is used. Nothing is
//! copied and no pass over the whole blob is made, so the cost barely grows with
//! the size.

use crate::errln;
use std::cell::Cell;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rover_transport::{create_node, LibraryPublisher, Namespace, Role};

use super::decision::{spawn_controller, DecisionPath};
use super::fixture::{sized_mission_toml, Library};
use super::options::Options;
use super::output::RefreshRow;
use super::report::Recorder;
use super::wait::WaitMode;

/// Library sizes measured, bytes (10 kB to 10 MB).
pub const SIZES: [usize; 4] = [10_000, 100_000, 1_000_000, 10_000_000];

pub fn run(ns: &str, opts: &Options, notes: &mut Vec<String>) -> Vec<RefreshRow> {
    let reps = if opts.quick { 10 } else { 50 };
    let logs = opts.out.join("logs");
    let mut rows = Vec::new();
    for bytes in SIZES {
        match size(
            &format!("{ns}-ref{bytes}"),
            bytes,
            reps,
            opts.plan.spin,
            &logs,
        ) {
            Ok(row) => rows.push(row),
            Err(e) => notes.push(format!("refresh {bytes} B not measured: {e:#}")),
        }
    }
    rows
}

fn size(ns: &str, bytes: usize, reps: usize, spin: Duration, logs: &Path) -> Result<RefreshRow> {
    let text = sized_mission_toml(bytes);
    let file = logs.join(format!("refresh-{bytes}.toml"));
    std::fs::write(&file, &text).with_context(|| format!("writing {}", file.display()))?;
    let mission = rover_model::mission::parse_str(&text, &file.display().to_string())
        .context("refresh mission")?;
    // The default (event-driven) waiting of the process set.
    let mode = WaitMode::Block;
    let mut server = spawn_controller(ns, mode, spin, logs, Some(&file), None)?;
    let mut client = DecisionPath::open(ns, mode, spin, &mission)?;
    // The controller answers (without a library) once its ports, the library
    // subscriber among them, exist: only then can the publisher see it.
    client.wait_ready(Duration::from_secs(15), &mut server, false)?;
    let node = create_node(Role::Compiler).context("iceoryx2 node")?;
    let mut lib = Library::skip_tables(&mission, [0], 1);
    let len = lib.encoded_len()?;
    let publisher =
        LibraryPublisher::open(&node, &Namespace::new(ns)?, len).context("library publisher")?;
    let mut rec = Recorder::new();
    let mut seq = 0u64;
    // Epoch 1 is the warm-up (connections, first mapping of the segment).
    for epoch in 1..=(reps as u64 + 1) {
        lib.meta.epoch = epoch;
        // Let the controller go idle (blocked) as it is between two activities.
        std::thread::sleep(Duration::from_millis(5));
        let sent = Cell::new(None);
        publisher
            .publish(lib.header(len), len, |buf| {
                lib.write_into(buf).map(|_| ())?;
                // Building 10 MB in place burns this process's scheduler slice, and
                // on a loaded machine it was then preempted inside `send` for
                // milliseconds (measured: send+wake 30 us to 12 ms). Publishing is the
                // send, not the build: sleep briefly so the send starts on a fresh
                // slice, as a compiler that built the library earlier would.
                std::thread::sleep(Duration::from_millis(1));
                // The library is complete in shared memory: the clock starts at send.
                sent.set(Some(Instant::now()));
                anyhow::Ok(())
            })
            .context("publishing the library")??;
        let t0 = sent.get().context("library never filled")?;
        let published = t0.elapsed();
        let deadline = Duration::from_secs(10);
        let mut asked = 0u32;
        loop {
            seq += 1;
            asked += 1;
            match client.decide(seq, Duration::from_secs(5)) {
                Ok(e) if e == epoch => break,
                Ok(_) => {}
                // No library yet (before epoch 1 lands): keep asking, and hand the
                // history sample over should the connection have come late.
                Err(_) if epoch == 1 => publisher
                    .update_connections()
                    .context("library connections")?,
                Err(e) => return Err(e),
            }
            if t0.elapsed() > deadline {
                server.check_alive()?;
                anyhow::bail!("controller still not serving epoch {epoch} after {deadline:?}");
            }
        }
        if epoch > 1 {
            let d = t0.elapsed();
            rec.record(d);
            if std::env::var_os("ROVER_BENCH_DEBUG").is_some() {
                errln!(
                    "refresh {bytes} B epoch {epoch}: {d:?} (send+wake {published:?}, {asked} decisions)"
                );
            }
        }
    }
    // The controller-side validation of such a blob, timed here in-process: what a
    // switch does (metadata, plus the first block used) and, for comparison, the
    // full validation a file from disk gets (every block).
    let blob = lib.to_vec()?;
    let t = Instant::now();
    let view = rover_model::library::LibraryView::parse_lazy(&blob).context("parsing the blob")?;
    view.verify_block(0, 0).context("verifying block 0")?;
    let switch_us = t.elapsed().as_secs_f64() * 1e6;
    let t = Instant::now();
    let view = rover_model::library::LibraryView::parse(&blob).context("parsing the blob")?;
    let full_us = t.elapsed().as_secs_f64() * 1e6;
    std::hint::black_box(view.table_count());
    let r = |x: f64| (x * 100.0).round() / 100.0;
    Ok(RefreshRow {
        bytes: len,
        latency: rec.summary(),
        validate_in_process_us: r(switch_us),
        validate_full_us: r(full_us),
    })
}
