//! The controller process: answers decision requests from the
//! policy library in force, read in place from the compiler's shared-memory sample.
//! It never computes a policy. Between two decisions it switches to a newer library
//! (higher epoch) once that library has been validated; a torn, foreign or older
//! library is refused and counted.

pub mod held;
mod serve;

pub use held::{HeldLibrary, HoldError};
pub use serve::LibraryInForce;

use std::path::PathBuf;

use rover_transport::{push_path, RoleArgs, RoleCommandLine};

/// Command line of the `controller` role (spawned by `rover up`).
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct Args {
    #[command(flatten)]
    pub role: RoleArgs,
    /// Serve this library file until the compiler publishes one (benchmarks, tests).
    #[arg(long)]
    pub library: Option<PathBuf>,
}

impl RoleCommandLine for Args {
    fn to_args(&self) -> Vec<String> {
        let mut v = self.role.to_args();
        push_path(&mut v, "--library", &self.library);
        v
    }
}

/// Entry point of the role.
pub fn run(args: Args) -> anyhow::Result<()> {
    serve::serve(&args)
}
