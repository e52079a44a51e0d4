//! The re-view circle: the camera moves on an arc around a centre point (the object's bbox
//! centre) so that its optical axis (cam z) stays on the centre, quintic in the arc angle.
//!
//! With d0 = p_cam(0) − c, R_a(φ) the rotation by φ about the arc axis a, σ(t) the normalised
//! quintic and k = r1 / r0 the ratio of end to start distance from the centre:
//!   p_cam(σ) = c + (1 + σ (k − 1)) R_a(σ Δφ) d0
//!   R_cam(σ) = R_a(σ Δφ) exp(σ b) R_cam(0)
//! where exp(b) is the smallest rotation taking the start optical axis onto the direction to the
//! centre. A camera that looks at the centre at the start (b = 0) keeps looking at it all along
//! (rotating the camera and its offset to c together); one that looks slightly past it is turned
//! onto it smoothly, and looks at it exactly from the end of the arc. Changing the distance
//! moves the camera along its line of sight, which keeps the centre on the axis too.
//!
//! The robot tracks the TCP: base_T_tcp = base_T_cam cam_T_tcp, whose twist follows exactly
//! (v_tcp = v_cam + ω × (p_tcp − p_cam)).

use super::time_law::{quintic_normalised, QUINTIC_PEAK_ACCELERATION, QUINTIC_PEAK_VELOCITY};
use super::{
    invalid, ticks_for, CartesianLimits, CartesianPath, PathPoint, Phase, PhaseSpan,
    TrajectoryError,
};
use crate::spatial::Pose;
use nalgebra::{Translation3, UnitQuaternion, Vector3};

/// One re-view move (base axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReviewArc {
    /// The point the camera keeps looking at (m).
    pub centre: Vector3<f64>,
    /// Axis of the arc through the centre (normalised here; must not be zero). The camera turns
    /// by `angle` about it, right-handed.
    pub axis: Vector3<f64>,
    /// Arc angle step (rad, signed).
    pub angle: f64,
    /// Distance from the camera to the centre at the end of the arc (m); `None` keeps the start
    /// distance.
    pub radius: Option<f64>,
}

/// The timed arc, expressed for the TCP.
#[derive(Debug, Clone, PartialEq)]
pub struct ReviewCirclePath {
    centre: Vector3<f64>,
    axis: Vector3<f64>,
    angle: f64,
    d0: Vector3<f64>,
    ratio: f64,
    /// Rotation vector b of the initial re-aiming.
    aim: Vector3<f64>,
    base_R_cam0: UnitQuaternion<f64>,
    cam_T_tcp: Pose,
    duration: f64,
    min_duration: f64,
    tick: Option<f64>,
    phases: Vec<PhaseSpan>,
    pub limits: CartesianLimits,
}

/// Samples of σ used to bound |dp/dσ| and |d²p/dσ²| of the TCP.
const BOUND_SAMPLES: usize = 256;

impl ReviewCirclePath {
    /// The arc from the camera pose `base_T_cam0`, for a camera mounted at `tcp_T_cam`, timed by
    /// `limits` (applied to the TCP). `tick`: round the duration up to whole controller ticks.
    pub fn new(
        base_T_cam0: &Pose,
        tcp_T_cam: &Pose,
        arc: &ReviewArc,
        limits: &CartesianLimits,
        tick: Option<f64>,
    ) -> Result<ReviewCirclePath, TrajectoryError> {
        limits.validate("review limits")?;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(&crate::spatial::pose_to_xyz_xyzw(base_T_cam0)) {
            return Err(invalid("camera start pose", "is not finite"));
        }
        if !finite(&crate::spatial::pose_to_xyz_xyzw(tcp_T_cam)) {
            return Err(invalid("tcp_T_cam", "is not finite"));
        }
        if !finite(arc.centre.as_slice()) {
            return Err(invalid(
                "review arc centre",
                format!("is not finite: {:?}", arc.centre),
            ));
        }
        let axis_norm = arc.axis.norm();
        if !(axis_norm.is_finite() && axis_norm > 1e-9) {
            return Err(invalid(
                "review arc axis",
                format!("must be a finite non-zero vector, got {:?}", arc.axis),
            ));
        }
        if !arc.angle.is_finite() {
            return Err(invalid(
                "review arc angle",
                format!("must be finite, got {}", arc.angle),
            ));
        }
        if let Some(t) = tick {
            if !(t.is_finite() && t > 0.0) {
                return Err(invalid(
                    "tick",
                    format!("must be a positive finite period, got {t}"),
                ));
            }
        }
        let axis = arc.axis / axis_norm;
        let d0 = base_T_cam0.translation.vector - arc.centre;
        let r0 = d0.norm();
        if r0 < 1e-6 {
            return Err(invalid(
                "review arc centre",
                format!("coincides with the camera position (distance {r0:e} m)"),
            ));
        }
        let r1 = arc.radius.unwrap_or(r0);
        if !(r1.is_finite() && r1 > 0.0) {
            return Err(invalid(
                "review arc radius",
                format!("must be a positive finite distance, got {r1}"),
            ));
        }
        let z0 = base_T_cam0.rotation * Vector3::z();
        let to_centre = -d0 / r0;
        let misalignment = z0.angle(&to_centre);
        if misalignment >= std::f64::consts::FRAC_PI_2 {
            return Err(invalid(
                "review arc centre",
                format!(
                    "is {:.1} deg off the camera's optical axis (behind the image plane); the arc keeps the axis on the centre and cannot start from there",
                    misalignment.to_degrees()
                ),
            ));
        }
        let aim = UnitQuaternion::rotation_between(&z0, &to_centre)
            .map(|q| q.scaled_axis())
            .unwrap_or_else(Vector3::zeros);
        let mut path = ReviewCirclePath {
            centre: arc.centre,
            axis,
            angle: arc.angle,
            d0,
            ratio: r1 / r0,
            aim,
            base_R_cam0: base_T_cam0.rotation,
            cam_T_tcp: tcp_T_cam.inverse(),
            duration: 0.0,
            min_duration: 0.0,
            tick,
            phases: Vec::new(),
            limits: *limits,
        };
        path.min_duration = path.shortest_duration();
        path.duration = path.min_duration;
        path.retime();
        Ok(path)
    }

    /// Angle (rad) between the start optical axis and the direction to the centre.
    pub fn initial_misalignment(&self) -> f64 {
        self.aim.norm()
    }

    pub fn start_radius(&self) -> f64 {
        self.d0.norm()
    }

    pub fn end_radius(&self) -> f64 {
        self.d0.norm() * self.ratio
    }

    /// Camera pose, dp_cam/dσ and ω/σ̇ at path fraction σ.
    #[inline]
    fn camera_at(&self, s: f64) -> (Pose, Vector3<f64>, Vector3<f64>) {
        let r_a = UnitQuaternion::from_scaled_axis(self.axis * (s * self.angle));
        let rd = r_a * self.d0;
        let rho = 1.0 + s * (self.ratio - 1.0);
        let p = self.centre + rd * rho;
        let dp = rd * (self.ratio - 1.0) + self.axis.cross(&rd) * (rho * self.angle);
        let rot = r_a * UnitQuaternion::from_scaled_axis(self.aim * s) * self.base_R_cam0;
        let w = self.axis * self.angle + r_a * self.aim;
        (Pose::from_parts(Translation3::from(p), rot), dp, w)
    }

    /// Camera pose at time t.
    pub fn camera_pose_at(&self, t: f64) -> Pose {
        self.camera_at(self.fraction(t).0).0
    }

    /// TCP pose, dp_tcp/dσ and ω/σ̇ at σ.
    #[inline]
    fn tcp_at(&self, s: f64) -> (Pose, Vector3<f64>, Vector3<f64>) {
        let (cam, dp, w) = self.camera_at(s);
        let tcp = cam * self.cam_T_tcp;
        let lever = tcp.translation.vector - cam.translation.vector;
        (tcp, dp + w.cross(&lever), w)
    }

    fn fraction(&self, t: f64) -> (f64, f64) {
        if self.duration > 0.0 {
            let inv = 1.0 / self.duration;
            let (s, ds, _) = quintic_normalised(t * inv);
            (s, ds * inv)
        } else {
            (1.0, 0.0)
        }
    }

    /// With p̈ = p'' σ̇² + p' σ̈, σ̇ <= 15/(8T) and |σ̈| <= 10/(√3 T²):
    /// T >= 15 max|p'| / (8 v) and T² >= ((15/8)² max|p''| + 10/√3 max|p'|) / a, and the same for
    /// the rotation, where |dω/dσ| = |Δφ| |a × b| exactly. The maxima over σ are sampled (with a
    /// 1 % margin for what falls between samples).
    fn shortest_duration(&self) -> f64 {
        let h = 1.0 / BOUND_SAMPLES as f64;
        let mut m1 = 0.0f64;
        let mut m2 = 0.0f64;
        let mut w1 = 0.0f64;
        let mut prev: Option<Vector3<f64>> = None;
        for i in 0..=BOUND_SAMPLES {
            let (_, dp, w) = self.tcp_at(i as f64 * h);
            m1 = m1.max(dp.norm());
            w1 = w1.max(w.norm());
            if let Some(p) = prev {
                m2 = m2.max((dp - p).norm() / h);
            }
            prev = Some(dp);
        }
        let (m1, m2, w1) = (m1 * 1.01, m2 * 1.01, w1 * 1.01);
        let w2 = self.angle.abs() * self.axis.cross(&self.aim).norm();
        let lim = &self.limits;
        let pv = QUINTIC_PEAK_VELOCITY;
        let pa = QUINTIC_PEAK_ACCELERATION;
        [
            pv * m1 / lim.linear_velocity,
            ((pv * pv * m2 + pa * m1) / lim.linear_acceleration).sqrt(),
            pv * w1 / lim.angular_velocity,
            ((pv * pv * w2 + pa * w1) / lim.angular_acceleration).sqrt(),
        ]
        .into_iter()
        .fold(0.0, f64::max)
    }

    fn retime(&mut self) {
        if let Some(tick) = self.tick {
            self.duration = ticks_for(self.duration, tick) as f64 * tick;
        }
        self.phases = vec![PhaseSpan {
            phase: Phase::ReviewArc,
            start: 0.0,
            end: self.duration,
        }];
    }
}

impl CartesianPath for ReviewCirclePath {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn phases(&self) -> &[PhaseSpan] {
        &self.phases
    }

    #[inline]
    fn point_at(&self, t: f64) -> (PathPoint, usize) {
        let (s, ds) = self.fraction(t);
        let (pose, dp, w) = self.tcp_at(s);
        (
            PathPoint {
                pose,
                linear_velocity: dp * ds,
                angular_velocity: w * ds,
                speed_ratio: ds * self.duration / QUINTIC_PEAK_VELOCITY,
            },
            0,
        )
    }

    fn min_phase_duration(&self, _i: usize) -> f64 {
        self.min_duration
    }

    fn set_phase_duration(&mut self, i: usize, duration: f64) -> Result<(), TrajectoryError> {
        if i != 0 {
            return Err(invalid(
                "phase index",
                format!("{i} is out of range (the arc has one phase)"),
            ));
        }
        if !(duration.is_finite() && duration >= self.min_duration * (1.0 - 1e-12)) {
            return Err(invalid(
                "duration of phase review_arc",
                format!(
                    "{duration} s is below the {} s its limits allow",
                    self.min_duration
                ),
            ));
        }
        self.duration = duration;
        self.retime();
        Ok(())
    }
}
