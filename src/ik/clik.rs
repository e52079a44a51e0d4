//! One CLIK step by damped least squares on a 6×6 Cholesky factor.

use super::dls::{jjt_lower, trace, Ldlt6, Sym6};
use super::{non_negative, positive, IkError, Target};
use crate::kinematics::{jacobian, Data};
use crate::model::RobotModel;
use crate::spatial::quaternion_error;
use nalgebra::{UnitQuaternion, Vector3, Vector6};

#[derive(Debug, Clone, PartialEq)]
pub struct ClikSettings {
    /// Position gain of K (1/s).
    pub gain_position: f64,
    /// Orientation gain of K (1/s), applied to the quaternion error (which is about half the
    /// rotation vector for small errors).
    pub gain_orientation: f64,
    /// Damping reached at an exact singularity (lambda_max).
    pub damping_max: f64,
    /// Smallest singular value below which damping starts (epsilon).
    pub singular_threshold: f64,
    /// Gain of the joint-limit null-space motion for redundant arms (0 turns it off).
    pub nullspace_gain: f64,
    /// When > 0, lambda^2 is further scaled by min(1, |K e| / this)^2: position-level IK uses
    /// it so that damping vanishes as the error does and Newton's quadratic convergence
    /// returns near the solution. 0 (the tracking default) keeps damping a function of the
    /// Jacobian alone.
    pub damping_error_scale: f64,
}

impl Default for ClikSettings {
    fn default() -> Self {
        ClikSettings {
            gain_position: 100.0,
            gain_orientation: 100.0,
            damping_max: 0.05,
            singular_threshold: 0.05,
            nullspace_gain: 1.0,
            damping_error_scale: 0.0,
        }
    }
}

impl ClikSettings {
    pub fn validate(&self) -> Result<(), IkError> {
        non_negative("gain_position", self.gain_position)?;
        non_negative("gain_orientation", self.gain_orientation)?;
        non_negative("damping_max", self.damping_max)?;
        positive("singular_threshold", self.singular_threshold)?;
        non_negative("nullspace_gain", self.nullspace_gain)?;
        non_negative("damping_error_scale", self.damping_error_scale)?;
        Ok(())
    }
}

/// Kinematics data plus solver scratch; reuse it across steps.
#[derive(Debug, Clone)]
pub struct Workspace {
    pub kin: Data,
    /// Warm start of the inverse iteration for the smallest eigenvector of J J^T.
    pub(crate) min_dir: Vector6<f64>,
    /// Factor of the damped J J^T, reused across steps so that nothing is copied or zeroed.
    factor: Ldlt6,
}

impl Workspace {
    pub fn new(model: &RobotModel) -> Workspace {
        Workspace {
            kin: Data::new(model),
            min_dir: Vector6::repeat(1.0 / 6f64.sqrt()),
            factor: Ldlt6::ZERO,
        }
    }

    /// Forgets the warm start carried between steps.
    pub fn reset(&mut self) {
        self.min_dir = Vector6::repeat(1.0 / 6f64.sqrt());
    }
}

/// What one step saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClikStepInfo {
    pub position_error: Vector3<f64>,
    /// Quaternion orientation error e_o of Eq. (6).
    pub orientation_error: Vector3<f64>,
    /// Estimate of the Jacobian's smallest singular value.
    pub sigma_min: f64,
    /// Damping lambda used (0 away from singularities).
    pub damping: f64,
}

/// Estimate of sqrt(lambda_min(A)) by inverse iteration warm-started from the last direction,
/// with `factor` = A + shift I. The Rayleigh quotient is never below lambda_min, so a poorly
/// converged estimate errs towards less damping, and the warm start makes two iterations enough
/// along a smooth path.
#[inline]
fn smallest_sigma(factor: &Ldlt6, shift: f64, dir: &mut Vector6<f64>) -> f64 {
    // Two solves y1 = M^-1 x, y2 = M^-1 y1 with one normalisation at the end (scaling commutes
    // with the solves). Since M y2 = y1, y2^T A y2 = y2.y1 - shift |y2|^2: the Rayleigh
    // quotient needs no product with A.
    let y1 = factor.solve(&(*dir).into());
    let y2 = factor.solve(&y1);
    let n2: f64 = y2.iter().map(|v| v * v).sum();
    if !(n2.is_finite() && n2 > 0.0) {
        return 0.0;
    }
    let inv_n = 1.0 / n2.sqrt();
    *dir = Vector6::from(y2.map(|v| v * inv_n));
    let y2_y1: f64 = y2.iter().zip(&y1).map(|(a, b)| a * b).sum();
    (y2_y1 / n2 - shift).max(0.0).sqrt()
}

/// Solves (J J^T + lambda^2 I) y = `rhs` with lambda^2 = lambda_max^2 (1 - (sigma/eps)^2) only
/// when sigma < eps, factoring into `factor`; returns (y, sigma, lambda). `None` only on
/// non-finite input. `b` is the task vector v_d + K e (its norm scales lambda when
/// `damping_error_scale` > 0).
#[inline]
pub(crate) fn dls_solve(
    a: &Sym6,
    settings: &ClikSettings,
    b: &[f64; 6],
    rhs: &[f64; 6],
    dir: &mut Vector6<f64>,
    factor: &mut Ldlt6,
) -> Option<([f64; 6], f64, f64)> {
    // A tiny regularisation keeps the factorisation defined at exact singularities.
    let tiny = 1e-12 * (1.0 + trace(a));
    let eps = settings.singular_threshold;
    let sigma = if factor.factor(a, tiny) {
        // Solved before sigma is known: when no damping is needed (the usual case) this solve
        // runs alongside the inverse iteration instead of after it; otherwise it is dropped.
        let y = factor.solve(rhs);
        let sigma = smallest_sigma(factor, tiny, dir);
        if sigma >= eps {
            return Some((y, sigma, 0.0));
        }
        sigma
    } else {
        0.0
    };
    let ratio = (sigma / eps).min(1.0);
    let error_factor = if settings.damping_error_scale > 0.0 {
        let error_norm = b.iter().map(|v| v * v).sum::<f64>().sqrt();
        let r = (error_norm / settings.damping_error_scale).min(1.0);
        r * r
    } else {
        1.0
    };
    let lambda2 =
        (settings.damping_max * settings.damping_max * (1.0 - ratio * ratio) * error_factor)
            .max(tiny);
    // A + lambda^2 I with lambda^2 > 0 is positive definite: this fails only on non-finite input.
    factor
        .factor(a, lambda2)
        .then(|| (factor.solve(rhs), sigma, lambda2.sqrt()))
}

/// One CLIK step: writes qdot_r = J^+ (v_d + K e) [+ (I - J^+ J) qdot_0] into `qdot`.
/// `q_orientation` is the current TCP orientation's quaternion, computed here. On an error
/// `qdot` holds no meaningful value.
#[inline]
pub fn clik_step(
    model: &RobotModel,
    ws: &mut Workspace,
    q: &[f64],
    target: &Target,
    settings: &ClikSettings,
    qdot: &mut [f64],
) -> Result<ClikStepInfo, IkError> {
    if qdot.len() != model.dof() {
        return Err(IkError::WrongLength {
            what: "qdot",
            expected: model.dof(),
            got: qdot.len(),
        });
    }
    jacobian(model, &mut ws.kin, q)?;
    let tcp = ws.kin.base_T_tcp_rt();
    let e_p = target.position - tcp.t;
    let current =
        UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(tcp.r));
    let e_o = quaternion_error(&current, &target.orientation);
    let lin = target.linear_velocity + e_p * settings.gain_position;
    let ang = target.angular_velocity + e_o * settings.gain_orientation;
    let b = [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z];

    let jac = &ws.kin.jac;
    let a = jjt_lower(jac);
    // The right-hand side does not depend on the factorisation: it comes first so that it runs
    // in the shadow of the factorisation's divisions.
    let mut rhs = b;
    if model.dof() > 6 && settings.nullspace_gain > 0.0 {
        // qdot_0 = -k0 grad w, w = 1/(2n) sum ((q_i - mid_i) / range_i)^2: pushes joints to
        // mid-range without disturbing the task. J^+ b + (I - J^+ J) qdot_0 is computed as
        // qdot_0 + J^T A^-1 (b - J qdot_0): one solve instead of two. qdot holds qdot_0 first.
        let n = model.dof() as f64;
        let k0 = -settings.nullspace_gain;
        for ((qd, &qi), l) in qdot.iter_mut().zip(q).zip(&model.limits) {
            let range = l.upper - l.lower;
            // 0 < range <= MAX (finite) also means both limits are finite, so mid = (lower +
            // upper) / 2.
            *qd = if range > 0.0 && range <= f64::MAX {
                k0 * (qi - 0.5 * (l.lower + l.upper)) / (n * range * range)
            } else {
                0.0
            };
        }
        for (col, &g) in jac.iter().zip(qdot.iter()) {
            for (r, c) in rhs.iter_mut().zip(col.iter()) {
                *r -= c * g;
            }
        }
    } else {
        qdot.fill(0.0);
    }
    let (y, sigma, damping) = dls_solve(&a, settings, &b, &rhs, &mut ws.min_dir, &mut ws.factor)
        .ok_or(IkError::NonFinite { what: "Jacobian" })?;
    let y = Vector6::from(y);
    for (qd, col) in qdot.iter_mut().zip(jac) {
        *qd += col.dot(&y);
    }
    Ok(ClikStepInfo {
        position_error: e_p,
        orientation_error: e_o,
        sigma_min: sigma,
        damping,
    })
}
