//! The grasp path of seed 001, Eq. (4), and what follows the grasp.
//!
//! Positions: p0 (view) → p_a = p_g − d z_g (approach) → p_g (grasp), each a straight line with
//! the quintic time law. The orientation goes from the view orientation to R_g by shortest-arc
//! slerp with the same normalised law, so it reaches R_g at the approach point (t_a), and is
//! held to t_f. After the grasp the TCP backs out along the approach axis (lift), then moves to
//! a place pose or back to the view pose.
//!
//! Every segment moves position and orientation with one normalised law σ(t), so the desired
//! twist is exact: v = Δp σ̇ and ω = θ n σ̇ (base axes), with θ n the rotation vector of the
//! segment.

use super::time_law::quintic_normalised;
use super::time_law::{min_duration_unchecked, QUINTIC_PEAK_ACCELERATION, QUINTIC_PEAK_VELOCITY};
use super::{
    invalid, ticks_for, CartesianLimits, CartesianPath, PathPoint, Phase, PhaseSpan,
    TrajectoryError,
};
use crate::spatial::{Pose, Se3Path};
use nalgebra::{Translation3, Vector3};

/// What the TCP does after the lift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AfterLift {
    /// The motion ends at the lift pose.
    Stop,
    /// Back to the given view pose (phase `to_view`).
    ToView(Pose),
    /// To the given place pose (phase `to_place`).
    ToPlace(Pose),
}

/// Geometry and limits of a grasp path.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspPathSpec {
    /// d of p_a = p_g − d z_g (m, > 0).
    pub approach_distance: f64,
    /// How far the TCP backs out after the grasp (m, >= 0; 0 skips it).
    pub lift_distance: f64,
    /// Direction of the lift (base frame, unit): `None` backs out along the approach axis (what
    /// fingers around a part need); a suction cup can lift straight up instead, so that a tilted
    /// part does not drag along a wall it leans on.
    pub lift_direction: Option<Vector3<f64>>,
    /// Limits of the fast segments (view → approach, after-lift move).
    pub far: CartesianLimits,
    /// Limits of the slow segments near the object (approach → grasp, lift).
    pub near: CartesianLimits,
    /// Time at the approach point (s); derived from `far` when `None`.
    pub t_a: Option<f64>,
    /// Time at the grasp (s); derived from `near` when `None`.
    pub t_f: Option<f64>,
    /// When given (the controller period), every segment duration is rounded up to a whole
    /// number of ticks so that phase boundaries fall on samples.
    pub tick: Option<f64>,
}

impl GraspPathSpec {
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        let mut problems = self.far.problems("far");
        problems.extend(self.near.problems("near"));
        let mut check = |key: &str, ok: bool, reason: String| {
            if !ok {
                problems.push(super::SettingProblem {
                    key: key.to_string(),
                    reason,
                });
            }
        };
        let d = self.approach_distance;
        check(
            "approach_distance",
            d.is_finite() && d > 0.0,
            format!("must be a positive finite distance (m), got {d}"),
        );
        let l = self.lift_distance;
        check(
            "lift_distance",
            l.is_finite() && l >= 0.0,
            format!("must be a finite distance >= 0 (m), got {l}"),
        );
        if let Some(u) = self.lift_direction {
            check(
                "lift_direction",
                u.iter().all(|v| v.is_finite()) && (u.norm() - 1.0).abs() < 1e-6,
                format!("must be a unit vector, got {:?}", [u.x, u.y, u.z]),
            );
        }
        for (key, v) in [("t_a", self.t_a), ("t_f", self.t_f)] {
            if let Some(v) = v {
                check(
                    key,
                    v.is_finite() && v > 0.0,
                    format!("must be a positive finite time (s), got {v}"),
                );
            }
        }
        if let (Some(a), Some(f)) = (self.t_a, self.t_f) {
            check("t_f", f > a, format!("must be after t_a = {a} s, got {f}"));
        }
        if let Some(tick) = self.tick {
            check(
                "tick",
                tick.is_finite() && tick > 0.0,
                format!("must be a positive finite period (s), got {tick}"),
            );
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(TrajectoryError::InvalidSettings(problems))
        }
    }
}

/// A straight SE(3) segment driven by the normalised quintic over [start, start + duration].
#[derive(Debug, Clone, Copy)]
pub struct LinearSegment {
    pub phase: Phase,
    pub path: Se3Path,
    pub limits: CartesianLimits,
    pub start: f64,
    pub duration: f64,
    /// Shortest duration under `limits`.
    pub min_duration: f64,
}

impl LinearSegment {
    fn new(phase: Phase, from: &Pose, to: &Pose, limits: CartesianLimits) -> LinearSegment {
        let path = Se3Path::new(*from, *to);
        let min_duration = linear_min_duration(&path, &limits);
        LinearSegment {
            phase,
            path,
            limits,
            start: 0.0,
            duration: min_duration,
            min_duration,
        }
    }

    pub fn end(&self) -> f64 {
        self.start + self.duration
    }

    /// Desired pose and twist at absolute time t (held outside the segment).
    #[inline]
    pub fn point_at(&self, t: f64) -> PathPoint {
        let (s, ds) = if self.duration > 0.0 {
            let inv = 1.0 / self.duration;
            let (s, ds, _) = quintic_normalised((t - self.start) * inv);
            (s, ds * inv)
        } else {
            (1.0, 0.0)
        };
        let (v, w) = self.path.twist(ds);
        PathPoint {
            pose: self.path.at(s),
            linear_velocity: v,
            angular_velocity: w,
            speed_ratio: ds * self.duration / QUINTIC_PEAK_VELOCITY,
        }
    }

    /// Which limit sets the shortest duration, for messages.
    fn binding_limit(&self) -> String {
        let l = self.path.length_translation();
        let a = self.path.angle();
        let lim = &self.limits;
        let candidates = [
            (
                QUINTIC_PEAK_VELOCITY * l / lim.linear_velocity,
                format!("linear velocity {} m/s over {l:.4} m", lim.linear_velocity),
            ),
            (
                (QUINTIC_PEAK_ACCELERATION * l / lim.linear_acceleration).sqrt(),
                format!(
                    "linear acceleration {} m/s^2 over {l:.4} m",
                    lim.linear_acceleration
                ),
            ),
            (
                QUINTIC_PEAK_VELOCITY * a / lim.angular_velocity,
                format!(
                    "angular velocity {} rad/s over {a:.4} rad",
                    lim.angular_velocity
                ),
            ),
            (
                (QUINTIC_PEAK_ACCELERATION * a / lim.angular_acceleration).sqrt(),
                format!(
                    "angular acceleration {} rad/s^2 over {a:.4} rad",
                    lim.angular_acceleration
                ),
            ),
        ];
        candidates
            .into_iter()
            .max_by(|x, y| x.0.total_cmp(&y.0))
            .map(|c| c.1)
            .unwrap_or_default()
    }
}

/// Shortest duration of a straight segment: translation and rotation share one law, so the
/// slower of the two sets it.
fn linear_min_duration(path: &Se3Path, lim: &CartesianLimits) -> f64 {
    min_duration_unchecked(
        path.length_translation(),
        lim.linear_velocity,
        lim.linear_acceleration,
    )
    .max(min_duration_unchecked(
        path.angle(),
        lim.angular_velocity,
        lim.angular_acceleration,
    ))
}

/// The timed grasp path (Eq. 4 plus lift and the after-lift move).
#[derive(Debug, Clone)]
pub struct GraspPath {
    segments: Vec<LinearSegment>,
    phases: Vec<PhaseSpan>,
    tick: Option<f64>,
    pub base_T_view: Pose,
    pub base_T_approach: Pose,
    pub base_T_grasp: Pose,
    pub base_T_lift: Pose,
}

impl GraspPath {
    /// Builds the path from the view pose (where the TCP is at t = 0) to the grasp pose, whose z
    /// axis is the approach direction into the object.
    pub fn new(
        base_T_view: &Pose,
        base_T_grasp: &Pose,
        after: &AfterLift,
        spec: &GraspPathSpec,
    ) -> Result<GraspPath, TrajectoryError> {
        spec.validate()?;
        check_pose("view pose", base_T_view)?;
        check_pose("grasp pose", base_T_grasp)?;
        let z_g: Vector3<f64> = base_T_grasp.rotation * Vector3::z();
        let p_g = base_T_grasp.translation.vector;
        let base_T_approach = Pose::from_parts(
            Translation3::from(p_g - z_g * spec.approach_distance),
            base_T_grasp.rotation,
        );
        let lift_dir = spec.lift_direction.unwrap_or(-z_g);
        let base_T_lift = Pose::from_parts(
            Translation3::from(p_g + lift_dir * spec.lift_distance),
            base_T_grasp.rotation,
        );
        let mut segments = vec![
            LinearSegment::new(
                Phase::ViewToApproach,
                base_T_view,
                &base_T_approach,
                spec.far,
            ),
            LinearSegment::new(
                Phase::ApproachToGrasp,
                &base_T_approach,
                base_T_grasp,
                spec.near,
            ),
            LinearSegment::new(Phase::Lift, base_T_grasp, &base_T_lift, spec.near),
        ];
        match after {
            AfterLift::Stop => {}
            AfterLift::ToView(p) => {
                check_pose("view pose (after lift)", p)?;
                segments.push(LinearSegment::new(Phase::ToView, &base_T_lift, p, spec.far));
            }
            AfterLift::ToPlace(p) => {
                check_pose("place pose", p)?;
                segments.push(LinearSegment::new(
                    Phase::ToPlace,
                    &base_T_lift,
                    p,
                    spec.far,
                ));
            }
        }
        if let Some(t_a) = spec.t_a {
            let seg = &segments[0];
            if t_a < seg.min_duration * (1.0 - 1e-12) {
                return Err(TrajectoryError::ExplicitTimeTooShort {
                    name: "t_a",
                    given: t_a,
                    minimum: seg.min_duration,
                    segment: "far (view_to_approach)",
                    limited_by: seg.binding_limit(),
                });
            }
        }
        let mut path = GraspPath {
            segments,
            phases: Vec::new(),
            tick: spec.tick,
            base_T_view: *base_T_view,
            base_T_approach,
            base_T_grasp: *base_T_grasp,
            base_T_lift,
        };
        if let Some(t_a) = spec.t_a {
            path.segments[0].duration = t_a;
        }
        path.retime();
        if let Some(t_f) = spec.t_f {
            let t_a = path.t_a();
            let seg = &path.segments[1];
            let near = t_f - t_a;
            if near.is_nan() || near <= 0.0 || near < seg.min_duration * (1.0 - 1e-12) {
                return Err(TrajectoryError::ExplicitTimeTooShort {
                    name: "t_f",
                    given: t_f,
                    minimum: t_a + seg.min_duration,
                    segment: "near (approach_to_grasp)",
                    limited_by: format!("{}, after t_a = {t_a} s", seg.binding_limit()),
                });
            }
            path.segments[1].duration = near;
            path.retime();
        }
        Ok(path)
    }

    /// Rounds durations to ticks and lays the segments end to end.
    fn retime(&mut self) {
        match self.tick {
            Some(tick) => {
                // Starts from integer tick counts, so that t_k = k * dt hits them exactly.
                let mut ticks = 0u64;
                for seg in &mut self.segments {
                    let n = ticks_for(seg.duration, tick);
                    seg.start = ticks as f64 * tick;
                    ticks += n;
                    seg.duration = ticks as f64 * tick - seg.start;
                }
            }
            None => {
                let mut t = 0.0;
                for seg in &mut self.segments {
                    seg.start = t;
                    t += seg.duration;
                }
            }
        }
        self.phases = self
            .segments
            .iter()
            .map(|s| PhaseSpan {
                phase: s.phase,
                start: s.start,
                end: s.end(),
            })
            .collect();
    }

    pub fn segments(&self) -> &[LinearSegment] {
        &self.segments
    }

    /// Time at the approach point.
    pub fn t_a(&self) -> f64 {
        self.segments[0].end()
    }

    /// Time at the grasp (end of the near segment).
    pub fn t_f(&self) -> f64 {
        self.segments[1].end()
    }
}

fn check_pose(what: &str, p: &Pose) -> Result<(), TrajectoryError> {
    let v = crate::spatial::pose_to_xyz_xyzw(p);
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(invalid(what, format!("is not finite: {v:?}")))
    }
}

impl CartesianPath for GraspPath {
    fn duration(&self) -> f64 {
        self.segments.last().map(|s| s.end()).unwrap_or(0.0)
    }

    fn phases(&self) -> &[PhaseSpan] {
        &self.phases
    }

    #[inline]
    fn point_at(&self, t: f64) -> (PathPoint, usize) {
        let last = self.segments.len() - 1;
        let i = self
            .segments
            .iter()
            .position(|s| t < s.end())
            .unwrap_or(last);
        (self.segments[i].point_at(t), i)
    }

    fn min_phase_duration(&self, i: usize) -> f64 {
        self.segments.get(i).map(|s| s.min_duration).unwrap_or(0.0)
    }

    fn set_phase_duration(&mut self, i: usize, duration: f64) -> Result<(), TrajectoryError> {
        let n = self.segments.len();
        let seg = self.segments.get_mut(i).ok_or_else(|| {
            invalid(
                "phase index",
                format!("{i} is out of range (the path has {n} phases)"),
            )
        })?;
        if !(duration.is_finite() && duration >= seg.min_duration * (1.0 - 1e-12)) {
            return Err(invalid(
                format!("duration of phase {}", seg.phase),
                format!(
                    "{duration} s is below the {} s its limits allow",
                    seg.min_duration
                ),
            ));
        }
        seg.duration = duration;
        self.retime();
        Ok(())
    }
}
