//! `pickcell plan`: grasp estimation, motion planning and tracking in one go.

use super::args::parse_floats;
use super::output::{prepare_dir, remove_old, write_atomic};
use super::perception::{candidate_json, load_cell, load_perception, pose_json};
use super::{emit, CliError, Outcome};
use crate::cell::{collision_scene, plan_pick, plan_settings, Cell, PickMotion, PickPlan};
use crate::perception::{DepthImage, PerceptionInput, PinholeCamera};
use crate::trajectory::write_trajectory_csv;
use crate::viz::{
    plan_plots, replay_scene, write_replay_rrd, CaptureInput, VizError, PLAN_PLOT_FILES,
};
use clap::Args;
use serde_json::{json, Value};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct PlanArgs {
    /// A cell config file or a built-in cell name.
    #[arg(long, default_value = crate::cell::DEFAULT_CELL)]
    pub cell: String,
    /// Perception input (JSON).
    #[arg(long)]
    pub perception: String,
    /// Start configuration (default: the cell's first view configuration).
    #[arg(long)]
    pub q0: Option<String>,
    /// Output directory for plan.json, trajectory.csv and the plots (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Do not write the plots (joints.svg, tcp.svg, tracking.svg).
    #[arg(long)]
    pub no_plots: bool,
    /// Also write a 3D replay of the plan for the Rerun viewer (`rerun FILE`); needs a build
    /// with `--features rerun`.
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
}

/// Frame rate of the replay (Hz): smooth to watch, small to store.
const REPLAY_RATE_HZ: f64 = 30.0;

pub fn plan(a: &PlanArgs) -> Result<Outcome, CliError> {
    if a.rrd.is_some() && !cfg!(feature = "rerun") {
        return Err(CliError::BadInput(format!(
            "--rrd: {}",
            VizError::RerunNotBuilt
        )));
    }
    let cell = load_cell(&a.cell)?;
    let (input, depth) = load_perception(&cell, &a.perception)?;
    // Before any work: the directory is usable, and no file of an older plan is left to pass
    // for this one's (plan.json, written last, marks a complete run).
    prepare_dir(&a.out, "--out")?;
    let mut old_files = vec!["plan.json", "trajectory.csv"];
    old_files.extend(PLAN_PLOT_FILES.iter().copied());
    remove_old(&a.out, &old_files)?;
    let q0 = match &a.q0 {
        Some(text) => {
            let q = parse_floats("--q0", text)?;
            if q.len() != cell.robot.dof() {
                return Err(CliError::BadInput(format!(
                    "--q0: expected {} joint values, got {}",
                    cell.robot.dof(),
                    q.len()
                )));
            }
            if let Some((i, v)) = cell.robot.first_limit_violation(&q) {
                return Err(CliError::BadInput(format!(
                    "--q0: joint '{}' = {v} is outside its limits [{}, {}]",
                    cell.robot.joint_names[i],
                    cell.robot.limits[i].lower,
                    cell.robot.limits[i].upper
                )));
            }
            q
        }
        None => cell
            .view_configurations
            .first()
            .cloned()
            .ok_or_else(|| CliError::BadInput("the cell has no view pose; give --q0".into()))?,
    };
    let settings = plan_settings(&cell).map_err(|e| CliError::BadInput(e.to_string()))?;
    let scene = collision_scene(&cell).map_err(|e| CliError::BadInput(e.to_string()))?;
    let pick = plan_pick(
        &cell,
        &scene,
        &input,
        depth.as_ref().map(|(i, c)| (i, *c)),
        &q0,
        &settings,
    )
    .map_err(|e| CliError::BadInput(e.to_string()))?;

    let rejected =
        serde_json::to_value(&pick.grasps.rejected).map_err(|e| CliError::Output(e.to_string()))?;
    let (kind, chosen, summary, trajectory) = match &pick.motion {
        PickMotion::Grasp {
            candidate,
            variant,
            alternative,
            base_T_grasp,
            plan,
            unexplained_depth_points,
        } => (
            "grasp",
            {
                let mut c = candidate_json(&pick.grasps.candidates[*candidate]);
                c["unexplained_depth_points"] = json!(unexplained_depth_points);
                c["detected_base_T_grasp"] = c["base_T_grasp"].clone();
                c["base_T_grasp"] = pose_json(base_T_grasp);
                c["variant"] = json!(variant);
                c["alternative"] = json!(alternative);
                c
            },
            plan.summary(&cell.robot),
            Some(&plan.result.samples),
        ),
        PickMotion::Review { plan, view } => {
            let r = pick.grasps.review.as_ref();
            let v = r.and_then(|r| r.views.get(*view));
            (
                "review_circle",
                json!({
                    "object_id": r.map(|r| r.object_id),
                    "reason": r.map(|r| r.reason.clone()),
                    "attempt": r.map(|r| r.attempt),
                    "view": view,
                    "angle": v.map(|v| v.angle),
                    "base_T_cam": v.map(|v| pose_json(&v.base_T_cam)),
                }),
                plan.summary(&cell.robot),
                Some(&plan.result.samples),
            )
        }
        PickMotion::None => match &pick.last_failure {
            Some(plan) => ("none", Value::Null, plan.summary(&cell.robot), None),
            None => {
                let doc = json!({
                    "cell": cell.config.name, "motion": "none", "status": "nothing_to_grasp",
                    "message": "no candidate to plan for", "tried": pick.tried,
                    "rejected": rejected, "q0": q0,
                });
                let rrd = write_replay(a, &cell, &pick, &input, depth.as_ref(), &q0)?;
                write_json(&a.out.join("plan.json"), &doc)?;
                emit(
                    &json!({"status": "nothing_to_grasp", "out": a.out, "plots": [], "rrd": rrd}),
                )?;
                eprintln!(
                    "plan: nothing to grasp ({} objects rejected)",
                    pick.grasps.rejected.len()
                );
                return Ok(Outcome::Failed);
            }
        },
    };
    let doc = json!({
        "cell": cell.config.name,
        "robot": cell.robot.name,
        "motion": kind,
        "chosen": chosen,
        "q0": q0,
        "plan": summary,
        "collision": collision_json(&pick)?,
        "tried": pick.tried,
        "rejected": rejected,
        "warnings": pick.grasps.warnings,
    });
    if let Some(t) = trajectory {
        let mut csv = Vec::new();
        write_trajectory_csv(&mut csv, t).map_err(|e| CliError::Output(e.to_string()))?;
        write_atomic(&a.out.join("trajectory.csv"), &csv)?;
    }
    let plots = if a.no_plots {
        Vec::new()
    } else {
        match plan_plots(&cell, &pick) {
            Some(p) => p
                .write(&a.out)
                .map_err(|e| CliError::Output(e.to_string()))?,
            None => Vec::new(),
        }
    };
    let rrd = write_replay(a, &cell, &pick, &input, depth.as_ref(), &q0)?;
    write_json(&a.out.join("plan.json"), &doc)?;
    let ok = pick.ok();
    emit(&json!({
        "status": if ok { "ok" } else { "failed" },
        "motion": kind,
        "message": summary.message,
        "duration_s": summary.duration,
        "t_a": summary.t_a,
        "t_f": summary.t_f,
        "max_position_error_m": summary.tracking.max_position_error,
        "max_orientation_error_rad": summary.tracking.max_orientation_error,
        "min_manipulability": summary.tracking.min_manipulability,
        "out": a.out,
        "plots": plots,
        "rrd": rrd,
    }))?;
    eprintln!(
        "plan: {kind}, {}, {:.2} s of motion, {} candidate(s) tried before it; wrote {}",
        summary.message,
        summary.duration,
        pick.tried.len(),
        a.out.display()
    );
    Ok(if ok { Outcome::Ok } else { Outcome::Failed })
}

/// The replay, when `--rrd` asks for it; returns the path written.
fn write_replay(
    a: &PlanArgs,
    cell: &Cell,
    pick: &PickPlan,
    input: &PerceptionInput,
    depth: Option<&(DepthImage, PinholeCamera)>,
    q0: &[f64],
) -> Result<Option<PathBuf>, CliError> {
    let Some(path) = &a.rrd else {
        return Ok(None);
    };
    let capture = CaptureInput {
        input,
        depth: depth.map(|(i, c)| (i, *c)),
    };
    let scene = replay_scene(cell, pick, Some(capture), q0, REPLAY_RATE_HZ)
        .map_err(|e| CliError::Output(e.to_string()))?;
    for w in &scene.warnings {
        eprintln!("replay: {w}");
    }
    write_replay_rrd(path, &scene).map_err(|e| CliError::Output(e.to_string()))?;
    Ok(Some(path.clone()))
}

fn write_json(path: &std::path::Path, v: &Value) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(v).map_err(|e| CliError::Output(e.to_string()))?;
    write_atomic(path, (text + "\n").as_bytes())
}

/// plan.json's `collision`: the chosen motion's check (`clear`, `min_distance`, `closest`, the
/// per-run, grasp-pose and sweep reports; `clear` false when nothing planned) and the
/// alternatives searched for every candidate object tried.
fn collision_json(pick: &PickPlan) -> Result<Value, CliError> {
    let mut v = match &pick.collision {
        Some(c) => serde_json::to_value(c).map_err(|e| CliError::Output(e.to_string()))?,
        None => json!({ "clear": false }),
    };
    v["alternatives"] =
        serde_json::to_value(&pick.alternatives).map_err(|e| CliError::Output(e.to_string()))?;
    Ok(v)
}
