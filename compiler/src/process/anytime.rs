//! Anytime mode (`--policy anytime[:N]`): the region library is served from the
//! first decision, and the exact policies of the remaining plan replace it as soon as
//! they are solved.
//!
//! The exact solve runs on a thread of its own (at the lowest priority of the
//! process, so the publishing loop, which answers the executive and re-estimates the
//! OC, preempts it within the process's CPU budget); each finished solve is handed to
//! the publishing loop over a channel. The loop publishes the exact library when the
//! solve matches the plan in force, goes back to the region library when a plan
//! change makes the exact one stale, and asks for a new solve of the plan from the
//! current position on. Nothing here ever blocks the loop.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use crossbeam::channel::{unbounded, Receiver, Sender, TryRecvError};
use rover_model::{Grid, Mission, PlanEntry};
use tracing::{info, warn};

use super::serving::Served;
use crate::solve::{solve_plan_policy, solve_plan_runs, RunPolicy};

/// Solutions kept (each holds one compressed table per remaining position): the
/// latest and the one before (a new episode goes back to the mission's plan).
const KEEP: usize = 2;

/// Plan content a solution is for (activity, weight bits per entry).
type Key = Vec<(usize, u64)>;

fn key(plan: &[PlanEntry]) -> Key {
    plan.iter()
        .map(|e| (e.activity, e.weight.to_bits()))
        .collect()
}

/// A finished exact solve of a plan suffix.
pub struct Solved {
    key: Key,
    /// `policies[i]`: the optimal policy of the suffix's position `i`, as runs (a
    /// sol-default solution is 18.5 MB of plain tables; a library is written from
    /// them, on the solve thread).
    pub policies: Vec<RunPolicy>,
    pub wall_seconds: f64,
    /// CPU time of the solve thread (what the budget limits).
    pub cpu_seconds: f64,
}

/// What the solve thread is asked for.
enum Job {
    /// Solve the suffix (`mission.plan`) and write its library for position `first`
    /// of `plan`.
    Solve {
        key: Key,
        mission: Mission,
        plan: Vec<PlanEntry>,
        first: usize,
    },
    /// Write the library of a kept solution for position `first` of `plan` (a plan
    /// seen before, from another position).
    Library {
        sol: Arc<Solved>,
        plan: Vec<PlanEntry>,
        first: usize,
    },
    /// Save a published exact library to the store on disk (tens of MB: parsed,
    /// written, synced; off the publishing loop, which has sent it already).
    Save {
        run_dir: PathBuf,
        epoch: u64,
        plan_version: u64,
        blob: Vec<u8>,
    },
}

/// What the solve thread hands back.
struct Done {
    sol: Arc<Solved>,
    /// Whether `sol` is a new solve (else a library of a kept one).
    new: bool,
    first: usize,
    /// The exact library of `sol` from position `first` on, stamped with epoch 0
    /// (the publishing loop stamps its own); `None` if it could not be written.
    blob: Option<Vec<u8>>,
    /// CPU time of writing it, seconds.
    library_cpu_seconds: f64,
}

/// What the publishing loop publishes next.
pub enum Next {
    /// The exact library of the plan in force, written by the solve thread.
    Exact {
        blob: Vec<u8>,
    },
    Region(u32),
}

pub struct Anytime {
    pub store: Served,
    jobs: Option<Sender<Job>>,
    done: Receiver<Done>,
    /// Newest first.
    solved: Vec<Arc<Solved>>,
    /// The suffix being solved, and since when.
    pending: Option<(Key, Instant)>,
    /// The library being written: (solution, first position).
    pending_library: Option<(Arc<Solved>, usize)>,
    /// The newest library written and not yet published: (solution, first, blob).
    ready: Option<(Arc<Solved>, usize, Vec<u8>)>,
    /// Set by the loop's `wanted`, taken by its `build`.
    pub next: Option<Next>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// Exact solves finished so far.
    pub solves: u64,
}

impl Anytime {
    pub fn new(
        store: Served,
        mission: &Mission,
        grid: &Grid,
        hash: u64,
    ) -> anyhow::Result<Anytime> {
        let (jobs, rx) = unbounded::<Job>();
        let (tx, done) = unbounded::<Done>();
        let (mission, grid) = (mission.clone(), grid.clone());
        let thread = std::thread::Builder::new()
            .name("exact-solve".into())
            .spawn(move || solve_loop(rx, tx, mission, grid, hash))?;
        Ok(Anytime {
            store,
            jobs: Some(jobs),
            done,
            solved: Vec::new(),
            pending: None,
            pending_library: None,
            ready: None,
            next: None,
            thread: Some(thread),
            solves: 0,
        })
    }

    /// Take in finished solves and libraries (never waits).
    pub fn collect(&mut self) {
        loop {
            match self.done.try_recv() {
                Ok(d) => {
                    let s = &d.sol;
                    if d.new {
                        self.solves += 1;
                        let waited = self
                            .pending
                            .take_if(|(k, _)| *k == s.key)
                            .map(|(_, t)| t.elapsed().as_secs_f64())
                            .unwrap_or(s.wall_seconds);
                        info!(
                            "compiler: exact policies of a {}-position plan ready {waited:.3} s after they were asked for ({:.3} s CPU; {} kB as runs; library {} kB, {:.3} s CPU)",
                            s.policies.len(),
                            s.cpu_seconds,
                            s.policies.iter().map(|r| r.bytes()).sum::<usize>() / 1024,
                            d.blob.as_ref().map_or(0, |b| b.len() / 1024),
                            d.library_cpu_seconds
                        );
                        self.solved.retain(|o| o.key != s.key);
                        self.solved.insert(0, Arc::clone(s));
                        self.solved.truncate(KEEP);
                    } else {
                        self.pending_library = None;
                    }
                    // Only the newest library is kept (an older one is for a plan
                    // position already passed): one blob at a time in memory.
                    self.ready = d.blob.map(|b| (d.sol, d.first, b));
                }
                Err(TryRecvError::Empty) => return,
                Err(TryRecvError::Disconnected) => {
                    if self.pending.take().is_some() {
                        warn!("compiler: the exact solve thread is gone; serving regions only");
                    }
                    self.pending_library = None;
                    return;
                }
            }
        }
    }

    /// A solution covering `plan[position..]`: (its first position, it).
    pub fn exact_for(&self, plan: &[PlanEntry], position: usize) -> Option<(usize, Arc<Solved>)> {
        self.solved.iter().find_map(|s| {
            let first = plan.len().checked_sub(s.key.len())?;
            (first <= position && key(&plan[first..]) == s.key).then(|| (first, Arc::clone(s)))
        })
    }

    /// The written library of `sol` from `first` on, if it is ready; else it is asked
    /// for (once) and `None` returned: the loop never writes a library itself.
    pub fn library(
        &mut self,
        sol: &Arc<Solved>,
        plan: &[PlanEntry],
        first: usize,
    ) -> Option<Vec<u8>> {
        match self.ready.take() {
            Some((s, f, blob)) if Arc::ptr_eq(&s, sol) && f == first => return Some(blob),
            _ => {}
        }
        let asked = self
            .pending_library
            .as_ref()
            .is_some_and(|(s, f)| Arc::ptr_eq(s, sol) && *f == first);
        if !asked {
            if let Some(jobs) = &self.jobs {
                let job = Job::Library {
                    sol: Arc::clone(sol),
                    plan: plan.to_vec(),
                    first,
                };
                if jobs.send(job).is_ok() {
                    self.pending_library = Some((Arc::clone(sol), first));
                }
            }
        }
        None
    }

    /// Save a published exact library to the store on the solve thread (here if the
    /// thread is gone).
    pub fn save_later(&mut self, run_dir: &Path, epoch: u64, plan_version: u64, blob: Vec<u8>) {
        let job = Job::Save {
            run_dir: run_dir.to_path_buf(),
            epoch,
            plan_version,
            blob,
        };
        let unsent = match &self.jobs {
            Some(jobs) => jobs.send(job).err().map(|e| e.into_inner()),
            None => Some(job),
        };
        if let Some(Job::Save { blob, .. }) = unsent {
            super::publish::save_to_store(run_dir, epoch, plan_version, &blob);
        }
    }

    /// Ask for the exact policies of `plan[position..]` unless they are known or being
    /// solved (a solve for another plan is left to finish: it cannot be cut short).
    pub fn ask(&mut self, mission: &Mission, plan: &[PlanEntry], position: usize) {
        if position >= plan.len() || self.pending.is_some() {
            return;
        }
        if self.exact_for(plan, position).is_some() {
            return;
        }
        let Some(jobs) = &self.jobs else { return };
        let suffix = &plan[position..];
        let mut m = mission.clone();
        m.plan = suffix.to_vec();
        let k = key(suffix);
        if jobs
            .send(Job::Solve {
                key: k.clone(),
                mission: m,
                plan: plan.to_vec(),
                first: position,
            })
            .is_ok()
        {
            info!(
                "compiler: exact solve of positions {position}..{} asked for",
                plan.len()
            );
            self.pending = Some((k, Instant::now()));
        }
    }
}

impl Drop for Anytime {
    fn drop(&mut self) {
        // Closing the job channel ends the thread after its current solve; it is not
        // waited for (a stopping compiler does not finish a solve nobody needs).
        self.jobs = None;
        drop(self.thread.take());
    }
}

/// The solve threads' start: the lowest priority, and under a CPU budget a group of
/// their own with half the compiler's quota (`super::solve_group`).
fn solve_thread_start() {
    lowest_priority();
    super::solve_group::enter();
}

fn solve_loop(jobs: Receiver<Job>, done: Sender<Done>, base: Mission, grid: Grid, hash: u64) {
    solve_thread_start();
    // The solver's parallel loops run on one worker of our own, at our priority:
    // the global pool's workers would run at the publishing loop's priority, and a
    // budget below one core gains nothing from a second thread.
    let pool = match rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .thread_name(|_| "exact-solve-worker".into())
        .start_handler(|_| solve_thread_start())
        .build()
    {
        Ok(p) => p,
        Err(e) => {
            warn!("compiler: no thread for the exact solve ({e}); serving regions only");
            return;
        }
    };
    while let Ok(job) = jobs.recv() {
        let (sol, new, plan, first) = match job {
            Job::Solve {
                key,
                mission,
                plan,
                first,
            } => {
                let start = Instant::now();
                let (policies, cpu_seconds) = pool.install(|| {
                    let cpu0 = thread_cpu_seconds();
                    (solve_runs(&mission, &grid), thread_cpu_seconds() - cpu0)
                });
                let Some(policies) = policies else {
                    warn!("compiler: an exact policy has too many states for runs; serving regions only");
                    return;
                };
                let sol = Arc::new(Solved {
                    key,
                    policies,
                    wall_seconds: start.elapsed().as_secs_f64(),
                    cpu_seconds,
                });
                (sol, true, plan, first)
            }
            Job::Library { sol, plan, first } => (sol, false, plan, first),
            Job::Save {
                run_dir,
                epoch,
                plan_version,
                blob,
            } => {
                super::publish::save_to_store(&run_dir, epoch, plan_version, &blob);
                drop(blob);
                // The blob's pages back to the kernel (the loop's trim after an exact
                // refresh ran before this thread freed it).
                super::memory::trim_heap();
                continue;
            }
        };
        let cpu0 = thread_cpu_seconds();
        // The wire mission's activities and qualities (a suffix mission has the same).
        let blob = match super::exact::library_from_runs(
            &base,
            &grid,
            hash,
            0,
            &plan,
            first,
            &sol.policies,
        ) {
            Ok(b) => Some(b),
            Err(e) => {
                warn!("compiler: cannot write the exact library: {e}");
                None
            }
        };
        let library_cpu_seconds = thread_cpu_seconds() - cpu0;
        // The solve's working memory (value arrays, one plain table at a time) is
        // free now but still resident in this thread's arena: give it back before
        // the loop copies the library into shared memory, or the compiler's peak is
        // both at once.
        super::memory::trim_heap();
        let d = Done {
            sol,
            new,
            first,
            blob,
            library_cpu_seconds,
        };
        if done.send(d).is_err() {
            return;
        }
    }
}

/// The plan's optimal policies as runs: each table is compressed as soon as it is
/// made, so the solve never holds more than one plain table (the same policies, bit
/// for bit, as `solve_plan_policy`'s).
fn solve_runs(mission: &Mission, grid: &Grid) -> Option<Vec<RunPolicy>> {
    if let Some(p) = solve_plan_runs(mission, grid) {
        return Some(p.policies);
    }
    solve_plan_policy(mission, grid)
        .policies
        .iter()
        .map(RunPolicy::from_table)
        .collect()
}

/// Nice 19 for the calling thread only (Linux nice values are per thread): within the
/// process's CPU budget the publishing loop runs first.
fn lowest_priority() {
    // SAFETY: gettid(2) and setpriority(2) take integers and touch no memory of ours.
    let rc = unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 19)
    };
    if rc != 0 {
        warn!(
            "compiler: cannot lower the solve thread's priority: {}",
            std::io::Error::last_os_error()
        );
    }
}

/// CPU time of the calling thread, seconds.
pub(crate) fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the live local `ts`.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return 0.0;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;
    use rover_model::mission;

    #[test]
    fn a_suffix_solve_is_the_whole_plans_policy_from_there_on() {
        // A small mission: the test profile solves slowly.
        let text = include_str!("../../../missions/tight-long.toml");
        let m = mission::parse_str(text, "tight-long").unwrap();
        let grid = Grid::new(&m);
        let whole = solve_plan_policy(&m, &grid);
        let first = m.plan.len() - 3;
        let mut tail = m.clone();
        tail.plan = m.plan[first..].to_vec();
        let part = solve_runs(&tail, &grid).unwrap();
        assert_eq!(part.len(), 3);
        for (i, p) in part.iter().enumerate() {
            assert!(
                p.to_table().table == whole.policies[first + i].table,
                "position {}",
                first + i
            );
        }
    }
}
