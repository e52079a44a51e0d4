//! Solver settings with defaults and `validate()`. Angles in radians, lengths in metres.

use super::CalibrationError;
use serde::{Deserialize, Serialize};

/// Closed-form first estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClosedFormMethod {
    /// Park-Martin rotation (Procrustes on the log of every motion pair, AX = XB), then the
    /// translations of X and Z by linear least squares over all samples.
    ParkMartin,
    /// Shah's robot-world method (AX = ZB): rotations of X and Z from the null space of the
    /// Kronecker system, then the same translation least squares.
    Shah,
}

/// Robust loss on the squared whitened residual `s` of one sample (6 degrees of freedom).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum RobustLoss {
    /// Plain least squares.
    Trivial,
    /// Quadratic up to a whitened residual norm of `k`, linear beyond.
    Huber { k: f64 },
    /// `c² ln(1 + s / c²)`.
    Cauchy { c: f64 },
}

impl RobustLoss {
    /// `(rho(s), rho'(s))`.
    pub fn eval(&self, s: f64) -> (f64, f64) {
        match *self {
            RobustLoss::Trivial => (s, 1.0),
            RobustLoss::Huber { k } => {
                if s <= k * k {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * k * r - k * k, k / r)
                }
            }
            RobustLoss::Cauchy { c } => {
                let c2 = c * c;
                (c2 * (s / c2).ln_1p(), 1.0 / (1.0 + s / c2))
            }
        }
    }
}

/// How the rotation and translation residuals are weighted against each other.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum NoiseModel {
    /// Per-axis standard deviations estimated from the inliers' residuals (median based).
    Estimate,
    /// Known per-axis standard deviations of the camera observation.
    Fixed {
        rotation_rad: f64,
        translation_m: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum UncertaintyMethod {
    None,
    /// Inverse of the final normal equations, scaled by the residual variance factor.
    Covariance,
    /// Refits on `resamples` inlier sets drawn with replacement.
    Bootstrap {
        resamples: usize,
        seed: u64,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutlierSettings {
    pub enabled: bool,
    /// Minimal sets (3 samples) tried; all of them when there are no more than this.
    pub max_hypotheses: usize,
    pub seed: u64,
    /// A sample is rejected when its rotation or translation residual norm exceeds this many
    /// per-axis standard deviations.
    pub threshold_sigma: f64,
    /// Residuals below these are never rejected, however small the estimated noise.
    pub min_rotation_threshold_rad: f64,
    pub min_translation_threshold_m: f64,
    /// The solve fails when fewer than this fraction of the samples are inliers.
    pub min_inlier_fraction: f64,
}

impl Default for OutlierSettings {
    fn default() -> Self {
        OutlierSettings {
            enabled: true,
            max_hypotheses: 1000,
            seed: 0,
            threshold_sigma: 5.0,
            min_rotation_threshold_rad: 1e-3,
            min_translation_threshold_m: 1e-4,
            min_inlier_fraction: 0.5,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefineSettings {
    pub loss: RobustLoss,
    pub noise: NoiseModel,
    pub max_iterations: usize,
    /// Converged when the largest update component (rad or m) is below this.
    pub step_tolerance: f64,
    /// Rounds of refit → re-estimate noise → re-classify every sample.
    pub max_rounds: usize,
}

impl Default for RefineSettings {
    fn default() -> Self {
        RefineSettings {
            loss: RobustLoss::Huber { k: 3.5 },
            noise: NoiseModel::Estimate,
            max_iterations: 100,
            step_tolerance: 1e-12,
            max_rounds: 5,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DegeneracySettings {
    /// Warn when the spread of the motions' rotation axes is below this.
    pub warn_axis_spread_rad: f64,
    /// The solve is reported degenerate (failed) below this.
    pub fail_axis_spread_rad: f64,
}

impl Default for DegeneracySettings {
    fn default() -> Self {
        DegeneracySettings {
            warn_axis_spread_rad: 10f64.to_radians(),
            fail_axis_spread_rad: 2f64.to_radians(),
        }
    }
}

/// Residual levels beyond which a solve is reported inconsistent (failed): the data do not fit
/// one X, typically a wrong mode, inverted `cam_T_target`, millimetres, or most samples bad.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AcceptanceSettings {
    pub max_median_rotation_residual_rad: f64,
    pub max_median_translation_residual_m: f64,
}

impl Default for AcceptanceSettings {
    fn default() -> Self {
        AcceptanceSettings {
            max_median_rotation_residual_rad: 5f64.to_radians(),
            max_median_translation_residual_m: 0.05,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationSettings {
    pub closed_form: ClosedFormMethod,
    pub outliers: OutlierSettings,
    pub refine: RefineSettings,
    pub uncertainty: UncertaintyMethod,
    pub degeneracy: DegeneracySettings,
    pub acceptance: AcceptanceSettings,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        CalibrationSettings {
            closed_form: ClosedFormMethod::ParkMartin,
            outliers: OutlierSettings::default(),
            refine: RefineSettings::default(),
            uncertainty: UncertaintyMethod::Covariance,
            degeneracy: DegeneracySettings::default(),
            acceptance: AcceptanceSettings::default(),
        }
    }
}

impl CalibrationSettings {
    /// Every problem at once, each with its key path.
    pub fn validate(&self) -> Result<(), CalibrationError> {
        let mut p = Vec::new();
        let positive = |p: &mut Vec<String>, key: &str, v: f64| {
            if !(v.is_finite() && v > 0.0) {
                p.push(format!("{key} = {v}: must be finite and > 0"));
            }
        };
        let o = &self.outliers;
        if o.max_hypotheses == 0 {
            p.push("outliers.max_hypotheses = 0: must be at least 1".into());
        }
        positive(&mut p, "outliers.threshold_sigma", o.threshold_sigma);
        positive(
            &mut p,
            "outliers.min_rotation_threshold_rad",
            o.min_rotation_threshold_rad,
        );
        positive(
            &mut p,
            "outliers.min_translation_threshold_m",
            o.min_translation_threshold_m,
        );
        if !(o.min_inlier_fraction > 0.0 && o.min_inlier_fraction <= 1.0) {
            p.push(format!(
                "outliers.min_inlier_fraction = {}: must be in (0, 1]",
                o.min_inlier_fraction
            ));
        }
        let r = &self.refine;
        match r.loss {
            RobustLoss::Trivial => {}
            RobustLoss::Huber { k } => positive(&mut p, "refine.loss.huber.k", k),
            RobustLoss::Cauchy { c } => positive(&mut p, "refine.loss.cauchy.c", c),
        }
        if let NoiseModel::Fixed {
            rotation_rad,
            translation_m,
        } = r.noise
        {
            positive(&mut p, "refine.noise.fixed.rotation_rad", rotation_rad);
            positive(&mut p, "refine.noise.fixed.translation_m", translation_m);
        }
        if r.max_iterations == 0 {
            p.push("refine.max_iterations = 0: must be at least 1".into());
        }
        positive(&mut p, "refine.step_tolerance", r.step_tolerance);
        if r.max_rounds == 0 {
            p.push("refine.max_rounds = 0: must be at least 1".into());
        }
        if let UncertaintyMethod::Bootstrap { resamples, .. } = self.uncertainty {
            if resamples < 2 {
                p.push(format!(
                    "uncertainty.bootstrap.resamples = {resamples}: must be at least 2"
                ));
            }
        }
        let d = &self.degeneracy;
        positive(
            &mut p,
            "degeneracy.warn_axis_spread_rad",
            d.warn_axis_spread_rad,
        );
        positive(
            &mut p,
            "degeneracy.fail_axis_spread_rad",
            d.fail_axis_spread_rad,
        );
        if d.fail_axis_spread_rad > d.warn_axis_spread_rad {
            p.push(format!(
                "degeneracy.fail_axis_spread_rad = {} exceeds degeneracy.warn_axis_spread_rad = {}",
                d.fail_axis_spread_rad, d.warn_axis_spread_rad
            ));
        }
        let a = &self.acceptance;
        positive(
            &mut p,
            "acceptance.max_median_rotation_residual_rad",
            a.max_median_rotation_residual_rad,
        );
        positive(
            &mut p,
            "acceptance.max_median_translation_residual_m",
            a.max_median_translation_residual_m,
        );
        if p.is_empty() {
            Ok(())
        } else {
            Err(CalibrationError::Settings(p))
        }
    }
}
