//! The compiler process's main loop.

use std::time::Duration;

use rover_model::library::LibraryMode;
use rover_model::{heartbeat, Grid, Mission, PlanEntry};
use rover_transport::msg::{CompilerAck, Expect, Progress};
use rover_transport::{LibraryPublisher, Receiver, Role, RoleStart, Sender, Topic};
use tracing::{debug, info, warn};

use super::exact::{self, ExactCache};
use super::publish::{publish, Published};
use super::serving::Served;
use super::{regions, Args, Policy};

/// Idle period: heartbeat and `update_connections` (late subscribers get the
/// history sample within this).
const IDLE: Duration = Duration::from_millis(10);

/// What the executive last said.
struct Seen {
    episode: u64,
    plan: Vec<PlanEntry>,
    plan_version: u64,
    position: usize,
    /// The conservative budget (base units) the policies see.
    resources: Vec<u64>,
}

enum Mode {
    Exact(ExactCache),
    /// An extension mission: exact only, see `super::ext`.
    Ext(Box<super::exact_extended::ExtCache>),
    /// A partially ordered plan run by its order table, see `super::order`.
    Order(Box<super::order::OrderMode>),
    Regions(Box<Served>),
    /// Regions first, exact when solved, see `super::anytime`.
    Anytime(Box<super::anytime::Anytime>),
}

pub(crate) fn run(args: Args) -> anyhow::Result<()> {
    super::memory::fixed_mmap_threshold();
    let RoleStart { stop, rm, ns } = args.role.start()?;
    // The wire mission (the mission itself for a base file, see `rover_model::wire`).
    let (mission, hash) = (rm.wire.clone(), rm.hash);
    let policy = Policy::parse(&args.policy)?;
    let grid = Grid::new(&mission);
    let run_dir = args.role.run_dir.clone();
    let mut mode = match (&args.partial_order, policy) {
        (Some(path), Policy::Exact) => {
            Mode::Order(Box::new(super::order::OrderMode::new(path, &rm, &run_dir)?))
        }
        (Some(_), Policy::Regions { .. } | Policy::Anytime { .. }) => {
            anyhow::bail!(super::order::REGIONS_REFUSED)
        }
        (None, policy) => match policy {
            Policy::Exact if rm.extended() => {
                Mode::Ext(Box::new(super::exact_extended::ExtCache::new(rm)))
            }
            Policy::Regions { .. } | Policy::Anytime { .. } if rm.extended() => {
                anyhow::bail!(super::exact_extended::REGIONS_REFUSED)
            }
            Policy::Exact => Mode::Exact(ExactCache::default()),
            Policy::Regions { n, estimator } => Mode::Regions(Box::new(regions::load_or_build(
                &mission,
                &grid,
                n,
                estimator,
                args.store.as_deref(),
                &run_dir,
            )?)),
            Policy::Anytime { n, estimator } => {
                let store = regions::load_or_build(
                    &mission,
                    &grid,
                    n,
                    estimator,
                    args.store.as_deref(),
                    &run_dir,
                )?;
                Mode::Anytime(Box::new(super::anytime::Anytime::new(
                    store, &mission, &grid, hash,
                )?))
            }
        },
    };
    let (node, waiter) = RoleStart::open_node(Role::Compiler, &ns, &args.role)?;
    let progress = Receiver::<Progress>::open(&node, &ns, Topic::PROGRESS)?;
    let publisher = LibraryPublisher::open(&node, &ns, 1 << 16)?;
    let acks = Sender::<CompilerAck>::open(&node, &ns, Topic::ACK, &[Role::Executive])?;
    let ex = Expect::new(&mission, hash);
    let mut epoch = super::publish::latest_epoch(&run_dir);
    let mut rejected = 0u64;

    let mut seen = Seen {
        episode: u64::MAX,
        plan: mission.plan.clone(),
        plan_version: 1,
        position: 0,
        resources: mission.initial(),
    };
    // A restarted compiler learns where the executive is from the progress history.
    if let Some(p) = waiter.wait_for(Duration::from_millis(20), || progress.try_recv())? {
        absorb(&ex, &p, &mut seen, &mut rejected);
    }
    info!(
        "compiler up on {} (policy {policy}, last stored epoch {epoch})",
        ns.as_str()
    );
    let mut published: Option<Published> = None;
    let mut refreshes = 0u64;
    let mut last_ack: Option<(u64, u64, usize)> = None;
    let mut session = waiter.session()?;
    let mut cost = LoopCost::default();
    while !stop.stopped() {
        let cpu0 = super::anytime::thread_cpu_seconds();
        let mut heard = false;
        while let Some(p) = progress.try_recv()? {
            absorb(&ex, &p, &mut seen, &mut rejected);
            heard = true;
        }
        let mut exact_published = false;
        if let Some(reason) = wanted(&mut mode, &mission, &grid, &seen, published.as_ref()) {
            epoch += 1;
            let (blob, region, lib_mode) = build(&mut mode, &mission, &grid, hash, epoch, &seen)?;
            let anytime_exact =
                lib_mode == LibraryMode::ExactPerPosition && matches!(mode, Mode::Anytime(_));
            if lib_mode == LibraryMode::ExactPerPosition {
                // Copying tens of MB into shared memory and saving them to the store
                // takes seconds of wall time under a small `--cpu-budget`: not a hang.
                heartbeat::quiet_for(Duration::from_secs(120));
                exact_published = true;
            }
            published = Some(publish(
                &publisher,
                &run_dir,
                hash,
                lib_mode,
                epoch,
                region,
                seen.plan_version,
                seen.position,
                &blob,
                &reason,
                !anytime_exact,
            )?);
            if anytime_exact {
                if let Mode::Anytime(a) = &mut mode {
                    a.save_later(&run_dir, epoch, seen.plan_version, blob);
                }
            }
            refreshes += 1;
            if lib_mode == LibraryMode::ExactPerPosition {
                after_exact_refresh(refreshes);
            }
        }
        // Tell the executive which library goes with what it reported (after the
        // library itself, so the controller has it before the next request).
        let at = (seen.episode, seen.plan_version, seen.position);
        if let (Some(p), true) = (&published, last_ack != Some(at)) {
            acks.send(&CompilerAck::new(
                hash,
                at.0,
                at.1,
                at.2 as u32,
                epoch,
                p.region,
            ))?;
            last_ack = Some(at);
        }
        let _ = publisher.update_connections();
        heartbeat::beat();
        if heard || exact_published {
            cost.add(exact_published, super::anytime::thread_cpu_seconds() - cpu0);
        }
        session.wait_until(IDLE, || progress.has_data().unwrap_or(true))?;
    }
    info!(
        "compiler stopping: {refreshes} libraries published, {rejected} progress messages rejected; {}",
        cost
    );
    Ok(())
}

/// CPU time of the publishing loop (its thread only) per progress message answered:
/// what one OC re-estimate costs the compiler's budget.
#[derive(Default)]
struct LoopCost {
    answers: u64,
    answer_seconds: f64,
    answer_max: f64,
    exact: u64,
    exact_seconds: f64,
}

impl LoopCost {
    fn add(&mut self, exact: bool, seconds: f64) {
        if exact {
            self.exact += 1;
            self.exact_seconds += seconds;
        } else {
            self.answers += 1;
            self.answer_seconds += seconds;
            self.answer_max = self.answer_max.max(seconds);
        }
    }
}

impl std::fmt::Display for LoopCost {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the loop's CPU per progress message answered: {:.3} ms mean, {:.3} ms max over {}; per exact library published: {:.3} ms over {}",
            1e3 * self.answer_seconds / self.answers.max(1) as f64,
            1e3 * self.answer_max,
            self.answers,
            1e3 * self.exact_seconds / self.exact.max(1) as f64,
            self.exact
        )
    }
}

/// After an exact library (tens of MB of blob, freed by now, and the solve thread's
/// arena): give the free heap pages back to the kernel (glibc keeps the top of the
/// heap and the arenas' free chunks otherwise) and log the footprint. Not after a
/// region library: those come at every activity, the pages would only be faulted in
/// again, and the work would land just when the next decisions are made.
fn after_exact_refresh(refreshes: u64) {
    super::memory::trim_heap();
    if let Some((rss, hwm)) = super::regions::rss_kb() {
        info!(
            "compiler after refresh {refreshes} (exact): RSS {} MB, peak {} MB",
            rss / 1024,
            hwm / 1024
        );
    }
}

fn absorb(ex: &Expect<'_>, p: &Progress, seen: &mut Seen, rejected: &mut u64) {
    match p.validate(ex) {
        Ok(plan) => {
            seen.plan = plan;
            seen.episode = p.episode;
            seen.plan_version = p.plan_version;
            seen.position = p.plan_position as usize;
            seen.resources = p.budget[..p.n_resources as usize].to_vec();
        }
        Err(e) => {
            *rejected += 1;
            warn!("compiler rejected a progress message: {e}");
        }
    }
}

/// Whether a new library is needed, and why.
fn wanted(
    mode: &mut Mode,
    mission: &Mission,
    grid: &Grid,
    seen: &Seen,
    last: Option<&Published>,
) -> Option<String> {
    let Some(last) = last else {
        if let Mode::Anytime(a) = mode {
            // From the first decision: the region library (a restarted compiler
            // starts its exact solve again).
            a.ask(mission, &seen.plan, seen.position);
            let region = region_now(&mut a.store, mission, grid, seen).unwrap_or(0);
            a.next = Some(super::anytime::Next::Region(region));
        }
        return Some("start-up".into());
    };
    match mode {
        Mode::Exact(_) | Mode::Ext(_) | Mode::Order(_) => (seen.plan_version != last.plan_version)
            .then(|| {
                format!(
                    "plan version {} -> {}",
                    last.plan_version, seen.plan_version
                )
            }),
        Mode::Anytime(a) => {
            a.collect();
            let exact = a.exact_for(&seen.plan, seen.position);
            if exact.is_none() {
                a.ask(mission, &seen.plan, seen.position);
            }
            let last_exact_fresh = last.mode == LibraryMode::ExactPerPosition
                && last.plan_version == seen.plan_version;
            match exact {
                Some(_) if last_exact_fresh => None,
                Some((first, sol)) => match a.library(&sol, &seen.plan, first) {
                    Some(blob) => {
                        let reason = format!(
                            "exact policies of positions {first}..{} solved ({:.3} s CPU), plan version {}",
                            seen.plan.len(),
                            sol.cpu_seconds,
                            seen.plan_version
                        );
                        a.next = Some(super::anytime::Next::Exact { blob });
                        Some(reason)
                    }
                    // Solved, its library being written on the solve thread: the
                    // region library until then.
                    None => anytime_region(a, mission, grid, seen, last),
                },
                None => anytime_region(a, mission, grid, seen, last),
            }
        }
        Mode::Regions(store) => {
            let region = region_now(store, mission, grid, seen)?;
            debug!(
                "compiler: OC re-estimated at position {}: region {region}",
                seen.position
            );
            (region != last.region).then(|| {
                format!(
                    "OC estimate moved from region {} to region {region} at position {}",
                    last.region, seen.position
                )
            })
        }
    }
}

/// Anytime mode without an exact library to publish: the region library when the
/// exact one in force is stale or the OC estimate moved to another region.
fn anytime_region(
    a: &mut super::anytime::Anytime,
    mission: &Mission,
    grid: &Grid,
    seen: &Seen,
    last: &Published,
) -> Option<String> {
    if last.mode == LibraryMode::ExactPerPosition && last.plan_version == seen.plan_version {
        // The exact library in force is fresh: no region choice to make.
        return None;
    }
    let region = region_now(&mut a.store, mission, grid, seen)?;
    let reason = if last.mode == LibraryMode::ExactPerPosition {
        format!(
            "plan version {} -> {}: the exact policies are stale, region {region} until they are solved again",
            last.plan_version, seen.plan_version
        )
    } else if region != last.region {
        format!(
            "OC estimate moved from region {} to region {region} at position {}",
            last.region, seen.position
        )
    } else {
        return None;
    };
    a.next = Some(super::anytime::Next::Region(region));
    Some(reason)
}

fn region_now(store: &mut Served, _mission: &Mission, grid: &Grid, seen: &Seen) -> Option<u32> {
    let rest = seen.plan.get(seen.position..).filter(|r| !r.is_empty())?;
    let flat = grid.flat(&grid.point(&seen.resources));
    Some(store.region_for(rest, flat))
}

fn build(
    mode: &mut Mode,
    mission: &Mission,
    grid: &Grid,
    hash: u64,
    epoch: u64,
    seen: &Seen,
) -> anyhow::Result<(Vec<u8>, u32, LibraryMode)> {
    match mode {
        Mode::Exact(cache) => {
            let sol = cache.solution(mission, grid, &seen.plan);
            let blob = exact::library(mission, grid, hash, epoch, &seen.plan, sol)?;
            Ok((blob, 0, LibraryMode::ExactPerPosition))
        }
        Mode::Ext(cache) => Ok((
            cache.library(epoch, &seen.plan)?,
            0,
            LibraryMode::ExactPerPosition,
        )),
        Mode::Order(o) => Ok((
            o.library(epoch, &seen.plan)?,
            0,
            LibraryMode::ExactPerPosition,
        )),
        Mode::Regions(store) => {
            let region = region_now(store, mission, grid, seen).unwrap_or(0);
            let blob = store.library(region, epoch)?;
            Ok((blob, region, LibraryMode::RegionPerActivity))
        }
        Mode::Anytime(a) => match a.next.take() {
            Some(super::anytime::Next::Exact { mut blob }) => {
                // Written on the solve thread; only its epoch is ours to set.
                rover_model::library::restamp_epoch(&mut blob, epoch)?;
                Ok((blob, 0, LibraryMode::ExactPerPosition))
            }
            Some(super::anytime::Next::Region(region)) => {
                let blob = a.store.library(region, epoch)?;
                Ok((blob, region, LibraryMode::RegionPerActivity))
            }
            None => {
                let region = region_now(&mut a.store, mission, grid, seen).unwrap_or(0);
                let blob = a.store.library(region, epoch)?;
                Ok((blob, region, LibraryMode::RegionPerActivity))
            }
        },
    }
}
