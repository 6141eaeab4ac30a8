//! The validation family of the region controllers (`region::family`): for every cell
//! (resources x tightness x plan length) and seed, the exact value `regions:N:E` keeps
//! as a fraction of the optimum, then the worst and the mean per cell and overall.
//!
//! ```sh
//! cargo run --release -p rover-solver --example regions_family -- --seeds 0..2
//! cargo run --release -p rover-solver --example regions_family -- \
//!     --seeds 0..4 --estimators curves,lagrange --exact-choice --cells k1
//! ```

use std::collections::BTreeMap;

use clap::Parser;
use rover_solver::estimator::EstimatorKind;
use rover_solver::region::family::{measure, position_gains, Cell};
use rover_solver::region::DEFAULT_ESTIMATOR;

#[derive(Parser)]
struct Args {
    /// Seeds per cell, `A..B` (B excluded).
    #[arg(long, default_value = "0..2")]
    seeds: String,
    /// Regions of the libraries.
    #[arg(long, default_value_t = 16)]
    regions: usize,
    /// Estimators, comma-separated [default: the default estimator of `regions:N`].
    #[arg(long)]
    estimators: Option<String>,
    /// Also choose with the exact value-to-go in place of the estimate (`exact:E`).
    #[arg(long)]
    exact_choice: bool,
    /// Only cells whose name contains this (e.g. `k1`, `very-tight`, `len 4-12`).
    #[arg(long)]
    cells: Option<String>,
    /// Print one line per mission.
    #[arg(long)]
    verbose: bool,
    /// For missions below this fraction, the value each plan position gains when its
    /// region alone is chosen with the exact value-to-go (default estimator only).
    #[arg(long)]
    positions_below: Option<f64>,
    /// Print each mission's plan and resources (Debug form).
    #[arg(long)]
    dump: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let (lo, hi) = a
        .seeds
        .split_once("..")
        .and_then(|(x, y)| Some((x.parse::<u64>().ok()?, y.parse::<u64>().ok()?)))
        .ok_or_else(|| anyhow::anyhow!("--seeds: expected A..B"))?;
    let kinds: Vec<EstimatorKind> = match &a.estimators {
        None => vec![DEFAULT_ESTIMATOR],
        Some(s) => s
            .split(',')
            .map(|e| {
                EstimatorKind::parse(e).ok_or_else(|| anyhow::anyhow!("unknown estimator `{e}`"))
            })
            .collect::<anyhow::Result<_>>()?,
    };
    let cells: Vec<Cell> = Cell::all()
        .into_iter()
        .filter(|c| {
            a.cells
                .as_ref()
                .is_none_or(|f| c.name().contains(f.as_str()))
        })
        .collect();
    let t0 = std::time::Instant::now();
    // Per cell, per controller: fractions.
    let mut table: BTreeMap<Cell, BTreeMap<String, Vec<f64>>> = BTreeMap::new();
    let mut myopic: BTreeMap<Cell, Vec<f64>> = BTreeMap::new();
    let mut names: Vec<String> = Vec::new();
    let mut worst_missions: Vec<(f64, String)> = Vec::new();
    for &cell in &cells {
        for seed in lo..hi {
            if a.dump {
                let m = rover_solver::region::family::family_mission(seed, cell);
                println!("{} resources {:?}", m.name, m.resources);
                println!(
                    "  plan {:?}",
                    m.plan
                        .iter()
                        .map(|e| (e.activity, e.weight))
                        .collect::<Vec<_>>()
                );
                for t in &m.activities {
                    println!("  {} reward {:?}", t.name, t.reward);
                    for l in &t.levels {
                        for md in &l.modules {
                            println!(
                                "    {} {}: {:?}",
                                l.name,
                                md.name,
                                md.outcomes
                                    .iter()
                                    .map(|o| (
                                        o.from.lo,
                                        o.from.hi,
                                        o.q,
                                        (o.p * 1000.0).round() / 1000.0,
                                        o.use_.as_slice().to_vec()
                                    ))
                                    .collect::<Vec<_>>()
                            );
                        }
                    }
                }
            }
            let r = measure(seed, cell, a.regions, &kinds, a.exact_choice);
            myopic.entry(cell).or_default().push(r.myopic);
            let mut line = format!(
                "{:<26} seed {seed:3} len {:2} types {} Q {} states {:5} myopic {:.4}",
                cell.name(),
                r.len,
                r.types,
                r.qualities,
                r.states,
                r.myopic
            );
            for (name, f) in &r.fractions {
                if !names.contains(name) {
                    names.push(name.clone());
                }
                table
                    .entry(cell)
                    .or_default()
                    .entry(name.clone())
                    .or_default()
                    .push(*f);
                line += &format!("  {name} {f:.4}");
            }
            if let Some((_, f)) = r.fractions.iter().find(|(n, _)| n.starts_with("regions:")) {
                worst_missions.push((*f, line.clone()));
            }
            if a.verbose {
                println!("{line}");
            }
            let worst = r
                .fractions
                .iter()
                .filter(|(n, _)| n.starts_with("regions:"))
                .map(|x| x.1)
                .fold(1.0, f64::min);
            if a.positions_below.is_some_and(|b| worst < b) {
                let (base, gains) = position_gains(seed, cell, a.regions, kinds[0]);
                let mut s = format!("    positions (base {base:.4}):");
                for (i, act, rest, g) in gains {
                    if g.abs() > 1e-4 {
                        s += &format!(" [{i} a{act} rest {rest}: {:+.2}%]", 100.0 * g);
                    }
                }
                println!("{s}");
            }
        }
    }
    println!(
        "\nregions:{} on the validation family, seeds {lo}..{hi} per cell ({:.0} s); worst / mean fraction of the optimum",
        a.regions,
        t0.elapsed().as_secs_f64()
    );
    let mut head = format!("| {:<26} | {:>14} |", "cell", "myopic mean");
    for n in &names {
        head += &format!(" {:>22} |", format!("{n} worst / mean"));
    }
    println!("{head}");
    println!(
        "|{}|",
        head.split('|')
            .filter(|s| !s.is_empty())
            .map(|s| "-".repeat(s.len()))
            .collect::<Vec<_>>()
            .join("|")
    );
    let mut all: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for (cell, per) in &table {
        let my = &myopic[cell];
        let mut row = format!(
            "| {:<26} | {:>14.4} |",
            cell.name(),
            my.iter().sum::<f64>() / my.len() as f64
        );
        for n in &names {
            let v = &per[n];
            all.entry(n.clone()).or_default().extend(v);
            let worst = v.iter().copied().fold(f64::INFINITY, f64::min);
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            row += &format!(" {:>10.2} / {:>9.2} |", 100.0 * worst, 100.0 * mean);
        }
        println!("{row}");
    }
    let mut row = format!("| {:<26} | {:>14} |", "all", "");
    for n in &names {
        let v = &all[n];
        let worst = v.iter().copied().fold(f64::INFINITY, f64::min);
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        row += &format!(" {:>10.2} / {:>9.2} |", 100.0 * worst, 100.0 * mean);
    }
    println!("{row}");
    worst_missions.sort_by(|x, y| x.0.total_cmp(&y.0));
    println!("\nworst missions:");
    for (_, l) in worst_missions.iter().take(8) {
        println!("  {l}");
    }
    Ok(())
}
