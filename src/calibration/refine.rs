//! Robust Levenberg-Marquardt refinement of X and Z on SE(3) over all (inlier) samples.
//!
//! The residual of sample i compares the measured `cam_T_target` with the predicted
//! `X⁻¹ P_i⁻¹ Z`, in the camera frame: `r_t = t_meas - t_pred` (m) and
//! `r_R = log(R_meas R_predᵀ)` (rad). Each is divided by its per-axis noise sigma, so the
//! squared norm `s_i` of the whitened 6-vector is chi-square with 6 degrees of freedom for an
//! inlier, and the cost is `½ Σ rho(s_i)`. Perturbations are `t ← t + v` and `R ← exp(ω) R` on
//! both X and Z, so (v, ω) of X are in X's parent frame (flange or base). The Jacobians are
//! analytic (checked against central differences in the tests).

use super::{NoiseModel, RefineSettings};
use crate::spatial::{skew, Pose};
use nalgebra::{Matrix3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3};

pub type Params = SVector<f64, 12>;
pub type Hessian = SMatrix<f64, 12, 12>;
type Jac = SMatrix<f64, 6, 12>;

/// Smallest noise sigma used for whitening, so noise-free data stays well scaled.
const MIN_SIGMA: f64 = 1e-9;
/// Median of the chi distribution with 3 degrees of freedom: `median |r| = 1.5382 σ`.
const CHI3_MEDIAN: f64 = 1.538_172;

/// Per-axis noise sigmas of the camera observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sigma {
    pub rotation_rad: f64,
    pub translation_m: f64,
}

/// Residual of one sample in the camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residual {
    pub translation: Vector3<f64>,
    pub rotation: Vector3<f64>,
}

/// Inverse of the right Jacobian of SO(3): `log(exp(a) exp(b)) ≈ a + Jr⁻¹(a) b`.
fn right_jacobian_inverse(a: &Vector3<f64>) -> Matrix3<f64> {
    let theta = a.norm();
    let s = skew(a);
    let coeff = if theta < 1e-6 {
        1.0 / 12.0
    } else {
        1.0 / (theta * theta) - (1.0 + theta.cos()) / (2.0 * theta * theta.sin())
    };
    Matrix3::identity() + 0.5 * s + coeff * s * s
}

/// Residual of the measurement `B` (cam_T_target) given `P`, X and Z.
pub fn residual(P: &Pose, B: &Pose, X: &Pose, Z: &Pose) -> Residual {
    let predicted = X.inverse() * P.inverse() * Z;
    Residual {
        translation: B.translation.vector - predicted.translation.vector,
        rotation: (B.rotation * predicted.rotation.inverse()).scaled_axis(),
    }
}

fn residual_and_jacobian(P: &Pose, B: &Pose, X: &Pose, Z: &Pose) -> (Residual, Jac) {
    let r = residual(P, B, X, Z);
    let q = P.inverse();
    let w = q * Z;
    let rxt = X.rotation.inverse().to_rotation_matrix().into_inner();
    let rq = q.rotation.to_rotation_matrix().into_inner();
    let d = w.translation.vector - X.translation.vector;
    let jr_inv = right_jacobian_inverse(&r.rotation);
    let mut j = Jac::zeros();
    // Rows 0..3 translation residual, 3..6 rotation; columns v_X, ω_X, v_Z, ω_Z.
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&rxt);
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-rxt * skew(&d)));
    j.fixed_view_mut::<3, 3>(0, 6).copy_from(&(-rxt * rq));
    j.fixed_view_mut::<3, 3>(3, 3).copy_from(&(jr_inv * rxt));
    j.fixed_view_mut::<3, 3>(3, 9)
        .copy_from(&(-jr_inv * rxt * rq));
    (r, j)
}

/// `(X, Z)` moved by the 12-vector `[v_X, ω_X, v_Z, ω_Z]`.
pub fn retract(X: &Pose, Z: &Pose, delta: &Params) -> (Pose, Pose) {
    let step = |p: &Pose, off: usize| {
        let v = Vector3::new(delta[off], delta[off + 1], delta[off + 2]);
        let w = Vector3::new(delta[off + 3], delta[off + 4], delta[off + 5]);
        let mut rot = UnitQuaternion::from_scaled_axis(w) * p.rotation;
        rot.renormalize();
        Pose::from_parts(Translation3::from(p.translation.vector + v), rot)
    };
    (step(X, 0), step(Z, 6))
}

fn whitened(r: &Residual, sigma: &Sigma) -> SVector<f64, 6> {
    let (st, sr) = (sigma.translation_m, sigma.rotation_rad);
    SVector::<f64, 6>::new(
        r.translation.x / st,
        r.translation.y / st,
        r.translation.z / st,
        r.rotation.x / sr,
        r.rotation.y / sr,
        r.rotation.z / sr,
    )
}

/// Noise sigmas from residual norms (median based, robust to a minority of outliers), with a
/// small-sample correction for the 12 fitted parameters.
pub fn estimate_sigma(residuals: &[Residual]) -> Sigma {
    let n = residuals.len();
    let mut rot: Vec<f64> = residuals.iter().map(|r| r.rotation.norm()).collect();
    let mut tra: Vec<f64> = residuals.iter().map(|r| r.translation.norm()).collect();
    let m = 6.0 * n as f64;
    let dof = if m > 12.0 {
        (m / (m - 12.0)).sqrt()
    } else {
        1.0
    };
    Sigma {
        rotation_rad: (median(&mut rot) / CHI3_MEDIAN * dof).max(MIN_SIGMA),
        translation_m: (median(&mut tra) / CHI3_MEDIAN * dof).max(MIN_SIGMA),
    }
}

/// Noise sigmas from the root mean square of screened inlier residuals: more efficient than
/// the median once gross outliers are gone. The 12 parameters are split evenly between the
/// rotation and the translation residuals.
pub fn estimate_sigma_rms(residuals: &[Residual]) -> Sigma {
    let dof = (3 * residuals.len()).saturating_sub(6).max(1) as f64;
    let rot: f64 = residuals.iter().map(|r| r.rotation.norm_squared()).sum();
    let tra: f64 = residuals.iter().map(|r| r.translation.norm_squared()).sum();
    Sigma {
        rotation_rad: (rot / dof).sqrt().max(MIN_SIGMA),
        translation_m: (tra / dof).sqrt().max(MIN_SIGMA),
    }
}

/// The sigmas to whiten with: fixed by the settings, or estimated from `residuals` by the
/// median (`screened = false`, robust to a minority of outliers) or the root mean square
/// (`screened = true`, after outlier rejection).
pub fn noise_sigma(model: &NoiseModel, residuals: &[Residual], screened: bool) -> Sigma {
    match *model {
        NoiseModel::Estimate if screened => estimate_sigma_rms(residuals),
        NoiseModel::Estimate => estimate_sigma(residuals),
        NoiseModel::Fixed {
            rotation_rad,
            translation_m,
        } => Sigma {
            rotation_rad,
            translation_m,
        },
    }
}

pub(crate) fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefineStatus {
    Converged,
    MaxIterations,
}

#[derive(Debug, Clone)]
pub struct RefineResult {
    pub X: Pose,
    pub Z: Pose,
    pub status: RefineStatus,
    pub iterations: usize,
    /// `½ Σ rho(s_i)` at the solution.
    pub cost: f64,
    /// `Σ w_i s_i`, the weighted sum of squared whitened residuals at the solution.
    pub weighted_chi2: f64,
    /// Weighted Gauss-Newton normal matrix `Σ w_i J_iᵀ J_i` (whitened) at the solution.
    pub normal_matrix: Hessian,
    /// Robust weight `rho'(s_i)` of each refined sample at the solution.
    pub weights: Vec<f64>,
}

struct Linearisation {
    cost: f64,
    chi2: f64,
    h: Hessian,
    g: Params,
    weights: Vec<f64>,
}

fn cost_only(P: &[Pose], B: &[Pose], X: &Pose, Z: &Pose, sigma: &Sigma, s: &RefineSettings) -> f64 {
    P.iter()
        .zip(B)
        .map(|(p, b)| {
            0.5 * s
                .loss
                .eval(whitened(&residual(p, b, X, Z), sigma).norm_squared())
                .0
        })
        .sum()
}

fn linearise(
    P: &[Pose],
    B: &[Pose],
    X: &Pose,
    Z: &Pose,
    sigma: &Sigma,
    s: &RefineSettings,
) -> Linearisation {
    let mut lin = Linearisation {
        cost: 0.0,
        chi2: 0.0,
        h: Hessian::zeros(),
        g: Params::zeros(),
        weights: Vec::with_capacity(P.len()),
    };
    let scale = SVector::<f64, 6>::new(
        1.0 / sigma.translation_m,
        1.0 / sigma.translation_m,
        1.0 / sigma.translation_m,
        1.0 / sigma.rotation_rad,
        1.0 / sigma.rotation_rad,
        1.0 / sigma.rotation_rad,
    );
    for (p, b) in P.iter().zip(B) {
        let (r, mut j) = residual_and_jacobian(p, b, X, Z);
        for row in 0..6 {
            j.row_mut(row).scale_mut(scale[row]);
        }
        let rw = whitened(&r, sigma);
        let sq = rw.norm_squared();
        let (rho, w) = s.loss.eval(sq);
        lin.cost += 0.5 * rho;
        lin.chi2 += w * sq;
        lin.h += w * j.transpose() * j;
        lin.g += w * j.transpose() * rw;
        lin.weights.push(w);
    }
    lin
}

/// Refines `(X0, Z0)` over the samples `(P, B)` with fixed noise sigmas.
pub fn refine(
    P: &[Pose],
    B: &[Pose],
    X0: &Pose,
    Z0: &Pose,
    sigma: &Sigma,
    settings: &RefineSettings,
) -> RefineResult {
    let (mut X, mut Z) = (*X0, *Z0);
    let mut lin = linearise(P, B, &X, &Z, sigma, settings);
    let mut lambda = 1e-6;
    let mut status = RefineStatus::MaxIterations;
    let mut iterations = 0;
    while iterations < settings.max_iterations {
        iterations += 1;
        let diag_max = lin.h.diagonal().max().max(1e-300);
        let mut accepted = None;
        while lambda < 1e10 {
            let mut damped = lin.h;
            for k in 0..12 {
                damped[(k, k)] += lambda * (lin.h[(k, k)] + 1e-12 * diag_max);
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = -chol.solve(&lin.g);
            let (Xn, Zn) = retract(&X, &Z, &delta);
            let cost = cost_only(P, B, &Xn, &Zn, sigma, settings);
            if cost <= lin.cost {
                accepted = Some((Xn, Zn, delta));
                lambda = (lambda * 0.1).max(1e-12);
                break;
            }
            lambda *= 10.0;
        }
        let Some((Xn, Zn, delta)) = accepted else {
            // No step lowers the cost: we are at the minimum to rounding.
            status = RefineStatus::Converged;
            break;
        };
        X = Xn;
        Z = Zn;
        lin = linearise(P, B, &X, &Z, sigma, settings);
        if delta.amax() < settings.step_tolerance || lin.cost == 0.0 {
            status = RefineStatus::Converged;
            break;
        }
    }
    RefineResult {
        X,
        Z,
        status,
        iterations,
        cost: lin.cost,
        weighted_chi2: lin.chi2,
        normal_matrix: lin.h,
        weights: lin.weights,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;

    fn pose(t: [f64; 3], r: [f64; 3]) -> Pose {
        Isometry3::new(Vector3::from(t), Vector3::from(r))
    }

    #[test]
    fn analytic_jacobian_matches_central_differences() {
        let p = pose([0.4, 0.1, 0.5], [0.3, -0.2, 0.8]);
        let b = pose([0.02, -0.05, 0.45], [2.9, 0.1, 0.4]);
        let x = pose([0.05, -0.02, 0.1], [0.1, -0.3, 1.2]);
        let z = pose([0.6, 0.1, -0.2], [3.0, 0.2, -0.1]);
        let (_, j) = residual_and_jacobian(&p, &b, &x, &z);
        let h = 1e-6;
        let as_vec = |r: Residual| {
            SVector::<f64, 6>::new(
                r.translation.x,
                r.translation.y,
                r.translation.z,
                r.rotation.x,
                r.rotation.y,
                r.rotation.z,
            )
        };
        for k in 0..12 {
            let mut d = Params::zeros();
            d[k] = h;
            let (xp, zp) = retract(&x, &z, &d);
            let (xm, zm) = retract(&x, &z, &(-d));
            let num = (as_vec(residual(&p, &b, &xp, &zp)) - as_vec(residual(&p, &b, &xm, &zm)))
                / (2.0 * h);
            let err = (num - j.column(k)).amax();
            assert!(
                err < 1e-7,
                "column {k}: numeric {num} analytic {}",
                j.column(k)
            );
        }
    }
}
