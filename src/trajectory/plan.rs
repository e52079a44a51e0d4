//! Entry points: plan a grasp (Eq. 4 path tracked by CLIK) or a re-view circle from a joint
//! configuration, with one settings struct; the plan summary (for plan.json) and the
//! trajectory CSV.

use super::tracking::{not_tracked, TrackSummary};
use super::{
    track_with_time_scaling, AfterLift, CartesianLimits, CartesianPath, GraspPath, GraspPathSpec,
    Phase, ReviewArc, ReviewCirclePath, TrackResult, TrackSettings, TrackStatus, Trajectory,
    TrajectoryError,
};
use crate::ik::{solve_ik, ClikSettings, IkSettings, Workspace};
use crate::kinematics::{forward_kinematics, Data};
use crate::model::RobotModel;
use crate::spatial::{pose_to_xyz_xyzw, Pose};
use std::io::Write;

/// One problem with a setting, by key path.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SettingProblem {
    pub key: String,
    pub reason: String,
}

/// CLIK gains and damping of Eq. (5) as configured (maps onto [`ClikSettings`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClikGains {
    /// K for the position error (1/s).
    pub gain_position: f64,
    /// K for the quaternion orientation error (1/s).
    pub gain_orientation: f64,
    /// Damping at an exact singularity.
    pub damping_max: f64,
    /// Smallest singular value below which damping starts.
    pub damping_threshold: f64,
    /// Gain of the joint-centring null-space motion (redundant arms).
    pub nullspace_gain: f64,
}

impl Default for ClikGains {
    fn default() -> Self {
        let c = ClikSettings::default();
        ClikGains {
            gain_position: c.gain_position,
            gain_orientation: c.gain_orientation,
            damping_max: c.damping_max,
            damping_threshold: c.singular_threshold,
            nullspace_gain: c.nullspace_gain,
        }
    }
}

impl ClikGains {
    pub fn clik_settings(&self) -> ClikSettings {
        ClikSettings {
            gain_position: self.gain_position,
            gain_orientation: self.gain_orientation,
            damping_max: self.damping_max,
            singular_threshold: self.damping_threshold,
            nullspace_gain: self.nullspace_gain,
            damping_error_scale: 0.0,
        }
    }
}

/// Everything a plan needs besides the poses. Distances m, times s, angles rad.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanSettings {
    /// d of the approach point p_a = p_g − d z_g.
    pub approach_distance: f64,
    /// How far the TCP backs out after the grasp (0: no lift).
    pub lift_distance: f64,
    /// Lift direction in the base frame (unit); `None`: back along the approach axis.
    pub lift_direction: Option<[f64; 3]>,
    /// Limits of the fast segments: view → approach, the move after the lift, the re-view arc.
    pub far: CartesianLimits,
    /// Limits of the slow segments near the object: approach → grasp and the lift.
    pub near: CartesianLimits,
    /// Time at the approach point; from `far` when not given.
    pub t_a: Option<f64>,
    /// Time at the grasp; from `near` when not given.
    pub t_f: Option<f64>,
    /// Controller period.
    pub dt: f64,
    pub clik: ClikGains,
    /// Largest tracking error on any sample.
    pub max_position_error: f64,
    pub max_orientation_error: f64,
    /// Largest error at the end of each phase (approach point, grasp, ...).
    pub waypoint_position_tolerance: f64,
    pub waypoint_orientation_tolerance: f64,
    /// Smallest singular value of the Jacobian allowed.
    pub min_singular_value: f64,
    /// Largest change of one joint in one sample (rad or m).
    pub max_joint_step: f64,
    /// How often a too-fast phase may be stretched and re-tracked.
    pub max_time_scaling_iterations: u32,
    /// Check by position IK that every waypoint is reachable before tracking.
    pub check_reachability: bool,
}

impl Default for PlanSettings {
    fn default() -> Self {
        let t = TrackSettings::default();
        PlanSettings {
            approach_distance: 0.10,
            lift_distance: 0.10,
            lift_direction: None,
            far: CartesianLimits {
                linear_velocity: 0.5,
                linear_acceleration: 1.0,
                angular_velocity: 1.5,
                angular_acceleration: 3.0,
            },
            near: CartesianLimits {
                linear_velocity: 0.15,
                linear_acceleration: 0.5,
                angular_velocity: 0.5,
                angular_acceleration: 1.0,
            },
            t_a: None,
            t_f: None,
            dt: t.dt,
            clik: ClikGains::default(),
            max_position_error: t.max_position_error,
            max_orientation_error: t.max_orientation_error,
            waypoint_position_tolerance: t.waypoint_position_tolerance,
            waypoint_orientation_tolerance: t.waypoint_orientation_tolerance,
            min_singular_value: t.min_singular_value,
            max_joint_step: t.max_joint_step,
            max_time_scaling_iterations: t.max_time_scaling_iterations,
            check_reachability: true,
        }
    }
}

impl PlanSettings {
    /// Every problem at once, by key.
    pub fn problems(&self) -> Vec<SettingProblem> {
        let mut out = match self.grasp_path_spec().validate() {
            // The path's tick is our dt, reported below under its own key.
            Err(TrajectoryError::InvalidSettings(p)) => {
                p.into_iter().filter(|p| p.key != "tick").collect()
            }
            _ => Vec::new(),
        };
        if let Err(TrajectoryError::InvalidSettings(p)) = self.track_settings().validate() {
            for mut problem in p {
                if problem.key == "clik" {
                    // ik reports its own field names; map them onto ours.
                    problem.reason = problem
                        .reason
                        .replace("singular_threshold", "damping_threshold");
                }
                if !out.iter().any(|o| o.key == problem.key) {
                    out.push(problem);
                }
            }
        }
        out
    }

    pub fn validate(&self) -> Result<(), TrajectoryError> {
        let p = self.problems();
        if p.is_empty() {
            Ok(())
        } else {
            Err(TrajectoryError::InvalidSettings(p))
        }
    }

    pub fn grasp_path_spec(&self) -> GraspPathSpec {
        GraspPathSpec {
            approach_distance: self.approach_distance,
            lift_distance: self.lift_distance,
            lift_direction: self.lift_direction.map(nalgebra::Vector3::from),
            far: self.far,
            near: self.near,
            t_a: self.t_a,
            t_f: self.t_f,
            tick: Some(self.dt),
        }
    }

    pub fn track_settings(&self) -> TrackSettings {
        TrackSettings {
            dt: self.dt,
            clik: self.clik.clik_settings(),
            max_position_error: self.max_position_error,
            max_orientation_error: self.max_orientation_error,
            waypoint_position_tolerance: self.waypoint_position_tolerance,
            waypoint_orientation_tolerance: self.waypoint_orientation_tolerance,
            min_singular_value: self.min_singular_value,
            max_joint_step: self.max_joint_step,
            max_time_scaling_iterations: self.max_time_scaling_iterations,
            ..TrackSettings::default()
        }
    }
}

/// A grasp plan: the path as finally timed and what tracking it gave.
#[derive(Debug, Clone)]
pub struct GraspPlan {
    pub path: GraspPath,
    pub result: TrackResult,
    pub settings: PlanSettings,
}

/// A re-view plan.
#[derive(Debug, Clone)]
pub struct ReviewPlan {
    pub path: ReviewCirclePath,
    pub result: TrackResult,
    pub settings: PlanSettings,
}

fn start_pose(model: &RobotModel, q0: &[f64]) -> Result<Pose, TrajectoryError> {
    let mut data = Data::new(model);
    Ok(forward_kinematics(model, &mut data, q0)?.to_pose())
}

fn check_q0(model: &RobotModel, q0: &[f64]) -> Result<(), TrajectoryError> {
    if q0.len() != model.dof() {
        return Err(crate::kinematics::KinematicsError::WrongDof {
            expected: model.dof(),
            got: q0.len(),
        }
        .into());
    }
    if let Some(i) = q0.iter().position(|v| !v.is_finite()) {
        return Err(super::invalid(
            "q0",
            format!("joint '{}' is not finite ({})", model.joint_names[i], q0[i]),
        ));
    }
    Ok(())
}

/// Position IK for the pose at the end of every phase, each seeded from the one before (q0
/// first); the first that fails makes the plan `Unreachable`.
fn unreachable_waypoint<P: CartesianPath>(
    model: &RobotModel,
    q0: &[f64],
    path: &P,
    settings: &PlanSettings,
) -> Result<Option<TrackStatus>, TrajectoryError> {
    let mut ws = Workspace::new(model);
    let ik = IkSettings {
        tolerance_position: settings.waypoint_position_tolerance * 0.1,
        tolerance_orientation: settings.waypoint_orientation_tolerance * 0.1,
        ..IkSettings::default()
    };
    let mut seed = q0.to_vec();
    let mut last: Option<Pose> = None;
    for span in path.phases() {
        let (pt, _) = path.point_at(span.end);
        if last.is_some_and(|l| l == pt.pose) {
            continue;
        }
        let res = solve_ik(model, &mut ws, &pt.pose, &seed, &ik)?;
        if !res.success() {
            return Ok(Some(TrackStatus::Unreachable {
                phase: span.phase,
                position_error: res.position_error_m,
                orientation_error: res.orientation_error_rad,
            }));
        }
        seed = res.q;
        last = Some(pt.pose);
    }
    Ok(None)
}

fn plan_path<P: CartesianPath>(
    model: &RobotModel,
    q0: &[f64],
    path: &mut P,
    settings: &PlanSettings,
) -> Result<TrackResult, TrajectoryError> {
    let track = settings.track_settings();
    if settings.check_reachability {
        // Validates first so that bad input is an error, not an "unreachable" status.
        track.validate()?;
        if let Some(status) = unreachable_waypoint(model, q0, path, settings)? {
            return Ok(not_tracked(model, path, status, track.dt));
        }
    }
    track_with_time_scaling(model, q0, path, &track)
}

/// Plans the grasp from configuration `q0` (the view configuration: the path starts at its TCP
/// pose) to `base_T_grasp` (TCP target; its z axis is the approach direction), then the lift
/// and `after`. Invalid input is an `Err`; everything that ran is in `result.status`.
pub fn plan_grasp(
    model: &RobotModel,
    q0: &[f64],
    base_T_grasp: &Pose,
    after: &AfterLift,
    settings: &PlanSettings,
) -> Result<GraspPlan, TrajectoryError> {
    settings.validate()?;
    check_q0(model, q0)?;
    let base_T_view = start_pose(model, q0)?;
    let mut path = GraspPath::new(
        &base_T_view,
        base_T_grasp,
        after,
        &settings.grasp_path_spec(),
    )?;
    let result = plan_path(model, q0, &mut path, settings)?;
    Ok(GraspPlan {
        path,
        result,
        settings: settings.clone(),
    })
}

/// `tcp_T_cam` from the camera's mounting on the flange and the model's TCP.
pub fn tcp_T_cam_from_flange(model: &RobotModel, flange_T_cam: &Pose) -> Pose {
    model.flange_T_tcp().inverse() * flange_T_cam
}

/// Plans the re-view arc from configuration `q0` for a camera at `tcp_T_cam`, timed by the
/// `far` limits (applied to the TCP).
pub fn plan_review_circle(
    model: &RobotModel,
    q0: &[f64],
    tcp_T_cam: &Pose,
    arc: &ReviewArc,
    settings: &PlanSettings,
) -> Result<ReviewPlan, TrajectoryError> {
    settings.validate()?;
    check_q0(model, q0)?;
    let base_T_cam = start_pose(model, q0)? * tcp_T_cam;
    let mut path = ReviewCirclePath::new(
        &base_T_cam,
        tcp_T_cam,
        arc,
        &settings.far,
        Some(settings.dt),
    )?;
    let result = plan_path(model, q0, &mut path, settings)?;
    Ok(ReviewPlan {
        path,
        result,
        settings: settings.clone(),
    })
}

/// A phase in the summary: span, Cartesian limits, and how much slower than those limits it
/// was timed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PhaseSummary {
    pub name: Phase,
    pub start: f64,
    pub end: f64,
    pub limits: CartesianLimits,
    pub time_scale: f64,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JointLimitsUsed {
    pub name: String,
    pub lower: f64,
    pub upper: f64,
    pub velocity: Option<f64>,
    pub acceleration: Option<f64>,
    /// Checked on every sample when given (the Panda's); None: the robot has no jerk limit.
    pub jerk: Option<f64>,
}

/// Limits and thresholds the plan was checked against.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LimitsUsed {
    pub joints: Vec<JointLimitsUsed>,
    pub dt: f64,
    pub max_position_error: f64,
    pub max_orientation_error: f64,
    pub waypoint_position_tolerance: f64,
    pub waypoint_orientation_tolerance: f64,
    pub min_singular_value: f64,
    pub max_joint_step: f64,
}

/// A named pose as [x, y, z, qx, qy, qz, qw].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NamedPose {
    pub name: &'static str,
    pub pose: [f64; 7],
}

/// What plan.json needs from the planner (serialise with serde_json). The status is flattened:
/// `"status": "ok"`, or the failure's name with its fields (phase, t, joint, ...).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlanSummary {
    #[serde(flatten)]
    pub status: TrackStatus,
    /// The status in words.
    pub message: String,
    /// "grasp" or "review_circle".
    pub motion: &'static str,
    pub phases: Vec<PhaseSummary>,
    pub t_a: Option<f64>,
    pub t_f: Option<f64>,
    pub duration: f64,
    pub poses: Vec<NamedPose>,
    pub limits: LimitsUsed,
    /// Largest tracking errors, lowest manipulability, time scales, peak joint use.
    pub tracking: TrackSummary,
}

fn limits_used(model: &RobotModel, s: &PlanSettings) -> LimitsUsed {
    LimitsUsed {
        joints: model
            .joint_names
            .iter()
            .zip(&model.limits)
            .map(|(n, l)| JointLimitsUsed {
                name: n.clone(),
                lower: l.lower,
                upper: l.upper,
                velocity: l.velocity,
                acceleration: l.acceleration,
                jerk: l.jerk,
            })
            .collect(),
        dt: s.dt,
        max_position_error: s.max_position_error,
        max_orientation_error: s.max_orientation_error,
        waypoint_position_tolerance: s.waypoint_position_tolerance,
        waypoint_orientation_tolerance: s.waypoint_orientation_tolerance,
        min_singular_value: s.min_singular_value,
        max_joint_step: s.max_joint_step,
    }
}

fn phase_summaries<P: CartesianPath>(
    path: &P,
    limits: impl Fn(usize) -> CartesianLimits,
) -> Vec<PhaseSummary> {
    path.phases()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let min = path.min_phase_duration(i);
            PhaseSummary {
                name: p.phase,
                start: p.start,
                end: p.end,
                limits: limits(i),
                time_scale: if min > 0.0 {
                    (p.end - p.start) / min
                } else {
                    1.0
                },
            }
        })
        .collect()
}

impl GraspPlan {
    pub fn is_ok(&self) -> bool {
        self.result.status.is_ok()
    }

    pub fn summary(&self, model: &RobotModel) -> PlanSummary {
        let p = &self.path;
        let mut poses = vec![
            NamedPose {
                name: "view",
                pose: pose_to_xyz_xyzw(&p.base_T_view),
            },
            NamedPose {
                name: "approach",
                pose: pose_to_xyz_xyzw(&p.base_T_approach),
            },
            NamedPose {
                name: "grasp",
                pose: pose_to_xyz_xyzw(&p.base_T_grasp),
            },
            NamedPose {
                name: "lift",
                pose: pose_to_xyz_xyzw(&p.base_T_lift),
            },
        ];
        if let Some(seg) = p.segments().get(3) {
            let name = if seg.phase == Phase::ToPlace {
                "place"
            } else {
                "view_after"
            };
            poses.push(NamedPose {
                name,
                pose: pose_to_xyz_xyzw(&seg.path.end),
            });
        }
        PlanSummary {
            status: self.result.status.clone(),
            message: self.result.status.describe(),
            motion: "grasp",
            phases: phase_summaries(p, |i| p.segments()[i].limits),
            t_a: Some(p.t_a()),
            t_f: Some(p.t_f()),
            duration: p.duration(),
            poses,
            limits: limits_used(model, &self.settings),
            tracking: self.result.summary.clone(),
        }
    }
}

impl ReviewPlan {
    pub fn is_ok(&self) -> bool {
        self.result.status.is_ok()
    }

    pub fn summary(&self, model: &RobotModel) -> PlanSummary {
        let p = &self.path;
        let d = p.duration();
        PlanSummary {
            status: self.result.status.clone(),
            message: self.result.status.describe(),
            motion: "review_circle",
            phases: phase_summaries(p, |_| p.limits),
            t_a: None,
            t_f: None,
            duration: d,
            poses: vec![
                NamedPose {
                    name: "camera_start",
                    pose: pose_to_xyz_xyzw(&p.camera_pose_at(0.0)),
                },
                NamedPose {
                    name: "camera_end",
                    pose: pose_to_xyz_xyzw(&p.camera_pose_at(d)),
                },
                NamedPose {
                    name: "tcp_start",
                    pose: pose_to_xyz_xyzw(&p.point_at(0.0).0.pose),
                },
                NamedPose {
                    name: "tcp_end",
                    pose: pose_to_xyz_xyzw(&p.point_at(d).0.pose),
                },
            ],
            limits: limits_used(model, &self.settings),
            tracking: self.result.summary.clone(),
        }
    }
}

/// Shortest text that reads back to the same f64, without runs of zeros for tiny values.
fn write_float<W: Write>(w: &mut W, v: f64) -> std::io::Result<()> {
    let a = v.abs();
    if v == 0.0 || (1e-4..1e9).contains(&a) || !v.is_finite() {
        write!(w, "{v}")
    } else {
        write!(w, "{v:e}")
    }
}

/// Writes the trajectory as CSV, header `t,q1..qn,qd1..qdn,x,y,z,qx,qy,qz,qw,phase`, one row per
/// sample; the pose is the TCP pose reached (base frame), the quaternion [x, y, z, w].
pub fn write_trajectory_csv<W: Write>(mut w: W, traj: &Trajectory) -> std::io::Result<()> {
    let n = traj.dof;
    let mut header = String::from("t");
    for i in 1..=n {
        header.push_str(&format!(",q{i}"));
    }
    for i in 1..=n {
        header.push_str(&format!(",qd{i}"));
    }
    header.push_str(",x,y,z,qx,qy,qz,qw,phase");
    writeln!(w, "{header}")?;
    for k in 0..traj.len() {
        write_float(&mut w, traj.t[k])?;
        for v in traj.q_at(k).iter().chain(traj.qdot_at(k)) {
            w.write_all(b",")?;
            write_float(&mut w, *v)?;
        }
        for v in pose_to_xyz_xyzw(&traj.reached[k]) {
            w.write_all(b",")?;
            write_float(&mut w, v)?;
        }
        writeln!(w, ",{}", traj.phase[k].name())?;
    }
    w.flush()
}

/// [`write_trajectory_csv`] into a file (created or truncated).
pub fn write_trajectory_csv_file(
    path: &std::path::Path,
    traj: &Trajectory,
) -> Result<(), TrajectoryError> {
    let io = |source| TrajectoryError::Io {
        path: path.display().to_string(),
        source,
    };
    let file = std::fs::File::create(path).map_err(io)?;
    write_trajectory_csv(std::io::BufWriter::new(file), traj).map_err(io)
}
