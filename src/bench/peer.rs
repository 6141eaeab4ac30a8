//! `rover bench latency-peer`: the bare answering process of a baseline (hidden
//! subcommand; the harness spawns it). It stops when its stdin closes.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use super::payload::{req_len, resp_len, Exchange};
use super::wait::WaitMode;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PeerKind {
    /// Bare iceoryx2 request/response server, the process set's service type.
    Iceoryx2,
    /// The same with iceoryx2's default service type (Unix-datagram event).
    Iceoryx2Dgram,
    /// Unix-domain stream socket server.
    Uds,
}

#[derive(clap::Args, Debug)]
pub struct PeerArgs {
    #[arg(long, value_enum)]
    pub kind: PeerKind,
    /// Namespace of the run (service names, socket path).
    #[arg(long)]
    pub ns: String,
    #[arg(long, value_enum)]
    pub wait: WaitMode,
    /// Spin budget of `--wait spin`, microseconds.
    #[arg(long, default_value_t = 50)]
    pub spin_us: u64,
}

pub fn run<E: Exchange>(a: PeerArgs) -> anyhow::Result<ExitCode> {
    let spin = Duration::from_micros(a.spin_us);
    match a.kind {
        PeerKind::Iceoryx2 | PeerKind::Iceoryx2Dgram => {
            let stop = Arc::new(AtomicBool::new(false));
            let s = stop.clone();
            super::child::on_stdin_eof(move || s.store(true, Ordering::Relaxed));
            if a.kind == PeerKind::Iceoryx2 {
                super::raw_ipc::serve::<super::raw_ipc::IpcService, E>(&a.ns, a.wait, spin, &stop)?;
            } else {
                super::raw_ipc::serve::<iceoryx2::prelude::ipc::Service, E>(
                    &a.ns, a.wait, spin, &stop,
                )?;
            }
        }
        PeerKind::Uds => {
            // No shared memory to clean: a harness that goes away ends us at once,
            // even while we wait in accept().
            super::child::on_stdin_eof(|| std::process::exit(0));
            let path = super::uds::socket_path(&a.ns);
            super::uds::serve(&path, req_len::<E>(), resp_len::<E>(), a.wait, spin)?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
