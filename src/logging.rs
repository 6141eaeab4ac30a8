//! One tracing subscriber per process, with the process's role name in every line.
//!
//! Lines go to stderr; the supervisor redirects each child's stderr into the run
//! directory (`logs/<role>.log`). `RUST_LOG` selects the level (default `info`). A
//! line that cannot be written is dropped.

use tracing_subscriber::EnvFilter;

pub fn init(role: &str) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let role = role.to_string();
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(|| LineWriter(Vec::new()))
        .with_target(false)
        .with_ansi(false)
        // A log that cannot be written (its disk full) loses lines, nothing else: by
        // default the subscriber reports the failed write with `eprintln!`, which
        // panics on that same stderr, and a role would stop deciding over its log.
        .log_internal_errors(false)
        .event_format(RoleFormat { role })
        .try_init();
}

struct RoleFormat {
    role: String,
}

impl<S, N> tracing_subscriber::fmt::FormatEvent<S, N> for RoleFormat
where
    S: tracing::Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>,
    N: for<'a> tracing_subscriber::fmt::FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &tracing_subscriber::fmt::FmtContext<'_, S, N>,
        mut writer: tracing_subscriber::fmt::format::Writer<'_>,
        event: &tracing::Event<'_>,
    ) -> std::fmt::Result {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        write!(
            writer,
            "{}.{:06} {:>5} [{} {}] ",
            now.as_secs(),
            now.subsec_micros(),
            event.metadata().level(),
            self.role,
            std::process::id()
        )?;
        ctx.field_format().format_fields(writer.by_ref(), event)?;
        writeln!(writer)
    }
}

/// One event's text, written to stderr in one piece when the event is done, with any
/// progress bar taken off the screen meanwhile (`crate::progress`).
struct LineWriter(Vec<u8>);

impl std::io::Write for LineWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for LineWriter {
    fn drop(&mut self) {
        if !self.0.is_empty() {
            let bytes = std::mem::take(&mut self.0);
            crate::progress::suspend(|| {
                let _ = std::io::Write::write_all(&mut std::io::stderr().lock(), &bytes);
            });
        }
    }
}
