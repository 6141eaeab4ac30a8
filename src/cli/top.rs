//! `rover top [--once] [--json] [--ns NS | RUN_DIR]`: a live view of the running process
//! sets, fed by each set's status service (`rover/<ns>/status`, published by its
//! `rover up`), not by files. Several sets: all are listed, Up/Down picks the one shown
//! in detail; `--ns` or a RUN_DIR shows one. `--once` prints one snapshot (`--json`:
//! the schema in `docs/operator.md`) and exits.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use rover_transport::{create_node, Role};

use crate::cli::user_error;
use crate::observe::sets::{self, SetWatch};
use crate::supervisor::status::{get_str, RoleState, SetState, SetStatus, NO_HEARTBEAT, NO_REGION};

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Show the set that runs in this run directory.
    #[arg(conflicts_with = "ns")]
    pub run_dir: Option<PathBuf>,
    /// Show the set of this iceoryx2 namespace (`rover top --once` lists them).
    #[arg(long)]
    pub ns: Option<String>,
    /// Print one snapshot and exit.
    #[arg(long)]
    pub once: bool,
    /// With `--once`: the snapshot as JSON.
    #[arg(long)]
    pub json: bool,
}

/// How long to wait for the first status of each set.
const FIRST_STATUS: Duration = Duration::from_millis(1500);

fn pick(args: &Args) -> anyhow::Result<Option<String>> {
    if let Some(ns) = &args.ns {
        return Ok(Some(ns.clone()));
    }
    let Some(dir) = &args.run_dir else {
        return Ok(None);
    };
    if !dir.is_dir() {
        return Err(user_error(format!(
            "{} is not a run directory",
            dir.display()
        )));
    }
    crate::observe::run_dir::set_namespace(dir)
        .map(Some)
        .ok_or_else(|| {
            user_error(format!(
                "{}: no set.json: not a run directory of `rover up`",
                dir.display()
            ))
        })
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let want = pick(&args)?;
    let node = create_node(Role::Monitor).context("creating an iceoryx2 node")?;
    let mut watches = sets::watch_all(&node, FIRST_STATUS)?;
    if let Some(ns) = &want {
        watches.retain(|w| &w.ns == ns);
        if watches.is_empty() {
            return Err(user_error(format!(
                "no running process set with namespace {ns}"
            )));
        }
    }
    if watches.is_empty() {
        return Err(user_error(
            "no running process set (start one with `rover up`)",
        ));
    }
    if args.once || args.json || !std::io::stdout().is_terminal() {
        if args.json {
            let v = serde_json::json!({
                "sets": watches
                    .iter()
                    .filter_map(|w| w.last.as_ref().map(|s| sets::to_json(&w.ns, s)))
                    .collect::<Vec<_>>()
            });
            println!("{}", serde_json::to_string_pretty(&v)?);
        } else {
            for w in &watches {
                if let Some(s) = &w.last {
                    println!("{}", text(&w.ns, s));
                }
            }
        }
        return Ok(ExitCode::SUCCESS);
    }
    live(&node, watches, want)
}

fn role_line(s: &SetStatus) -> Vec<String> {
    s.roles[..s.n_roles as usize]
        .iter()
        .map(|r| {
            format!(
                "{:<10} pid {:>7}  {:<8} restarts {:>2}  heartbeat {}",
                get_str(&r.name),
                r.pid,
                RoleState::name(r.state),
                r.restarts,
                if r.heartbeat_age_ms == NO_HEARTBEAT {
                    "-".to_string()
                } else {
                    format!("{} ms ago", r.heartbeat_age_ms)
                }
            )
        })
        .collect()
}

fn resources_line(s: &SetStatus) -> String {
    (0..(s.n_resources as usize).min(s.resources.len()))
        .map(|i| format!("{} {}", get_str(&s.resource_names[i]), s.resources[i]))
        .collect::<Vec<_>>()
        .join(", ")
}

fn header_lines(s: &SetStatus) -> Vec<String> {
    vec![
        format!(
            "state {}  episode {} ({}/{} done)  plan position {}/{}  region {}",
            SetState::name(s.state),
            s.episode,
            s.episodes_done,
            s.runs,
            s.position,
            s.plan_len,
            if s.region == NO_REGION { "-".into() } else { s.region.to_string() }
        ),
        format!("resources left  {}", resources_line(s)),
        format!(
            "decisions {} ({} by fallback)  latency p50 {:.1} us, p99 {:.1} us, max {:.1} us  library epoch {}",
            s.decisions,
            s.fallbacks,
            s.latency_p50_ns as f64 / 1e3,
            s.latency_p99_ns as f64 / 1e3,
            s.latency_max_ns as f64 / 1e3,
            s.epoch
        ),
        format!("faults  {} restarts ({} kills, {} hangs)", s.restarts, s.kills, s.hangs),
    ]
}

fn text(ns: &str, s: &SetStatus) -> String {
    let mut out = vec![format!("set {ns}  run directory {}", get_str(&s.run_dir))];
    out.extend(header_lines(s).into_iter().map(|l| format!("  {l}")));
    out.extend(role_line(s).into_iter().map(|l| format!("  {l}")));
    out.join("\n")
}

fn live(
    node: &rover_transport::IpcNode,
    mut watches: Vec<SetWatch>,
    want: Option<String>,
) -> anyhow::Result<ExitCode> {
    use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind};
    use ratatui::layout::{Constraint, Layout};
    use ratatui::style::{Modifier, Style};
    use ratatui::text::Line;
    use ratatui::widgets::{Block, Borders, Gauge, List, ListItem, ListState, Paragraph};

    let mut terminal = ratatui::try_init().context("cannot take over the terminal")?;
    let mut selected = 0usize;
    let mut last_scan = Instant::now();
    let result = (|| -> anyhow::Result<()> {
        loop {
            for w in &mut watches {
                w.poll();
            }
            // New sets appear, ended ones go (unless one was asked for by name).
            if want.is_none() && last_scan.elapsed() > Duration::from_secs(2) {
                last_scan = Instant::now();
                for ns in sets::list_namespaces().unwrap_or_default() {
                    if !watches.iter().any(|w| w.ns == ns) {
                        if let Ok(w) = SetWatch::open(node, &ns) {
                            watches.push(w);
                        }
                    }
                }
                watches.retain(|w| w.last.is_none() || w.alive());
            }
            selected = selected.min(watches.len().saturating_sub(1));
            terminal.draw(|f| {
                let area = f.area();
                let list_h = (watches.len() as u16 + 2).min(8);
                let [list_area, head_area, gauge_area, roles_area, help] = Layout::vertical([
                    Constraint::Length(list_h),
                    Constraint::Length(6),
                    Constraint::Length(3),
                    Constraint::Min(6),
                    Constraint::Length(1),
                ])
                .areas(area);
                let items: Vec<ListItem> = watches
                    .iter()
                    .map(|w| {
                        let d = w
                            .last
                            .as_ref()
                            .map_or("waiting for status".to_string(), |s| {
                                format!("{}  {}", SetState::name(s.state), get_str(&s.run_dir))
                            });
                        ListItem::new(format!("{}  {d}", w.ns))
                    })
                    .collect();
                let mut ls = ListState::default().with_selected(Some(selected));
                f.render_stateful_widget(
                    List::new(items)
                        .block(
                            Block::default()
                                .borders(Borders::ALL)
                                .title(" process sets "),
                        )
                        .highlight_style(Style::default().add_modifier(Modifier::REVERSED)),
                    list_area,
                    &mut ls,
                );
                let Some(s) = watches.get(selected).and_then(|w| w.last.as_ref()) else {
                    f.render_widget(Paragraph::new("no running set"), head_area);
                    return;
                };
                f.render_widget(
                    Paragraph::new(
                        header_lines(s)
                            .into_iter()
                            .map(Line::from)
                            .collect::<Vec<_>>(),
                    )
                    .block(Block::default().borders(Borders::ALL).title(" mission ")),
                    head_area,
                );
                let ratio = if s.runs == 0 {
                    0.0
                } else {
                    (s.episodes_done as f64 / s.runs as f64).clamp(0.0, 1.0)
                };
                f.render_widget(
                    Gauge::default()
                        .block(Block::default().borders(Borders::ALL).title(" episodes "))
                        .ratio(ratio)
                        .label(format!("{}/{}", s.episodes_done, s.runs)),
                    gauge_area,
                );
                f.render_widget(
                    Paragraph::new(role_line(s).into_iter().map(Line::from).collect::<Vec<_>>())
                        .block(Block::default().borders(Borders::ALL).title(" roles ")),
                    roles_area,
                );
                f.render_widget(Paragraph::new(" q: quit   Up/Down: pick a set"), help);
            })?;
            if event::poll(Duration::from_millis(250))? {
                if let Event::Key(k) = event::read()? {
                    if k.kind == KeyEventKind::Press {
                        match k.code {
                            KeyCode::Char('q') | KeyCode::Esc => return Ok(()),
                            KeyCode::Char('c')
                                if k.modifiers.contains(event::KeyModifiers::CONTROL) =>
                            {
                                return Ok(())
                            }
                            KeyCode::Up => selected = selected.saturating_sub(1),
                            KeyCode::Down => selected += 1,
                            _ => {}
                        }
                    }
                }
            }
        }
    })();
    ratatui::restore();
    result.map(|()| ExitCode::SUCCESS)
}
