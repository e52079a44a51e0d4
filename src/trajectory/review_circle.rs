//! The re-view circle: the camera moves on an arc around a centre point (the object's bbox
//! centre) from its capture pose to a given view pose, its optical axis (cam z) on the centre,
//! quintic in the arc fraction σ.
//!
//! Write offsets from the centre c in the arc's cylinder: height h along the unit axis a and a
//! horizontal part g ⟂ a. With d0 = p_cam(0) − c = h0 a + g0, the end d1 = h1 a + g1, R_a(φ) the
//! rotation by φ about a and Δφ the arc angle:
//!   p_cam(σ) = c + (h0 + σ (h1 − h0)) a + R_a(σ Δφ) ((1 − σ) g0 + σ R_a(−Δφ) g1)
//! which turns about the axis while the height and the horizontal radius move linearly from the
//! start to the end (exactly a circle of changing radius when g1 lies at Δφ from g0; a camera
//! right above the centre, g0 = 0, moves out onto the circle while it turns). The orientation is
//!   R_cam(σ) = L(σ) slerp(E0, E1, σ),  L(σ) = aim(R_a(σ Δφ) R_cam(0), c − p_cam(σ))
//! where aim turns the optical axis onto the direction by the smallest rotation, and E0, E1 are
//! what is left of the start and end orientations after L(0), L(1). A camera that looks at the
//! centre at both ends (E0, E1 rolls about z) looks at it all along; one that looks slightly
//! past it at the start is turned onto it smoothly.
//!
//! The robot tracks the TCP: base_T_tcp = base_T_cam cam_T_tcp, whose twist follows exactly
//! (v_tcp = v_cam + ω × (p_tcp − p_cam)). The camera's angular velocity is the central difference
//! of R_cam in σ (step [`OMEGA_STEP`]).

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
    /// Arc angle (rad, signed).
    pub angle: f64,
    /// The camera pose the arc ends at; `None` turns the start pose about the axis by `angle`
    /// (same height and radius), aimed at the centre.
    pub end: Option<Pose>,
}

/// The timed arc, expressed for the TCP.
#[derive(Debug, Clone, PartialEq)]
pub struct ReviewCirclePath {
    centre: Vector3<f64>,
    axis: Vector3<f64>,
    angle: f64,
    h0: f64,
    h1: f64,
    g0: Vector3<f64>,
    /// R_a(−Δφ) g1.
    g1_back: Vector3<f64>,
    base_R_cam0: UnitQuaternion<f64>,
    /// L(0)⁻¹ R_cam(0) and L(1)⁻¹ R_cam(1).
    e0: UnitQuaternion<f64>,
    e1: UnitQuaternion<f64>,
    misalignment: f64,
    cam_T_tcp: Pose,
    duration: f64,
    min_duration: f64,
    tick: Option<f64>,
    phases: Vec<PhaseSpan>,
    pub limits: CartesianLimits,
}

/// Samples of σ used to bound |dp/dσ| and |d²p/dσ²| of the TCP.
const BOUND_SAMPLES: usize = 256;

/// Step in σ of the central difference that gives the camera's angular velocity.
pub const OMEGA_STEP: f64 = 1e-5;

/// Largest angle between the turned start axis and the direction to the centre anywhere on
/// the arc: beyond it, the smallest aiming rotation comes near its singularity at 180°.
const MAX_AIM_ANGLE: f64 = 0.75 * std::f64::consts::PI;

/// Turns the optical axis of `rotation` onto `dir` by the smallest rotation.
fn aim(rotation: &UnitQuaternion<f64>, dir: &Vector3<f64>) -> Option<UnitQuaternion<f64>> {
    UnitQuaternion::rotation_between(&(rotation * Vector3::z()), dir).map(|r| r * rotation)
}

fn check_inputs(
    base_T_cam0: &Pose,
    tcp_T_cam: &Pose,
    arc: &ReviewArc,
    tick: Option<f64>,
) -> Result<Vector3<f64>, TrajectoryError> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !finite(&crate::spatial::pose_to_xyz_xyzw(base_T_cam0)) {
        return Err(invalid("camera start pose", "is not finite"));
    }
    if !finite(&crate::spatial::pose_to_xyz_xyzw(tcp_T_cam)) {
        return Err(invalid("tcp_T_cam", "is not finite"));
    }
    if let Some(end) = &arc.end {
        if !finite(&crate::spatial::pose_to_xyz_xyzw(end)) {
            return Err(invalid("review arc end pose", "is not finite"));
        }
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
    Ok(arc.axis / axis_norm)
}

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
        let axis = check_inputs(base_T_cam0, tcp_T_cam, arc, tick)?;
        let d0 = base_T_cam0.translation.vector - arc.centre;
        if d0.norm() < 1e-6 {
            return Err(invalid(
                "review arc centre",
                format!(
                    "coincides with the camera position (distance {:e} m)",
                    d0.norm()
                ),
            ));
        }
        let z0 = base_T_cam0.rotation * Vector3::z();
        let misalignment = z0.angle(&-d0);
        if misalignment >= std::f64::consts::FRAC_PI_2 {
            return Err(invalid(
                "review arc centre",
                format!(
                    "is {:.1} deg off the camera's optical axis (behind the image plane); the arc keeps the axis on the centre and cannot start from there",
                    misalignment.to_degrees()
                ),
            ));
        }
        let turn = |phi: f64| UnitQuaternion::from_scaled_axis(axis * phi);
        let split = |d: Vector3<f64>| (d.dot(&axis), d - axis * d.dot(&axis));
        let (h0, g0) = split(d0);
        let (h1, g1) = match &arc.end {
            Some(end) => split(end.translation.vector - arc.centre),
            None => (h0, turn(arc.angle) * g0),
        };
        if (axis * h1 + g1).norm() < 1e-6 {
            return Err(invalid(
                "review arc end pose",
                "coincides with the centre".to_string(),
            ));
        }
        let mut path = ReviewCirclePath {
            centre: arc.centre,
            axis,
            angle: arc.angle,
            h0,
            h1,
            g0,
            g1_back: turn(-arc.angle) * g1,
            base_R_cam0: base_T_cam0.rotation,
            e0: UnitQuaternion::identity(),
            e1: UnitQuaternion::identity(),
            misalignment,
            cam_T_tcp: tcp_T_cam.inverse(),
            duration: 0.0,
            min_duration: 0.0,
            tick,
            phases: Vec::new(),
            limits: *limits,
        };
        let l0 = path.look_at(0.0)?;
        let l1 = path.look_at(1.0)?;
        path.e0 = l0.inverse() * base_T_cam0.rotation;
        path.e1 = match &arc.end {
            Some(end) => l1.inverse() * end.rotation,
            None => UnitQuaternion::identity(),
        };
        path.min_duration = path.shortest_duration()?;
        path.duration = path.min_duration;
        path.retime();
        Ok(path)
    }

    /// Angle (rad) between the start optical axis and the direction to the centre.
    pub fn initial_misalignment(&self) -> f64 {
        self.misalignment
    }

    /// Distance from the camera to the centre at the start (m).
    pub fn start_radius(&self) -> f64 {
        (self.axis * self.h0 + self.g0).norm()
    }

    /// Distance from the camera to the centre at the end (m).
    pub fn end_radius(&self) -> f64 {
        (self.offset(1.0)).norm()
    }

    fn turn(&self, s: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_scaled_axis(self.axis * (s * self.angle))
    }

    /// p_cam(σ) − c.
    #[inline]
    fn offset(&self, s: f64) -> Vector3<f64> {
        let g = self.g0 * (1.0 - s) + self.g1_back * s;
        self.axis * (self.h0 + s * (self.h1 - self.h0)) + self.turn(s) * g
    }

    /// L(σ): the turned start orientation aimed at the centre.
    fn look_at(&self, s: f64) -> Result<UnitQuaternion<f64>, TrajectoryError> {
        let turned = self.turn(s) * self.base_R_cam0;
        let dir = -self.offset(s);
        let angle = (turned * Vector3::z()).angle(&dir);
        match aim(&turned, &dir) {
            Some(l) if angle <= MAX_AIM_ANGLE => Ok(l),
            _ => Err(invalid(
                "review arc end pose",
                format!(
                    "needs the camera turned {:.1} deg from its start direction at σ = {s:.3}, more than the arc allows ({:.0} deg)",
                    angle.to_degrees(),
                    MAX_AIM_ANGLE.to_degrees()
                ),
            )),
        }
    }

    fn rotation_at(&self, s: f64) -> UnitQuaternion<f64> {
        let turned = self.turn(s) * self.base_R_cam0;
        let l = aim(&turned, &-self.offset(s)).unwrap_or(turned);
        let e = self.e0.try_slerp(&self.e1, s, 1e-12).unwrap_or(self.e1);
        l * e
    }

    /// Camera pose, dp_cam/dσ and ω/σ̇ at path fraction σ.
    #[inline]
    fn camera_at(&self, s: f64) -> (Pose, Vector3<f64>, Vector3<f64>) {
        let r = self.turn(s);
        let g = self.g0 * (1.0 - s) + self.g1_back * s;
        let rg = r * g;
        let p = self.centre + self.axis * (self.h0 + s * (self.h1 - self.h0)) + rg;
        let dp = self.axis * (self.h1 - self.h0)
            + self.axis.cross(&rg) * self.angle
            + r * (self.g1_back - self.g0);
        let rot = self.rotation_at(s);
        let h = OMEGA_STEP;
        let w =
            (self.rotation_at(s + h) * self.rotation_at(s - h).inverse()).scaled_axis() / (2.0 * h);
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
    /// the rotation. The maxima over σ are sampled (with a 1 % margin for what falls between
    /// samples); every sample's aiming is checked on the way.
    fn shortest_duration(&self) -> Result<f64, TrajectoryError> {
        let h = 1.0 / BOUND_SAMPLES as f64;
        let (mut m1, mut m2, mut w1, mut w2) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let mut prev: Option<(Vector3<f64>, Vector3<f64>)> = None;
        for i in 0..=BOUND_SAMPLES {
            let s = i as f64 * h;
            self.look_at(s)?;
            let (_, dp, w) = self.tcp_at(s);
            m1 = m1.max(dp.norm());
            w1 = w1.max(w.norm());
            if let Some((p, q)) = prev {
                m2 = m2.max((dp - p).norm() / h);
                w2 = w2.max((w - q).norm() / h);
            }
            prev = Some((dp, w));
        }
        let (m1, m2, w1, w2) = (m1 * 1.01, m2 * 1.01, w1 * 1.01, w2 * 1.01);
        let lim = &self.limits;
        let pv = QUINTIC_PEAK_VELOCITY;
        let pa = QUINTIC_PEAK_ACCELERATION;
        Ok([
            pv * m1 / lim.linear_velocity,
            ((pv * pv * m2 + pa * m1) / lim.linear_acceleration).sqrt(),
            pv * w1 / lim.angular_velocity,
            ((pv * pv * w2 + pa * w1) / lim.angular_acceleration).sqrt(),
        ]
        .into_iter()
        .fold(0.0, f64::max))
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
