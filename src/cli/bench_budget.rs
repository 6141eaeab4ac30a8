//! `rover bench budget [--json] [--quick]`: what the process set does when the
//! compiler has a flight computer's share of a CPU.
//!
//! For each mission and each compiler budget (a fraction of one core, enforced by the
//! kernel: `rover up --cpu-budget compiler=F`), the three policies `exact`,
//! `regions:N` and `anytime:N` run the mission `--runs` times at `--speed`, each a
//! real `rover up` with the region store built once on the ground (`rover compile`)
//! and loaded with `--store`. Reported per run set: time to the first exact policy
//! served, share of decisions from exact policies, the Monte-Carlo mean ± standard
//! error against the optimum and against the region policy's exact value, decision
//! latency p50/p99, fallbacks and each role's peak RSS. One SVG per mission plots the
//! mean reward against the budget for the three policies.
//!
//! The race is between the compiler's CPU and the activities' durations: at `--speed
//! S` a budget F meets the plan as F / S of a core would in real time.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Instant;

use anyhow::{Context, Result};
use plotters::prelude::*;
use serde::Serialize;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mission files (default: sol-default, sol-100 and tight-long from missions/).
    pub missions: Vec<PathBuf>,
    /// Compiler budgets, fractions of one core.
    #[arg(long, value_delimiter = ',', default_value = "1,0.1,0.02,0.005")]
    pub budgets: Vec<f64>,
    /// Policies compared.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "exact,regions:16,anytime:16"
    )]
    pub policies: Vec<String>,
    /// Episodes per run set.
    #[arg(long, default_value_t = 20)]
    pub runs: u64,
    /// Sim speed (simulated seconds per real second).
    #[arg(long, default_value_t = 1000.0)]
    pub speed: f64,
    /// A few minutes in all: tight-long and sol-default, budgets 1 and 0.02, 4 runs
    /// each, at a speed of at least 5000.
    #[arg(long)]
    pub quick: bool,
    /// Where run directories, stores and plots go.
    #[arg(long, default_value = "target/bench-budget")]
    pub out: PathBuf,
    /// Give up on one `rover up` after this many seconds.
    #[arg(long, default_value_t = 900)]
    pub timeout_s: u64,
    /// Print the rows as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub mission: String,
    pub policy: String,
    pub budget: f64,
    pub speed: f64,
    pub runs: u64,
    pub mean: f64,
    pub stderr: f64,
    pub optimum: f64,
    pub regions_value: f64,
    /// (mean - optimum) / stderr.
    pub vs_optimum_se: f64,
    /// (mean - regions value) / stderr.
    pub vs_regions_se: f64,
    pub exact_share: f64,
    /// Seconds from the first library to the first exact one (anytime), or from the
    /// start of the set to the first decision (exact: it waits for its policies).
    pub first_exact_s: Option<f64>,
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub decisions: u64,
    pub fallbacks: u64,
    pub peak_rss_mb: serde_json::Value,
    pub peak_rss_sum_mb: f64,
    pub wall_s: f64,
}

fn exe() -> Result<PathBuf> {
    std::env::current_exe().context("cannot find the rover executable")
}

/// `rover <args> --json` -> its JSON (anyhow error with stderr's last line otherwise).
fn json_of(args: &[String]) -> Result<serde_json::Value> {
    let out = Command::new(exe()?)
        .args(args)
        .output()
        .with_context(|| format!("running rover {}", args.join(" ")))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        anyhow::bail!(
            "rover {} failed ({}): {}",
            args.join(" "),
            out.status,
            err.lines().last().unwrap_or("")
        );
    }
    serde_json::from_slice(&out.stdout).with_context(|| format!("JSON of rover {}", args[0]))
}

pub fn run(mut args: Args) -> Result<ExitCode> {
    crate::logging::init("bench");
    defaults_and_checks(&mut args)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let started = Instant::now();
    let mut rows = Vec::new();
    for mission in &args.missions {
        let name = mission
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let n = args
            .policies
            .iter()
            .find_map(|p| p.split(':').nth(1).and_then(|n| n.parse::<usize>().ok()))
            .unwrap_or(16);
        let store = args.out.join(format!("{name}-{n}.store"));
        if !store.is_file() {
            eprintln!("bench budget: {name}: building the region store on the ground");
            json_of(&[
                "compile".into(),
                mission.display().to_string(),
                "--regions".into(),
                n.to_string(),
                "-o".into(),
                store.display().to_string(),
                "--json".into(),
            ])?;
        }
        let mut mission_rows = Vec::new();
        let mut band: Option<(f64, f64)> = None;
        for &budget in &args.budgets {
            for policy in &args.policies {
                let dir = args
                    .out
                    .join(format!("{name}-{policy}-{budget}").replace(':', "_"));
                let _ = std::fs::remove_dir_all(&dir);
                let a = up_args(&args, mission, policy, budget, &dir, &store);
                eprintln!("bench budget: {name} {policy} compiler={budget}");
                let s = match json_of(&a) {
                    Ok(s) => s,
                    Err(e) => {
                        eprintln!("bench budget: skipped: {e:#}");
                        continue;
                    }
                };
                if let Some(b) = s.get("anytime_band") {
                    band = Some((
                        b["regions"].as_f64().unwrap_or(f64::NAN),
                        b["optimal"].as_f64().unwrap_or(f64::NAN),
                    ));
                }
                mission_rows.push((policy.clone(), budget, s));
            }
        }
        let (regions_value, optimum) = match band {
            Some(b) => b,
            None => {
                // No anytime row: the two values from their own policies' summaries.
                let ev = |p: &str| {
                    mission_rows
                        .iter()
                        .find(|(q, _, _)| q.starts_with(p))
                        .and_then(|(_, _, s)| s["expected_value"].as_f64())
                        .unwrap_or(f64::NAN)
                };
                (ev("regions"), ev("exact"))
            }
        };
        for (policy, budget, s) in mission_rows {
            rows.push(row_of(
                &name,
                policy,
                budget,
                &s,
                args.speed,
                optimum,
                regions_value,
            ));
        }
        let mine: Vec<&Row> = rows.iter().filter(|r| r.mission == name).collect();
        let svg = args.out.join(format!("budget-{name}.svg"));
        if let Err(e) = plot(&svg, &name, &mine) {
            eprintln!("bench budget: no plot for {name}: {e:#}");
        } else {
            eprintln!("bench budget: plot {}", svg.display());
        }
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "speed": args.speed,
                "runs": args.runs,
                "seconds": started.elapsed().as_secs_f64(),
                "rows": rows,
            }))?
        );
    } else {
        print!("{}", table(&rows));
    }
    Ok(ExitCode::SUCCESS)
}

/// `--quick`'s settings and the default missions; budgets and mission files checked.
fn defaults_and_checks(args: &mut Args) -> Result<()> {
    if args.quick {
        args.budgets = vec![1.0, 0.02];
        args.runs = args.runs.min(4);
        args.speed = args.speed.max(5000.0);
        if args.missions.is_empty() {
            args.missions = vec![
                "missions/tight-long.toml".into(),
                "missions/sol-default.toml".into(),
            ];
        }
    }
    if args.missions.is_empty() {
        args.missions = ["sol-default", "sol-100", "tight-long"]
            .iter()
            .map(|m| PathBuf::from(format!("missions/{m}.toml")))
            .collect();
    }
    for b in &args.budgets {
        if !(*b > 0.0 && *b <= 1.0) {
            return Err(super::user_error(format!(
                "--budgets: {b} is not a fraction in (0, 1]"
            )));
        }
    }
    for m in &args.missions {
        if !m.is_file() {
            return Err(super::user_error(format!(
                "no mission file {}",
                m.display()
            )));
        }
    }
    Ok(())
}

/// The `rover up` command line of one budgeted run.
fn up_args(
    args: &Args,
    mission: &std::path::Path,
    policy: &str,
    budget: f64,
    dir: &std::path::Path,
    store: &std::path::Path,
) -> Vec<String> {
    let mut a: Vec<String> = vec![
        "up".into(),
        mission.display().to_string(),
        "--policy".into(),
        policy.to_string(),
        "--runs".into(),
        args.runs.to_string(),
        "--speed".into(),
        args.speed.to_string(),
        "--cpu-budget".into(),
        format!("compiler={budget}"),
        "--timeout-s".into(),
        args.timeout_s.to_string(),
        "--run-dir".into(),
        dir.display().to_string(),
        "--json".into(),
    ];
    if policy != "exact" {
        a.extend(["--store".into(), store.display().to_string()]);
    }
    a
}

/// One row of the table from a run's summary.
fn row_of(
    name: &str,
    policy: String,
    budget: f64,
    s: &serde_json::Value,
    speed: f64,
    optimum: f64,
    regions_value: f64,
) -> Row {
    let g = |k: &str| s[k].as_f64().unwrap_or(f64::NAN);
    let (mean, se) = (g("mean_reward"), g("stderr"));
    let rss = s["peak_rss_mb"].clone();
    let rss_sum = rss
        .as_object()
        .map(|m| m.values().filter_map(|v| v.as_f64()).sum())
        .unwrap_or(0.0);
    Row {
        mission: name.to_string(),
        policy,
        budget,
        speed,
        runs: s["runs"].as_u64().unwrap_or(0),
        mean,
        stderr: se,
        optimum,
        regions_value,
        vs_optimum_se: (mean - optimum) / se,
        vs_regions_se: (mean - regions_value) / se,
        exact_share: g("exact_share"),
        first_exact_s: s["first_exact_after_s"].as_f64(),
        latency_p50_us: s["decision_latency_us"]["p50"].as_f64().unwrap_or(f64::NAN),
        latency_p99_us: s["decision_latency_us"]["p99"].as_f64().unwrap_or(f64::NAN),
        decisions: s["decisions"].as_u64().unwrap_or(0),
        fallbacks: s["fallback_decisions"].as_u64().unwrap_or(0),
        peak_rss_mb: rss,
        peak_rss_sum_mb: rss_sum,
        wall_s: g("wall_seconds"),
    }
}

/// The results as a markdown table.
pub fn table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| mission | policy | compiler budget | first exact (s) | exact share | mean ± SE | vs optimum (SE) | vs regions (SE) | p50 / p99 (us) | fallbacks | peak RSS MB (compiler, controller, executive, sim = sum) |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let rss = |k: &str| r.peak_rss_mb[k].as_f64().unwrap_or(f64::NAN);
        s += &format!(
            "| {} | {} | {} | {} | {:.1} % | {:.3} ± {:.3} | {:+.1} | {:+.1} | {:.0} / {:.0} | {}/{} | {:.0}, {:.0}, {:.0}, {:.0} = {:.0} |\n",
            r.mission,
            r.policy,
            r.budget,
            r.first_exact_s.map(|t| format!("{t:.2}")).unwrap_or_else(|| "-".into()),
            r.exact_share * 100.0,
            r.mean,
            r.stderr,
            r.vs_optimum_se,
            r.vs_regions_se,
            r.latency_p50_us,
            r.latency_p99_us,
            r.fallbacks,
            r.decisions,
            rss("compiler"),
            rss("controller"),
            rss("executive"),
            rss("sim"),
            r.peak_rss_sum_mb,
        );
    }
    s
}

/// Mean reward (± SE) against the budget (log axis), one line per policy, with the
/// optimum and the region policy's exact value as references.
fn plot(path: &Path, mission: &str, rows: &[&Row]) -> Result<()> {
    if rows.is_empty() {
        anyhow::bail!("no rows");
    }
    let (lo, hi) = rows.iter().fold((f64::MAX, f64::MIN), |(a, b), r| {
        (
            a.min(r.mean - r.stderr).min(r.regions_value),
            b.max(r.mean + r.stderr).max(r.optimum),
        )
    });
    let pad = ((hi - lo) * 0.1).max(1e-6);
    let (bmin, bmax) = rows.iter().fold((f64::MAX, f64::MIN), |(a, b), r| {
        (a.min(r.budget), b.max(r.budget))
    });
    let root = SVGBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{mission}: mean reward vs compiler budget"),
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(
            ((bmin * 0.7)..(bmax * 1.4)).log_scale(),
            (lo - pad)..(hi + pad),
        )?;
    chart
        .configure_mesh()
        .x_desc("compiler budget (fraction of one core)")
        .y_desc("mean reward")
        .draw()?;
    let r0 = rows[0];
    for (v, name, color) in [
        (r0.optimum, "optimum", BLACK),
        (
            r0.regions_value,
            "regions alone (exact value)",
            RGBColor(150, 150, 150),
        ),
    ] {
        chart
            .draw_series(LineSeries::new(
                [(bmin * 0.7, v), (bmax * 1.4, v)],
                color.stroke_width(1),
            ))?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color));
    }
    let mut policies: Vec<&str> = rows.iter().map(|r| r.policy.as_str()).collect();
    policies.dedup();
    policies.sort();
    policies.dedup();
    let colors = [RED, BLUE, GREEN, MAGENTA, CYAN];
    for (i, p) in policies.iter().enumerate() {
        let c = colors[i % colors.len()];
        let mut pts: Vec<(f64, f64, f64)> = rows
            .iter()
            .filter(|r| r.policy == *p)
            .map(|r| (r.budget, r.mean, r.stderr))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|&(b, m, _)| (b, m)),
                c.stroke_width(2),
            ))?
            .label(p.to_string())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c));
        chart.draw_series(
            pts.iter()
                .map(|&(b, m, _)| Circle::new((b, m), 3, c.filled())),
        )?;
        // ± one standard error.
        chart
            .draw_series(pts.iter().map(|&(b, m, se)| {
                PathElement::new([(b, m - se), (b, m + se)], c.stroke_width(1))
            }))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
