//! Progress bars for long work (`indicatif`), on stderr and only when stderr is a
//! terminal and the command was not asked for `--json`: a pipe, a file or a script
//! sees exactly what it saw before. While a bar is shown, log lines are printed above
//! it (`src/logging.rs` writes through [`suspend`]) instead of breaking it.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};

static ACTIVE: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// A bar is drawn at all (stderr is a terminal, no `--json`).
pub fn wanted(json: bool) -> bool {
    !json && std::io::stderr().is_terminal()
}

/// The bar on screen: cleared on drop.
pub struct Bar(ProgressBar);

impl Bar {
    fn show(pb: ProgressBar) -> Bar {
        if let Ok(mut a) = ACTIVE.lock() {
            *a = Some(pb.clone());
        }
        Bar(pb)
    }

    /// A bar of `len` steps (hidden unless [`wanted`]).
    pub fn new(len: u64, what: &str, json: bool) -> Bar {
        if !wanted(json) {
            return Bar(ProgressBar::hidden());
        }
        let pb = ProgressBar::new(len);
        pb.set_style(
            ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} {elapsed} (eta {eta})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        pb.set_message(what.to_string());
        Bar::show(pb)
    }

    /// A spinner for work of unknown length (hidden unless [`wanted`]).
    pub fn spinner(what: &str, json: bool) -> Bar {
        if !wanted(json) {
            return Bar(ProgressBar::hidden());
        }
        let pb = ProgressBar::new_spinner();
        pb.set_style(
            ProgressStyle::with_template("{spinner} {msg} {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        pb.set_message(what.to_string());
        pb.enable_steady_tick(Duration::from_millis(120));
        Bar::show(pb)
    }

    pub fn set(&self, pos: u64) {
        self.0.set_position(pos);
    }

    pub fn inc(&self) {
        self.0.inc(1);
    }

    pub fn message(&self, msg: &str) {
        self.0.set_message(msg.to_string());
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.0.finish_and_clear();
        if let Ok(mut a) = ACTIVE.lock() {
            *a = None;
        }
    }
}

/// Run `f` (which writes to stderr) with the bar on screen taken away meanwhile.
pub fn suspend<R>(f: impl FnOnce() -> R) -> R {
    let pb = ACTIVE.lock().ok().and_then(|a| a.clone());
    match pb {
        Some(pb) => pb.suspend(f),
        None => f(),
    }
}
