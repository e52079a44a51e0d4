//! `check` (validate a cell config and summarise it) and `grasps` (perception input → ranked
//! grasp frames in the base frame, or a re-view request).

use super::{emit, CliError, Outcome};
use crate::cell::{Cell, CellConfig, CellError, Gripper, RobotSpec, ViewPoseSpec};
use crate::ik::{solve_ik, IkSettings, Workspace};
use crate::perception::{
    estimate_grasps, CameraMount, Capture, Decision, DepthImage, GraspCandidate, PerceptionInput,
    PinholeCamera, Symmetry,
};
use crate::spatial::{quat_to_xyzw, Pose};
use clap::Args;
use nalgebra::{Point3, Vector3};
use serde_json::{json, Value};
use std::path::Path;

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// A cell config file, or a built-in cell (aubo_i3_bobbins, panda_auto_parts,
    /// denso_vs6556_usb_packs).
    pub config: String,
}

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

pub(super) fn load_cell(arg: &str) -> Result<Cell, CliError> {
    Cell::resolve(arg).map_err(|e| match e {
        CellError::Config(p) => CliError::BadInput(p.to_string()),
        other => CliError::BadInput(other.to_string()),
    })
}

pub fn check(a: &CheckArgs) -> Result<Outcome, CliError> {
    // Parse problems first (all of them), then what building the cell finds.
    let path = Path::new(&a.config);
    if path.is_file() {
        if let Err(p) = CellConfig::load(path) {
            emit(&json!({"config": a.config, "valid": false, "problems": p.problems}))?;
            return Err(CliError::BadInput(p.to_string()));
        }
    }
    let cell = match Cell::resolve(&a.config) {
        Ok(c) => c,
        Err(e) => {
            let problems = match &e {
                CellError::Config(p) => p.problems.clone(),
                CellError::Build { problems, .. } => problems.clone(),
                other => vec![other.to_string()],
            };
            emit(&json!({"config": a.config, "valid": false, "problems": problems}))?;
            return Err(CliError::BadInput(e.to_string()));
        }
    };
    let c = &cell.config;
    let mut warnings: Vec<String> = cell.robot.warnings.clone();
    let mut failed = false;
    let base_T_bin = cell.base_T_bin();
    let bin_centre = base_T_bin.translation.vector;
    let cam = c.camera.camera;

    let mut views = Vec::new();
    for (v, q) in c.view_poses.iter().zip(&cell.view_configurations) {
        let tcp = cell.base_T_tcp(q);
        let base_T_cam = cell.base_T_cam(q);
        let mut view = json!({
            "name": v.name,
            "given_as": match v.pose { ViewPoseSpec::Joints(_) => "q", ViewPoseSpec::Tcp(_) => "base_T_tcp" },
            "q": q,
        });
        if let Some(t) = &tcp {
            view["base_T_tcp"] = pose_json(t);
        }
        if let Some(bc) = &base_T_cam {
            view["base_T_cam"] = pose_json(bc);
            let cam_T_base = bc.inverse();
            let p = cam_T_base * Point3::from(bin_centre);
            let pix = cam.project(&p.coords);
            let in_view = pix.is_some_and(|[u, v]| cam.contains(u, v));
            let b = &c.bin;
            let corners_in_view = [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)]
                .iter()
                .filter(|(sx, sy)| {
                    let pc = cam_T_base
                        * base_T_bin
                        * Point3::new(sx * 0.5 * b.inner_size[0], sy * 0.5 * b.inner_size[1], 0.0);
                    cam.project(&pc.coords)
                        .is_some_and(|[u, v]| cam.contains(u, v))
                })
                .count();
            view["bin_centre_pixel"] = json!(pix);
            view["bin_centre_depth_m"] = json!(p.z);
            view["bin_floor_corners_in_view"] = json!(corners_in_view);
            if c.camera.mount.is_eye_in_hand() || v.name == c.view_poses[0].name {
                if !in_view {
                    failed = true;
                    warnings.push(format!(
                        "view '{}': the bin centre is not in the image",
                        v.name
                    ));
                } else if p.z < c.camera.min_depth || p.z > c.camera.max_depth {
                    failed = true;
                    warnings.push(format!(
                        "view '{}': the bin floor is {:.3} m away, outside the camera's depth range [{}, {}]",
                        v.name, p.z, c.camera.min_depth, c.camera.max_depth
                    ));
                }
                if corners_in_view < 4 {
                    warnings.push(format!(
                        "view '{}': {} of the 4 bin floor corners are in the image",
                        v.name, corners_in_view
                    ));
                }
            }
        }
        views.push(view);
    }

    // Reach: straight-down grasps at the bin centre and near its inner corners.
    let mut reach = Vec::new();
    let mut ws = Workspace::new(&cell.robot);
    let b = &c.bin;
    let margin = 0.02;
    for (name, sx, sy) in [
        ("centre", 0.0, 0.0),
        ("+x+y", 1.0, 1.0),
        ("+x-y", 1.0, -1.0),
        ("-x+y", -1.0, 1.0),
        ("-x-y", -1.0, -1.0),
    ] {
        let x = sx * (0.5 * b.inner_size[0] - margin);
        let y = sy * (0.5 * b.inner_size[1] - margin);
        for (what, z) in [
            ("grasp", 0.01),
            ("approach", 0.01 + c.motion.approach_distance),
        ] {
            let target = cell.top_down_pose_in_bin(x, y, z);
            let r = solve_ik(
                &cell.robot,
                &mut ws,
                &target,
                &cell.view_configurations[0],
                &IkSettings::default(),
            )?;
            if !r.success() {
                failed = true;
                warnings.push(format!(
                    "reach: the straight-down {what} pose at the bin {name} is not reachable"
                ));
            }
            reach.push(json!({"point": name, "pose": what, "base_T_tcp": pose_json(&target), "reachable": r.success()}));
        }
    }

    let o = &c.object;
    let robot = match &c.robot {
        RobotSpec::Builtin { name } => json!({"builtin": name}),
        RobotSpec::Urdf { path, base, tip } => {
            json!({"urdf": path.display().to_string(), "base": base, "tip": tip})
        }
    };
    let gripper = match &c.tool.gripper {
        Gripper::ParallelJaw {
            max_opening,
            finger_size,
            fingertip_z,
            force,
            open_width,
        } => {
            json!({"type": "parallel_jaw", "max_opening": max_opening,
                   "finger_size": finger_size, "fingertip_z": fingertip_z, "force": force,
                   "open_width": open_width})
        }
        Gripper::Suction { diameter } => json!({"type": "suction", "diameter": diameter}),
    };
    let mount = match c.camera.mount {
        CameraMount::EyeInHand { flange_T_cam } => {
            json!({"eye_in_hand": {"flange_T_cam": pose_json(&flange_T_cam)}})
        }
        CameraMount::EyeToHand { base_T_cam } => {
            json!({"eye_to_hand": {"base_T_cam": pose_json(&base_T_cam)}})
        }
    };
    let symmetry = match o.symmetry {
        Symmetry::None => json!({"kind": "none"}),
        Symmetry::Axisymmetric { axis } => json!({"kind": "axisymmetric", "axis": v3(&axis)}),
        Symmetry::PlanarTwoSided { thickness } => {
            json!({"kind": "planar_two_sided", "thickness": thickness})
        }
    };
    let seg = |s: &crate::cell::SegmentLimits| serde_json::to_value(s).unwrap_or(Value::Null);
    emit(&json!({
        "config": a.config,
        "valid": true,
        "name": c.name,
        "description": c.description,
        "robot": {"spec": robot, "name": cell.robot.name, "dof": cell.robot.dof(), "base": cell.robot.base,
                  "flange": cell.robot.tip, "world_T_base": pose_json(&cell.world_T_base)},
        "tool": {"flange_T_tcp": pose_json(&c.tool.flange_T_tcp), "gripper": gripper},
        "camera": {"width": c.camera.camera.width, "height": c.camera.camera.height,
                   "intrinsics": c.camera.camera.intrinsics(), "min_depth": c.camera.min_depth,
                   "max_depth": c.camera.max_depth, "mount": mount,
                   "depth_camera": c.camera.depth.as_ref().map(|d| d.camera)},
        "bin": {"base_T_bin": pose_json(&base_T_bin), "inner_size": b.inner_size,
                "wall_thickness": b.wall_thickness, "height": b.height},
        "object": {"name": o.name, "estimator": o.estimator, "symmetry": symmetry,
                   "keypoints": o.keypoints.iter().map(|k| k.name.clone()).collect::<Vec<_>>(),
                   "grasps": o.grasps.iter().map(|g| g.name.clone()).collect::<Vec<_>>(),
                   "keypoint_triples": cell.perception.triple_table().map(|t| t.entries.len()),
                   "shape_primitives": o.shape.len()},
        "perception": {"filters": c.perception.filters, "min_visible_keypoints": cell.perception.min_visible_keypoints()},
        "review": c.review,
        "motion": {"approach_distance": c.motion.approach_distance, "lift_distance": c.motion.lift_distance,
                   "controller_rate_hz": c.motion.controller_rate_hz, "far": seg(&c.motion.far), "near": seg(&c.motion.near)},
        "view_poses": views,
        "reach": reach,
        "warnings": warnings,
    }))?;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    Ok(if failed { Outcome::Failed } else { Outcome::Ok })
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
            let mut v = json!({
                "object_id": r.object_id,
                "reason": r.reason,
                "attempt": r.attempt,
                "max_attempts": r.max_attempts,
                "centre_base": v3(&r.centre_base),
                "radius": r.radius,
                "angular_step": cell.perception.review.angular_step,
                "angle": r.first_view().angle,
                "base_T_cam": pose_json(&r.first_view().base_T_cam),
                "depth": r.first_view().depth,
                "other_views": r.views[1..].iter().map(|w| json!({
                    "angle": w.angle, "base_T_cam": pose_json(&w.base_T_cam), "depth": w.depth,
                })).collect::<Vec<_>>(),
                "rejected_views": r.rejected_views.iter().map(|w| json!({
                    "angle": w.angle, "base_T_cam": pose_json(&w.base_T_cam),
                    "reason": w.reason, "message": w.reason.to_string(),
                })).collect::<Vec<_>>(),
            });
            if let Some(f) = &r.first_view().base_T_flange {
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
