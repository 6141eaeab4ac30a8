//! The executive's main loop: episodes, activities, levels.

mod order;
mod repair;
mod step;
mod task_graph;

use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use rover_model::library::LibraryMode;
use rover_model::{heartbeat, testhook, Grid, Mission};
use rover_transport::msg::{
    Command, CompilerAck, Expect, Outcome, OutcomeStatus, PlanUpdate, Progress, RunState,
    PROTOCOL_VERSION,
};
use rover_transport::{
    DecisionClient, LibrarySubscriber, Receiver, Role, RoleStart, Sender, StopFlag, Topic, Waiter,
};
use tracing::{debug, info, warn};

use crate::decide::{Decider, Query};
use crate::record::{Record, Step};
use crate::state::State;
use crate::{Args, JOURNAL};
use rover_journal::Journal;

const IDLE: Duration = Duration::from_millis(50);

struct Exec<'m> {
    args: Args,
    /// The mission as the file says; messages are checked against `rm.wire`.
    mission: &'m Mission,
    rm: &'m rover_model::wire::RoleMission,
    /// Check the plan for repair at the next activity boundary (`run/repair.rs`).
    repair_check: bool,
    hash: u64,
    grid: Grid,
    stop: StopFlag,
    journal: Journal<Record>,
    state: State,
    decider: Decider,
    commands: Sender<Command>,
    outcomes: Receiver<Outcome>,
    progress: Sender<Progress>,
    uplink: Receiver<PlanUpdate>,
    acks: Receiver<CompilerAck>,
    waiter: Waiter,
    rejected: u64,
    resends: u64,
    /// A partially ordered plan's order table (`run/order.rs`); `None` otherwise.
    order: Option<rover_model::order_table::OrderTable>,
}

pub(crate) fn run(args: Args) -> anyhow::Result<()> {
    let start = args.role.start()?;
    let (rm, ns) = (&start.rm, &start.ns);
    let (mission, hash) = (rm.mission.clone(), rm.hash);
    // The wire mission's grid: the extended grid up to the capacities.
    let grid = Grid::new(&rm.wire);
    let jpath = args.role.run_dir.join(JOURNAL);
    let (mut journal, recovery) = Journal::<Record>::open(&jpath)
        .with_context(|| format!("opening the journal {}", jpath.display()))?;
    let mut state = State::new(&mission, &grid, args.runs);
    match recovery.records.first() {
        None => {
            let rec = Record::Start {
                mission_hash: hash,
                runs: args.runs,
            };
            journal.append(&rec).context("journaling the start")?;
            state.apply(&mission, &grid, &rec);
        }
        Some(Record::Start { mission_hash, .. }) if *mission_hash != hash => {
            bail!(
                "the journal {} belongs to another mission (hash {mission_hash:#x})",
                jpath.display()
            )
        }
        Some(_) => {}
    }
    for rec in &recovery.records {
        state.apply(&mission, &grid, rec);
    }
    command_id_floor(&args.role.run_dir, &mut state, &recovery)?;
    if !recovery.records.is_empty() {
        info!(
            "executive resumed from the journal: {} records, episode {} ({} done), position {}, level {}{}",
            recovery.records.len(),
            state.episode,
            state.episodes_done,
            state.position,
            state.level,
            if state.in_flight.is_some() { ", one command in flight" } else { "" }
        );
    }

    let (node, waiter) = RoleStart::open_node(Role::Executive, ns, &args.role)?;
    let client = DecisionClient::open(&node, ns, args.role.wait, args.role.spin())?;
    let libs = LibrarySubscriber::open(&node, ns)?;
    let mut exec = Exec {
        decider: Decider::new(client, libs, Duration::from_micros(args.deadline_us)),
        commands: Sender::open(&node, ns, Topic::COMMAND, &[Role::Sim])?,
        outcomes: Receiver::open(&node, ns, Topic::OUTCOME)?,
        progress: Sender::open(&node, ns, Topic::PROGRESS, &[Role::Compiler, Role::Monitor])?,
        uplink: Receiver::open(&node, ns, Topic::UPLINK)?,
        acks: Receiver::open(&node, ns, Topic::ACK)?,
        waiter,
        args,
        mission: &mission,
        repair_check: state.last_update_id != 0,
        rm,
        hash,
        grid,
        stop: start.stop.clone(),
        journal,
        state,
        rejected: 0,
        resends: 0,
        order: None,
    };
    exec.main()
}

/// File holding the lowest command id the executive may issue next (see below).
const ID_FLOOR: &str = "command-id-floor";

/// Command ids must never repeat: the sim answers a repeated id with the recorded
/// outcome of the first command that carried it. A journal recovered from damage
/// lost its records after the damage, and with them the ids of commands the sim may
/// have executed; the next ids are then taken from a fresh range, above any id ever
/// issued (the range starts at the wall clock in ms, times 2^20). The floor is kept
/// (fsync'd) in `command-id-floor`, because the journal, once truncated, looks clean
/// to the next start.
fn command_id_floor(
    run_dir: &std::path::Path,
    state: &mut State,
    recovery: &rover_journal::Recovery<Record>,
) -> anyhow::Result<()> {
    let path = run_dir.join(ID_FLOOR);
    if let Some(floor) = std::fs::read_to_string(&path)
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok())
    {
        state.next_command_id = state.next_command_id.max(floor);
    }
    if recovery.is_clean() {
        return Ok(());
    }
    let now_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_millis() as u64;
    let floor = state.next_command_id.max(now_ms << 20);
    let tmp = path.with_extension("tmp");
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        std::io::Write::write_all(&mut f, floor.to_string().as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&tmp, &path)
    };
    write().with_context(|| format!("writing {}", path.display()))?;
    state.next_command_id = floor;
    warn!(
        "executive: the journal was damaged ({}); {} records kept, the steps after them are redone, new command ids start at {floor}",
        recovery.reason.as_deref().unwrap_or("?"),
        recovery.records.len()
    );
    Ok(())
}

impl Exec<'_> {
    /// Journal the command about to be sent, before it is sent, so a kill can neither
    /// lose it nor run it twice; it becomes the state's command in flight. `module` and
    /// `level` are what the wire carries (a retry row or a graph choice on extension
    /// missions), `d` the decision it came from.
    fn journal_command(
        &mut self,
        level: usize,
        module: u32,
        quality_in: usize,
        resources_before: Vec<u64>,
        d: &crate::decide::Decision,
    ) -> anyhow::Result<crate::state::InFlight> {
        let id = self.state.next_command_id;
        self.record(Record::Commanded {
            episode: self.state.episode,
            position: self.state.position as u32,
            level: level as u32,
            command_id: id,
            module,
            quality_in: quality_in as u32,
            resources_before,
            proposed: d.module,
            source: d.source,
            epoch: d.epoch,
            decision_ns: d.ns,
        })?;
        testhook::point("commanded");
        self.state
            .in_flight
            .clone()
            .context("in-flight command after journaling")
    }

    /// The command message of the command in flight. `wire_level` is the row the sim
    /// draws from (the level itself on base missions, a retry row or a graph frontier
    /// row on extension missions).
    fn command(
        &self,
        flight: &crate::state::InFlight,
        activity: usize,
        wire_level: usize,
    ) -> Command {
        Command {
            version: PROTOCOL_VERSION,
            n_resources: self.mission.resources.len() as u32,
            mission_hash: self.hash,
            command_id: flight.command_id,
            episode: self.state.episode,
            plan_position: self.state.position as u32,
            activity: activity as u32,
            level: wire_level as u32,
            module: flight.module,
            quality_in: flight.quality_in,
            reserved: 0,
            resources_before: rover_transport::msg::to_wire(&flight.resources_before),
        }
    }

    /// The record of a level skipped (module 0, chosen or forced because the chosen
    /// module does not fit): nothing is commanded, nothing used.
    fn skip_step(
        &self,
        activity: usize,
        level: usize,
        quality: usize,
        d: &crate::decide::Decision,
        t0: Instant,
    ) -> Step {
        Step {
            episode: self.state.episode,
            position: self.state.position as u32,
            activity: activity as u32,
            level: level as u32,
            command_id: 0,
            module: 0,
            proposed: d.module,
            source: d.source,
            epoch: d.epoch,
            quality_in: quality as u32,
            quality_out: 0,
            status: OutcomeStatus::Ok as u32,
            used: vec![0; self.mission.resources.len()],
            resources_after: self.state.resources.clone(),
            budget_after: self.state.budget.clone(),
            decision_ns: d.ns,
            step_ns: t0.elapsed().as_nanos() as u64,
        }
    }

    fn ex(&self) -> Expect<'_> {
        Expect::new(&self.rm.wire, self.hash)
    }

    fn record(&mut self, rec: Record) -> anyhow::Result<()> {
        self.journal
            .append(&rec)
            .context("appending to the journal")?;
        self.state.apply(self.mission, &self.grid, &rec);
        Ok(())
    }

    fn publish(&self, run_state: RunState) -> anyhow::Result<()> {
        let s = &self.state;
        let p = Progress::new(
            self.hash,
            run_state,
            s.episode,
            s.episodes_done,
            s.runs,
            s.plan_version,
            s.last_update_id,
            s.position.min(s.plan.len()),
            &s.resources,
            &self.budget_base(),
            &s.plan,
        )?;
        self.progress.send(&p)?;
        Ok(())
    }

    fn main(&mut self) -> anyhow::Result<()> {
        self.publish(RunState::Starting)?;
        let ex_hash = self.hash;
        let probe_budget: Vec<u64> = self.budget_base();
        let first = self.state.plan.first().map(|e| e.activity).unwrap_or(0);
        let q = Query {
            plan_version: self.state.plan_version,
            position: 0,
            activity: first,
            level: 0,
            quality: 0,
            resources: &probe_budget,
        };
        let stop = self.stop.clone();
        let ex = Expect::new(&self.rm.wire, ex_hash);
        let ok = self.decider.wait_for_controller(
            &ex,
            &q,
            Duration::from_millis(self.args.startup_ms),
            &|| stop.stopped(),
        )?;
        if !ok && !self.stop.stopped() {
            warn!(
                "executive: no controller with a library after {} ms; starting with fallbacks",
                self.args.startup_ms
            );
        }
        if ok {
            let arrived = self.decider.wait_for_published_library(
                &ex,
                &q,
                &self.rm.wire,
                &self.grid,
                &self.args.role.run_dir,
                Duration::from_millis(self.args.plan_sync_ms),
                &|| stop.stopped(),
            )?;
            if !arrived && !self.stop.stopped() {
                warn!(
                    "executive: no published library after {} ms; deciding with the controller's",
                    self.args.plan_sync_ms
                );
            }
        }
        self.decider
            .refresh_library(&self.rm.wire, self.hash, &self.grid)?;
        if let Some(path) = self.args.order_table.clone() {
            let stop = self.stop.clone();
            self.order = order::load_table(
                &path,
                self.hash,
                &self.mission.plan,
                Duration::from_millis(self.args.startup_ms),
                &|| stop.stopped(),
            )?;
            if self.order.is_none() {
                return Ok(()); // stopped while waiting
            }
        }
        info!(
            "executive connected on {}: {} runs, deadline {} us, wait {}",
            self.args.role.ns,
            self.state.runs,
            self.args.deadline_us,
            self.waiter.mode()
        );
        while self.state.episodes_done < self.state.runs && !self.stop.stopped() {
            if !self.state.in_episode {
                let v = self.state.plan_version;
                self.record(Record::EpisodeStart {
                    episode: self.state.episode,
                })?;
                if self.state.plan_version != v {
                    self.sync_plan()?;
                }
            }
            self.episode()?;
        }
        if self.stop.stopped() {
            info!(
                "executive stopping (signal) at episode {}",
                self.state.episode
            );
            return Ok(());
        }
        info!(
            "executive done: {} episodes; {} decision timeouts, {} refused answers, {} rejected messages, {} command resends",
            self.state.episodes_done, self.decider.timeouts, self.decider.refused_answers, self.rejected, self.resends
        );
        // Stay up (the supervisor stops the set); keep the final progress visible.
        let mut last = Instant::now() - Duration::from_secs(1);
        while !self.stop.stopped() {
            if last.elapsed() > Duration::from_millis(200) {
                self.publish(RunState::Done)?;
                let _ = self.progress.update_connections();
                last = Instant::now();
            }
            heartbeat::beat();
            self.waiter.wait_until(IDLE, || false)?;
        }
        Ok(())
    }

    /// The conservative budget in base units (what decisions are asked with).
    fn budget_base(&self) -> Vec<u64> {
        self.state
            .budget
            .iter()
            .zip(&self.grid.steps)
            .map(|(&b, &s)| b * s)
            .collect()
    }

    fn episode(&mut self) -> anyhow::Result<()> {
        while self.state.position < self.state.plan.len() {
            if self.stop.stopped() {
                return Ok(());
            }
            if self.state.level == 0 && self.state.in_flight.is_none() && self.order.is_some() {
                // A partially ordered plan: choose the next entry on board.
                self.choose_next()?;
                if self.state.position >= self.state.plan.len() {
                    break;
                }
                self.publish(RunState::Running)?;
            } else if self.state.level == 0 && self.state.in_flight.is_none() {
                self.take_plan_updates()?;
                if self.repair_if_needed()? {
                    self.publish(RunState::Running)?;
                    self.sync_plan()?;
                }
                self.publish(RunState::Running)?;
                self.sync_region()?;
                if self.state.position >= self.state.plan.len() {
                    break;
                }
            }
            let entry = self.state.plan[self.state.position].clone();
            let levels = self.mission.activities[entry.activity].levels.len();
            while self.state.level < levels {
                if self.stop.stopped() {
                    return Ok(());
                }
                self.step(&entry)?;
            }
            let q = self.state.quality;
            let reward = entry.weight * self.mission.activities[entry.activity].reward[q];
            testhook::point("activity-done");
            self.record(Record::ActivityDone {
                episode: self.state.episode,
                position: self.state.position as u32,
                activity: entry.activity as u32,
                quality: q as u32,
                reward,
            })?;
        }
        let reward = self.state.reward;
        let left = self.state.resources.clone();
        testhook::point("episode-end");
        self.record(Record::EpisodeEnd {
            episode: self.state.episode,
            reward,
            resources_left: left,
        })?;
        info!(
            "episode {} done: reward {reward:.4}",
            self.state.episode - 1
        );
        self.publish(RunState::Running)?;
        Ok(())
    }

    /// Send a command and wait for its outcome, re-sending it while none comes (the
    /// sim answers a repeat with the recorded outcome). `None` when stopped.
    fn execute(&mut self, cmd: &Command) -> anyhow::Result<Option<Outcome>> {
        let resend = Duration::from_millis(self.args.resend_ms.max(1));
        loop {
            self.commands.send(cmd)?;
            testhook::point("sent");
            let ex = Expect::new(&self.rm.wire, self.hash);
            let (outcomes, rejected) = (&self.outcomes, &mut self.rejected);
            let got = self
                .waiter
                .wait_for(resend, || -> anyhow::Result<Option<Outcome>> {
                    while let Some(o) = outcomes.try_recv()? {
                        if o.command_id != cmd.command_id {
                            // A late repeat answer is normal; a broken header is not.
                            if let Err(e) = ex.header(o.version, o.mission_hash) {
                                *rejected += 1;
                                warn!("executive rejected an outcome: {e}");
                                continue;
                            }
                            debug!(
                                "executive: dropping outcome of command {} (waiting for {})",
                                o.command_id, cmd.command_id
                            );
                            continue;
                        }
                        match o.validate(&ex, cmd) {
                            Ok(OutcomeStatus::Rejected) => {
                                *rejected += 1;
                                warn!("sim rejected command {}", cmd.command_id);
                            }
                            Ok(_) => return Ok(Some(o)),
                            Err(e) => {
                                *rejected += 1;
                                warn!("executive rejected an outcome: {e}");
                            }
                        }
                    }
                    Ok(None)
                })?;
            if got.is_some() {
                return Ok(got);
            }
            heartbeat::beat();
            if self.stop.stopped() {
                return Ok(None);
            }
            self.resends += 1;
            debug!(
                "executive: no outcome for command {} yet; re-sending",
                cmd.command_id
            );
        }
    }

    /// Between activities: apply uplinked plan updates (the activities not started yet
    /// are replaced by the update).
    fn take_plan_updates(&mut self) -> anyhow::Result<()> {
        let mut changed = false;
        while let Some(up) = self.uplink.try_recv()? {
            let entries = match up.validate(&self.ex()) {
                Ok(e) => e,
                Err(e) => {
                    self.rejected += 1;
                    warn!("executive rejected a plan update: {e}");
                    continue;
                }
            };
            if up.update_id == self.state.last_update_id {
                continue; // the same update again (history)
            }
            let pos = self.state.position;
            let mut plan: Vec<(u32, f64)> = self.state.plan[..pos]
                .iter()
                .map(|e| (e.activity as u32, e.weight))
                .collect();
            plan.extend(entries.iter().map(|e| (e.activity as u32, e.weight)));
            if plan.len() > rover_transport::msg::MAX_PLAN {
                self.rejected += 1;
                warn!(
                    "executive rejected plan update {}: plan too long",
                    up.update_id
                );
                continue;
            }
            let version = self.state.plan_version + 1;
            self.record(Record::PlanChange {
                episode: self.state.episode,
                plan_version: version,
                update_id: up.update_id,
                at_position: pos as u32,
                plan,
            })?;
            info!(
                "executive applied plan update {} at position {pos}: {} activities remain (plan version {version})",
                up.update_id,
                entries.len()
            );
            changed = true;
        }
        if changed {
            // Before the plan is announced, so the set sees the repaired plan only.
            self.repair_check = true;
            self.repair_if_needed()?;
            self.publish(RunState::Running)?;
            self.sync_plan()?;
        }
        Ok(())
    }

    /// Regions mode: wait (bounded) until the compiler has re-estimated the OC for the
    /// activity about to start and its library is in force.
    /// Anytime mode: also while the exact library in force is stale for the plan (the
    /// region library kept beside it answers).
    fn sync_region(&mut self) -> anyhow::Result<()> {
        let regions = match self.decider.lib.held.as_ref() {
            Some(h) if h.mode() == LibraryMode::RegionPerActivity => true,
            Some(h) => {
                h.plan_version() != self.state.plan_version && self.decider.lib.backup.is_some()
            }
            None => false,
        };
        if !regions {
            return Ok(());
        }
        let want = (
            self.state.episode,
            self.state.plan_version,
            self.state.position as u32,
        );
        let limit = Duration::from_millis(self.args.region_sync_ms);
        if limit.is_zero() {
            return Ok(());
        }
        let ex = Expect::new(&self.rm.wire, self.hash);
        let (acks, rejected) = (&self.acks, &mut self.rejected);
        let start = Instant::now();
        let mut ack = None;
        while ack.is_none() && start.elapsed() < limit && !self.stop.stopped() {
            ack = self
                .waiter
                .wait_for(IDLE, || -> anyhow::Result<Option<CompilerAck>> {
                    while let Some(a) = acks.try_recv()? {
                        if let Err(e) = a.validate(&ex) {
                            *rejected += 1;
                            warn!("executive rejected a compiler ack: {e}");
                            continue;
                        }
                        if (a.episode, a.plan_version, a.position) == want {
                            return Ok(Some(a));
                        }
                    }
                    Ok(None)
                })?;
            heartbeat::beat();
        }
        let Some(ack) = ack else {
            warn!(
                "executive: no OC re-estimate from the compiler for position {} within {limit:?}",
                want.2
            );
            return Ok(());
        };
        let start = Instant::now();
        while self.decider.lib.epoch() < ack.epoch && start.elapsed() < limit {
            self.decider
                .refresh_library(&self.rm.wire, self.hash, &self.grid)?;
            let libs = &self.decider.libs;
            self.waiter
                .wait_until(Duration::from_millis(5), || libs.has_data().unwrap_or(true))?;
        }
        Ok(())
    }

    /// Exact mode: wait (bounded) for the library compiled for the plan in force.
    fn sync_plan(&mut self) -> anyhow::Result<()> {
        let exact =
            self.decider.lib.held.as_ref().map(|h| h.mode()) == Some(LibraryMode::ExactPerPosition);
        if !exact {
            return Ok(());
        }
        self.publish(RunState::Running)?;
        let want = self.state.plan_version;
        let start = Instant::now();
        let limit = Duration::from_millis(self.args.plan_sync_ms);
        if limit.is_zero() {
            // Anytime mode: the region library kept beside the stale exact one answers.
            return Ok(());
        }
        while start.elapsed() < limit && !self.stop.stopped() {
            self.decider
                .refresh_library(&self.rm.wire, self.hash, &self.grid)?;
            if self.decider.lib.held.as_ref().map(|h| h.plan_version()) == Some(want) {
                info!(
                    "executive: library for plan version {want} in force after {:?}",
                    start.elapsed()
                );
                return Ok(());
            }
            heartbeat::beat();
            let libs = &self.decider.libs;
            self.waiter
                .wait_until(IDLE, || libs.has_data().unwrap_or(true))?;
        }
        warn!(
            "executive: no library for plan version {want} after {limit:?}; deciding by fallback"
        );
        Ok(())
    }
}
