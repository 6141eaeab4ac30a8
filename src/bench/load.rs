//! The "other program" that loads the cores: `rover bench load-spin` burns one
//! core in user space until its time is up or its stdin closes, so a crashed
//! harness never leaves spinners behind.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct LoadArgs {
    /// Hard bound on the run time.
    #[arg(long, default_value_t = 120.0)]
    pub seconds: f64,
}

pub fn run(a: LoadArgs) -> anyhow::Result<ExitCode> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    super::child::on_stdin_eof(move || s.store(true, Ordering::Relaxed));
    let end = Instant::now() + Duration::from_secs_f64(a.seconds.clamp(0.0, 3600.0));
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    while !stop.load(Ordering::Relaxed) && Instant::now() < end {
        for _ in 0..10_000 {
            // xorshift: cheap work the optimiser cannot remove.
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
        }
        std::hint::black_box(x);
    }
    Ok(ExitCode::SUCCESS)
}

/// Spinner processes, one per core, for the loaded run; ended on drop.
pub struct Load {
    procs: Vec<super::child::Proc>,
}

impl Load {
    pub fn start(n: usize, logs: &std::path::Path) -> anyhow::Result<Load> {
        let args: Vec<String> = ["bench", "load-spin", "--seconds", "300"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let procs = (0..n.max(1))
            .map(|i| {
                super::child::Proc::spawn(&format!("load-spin {i}"), &args, &logs.join("load.log"))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        // Let the scheduler see them as CPU hogs before anything is measured.
        std::thread::sleep(Duration::from_millis(200));
        Ok(Load { procs })
    }

    pub fn count(&self) -> usize {
        self.procs.len()
    }
}
