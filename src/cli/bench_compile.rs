//! `rover bench compile [--json] [--out DIR]`: the paper's Figure 2 sweep on a generated
//! instance (docs/cli.md, `rover bench compile`) plus scaling figures, backups per second, the
//! fraction of the machine's f64 FMA peak and peak memory. Each figure is the median of
//! `--repeats` runs. The plot (`figure2.svg`) and the generated instances as mission
//! files (`figure2-unit<U>.toml`, fed to `rover solve` and bench/mdptoolbox_compare.py)
//! go to `--out` (default `target/bench-compile`), with the scaling instances
//! (`bench-plan-<n>.toml`, `bench-resources-<k>.toml`) for runs outside this process.
//!
//! `--export-mdp FILE --mission M` writes mission M flattened to an explicit MDP
//! (format: rover_solver::mdp_export) and exits.
use crate::{errln, outln};
use std::{fs, io::BufWriter, path::PathBuf, process::ExitCode};

use anyhow::Context;
use rover_bench::{figure2, machine, plot, scaling, toml_out};
use rover_model::Grid;
use rover_solver::mdp_export;

/// The Figure 2 sweep (unit sizes 1, 10, 20, 40, 80) and compiler scaling figures.
#[derive(clap::Args)]
pub struct Args {
    /// Print JSON instead of human output.
    #[arg(long)]
    pub json: bool,
    /// Directory for the plot and the generated mission files.
    #[arg(long, default_value = "target/bench-compile")]
    pub out: PathBuf,
    /// Runs per figure (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Skip the scaling figures (plan length, resources, sol of 100 activities).
    #[arg(long)]
    pub no_scaling: bool,
    /// Write the mission given by --mission flattened to an explicit MDP, then exit.
    #[arg(long, hide = true, requires = "mission")]
    pub export_mdp: Option<PathBuf>,
    /// Mission file for --export-mdp.
    #[arg(long, hide = true)]
    pub mission: Option<PathBuf>,
    /// With --export-mdp: print the flattened MDP's shape as JSON (`states`,
    /// `actions`, `horizon`) and write nothing (lets a caller check memory first).
    #[arg(long, hide = true)]
    pub shape_only: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let (Some(file), Some(mission)) = (&args.export_mdp, &args.mission) {
        let m = super::solve::load_mission(mission)?;
        let grid = Grid::new(&m);
        let mdp = mdp_export::flatten(&m, &grid).context("flattening the mission")?;
        if args.shape_only {
            let shape = serde_json::json!({
                "states": mdp.states, "actions": mdp.actions, "horizon": mdp.horizon,
            });
            outln!("{shape}")?;
            return Ok(ExitCode::SUCCESS);
        }
        let f = fs::File::create(file).with_context(|| format!("creating {}", file.display()))?;
        let nnz = mdp_export::write(&mdp, &mut BufWriter::new(f))
            .with_context(|| format!("writing {}", file.display()))?;
        errln!(
            "wrote {}: {} states, {} actions, horizon {}, {} transitions",
            file.display(),
            mdp.states,
            mdp.actions,
            mdp.horizon,
            nnz
        );
        return Ok(ExitCode::SUCCESS);
    }
    fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    for u in figure2::UNITS.into_iter().chain(figure2::EXTRA_UNITS) {
        let path = args.out.join(format!("figure2-unit{u}.toml"));
        let (m, forms) = figure2::instance(u);
        // Factored (quality and consumption lists): the product written out is up to
        // 2.7 MB of outcome rows.
        let text = toml_out::mission_toml_with(&m, |_, l, j| Some(&forms[l][j]));
        fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    for (stem, m) in scaling::instances() {
        let path = args.out.join(format!("{stem}.toml"));
        fs::write(&path, toml_out::mission_toml(&m))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let peak = machine::peak();
    let bar = crate::progress::Bar::spinner("Figure 2 sweep", args.json);
    let rows = figure2::sweep(args.repeats);
    let svg = args.out.join("figure2.svg");
    plot::figure2_svg(&rows, &svg).context("drawing the Figure 2 plot")?;
    let unit1 = &rows[0];
    // The fraction of the FMA peak is what the dense kernel executes, timed on its own
    // (`solve_plan_dense`): the default solve holds Figure 2's levels as runs and
    // does far fewer multiply-adds than either the backups or the dense kernel.
    let fraction = unit1.fmas_per_s / peak.fma_per_s;
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let scale = if args.no_scaling {
        Vec::new()
    } else {
        scaling::scaling(args.repeats.min(3))
    };
    drop(bar);
    let rss = machine::peak_rss_bytes();
    if args.json {
        let out = serde_json::json!({
            "rows": rows,
            "unit1": { "seconds": unit1.seconds, "backups": unit1.backups,
                        "backups_per_s": unit1.backups_per_s,
                        "dense_seconds": unit1.dense_seconds,
                        "dense_backups_per_s": unit1.dense_backups_per_s, "fmas": unit1.fmas,
                        "fmas_per_s": unit1.fmas_per_s, "fraction_of_fma_peak": fraction },
            "machine": peak,
            "scaling": scale,
            "peak_rss_bytes": rss,
            "plot": svg,
            "repeats": args.repeats,
            "loadavg": load.trim(),
        });
        outln!("{}", serde_json::to_string(&out).context("serialising")?)?;
        return Ok(ExitCode::SUCCESS);
    }
    outln!("Figure 2 sweep: 1 PRU, 3 levels x (5 modules + skip), 10,000 time units, 101 qualities (median of {})", args.repeats)?;
    outln!(
        "{:>5} {:>11} {:>9} {:>9} {:>11} {:>13} {:>11} {:>11} {:>13} {:>12}",
        "unit",
        "ms",
        "cpu ms",
        "dense ms",
        "states",
        "policy bytes",
        "rle bytes",
        "value loss",
        "backups",
        "backups/s"
    )?;
    for r in &rows {
        outln!(
            "{:>5} {:>11.3} {:>9.3} {:>9.3} {:>11} {:>13} {:>11} {:>10.3}% {:>13} {:>12.3e}",
            r.unit,
            r.seconds * 1e3,
            r.cpu_seconds * 1e3,
            r.dense_seconds * 1e3,
            r.states,
            r.policy_bytes,
            r.policy_bytes_rle
                .map_or_else(|| "-".to_string(), |b| b.to_string()),
            r.value_loss * 100.0,
            r.backups,
            r.backups_per_s
        )?;
    }
    outln!(
        "machine: {} cores x {} FMA units x {} f64 lanes ({}) x {:.2} GHz = {:.3e} FMA/s peak\n\
         unit 1: {:.3e} outcome backups/s (levels held as runs: one sum per run of equal values, not per state);\n\
         unit 1, every level through the dense kernel: {:.3} ms, {:.3e} backups/s, executing {:.3e} FMA/s = {:.1}% of the peak",
        peak.cores, peak.fma_units, peak.lanes, peak.isa, peak.ghz, peak.fma_per_s, unit1.backups_per_s,
        unit1.dense_seconds * 1e3, unit1.dense_backups_per_s, unit1.fmas_per_s, fraction * 100.0
    )?;
    if !scale.is_empty() {
        outln!("\nScaling (median of {}):", args.repeats.min(3))?;
        outln!(
            "{:<18} {:>10} {:>4} {:>11} {:>10} {:>10} {:>13} {:>12} {:>10}",
            "case",
            "activities",
            "res",
            "grid",
            "seconds",
            "cpu s",
            "backups",
            "backups/s",
            "peak MB"
        )?;
        for r in &scale {
            outln!(
                "{:<18} {:>10} {:>4} {:>11} {:>10.4} {:>10.4} {:>13} {:>12.3e} {:>10.1}",
                r.case,
                r.activities,
                r.resources,
                r.grid_states,
                r.seconds,
                r.cpu_seconds,
                r.backups,
                r.backups_per_s,
                r.peak_rss_bytes as f64 / 1e6
            )?;
        }
    }
    outln!("load average during the run: {}", load.trim())?;
    outln!(
        "\npeak RSS {:.1} MB; plot {}; instances {}/figure2-unit*.toml",
        rss as f64 / 1e6,
        svg.display(),
        args.out.display()
    )?;
    Ok(ExitCode::SUCCESS)
}
