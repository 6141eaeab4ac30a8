//! Preparing a run: mission, run directory, namespace, role command lines.

use std::path::PathBuf;

use anyhow::Context;
use rover_model::mission;
use rover_model::Mission;

use super::options::{Resume, RunOptions};
use super::Args;
use crate::cli::user_error;
use crate::supervisor::RoleSpec;

pub struct Set {
    /// The mission as the file says.
    pub mission: Mission,
    /// Its extensions and wire mission (issue 8; `wire == mission` for a base file).
    pub rm: rover_model::ext_wire::RoleMission,
    /// The wire hash every message carries.
    pub hash: u64,
    pub run_dir: PathBuf,
    pub ns: String,
    pub roles: Vec<RoleSpec>,
    /// Set when this is `--resume`: what the journal scan found.
    pub resume: Option<Resume>,
    /// A partially ordered plan's fixed order (issue 8; the roles read it as plan).
    pub order_fix: Option<super::ext::OrderFix>,
}

fn default_run_dir() -> PathBuf {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    PathBuf::from("runs").join(format!("{}-{}", now.as_secs(), std::process::id()))
}

pub fn prepare(args: &Args, resume: Option<Resume>) -> anyhow::Result<Set> {
    let (text, origin) = match &args.mission {
        Some(p) => (
            std::fs::read_to_string(p)
                .map_err(|e| user_error(format!("cannot read mission {}: {e}", p.display())))?,
            p.display().to_string(),
        ),
        None => (
            mission::DEFAULT_MISSION.to_string(),
            mission::DEFAULT_MISSION_ORIGIN.to_string(),
        ),
    };
    // A partially ordered plan runs in one fixed order chosen here (issue 8).
    let (text, order_fix) = match super::ext::fix_order(&text, &origin)? {
        Some((fixed, fix)) => (fixed, Some(fix)),
        None => (text, None),
    };
    let rm =
        rover_model::ext_wire::parse(&text, &origin).map_err(|e| user_error(format!("{e}")))?;
    let m = rm.mission.clone();
    let policy = rover_compiler::process::Policy::parse(&args.policy)
        .map_err(|e| user_error(format!("{e:#}")))?;
    super::ext::check_policy(&rm, policy)?;
    if args.runs == 0 {
        return Err(user_error("--runs must be at least 1"));
    }
    for (what, p) in [("scenario", &args.scenario), ("store", &args.store)] {
        if let Some(p) = p {
            if !p.is_file() {
                return Err(user_error(format!(
                    "{what} file {} does not exist",
                    p.display()
                )));
            }
        }
    }
    let run_dir = args.run_dir.clone().unwrap_or_else(default_run_dir);
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    let run_dir = run_dir.canonicalize().unwrap_or(run_dir);
    let mission_file = run_dir.join("mission.toml");
    if resume.is_none() {
        std::fs::write(&mission_file, &text)
            .with_context(|| format!("writing {}", mission_file.display()))?;
    }
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let ns = format!(
        "up-{}-{}",
        std::process::id(),
        now.as_millis() % 1_000_000_000
    );

    let common = |v: &mut Vec<String>| {
        v.extend([
            "--mission".into(),
            mission_file.display().to_string(),
            "--ns".into(),
            ns.clone(),
            "--run-dir".into(),
            run_dir.display().to_string(),
            "--wait".into(),
            args.wait.to_string(),
            "--spin-us".into(),
            args.spin_us.to_string(),
        ])
    };
    let abs = |p: &PathBuf| {
        p.canonicalize()
            .unwrap_or_else(|_| p.clone())
            .display()
            .to_string()
    };
    let mut controller = Vec::new();
    common(&mut controller);
    let mut compiler = Vec::new();
    common(&mut compiler);
    compiler.extend(["--policy".into(), args.policy.clone()]);
    if let Some(s) = &args.store {
        compiler.extend(["--store".into(), abs(s)]);
    }
    let mut sim = Vec::new();
    common(&mut sim);
    sim.extend([
        "--seed".into(),
        args.seed.to_string(),
        "--speed".into(),
        args.speed.to_string(),
    ]);
    if let Some(s) = &args.scenario {
        sim.extend(["--scenario".into(), abs(s)]);
    }
    let mut executive = Vec::new();
    common(&mut executive);
    executive.extend([
        "--runs".into(),
        args.runs.to_string(),
        "--deadline-us".into(),
        args.deadline_us.to_string(),
    ]);
    let roles = vec![
        RoleSpec::new("compiler", compiler),
        RoleSpec::new("controller", controller),
        RoleSpec::new("sim", sim),
        RoleSpec::new("executive", executive),
    ];
    let set_json = serde_json::json!({
        "ns": ns,
        "mission": mission_file,
        "runs": args.runs,
        "seed": args.seed,
        "policy": args.policy,
        "args": roles.iter().map(|r| (r.role.to_string(), serde_json::json!(r.args))).collect::<serde_json::Map<_, _>>(),
    });
    std::fs::write(
        run_dir.join("set.json"),
        serde_json::to_string_pretty(&set_json)?,
    )
    .context("writing set.json")?;
    let hash = rm.hash;
    if resume.is_none() {
        // What `--resume` reproduces (paths absolute, as the roles got them).
        let mut recorded = args.clone();
        recorded.scenario = args.scenario.as_ref().map(|p| abs(p).into());
        recorded.store = args.store.as_ref().map(|p| abs(p).into());
        RunOptions::of(&recorded, &m.name, hash).write(&run_dir)?;
    }
    Ok(Set {
        mission: m,
        rm,
        hash,
        run_dir,
        ns,
        roles,
        resume,
        order_fix,
    })
}
