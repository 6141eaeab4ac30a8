//! The payload every path carries: the decision service's own message types, so
//! the raw iceoryx2 floor moves exactly the bytes of a decision and the Unix
//! socket moves as many (size_of DecisionRequest / DecisionResponse).

use rover_transport::msg::{DecisionRequest, DecisionResponse, DecisionStatus};

use super::payload::Exchange;

pub struct Decision;

impl Exchange for Decision {
    type Req = DecisionRequest;
    type Resp = DecisionResponse;

    fn request(seq: u64) -> DecisionRequest {
        DecisionRequest::new(0, seq, 0, 0, 0, 0, 0, &[0])
    }

    fn answer(req: &DecisionRequest) -> DecisionResponse {
        DecisionResponse::new(req, DecisionStatus::Ok, 0, 0, 0)
    }

    fn seq_of(resp: &DecisionResponse) -> u64 {
        resp.seq
    }
}
