//! What the baselines carry. The raw iceoryx2 and Unix-socket baselines must move
//! the same bytes as the real decision path, so they are generic over a
//! [`Exchange`]: the request/response pair of the decision service and how to make
//! a probe request and recognise its answer.

use std::fmt::Debug;

use iceoryx2::prelude::ZeroCopySend;

/// A request/response pair measured by the baselines.
pub trait Exchange: 'static {
    type Req: Copy + Debug + ZeroCopySend + 'static;
    type Resp: Copy + Debug + ZeroCopySend + 'static;
    /// A request that carries `seq` so its answer can be told from a stale one.
    fn request(seq: u64) -> Self::Req;
    /// The bare server's answer: echo the sequence number, nothing else (the floor).
    fn answer(req: &Self::Req) -> Self::Resp;
    fn seq_of(resp: &Self::Resp) -> u64;
}

/// Bytes of a request / response on the wire of the socket baseline: the same
/// sizes as the shared-memory payloads. The first 8 bytes carry the sequence number.
pub fn req_len<E: Exchange>() -> usize {
    std::mem::size_of::<E::Req>().max(8)
}

pub fn resp_len<E: Exchange>() -> usize {
    std::mem::size_of::<E::Resp>().max(8)
}
