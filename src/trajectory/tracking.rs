//! Tracking a Cartesian path by CLIK (seed 001, Eq. 5-6) at the controller rate, into a joint
//! trajectory in which every sample has been checked.
//!
//! Each tick k (t_k = k dt) takes the plain damped step qdot_k = J^+ (v_d + K e) from
//! [`crate::ik::clik_step`]. When that step would break a joint bound — velocity, acceleration
//! (against qdot_{k-1}) or the position reached at t_{k+1} — the bounded QP step
//! ([`crate::ik::qp_step`]) replaces it; a position bound fails the plan instead (slowing down
//! cannot move a joint range). Then q_{k+1} = q_k + qdot_k dt.
//!
//! Every sample is checked for: joint position, velocity, acceleration and (where the robot has
//! them, the Panda) jerk limits; tracking error
//! (position m, orientation rad) against thresholds, and tighter tolerances at the end of every
//! phase (the waypoints: approach, grasp, ...); the Jacobian's smallest singular value; the
//! largest |dq| per sample (no configuration flips). A failed check stops the run with a
//! status naming the phase, time, joint and limit; only samples that passed every check are
//! kept, so the trajectory never leaves the limits.
//!
//! [`track_with_time_scaling`] re-tracks with the offending phase stretched when the cause is
//! speed (a velocity/acceleration bound that needed the QP, a jerk bound, a tracking error, a
//! jump), a bounded number of times.
//!
//! Jerk is that of the commanded signal, as the robot's controller sees it (libfranka's rate
//! limiter differentiates the commanded joint velocities the same way at 1 kHz): with qdot_k the velocity commanded over
//! [t_k, t_k + dt), qddot_k = (qdot_k − qdot_{k−1}) / dt and jerk_k = (qddot_k − qddot_{k−1}) / dt
//! = (qdot_k − 2 qdot_{k−1} + qdot_{k−2}) / dt², the arm at rest before t_0 and stopped after the
//! last sample. Nothing is filtered or smoothed: a step in the commanded acceleration (a bounded
//! QP step, a kink in the CLIK correction) is a jerk of Δqddot / dt and is checked as such. The
//! second difference amplifies errors in qdot by 1/dt² (1e6 at 1 kHz); qdot is exact to round-off
//! (~1e-15 rad/s, a floor of ~1e-9 rad/s³), and the CLIK output is smooth between phase starts: on
//! the seed Panda plan the sample-to-sample wiggle of the jerk there is below 1e-4 rad/s³, against
//! limits of 3750 rad/s³ and more. What the check sees is the commanded trajectory's own jerk,
//! including the steps at phase starts and the stop. See [`sample_jerk`].

use super::{CartesianPath, Phase, PhaseSpan, TrajectoryError};
use crate::ik::{
    clik_step, qp_step, ClikSettings, QpBounds, QpSettings, QpStatus, Target, Workspace,
};
use crate::model::RobotModel;
use crate::spatial::Pose;
use nalgebra::Vector6;

/// How the tracker integrates and what it accepts.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackSettings {
    /// Controller period (s).
    pub dt: f64,
    /// CLIK gains and damping (Eq. 5). The null-space gain is faded in and out with each
    /// segment's speed so that segments start and end at rest.
    pub clik: ClikSettings,
    /// Regularisation and iteration limit of the bounded QP step.
    pub qp_regularisation: f64,
    pub qp_max_iterations: u32,
    /// Largest tracking error allowed on any sample (m, rad).
    pub max_position_error: f64,
    pub max_orientation_error: f64,
    /// Largest error allowed at the end of each phase (m, rad).
    pub waypoint_position_tolerance: f64,
    pub waypoint_orientation_tolerance: f64,
    /// Smallest singular value of the Jacobian allowed on any sample.
    pub min_singular_value: f64,
    /// Largest |q_{k+1,i} − q_{k,i}| allowed (rad or m per sample).
    pub max_joint_step: f64,
    /// How many times a phase may be stretched and re-tracked (0: fail at the first problem).
    pub max_time_scaling_iterations: u32,
}

impl Default for TrackSettings {
    fn default() -> Self {
        TrackSettings {
            dt: 1e-3,
            clik: ClikSettings::default(),
            qp_regularisation: 1e-6,
            qp_max_iterations: 50,
            max_position_error: 1e-3,
            max_orientation_error: 0.5f64.to_radians(),
            waypoint_position_tolerance: 1e-4,
            waypoint_orientation_tolerance: 0.05f64.to_radians(),
            min_singular_value: 0.02,
            max_joint_step: 0.01,
            max_time_scaling_iterations: 6,
        }
    }
}

impl TrackSettings {
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        let mut problems = Vec::new();
        let mut positive = |key: &str, v: f64| {
            if !(v.is_finite() && v > 0.0) {
                problems.push(super::SettingProblem {
                    key: key.to_string(),
                    reason: format!("must be a positive finite number, got {v}"),
                });
            }
        };
        positive("dt", self.dt);
        positive("max_position_error", self.max_position_error);
        positive("max_orientation_error", self.max_orientation_error);
        positive(
            "waypoint_position_tolerance",
            self.waypoint_position_tolerance,
        );
        positive(
            "waypoint_orientation_tolerance",
            self.waypoint_orientation_tolerance,
        );
        positive("min_singular_value", self.min_singular_value);
        positive("max_joint_step", self.max_joint_step);
        if !(self.qp_regularisation.is_finite() && self.qp_regularisation >= 0.0) {
            problems.push(super::SettingProblem {
                key: "qp_regularisation".into(),
                reason: format!(
                    "must be a finite number >= 0, got {}",
                    self.qp_regularisation
                ),
            });
        }
        if self.qp_max_iterations == 0 {
            problems.push(super::SettingProblem {
                key: "qp_max_iterations".into(),
                reason: "must be at least 1".into(),
            });
        }
        if let Err(e) = self.clik.validate() {
            problems.push(super::SettingProblem {
                key: "clik".into(),
                reason: e.to_string(),
            });
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(TrajectoryError::InvalidSettings(problems))
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LimitKind {
    Position,
    Velocity,
    Acceleration,
    Jerk,
}

impl LimitKind {
    pub fn name(self) -> &'static str {
        match self {
            LimitKind::Position => "position",
            LimitKind::Velocity => "velocity",
            LimitKind::Acceleration => "acceleration",
            LimitKind::Jerk => "jerk",
        }
    }
}

/// How a tracking run ended. Failures name the phase and time (s) where they happened; the
/// samples hold the trajectory up to there.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum TrackStatus {
    Ok,
    /// A joint would break a limit (after time scaling, or a position limit, which scaling
    /// cannot help). `value` is what the plain CLIK step asked for.
    LimitViolation {
        phase: Phase,
        t: f64,
        joint: String,
        kind: LimitKind,
        value: f64,
        limit: f64,
    },
    /// The Jacobian's smallest singular value fell below the threshold.
    Singular {
        phase: Phase,
        t: f64,
        sigma_min: f64,
        threshold: f64,
    },
    /// The reached pose is too far from the desired one (`at_waypoint`: at the end of the
    /// phase, against the waypoint tolerances).
    TrackingError {
        phase: Phase,
        t: f64,
        position_error: f64,
        orientation_error: f64,
        position_limit: f64,
        orientation_limit: f64,
        at_waypoint: bool,
    },
    /// One joint moved more than `limit` in one sample.
    Discontinuity {
        phase: Phase,
        t: f64,
        joint: String,
        step: f64,
        limit: f64,
    },
    /// The pose at the end of `phase` has no IK solution within the joint limits.
    Unreachable {
        phase: Phase,
        position_error: f64,
        orientation_error: f64,
    },
    /// The bounded QP step did not solve (not infeasibility: iterations or numerics).
    SolverFailure {
        phase: Phase,
        t: f64,
        detail: String,
    },
}

impl TrackStatus {
    pub fn is_ok(&self) -> bool {
        matches!(self, TrackStatus::Ok)
    }

    /// One line for people.
    pub fn describe(&self) -> String {
        match self {
            TrackStatus::Ok => "ok".into(),
            TrackStatus::LimitViolation { phase, t, joint, kind, value, limit } => format!(
                "joint '{joint}' would break its {} limit in {phase} at t = {t:.3} s ({value:.4} against {limit:.4})",
                kind.name()
            ),
            TrackStatus::Singular { phase, t, sigma_min, threshold } => format!(
                "singular configuration in {phase} at t = {t:.3} s: smallest singular value {sigma_min:.4} < {threshold}"
            ),
            TrackStatus::TrackingError { phase, t, position_error, orientation_error, position_limit, orientation_limit, at_waypoint } => format!(
                "tracking error {} in {phase} at t = {t:.3} s: {position_error:.2e} m (limit {position_limit:.1e}), {orientation_error:.2e} rad (limit {orientation_limit:.1e})",
                if *at_waypoint { "at the waypoint" } else { "too large" }
            ),
            TrackStatus::Discontinuity { phase, t, joint, step, limit } => format!(
                "joint '{joint}' jumps {step:.4} in one sample in {phase} at t = {t:.3} s (limit {limit})"
            ),
            TrackStatus::Unreachable { phase, position_error, orientation_error } => format!(
                "the pose at the end of {phase} is unreachable (best IK error {position_error:.3e} m, {orientation_error:.3e} rad)"
            ),
            TrackStatus::SolverFailure { phase, t, detail } => {
                format!("bounded step failed in {phase} at t = {t:.3} s: {detail}")
            }
        }
    }
}

/// Samples of a tracked trajectory, column by column (joint rows are flattened: sample k of
/// joint i is `q[k * dof + i]`). Sample k is at t_k = k dt: q_k, the commanded qdot_k over
/// [t_k, t_k + dt), qddot_k = (qdot_k − qdot_{k−1}) / dt (the arm starts at rest), the TCP pose
/// reached at q_k, the desired pose at t_k and their differences.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    pub dof: usize,
    pub dt: f64,
    pub t: Vec<f64>,
    pub q: Vec<f64>,
    pub qdot: Vec<f64>,
    pub qddot: Vec<f64>,
    pub reached: Vec<Pose>,
    pub desired: Vec<Pose>,
    pub position_error: Vec<f64>,
    /// Angle of the rotation from reached to desired orientation (rad).
    pub orientation_error: Vec<f64>,
    /// Smallest singular value of the Jacobian (the CLIK step's warm-started estimate).
    pub sigma_min: Vec<f64>,
    /// sqrt(det(J J^T)).
    pub manipulability: Vec<f64>,
    pub phase: Vec<Phase>,
    /// The plain step would have broken a velocity/acceleration bound and the QP replaced it.
    pub bounded: Vec<bool>,
}

impl Trajectory {
    fn reset(&mut self, dof: usize, dt: f64, capacity: usize) {
        self.dof = dof;
        self.dt = dt;
        macro_rules! prep {
            ($($v:ident * $m:expr),*) => {$(
                self.$v.clear();
                self.$v.reserve(capacity * $m);
            )*};
        }
        prep!(
            t * 1,
            q * dof,
            qdot * dof,
            qddot * dof,
            reached * 1,
            desired * 1
        );
        prep!(
            position_error * 1,
            orientation_error * 1,
            sigma_min * 1,
            manipulability * 1
        );
        prep!(phase * 1, bounded * 1);
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Keeps the first `len` samples.
    pub fn truncate(&mut self, len: usize) {
        let n = self.dof;
        self.t.truncate(len);
        self.q.truncate(len * n);
        self.qdot.truncate(len * n);
        self.qddot.truncate(len * n);
        self.reached.truncate(len);
        self.desired.truncate(len);
        self.position_error.truncate(len);
        self.orientation_error.truncate(len);
        self.sigma_min.truncate(len);
        self.manipulability.truncate(len);
        self.phase.truncate(len);
        self.bounded.truncate(len);
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The grasp: the last sample of the approach to it (`None` for a motion without one).
    pub fn grasp_sample(&self) -> Option<usize> {
        self.phase
            .iter()
            .rposition(|p| *p == Phase::ApproachToGrasp)
    }

    pub fn q_at(&self, k: usize) -> &[f64] {
        &self.q[k * self.dof..(k + 1) * self.dof]
    }

    pub fn qdot_at(&self, k: usize) -> &[f64] {
        &self.qdot[k * self.dof..(k + 1) * self.dof]
    }

    pub fn qddot_at(&self, k: usize) -> &[f64] {
        &self.qddot[k * self.dof..(k + 1) * self.dof]
    }

    /// The same motion run backwards, every sample marked `phase`: it passes through the same
    /// configurations (so the same collision verdict holds), with velocities negated and
    /// accelerations kept (d²/dt² of q(T − t) is q̈(T − t)).
    pub fn reversed(&self, phase: Phase) -> Trajectory {
        let n = self.dof;
        let len = self.len();
        let end = self.t.last().copied().unwrap_or(0.0);
        let rows = |v: &[f64], sign: f64| -> Vec<f64> {
            (0..len)
                .rev()
                .flat_map(|k| v[k * n..(k + 1) * n].iter().map(move |x| sign * x))
                .collect()
        };
        let back = |v: &[f64]| v.iter().rev().copied().collect::<Vec<f64>>();
        Trajectory {
            dof: n,
            dt: self.dt,
            t: self.t.iter().rev().map(|t| end - t).collect(),
            q: rows(&self.q, 1.0),
            qdot: rows(&self.qdot, -1.0),
            qddot: rows(&self.qddot, 1.0),
            reached: self.reached.iter().rev().copied().collect(),
            desired: self.desired.iter().rev().copied().collect(),
            position_error: back(&self.position_error),
            orientation_error: back(&self.orientation_error),
            sigma_min: back(&self.sigma_min),
            manipulability: back(&self.manipulability),
            phase: vec![phase; len],
            bounded: self.bounded.iter().rev().copied().collect(),
        }
    }

    /// Index of the sample nearest to time t.
    pub fn index_at(&self, t: f64) -> Option<usize> {
        if self.is_empty() {
            return None;
        }
        let k = (t / self.dt).round().max(0.0) as usize;
        Some(k.min(self.len() - 1))
    }
}

/// Jerk of joint `i` at sample `k` as the tracker checks it: (qddot_k − qddot_{k−1}) / dt with
/// qddot_{−1} = 0 (the arm starts at rest), i.e. the second backward difference of the commanded
/// velocities, unfiltered. `None` outside the samples.
pub fn sample_jerk(traj: &Trajectory, k: usize, i: usize) -> Option<f64> {
    let n = traj.dof;
    if i >= n || k >= traj.len() || traj.qddot.len() != traj.len() * n {
        return None;
    }
    let prev = if k == 0 {
        0.0
    } else {
        traj.qddot[(k - 1) * n + i]
    };
    Some((traj.qddot[k * n + i] - prev) / traj.dt)
}

/// An extreme value and where it happened.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Extreme {
    pub value: f64,
    pub t: f64,
    pub phase: Option<Phase>,
}

/// The largest fraction of a joint limit used.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JointExtreme {
    /// |value| / limit.
    pub ratio: f64,
    pub joint: String,
    pub t: f64,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WaypointError {
    pub phase: Phase,
    pub t: f64,
    pub position_error: f64,
    pub orientation_error: f64,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PhaseScale {
    #[serde(rename = "name")]
    pub phase: Phase,
    /// Duration used / shortest duration the Cartesian limits allow.
    pub factor: f64,
}

/// What the plan summary reports about the tracked trajectory.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrackSummary {
    pub samples: usize,
    /// Time of the last sample (s).
    pub duration: f64,
    pub dt: f64,
    /// Tracking runs made (1 + time-scaling iterations).
    pub runs: u32,
    /// Per phase, how much slower than its Cartesian limits it ended up.
    pub time_scale: Vec<PhaseScale>,
    pub max_position_error: Extreme,
    pub max_orientation_error: Extreme,
    pub final_position_error: f64,
    pub final_orientation_error: f64,
    /// Errors at the end of each phase.
    pub waypoints: Vec<WaypointError>,
    pub min_manipulability: Extreme,
    pub min_singular_value: Extreme,
    /// Largest |dq| of one joint in one sample.
    pub max_joint_step: f64,
    pub peak_velocity: Option<JointExtreme>,
    pub peak_acceleration: Option<JointExtreme>,
    /// Largest |jerk| / jerk limit ([`sample_jerk`]); None when no joint has a jerk limit.
    pub peak_jerk: Option<JointExtreme>,
    /// Samples where the bounded QP step replaced the plain one.
    pub bounded_steps: usize,
}

#[derive(Debug, Clone)]
pub struct TrackResult {
    pub status: TrackStatus,
    pub samples: Trajectory,
    pub summary: TrackSummary,
}

/// A bound the plain step would break: joint, kind, the value asked for, the bound.
#[derive(Debug, Clone, Copy)]
struct Violation {
    joint: usize,
    kind: LimitKind,
    value: f64,
    limit: f64,
    /// |value| / |limit| for velocity and acceleration (infinite for position), used to pick
    /// the worst and to size the time scaling.
    ratio: f64,
}

/// Why a run stopped early, with what time scaling needs to know: the phase to stretch and by
/// how much (`None`: slowing down cannot help).
struct Stop {
    status: TrackStatus,
    phase: usize,
    stretch: Option<f64>,
}

/// The peak use (|value| / limit, joint, time) of one rate limit.
type Peak = (f64, usize, f64);

trait MaxByRatio {
    fn max_by_ratio(self, other: Self) -> Self;
}

impl MaxByRatio for Peak {
    fn max_by_ratio(self, other: Peak) -> Peak {
        if other.0 > self.0 {
            other
        } else {
            self
        }
    }
}

/// What one commanded step asks of the joints.
struct StepRates {
    velocity: Peak,
    acceleration: Peak,
    jerk: Peak,
    /// The signed jerk of the joint in `jerk`.
    jerk_value: f64,
    /// Largest |qdot_i| dt and its joint.
    step: f64,
    step_joint: usize,
}

/// The rates of the step `qdot` after (qdot_prev, qddot_prev) at time t; pushes its
/// accelerations onto `qddot`. A joint without a jerk limit has `inv_jerk` 0 and never
/// counts for jerk.
fn step_rates(
    bounds: &[JointBound],
    qdot: &[f64],
    qdot_prev: &[f64],
    qddot_prev: &[f64],
    dt: f64,
    t: f64,
    qddot: &mut Vec<f64>,
) -> StepRates {
    let inv_dt = 1.0 / dt;
    let mut r = StepRates {
        velocity: (0.0, 0, t),
        acceleration: (0.0, 0, t),
        jerk: (0.0, 0, t),
        jerk_value: 0.0,
        step: 0.0,
        step_joint: 0,
    };
    for (i, b) in bounds.iter().enumerate() {
        let qd = qdot[i];
        let acc = (qd - qdot_prev[i]) * inv_dt;
        qddot.push(acc);
        r.velocity = r.velocity.max_by_ratio((qd.abs() * b.inv_velocity, i, t));
        r.acceleration = r
            .acceleration
            .max_by_ratio((acc.abs() * b.inv_acceleration, i, t));
        let jerk = (acc - qddot_prev[i]) * inv_dt;
        if jerk.abs() * b.inv_jerk > r.jerk.0 {
            r.jerk = (jerk.abs() * b.inv_jerk, i, t);
            r.jerk_value = jerk;
        }
        if qd.abs() * dt > r.step {
            r.step = qd.abs() * dt;
            r.step_joint = i;
        }
    }
    r
}

/// Per-phase record of what the plain step asked of the joints (sizes the time scaling).
#[derive(Debug, Clone, Copy, Default)]
struct PhaseDemand {
    bounded: usize,
    velocity_ratio: f64,
    acceleration_ratio: f64,
    jerk_ratio: f64,
    /// Largest jerk ratio of a commanded step over its limit (0: none was).
    jerk_excess: f64,
}

impl PhaseDemand {
    /// Velocity scales as 1/s, acceleration as 1/s^2 and jerk as 1/s^3 with the time scale s.
    fn stretch(&self) -> f64 {
        (self.velocity_ratio * 1.05)
            .max(self.acceleration_ratio.sqrt() * 1.05)
            .max(self.jerk_ratio.cbrt() * 1.05)
    }
}

fn stretch_for_jerk(ratio: f64) -> f64 {
    ratio.cbrt() * 1.05
}

/// One joint's limits in the form the loop uses.
#[derive(Debug, Clone, Copy)]
struct JointBound {
    lower: f64,
    upper: f64,
    velocity: f64,
    acceleration: f64,
    /// `None`: the robot gives none for this joint (then `inv_jerk` is 0 and nothing is checked).
    jerk: Option<f64>,
    inv_velocity: f64,
    inv_acceleration: f64,
    inv_jerk: f64,
}

/// Extremes of the kept samples, gathered while tracking (sample index; for the peak limit use
/// (ratio, joint, time), which may be the stop after the last sample).
#[derive(Debug, Clone, Copy)]
struct RunStats {
    max_position_error: (f64, usize),
    max_orientation_error: (f64, usize),
    min_manipulability: (f64, usize),
    min_sigma: (f64, usize),
    peak_velocity: Peak,
    peak_acceleration: Peak,
    peak_jerk: Peak,
    max_step: f64,
    bounded: usize,
}

impl Default for RunStats {
    fn default() -> Self {
        RunStats {
            max_position_error: (0.0, 0),
            max_orientation_error: (0.0, 0),
            min_manipulability: (f64::INFINITY, 0),
            min_sigma: (f64::INFINITY, 0),
            peak_velocity: (0.0, 0, 0.0),
            peak_acceleration: (0.0, 0, 0.0),
            peak_jerk: (0.0, 0, 0.0),
            max_step: 0.0,
            bounded: 0,
        }
    }
}

/// Reusable scratch of the tracking runs of one plan.
struct Scratch {
    ws: Workspace,
    bounds: Vec<JointBound>,
    q: Vec<f64>,
    qdot: Vec<f64>,
    qdot_prev: Vec<f64>,
    /// qddot of the last kept sample (0 before the first: the arm starts at rest).
    qddot_prev: Vec<f64>,
    demand: Vec<PhaseDemand>,
    waypoints: Vec<(usize, usize)>,
    stats: RunStats,
    /// The first sample of this run whose jerk broke a limit: the stop it makes, how many
    /// samples were kept before it, and the statistics of those.
    first_jerk: Option<(Stop, usize, RunStats)>,
}

/// Checks q0 and that every joint has the limits each sample is checked against; returns
/// them in loop form.
fn joint_bounds(model: &RobotModel, q0: &[f64]) -> Result<Vec<JointBound>, TrajectoryError> {
    if q0.len() != model.dof() {
        return Err(crate::kinematics::KinematicsError::WrongDof {
            expected: model.dof(),
            got: q0.len(),
        }
        .into());
    }
    let mut out = Vec::with_capacity(model.dof());
    for (i, l) in model.limits.iter().enumerate() {
        let joint = &model.joint_names[i];
        let velocity = l
            .velocity
            .ok_or_else(|| TrajectoryError::MissingJointLimit {
                joint: joint.clone(),
                what: "velocity",
            })?;
        let acceleration = l
            .acceleration
            .ok_or_else(|| TrajectoryError::MissingJointLimit {
                joint: joint.clone(),
                what: "acceleration",
            })?;
        let v = q0[i];
        if !v.is_finite() || !l.contains(v) {
            return Err(TrajectoryError::StartOutsideLimits {
                joint: joint.clone(),
                value: v,
                lower: l.lower,
                upper: l.upper,
            });
        }
        out.push(JointBound {
            lower: l.lower,
            upper: l.upper,
            velocity,
            acceleration,
            jerk: l.jerk,
            inv_velocity: 1.0 / velocity,
            inv_acceleration: 1.0 / acceleration,
            inv_jerk: l.jerk.map_or(0.0, |j| 1.0 / j),
        });
    }
    Ok(out)
}

/// sqrt(det(J J^T)) (or sqrt(det(J^T J)) under 6 joints) without allocating: LDL^T of the
/// Gram matrix (at most 6×6), det = product of D.
#[inline]
fn manipulability_of(cols: &[Vector6<f64>]) -> f64 {
    if cols.len() >= 6 {
        // Sum of outer products on a static 6×6 (vectorises); only the lower part is read.
        let mut g = nalgebra::Matrix6::<f64>::zeros();
        for c in cols {
            g.ger(1.0, c, c, 1.0);
        }
        let mut a = [[0.0f64; 6]; 6];
        for (i, row) in a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = g[(i, j)];
            }
        }
        ldl_det::<6>(&mut a).sqrt()
    } else {
        let mut a = [[0.0f64; 6]; 6];
        let m = cols.len();
        for i in 0..m {
            for j in 0..=i {
                a[i][j] = cols[i].dot(&cols[j]);
            }
        }
        match m {
            1 => ldl_det::<1>(&mut a),
            2 => ldl_det::<2>(&mut a),
            3 => ldl_det::<3>(&mut a),
            4 => ldl_det::<4>(&mut a),
            _ => ldl_det::<5>(&mut a),
        }
        .sqrt()
    }
}

/// det of the symmetric positive semi-definite M×M matrix in the lower triangle of `a`
/// (0 when a pivot is not positive); `a` is overwritten by the factor. Right-looking, so the
/// updates after each pivot are independent of each other.
#[inline(always)]
fn ldl_det<const M: usize>(a: &mut [[f64; 6]; 6]) -> f64 {
    let mut det = 1.0;
    for j in 0..M {
        let d = a[j][j];
        if d.is_nan() || d <= 0.0 {
            return 0.0;
        }
        det *= d;
        let inv = 1.0 / d;
        // Column j of L times d, then the trailing update A_ik -= L_ij d L_kj.
        let mut col = [0.0f64; 6];
        for i in j + 1..M {
            col[i] = a[i][j];
        }
        for i in j + 1..M {
            let l = col[i] * inv;
            for k in j + 1..=i {
                a[i][k] -= l * col[k];
            }
        }
    }
    det
}

/// The worst bound a step qdot breaks from (q, qdot_prev), or `None`. `slack` is relative
/// (round-off allowance when verifying the QP's output, 0 for the plain step).
fn worst_violation(
    bounds: &[JointBound],
    q: &[f64],
    qdot: &[f64],
    qdot_prev: &[f64],
    dt: f64,
    slack: f64,
) -> Option<Violation> {
    let mut worst: Option<Violation> = None;
    // Position limits carry ratio infinity: they come first (they fail the plan), then the
    // bound broken by the largest factor.
    let mut consider = |v: Violation| {
        if worst.as_ref().is_none_or(|w| v.ratio > w.ratio) {
            worst = Some(v);
        }
    };
    for (i, b) in bounds.iter().enumerate() {
        let qd = qdot[i];
        if qd.abs() > b.velocity * (1.0 + slack) {
            consider(Violation {
                joint: i,
                kind: LimitKind::Velocity,
                value: qd,
                limit: b.velocity,
                ratio: qd.abs() / b.velocity,
            });
        }
        let acc = (qd - qdot_prev[i]) / dt;
        if acc.abs() > b.acceleration * (1.0 + slack) + slack {
            consider(Violation {
                joint: i,
                kind: LimitKind::Acceleration,
                value: acc,
                limit: b.acceleration,
                ratio: acc.abs() / b.acceleration,
            });
        }
        let next = q[i] + qd * dt;
        let tol = slack * (1.0 + b.upper.abs().max(b.lower.abs()).min(1e3));
        if next > b.upper + tol || next < b.lower - tol {
            consider(Violation {
                joint: i,
                kind: LimitKind::Position,
                value: next,
                limit: if next > b.upper { b.upper } else { b.lower },
                ratio: f64::INFINITY,
            });
        }
    }
    worst
}

/// Angle of the rotation whose quaternion error of Eq. (6) is `e_o`: |e_o| = sin(θ/2) with the
/// desired quaternion taken in the near hemisphere.
#[inline]
fn orientation_angle(e_o: &nalgebra::Vector3<f64>) -> f64 {
    2.0 * e_o.norm().min(1.0).asin()
}

/// Index of the sample at time x·dt: x itself when it is a whole number up to round-off,
/// otherwise the next sample.
fn tick_index(x: f64) -> usize {
    let r = x.round();
    (if (x - r).abs() < 1e-6 { r } else { x.ceil() }).max(0.0) as usize
}

/// (sample index, phase index) at the end of each phase, for the waypoint checks.
fn waypoint_indices(phases: &[PhaseSpan], dt: f64, out: &mut Vec<(usize, usize)>) {
    out.clear();
    out.extend(
        phases
            .iter()
            .enumerate()
            .map(|(i, p)| (tick_index(p.end / dt), i)),
    );
}

fn stretch_for(v: &Violation) -> f64 {
    match v.kind {
        LimitKind::Velocity => v.ratio * 1.05,
        LimitKind::Acceleration => v.ratio.sqrt() * 1.05,
        LimitKind::Jerk => stretch_for_jerk(v.ratio),
        LimitKind::Position => 1.0,
    }
}

/// One run along the path as timed now; fills `traj` with the samples that passed. A jerk over
/// the limit is the run's first failure when nothing failed before it: the samples from it on
/// go, and the statistics are those of the samples kept.
fn run_once<P: CartesianPath + ?Sized>(
    model: &RobotModel,
    q0: &[f64],
    path: &P,
    settings: &TrackSettings,
    scratch: &mut Scratch,
    traj: &mut Trajectory,
) -> Result<Option<Stop>, TrajectoryError> {
    let stop = run_samples(model, q0, path, settings, scratch, traj)?;
    Ok(match scratch.first_jerk.take() {
        None => stop,
        Some((jerk_stop, kept, stats)) => {
            traj.truncate(kept);
            scratch.stats = stats;
            Some(jerk_stop)
        }
    })
}

/// The loop of [`run_once`].
fn run_samples<P: CartesianPath + ?Sized>(
    model: &RobotModel,
    q0: &[f64],
    path: &P,
    settings: &TrackSettings,
    scratch: &mut Scratch,
    traj: &mut Trajectory,
) -> Result<Option<Stop>, TrajectoryError> {
    let n = model.dof();
    let dt = settings.dt;
    let inv_dt = 1.0 / dt;
    let count = tick_index(path.duration() / dt) + 1;
    traj.reset(n, dt, count);
    let phases = path.phases();
    let Scratch {
        ws,
        bounds,
        q,
        qdot,
        qdot_prev,
        qddot_prev,
        demand,
        waypoints,
        stats,
        first_jerk,
    } = scratch;
    demand.clear();
    demand.resize(phases.len(), PhaseDemand::default());
    waypoint_indices(phases, dt, waypoints);
    *stats = RunStats::default();
    *first_jerk = None;
    q.clear();
    q.extend_from_slice(q0);
    qdot.clear();
    qdot.resize(n, 0.0);
    qdot_prev.clear();
    qdot_prev.resize(n, 0.0);
    qddot_prev.clear();
    qddot_prev.resize(n, 0.0);
    // A fresh warm start per run, so that every run (and every plan) is the same computation.
    *ws = Workspace::new(model);
    let mut step_settings = settings.clik.clone();
    let nullspace_gain = settings.clik.nullspace_gain;
    let mut qp_settings: Option<QpSettings> = None;
    // Converges the warm-started estimate of the smallest singular value at q0 (two inverse
    // iterations per call) before the singularity check trusts it.
    {
        let (pt, _) = path.point_at(0.0);
        step_settings.nullspace_gain = 0.0;
        for _ in 0..4 {
            clik_step(model, ws, q, &Target::pose(&pt.pose), &step_settings, qdot)?;
        }
    }
    let mut next_waypoint = 0usize;
    for k in 0..count {
        let t = k as f64 * dt;
        let (pt, ph) = path.point_at(t);
        let phase = phases[ph].phase;
        let fail = |status: TrackStatus, phase: usize, stretch: Option<f64>| {
            Ok(Some(Stop {
                status,
                phase,
                stretch,
            }))
        };
        let target = Target {
            position: pt.pose.translation.vector,
            orientation: pt.pose.rotation,
            linear_velocity: pt.linear_velocity,
            angular_velocity: pt.angular_velocity,
        };
        step_settings.nullspace_gain = nullspace_gain * pt.speed_ratio;
        let info = clik_step(model, ws, q, &target, &step_settings, qdot)?;
        let ep = info.position_error.norm();
        let eo = orientation_angle(&info.orientation_error);
        let sigma = info.sigma_min;
        if !(ep.is_finite() && eo.is_finite() && qdot.iter().all(|v| v.is_finite())) {
            let detail = "the CLIK step is not finite".to_string();
            return fail(TrackStatus::SolverFailure { phase, t, detail }, ph, None);
        }
        if sigma < settings.min_singular_value {
            let threshold = settings.min_singular_value;
            let status = TrackStatus::Singular {
                phase,
                t,
                sigma_min: sigma,
                threshold,
            };
            return fail(status, ph, None);
        }
        // Waypoint tolerances at the end of each phase (several zero-length phases may end on
        // one sample).
        while next_waypoint < waypoints.len() && waypoints[next_waypoint].0 <= k {
            let (kw, wp) = waypoints[next_waypoint];
            next_waypoint += 1;
            let (pl, ol) = (
                settings.waypoint_position_tolerance,
                settings.waypoint_orientation_tolerance,
            );
            if kw == k && (ep > pl || eo > ol) {
                let status = TrackStatus::TrackingError {
                    phase: phases[wp].phase,
                    t,
                    position_error: ep,
                    orientation_error: eo,
                    position_limit: pl,
                    orientation_limit: ol,
                    at_waypoint: true,
                };
                return fail(status, wp, Some(1.5));
            }
        }
        if ep > settings.max_position_error || eo > settings.max_orientation_error {
            let status = TrackStatus::TrackingError {
                phase,
                t,
                position_error: ep,
                orientation_error: eo,
                position_limit: settings.max_position_error,
                orientation_limit: settings.max_orientation_error,
                at_waypoint: false,
            };
            return fail(status, ph, Some(1.5));
        }
        let manip = manipulability_of(ws.kin.jacobian_columns());
        let reached = ws.kin.base_T_tcp();

        // The plain step against every bound, and what it asks of the joints.
        let (mut vr, mut ar, mut jr, mut outside) = (0.0f64, 0.0f64, 0.0f64, false);
        for i in 0..n {
            let b = &bounds[i];
            let qd = qdot[i];
            let next = q[i] + qd * dt;
            let acc = (qd - qdot_prev[i]) * inv_dt;
            vr = vr.max(qd.abs() * b.inv_velocity);
            ar = ar.max(acc.abs() * b.inv_acceleration);
            jr = jr.max((acc - qddot_prev[i]).abs() * inv_dt * b.inv_jerk);
            outside |= next > b.upper || next < b.lower;
        }
        let d = &mut demand[ph];
        d.velocity_ratio = d.velocity_ratio.max(vr);
        d.acceleration_ratio = d.acceleration_ratio.max(ar);
        d.jerk_ratio = d.jerk_ratio.max(jr);
        let mut bounded = false;
        if vr > 1.0 || ar > 1.0 || outside {
            // Rare: the slow path with the exact comparisons and names.
            if let Some(v) = worst_violation(bounds, q, qdot, qdot_prev, dt, 0.0) {
                let violation = TrackStatus::LimitViolation {
                    phase,
                    t,
                    joint: model.joint_names[v.joint].clone(),
                    kind: v.kind,
                    value: v.value,
                    limit: v.limit,
                };
                if v.kind == LimitKind::Position {
                    return fail(violation, ph, None);
                }
                demand[ph].bounded += 1;
                let qp = qp_settings.get_or_insert_with(|| QpSettings {
                    clik: settings.clik.clone(),
                    regularisation: settings.qp_regularisation,
                    max_iterations: settings.qp_max_iterations,
                });
                let bounds_ctx = QpBounds {
                    dt,
                    qdot_prev: Some(qdot_prev),
                };
                let res = qp_step(model, ws, q, &target, qp, &bounds_ctx)?;
                let stretch = stretch_for(&v);
                match res.status {
                    QpStatus::Solved | QpStatus::AlmostSolved | QpStatus::Unconstrained => {}
                    QpStatus::Infeasible { .. } => return fail(violation, ph, Some(stretch)),
                    other => {
                        let detail = format!("{other:?}");
                        return fail(
                            TrackStatus::SolverFailure { phase, t, detail },
                            ph,
                            Some(stretch),
                        );
                    }
                }
                qdot.copy_from_slice(&res.qdot);
                // The QP's output is inside its bounds up to round-off; confirm before keeping it.
                if let Some(v2) = worst_violation(bounds, q, qdot, qdot_prev, dt, 1e-9) {
                    let status = TrackStatus::LimitViolation {
                        phase,
                        t,
                        joint: model.joint_names[v2.joint].clone(),
                        kind: v2.kind,
                        value: v2.value,
                        limit: v2.limit,
                    };
                    let stretch = (v2.kind != LimitKind::Position).then(|| stretch_for(&v2));
                    return fail(status, ph, stretch);
                }
                bounded = true;
            }
        }

        // Keep the sample: record it and its extremes, then integrate. The step that will be
        // commanded (plain or bounded) is checked for jerk here. The QP has no jerk bound, so a
        // jerk over the limit marks the run as failed there, and tracking goes on to measure
        // every phase's jerk demand (all of them are then slowed at once; jerk scales as 1/s^3);
        // the samples from the first such one on are dropped when the run ends.
        let kept = traj.len();
        let r = step_rates(bounds, qdot, qdot_prev, qddot_prev, dt, t, &mut traj.qddot);
        if r.step > settings.max_joint_step {
            traj.qddot.truncate(kept * n);
            let status = TrackStatus::Discontinuity {
                phase,
                t,
                joint: model.joint_names[r.step_joint].clone(),
                step: r.step,
                limit: settings.max_joint_step,
            };
            return fail(status, ph, Some(r.step / settings.max_joint_step * 1.05));
        }
        if r.jerk.0 > 1.0 {
            let d = &mut demand[ph];
            d.jerk_excess = d.jerk_excess.max(r.jerk.0);
            if first_jerk.is_none() {
                let joint = r.jerk.1;
                let status = TrackStatus::LimitViolation {
                    phase,
                    t,
                    joint: model.joint_names[joint].clone(),
                    kind: LimitKind::Jerk,
                    value: r.jerk_value,
                    limit: bounds[joint].jerk.unwrap_or(f64::INFINITY),
                };
                let stop = Stop {
                    status,
                    phase: ph,
                    stretch: Some(stretch_for_jerk(r.jerk.0)),
                };
                *first_jerk = Some((stop, kept, *stats));
            }
        }
        stats.peak_velocity = stats.peak_velocity.max_by_ratio(r.velocity);
        stats.peak_acceleration = stats.peak_acceleration.max_by_ratio(r.acceleration);
        stats.peak_jerk = stats.peak_jerk.max_by_ratio(r.jerk);
        stats.max_step = stats.max_step.max(r.step);
        if ep > stats.max_position_error.0 {
            stats.max_position_error = (ep, kept);
        }
        if eo > stats.max_orientation_error.0 {
            stats.max_orientation_error = (eo, kept);
        }
        if manip < stats.min_manipulability.0 {
            stats.min_manipulability = (manip, kept);
        }
        if sigma < stats.min_sigma.0 {
            stats.min_sigma = (sigma, kept);
        }
        stats.bounded += bounded as usize;
        traj.t.push(t);
        traj.q.extend_from_slice(q);
        traj.qdot.extend_from_slice(qdot);
        traj.reached.push(reached);
        traj.desired.push(pt.pose);
        traj.position_error.push(ep);
        traj.orientation_error.push(eo);
        traj.sigma_min.push(sigma);
        traj.manipulability.push(manip);
        traj.phase.push(phase);
        traj.bounded.push(bounded);

        for i in 0..n {
            q[i] += qdot[i] * dt;
        }
        qdot_prev.copy_from_slice(qdot);
        qddot_prev.copy_from_slice(&traj.qddot[kept * n..]);
    }
    match traj.t.last() {
        Some(&t_last) => Ok(check_stop(
            model, bounds, qdot_prev, qddot_prev, t_last, dt, phases, stats,
        )),
        None => Ok(None),
    }
}

/// The arm stops after the last sample (t_last): the commanded velocity drops to 0 at
/// t_last + dt (acceleration −qdot_last / dt, jerk from the last sample's acceleration to that)
/// and the acceleration back to 0 at t_last + 2 dt. Those must be within the limits too; they
/// count in the peak use. Slowing down does not help here (the last velocity is the CLIK
/// correction of the final error), so a violation fails the plan.
#[allow(clippy::too_many_arguments)]
fn check_stop(
    model: &RobotModel,
    bounds: &[JointBound],
    qdot_last: &[f64],
    qddot_last: &[f64],
    t_last: f64,
    dt: f64,
    phases: &[PhaseSpan],
    stats: &mut RunStats,
) -> Option<Stop> {
    let inv_dt = 1.0 / dt;
    let ph = phases.len() - 1;
    let violation = |i: usize, t: f64, kind: LimitKind, value: f64, limit: f64| Stop {
        status: TrackStatus::LimitViolation {
            phase: phases[ph].phase,
            t,
            joint: model.joint_names[i].clone(),
            kind,
            value,
            limit,
        },
        phase: ph,
        stretch: None,
    };
    for (i, b) in bounds.iter().enumerate() {
        let acc = -qdot_last[i] * inv_dt;
        if acc.abs() > b.acceleration {
            return Some(violation(
                i,
                t_last + dt,
                LimitKind::Acceleration,
                acc,
                b.acceleration,
            ));
        }
        let a_ratio = acc.abs() * b.inv_acceleration;
        if a_ratio > stats.peak_acceleration.0 {
            stats.peak_acceleration = (a_ratio, i, t_last + dt);
        }
        for (t, jerk) in [
            (t_last + dt, (acc - qddot_last[i]) * inv_dt),
            (t_last + 2.0 * dt, -acc * inv_dt),
        ] {
            let j_ratio = jerk.abs() * b.inv_jerk;
            if let Some(limit) = b.jerk.filter(|_| j_ratio > 1.0) {
                return Some(violation(i, t, LimitKind::Jerk, jerk, limit));
            }
            if j_ratio > stats.peak_jerk.0 {
                stats.peak_jerk = (j_ratio, i, t);
            }
        }
    }
    None
}

fn new_scratch(model: &RobotModel, bounds: Vec<JointBound>) -> Scratch {
    let n = model.dof();
    Scratch {
        ws: Workspace::new(model),
        bounds,
        q: Vec::with_capacity(n),
        qdot: vec![0.0; n],
        qdot_prev: vec![0.0; n],
        qddot_prev: vec![0.0; n],
        demand: Vec::new(),
        waypoints: Vec::new(),
        stats: RunStats::default(),
        first_jerk: None,
    }
}

/// Tracks `path` once as timed; failures come back as a status.
pub fn track<P: CartesianPath + ?Sized>(
    model: &RobotModel,
    q0: &[f64],
    path: &P,
    settings: &TrackSettings,
) -> Result<TrackResult, TrajectoryError> {
    settings.validate()?;
    let mut scratch = new_scratch(model, joint_bounds(model, q0)?);
    let mut traj = Trajectory::default();
    let stop = run_once(model, q0, path, settings, &mut scratch, &mut traj)?;
    let status = stop.map(|s| s.status).unwrap_or(TrackStatus::Ok);
    let summary = summarise(model, path, &traj, &scratch.stats, 1);
    Ok(TrackResult {
        status,
        samples: traj,
        summary,
    })
}

/// Tracks `path`; where a phase is too fast for the joints (a velocity/acceleration bound that
/// the plain step would break, a jerk bound, a tracking error, a jump), stretches that phase and re-tracks,
/// up to `max_time_scaling_iterations` times. `path` keeps the final timing.
pub fn track_with_time_scaling<P: CartesianPath + ?Sized>(
    model: &RobotModel,
    q0: &[f64],
    path: &mut P,
    settings: &TrackSettings,
) -> Result<TrackResult, TrajectoryError> {
    settings.validate()?;
    let mut scratch = new_scratch(model, joint_bounds(model, q0)?);
    let mut traj = Trajectory::default();
    let mut runs = 0u32;
    loop {
        runs += 1;
        let stop = run_once(model, q0, path, settings, &mut scratch, &mut traj)?;
        let mut stretch: Vec<(usize, f64)> = Vec::new();
        let status = match stop {
            None => {
                // Within every limit, but the QP had to hold some steps back: the path as
                // planned was too fast there.
                for (i, d) in scratch.demand.iter().enumerate() {
                    if d.bounded > 0 {
                        stretch.push((i, d.stretch()));
                    }
                }
                TrackStatus::Ok
            }
            Some(Stop {
                status,
                phase,
                stretch: s,
            }) => {
                if let Some(mut f) = s {
                    // A tracking error after QP-bounded steps is the bounds' doing: size the
                    // stretch by what the plain step asked for.
                    let d = scratch.demand[phase];
                    if d.bounded > 0 {
                        f = f.max(d.stretch());
                    }
                    stretch.push((phase, f));
                }
                status
            }
        };
        // Every phase whose jerk broke a limit is slowed in the same round (the run went on
        // past the first to measure them).
        for (i, d) in scratch.demand.iter().enumerate() {
            if d.jerk_excess > 1.0 {
                let f = stretch_for_jerk(d.jerk_excess);
                match stretch.iter_mut().find(|(p, _)| *p == i) {
                    Some((_, g)) => *g = g.max(f),
                    None => stretch.push((i, f)),
                }
            }
        }
        if stretch.is_empty() || runs > settings.max_time_scaling_iterations {
            let summary = summarise(model, path, &traj, &scratch.stats, runs);
            return Ok(TrackResult {
                status,
                samples: traj,
                summary,
            });
        }
        for (i, f) in stretch {
            let p = path.phases()[i];
            let old = (p.end - p.start).max(path.min_phase_duration(i));
            // At least 10 % per round so that iterations make progress; at most 4x at once.
            let f = f.clamp(1.1, 4.0);
            let new = if old > 0.0 {
                old * f
            } else {
                settings.dt * 10.0
            };
            path.set_phase_duration(i, new)?;
        }
    }
}

/// The result of a plan that stopped before tracking (no samples).
pub(crate) fn not_tracked<P: CartesianPath + ?Sized>(
    model: &RobotModel,
    path: &P,
    status: TrackStatus,
    dt: f64,
) -> TrackResult {
    let traj = Trajectory {
        dof: model.dof(),
        dt,
        ..Trajectory::default()
    };
    let summary = summarise(model, path, &traj, &RunStats::default(), 0);
    TrackResult {
        status,
        samples: traj,
        summary,
    }
}

fn summarise<P: CartesianPath + ?Sized>(
    model: &RobotModel,
    path: &P,
    traj: &Trajectory,
    stats: &RunStats,
    runs: u32,
) -> TrackSummary {
    let phases = path.phases();
    let empty = traj.is_empty();
    let at = |(value, k): (f64, usize)| Extreme {
        value,
        t: if empty { 0.0 } else { traj.t[k] },
        phase: (!empty).then(|| traj.phase[k]),
    };
    let named = |(ratio, i, t): (f64, usize, f64)| {
        (!empty).then(|| JointExtreme {
            ratio,
            joint: model.joint_names[i].clone(),
            t,
        })
    };
    let has_jerk_limits = model.limits.iter().any(|l| l.jerk.is_some());
    let mut waypoints = Vec::new();
    for p in phases {
        let k = tick_index(p.end / traj.dt);
        if k < traj.len() {
            waypoints.push(WaypointError {
                phase: p.phase,
                t: traj.t[k],
                position_error: traj.position_error[k],
                orientation_error: traj.orientation_error[k],
            });
        }
    }
    let last = traj.len().checked_sub(1);
    TrackSummary {
        samples: traj.len(),
        duration: last.map(|k| traj.t[k]).unwrap_or(0.0),
        dt: traj.dt,
        runs,
        time_scale: phases
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let min = path.min_phase_duration(i);
                PhaseScale {
                    phase: p.phase,
                    factor: if min > 0.0 {
                        (p.end - p.start) / min
                    } else {
                        1.0
                    },
                }
            })
            .collect(),
        max_position_error: at(stats.max_position_error),
        max_orientation_error: at(stats.max_orientation_error),
        final_position_error: last.map(|k| traj.position_error[k]).unwrap_or(f64::NAN),
        final_orientation_error: last.map(|k| traj.orientation_error[k]).unwrap_or(f64::NAN),
        waypoints,
        min_manipulability: at(stats.min_manipulability),
        min_singular_value: at(stats.min_sigma),
        max_joint_step: stats.max_step,
        peak_velocity: named(stats.peak_velocity),
        peak_acceleration: named(stats.peak_acceleration),
        peak_jerk: named(stats.peak_jerk).filter(|_| has_jerk_limits),
        bounded_steps: stats.bounded,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{jacobian, manipulability, Data};

    #[test]
    fn manipulability_matches_the_kinematics_module() {
        let short = crate::model::BuiltinRobot::find("panda")
            .unwrap()
            .load_chain("panda_link0", "panda_link4")
            .unwrap();
        assert_eq!(short.dof(), 4);
        let models = ["panda", "aubo_i3", "vs6556"].map(|n| RobotModel::builtin(n).unwrap());
        for m in models.iter().chain([&short]) {
            let name = &m.name;
            let mut d = Data::new(m);
            let q: Vec<f64> = m.mid_configuration().iter().map(|v| v + 0.3).collect();
            jacobian(m, &mut d, &q).unwrap();
            let a = manipulability(&d);
            let b = manipulability_of(d.jacobian_columns());
            assert!((a - b).abs() <= 1e-12 * a.max(1.0), "{name}: {a} vs {b}");
        }
    }
}
