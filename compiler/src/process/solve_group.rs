//! A CPU group of its own for the anytime exact solve, inside the compiler's budget.
//!
//! Under `rover up --cpu-budget compiler=F` the compiler runs in a group with a CFS
//! quota. A low thread priority orders the solve behind the publishing loop only
//! while both are runnable: whenever the loop sleeps (between two progress messages)
//! the solve thread spends the rest of the group's quota, the group is throttled, and
//! the loop's next OC re-estimate waits for the next period. So the solve threads
//! move into a child group with half of the compiler's quota (and the smallest CPU
//! weight): whatever the solve does, the other half of every period is left for
//! the loop.
//!
//! Only cgroup v1 moves a single thread (by its id, into the group's `tasks`); on a
//! v2 hierarchy, or without a quota, nothing is done and the priority alone orders
//! the two.

use std::path::{Path, PathBuf};

use tracing::{info, warn};

/// The child group's directory name under the compiler's group.
const NAME: &str = "exact-solve";
/// The shortest CFS quota the kernel accepts, microseconds.
const MIN_QUOTA_US: u64 = 1000;
/// The longest CFS period the kernel accepts, microseconds.
const MAX_PERIOD_US: u64 = 1_000_000;

/// The child group's (quota, period) for a parent with `quota` per `period`: half
/// the parent's share of a core, with the parent's period where half its quota is
/// at least the kernel's minimum, else the minimum quota over a longer period;
/// `None` where the kernel cannot enforce that little.
pub fn child_cfs(quota: u64, period: u64) -> Option<(u64, u64)> {
    if quota / 2 >= MIN_QUOTA_US {
        return Some((quota / 2, period));
    }
    let p = period as u128 * MIN_QUOTA_US as u128 * 2 / quota.max(1) as u128;
    (p <= MAX_PERIOD_US as u128).then_some((MIN_QUOTA_US, p as u64))
}

/// The directory of this process's group in the v1 `cpu` hierarchy, if mounted.
fn own_cpu_group() -> Option<PathBuf> {
    let cgroup = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let path = cgroup.lines().find_map(|l| {
        let mut f = l.splitn(3, ':');
        let (_, ctrls, path) = (f.next()?, f.next()?, f.next()?);
        ctrls
            .split(',')
            .any(|c| c == "cpu")
            .then(|| path.to_string())
    })?;
    let mountinfo = std::fs::read_to_string("/proc/self/mountinfo").ok()?;
    mountinfo.lines().find_map(|l| {
        let (pre, post) = l.split_once(" - ")?;
        let pre: Vec<&str> = pre.split(' ').collect();
        let post: Vec<&str> = post.split(' ').collect();
        if *post.first()? != "cgroup" || !post.get(2)?.split(',').any(|c| c == "cpu") {
            return None;
        }
        let (root, point) = (pre.get(3)?, Path::new(pre.get(4)?));
        let rel = path
            .strip_prefix(root.trim_end_matches('/'))
            .unwrap_or(&path)
            .trim_start_matches('/');
        Some(if rel.is_empty() {
            point.to_path_buf()
        } else {
            point.join(rel)
        })
    })
}

fn read_i64(p: &Path) -> Option<i64> {
    std::fs::read_to_string(p).ok()?.trim().parse().ok()
}

/// Move the calling thread into the solve group (made on first use). Called by each
/// thread of the solve (the solve thread and its worker).
pub fn enter() {
    let Some(group) = own_cpu_group() else { return };
    // Already in the child group (a worker of a restarted pool): nothing to do.
    if group.file_name().is_some_and(|n| n == NAME) {
        return;
    }
    let quota = read_i64(&group.join("cpu.cfs_quota_us"));
    let period = read_i64(&group.join("cpu.cfs_period_us"));
    let (Some(quota), Some(period)) = (quota, period) else {
        return;
    };
    if quota <= 0 || period <= 0 {
        // No budget in force: the priority is enough.
        return;
    }
    let Some((cq, cp)) = child_cfs(quota as u64, period as u64) else {
        return;
    };
    let dir = group.join(NAME);
    let r = (|| -> std::io::Result<()> {
        match std::fs::create_dir(&dir) {
            Err(e) if e.kind() != std::io::ErrorKind::AlreadyExists => return Err(e),
            _ => {}
        }
        // The smallest weight: while the loop is runnable it runs first.
        std::fs::write(dir.join("cpu.shares"), "2")?;
        std::fs::write(dir.join("cpu.cfs_period_us"), cp.to_string())?;
        std::fs::write(dir.join("cpu.cfs_quota_us"), cq.to_string())?;
        // SAFETY: gettid(2) takes no arguments and touches no memory.
        let tid = unsafe { libc::syscall(libc::SYS_gettid) };
        std::fs::write(dir.join("tasks"), tid.to_string())
    })();
    match r {
        Ok(()) => info!(
            "compiler: the exact solve runs in {} ({cq} us per {cp} us, of the compiler's {quota} us per {period} us)",
            dir.display()
        ),
        Err(e) => warn!(
            "compiler: cannot give the exact solve a group of its own in {}: {e}; the publishing loop shares the compiler's quota with it",
            dir.display()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_solve_gets_half_the_compilers_share_within_the_kernels_limits() {
        for (q, p) in [
            (10_000, 10_000),
            (1000, 10_000),
            (1000, 50_000),
            (1000, 200_000),
            (3000, 10_000),
        ] {
            let (cq, cp) = child_cfs(q, p).unwrap();
            assert!(
                cq >= MIN_QUOTA_US && cp <= MAX_PERIOD_US,
                "{q}/{p}: {cq}/{cp}"
            );
            let parent = q as f64 / p as f64;
            let child = cq as f64 / cp as f64;
            // Half (the loop keeps the rest), at most a rounding below.
            assert!(child <= parent / 2.0 + 1e-12, "{q}/{p}: {cq}/{cp}");
            assert!(child >= parent / 2.0 * 0.999, "{q}/{p}: {cq}/{cp}");
        }
        assert_eq!(child_cfs(10_000, 10_000), Some((5000, 10_000)));
        assert_eq!(child_cfs(1000, 200_000), Some((1000, 400_000)));
        // The kernel's smallest share cannot be halved.
        assert_eq!(child_cfs(1000, 1_000_000), None);
    }
}
