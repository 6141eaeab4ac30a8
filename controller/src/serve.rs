//! The controller's main loop.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;
use rover_model::library::LibraryMode;
use rover_model::{heartbeat, Grid, Mission};
use rover_transport::msg::{DecisionRequest, DecisionResponse, DecisionStatus, Expect};
use rover_transport::{
    store, DecisionServer, LibrarySample, LibrarySubscriber, Role, RoleStart, TransportError,
};
use tracing::{debug, info, warn};

use crate::{Args, HeldLibrary};

/// Idle wake-up period (heartbeat, store retry).
const IDLE: Duration = Duration::from_millis(50);
/// Polls of the request port between two looks at the library service while
/// spinning (a few microseconds).
const LIBRARY_POLL_EVERY: u32 = 16;
/// How long a starting controller waits for the compiler's library before it falls
/// back to the store on disk.
const STARTUP_WAIT: Duration = Duration::from_millis(20);

/// The library in force and the counters around it; shared with the executive's
/// fallback (which holds its own copy of the same sample, read-only).
#[derive(Debug)]
pub struct LibraryInForce {
    pub held: Option<HeldLibrary>,
    /// Anytime mode: the region library in force before an exact one replaced it,
    /// kept (on the heap) to answer when a plan change has made the exact policies
    /// stale and the compiler has not yet published the new plan's library.
    pub backup: Option<HeldLibrary>,
    pub switches: u64,
    pub refused: u64,
    role: &'static str,
}

impl LibraryInForce {
    pub fn new(role: &'static str) -> LibraryInForce {
        LibraryInForce {
            held: None,
            backup: None,
            switches: 0,
            refused: 0,
            role,
        }
    }

    pub fn epoch(&self) -> u64 {
        self.held.as_ref().map(|h| h.epoch()).unwrap_or(0)
    }

    /// Adopt `candidate` if it is valid and newer than the library in force.
    pub fn offer(&mut self, candidate: Result<HeldLibrary, crate::HoldError>) -> bool {
        match candidate {
            Ok(h) if h.epoch() > self.epoch() => {
                info!(
                    "{} switched to library epoch {} (region {}, plan version {}, {} bytes, from {}; was epoch {})",
                    self.role,
                    h.epoch(),
                    h.region(),
                    h.plan_version(),
                    h.len(),
                    h.source,
                    self.epoch()
                );
                let exact = h.mode() == LibraryMode::ExactPerPosition;
                match self.held.replace(h) {
                    Some(old) if exact && old.mode() == LibraryMode::RegionPerActivity => {
                        match old.to_heap() {
                            Ok(b) => self.backup = Some(b),
                            Err(e) => warn!("{} cannot keep the region library: {e}", self.role),
                        }
                    }
                    _ if exact => {}
                    _ => self.backup = None,
                }
                self.switches += 1;
                true
            }
            Ok(h) if h.epoch() == self.epoch() => {
                // The same library again (history after a reconnect, or the store's
                // copy of what shared memory already gave): nothing to do.
                debug!("{} already serves library epoch {}", self.role, h.epoch());
                false
            }
            Ok(h) => {
                self.refused += 1;
                warn!(
                    "{} refused library epoch {}: not newer than epoch {} in force",
                    self.role,
                    h.epoch(),
                    self.epoch()
                );
                false
            }
            Err(e) => {
                self.refused += 1;
                warn!("{} refused a library: {e}", self.role);
                false
            }
        }
    }

    /// The decision of the library in force; when a plan change made its exact
    /// policies stale, the region library kept from before. `None`: no library.
    #[inline]
    pub fn decide(&self, req: &DecisionRequest) -> Option<DecisionResponse> {
        let r = self.held.as_ref()?.decide(req);
        if r.status == DecisionStatus::StalePlan as u32 {
            if let Some(b) = &self.backup {
                return Some(b.decide(req));
            }
        }
        Some(r)
    }

    /// Drop the library in force if a table block failed its verification (see
    /// [`HeldLibrary`]); true if it was dropped. The caller then looks for another
    /// one (the store on disk keeps a fully verified copy of each published library).
    pub fn drop_if_corrupt(&mut self) -> bool {
        if !self.held.as_ref().is_some_and(|h| h.is_corrupt()) {
            return false;
        }
        let epoch = self.epoch();
        self.held = None;
        self.refused += 1;
        warn!(
            "{} dropped library epoch {epoch}: a table block is corrupt",
            self.role
        );
        true
    }

    pub fn offer_sample(
        &mut self,
        s: LibrarySample,
        mission: &Mission,
        hash: u64,
        grid: &Grid,
    ) -> bool {
        self.offer(HeldLibrary::from_sample(s, mission, hash, grid))
    }

    /// Load the newest valid library from the store in `run_dir`.
    pub fn offer_store(
        &mut self,
        run_dir: &Path,
        mission: &Mission,
        hash: u64,
        grid: &Grid,
    ) -> bool {
        let (found, errors) = store::load_latest(run_dir);
        for e in errors {
            self.refused += 1;
            warn!("{} refused a stored library: {e}", self.role);
        }
        match found {
            Some((pv, blob)) => self.offer(HeldLibrary::from_bytes(blob, pv, mission, hash, grid)),
            None => false,
        }
    }
}

pub(crate) fn serve(args: &Args) -> anyhow::Result<()> {
    let RoleStart { stop, rm, ns } = args.role.start()?;
    let (mission, hash) = (&rm.wire, rm.hash);
    let grid = Grid::new(mission);
    let (node, waiter) = RoleStart::open_node(Role::Controller, &ns, &args.role)?;
    let server = DecisionServer::open(&node, &ns).context("opening the decision service")?;
    let libs = LibrarySubscriber::open(&node, &ns).context("opening the library service")?;
    let ex = Expect::new(mission, hash);
    let mut lib = LibraryInForce::new("controller");

    // Start-up: the compiler's published library (history), else the store on disk,
    // else the file given on the command line.
    if let Some(s) = waiter.wait_for(STARTUP_WAIT, || libs.latest())? {
        rover_model::testhook::point("library");
        lib.offer_sample(s, mission, hash, &grid);
    }
    if lib.held.is_none() {
        lib.offer_store(&args.role.run_dir, mission, hash, &grid);
    }
    if lib.held.is_none() {
        if let Some(path) = &args.library {
            // A library file (store format) or a bare blob.
            let blob = match rover_model::library::file::load(path) {
                Ok((_, blob)) => blob,
                Err(_) => std::fs::read(path)
                    .with_context(|| format!("reading library {}", path.display()))?,
            };
            lib.offer(HeldLibrary::from_bytes(blob, 0, mission, hash, &grid));
        }
    }
    info!(
        "controller serving on {} (wait {}), library epoch {}",
        ns.as_str(),
        waiter.mode(),
        lib.epoch()
    );

    let (mut served, mut rejected, mut no_library) = (0u64, 0u64, 0u64);
    let mut last_store_try = Instant::now();
    let mut session = waiter.session()?;
    let mut polls = 0u32;
    while !stop.stopped() {
        // The wait's poll answers requests itself: a request is taken by the same
        // look that finds it (as a bare iceoryx2 server does), and nothing else runs
        // between its arrival and its answer.
        session.wait_fresh::<(), TransportError>(IDLE, |fresh| {
            let n = server.serve(|req| answer(req, &ex, &lib, &mut rejected, &mut no_library))?;
            served += n as u64;
            if n > 0 {
                return Ok(Some(()));
            }
            // The library service (libraries are rare, and a look costs as much as
            // the request port's) on every fresh poll (after a wake-up: a new library
            // wakes the controller) and every few polls while spinning.
            polls = polls.wrapping_add(1);
            let look = fresh || polls.is_multiple_of(LIBRARY_POLL_EVERY);
            Ok((look && libs.has_data().unwrap_or(true)).then_some(()))
        })?;
        // A library that came is taken here, between two decisions, never during one.
        let t = Instant::now();
        if let Some(s) = libs.latest()? {
            let got = t.elapsed();
            rover_model::testhook::point("library");
            lib.offer_sample(s, mission, hash, &grid);
            debug!(
                "library receive {got:?}, validation and switch {:?}",
                t.elapsed() - got
            );
        }
        if lib.held.is_none() && last_store_try.elapsed() > Duration::from_millis(500) {
            last_store_try = Instant::now();
            lib.offer_store(&args.role.run_dir, mission, hash, &grid);
        }
        if lib.drop_if_corrupt() {
            // At once, not after the usual retry period.
            lib.offer_store(&args.role.run_dir, mission, hash, &grid);
            last_store_try = Instant::now();
        }
        heartbeat::beat();
    }
    info!(
        "controller stopping: {served} decisions served, {rejected} requests rejected, {no_library} without a library, {} library switches, {} libraries refused",
        lib.switches, lib.refused
    );
    Ok(())
}

/// One decision: validate the request, then read the table in place.
#[inline]
fn answer(
    req: &DecisionRequest,
    ex: &Expect<'_>,
    lib: &LibraryInForce,
    rejected: &mut u64,
    no_library: &mut u64,
) -> DecisionResponse {
    if let Err(e) = req.validate(ex) {
        *rejected += 1;
        warn!("controller rejected decision request seq {}: {e}", req.seq);
        return DecisionResponse::new(req, DecisionStatus::Rejected, lib.epoch(), 0, 0);
    }
    rover_model::testhook::point("decision");
    match lib.decide(req) {
        Some(r) => {
            if r.status != DecisionStatus::Ok as u32 {
                debug!("controller: no decision for {req:?}: status {}", r.status);
            }
            r
        }
        None => {
            *no_library += 1;
            DecisionResponse::new(req, DecisionStatus::NoLibrary, 0, 0, 0)
        }
    }
}
