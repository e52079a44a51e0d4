//! The calibration pipeline and its report: X and the target pose, per-sample residuals,
//! rejected samples, uncertainty of X, degeneracy of the motion set, warnings, and the result
//! as JSON and as a TOML snippet for the cell config.

use super::closed_form::robot_world;
use super::outliers::{self, classify, diagnose};
use super::refine::{
    noise_sigma, refine, residual, Hessian, RefineResult, RefineStatus, Residual, Sigma,
};
use super::{CalibrationSettings, Mode, NoiseModel, Problem, Sample, UncertaintyMethod};
use crate::spatial::{pose_to_rows, quat_to_xyzw, Pose};
use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolveStatus {
    Converged,
    /// The refinement stopped at its iteration limit.
    MaxIterations,
    /// Fewer samples survived outlier rejection than `min_inlier_fraction` allows.
    TooFewInliers,
    /// The motions' rotation axes are (near) parallel: X is not determined.
    Degenerate,
    /// The residuals are far beyond any camera's error: the data do not fit one X.
    Inconsistent,
}

impl SolveStatus {
    pub fn name(self) -> &'static str {
        match self {
            SolveStatus::Converged => "converged",
            SolveStatus::MaxIterations => "max_iterations",
            SolveStatus::TooFewInliers => "too_few_inliers",
            SolveStatus::Degenerate => "degenerate",
            SolveStatus::Inconsistent => "inconsistent",
        }
    }

    pub fn success(self) -> bool {
        self == SolveStatus::Converged
    }
}

/// Residual of one sample against the final X and target: measured versus predicted
/// `cam_T_target`, in the camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleResidual {
    pub rotation_rad: f64,
    pub translation_m: f64,
    pub inlier: bool,
    pub residual: Residual,
}

/// Uncertainty of X as a 6×6 covariance of the perturbation `t ← t + v`, `R ← exp(ω) R`,
/// order `vx vy vz wx wy wz`, in X's parent frame (flange or base), in m and rad.
#[derive(Debug, Clone, PartialEq)]
pub struct Uncertainty {
    /// "covariance" or "bootstrap".
    pub method: &'static str,
    pub frame: &'static str,
    pub covariance: SMatrix<f64, 6, 6>,
    /// Standard deviations; `None` along a direction the data cannot observe.
    pub translation_std_m: [Option<f64>; 3],
    pub rotation_std_rad: [Option<f64>; 3],
    /// Directions `[vx vy vz wx wy wz]` (unit) in which the data do not determine X at all;
    /// the covariance is a pseudo-inverse that leaves them out.
    pub unobservable: Vec<nalgebra::Vector6<f64>>,
    pub resamples: usize,
}

/// The motions' rotation axes are too close to parallel.
#[derive(Debug, Clone, PartialEq)]
pub struct Degeneracy {
    /// The common rotation axis (unit), in `frame`.
    pub axis: Vector3<f64>,
    pub frame: &'static str,
    pub axis_spread_rad: f64,
}

#[derive(Debug, Clone)]
pub struct CalibrationReport {
    pub mode: Mode,
    pub status: SolveStatus,
    /// `flange_T_cam` (eye in hand) or `base_T_cam` (eye to hand).
    pub X: Pose,
    /// `base_T_target` (eye in hand) or `flange_T_target` (eye to hand).
    pub target: Pose,
    /// The closed-form estimate on the inliers, before refinement.
    pub closed_form_X: Pose,
    pub residuals: Vec<SampleResidual>,
    pub rejected: Vec<usize>,
    /// Per-axis noise sigmas used to weight rotation against translation.
    pub noise: Sigma,
    pub uncertainty: Option<Uncertainty>,
    /// Spread of the rotation axes of the inlier motions (see [`axis_spread`]).
    pub axis_spread_rad: f64,
    pub degeneracy: Option<Degeneracy>,
    pub warnings: Vec<String>,
    pub iterations: usize,
    pub rounds: usize,
    pub hypotheses: usize,
}

/// Spread of the rotation axes of the motions `P_j⁻¹ P_i` (i < j) and their dominant axis.
///
/// With `q_v = sin(θ/2) u` the vector part of each motion's quaternion (small rotations count
/// little), `S = Σ q_v q_vᵀ` has eigenvalues `λ1 ≥ λ2 ≥ λ3`; the spread is
/// `2 atan(sqrt(λ2 / λ1))`, which is the angle between the axes for two motions of equal size,
/// and 0 when all axes are parallel. The axis is in the frame of the motions, X's parent frame.
pub fn axis_spread(P: &[Pose]) -> (f64, Vector3<f64>) {
    let mut s = Matrix3::zeros();
    for i in 0..P.len() {
        for j in i + 1..P.len() {
            let mut q = (P[j].inverse() * P[i]).rotation;
            if q.w < 0.0 {
                q = UnitQuaternion::new_unchecked(-q.into_inner());
            }
            let v = q.imag();
            s += v * v.transpose();
        }
    }
    let eig = s.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let (l1, l2) = (
        eig.eigenvalues[order[0]],
        eig.eigenvalues[order[1]].max(0.0),
    );
    let mut axis: Vector3<f64> = eig.eigenvectors.column(order[0]).into_owned();
    // A deterministic sign: largest component positive.
    if axis[axis.iamax()] < 0.0 {
        axis = -axis;
    }
    if l1 <= 0.0 {
        return (0.0, Vector3::z());
    }
    (2.0 * (l2 / l1).sqrt().atan(), axis)
}

fn residuals_of(problem: &Problem, X: &Pose, Z: &Pose) -> Vec<Residual> {
    problem
        .P
        .iter()
        .zip(&problem.B)
        .map(|(p, b)| residual(p, b, X, Z))
        .collect()
}

fn covariance_uncertainty(r: &RefineResult, n_inliers: usize, frame: &'static str) -> Uncertainty {
    let h: Hessian = r.normal_matrix;
    let eig = h.symmetric_eigen();
    let max = eig.eigenvalues.max().max(0.0);
    let m = 6 * n_inliers;
    let variance_factor = if m > 12 {
        r.weighted_chi2 / (m - 12) as f64
    } else {
        1.0
    };
    let mut cov = SMatrix::<f64, 12, 12>::zeros();
    let mut unobservable = [false; 12];
    let mut directions = Vec::new();
    for k in 0..12 {
        let v = eig.eigenvectors.column(k);
        if eig.eigenvalues[k] > max * 1e-12 && max > 0.0 {
            cov += v * v.transpose() / eig.eigenvalues[k];
        } else {
            for (j, u) in unobservable.iter_mut().enumerate() {
                *u |= v[j] * v[j] > 1e-6;
            }
            let x_part: nalgebra::Vector6<f64> = v.fixed_rows::<6>(0).into_owned();
            if x_part.norm() > 1e-3 {
                let mut d = x_part.normalize();
                if d[d.iamax()] < 0.0 {
                    d = -d;
                }
                directions.push(d);
            }
        }
    }
    let cov_x: SMatrix<f64, 6, 6> = (cov.fixed_view::<6, 6>(0, 0) * variance_factor).into_owned();
    let std = |j: usize| (!unobservable[j]).then(|| cov_x[(j, j)].max(0.0).sqrt());
    Uncertainty {
        method: "covariance",
        frame,
        covariance: cov_x,
        translation_std_m: [std(0), std(1), std(2)],
        rotation_std_rad: [std(3), std(4), std(5)],
        unobservable: directions,
        resamples: 0,
    }
}

#[allow(clippy::too_many_arguments)]
fn bootstrap_uncertainty(
    problem: &Problem,
    inliers: &[usize],
    X: &Pose,
    Z: &Pose,
    sigma: &Sigma,
    settings: &CalibrationSettings,
    resamples: usize,
    seed: u64,
    frame: &'static str,
) -> Uncertainty {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = inliers.len();
    let mut deltas = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        let idx: Vec<usize> = (0..m).map(|_| inliers[rng.random_range(0..m)]).collect();
        let sub = problem.subset(&idx);
        let r = refine(&sub.P, &sub.B, X, Z, sigma, &settings.refine);
        let v = r.X.translation.vector - X.translation.vector;
        let w = (r.X.rotation * X.rotation.inverse()).scaled_axis();
        deltas.push(nalgebra::Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z));
    }
    let mean = deltas.iter().sum::<nalgebra::Vector6<f64>>() / resamples as f64;
    let mut cov = SMatrix::<f64, 6, 6>::zeros();
    for d in &deltas {
        cov += (d - mean) * (d - mean).transpose();
    }
    cov /= (resamples - 1) as f64;
    let std = |j: usize| Some(cov[(j, j)].max(0.0).sqrt());
    Uncertainty {
        method: "bootstrap",
        frame,
        covariance: cov,
        translation_std_m: [std(0), std(1), std(2)],
        rotation_std_rad: [std(3), std(4), std(5)],
        unobservable: Vec::new(),
        resamples,
    }
}

fn input_warnings(samples: &[Sample]) -> Vec<String> {
    let mut w = Vec::new();
    let behind: Vec<usize> = samples
        .iter()
        .enumerate()
        .filter(|(_, s)| s.cam_T_target.translation.z <= 0.0)
        .map(|(i, _)| i)
        .collect();
    if !behind.is_empty() {
        w.push(format!(
            "samples {behind:?}: the target origin is behind the camera (z <= 0 in cam_T_target); \
             is cam_T_target inverted (target_T_cam)?"
        ));
    }
    let far = samples
        .iter()
        .map(|s| {
            s.base_T_flange
                .translation
                .vector
                .norm()
                .max(s.cam_T_target.translation.vector.norm())
        })
        .fold(0.0, f64::max);
    if far > 5.0 {
        w.push(format!(
            "a translation of {far:.1} m appears in the input: translations must be in metres, not millimetres"
        ));
    }
    w
}

/// Bounds the ratio of the first noise estimate to 0.05..5 m/rad (cameras have about 0.2).
/// The closed form fits rotations from rotations alone, so its rotation residuals can be
/// near zero while the translations carry all the misfit (motions about one axis leave the
/// rotation about it to the translations): whitening with that ratio would freeze the
/// rotation that the translations need to move.
fn bound_first_ratio(sigma: Sigma) -> Sigma {
    let (lo, hi) = (0.05, 5.0);
    let ratio = sigma.translation_m / sigma.rotation_rad;
    if ratio > hi {
        Sigma {
            rotation_rad: sigma.translation_m / hi,
            ..sigma
        }
    } else if ratio < lo {
        Sigma {
            translation_m: sigma.rotation_rad * lo,
            ..sigma
        }
    } else {
        sigma
    }
}

/// Runs the whole pipeline; inputs are already validated by [`super::calibrate`].
pub(crate) fn solve(
    samples: &[Sample],
    mode: Mode,
    settings: &CalibrationSettings,
) -> CalibrationReport {
    let problem = Problem::new(samples, mode);
    let n = problem.len();
    let frame = mode.x_parent_frame();
    let mut warnings = input_warnings(samples);
    let (mut inliers, hypotheses) = if settings.outliers.enabled {
        let s = outliers::search(&problem, &settings.outliers);
        (s.inliers, s.hypotheses)
    } else {
        ((0..n).collect(), 0)
    };
    let min_inliers = ((settings.outliers.min_inlier_fraction * n as f64).ceil() as usize).max(3);
    // With fewer than three inliers nothing can be fitted to them; fit everything instead so
    // the report still shows residuals.
    let fit_set: Vec<usize> = if inliers.len() >= 3 {
        inliers.clone()
    } else {
        (0..n).collect()
    };
    let sub = problem.subset(&fit_set);
    let (mut X, mut Z) = robot_world(&sub.P, &sub.B, settings.closed_form);
    let closed_form_X = X;

    let mut last: Option<(RefineResult, Sigma)> = None;
    let mut iterations = 0;
    let mut rounds = 0;
    if inliers.len() >= 3 {
        for round in 0..settings.refine.max_rounds {
            rounds = round + 1;
            let sub = problem.subset(&inliers);
            // The first round's inliers come from the minimal-set search and may hold moderate
            // outliers, so its noise estimate is median based; later rounds' are screened.
            let mut sigma = noise_sigma(
                &settings.refine.noise,
                &residuals_of(&sub, &X, &Z),
                round > 0,
            );
            if round == 0 && settings.refine.noise == NoiseModel::Estimate {
                sigma = bound_first_ratio(sigma);
            }
            let r = refine(&sub.P, &sub.B, &X, &Z, &sigma, &settings.refine);
            iterations += r.iterations;
            X = r.X;
            Z = r.Z;
            last = Some((r, sigma));
            // Noise re-estimated on the refined fit, then every sample re-classified with it.
            let refined_sigma =
                noise_sigma(&settings.refine.noise, &residuals_of(&sub, &X, &Z), true);
            let next = if settings.outliers.enabled {
                classify(
                    &residuals_of(&problem, &X, &Z),
                    &refined_sigma,
                    &settings.outliers,
                )
            } else {
                inliers.clone()
            };
            let sigma_stable = (refined_sigma.rotation_rad / sigma.rotation_rad - 1.0).abs() < 0.05
                && (refined_sigma.translation_m / sigma.translation_m - 1.0).abs() < 0.05;
            if next.len() < 3 || (next == inliers && sigma_stable) {
                break;
            }
            inliers = next;
        }
    }

    let all_residuals = residuals_of(&problem, &X, &Z);
    let residuals: Vec<SampleResidual> = all_residuals
        .iter()
        .enumerate()
        .map(|(i, r)| SampleResidual {
            rotation_rad: r.rotation.norm(),
            translation_m: r.translation.norm(),
            inlier: inliers.contains(&i),
            residual: *r,
        })
        .collect();
    let rejected: Vec<usize> = (0..n).filter(|i| !inliers.contains(i)).collect();
    for &i in &rejected {
        let r = &residuals[i];
        let why = diagnose(&problem.P[i], &problem.B[i], &X, &Z)
            .map(|d| format!(" ({d})"))
            .unwrap_or_default();
        warnings.push(format!(
            "sample {i} rejected: rotation residual {:.2}°, translation residual {:.1} mm{why}",
            r.rotation_rad.to_degrees(),
            r.translation_m * 1e3
        ));
    }

    let fit = problem.subset(if inliers.len() >= 3 {
        &inliers
    } else {
        &fit_set
    });
    let (spread, axis) = axis_spread(&fit.P);
    let mut degeneracy = None;
    if spread < settings.degeneracy.warn_axis_spread_rad {
        warnings.push(format!(
            "the motions' rotation axes are nearly parallel (spread {:.2}° < {:.1}°), all close to the \
             {frame}-frame axis [{:.3}, {:.3}, {:.3}]: the translation of X along this axis cannot be \
             observed, and its rotation about the axis only through the robot's translations; add \
             poses that rotate about other axes",
            spread.to_degrees(),
            settings.degeneracy.warn_axis_spread_rad.to_degrees(),
            axis.x,
            axis.y,
            axis.z
        ));
        degeneracy = Some(Degeneracy {
            axis,
            frame,
            axis_spread_rad: spread,
        });
    }
    let max_motion = (0..fit.len())
        .flat_map(|i| (i + 1..fit.len()).map(move |j| (i, j)))
        .map(|(i, j)| (fit.P[j].inverse() * fit.P[i]).rotation.angle())
        .fold(0.0, f64::max);
    if max_motion < 10f64.to_radians() {
        warnings.push(format!(
            "the largest rotation between two robot poses is {:.1}°; rotations of 30° or more give a \
             much better conditioned calibration",
            max_motion.to_degrees()
        ));
    }

    let inlier_rot: Vec<f64> = residuals
        .iter()
        .filter(|r| r.inlier)
        .map(|r| r.rotation_rad)
        .collect();
    let inlier_tra: Vec<f64> = residuals
        .iter()
        .filter(|r| r.inlier)
        .map(|r| r.translation_m)
        .collect();
    let med_rot = super::refine::median(&mut inlier_rot.clone());
    let med_tra = super::refine::median(&mut inlier_tra.clone());
    if med_rot > 2f64.to_radians() || med_tra > 0.02 {
        warnings.push(format!(
            "large residuals (median {:.2}°, {:.1} mm): check the mode ({}), that cam_T_target maps \
             target points into the camera frame (not its inverse), and that translations are in metres",
            med_rot.to_degrees(),
            med_tra * 1e3,
            mode.name()
        ));
    }

    let mut status = SolveStatus::Converged;
    if let Some((r, _)) = &last {
        if r.status == RefineStatus::MaxIterations {
            status = SolveStatus::MaxIterations;
            warnings.push(format!(
                "the refinement stopped at its iteration limit ({})",
                settings.refine.max_iterations
            ));
        }
    }
    if med_rot > settings.acceptance.max_median_rotation_residual_rad
        || med_tra > settings.acceptance.max_median_translation_residual_m
    {
        status = SolveStatus::Inconsistent;
    }
    if spread < settings.degeneracy.fail_axis_spread_rad {
        status = SolveStatus::Degenerate;
    }
    if inliers.len() < min_inliers {
        status = SolveStatus::TooFewInliers;
        warnings.push(format!(
            "only {} of {n} samples are inliers; at least {min_inliers} are required",
            inliers.len()
        ));
    }

    let (noise, uncertainty) = match &last {
        None => (
            Sigma {
                rotation_rad: f64::NAN,
                translation_m: f64::NAN,
            },
            None,
        ),
        Some((r, sigma)) => {
            let u = match settings.uncertainty {
                UncertaintyMethod::None => None,
                UncertaintyMethod::Covariance => {
                    Some(covariance_uncertainty(r, inliers.len(), frame))
                }
                UncertaintyMethod::Bootstrap { resamples, seed } => Some(bootstrap_uncertainty(
                    &problem, &inliers, &X, &Z, sigma, settings, resamples, seed, frame,
                )),
            };
            (*sigma, u)
        }
    };

    CalibrationReport {
        mode,
        status,
        X,
        target: Z,
        closed_form_X,
        residuals,
        rejected,
        noise,
        uncertainty,
        axis_spread_rad: spread,
        degeneracy,
        warnings,
        iterations,
        rounds,
        hypotheses,
    }
}

/// `{ position = [...], quaternion_xyzw = [...] }` with round-trip precision.
fn inline_pose(p: &Pose) -> String {
    let t = p.translation.vector;
    let mut q = p.rotation;
    if q.w < 0.0 {
        q = UnitQuaternion::new_unchecked(-q.into_inner());
    }
    let q = quat_to_xyzw(&q);
    format!(
        "{{ position = [{:?}, {:?}, {:?}], quaternion_xyzw = [{:?}, {:?}, {:?}, {:?}] }}",
        t.x, t.y, t.z, q[0], q[1], q[2], q[3]
    )
}

fn stats(values: &[f64], inlier: &[bool], scale: f64) -> Value {
    let mut inl: Vec<f64> = values
        .iter()
        .zip(inlier)
        .filter(|(_, &k)| k)
        .map(|(v, _)| v * scale)
        .collect();
    let rms = if inl.is_empty() {
        0.0
    } else {
        (inl.iter().map(|v| v * v).sum::<f64>() / inl.len() as f64).sqrt()
    };
    let max = inl.iter().copied().fold(0.0, f64::max);
    let med = super::refine::median(&mut inl);
    json!({"per_sample": values.iter().map(|v| v * scale).collect::<Vec<_>>(),
           "rms": rms, "median": med, "max": max})
}

fn opt(values: &[Option<f64>; 3], scale: f64) -> Value {
    json!(values
        .iter()
        .map(|v| v.map(|x| x * scale))
        .collect::<Vec<_>>())
}

impl CalibrationReport {
    pub fn n_inliers(&self) -> usize {
        self.residuals.iter().filter(|r| r.inlier).count()
    }

    /// The result to paste into a cell config.
    pub fn toml_snippet(&self) -> String {
        let rms = |f: fn(&SampleResidual) -> f64| {
            let v: Vec<f64> = self.residuals.iter().filter(|r| r.inlier).map(f).collect();
            (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
        };
        let mut s = format!(
            "# pickcell calibrate solve: {}, {}, {} of {} samples used, residual rms {:.3} deg / {:.3} mm\n",
            self.mode.name(),
            self.status.name(),
            self.n_inliers(),
            self.residuals.len(),
            rms(|r| r.rotation_rad).to_degrees(),
            rms(|r| r.translation_m) * 1e3
        );
        if self.mode == Mode::EyeToHand {
            s.push_str(&format!(
                "# flange_T_target = {}\n",
                inline_pose(&self.target)
            ));
        } else {
            s.push_str(&format!(
                "# base_T_target = {}\n",
                inline_pose(&self.target)
            ));
        }
        s.push_str("[camera]\n");
        s.push_str(&format!(
            "{} = {}\n",
            self.mode.x_name(),
            inline_pose(&self.X)
        ));
        s
    }

    /// The `calibrate solve` output object.
    pub fn to_json(&self) -> Value {
        let inlier: Vec<bool> = self.residuals.iter().map(|r| r.inlier).collect();
        let rot: Vec<f64> = self.residuals.iter().map(|r| r.rotation_rad).collect();
        let tra: Vec<f64> = self.residuals.iter().map(|r| r.translation_m).collect();
        let uncertainty = self.uncertainty.as_ref().map(|u| {
            let cov: Vec<Vec<f64>> = (0..6).map(|r| u.covariance.row(r).iter().copied().collect()).collect();
            json!({"method": u.method, "frame": u.frame, "resamples": u.resamples,
                   "translation_std_mm": opt(&u.translation_std_m, 1e3),
                   "rotation_std_deg": opt(&u.rotation_std_rad, 180.0 / std::f64::consts::PI),
                   "covariance": cov,
                   "unobservable": u.unobservable.iter().map(|d| d.iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>()})
        });
        let degeneracy = self.degeneracy.as_ref().map(|d| {
            json!({"axis": [d.axis.x, d.axis.y, d.axis.z], "frame": d.frame,
                   "axis_spread_deg": d.axis_spread_rad.to_degrees()})
        });
        let finite = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
        json!({
            "mode": self.mode.name(),
            "status": self.status.name(),
            "success": self.status.success(),
            "X_name": self.mode.x_name(),
            "X": pose_to_rows(&self.X),
            "target_name": self.mode.target_name(),
            "target": pose_to_rows(&self.target),
            "rotation_residual_deg": stats(&rot, &inlier, 180.0 / std::f64::consts::PI),
            "translation_residual_mm": stats(&tra, &inlier, 1e3),
            "rejected": self.rejected,
            "warnings": self.warnings,
            "uncertainty": uncertainty,
            "degeneracy": degeneracy,
            "axis_spread_deg": self.axis_spread_rad.to_degrees(),
            "noise_sigma": {"rotation_deg": finite(self.noise.rotation_rad.to_degrees()),
                            "translation_mm": finite(self.noise.translation_m * 1e3)},
            "n_samples": self.residuals.len(),
            "n_inliers": self.n_inliers(),
            "iterations": self.iterations,
            "toml": self.toml_snippet(),
        })
    }
}
