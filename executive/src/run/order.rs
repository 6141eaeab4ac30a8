//! The order-choice hook of the executive loop (record in `crate::record`): at every
//! activity boundary of a partially ordered plan, the next entry is read from the
//! compiler's order table at the done set and the budget's grid point, and journaled.

use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use rover_model::heartbeat;
use rover_model::order_table::OrderTable;
use tracing::{info, warn};

use super::Exec;
use crate::record::ExtRecord;
use crate::record::OrderChoice;
use crate::record::Record;

/// Read the order table, waiting (bounded) for the compiler to write it.
pub(super) fn load_table(
    path: &std::path::Path,
    hash: u64,
    plan: &[rover_model::PlanEntry],
    limit: Duration,
    stopped: &dyn Fn() -> bool,
) -> anyhow::Result<Option<OrderTable>> {
    let start = Instant::now();
    loop {
        match OrderTable::read(path, hash) {
            Ok(t) => {
                let ours: Vec<(u32, u64)> = plan
                    .iter()
                    .map(|e| (e.activity as u32, e.weight.to_bits()))
                    .collect();
                if t.plan != ours {
                    bail!(
                        "the order table {} is for another pair plan ({} positions, the mission has {})",
                        path.display(),
                        t.plan.len(),
                        ours.len()
                    );
                }
                info!(
                    "executive: order table {} ({}): {} sets, {} runs, {} pairs",
                    path.display(),
                    t.method,
                    t.sets.len(),
                    t.runs(),
                    t.pairs.len()
                );
                return Ok(Some(t));
            }
            Err(rover_model::order_table::OrderTableError::Io(..)) if stopped() => return Ok(None),
            Err(rover_model::order_table::OrderTableError::Io(..)) if start.elapsed() < limit => {
                heartbeat::beat();
                std::thread::sleep(Duration::from_millis(5));
            }
            Err(e) => {
                return Err(e)
                    .with_context(|| format!("reading the order table {}", path.display()))
            }
        }
    }
}

impl Exec<'_> {
    /// Choose and journal the next entry if a choice is due. Uplinked plan updates
    /// are refused on a pair plan (they would replace the pairs, not the entries).
    pub(super) fn choose_next(&mut self) -> anyhow::Result<()> {
        let Some(table) = &self.order else {
            return Ok(());
        };
        while let Some(up) = self.uplink.try_recv()? {
            if up.update_id != self.state.last_update_id {
                self.rejected += 1;
                warn!(
                    "executive refused plan update {}: a partially ordered plan is run by its order table",
                    up.update_id
                );
            }
        }
        if !self.state.choose_next {
            return Ok(());
        }
        let t0 = Instant::now();
        let done = self.state.order_done;
        let point: Vec<usize> = self.state.budget.iter().map(|&b| b as usize).collect();
        let r = self.grid.flat(&point);
        let (entry, position, from_table) = if done == table.full() {
            (None, self.state.plan.len(), true)
        } else {
            match table.next(done, r) {
                Some((e, p)) => (Some(e as u32), p, true),
                None => {
                    // Not in the table (cannot happen with a checked table): the first
                    // ready pair of the set keeps the plan legal.
                    let s = table
                        .sets
                        .iter()
                        .find(|s| s.done == done)
                        .context("the done set is not in the order table")?;
                    let &(e, p) = s.positions.first().context("a set with no ready entry")?;
                    warn!("executive: order table has no choice at set {done:#x}, r {r}; running entry {e}");
                    (Some(u32::from(e)), p as usize, false)
                }
            }
        };
        let c = OrderChoice {
            episode: self.state.episode,
            done,
            entry,
            position: position as u32,
            r: r as u32,
            from_table,
            ns: t0.elapsed().as_nanos() as u64,
        };
        tracing::debug!("executive: order choice {c:?}");
        self.record(Record::Ext(ExtRecord::Order(c)))
    }
}
