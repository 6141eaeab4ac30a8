//! The controller process (DESIGN section 5).

/// Command line of the `controller` role (spawned by `rover up`).
#[derive(clap::Args, Debug, Clone)]
pub struct Args {}

/// Entry point of the role.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("the controller role is not implemented yet")
}
