//! Wall times for journal records. The journal stores no clock (a resumed run must
//! replay identically), but each step records its own wall duration (`step_ns`) and
//! the executive logs `episode N done` with a time stamp when it journals the end of
//! an episode. An episode's records are placed so that its steps keep their measured
//! durations and it ends at its logged time; an episode without such a line (a live
//! run, a lost log) follows the one before it. The result never goes back in time.

use rover_executive::record::Record;

use super::logs::LogLine;

/// Microseconds of wall time a record took (its step's duration).
fn duration_us(r: &Record) -> u64 {
    match r {
        Record::Step(s) => s.step_ns / 1000,
        Record::Ext(e) => e.step().map_or(0, |s| s.step.step_ns / 1000),
        _ => 0,
    }
}

/// `episode 12 done: ...` -> 12.
fn episode_done(message: &str) -> Option<u64> {
    let rest = message.strip_prefix("episode ")?;
    let (n, rest) = rest.split_once(' ')?;
    rest.starts_with("done").then(|| n.parse().ok())?
}

/// The run's time origin: its earliest time-stamped log line (0 when none is).
pub fn start_us(logs: &[LogLine]) -> u64 {
    logs.iter()
        .filter(|l| l.stamped)
        .map(|l| l.t_us)
        .min()
        .unwrap_or(0)
}

/// One wall time (microseconds since the Unix epoch) per record of `records`;
/// `start_us` is when the run started (the first executive line, or `run.json`'s time).
pub fn record_times(records: &[Record], logs: &[LogLine], start_us: u64) -> Vec<u64> {
    let mut ends = std::collections::HashMap::new();
    for l in logs.iter().filter(|l| l.role == "executive" && l.stamped) {
        if let Some(e) = episode_done(&l.message) {
            ends.entry(e).or_insert(l.t_us);
        }
    }
    let mut times = vec![0u64; records.len()];
    let mut t = start_us;
    let mut i = 0;
    while i < records.len() {
        // One group: up to and including the next EpisodeEnd (or the end).
        let mut j = i;
        while j < records.len() && !matches!(records[j], Record::EpisodeEnd { .. }) {
            j += 1;
        }
        let last = j.min(records.len() - 1);
        let total: u64 = records[i..=last].iter().map(duration_us).sum();
        let anchor = match &records[last] {
            Record::EpisodeEnd { episode, .. } => ends.get(episode).copied(),
            _ => None,
        };
        if let Some(a) = anchor {
            t = t.max(a.saturating_sub(total));
        }
        for (k, r) in records.iter().enumerate().take(last + 1).skip(i) {
            t += duration_us(r);
            times[k] = t;
        }
        if let Some(a) = anchor {
            t = t.max(a);
            times[last] = t;
        }
        i = last + 1;
    }
    times
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn episode_lines() {
        assert_eq!(episode_done("episode 12 done: reward 87.2700"), Some(12));
        assert_eq!(episode_done("episode x done"), None);
        assert_eq!(episode_done("episode 3 started"), None);
    }

    #[test]
    fn times_are_monotone_and_anchored() {
        let recs = vec![
            Record::Start {
                mission_hash: 1,
                runs: 2,
            },
            Record::EpisodeStart { episode: 0 },
            Record::EpisodeEnd {
                episode: 0,
                reward: 1.0,
                resources_left: vec![],
            },
            Record::EpisodeStart { episode: 1 },
            Record::EpisodeEnd {
                episode: 1,
                reward: 1.0,
                resources_left: vec![],
            },
        ];
        let logs = crate::observe::logs::parse_log(
            "executive",
            "100.000000  INFO [executive 1] episode 0 done: reward 1\n",
        );
        let t = record_times(&recs, &logs, 50_000_000);
        assert_eq!(t[2], 100_000_000);
        assert!(t.windows(2).all(|w| w[0] <= w[1]), "{t:?}");
        assert_eq!(t[4], 100_000_000, "no anchor: follows the episode before");
    }
}
