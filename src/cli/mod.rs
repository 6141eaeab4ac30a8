//! One module per `rover` command. Each has an `Args` (clap) and a `run`.

use std::process::ExitCode;

pub mod bench;
pub mod bench_compile;
pub mod bench_latency;
pub mod bench_regions;
pub mod check;
pub mod compile;
pub mod evaluate;
pub mod export;
pub mod logs;
pub mod report;
pub mod solve;
pub mod top;
pub mod up;
pub mod uplink;

/// An error caused by the user's input (bad file, bad flag): exit status 1.
/// Anything else that reaches `main` is a runtime failure: exit status 2.
#[derive(Debug)]
pub struct UserError(pub String);

impl std::fmt::Display for UserError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UserError {}

/// Build an `anyhow::Error` that exits with status 1.
pub fn user_error(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(UserError(msg.into()))
}

/// Map a command's result to the process exit status, printing errors in one line
/// each on stderr.
pub fn exit(result: anyhow::Result<ExitCode>) -> ExitCode {
    match result {
        Ok(code) => code,
        Err(e) => {
            let user = e.chain().any(|c| c.downcast_ref::<UserError>().is_some());
            eprintln!("rover: error: {:#}", e);
            ExitCode::from(if user { 1 } else { 2 })
        }
    }
}

/// Run a process role: install its tracing subscriber (its name in every line), then
/// run it. Roles report errors through the same exit-status convention.
pub fn role(name: &str, f: impl FnOnce() -> anyhow::Result<()>) -> anyhow::Result<ExitCode> {
    crate::logging::init(name);
    crate::supervisor::watch_parent();
    f().map(|()| ExitCode::SUCCESS)
}
