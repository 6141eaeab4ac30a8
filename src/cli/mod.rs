//! One module per `rover` command. Each has an `Args` (clap) and a `run`.

use std::io::Write;
use std::process::ExitCode;

pub mod bench;
pub mod bench_budget;
pub mod bench_compile;
pub mod bench_latency;
pub mod bench_regions;
pub mod check;
pub mod compile;
pub mod evaluate;
pub mod export;
pub mod journal;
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

/// Write a command's output to stdout. A failed write (a full disk, a closed pipe) is
/// the command's runtime failure (exit status 2), not a panic: `println!` panics with
/// a backtrace when stdout cannot be written. Use through [`outln!`](crate::outln) and
/// [`out!`](crate::out).
pub fn write_out(args: std::fmt::Arguments<'_>) -> anyhow::Result<()> {
    std::io::stdout()
        .lock()
        .write_fmt(args)
        .map_err(|e| anyhow::Error::new(OutputError(e)))
}

/// Stdout could not be written.
#[derive(Debug)]
pub struct OutputError(pub std::io::Error);

impl std::fmt::Display for OutputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cannot write the output to stdout: {}", self.0)
    }
}

impl std::error::Error for OutputError {}

/// A diagnostic line on stderr (progress, warnings of a command). A stderr that cannot
/// be written loses the line and nothing else: the command's result does not depend
/// on its diagnostics, and `eprintln!` would panic.
pub fn write_err(args: std::fmt::Arguments<'_>) {
    let _ = std::io::stderr().lock().write_fmt(args);
}

/// `println!` that returns an error instead of panicking when stdout fails.
#[macro_export]
macro_rules! outln {
    () => {
        $crate::cli::write_out(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::cli::write_out(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` that returns an error instead of panicking when stdout fails.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::cli::write_out(format_args!($($arg)*))
    };
}

/// `eprintln!` that never panics (see [`write_err`]).
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::cli::write_err(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// Map a command's result to the process exit status, printing errors in one line
/// each on stderr. Output still buffered is flushed first: a stdout that cannot take
/// it is a runtime failure (exit status 2), and so is a stderr that cannot take the
/// error line (the user would otherwise see nothing and a user error's status).
pub fn exit(result: anyhow::Result<ExitCode>) -> ExitCode {
    let result = result.and_then(|code| {
        std::io::stdout()
            .lock()
            .flush()
            .map_err(|e| anyhow::Error::new(OutputError(e)))?;
        Ok(code)
    });
    match result {
        Ok(code) => code,
        Err(e) => {
            let user = e.chain().any(|c| c.downcast_ref::<UserError>().is_some());
            let printed = writeln!(std::io::stderr().lock(), "rover: error: {:#}", e);
            ExitCode::from(if user && printed.is_ok() { 1 } else { 2 })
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
