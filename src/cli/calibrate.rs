//! `calibrate solve`: hand-eye calibration from a JSON data file. `calibrate plan`: flange poses
//! to record the samples at. `calibrate run --sim`: plan, observe in the simulator, solve and
//! compare with the truth.

use super::args::parse_floats;
use super::perception::load_cell;
use super::{emit, CliError, Outcome};
use crate::calibration::{
    calibrate, parse_dataset, CalibrationSettings, Mode, Sample, UncertaintyMethod,
};
use crate::cell::calibration_plan::{
    plan_calibration_poses, CalibrationPlan, CalibrationPlanError, CalibrationPlanSettings,
    TargetBoard, TargetMount,
};
use crate::cell::Cell;
use crate::sim::calibration_target::{observe_target, ObservationSettings, TargetRig};
use crate::sim::{ArmSettings, CameraView, SimArm, WorldSettings};
use crate::spatial::{pose_from_xyz_xyzw, pose_to_rows, Pose};
use clap::{Args, Subcommand, ValueEnum};
use nalgebra::{Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Solve flange_T_cam (eye_in_hand) or base_T_cam (eye_to_hand) from recorded samples.
    Solve(SolveArgs),
    /// Propose N flange poses around a calibration target: reachable, collision-free, target
    /// in view, well spread in rotation axis.
    Plan(PlanArgs),
    /// Close the loop in simulation (--sim): plan, observe the target with pixel noise, planar
    /// PnP, solve, and compare with a perturbed true hand-eye transform. Exit 1 above the
    /// error thresholds.
    Run(RunArgs),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    #[value(name = "eye_in_hand", alias = "eye-in-hand")]
    EyeInHand,
    #[value(name = "eye_to_hand", alias = "eye-to-hand")]
    EyeToHand,
}

impl From<ModeArg> for Mode {
    fn from(m: ModeArg) -> Mode {
        match m {
            ModeArg::EyeInHand => Mode::EyeInHand,
            ModeArg::EyeToHand => Mode::EyeToHand,
        }
    }
}

#[derive(Debug, Args)]
pub struct SolveArgs {
    /// JSON file: {"mode": ..., "samples": [{"base_T_flange": 4x4, "cam_T_target": 4x4}, ...]}.
    #[arg(long)]
    pub data: String,
    /// Mode, when the file does not give one; if both give it they must agree.
    #[arg(long, value_enum)]
    pub mode: Option<ModeArg>,
    /// Seed of the outlier search's random minimal sets (and of the bootstrap).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Estimate the uncertainty of X from this many bootstrap refits instead of the
    /// covariance of the final normal equations.
    #[arg(long)]
    pub bootstrap: Option<usize>,
}

pub fn run(command: &CalibrateCommand) -> Result<Outcome, CliError> {
    match command {
        CalibrateCommand::Solve(a) => solve(a),
        CalibrateCommand::Plan(a) => plan(a),
        CalibrateCommand::Run(a) => run_sim(a),
    }
}

fn solve(a: &SolveArgs) -> Result<Outcome, CliError> {
    let text = std::fs::read_to_string(&a.data).map_err(|source| CliError::Io {
        path: a.data.clone(),
        source,
    })?;
    let data = parse_dataset(&text).map_err(|e| CliError::BadInput(format!("{}: {e}", a.data)))?;
    let mode = match (data.mode, a.mode.map(Mode::from)) {
        (Some(f), Some(c)) if f != c => {
            return Err(CliError::BadInput(format!(
                "{}: the file says mode \"{}\" but --mode is {}; remove one or make them agree",
                a.data,
                f.name(),
                c.name()
            )))
        }
        (Some(m), _) | (None, Some(m)) => m,
        (None, None) => {
            return Err(CliError::BadInput(format!(
                "{}: no \"mode\" in the file; give --mode eye_in_hand or --mode eye_to_hand",
                a.data
            )))
        }
    };
    let mut settings = CalibrationSettings::default();
    settings.outliers.seed = a.seed;
    if let Some(resamples) = a.bootstrap {
        settings.uncertainty = UncertaintyMethod::Bootstrap {
            resamples,
            seed: a.seed,
        };
    }
    settings
        .validate()
        .map_err(|e| CliError::BadInput(format!("--bootstrap: {e}")))?;
    let report = calibrate(&data.samples, mode, &settings)
        .map_err(|e| CliError::BadInput(format!("{}: {e}", a.data)))?;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    emit(&report.to_json())?;
    if report.status.success() {
        Ok(Outcome::Ok)
    } else {
        eprintln!(
            "calibrate: the solve ran but did not succeed ({})",
            report.status.name()
        );
        Ok(Outcome::Failed)
    }
}

#[derive(Debug, Args)]
pub struct PlanArgs {
    /// A cell config file or a built-in cell name.
    #[arg(long)]
    pub cell: String,
    /// Number of poses (at least 3: two independent motions).
    #[arg(long, default_value_t = 15)]
    pub n: usize,
    /// Seed of the candidate views.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Eye-in-hand cells: the target's pose in the world, "x,y,z,qx,qy,qz,qw" (centre of the
    /// corner grid, z out of the printed face). Default: flat on the bin's inner floor, centred.
    #[arg(long)]
    pub target_pose: Option<String>,
    /// Eye-to-hand cells: the target's pose on the flange, "x,y,z,qx,qy,qz,qw". Default: beside
    /// the tool on an L-bracket, printed face in the TCP's xy plane facing back (−z), its edge
    /// 4 cm from the TCP axis along +x.
    #[arg(long = "flange-T-target", value_name = "POSE")]
    pub flange_T_target: Option<String>,
    /// Extent of the corner grid, "W,H" (m), first to last corner.
    #[arg(long, default_value = "0.2,0.125")]
    pub target_size: String,
    /// Corners along W and along H, "C,R".
    #[arg(long, default_value = "9,6")]
    pub target_corners: String,
    /// Largest angle between the target normal and the direction to the camera (deg).
    #[arg(long, default_value_t = 45.0)]
    pub max_tilt_deg: f64,
    /// The target's outer corners stay this far inside the image (px).
    #[arg(long, default_value_t = 20.0)]
    pub margin_px: f64,
    /// Clearance of the arm, tool and camera from the bin, obstacles and board (m); default:
    /// the cell's [collision] margin.
    #[arg(long)]
    pub clearance: Option<f64>,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub plan: PlanArgs,
    /// Simulate the camera and the target (the only kind of run there is: with a real camera,
    /// record the samples at the planned poses and use `calibrate solve`).
    #[arg(long)]
    pub sim: bool,
    /// Corner detection noise, σ per image axis (px).
    #[arg(long, default_value_t = 0.5)]
    pub noise_px: f64,
    /// The true hand-eye transform differs from the config's by this rotation (deg) about a
    /// seeded random axis...
    #[arg(long, default_value_t = 1.0)]
    pub offset_deg: f64,
    /// ...and this translation (mm) in a seeded random direction; the true target pose differs
    /// from the nominal one by the same amounts (in its plane when it lies in the cell).
    #[arg(long, default_value_t = 3.0)]
    pub offset_mm: f64,
    /// Exit 1 when the rotation error of X exceeds this (deg).
    #[arg(long, default_value_t = 1.0)]
    pub max_rotation_error_deg: f64,
    /// Exit 1 when the translation error of X exceeds this (mm).
    #[arg(long, default_value_t = 5.0)]
    pub max_translation_error_mm: f64,
}

fn pair<T: std::str::FromStr>(
    what: &str,
    text: &str,
    problems: &mut Vec<String>,
) -> Option<[T; 2]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 2 {
        problems.push(format!(
            "{what}: expected two comma-separated values, got '{text}'"
        ));
        return None;
    }
    match (parts[0].parse::<T>(), parts[1].parse::<T>()) {
        (Ok(a), Ok(b)) => Some([a, b]),
        _ => {
            problems.push(format!(
                "{what}: '{text}' is not two numbers of the right kind"
            ));
            None
        }
    }
}

fn pose_arg(what: &str, text: &Option<String>, problems: &mut Vec<String>) -> Option<Pose> {
    let text = text.as_ref()?;
    match parse_floats(what, text).and_then(|v| Ok(pose_from_xyz_xyzw(what, &v)?)) {
        Ok(p) => Some(p),
        Err(e) => {
            problems.push(e.to_string());
            None
        }
    }
}

/// The cell, board, target mount and settings of the plan arguments; every problem at once.
fn plan_inputs(
    a: &PlanArgs,
    extra: Vec<String>,
) -> Result<
    (
        Cell,
        TargetBoard,
        Option<TargetMount>,
        CalibrationPlanSettings,
    ),
    CliError,
> {
    let mut p = extra;
    if a.n < 3 {
        p.push(format!(
            "--n: need at least 3 poses (two independent motions), got {}",
            a.n
        ));
    }
    let mut board = TargetBoard::default();
    if let Some(size) = pair::<f64>("--target-size", &a.target_size, &mut p) {
        board.size = size;
    }
    if let Some(c) = pair::<usize>("--target-corners", &a.target_corners, &mut p) {
        board.corners = c;
    }
    // The outer squares and a rim: 1.4 corner spacings beyond the outer corners.
    let [sx, sy] = board.spacing();
    if sx.is_finite() && sy.is_finite() && sx > 0.0 && sy > 0.0 {
        board.border = 1.4 * sx.max(sy);
    }
    p.extend(board.problems().into_iter().map(|e| format!("target {e}")));
    if !(a.max_tilt_deg.is_finite() && a.max_tilt_deg > 0.0 && a.max_tilt_deg < 90.0) {
        p.push(format!(
            "--max-tilt-deg: must be in (0, 90), got {}",
            a.max_tilt_deg
        ));
    }
    if !(a.margin_px.is_finite() && a.margin_px >= 0.0) {
        p.push(format!("--margin-px: must be >= 0, got {}", a.margin_px));
    }
    if let Some(c) = a.clearance {
        if !(c.is_finite() && c > 0.0) {
            p.push(format!("--clearance: must be positive (m), got {c}"));
        }
    }
    let world_pose = pose_arg("--target-pose", &a.target_pose, &mut p);
    let flange_pose = pose_arg("--flange-T-target", &a.flange_T_target, &mut p);
    let cell = match load_cell(&a.cell) {
        Ok(c) => Some(c),
        Err(e) => {
            p.push(format!("--cell: {e}"));
            None
        }
    };
    let mut mount = None;
    if let Some(cell) = &cell {
        let eye_in_hand = cell.config.camera.mount.is_eye_in_hand();
        if eye_in_hand && a.flange_T_target.is_some() {
            p.push(format!(
                "--flange-T-target: the camera of '{}' is on the flange (eye in hand), so the \
                 target stands still; give --target-pose (world) instead",
                cell.config.name
            ));
        }
        if !eye_in_hand && a.target_pose.is_some() {
            p.push(format!(
                "--target-pose: the camera of '{}' is fixed (eye to hand), so the target rides \
                 on the flange; give --flange-T-target instead",
                cell.config.name
            ));
        }
        mount = match (world_pose, flange_pose) {
            (Some(world_T_target), None) => Some(TargetMount::World { world_T_target }),
            (None, Some(flange_T_target)) => Some(TargetMount::Flange { flange_T_target }),
            _ => None,
        };
    }
    let settings = CalibrationPlanSettings {
        n_poses: a.n,
        seed: a.seed,
        max_tilt: a.max_tilt_deg.to_radians(),
        image_margin_px: a.margin_px,
        clearance: a.clearance,
        ..CalibrationPlanSettings::default()
    };
    match cell {
        Some(cell) if p.is_empty() => Ok((cell, board, mount, settings)),
        _ => Err(CliError::BadInput(p.join("\n"))),
    }
}

fn plan_error(e: CalibrationPlanError) -> CliError {
    CliError::BadInput(e.to_string())
}

fn report_plan(plan: &CalibrationPlan) {
    let s = &plan.spread;
    eprintln!(
        "calibrate plan: {} of {} poses from {} feasible of {} candidate views; motion axes at \
         least {:.1}° apart (first {} feasible: {:.1}°), tilt {:.1}°–{:.1}°",
        plan.poses.len(),
        plan.settings.n_poses,
        plan.feasible.len(),
        plan.attempts,
        s.min_axis_angle.to_degrees(),
        plan.settings.n_poses,
        plan.baseline.min_axis_angle.to_degrees(),
        s.min_tilt.to_degrees(),
        s.max_tilt.to_degrees()
    );
}

fn plan(a: &PlanArgs) -> Result<Outcome, CliError> {
    let (cell, board, mount, settings) = plan_inputs(a, Vec::new())?;
    let plan = plan_calibration_poses(&cell, &board, mount, &settings).map_err(plan_error)?;
    report_plan(&plan);
    emit(&plan.to_json(&cell))?;
    if plan.poses.len() < settings.n_poses {
        eprintln!(
            "calibrate plan: only {} of the {} poses asked for are feasible (rejected: {} \
             unreachable, {} colliding, {} out of view, {} occluded); try a smaller --n, a larger \
             --max-tilt-deg or another target pose",
            plan.poses.len(),
            settings.n_poses,
            plan.rejected.unreachable,
            plan.rejected.collision,
            plan.rejected.out_of_view,
            plan.rejected.occluded
        );
        return Ok(Outcome::Failed);
    }
    Ok(Outcome::Ok)
}

/// A unit vector in a seeded random direction (uniform on the sphere).
fn random_direction(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let z: f64 = rng.random_range(-1.0..=1.0);
    let phi: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vector3::new(r * phi.cos(), r * phi.sin(), z)
}

/// `nominal * offset`: a turn of `angle` about a random axis and a shift of `distance` in a
/// random direction (both in the nominal's child frame).
fn perturbed(nominal: &Pose, angle: f64, distance: f64, rng: &mut ChaCha8Rng) -> Pose {
    let axis = Unit::new_normalize(random_direction(rng));
    let shift = random_direction(rng) * distance;
    nominal
        * Pose::from_parts(
            Translation3::from(shift),
            UnitQuaternion::from_axis_angle(&axis, angle),
        )
}

/// `nominal * offset` within the target plane: a turn about its normal and an in-plane shift, so
/// that a target lying on a surface stays on it.
fn perturbed_in_plane(nominal: &Pose, angle: f64, distance: f64, rng: &mut ChaCha8Rng) -> Pose {
    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let phi: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    nominal
        * Pose::from_parts(
            Translation3::new(distance * phi.cos(), distance * phi.sin(), 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), sign * angle),
        )
}

fn angle_deg(a: &Pose, b: &Pose) -> f64 {
    a.rotation.angle_to(&b.rotation).to_degrees()
}

fn distance_mm(a: &Pose, b: &Pose) -> f64 {
    (a.translation.vector - b.translation.vector).norm() * 1e3
}

fn run_sim(a: &RunArgs) -> Result<Outcome, CliError> {
    let mut extra = Vec::new();
    if !a.sim {
        extra.push(
            "calibrate run: only the simulated loop exists; pass --sim (with a real camera, \
             record samples at the poses of `calibrate plan` and use `calibrate solve`)"
                .to_string(),
        );
    }
    for (what, v) in [
        ("--noise-px", a.noise_px),
        ("--offset-deg", a.offset_deg),
        ("--offset-mm", a.offset_mm),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            extra.push(format!("{what}: must be >= 0, got {v}"));
        }
    }
    for (what, v) in [
        ("--max-rotation-error-deg", a.max_rotation_error_deg),
        ("--max-translation-error-mm", a.max_translation_error_mm),
    ] {
        if !(v.is_finite() && v > 0.0) {
            extra.push(format!("{what}: must be positive, got {v}"));
        }
    }
    let (cell, board, mount, settings) = plan_inputs(&a.plan, extra)?;
    let plan = plan_calibration_poses(&cell, &board, mount, &settings).map_err(plan_error)?;
    report_plan(&plan);
    let seed = a.plan.seed;
    let mode = plan.mode;
    let plan_summary = json!({
        "n_requested": settings.n_poses,
        "n_planned": plan.poses.len(),
        "status": plan.status.name(),
        "spread": plan.spread.to_json(),
        "poses": plan.poses.iter().map(|p| json!({"q": p.q, "base_T_flange": pose_to_rows(&p.base_T_flange)})).collect::<Vec<_>>(),
    });
    if plan.poses.len() < 3 {
        emit(
            &json!({"cell": cell.config.name, "mode": mode.name(), "success": false,
                     "error": "fewer than 3 feasible poses: nothing to calibrate",
                     "plan": plan_summary}),
        )?;
        eprintln!("calibrate run: fewer than 3 feasible poses were planned");
        return Ok(Outcome::Failed);
    }

    // The truth: the config's camera mount and the nominal target, each off by the offsets.
    let mut truth_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7472_7574_6800);
    let (angle, shift) = (a.offset_deg.to_radians(), a.offset_mm * 1e-3);
    let X_true = perturbed(&plan.X_nominal, angle, shift, &mut truth_rng);
    let (rig, target_true, target_nominal) = match plan.mount {
        TargetMount::World { world_T_target } => {
            let world_T_target_true =
                perturbed_in_plane(&world_T_target, angle, shift, &mut truth_rng);
            (
                TargetRig::EyeInHand {
                    flange_T_cam: X_true,
                    world_T_target: world_T_target_true,
                },
                cell.base_T_world() * world_T_target_true,
                cell.base_T_world() * world_T_target,
            )
        }
        TargetMount::Flange { flange_T_target } => {
            let flange_T_target_true = perturbed(&flange_T_target, angle, shift, &mut truth_rng);
            (
                TargetRig::EyeToHand {
                    world_T_cam: cell.world_T_base * X_true,
                    flange_T_target: flange_T_target_true,
                },
                flange_T_target_true,
                flange_T_target,
            )
        }
    };

    let mut world = crate::sim::perceive::world_for_cell(&cell, WorldSettings::default())
        .map_err(|e| CliError::BadInput(format!("simulated cell: {e}")))?;
    let sim_err = |e: crate::sim::SimError| CliError::BadInput(format!("simulated cell: {e}"));
    let mut arm = SimArm::new(
        &mut world,
        &cell.robot,
        &cell.world_T_base,
        &plan.poses[0].q,
        &ArmSettings::kinematic(),
    )
    .map_err(sim_err)?;
    arm.attach_tool(&mut world, &crate::sim::perceive::tool_spec(&cell))
        .map_err(sim_err)?;
    let k = cell.config.camera.camera;
    let view = CameraView {
        width: k.width,
        height: k.height,
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
    };
    let obs_settings = ObservationSettings {
        noise_px: a.noise_px,
        min_depth: cell.config.camera.min_depth,
        max_depth: cell.config.camera.max_depth,
        ..ObservationSettings::default()
    };
    let corners = board.corner_points();
    let mut obs_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6f62_7365_7276);
    let mut samples = Vec::new();
    let mut sample_pose = Vec::new();
    let mut observations = Vec::new();
    for (i, p) in plan.poses.iter().enumerate() {
        let o = observe_target(
            &mut world,
            &mut arm,
            &view,
            &rig,
            &corners,
            &p.q,
            &obs_settings,
            &mut obs_rng,
        )
        .map_err(sim_err)?;
        let mut entry = json!({"pose": i, "detected": o.unseen.is_none()});
        if let Some(u) = &o.unseen {
            entry["unseen"] =
                serde_json::to_value(u).map_err(|e| CliError::Output(e.to_string()))?;
        }
        if let Some(est) = &o.estimate {
            entry["pnp"] = json!({
                "status": est.status,
                "rms_px": est.rms_px,
                "initial_rms_px": est.initial_rms_px,
                "iterations": est.iterations,
                "rotation_error_deg": angle_deg(&est.cam_T_target, &o.cam_T_target_true),
                "translation_error_mm": distance_mm(&est.cam_T_target, &o.cam_T_target_true),
            });
            if est.status != crate::sim::calibration_target::PnpStatus::Degenerate {
                entry["sample"] = json!(samples.len());
                samples.push(Sample {
                    base_T_flange: o.base_T_flange,
                    cam_T_target: est.cam_T_target,
                });
                sample_pose.push(i);
            }
        }
        observations.push(entry);
    }
    let simulation = json!({
        "noise_px": a.noise_px,
        "offset_deg": a.offset_deg,
        "offset_mm": a.offset_mm,
        "seed": seed,
        "observations": observations,
        "sample_pose": sample_pose,
    });
    let threshold = json!({"rotation_deg": a.max_rotation_error_deg,
                           "translation_mm": a.max_translation_error_mm});
    if samples.len() < 3 {
        emit(
            &json!({"cell": cell.config.name, "mode": mode.name(), "success": false,
                     "error": format!("the target was detected in {} of {} poses; need 3", samples.len(), plan.poses.len()),
                     "plan": plan_summary, "simulation": simulation}),
        )?;
        eprintln!("calibrate run: the target was detected in fewer than 3 poses");
        return Ok(Outcome::Failed);
    }
    let mut cs = CalibrationSettings::default();
    cs.outliers.seed = seed;
    let report = calibrate(&samples, mode, &cs)
        .map_err(|e| CliError::BadInput(format!("simulated samples: {e}")))?;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    let rot_err = angle_deg(&report.X, &X_true);
    let tra_err = distance_mm(&report.X, &X_true);
    let within = rot_err <= a.max_rotation_error_deg && tra_err <= a.max_translation_error_mm;
    let mut out = report.to_json();
    let x_name = mode.x_name();
    let target_name = mode.target_name();
    out["cell"] = json!(cell.config.name);
    out["truth"] = json!({
        x_name: pose_to_rows(&X_true),
        target_name: pose_to_rows(&target_true),
        "nominal": {x_name: pose_to_rows(&plan.X_nominal), target_name: pose_to_rows(&target_nominal)},
    });
    out["error"] = json!({
        "rotation_deg": rot_err,
        "translation_mm": tra_err,
        "target_rotation_deg": angle_deg(&report.target, &target_true),
        "target_translation_mm": distance_mm(&report.target, &target_true),
        "nominal_rotation_deg": angle_deg(&plan.X_nominal, &X_true),
        "nominal_translation_mm": distance_mm(&plan.X_nominal, &X_true),
        "threshold": threshold,
        "within_threshold": within,
    });
    out["plan"] = plan_summary;
    out["simulation"] = simulation;
    let passed = within && report.status.success();
    out["passed"] = json!(passed);
    emit(&out)?;
    eprintln!(
        "calibrate run: {} error {:.3}° / {:.2} mm (thresholds {}° / {} mm; the config's value \
         was off by {:.3}° / {:.2} mm), solve {}",
        x_name,
        rot_err,
        tra_err,
        a.max_rotation_error_deg,
        a.max_translation_error_mm,
        angle_deg(&plan.X_nominal, &X_true),
        distance_mm(&plan.X_nominal, &X_true),
        report.status.name()
    );
    Ok(if passed { Outcome::Ok } else { Outcome::Failed })
}
