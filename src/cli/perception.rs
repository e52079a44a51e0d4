//! `grasps` (perception input → ranked grasp frames in the base frame, or a re-view request)
//! and the cell and perception loading the other commands share.

use super::{emit, CliError, Outcome};
use crate::cell::{Cell, CellError};
use crate::ik::{solve_ik, IkSettings, Workspace};
use crate::perception::{
    estimate_grasps, Capture, Decision, DepthImage, GraspCandidate, PerceptionInput, PinholeCamera,
};
use crate::spatial::{quat_to_xyzw, Pose};
use clap::Args;
use nalgebra::Vector3;
use serde_json::{json, Value};
use std::path::Path;

#[derive(Debug, Args)]
pub struct GraspsArgs {
    /// A cell config file or a built-in cell name.
    #[arg(long, default_value = crate::cell::DEFAULT_CELL)]
    pub cell: String,
    /// The perception input (JSON); a relative depth path is relative to this file.
    #[arg(long)]
    pub perception: String,
}

pub(super) fn pose_json(p: &Pose) -> Value {
    let t = p.translation.vector;
    json!({"position": [t.x, t.y, t.z], "quaternion_xyzw": quat_to_xyzw(&p.rotation)})
}

fn v3(v: &Vector3<f64>) -> Value {
    json!([v.x, v.y, v.z])
}

/// The cell, or every problem parsing and building it found (key path first).
pub(super) fn load_cell_problems(arg: &str) -> Result<Cell, Vec<String>> {
    Cell::resolve(arg).map_err(|e| match e {
        CellError::Config(p) => p.problems,
        CellError::Build { problems, .. } => problems,
        other => vec![other.to_string()],
    })
}

pub(super) fn load_cell(arg: &str) -> Result<Cell, CliError> {
    Cell::resolve(arg).map_err(|e| match e {
        CellError::Config(p) => CliError::BadInput(p.to_string()),
        other => CliError::BadInput(other.to_string()),
    })
}

pub(super) fn candidate_json(c: &GraspCandidate) -> Value {
    json!({
        "object_id": c.object_id,
        "class": c.class,
        "score": c.score,
        "estimator": c.estimator,
        "method": c.method,
        "grasp": c.grasp_name,
        "base_T_grasp": pose_json(&c.base_T_grasp),
        "approach_point": v3(&c.approach_point),
        "visible_keypoints": c.visible_keypoints,
        "used_keypoints": c.used_keypoints,
        "outlier_keypoints": c.outlier_keypoints,
        "fit_residual_m": c.fit_residual_m,
        "distance_to_camera_m": c.distance_to_camera_m,
        "approach_tilt_rad": c.approach_tilt,
        "free_rotation_axis": c.free_axis_base.as_ref().map(v3),
        "cam_T_grasp": pose_json(&c.cam_T_grasp),
        "base_T_object": pose_json(&c.base_T_object),
    })
}

/// The perception file, checked against the cell's object model, and its depth image.
pub(super) fn load_perception(
    cell: &Cell,
    file: &str,
) -> Result<(PerceptionInput, Option<(DepthImage, PinholeCamera)>), CliError> {
    let path = Path::new(file);
    let bad = |e: crate::perception::PerceptionError| CliError::BadInput(format!("{file}: {e}"));
    let input = PerceptionInput::from_file(path).map_err(bad)?;
    let problems = input.problems(cell.config.object.keypoints.len());
    if !problems.is_empty() {
        return Err(bad(crate::perception::PerceptionError::Input { problems }));
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let depth = input.load_depth(dir).map_err(bad)?;
    Ok((input, depth))
}

pub fn grasps(a: &GraspsArgs) -> Result<Outcome, CliError> {
    let cell = load_cell(&a.cell)?;
    let (input, depth) = load_perception(&cell, &a.perception)?;
    let bad = |e: crate::perception::PerceptionError| {
        CliError::BadInput(format!("{}: {e}", a.perception))
    };
    let cap = Capture::new(
        &input,
        Some(&cell.robot),
        depth.as_ref().map(|(i, c)| (i, *c)),
    )
    .map_err(bad)?;
    let report = estimate_grasps(&cell.perception, &cap).map_err(bad)?;

    let review = match &report.review {
        None => Value::Null,
        Some(r) => {
            let first = r
                .first_view()
                .ok_or_else(|| CliError::Output("a re-view request without a view".into()))?;
            let mut v = json!({
                "object_id": r.object_id,
                "reason": r.reason,
                "attempt": r.attempt,
                "max_attempts": r.max_attempts,
                "centre_base": v3(&r.centre_base),
                "radius": r.radius,
                "angular_step": cell.perception.review.angular_step,
                "angle": first.angle,
                "base_T_cam": pose_json(&first.base_T_cam),
                "depth": first.depth,
                "other_views": r.views[1..].iter().map(|w| json!({
                    "angle": w.angle, "base_T_cam": pose_json(&w.base_T_cam), "depth": w.depth,
                })).collect::<Vec<_>>(),
                "rejected_views": r.rejected_views.iter().map(|w| json!({
                    "angle": w.angle, "base_T_cam": pose_json(&w.base_T_cam),
                    "reason": w.reason, "message": w.reason.to_string(),
                })).collect::<Vec<_>>(),
            });
            if let Some(f) = &first.base_T_flange {
                let base_T_tcp = f * cell.robot.flange_T_tcp();
                v["base_T_flange"] = pose_json(f);
                v["base_T_tcp"] = pose_json(&base_T_tcp);
                // Seed the IK at the capture configuration when known.
                let seed = input
                    .q
                    .clone()
                    .unwrap_or_else(|| cell.view_configurations[0].clone());
                let mut ws = Workspace::new(&cell.robot);
                let ik = solve_ik(
                    &cell.robot,
                    &mut ws,
                    &base_T_tcp,
                    &seed,
                    &IkSettings::default(),
                )?;
                v["ik"] = json!({"reachable": ik.success(), "q": ik.q});
                if !ik.success() {
                    eprintln!("warning: the re-view pose is not reachable within the joint limits");
                }
            }
            v
        }
    };
    let mut warnings = report.warnings.clone();
    if input.camera != cell.config.camera.camera {
        warnings.push(format!(
            "the input's camera {:?} differs from the cell's {:?}; the input's is used",
            input.camera, cell.config.camera.camera
        ));
    }
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    emit(&json!({
        "cell": cell.config.name,
        "decision": report.decision,
        "base_T_cam": pose_json(&report.base_T_cam),
        "candidates": report.candidates.iter().map(candidate_json).collect::<Vec<_>>(),
        "rejected": report.rejected,
        "review": review,
        "warnings": warnings,
    }))?;
    Ok(match report.decision {
        Decision::Grasp | Decision::Review => Outcome::Ok,
        Decision::NothingToGrasp => {
            eprintln!("grasps: every object was rejected");
            Outcome::Failed
        }
    })
}
