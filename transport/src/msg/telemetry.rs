//! Sim -> anyone: the hardware state.

use iceoryx2::prelude::ZeroCopySend;

use super::{Expect, MsgError, PROTOCOL_VERSION};
use rover_model::mission::MAX_RESOURCES;

/// Published by the sim after each executed command.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("rover.Telemetry.v1")]
pub struct Telemetry {
    pub version: u32,
    pub n_resources: u32,
    pub mission_hash: u64,
    pub episode: u64,
    pub sim_time_us: u64,
    pub commands_executed: u64,
    pub duplicates_answered: u64,
    pub rejected: u64,
    /// Resources left on the hardware after the last command (base units).
    pub resources: [u64; MAX_RESOURCES],
}

impl Telemetry {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        mission_hash: u64,
        episode: u64,
        sim_time_us: u64,
        commands_executed: u64,
        duplicates_answered: u64,
        rejected: u64,
        resources: &[u64],
    ) -> Telemetry {
        Telemetry {
            version: PROTOCOL_VERSION,
            n_resources: resources.len().min(MAX_RESOURCES) as u32,
            mission_hash,
            episode,
            sim_time_us,
            commands_executed,
            duplicates_answered,
            rejected,
            resources: super::to_wire(resources),
        }
    }

    pub fn validate(&self, ex: &Expect<'_>) -> Result<(), MsgError> {
        ex.header(self.version, self.mission_hash)?;
        let n = ex.resources(self.n_resources)?;
        ex.amounts(n, &self.resources)
    }
}
