//! A run as an MCAP recording: one channel per kind of record, JSON messages with a
//! JSON schema each (message encoding `json`, schema encoding `jsonschema`), which
//! Foxglove and PlotJuggler show without plug-ins. Log times are wall times
//! (nanoseconds since the Unix epoch): the journal's records are placed by
//! [`super::timeline`], the library refreshes at the compiler's log line, the
//! supervisor's events at their own time; messages are written in log-time order.
//!
//! Channels (see `docs/operator.md`):
//! `/episodes` (run start, episode start and end), `/commands` (one per command
//! sent), `/decisions` and `/outcomes` (one each per level step), `/progress` (one per
//! activity done: quality, reward, resources left), `/plan` (plan changes, repairs,
//! order choices), `/library/refreshes` (libraries the compiler published),
//! `/restarts` (the supervisor's starts, deaths, hangs, restarts and recoveries).

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use rover_executive::record::ExtRecord;
use rover_executive::record::{DecisionSource, Record, Step};
use serde_json::{json, Map, Value};

use super::logs::LogLine;
use super::run_dir::RunDir;

/// The channels, in the order they are registered.
pub const CHANNELS: &[&str] = &[
    "/episodes",
    "/commands",
    "/decisions",
    "/outcomes",
    "/progress",
    "/plan",
    "/library/refreshes",
    "/restarts",
];

fn source(s: DecisionSource) -> &'static str {
    match s {
        DecisionSource::Controller => "controller",
        DecisionSource::FallbackLibrary => "fallback_library",
        DecisionSource::FallbackConservative => "fallback_conservative",
    }
}

fn prop(ty: &str) -> Value {
    match ty {
        "res" => json!({"type": "object", "additionalProperties": {"type": "integer"}}),
        "plan" => json!({"type": "array", "items": {"type": "array", "items": {"type": "number"}}}),
        "any" => json!({}),
        t => json!({ "type": t }),
    }
}

fn schema(title: &str, fields: &[(&str, &str)]) -> Value {
    let props: Map<String, Value> = fields
        .iter()
        .map(|(k, t)| (k.to_string(), prop(t)))
        .collect();
    json!({"$schema": "http://json-schema.org/draft-07/schema#", "title": title, "type": "object", "properties": props})
}

fn schemas() -> BTreeMap<&'static str, Value> {
    let step = [
        ("episode", "integer"),
        ("position", "integer"),
        ("activity", "integer"),
        ("activity_name", "string"),
        ("level", "integer"),
    ];
    let with = |extra: &[(&'static str, &'static str)]| -> Vec<(&'static str, &'static str)> {
        step.iter().chain(extra).copied().collect()
    };
    BTreeMap::from([
        (
            "/episodes",
            schema(
                "rover.Episode",
                &[
                    ("event", "string"),
                    ("episode", "integer"),
                    ("runs", "integer"),
                    ("reward", "number"),
                    ("resources_left", "res"),
                ],
            ),
        ),
        (
            "/commands",
            schema(
                "rover.Command",
                &[
                    ("episode", "integer"),
                    ("position", "integer"),
                    ("level", "integer"),
                    ("command_id", "integer"),
                    ("module", "integer"),
                    ("proposed", "integer"),
                    ("quality_in", "integer"),
                    ("source", "string"),
                    ("epoch", "integer"),
                    ("decision_us", "number"),
                    ("resources_before", "res"),
                ],
            ),
        ),
        (
            "/decisions",
            schema(
                "rover.Decision",
                &with(&[
                    ("module", "integer"),
                    ("module_name", "string"),
                    ("proposed", "integer"),
                    ("source", "string"),
                    ("epoch", "integer"),
                    ("decision_us", "number"),
                ]),
            ),
        ),
        (
            "/outcomes",
            schema(
                "rover.Outcome",
                &with(&[
                    ("command_id", "integer"),
                    ("module", "integer"),
                    ("quality_in", "integer"),
                    ("quality_out", "integer"),
                    ("status", "integer"),
                    ("used", "res"),
                    ("resources_after", "res"),
                    ("budget_after", "res"),
                    ("step_us", "number"),
                    ("attempt", "integer"),
                    ("retry", "boolean"),
                ]),
            ),
        ),
        (
            "/progress",
            schema(
                "rover.ActivityDone",
                &[
                    ("episode", "integer"),
                    ("position", "integer"),
                    ("activity", "integer"),
                    ("activity_name", "string"),
                    ("quality", "integer"),
                    ("reward", "number"),
                    ("resources_left", "res"),
                ],
            ),
        ),
        (
            "/plan",
            schema(
                "rover.PlanEvent",
                &[
                    ("event", "string"),
                    ("episode", "integer"),
                    ("plan_version", "integer"),
                    ("position", "integer"),
                    ("plan", "plan"),
                    ("detail", "any"),
                ],
            ),
        ),
        (
            "/library/refreshes",
            schema(
                "rover.LibraryRefresh",
                &[
                    ("epoch", "integer"),
                    ("region", "integer"),
                    ("plan_version", "integer"),
                    ("position", "integer"),
                    ("bytes", "integer"),
                    ("reason", "string"),
                ],
            ),
        ),
        (
            "/restarts",
            schema(
                "rover.SupervisorEvent",
                &[
                    ("kind", "string"),
                    ("role", "string"),
                    ("pid", "integer"),
                    ("detail", "string"),
                    ("recovery_ms", "number"),
                ],
            ),
        ),
    ])
}

struct Ctx<'a> {
    names: Vec<String>,
    mission: &'a rover_model::Mission,
}

impl Ctx<'_> {
    fn res(&self, v: &[u64]) -> Value {
        Value::Object(
            self.names
                .iter()
                .zip(v)
                .map(|(n, x)| (n.clone(), json!(x)))
                .collect(),
        )
    }

    fn activity_name(&self, a: u32) -> &str {
        self.mission
            .activities
            .get(a as usize)
            .map_or("?", |x| x.name.as_str())
    }

    fn module_name(&self, s: &Step) -> String {
        self.mission
            .activities
            .get(s.activity as usize)
            .and_then(|a| a.levels.get(s.level as usize))
            .filter(|l| (s.module as usize) < l.module_count())
            .map(|l| l.module_name(s.module as usize).to_string())
            .unwrap_or_else(|| format!("module {}", s.module))
    }

    fn step_head(&self, s: &Step) -> Map<String, Value> {
        let mut m = Map::new();
        m.insert("episode".into(), json!(s.episode));
        m.insert("position".into(), json!(s.position));
        m.insert("activity".into(), json!(s.activity));
        m.insert(
            "activity_name".into(),
            json!(self.activity_name(s.activity)),
        );
        m.insert("level".into(), json!(s.level));
        m
    }

    fn decision(&self, s: &Step) -> Value {
        let mut m = self.step_head(s);
        m.insert("module".into(), json!(s.module));
        m.insert("module_name".into(), json!(self.module_name(s)));
        m.insert("proposed".into(), json!(s.proposed));
        m.insert("source".into(), json!(source(s.source)));
        m.insert("epoch".into(), json!(s.epoch));
        m.insert("decision_us".into(), json!(s.decision_ns as f64 / 1e3));
        Value::Object(m)
    }

    fn outcome(&self, s: &Step, attempt: u32, retry: bool) -> Value {
        let mut m = self.step_head(s);
        m.insert("command_id".into(), json!(s.command_id));
        m.insert("module".into(), json!(s.module));
        m.insert("quality_in".into(), json!(s.quality_in));
        m.insert("quality_out".into(), json!(s.quality_out));
        m.insert("status".into(), json!(s.status));
        m.insert("used".into(), self.res(&s.used));
        m.insert("resources_after".into(), self.res(&s.resources_after));
        m.insert("budget_after".into(), self.res(&s.budget_after));
        m.insert("step_us".into(), json!(s.step_ns as f64 / 1e3));
        m.insert("attempt".into(), json!(attempt));
        m.insert("retry".into(), json!(retry));
        Value::Object(m)
    }

    /// The messages of one record, with their channel.
    fn messages(&self, r: &Record) -> Vec<(&'static str, Value)> {
        let plan =
            |p: &[(u32, f64)]| json!(p.iter().map(|(a, w)| json!([a, w])).collect::<Vec<_>>());
        match r {
            Record::Start { runs, .. } => {
                vec![("/episodes", json!({"event": "run_start", "runs": runs}))]
            }
            Record::EpisodeStart { episode } => {
                vec![("/episodes", json!({"event": "start", "episode": episode}))]
            }
            Record::EpisodeEnd {
                episode,
                reward,
                resources_left,
            } => vec![(
                "/episodes",
                json!({"event": "end", "episode": episode, "reward": reward, "resources_left": self.res(resources_left)}),
            )],
            Record::Commanded {
                episode,
                position,
                level,
                command_id,
                module,
                quality_in,
                resources_before,
                proposed,
                source: src,
                epoch,
                decision_ns,
            } => vec![(
                "/commands",
                json!({"episode": episode, "position": position, "level": level, "command_id": command_id,
                       "module": module, "proposed": proposed, "quality_in": quality_in,
                       "source": source(*src), "epoch": epoch, "decision_us": *decision_ns as f64 / 1e3,
                       "resources_before": self.res(resources_before)}),
            )],
            Record::Step(s) => vec![
                ("/decisions", self.decision(s)),
                ("/outcomes", self.outcome(s, 0, false)),
            ],
            Record::ActivityDone {
                episode,
                position,
                activity,
                quality,
                reward,
            } => vec![(
                "/progress",
                json!({"episode": episode, "position": position, "activity": activity,
                       "activity_name": self.activity_name(*activity), "quality": quality, "reward": reward}),
            )],
            Record::PlanChange {
                episode,
                plan_version,
                update_id,
                at_position,
                plan: p,
            } => vec![(
                "/plan",
                json!({"event": "plan_change", "episode": episode, "plan_version": plan_version,
                       "position": at_position, "plan": plan(p), "detail": {"update_id": update_id}}),
            )],
            Record::Ext(e) => match e {
                ExtRecord::Step(x) => vec![
                    ("/decisions", self.decision(&x.step)),
                    ("/outcomes", self.outcome(&x.step, x.attempt, x.retry)),
                ],
                ExtRecord::Graph(g) => vec![
                    ("/decisions", self.decision(&g.ext.step)),
                    ("/outcomes", self.outcome(&g.ext.step, 0, false)),
                ],
                ExtRecord::Repair(rp) => vec![(
                    "/plan",
                    json!({"event": "repair", "episode": rp.episode, "plan_version": rp.plan_version,
                           "position": rp.at_position, "plan": plan(&rp.plan),
                           "detail": serde_json::to_value(rp).unwrap_or(Value::Null)}),
                )],
                ExtRecord::Order(o) => vec![(
                    "/plan",
                    json!({"event": "order", "episode": o.episode, "position": o.position,
                           "detail": serde_json::to_value(o).unwrap_or(Value::Null)}),
                )],
            },
        }
    }
}

/// What an export wrote: messages per channel.
pub type Counts = BTreeMap<&'static str, u64>;

/// Write `run` as MCAP to `out`.
pub fn export<W: Write + Seek>(run: &RunDir, logs: &[LogLine], out: W) -> anyhow::Result<Counts> {
    let m = run.mission();
    let ctx = Ctx {
        names: m.resources.iter().map(|r| r.name.clone()).collect(),
        mission: m,
    };
    let start_us = super::timeline::start_us(logs);
    let times = super::timeline::record_times(&run.records, logs, start_us);
    // (log time ns, order of appearance, channel, message)
    let mut msgs: Vec<(u64, usize, &'static str, Value)> = Vec::new();
    for (i, r) in run.records.iter().enumerate() {
        for (ch, v) in ctx.messages(r) {
            msgs.push((times[i] * 1000, msgs.len(), ch, v));
        }
    }
    let refresh_t: BTreeMap<u64, u64> = logs
        .iter()
        .filter(|l| l.role == "compiler" && l.stamped)
        .filter_map(|l| {
            let rest = l.message.split("published library epoch ").nth(1)?;
            Some((rest.split(' ').next()?.parse().ok()?, l.t_us))
        })
        .collect();
    for r in &run.refreshes {
        let t = refresh_t.get(&r.epoch).copied().unwrap_or(start_us);
        msgs.push((
            t * 1000,
            msgs.len(),
            "/library/refreshes",
            serde_json::to_value(r)?,
        ));
    }
    for e in &run.events {
        msgs.push((
            (e.t * 1e9) as u64,
            msgs.len(),
            "/restarts",
            serde_json::to_value(e)?,
        ));
    }
    msgs.sort_by_key(|(t, i, _, _)| (*t, *i));

    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .profile("")
        .library(format!("rover {}", env!("CARGO_PKG_VERSION")))
        .create(out)?;
    let schemas = schemas();
    let mut ids = BTreeMap::new();
    for ch in CHANNELS {
        let s = &schemas[ch];
        let name = s["title"].as_str().unwrap_or(ch);
        let sid = w.add_schema(name, "jsonschema", &serde_json::to_vec(s)?)?;
        let cid = w.add_channel(sid, ch, "json", &BTreeMap::new())?;
        ids.insert(*ch, cid);
    }
    let mut counts: Counts = CHANNELS.iter().map(|c| (*c, 0)).collect();
    for (seq, (t, _, ch, v)) in msgs.iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: ids[ch],
            sequence: seq as u32,
            log_time: *t,
            publish_time: *t,
        };
        w.write_to_known_channel(&header, &serde_json::to_vec(v)?)?;
        *counts.get_mut(ch).expect("known channel") += 1;
    }
    w.write_metadata(&mcap::records::Metadata {
        name: "rover.run".into(),
        metadata: BTreeMap::from([
            ("mission".into(), run.options.mission_name.clone()),
            ("policy".into(), run.options.policy.clone()),
            ("runs".into(), run.options.runs.to_string()),
            ("seed".into(), run.options.seed.to_string()),
            ("state".into(), run.state_line()),
        ]),
    })?;
    w.finish()?;
    Ok(counts)
}
