//! On-board choice of the next entry of a partially ordered plan: the
//! journal record of a choice and its replay. The choice itself is a lookup in the
//! compiler's order table (`rover_model::order_table`), done in `run/order.rs`.
//!
//! A choice is journaled before the chosen activity starts, so a killed executive
//! resumes at the same pair position (the same order); if it dies after an activity
//! ended and before the choice was journaled, it chooses again from the same journaled
//! state (done set and budget), which gives the same entry. Nothing runs twice: the
//! done set only grows, and an entry in it is never chosen again.

use serde::{Deserialize, Serialize};

use crate::state::State;

/// One journaled choice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrderChoice {
    pub episode: u64,
    /// Entries of the partial order done before this choice (bitmask).
    pub done: u64,
    /// The chosen entry (`None`: every entry is done, the episode ends).
    pub entry: Option<u32>,
    /// Its pair-plan position (the plan length when `entry` is `None`).
    pub position: u32,
    /// Flat grid index of the conservative budget the table was read at.
    pub r: u32,
    /// The table answered (false: the entry was the first ready one, see the log).
    pub from_table: bool,
    /// Wall time of the lookup, nanoseconds.
    pub ns: u64,
}

/// Replay of a choice (from `crate::ext::apply`).
pub fn apply(s: &mut State, c: &OrderChoice) {
    s.position = c.position as usize;
    s.order_done = c.done | c.entry.map_or(0, |e| 1u64 << e);
    s.choose_next = false;
    s.level = 0;
    s.quality = 0;
    s.attempt = 0;
}
