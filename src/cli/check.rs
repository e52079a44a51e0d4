//! `pickcell check CONFIG`: validates a cell config, builds everything `plan` and `sim` build
//! from it (the robot model and its limits, the view poses by IK, the motion settings, the
//! collision scene, the simulated world, arm and tool), and prints a summary.
//!
//! Exit 0 when `plan` and `sim` would both run and the cell's own checks pass (the bin in view,
//! the bin's corners reachable), 1 when they would run but a check fails (the summary says
//! which), 2 when either would refuse the cell: then every problem found is listed at once,
//! each starting with its key path.

use super::perception::{load_cell_problems, pose_json};
use super::{emit, CliError, Outcome};
use crate::cell::{
    collision_scene, plan_settings, Cell, CellConfig, Gripper, RobotSpec, ViewPoseSpec,
};
use crate::ik::{solve_ik, IkSettings, Workspace};
use crate::model::ShapeGeometry;
use crate::perception::{CameraMount, Symmetry};
use crate::sim::{
    arm_for_cell, check_episode_settings, object_spec, tool_spec, world_for_cell, ArmSettings,
    EpisodeSettings, ObjectPhysics, WorldSettings,
};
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

fn v3(v: &Vector3<f64>) -> Value {
    json!([v.x, v.y, v.z])
}

/// Prints the problems and fails with exit 2.
fn refuse(config: &str, problems: Vec<String>) -> Result<Outcome, CliError> {
    emit(&json!({"config": config, "valid": false, "problems": problems}))?;
    for p in &problems {
        eprintln!("problem: {p}");
    }
    Err(CliError::BadInput(format!(
        "{config}: {} problem(s); plan and sim would refuse this cell",
        problems.len()
    )))
}

pub fn check(a: &CheckArgs) -> Result<Outcome, CliError> {
    // Parse problems first (all of them), then what building the cell finds, then what plan
    // and sim would refuse.
    let path = Path::new(&a.config);
    if path.is_file() {
        if let Err(p) = CellConfig::load(path) {
            return refuse(&a.config, p.problems);
        }
    }
    let cell = match load_cell_problems(&a.config) {
        Ok(c) => c,
        Err(problems) => return refuse(&a.config, problems),
    };
    let mut problems = plan_problems(&cell);
    problems.extend(sim_problems(&cell));
    if !problems.is_empty() {
        return refuse(&a.config, problems);
    }
    let mut warnings: Vec<String> = cell.robot.warnings.clone();
    let mut failed = false;
    let views = views_json(&cell, &mut warnings, &mut failed);
    let reach = reach_json(&cell, &mut warnings, &mut failed)?;
    emit(&summary_json(a, &cell, views, reach, &warnings))?;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    Ok(if failed { Outcome::Failed } else { Outcome::Ok })
}

/// The key path of the robot in the config.
fn robot_key(cell: &Cell) -> &'static str {
    match cell.config.robot {
        RobotSpec::Builtin { .. } => "robot.builtin",
        RobotSpec::Urdf { .. } => "robot.urdf",
    }
}

/// What the robot model lacks for plan and sim, one problem per joint or link: tracking
/// checks every sample against velocity and acceleration limits, the collision checks and the
/// simulated arm need primitive link geometry, and the simulated arm's motors need efforts.
fn robot_problems(cell: &Cell) -> Vec<String> {
    let key = robot_key(cell);
    let m = &cell.robot;
    let mut p = Vec::new();
    for (name, l) in m.joint_names.iter().zip(&m.limits) {
        if l.velocity.is_none() {
            p.push(format!(
                "{key}: joint '{name}' has no velocity limit (0 or missing in the URDF); plan checks every sample against it"
            ));
        }
        if l.acceleration.is_none() {
            p.push(format!(
                "{key}: joint '{name}' has no acceleration limit; plan checks every sample against it (URDF cannot hold one: give robot.joint_limits.{name}.acceleration)"
            ));
        }
        if l.effort.is_none() {
            p.push(format!(
                "{key}: joint '{name}' has no effort limit (0 or missing in the URDF); the motors of sim's arm need it"
            ));
        }
    }
    for link in &m.links {
        for s in &link.shapes {
            if let ShapeGeometry::Mesh { filename } = &s.geometry {
                p.push(format!(
                    "{key}: link '{}' has mesh collision geometry ('{filename}'); plan's collision checks and sim's arm need primitives (box, cylinder, capsule, sphere)",
                    link.name
                ));
            }
        }
    }
    p
}

/// What `plan` builds besides the perception input: the robot's limits, the motion settings
/// and the collision scene.
fn plan_problems(cell: &Cell) -> Vec<String> {
    let mut p = robot_problems(cell);
    match plan_settings(cell) {
        Ok(s) => {
            if let Err(e) = s.validate() {
                p.push(format!("motion: {e}"));
            }
        }
        Err(crate::cell::CellError::Build { problems, .. }) => p.extend(problems),
        Err(e) => p.push(format!("motion: {e}")),
    }
    // The robot's own problems already say why the scene cannot be built.
    if p.is_empty() {
        match collision_scene(cell) {
            Ok(_) => {}
            Err(crate::cell::CellError::Build { problems, .. }) => p.extend(problems),
            Err(e) => p.push(format!("collision: {e}")),
        }
    }
    p
}

/// What `sim` builds before its first step: the episode settings (camera), the world with the
/// bin and table, the object, the arm at the first view pose and its tool.
fn sim_problems(cell: &Cell) -> Vec<String> {
    let mut p = Vec::new();
    if let Err(e) = check_episode_settings(cell, &EpisodeSettings::new(0, 1)) {
        p.push(format!("camera (sim): {e}"));
    }
    if let Err(e) = object_spec(cell, &ObjectPhysics::for_model(&cell.config.object)) {
        p.push(format!("object.shape (sim): {e}"));
    }
    let mut world = match world_for_cell(cell, WorldSettings::default()) {
        Ok(w) => w,
        Err(e) => {
            p.push(format!("bin (sim): {e}"));
            return p;
        }
    };
    let Some(q0) = cell.view_configurations.first() else {
        return p;
    };
    if !robot_problems(cell).is_empty() {
        return p;
    }
    match arm_for_cell(&mut world, cell, q0, &ArmSettings::default()) {
        Ok(mut arm) => {
            if let Err(e) = arm.attach_tool(&mut world, &tool_spec(cell)) {
                p.push(format!("tool.gripper (sim): {e}"));
            }
        }
        Err(e) => p.push(format!("{} (sim): {e}", robot_key(cell))),
    }
    p
}

/// Each view pose: where the TCP and camera are and whether the bin is in view.
fn views_json(cell: &Cell, warnings: &mut Vec<String>, failed: &mut bool) -> Vec<Value> {
    let c = &cell.config;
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
                    *failed = true;
                    warnings.push(format!(
                        "view '{}': the bin centre is not in the image",
                        v.name
                    ));
                } else if p.z < c.camera.min_depth || p.z > c.camera.max_depth {
                    *failed = true;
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
    views
}

/// Straight-down grasps at the bin centre and near its inner corners, by IK.
fn reach_json(
    cell: &Cell,
    warnings: &mut Vec<String>,
    failed: &mut bool,
) -> Result<Vec<Value>, CliError> {
    let c = &cell.config;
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
                *failed = true;
                warnings.push(format!(
                    "reach: the straight-down {what} pose at the bin {name} is not reachable"
                ));
            }
            reach.push(json!({"point": name, "pose": what, "base_T_tcp": pose_json(&target), "reachable": r.success()}));
        }
    }
    Ok(reach)
}

fn summary_json(
    a: &CheckArgs,
    cell: &Cell,
    views: Vec<Value>,
    reach: Vec<Value>,
    warnings: &[String],
) -> Value {
    let c = &cell.config;
    let base_T_bin = cell.base_T_bin();
    let b = &c.bin;
    let o = &c.object;
    let robot = match &c.robot {
        RobotSpec::Builtin { name } => json!({"builtin": name}),
        RobotSpec::Urdf {
            path,
            base,
            tip,
            joint_limits,
        } => {
            let limits: serde_json::Map<String, Value> = joint_limits
                .iter()
                .map(|(n, l)| {
                    (
                        n.clone(),
                        json!({"acceleration": l.acceleration, "jerk": l.jerk}),
                    )
                })
                .collect();
            json!({"urdf": path.display().to_string(), "base": base, "tip": tip,
                   "joint_limits": limits})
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
    json!({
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
    })
}
