//! Hand-eye calibration: `flange_T_cam` (eye in hand) or `base_T_cam` (eye to hand) from
//! pairs of robot poses and camera observations of a calibration target.
//!
//! Both modes are one problem, `P_i X B_i = Z` for every sample i, with `B_i = cam_T_target`:
//! - eye in hand: `P_i = base_T_flange`, `X = flange_T_cam`, `Z = base_T_target`;
//! - eye to hand: `P_i = flange_T_base`, `X = base_T_cam`, `Z = flange_T_target`.
//!
//! The pipeline ([`calibrate`]) is: seeded outlier search over minimal sample sets
//! ([`outliers`]), a closed-form estimate over all motion pairs ([`closed_form`]), a robust
//! Levenberg-Marquardt refinement of X and Z over all samples ([`refine`]), then the report
//! ([`report`]): residuals, uncertainty of X, degeneracy and a TOML snippet. [`synthetic`]
//! generates seeded data sets with known truth, noise, outliers and degenerate motions.

pub mod closed_form;
mod data;
pub mod outliers;
pub mod refine;
pub mod report;
mod settings;
pub mod synthetic;

pub use data::{parse_dataset, Dataset, InputProblem};
pub use report::{CalibrationReport, Degeneracy, SampleResidual, SolveStatus, Uncertainty};
pub use settings::{
    AcceptanceSettings, CalibrationSettings, ClosedFormMethod, DegeneracySettings, NoiseModel,
    OutlierSettings, RefineSettings, RobustLoss, UncertaintyMethod,
};

use crate::spatial::Pose;
use serde::{Deserialize, Serialize};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CalibrationError {
    #[error("need at least 3 samples (two independent motions), got {0}")]
    TooFewSamples(usize),
    #[error("sample {index}: {field} has a non-finite value")]
    NotFinite { index: usize, field: &'static str },
    #[error("invalid input:\n  {}", .0.iter().map(|p| p.to_string()).collect::<Vec<_>>().join("\n  "))]
    Input(Vec<InputProblem>),
    #[error("invalid calibration settings:\n  {}", .0.join("\n  "))]
    Settings(Vec<String>),
    #[error("mode '{0}' is not one of eye_in_hand, eye_to_hand")]
    UnknownMode(String),
}

/// Where the camera is mounted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Camera on the flange, target fixed in the base frame; solves `flange_T_cam`.
    EyeInHand,
    /// Camera fixed in the base frame, target on the flange; solves `base_T_cam`.
    EyeToHand,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::EyeInHand => "eye_in_hand",
            Mode::EyeToHand => "eye_to_hand",
        }
    }

    pub fn parse(text: &str) -> Result<Mode, CalibrationError> {
        match text {
            "eye_in_hand" => Ok(Mode::EyeInHand),
            "eye_to_hand" => Ok(Mode::EyeToHand),
            other => Err(CalibrationError::UnknownMode(other.to_string())),
        }
    }

    /// Name of the transform X solves for.
    pub fn x_name(self) -> &'static str {
        match self {
            Mode::EyeInHand => "flange_T_cam",
            Mode::EyeToHand => "base_T_cam",
        }
    }

    /// Name of the target transform Z that is estimated alongside.
    pub fn target_name(self) -> &'static str {
        match self {
            Mode::EyeInHand => "base_T_target",
            Mode::EyeToHand => "flange_T_target",
        }
    }

    /// The frame X maps into (the frame its uncertainty and degeneracy axis are given in).
    pub fn x_parent_frame(self) -> &'static str {
        match self {
            Mode::EyeInHand => "flange",
            Mode::EyeToHand => "base",
        }
    }

    /// `P_i` of `P_i X B_i = Z` for a robot pose.
    pub fn robot_term(self, base_T_flange: &Pose) -> Pose {
        match self {
            Mode::EyeInHand => *base_T_flange,
            Mode::EyeToHand => base_T_flange.inverse(),
        }
    }
}

/// One observation: where the robot was and where the camera saw the target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub base_T_flange: Pose,
    pub cam_T_target: Pose,
}

/// The problem in the unified form `P_i X B_i = Z`.
#[derive(Debug, Clone)]
pub(crate) struct Problem {
    pub P: Vec<Pose>,
    pub B: Vec<Pose>,
}

impl Problem {
    pub fn new(samples: &[Sample], mode: Mode) -> Problem {
        Problem {
            P: samples
                .iter()
                .map(|s| mode.robot_term(&s.base_T_flange))
                .collect(),
            B: samples.iter().map(|s| s.cam_T_target).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.P.len()
    }

    pub fn subset(&self, indices: &[usize]) -> Problem {
        Problem {
            P: indices.iter().map(|&i| self.P[i]).collect(),
            B: indices.iter().map(|&i| self.B[i]).collect(),
        }
    }
}

fn pose_is_finite(p: &Pose) -> bool {
    p.translation.vector.iter().all(|v| v.is_finite())
        && p.rotation.coords.iter().all(|v| v.is_finite())
}

/// Solves hand-eye calibration for `samples` in `mode`.
///
/// Returns `Err` only for input that cannot be solved at all (fewer than 3 samples,
/// non-finite poses, invalid settings). A solve that ran returns a report whose
/// [`SolveStatus`] says whether it succeeded; callers with simulated observations use this
/// the same way as the `calibrate solve` command.
pub fn calibrate(
    samples: &[Sample],
    mode: Mode,
    settings: &CalibrationSettings,
) -> Result<CalibrationReport, CalibrationError> {
    settings.validate()?;
    if samples.len() < 3 {
        return Err(CalibrationError::TooFewSamples(samples.len()));
    }
    for (index, s) in samples.iter().enumerate() {
        if !pose_is_finite(&s.base_T_flange) {
            return Err(CalibrationError::NotFinite {
                index,
                field: "base_T_flange",
            });
        }
        if !pose_is_finite(&s.cam_T_target) {
            return Err(CalibrationError::NotFinite {
                index,
                field: "cam_T_target",
            });
        }
    }
    Ok(report::solve(samples, mode, settings))
}
