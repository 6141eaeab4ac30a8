//! Asking for a decision: the controller within the deadline, else the executive's
//! own read-only copy of the same library, else the most conservative module.

use std::time::{Duration, Instant};

use rover_controller::LibraryInForce;
use rover_model::{Grid, Mission};
use rover_transport::msg::{DecisionRequest, DecisionStatus, Expect};
use rover_transport::{DecisionClient, LibrarySubscriber, TransportError};
use tracing::{debug, warn};

use crate::record::DecisionSource;

/// A decision and where it came from.
#[derive(Debug, Clone, Copy)]
pub struct Decision {
    pub module: u32,
    pub source: DecisionSource,
    pub epoch: u64,
    /// Round trip to the controller (0 when it did not answer in time).
    pub ns: u64,
}

/// What a decision is about.
#[derive(Debug, Clone, Copy)]
pub struct Query<'a> {
    pub plan_version: u64,
    pub position: usize,
    pub activity: usize,
    pub level: usize,
    pub quality: usize,
    /// Resources as the policies see them: the conservative budget in base units.
    pub resources: &'a [u64],
}

pub struct Decider {
    pub client: DecisionClient,
    pub libs: LibrarySubscriber,
    pub lib: LibraryInForce,
    pub deadline: Duration,
    seq: u64,
    pub timeouts: u64,
    pub refused_answers: u64,
}

impl Decider {
    pub fn new(client: DecisionClient, libs: LibrarySubscriber, deadline: Duration) -> Decider {
        Decider {
            client,
            libs,
            lib: LibraryInForce::new("executive"),
            deadline,
            seq: 0,
            timeouts: 0,
            refused_answers: 0,
        }
    }

    /// Take in a newer library for the fallback, if one was published.
    pub fn refresh_library(
        &mut self,
        mission: &Mission,
        hash: u64,
        grid: &Grid,
    ) -> Result<(), TransportError> {
        if let Some(s) = self.libs.latest()? {
            self.lib.offer_sample(s, mission, hash, grid);
        }
        // A fallback copy found corrupt (a table block failed verification) is no use.
        self.lib.drop_if_corrupt();
        Ok(())
    }

    fn request(&mut self, hash: u64, q: &Query<'_>) -> DecisionRequest {
        self.seq += 1;
        DecisionRequest::new(
            hash,
            self.seq,
            q.plan_version,
            q.position as u32,
            q.activity as u32,
            q.level as u32,
            q.quality as u32,
            q.resources,
        )
    }

    /// Ask the controller; never waits past the deadline.
    pub fn decide(
        &mut self,
        ex: &Expect<'_>,
        q: &Query<'_>,
        conservative: impl FnOnce() -> u32,
    ) -> Result<Decision, TransportError> {
        let req = self.request(ex.mission_hash, q);
        let start = Instant::now();
        let pending = self.client.send(&req)?;
        match self.client.wait(&pending, self.deadline) {
            Ok(resp) => {
                let ns = start.elapsed().as_nanos() as u64;
                match resp.validate(ex, &req) {
                    Ok(DecisionStatus::Ok) => {
                        return Ok(Decision {
                            module: resp.module,
                            source: DecisionSource::Controller,
                            epoch: resp.epoch,
                            ns,
                        })
                    }
                    Ok(status) => {
                        self.refused_answers += 1;
                        debug!("controller answered {status:?} for seq {}", req.seq);
                    }
                    Err(e) => {
                        self.refused_answers += 1;
                        warn!("executive rejected a decision response: {e}");
                    }
                }
            }
            Err(TransportError::Timeout(_)) => self.timeouts += 1,
            Err(e) => return Err(e),
        }
        Ok(self.fallback(&req, conservative))
    }

    /// The same library, read-only, else the most conservative admissible module.
    pub fn fallback(&self, req: &DecisionRequest, conservative: impl FnOnce() -> u32) -> Decision {
        if let Some(r) = self.lib.decide(req) {
            if r.status == DecisionStatus::Ok as u32 {
                return Decision {
                    module: r.module,
                    source: DecisionSource::FallbackLibrary,
                    epoch: r.epoch,
                    ns: 0,
                };
            }
        }
        Decision {
            module: conservative(),
            source: DecisionSource::FallbackConservative,
            epoch: 0,
            ns: 0,
        }
    }

    /// Probe until the controller answers with a library (start-up), or `timeout`.
    pub fn wait_for_controller(
        &mut self,
        ex: &Expect<'_>,
        q: &Query<'_>,
        timeout: Duration,
        stop: &dyn Fn() -> bool,
    ) -> Result<bool, TransportError> {
        let start = Instant::now();
        while start.elapsed() < timeout && !stop() {
            let req = self.request(ex.mission_hash, q);
            let pending = self.client.send(&req)?;
            match self.client.wait(&pending, Duration::from_millis(50)) {
                Ok(resp)
                    if resp
                        .validate(ex, &req)
                        .is_ok_and(|s| s != DecisionStatus::NoLibrary) =>
                {
                    return Ok(true)
                }
                Ok(_) => std::thread::sleep(Duration::from_millis(20)),
                Err(TransportError::Timeout(_)) => {}
                Err(e) => return Err(e),
            }
            rover_model::heartbeat::beat();
        }
        Ok(false)
    }
}
