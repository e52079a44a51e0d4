//! `calibrate solve`: hand-eye calibration from a JSON data file.

use super::{emit, CliError, Outcome};
use crate::calibration::{calibrate, parse_dataset, CalibrationSettings, Mode, UncertaintyMethod};
use clap::{Args, Subcommand, ValueEnum};

#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Solve flange_T_cam (eye_in_hand) or base_T_cam (eye_to_hand) from recorded samples.
    Solve(SolveArgs),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    #[value(name = "eye_in_hand", alias = "eye-in-hand")]
    EyeInHand,
    #[value(name = "eye_to_hand", alias = "eye-to-hand")]
    EyeToHand,
}

impl From<ModeArg> for Mode {
    fn from(m: ModeArg) -> Mode {
        match m {
            ModeArg::EyeInHand => Mode::EyeInHand,
            ModeArg::EyeToHand => Mode::EyeToHand,
        }
    }
}

#[derive(Debug, Args)]
pub struct SolveArgs {
    /// JSON file: {"mode": ..., "samples": [{"base_T_flange": 4x4, "cam_T_target": 4x4}, ...]}.
    #[arg(long)]
    pub data: String,
    /// Mode, when the file does not give one; if both give it they must agree.
    #[arg(long, value_enum)]
    pub mode: Option<ModeArg>,
    /// Seed of the outlier search's random minimal sets (and of the bootstrap).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Estimate the uncertainty of X from this many bootstrap refits instead of the
    /// covariance of the final normal equations.
    #[arg(long)]
    pub bootstrap: Option<usize>,
}

pub fn run(command: &CalibrateCommand) -> Result<Outcome, CliError> {
    match command {
        CalibrateCommand::Solve(a) => solve(a),
    }
}

fn solve(a: &SolveArgs) -> Result<Outcome, CliError> {
    let text = std::fs::read_to_string(&a.data).map_err(|source| CliError::Io {
        path: a.data.clone(),
        source,
    })?;
    let data = parse_dataset(&text).map_err(|e| CliError::BadInput(format!("{}: {e}", a.data)))?;
    let mode = match (data.mode, a.mode.map(Mode::from)) {
        (Some(f), Some(c)) if f != c => {
            return Err(CliError::BadInput(format!(
                "{}: the file says mode \"{}\" but --mode is {}; remove one or make them agree",
                a.data,
                f.name(),
                c.name()
            )))
        }
        (Some(m), _) | (None, Some(m)) => m,
        (None, None) => {
            return Err(CliError::BadInput(format!(
                "{}: no \"mode\" in the file; give --mode eye_in_hand or --mode eye_to_hand",
                a.data
            )))
        }
    };
    let mut settings = CalibrationSettings::default();
    settings.outliers.seed = a.seed;
    if let Some(resamples) = a.bootstrap {
        settings.uncertainty = UncertaintyMethod::Bootstrap {
            resamples,
            seed: a.seed,
        };
    }
    settings
        .validate()
        .map_err(|e| CliError::BadInput(format!("--bootstrap: {e}")))?;
    let report = calibrate(&data.samples, mode, &settings)
        .map_err(|e| CliError::BadInput(format!("{}: {e}", a.data)))?;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    emit(&report.to_json())?;
    if report.status.success() {
        Ok(Outcome::Ok)
    } else {
        eprintln!(
            "calibrate: the solve ran but did not succeed ({})",
            report.status.name()
        );
        Ok(Outcome::Failed)
    }
}
