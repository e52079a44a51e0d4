//! The `pickcell` command line: JSON on stdout, messages for people on stderr.
//! Exit codes: 0 ok, 1 the job ran but failed (result still printed), 2 bad input.

mod args;
mod calibrate;
mod check;
mod check_motion;
mod kin;
mod output;
mod perception;
mod plan;
mod sim;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

pub use args::{parse_floats, RobotArgs};

#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    #[error(transparent)]
    Kinematics(#[from] crate::kinematics::KinematicsError),
    #[error(transparent)]
    Ik(#[from] crate::ik::IkError),
    #[error(transparent)]
    Spatial(#[from] crate::spatial::SpatialError),
    #[error("{0}")]
    BadInput(String),
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot write output: {0}")]
    Output(String),
}

#[derive(Debug, Parser)]
#[command(name = "pickcell", version, about = "Vision-guided bin-picking cell controller", long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// List the built-in robots with DoF, base, flange and limits.
    Robots,
    /// Forward kinematics and Jacobian of one or many configurations.
    Fk(kin::FkArgs),
    /// Inverse kinematics to one or many target poses.
    Ik(kin::IkArgs),
    /// Validate a cell config (file or built-in name), build everything plan and sim build
    /// from it, and print a summary; exit 2 with every problem when either would refuse it.
    Check(check::CheckArgs),
    /// Perception input -> ranked grasp frames in the base frame, or a re-view request.
    Grasps(perception::GraspsArgs),
    /// Grasp estimation, motion planning and tracking: writes plan.json and trajectory.csv.
    Plan(plan::PlanArgs),
    /// Collision and joint-limit check of an existing trajectory.csv against the cell; exit 1 on a
    /// collision or a limit broken.
    CheckMotion(check_motion::CheckMotionArgs),
    /// Closed-loop picking episodes against the simulated cell; writes report.json.
    Sim(sim::SimArgs),
    /// Hand-eye calibration.
    Calibrate {
        #[command(subcommand)]
        command: calibrate::CalibrateCommand,
    },
}

/// Outcome of a command that ran: whether everything it was asked succeeded.
pub enum Outcome {
    Ok,
    Failed,
}

pub fn run() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            // clap prints help/version to stdout with success, usage errors to stderr.
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    let result = match cli.command {
        Command::Robots => kin::robots(),
        Command::Fk(a) => kin::fk(&a),
        Command::Ik(a) => kin::ik(&a),
        Command::Check(a) => check::check(&a),
        Command::Grasps(a) => perception::grasps(&a),
        Command::Plan(a) => plan::plan(&a),
        Command::CheckMotion(a) => check_motion::check_motion_cmd(&a),
        Command::Sim(a) => sim::sim(&a),
        Command::Calibrate { command } => calibrate::run(&command),
    };
    match result {
        Ok(Outcome::Ok) => ExitCode::SUCCESS,
        Ok(Outcome::Failed) => ExitCode::from(1),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// Writes one JSON value as a line on stdout.
pub(crate) fn emit(value: &serde_json::Value) -> Result<(), CliError> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    serde_json::to_writer(&mut out, value).map_err(|e| CliError::Output(e.to_string()))?;
    writeln!(out).map_err(|e| CliError::Output(e.to_string()))
}

/// A progress bar on stderr for batches (hidden when stderr is not a terminal).
pub(crate) fn progress(len: usize, what: &str) -> indicatif::ProgressBar {
    let pb = if len >= 100 {
        indicatif::ProgressBar::new(len as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({eta})")
    {
        pb.set_style(style);
    }
    pb.set_message(what.to_string());
    pb
}
