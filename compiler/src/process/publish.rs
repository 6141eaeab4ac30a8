//! Publishing a library: shared memory first (the controller switches at once), then
//! the store on disk, then one line in `refreshes.jsonl` (what `rover up` counts). An
//! anytime compiler saves its exact libraries to the store after the line, on its
//! solve thread: the publishing loop keeps answering the executive meanwhile.

use std::io::Write;
use std::path::Path;

use rover_model::library::LibraryMode;
use rover_transport::msg::LibraryHeaderMsg;
use rover_transport::{store, LibraryPublisher};
use tracing::{info, warn};

pub struct Published {
    pub region: u32,
    pub plan_version: u64,
    pub mode: LibraryMode,
}

/// Save a published library to the store on disk (what a restarted controller
/// loads; the shared-memory history serves it first).
pub fn save_to_store(run_dir: &Path, epoch: u64, plan_version: u64, blob: &[u8]) {
    if let Err(e) = store::save(run_dir, epoch, plan_version, blob) {
        warn!("compiler could not save library epoch {epoch} to the store: {e}");
    }
}

/// The newest epoch published in this run directory: the store's, or the newest of
/// `refreshes.jsonl` where that is newer (an anytime compiler saves its exact
/// libraries after publishing them, off its publishing loop; a restarted compiler
/// must not publish an epoch the controller has already seen). Every line is read: a
/// compiler killed while appending leaves its last line cut short.
pub fn latest_epoch(run_dir: &Path) -> u64 {
    let logged = std::fs::read_to_string(run_dir.join("refreshes.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|line| {
            let rest = line.split_once("\"epoch\":")?.1;
            let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
            digits.parse::<u64>().ok()
        })
        .max()
        .unwrap_or(0);
    store::latest_epoch(run_dir).max(logged)
}

#[allow(clippy::too_many_arguments)]
pub fn publish(
    publisher: &LibraryPublisher,
    run_dir: &Path,
    hash: u64,
    mode: LibraryMode,
    epoch: u64,
    region: u32,
    plan_version: u64,
    position: usize,
    blob: &[u8],
    reason: &str,
    save: bool,
) -> anyhow::Result<Published> {
    let header = LibraryHeaderMsg::new(mode as u32, hash, epoch, plan_version, blob.len(), region);
    rover_model::testhook::point("before-publish");
    publisher.publish_bytes(header, blob)?;
    rover_model::testhook::point("published");
    info!(
        "compiler refresh: published library epoch {epoch} (region {region}, plan version {plan_version}, position {position}, {} bytes): {reason}",
        blob.len()
    );
    if save {
        save_to_store(run_dir, epoch, plan_version, blob);
    }
    let kind = match mode {
        LibraryMode::ExactPerPosition => "exact",
        LibraryMode::RegionPerActivity => "regions",
    };
    let unix_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64() * 1e3)
        .unwrap_or(0.0);
    let line = format!(
        "{{\"epoch\":{epoch},\"unix_ms\":{unix_ms:.3},\"mode\":\"{kind}\",\"region\":{region},\"plan_version\":{plan_version},\"position\":{position},\"bytes\":{},\"reason\":\"{reason}\"}}\n",
        blob.len()
    );
    if let Err(e) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(run_dir.join("refreshes.jsonl"))
        .and_then(|mut f| f.write_all(line.as_bytes()))
    {
        warn!("compiler could not log the refresh: {e}");
    }
    Ok(Published {
        region,
        plan_version,
        mode,
    })
}
