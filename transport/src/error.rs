//! Transport errors: which operation failed, and iceoryx2's reason.

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransportError {
    #[error("iceoryx2 {op} failed: {detail}")]
    Ipc { op: &'static str, detail: String },
    #[error("invalid name {name:?}: {detail}")]
    Name { name: String, detail: String },
    #[error("no answer within {0:?}")]
    Timeout(std::time::Duration),
    #[error("the private directory of the process sets {path} is unsafe: {detail}")]
    PrivateDir { path: String, detail: String },
    #[error("payload of {len} bytes exceeds the limit of {max}")]
    TooLarge { len: usize, max: usize },
}

/// Map any iceoryx2 error into a [`TransportError::Ipc`] naming the operation.
pub(crate) fn ipc<E: std::fmt::Debug>(op: &'static str) -> impl FnOnce(E) -> TransportError {
    move |e| TransportError::Ipc {
        op,
        detail: format!("{e:?}"),
    }
}
