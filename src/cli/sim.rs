//! `pickcell sim`: closed-loop episodes of a cell against the simulator, in parallel, with a
//! report per episode and in total.

use super::perception::load_cell;
use super::{emit, CliError, Outcome};
use crate::sim::{run_episode, ArmKind, EpisodeReport, EpisodeSettings, FaultConfig};
use clap::Args;
use rayon::prelude::*;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Args)]
pub struct SimArgs {
    /// A cell config file or a built-in cell name.
    #[arg(long, default_value = crate::cell::DEFAULT_CELL)]
    pub cell: String,
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// Episode k runs with seed S + k.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Objects dropped into the bin per episode (seed 000's scene has 25).
    #[arg(long, default_value_t = 5)]
    pub objects: usize,
    /// How the objects go into the bin: `random` (poured: any orientation) or `upright` (top
    /// face up within 10°, any yaw: placed by hand, as in seed 001's tests).
    #[arg(long, default_value = "random")]
    pub placement: String,
    /// Release height of the objects above the bin floor (m).
    #[arg(long, default_value_t = 0.8)]
    pub drop_height: f64,
    /// Fault injection (TOML).
    #[arg(long)]
    pub faults: Option<PathBuf>,
    /// Output directory for report.json (created if missing); without it the total goes to
    /// stdout only.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run only the episodes k with k mod n = i, written "i/n".
    #[arg(long)]
    pub shard: Option<String>,
    /// `multibody` (PD joint motors) or `kinematic` (ideal tracking).
    #[arg(long, default_value = "multibody")]
    pub arm: String,
    /// Depth image size, "WIDTHxHEIGHT" (default: the cell camera's own).
    #[arg(long)]
    pub depth: Option<String>,
    /// Hold time of the grasp check, from the grip to the release (s).
    #[arg(long, default_value_t = 10.0)]
    pub hold_time: f64,
    /// Do not write report.svg next to report.json.
    #[arg(long)]
    pub no_plots: bool,
    /// Write every perception call of every episode as JSON + depth into this directory.
    #[arg(long)]
    pub dump_perception: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
}

fn parse_shard(text: &str) -> Result<(usize, usize), CliError> {
    let bad = || {
        CliError::BadInput(format!(
            "--shard: expected \"i/n\" with 0 <= i < n, got '{text}'"
        ))
    };
    let (i, n) = text.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

fn parse_size(text: &str) -> Result<[u32; 2], CliError> {
    let bad = || CliError::BadInput(format!("--depth: expected WIDTHxHEIGHT, got '{text}'"));
    let (w, h) = text.split_once('x').ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 {
        return Err(bad());
    }
    Ok([w, h])
}

/// The totals over episodes.
pub fn total_json(reports: &[EpisodeReport], wall: f64) -> Value {
    let sum = |f: &dyn Fn(&EpisodeReport) -> f64| reports.iter().map(f).sum::<f64>();
    let attempts = sum(&|r| r.attempts as f64);
    let successes = sum(&|r| r.successes as f64);
    let sim_time = sum(&|r| r.sim_time);
    let episode_wall = sum(&|r| r.wall_time);
    let setup_wall = sum(&|r| r.setup_wall_time);
    let compute = sum(&|r| r.compute_time_per_pick * r.attempts as f64);
    let mut causes: BTreeMap<String, usize> = BTreeMap::new();
    let mut stops: BTreeMap<String, usize> = BTreeMap::new();
    for r in reports {
        for (k, v) in &r.failures_by_cause {
            *causes.entry(k.clone()).or_insert(0) += v;
        }
        let stop = serde_json::to_value(&r.stop)
            .ok()
            .and_then(|v| v.get("reason").and_then(|s| s.as_str().map(String::from)))
            .unwrap_or_default();
        *stops.entry(stop).or_insert(0) += 1;
    }
    json!({
        "episodes": reports.len(),
        "objects": sum(&|r| r.objects as f64) as usize,
        "placed": sum(&|r| r.placed as f64) as usize,
        "remaining_in_bin": sum(&|r| r.remaining_in_bin as f64) as usize,
        "attempts": attempts as usize,
        "successes": successes as usize,
        "success_rate": if attempts > 0.0 { successes / attempts } else { 0.0 },
        "failures_by_cause": causes,
        "slipped": sum(&|r| r.slipped as f64) as usize,
        "reviews": sum(&|r| r.reviews as f64) as u64,
        "nudges": sum(&|r| r.nudges as f64) as u64,
        "perception_failures": sum(&|r| r.perception_failures as f64) as u64,
        "collisions": sum(&|r| r.collisions as f64) as usize,
        "limit_violations": sum(&|r| r.limit_violations as f64) as u64,
        "mean_cycle_time": if successes > 0.0 { sim_time / successes } else { 0.0 },
        "compute_time_per_pick": if attempts > 0.0 { compute / attempts } else { 0.0 },
        "sim_time": sim_time,
        // Per core: simulated seconds over the wall seconds of the episode that simulated them.
        "real_time_factor": if episode_wall > 0.0 { sim_time / episode_wall } else { 0.0 },
        "wall_time": wall,
        // Building the worlds and settling the objects, outside the real-time factor.
        "setup_wall_time": setup_wall,
        "stops": stops,
    })
}

/// The numbers of `report.svg`: success per episode, failures by cause (summed), and the cycle
/// time of every successful pick.
fn report_plot(reports: &[EpisodeReport]) -> crate::viz::SimReportPlot {
    let mut causes: BTreeMap<String, usize> = BTreeMap::new();
    for r in reports {
        for (k, v) in &r.failures_by_cause {
            *causes.entry(k.clone()).or_insert(0) += v;
        }
    }
    crate::viz::SimReportPlot {
        episode_success_rate: reports.iter().map(|r| r.success_rate).collect(),
        failures_by_cause: causes.into_iter().collect(),
        cycle_times_s: reports
            .iter()
            .flat_map(|r| r.attempts_detail.iter().filter(|a| a.success))
            .map(|a| a.cycle_time)
            .collect(),
    }
}

pub fn sim(a: &SimArgs) -> Result<Outcome, CliError> {
    let cell = load_cell(&a.cell)?;
    let (shard_i, shard_n) = match &a.shard {
        Some(s) => parse_shard(s)?,
        None => (0, 1),
    };
    if a.episodes == 0 {
        return Err(CliError::BadInput("--episodes must be >= 1".into()));
    }
    if a.objects == 0 {
        return Err(CliError::BadInput("--objects must be >= 1".into()));
    }
    if !(a.hold_time.is_finite() && a.hold_time >= 0.0) {
        return Err(CliError::BadInput(format!(
            "--hold-time must be >= 0, got {}",
            a.hold_time
        )));
    }
    let upright = match a.placement.as_str() {
        "random" => None,
        "upright" => Some(10f64.to_radians()),
        other => {
            return Err(CliError::BadInput(format!(
                "--placement: expected random or upright, got '{other}'"
            )))
        }
    };
    let arm = match a.arm.as_str() {
        "multibody" => ArmKind::Multibody,
        "kinematic" => ArmKind::Kinematic,
        other => {
            return Err(CliError::BadInput(format!(
                "--arm: expected multibody or kinematic, got '{other}'"
            )))
        }
    };
    let faults = match &a.faults {
        Some(p) => FaultConfig::load(p).map_err(|e| CliError::BadInput(e.to_string()))?,
        None => FaultConfig::default(),
    };
    let depth = a.depth.as_deref().map(parse_size).transpose()?;
    let episodes: Vec<usize> = (0..a.episodes).filter(|k| k % shard_n == shard_i).collect();
    let settings_for = |k: usize| {
        let mut s = EpisodeSettings::new(a.seed.wrapping_add(k as u64), a.objects);
        s.arm = arm;
        s.drop.upright = upright;
        s.drop.drop_height = a.drop_height;
        s.grasp.hold_time = a.hold_time;
        s.faults = faults.clone();
        s.dump_perception = a.dump_perception.clone();
        if depth.is_some() {
            s.sensor.depth_size = depth;
        }
        s
    };
    // Bad settings are bad input: check them once before starting the pool.
    if let Some(&k) = episodes.first() {
        crate::sim::check_episode_settings(&cell, &settings_for(k))
            .map_err(|e| CliError::BadInput(e.to_string()))?;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads.unwrap_or(0))
        .build()
        .map_err(|e| CliError::BadInput(format!("--threads: {e}")))?;
    eprintln!(
        "{}: {} episode(s) of {} objects{}",
        cell.config.name,
        episodes.len(),
        a.objects,
        if shard_n > 1 {
            format!(", shard {shard_i}/{shard_n}")
        } else {
            String::new()
        }
    );
    let bar = indicatif::ProgressBar::new(episodes.len() as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg} [{bar:40}] {pos}/{len} episodes ({elapsed}, eta {eta})",
    ) {
        bar.set_style(style);
    }
    bar.set_message("sim");
    bar.tick();
    let wall = Instant::now();
    let results: Vec<(usize, Result<EpisodeReport, String>)> = pool.install(|| {
        episodes
            .par_iter()
            .map(|&k| {
                let r = run_episode(&cell, &settings_for(k)).map_err(|e| e.to_string());
                bar.inc(1);
                (k, r)
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall = wall.elapsed().as_secs_f64();
    let mut reports = Vec::new();
    let mut errors = Vec::new();
    for (k, r) in results {
        match r {
            Ok(r) => reports.push((k, r)),
            Err(e) => {
                eprintln!("episode {k}: {e}");
                errors.push(json!({"episode": k, "error": e}));
            }
        }
    }
    let only: Vec<EpisodeReport> = reports.iter().map(|(_, r)| r.clone()).collect();
    let total = total_json(&only, wall);
    let failed = !errors.is_empty()
        || only
            .iter()
            .any(|r| r.collisions > 0 || r.limit_violations > 0);
    let episodes_json: Vec<Value> = reports
        .iter()
        .map(|(k, r)| {
            let mut v = serde_json::to_value(r).unwrap_or(Value::Null);
            if let Some(o) = v.as_object_mut() {
                o.insert("episode".into(), json!(k));
            }
            v
        })
        .collect();
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).map_err(|e| CliError::Io {
            path: dir.display().to_string(),
            source: e,
        })?;
        let report = json!({
            "cell": cell.config.name,
            "seed": a.seed,
            "shard": [shard_i, shard_n],
            "settings": serde_json::to_value(settings_for(0)).unwrap_or(Value::Null),
            "total": total,
            "episodes": episodes_json,
            "errors": errors,
        });
        let path = dir.join("report.json");
        let text =
            serde_json::to_string_pretty(&report).map_err(|e| CliError::Output(e.to_string()))?;
        std::fs::write(&path, text).map_err(|e| CliError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        eprintln!("wrote {}", path.display());
        if !a.no_plots {
            let plot = report_plot(&only);
            let path = dir.join("report.svg");
            crate::viz::write_report_svg(&path, &plot)
                .map_err(|e| CliError::Output(e.to_string()))?;
            eprintln!("wrote {}", path.display());
        }
    }
    eprintln!(
        "{} attempts, {} successes ({:.1} %), {} collisions, {} limit violations, RTF {:.1}",
        total["attempts"],
        total["successes"],
        100.0 * total["success_rate"].as_f64().unwrap_or(0.0),
        total["collisions"],
        total["limit_violations"],
        total["real_time_factor"].as_f64().unwrap_or(0.0)
    );
    emit(&json!({"cell": cell.config.name, "total": total, "errors": errors}))?;
    Ok(if failed { Outcome::Failed } else { Outcome::Ok })
}
