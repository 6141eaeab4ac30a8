//! The library store on disk (in the run directory): every library the compiler
//! publishes is also saved as `library/lib-<epoch>-p<plan version>.rlib` (atomic
//! write, the regions helper's file format), so a controller restarted while the
//! compiler is down still serves the latest library. The newest few are kept.

use std::path::{Path, PathBuf};

use rover_model::library::file;
use rover_model::library::LibraryError;

const KEEP: usize = 3;

pub fn dir(run_dir: &Path) -> PathBuf {
    run_dir.join("library")
}

fn file_name(epoch: u64, plan_version: u64) -> String {
    format!("lib-{epoch:020}-p{plan_version}.rlib")
}

fn parse_name(name: &str) -> Option<(u64, u64)> {
    let rest = name.strip_prefix("lib-")?.strip_suffix(".rlib")?;
    let (e, p) = rest.split_once("-p")?;
    Some((e.parse().ok()?, p.parse().ok()?))
}

/// Entries of the store, newest epoch first.
pub fn list(run_dir: &Path) -> Vec<(u64, u64, PathBuf)> {
    let mut out: Vec<_> = std::fs::read_dir(dir(run_dir))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let (epoch, pv) = parse_name(&name)?;
            Some((epoch, pv, e.path()))
        })
        .collect();
    out.sort_by_key(|e| std::cmp::Reverse(e.0));
    out
}

/// Save a published blob; prune older entries.
pub fn save(
    run_dir: &Path,
    epoch: u64,
    plan_version: u64,
    blob: &[u8],
) -> Result<PathBuf, LibraryError> {
    let d = dir(run_dir);
    std::fs::create_dir_all(&d).map_err(|source| LibraryError::Io {
        path: d.clone(),
        source,
    })?;
    let path = d.join(file_name(epoch, plan_version));
    file::save(&path, blob)?;
    for (_, _, old) in list(run_dir).into_iter().skip(KEEP) {
        let _ = std::fs::remove_file(old);
    }
    Ok(path)
}

/// The newest epoch in the store (0 when empty).
pub fn latest_epoch(run_dir: &Path) -> u64 {
    list(run_dir).first().map(|e| e.0).unwrap_or(0)
}

/// The newest library that loads and validates: (plan version, blob), plus the
/// refusals met on the way (newer but broken files).
pub fn load_latest(run_dir: &Path) -> (Option<(u64, Vec<u8>)>, Vec<LibraryError>) {
    let mut errors = Vec::new();
    for (_, pv, path) in list(run_dir) {
        match file::load(&path) {
            Ok((_, blob)) => return (Some((pv, blob)), errors),
            Err(e) => errors.push(e),
        }
    }
    (None, errors)
}

#[cfg(test)]
mod tests {
    #[test]
    fn names_round_trip() {
        assert_eq!(super::parse_name(&super::file_name(42, 7)), Some((42, 7)));
        assert_eq!(super::parse_name("lib-x-p1.rlib"), None);
    }
}
