//! Service names: every service of a process set lives under `rover/<ns>/`, so
//! concurrent sets (tests, the latency harness, a running `rover up`) never collide.

use iceoryx2::prelude::ServiceName;

use super::TransportError;

/// The four roles of the process set (plus the `rover up` monitor and tools).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Executive,
    Controller,
    Sim,
    Compiler,
    /// `rover up` itself, `rover uplink`, the latency harness.
    Monitor,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Executive => "executive",
            Role::Controller => "controller",
            Role::Sim => "sim",
            Role::Compiler => "compiler",
            Role::Monitor => "monitor",
        }
    }
}

/// The namespace of one process set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Namespace {
    prefix: String,
}

impl Namespace {
    /// `ns` may contain letters, digits, `-`, `_` and `.`.
    pub fn new(ns: &str) -> Result<Namespace, TransportError> {
        let ok = !ns.is_empty()
            && ns.len() <= 100
            && ns
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
        if !ok {
            return Err(TransportError::Name {
                name: ns.to_string(),
                detail: "use 1..=100 of [A-Za-z0-9._-]".into(),
            });
        }
        Ok(Namespace {
            prefix: format!("rover/{ns}"),
        })
    }

    pub fn as_str(&self) -> &str {
        &self.prefix
    }

    /// The iceoryx2 name of service `name` in this namespace.
    pub fn service(&self, name: &str) -> Result<ServiceName, TransportError> {
        let full = format!("{}/{}", self.prefix, name);
        ServiceName::new(&full).map_err(|e| TransportError::Name {
            name: full,
            detail: format!("{e:?}"),
        })
    }

    /// The wake event of a role.
    pub fn wake(&self, role: Role) -> Result<ServiceName, TransportError> {
        self.service(&format!("event/{}", role.name()))
    }
}
