//! `pickcell sim`: closed-loop episodes of a cell against the simulator, in parallel, with a
//! report per episode and in total.

use super::perception::load_cell;
use super::{emit, CliError, Outcome};
use crate::sim::episode::{run_episode_with_progress, PickProgress, SimTotal};
use crate::sim::{ArmKind, EpisodeReport, EpisodeSettings, FaultConfig};
use clap::Args;
use rayon::prelude::*;
use serde_json::{json, Value};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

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

/// `--placement`: the largest tilt of an object's top face from up (None: any).
fn parse_placement(text: &str) -> Result<Option<f64>, CliError> {
    match text {
        "random" => Ok(None),
        "upright" => Ok(Some(10f64.to_radians())),
        other => Err(CliError::BadInput(format!(
            "--placement: expected random or upright, got '{other}'"
        ))),
    }
}

fn parse_arm(text: &str) -> Result<ArmKind, CliError> {
    match text {
        "multibody" => Ok(ArmKind::Multibody),
        "kinematic" => Ok(ArmKind::Kinematic),
        other => Err(CliError::BadInput(format!(
            "--arm: expected multibody or kinematic, got '{other}'"
        ))),
    }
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

/// A rate as a percentage, or "no attempts" where there is none.
fn percent(rate: Option<f64>) -> String {
    rate.map_or_else(|| "no attempts".into(), |r| format!("{:.1} %", 100.0 * r))
}

/// Objects neither placed nor in the bin (knocked out of it), said when there are any.
fn out_of_bin(objects: usize, placed: usize, in_bin: usize) -> String {
    match objects.saturating_sub(placed + in_bin) {
        0 => String::new(),
        n => format!(", {n} out of the bin"),
    }
}

/// The stderr line of one finished episode.
pub fn episode_line(k: usize, r: &EpisodeReport) -> String {
    format!(
        "episode {k} (seed {}): placed {} of {} objects, {} left in the bin{}; {} attempts, {} \
         successes ({}); stop: {}; {:.1} s simulated",
        r.seed,
        r.placed,
        r.objects,
        r.remaining_in_bin,
        out_of_bin(r.objects, r.placed, r.remaining_in_bin),
        r.attempts,
        r.successes,
        percent(r.success_rate),
        r.stop.reason(),
        r.sim_time
    )
}

/// The stderr summary of a run of `cell`.
pub fn total_line(cell: &str, t: &SimTotal) -> String {
    format!(
        "{cell}: placed {} of {} objects, {} left in the bin{} ({} episode(s)); {} attempts, {} \
         successes ({}), {} collisions, {} limit violations, RTF {}",
        t.placed,
        t.objects,
        t.remaining_in_bin,
        out_of_bin(t.objects, t.placed, t.remaining_in_bin),
        t.episodes,
        t.attempts,
        t.successes,
        percent(t.success_rate),
        t.collisions,
        t.limit_violations,
        t.real_time_factor
            .map_or_else(|| "-".into(), |f| format!("{f:.1}"))
    )
}

/// Progress of a run: on a terminal a bar that ticks steadily and counts picks and placed
/// objects as they happen; otherwise one line per finished episode.
struct Progress {
    bar: indicatif::ProgressBar,
    tty: bool,
    objects: usize,
    picks: AtomicUsize,
    placed: AtomicUsize,
}

impl Progress {
    fn new(episodes: usize, objects: usize) -> Progress {
        let tty = std::io::stderr().is_terminal();
        let bar = if tty {
            let bar = indicatif::ProgressBar::new(episodes as u64);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{spinner} {msg} [{bar:30}] {pos}/{len} episodes ({elapsed}, eta {eta})",
            ) {
                bar.set_style(style);
            }
            bar.enable_steady_tick(Duration::from_millis(200));
            bar
        } else {
            indicatif::ProgressBar::hidden()
        };
        let p = Progress {
            bar,
            tty,
            objects: episodes * objects,
            picks: AtomicUsize::new(0),
            placed: AtomicUsize::new(0),
        };
        p.show();
        p
    }

    fn show(&self) {
        self.bar.set_message(format!(
            "sim: {} pick(s), {} of {} objects placed",
            self.picks.load(Ordering::Relaxed),
            self.placed.load(Ordering::Relaxed),
            self.objects
        ));
    }

    fn pick(&self, p: &PickProgress) {
        self.picks.fetch_add(1, Ordering::Relaxed);
        if p.success {
            self.placed.fetch_add(1, Ordering::Relaxed);
        }
        self.show();
    }

    fn episode_done(&self, k: usize, r: &Result<EpisodeReport, String>) {
        let line = match r {
            Ok(r) => episode_line(k, r),
            Err(e) => format!("episode {k}: failed: {e}"),
        };
        if self.tty {
            self.bar.println(line);
        } else {
            eprintln!("{line}");
        }
        self.bar.inc(1);
    }
}

/// Writes `report.json` into `dir` (created if missing) and, given the episodes, `report.svg`.
fn write_report(
    dir: &Path,
    report: &Value,
    plot: Option<&Vec<(usize, EpisodeReport)>>,
) -> Result<(), CliError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| CliError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let path = dir.join("report.json");
    let text = serde_json::to_string_pretty(report).map_err(|e| CliError::Output(e.to_string()))?;
    std::fs::write(&path, text).map_err(io(&path))?;
    eprintln!("wrote {}", path.display());
    if let Some(reports) = plot {
        let numbered: Vec<(usize, &EpisodeReport)> = reports.iter().map(|(k, r)| (*k, r)).collect();
        let path = dir.join("report.svg");
        crate::viz::write_report_svg(&path, &crate::viz::SimReportPlot::from_episodes(&numbered))
            .map_err(|e| CliError::Output(e.to_string()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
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
    let upright = parse_placement(&a.placement)?;
    let arm = parse_arm(&a.arm)?;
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
    let progress = Progress::new(episodes.len(), a.objects);
    let wall = Instant::now();
    let results: Vec<(usize, Result<EpisodeReport, String>)> = pool.install(|| {
        episodes
            .par_iter()
            .map(|&k| {
                let r =
                    run_episode_with_progress(&cell, &settings_for(k), &mut |p| progress.pick(&p))
                        .map_err(|e| e.to_string());
                progress.episode_done(k, &r);
                (k, r)
            })
            .collect()
    });
    progress.bar.finish_and_clear();
    let wall = wall.elapsed().as_secs_f64();
    let mut reports = Vec::new();
    let mut errors = Vec::new();
    for (k, r) in results {
        match r {
            Ok(r) => reports.push((k, r)),
            Err(e) => errors.push(json!({"episode": k, "error": e})),
        }
    }
    let only: Vec<EpisodeReport> = reports.iter().map(|(_, r)| r.clone()).collect();
    let total = SimTotal::of(&only, wall);
    let total_json = serde_json::to_value(&total).map_err(|e| CliError::Output(e.to_string()))?;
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
        let report = json!({
            "cell": cell.config.name,
            "seed": a.seed,
            "shard": [shard_i, shard_n],
            "settings": serde_json::to_value(settings_for(0)).unwrap_or(Value::Null),
            "total": total_json,
            "episodes": episodes_json,
            "errors": errors,
        });
        write_report(dir, &report, (!a.no_plots).then_some(&reports))?;
    }
    eprintln!("{}", total_line(&cell.config.name, &total));
    emit(&json!({"cell": cell.config.name, "total": total_json, "errors": errors}))?;
    Ok(if failed { Outcome::Failed } else { Outcome::Ok })
}
