//! Argument parsing shared by the commands.

use super::CliError;
use crate::model::{BuiltinRobot, RobotModel};
use crate::spatial::pose_from_xyz_xyzw;
use clap::Args;
use std::path::Path;

/// Comma-separated numbers; every bad entry is reported with its position.
pub fn parse_floats(what: &str, text: &str) -> Result<Vec<f64>, CliError> {
    let mut values = Vec::new();
    let mut problems = Vec::new();
    for (i, part) in text.split(',').enumerate() {
        let part = part.trim();
        match part.parse::<f64>() {
            Ok(v) if v.is_finite() => values.push(v),
            Ok(v) => problems.push(format!("value {} is not finite ({v})", i + 1)),
            Err(_) => problems.push(format!("value {} ('{part}') is not a number", i + 1)),
        }
    }
    if problems.is_empty() {
        Ok(values)
    } else {
        Err(CliError::BadInput(format!(
            "{what}: {}",
            problems.join("; ")
        )))
    }
}

#[derive(Debug, Clone, Args)]
pub struct RobotArgs {
    /// A built-in robot (panda, aubo_i3, vs6556) or a path to a URDF file.
    #[arg(long)]
    pub robot: String,
    /// Base link of the chain (URDF files only; built-ins use their own).
    #[arg(long)]
    pub base: Option<String>,
    /// Tip link: for a URDF file, the end of the chain; for a built-in robot, the link on its
    /// base → flange chain that fk reports and ik places (default: the flange).
    #[arg(long)]
    pub tip: Option<String>,
    /// Tool centre point offset from the flange, "x,y,z,qx,qy,qz,qw".
    #[arg(long, allow_hyphen_values = true)]
    pub tcp: Option<String>,
}

/// The loaded model and the link to report (None = the TCP).
pub struct LoadedRobot {
    pub model: RobotModel,
    pub report_link: Option<usize>,
}

/// What `ik` solves with: the whole robot, and the chain from its base to the link IK places
/// (`--tip` of a built-in robot; otherwise the whole robot, up to its TCP).
pub struct IkRobot {
    pub model: RobotModel,
    /// Base → tip chain; its joints are the first `chain.dof()` joints of `model`.
    pub chain: RobotModel,
    /// Index in `model.links` of the tip link, when `--tip` chose one.
    pub tip_link: Option<usize>,
}

impl RobotArgs {
    pub fn load(&self) -> Result<LoadedRobot, CliError> {
        let looks_like_path = self.robot.ends_with(".urdf") || Path::new(&self.robot).is_file();
        let (mut model, report_link) =
            if let Some(b) = BuiltinRobot::find(&self.robot).filter(|_| !looks_like_path) {
                if self.base.is_some() {
                    return Err(CliError::BadInput(format!(
                        "--base applies to URDF files; the built-in robot '{}' has base '{}'",
                        b.name, b.base
                    )));
                }
                let model = b.load()?;
                let link = match &self.tip {
                    None => None,
                    Some(t) => Some(model.link_index(t).ok_or_else(|| {
                        CliError::BadInput(format!(
                            "--tip '{t}' is not on the chain of '{}' ({})",
                            b.name,
                            model
                                .links
                                .iter()
                                .map(|l| l.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ))
                    })?),
                };
                (model, link)
            } else if looks_like_path {
                let (Some(base), Some(tip)) = (&self.base, &self.tip) else {
                    return Err(CliError::BadInput(
                        "a URDF file needs --base LINK and --tip LINK to pick the chain".into(),
                    ));
                };
                (
                    RobotModel::from_urdf_file(Path::new(&self.robot), base, tip)?,
                    None,
                )
            } else {
                return Err(CliError::Model(crate::model::ModelError::UnknownRobot {
                    name: self.robot.clone(),
                    known: crate::model::builtin_names(),
                }));
            };
        if let Some(tcp) = &self.tcp {
            if report_link.is_some() {
                return Err(CliError::BadInput(
                    "--tcp and --tip cannot be combined".into(),
                ));
            }
            let v = parse_floats("--tcp", tcp)?;
            model = model.with_tcp(&pose_from_xyz_xyzw("--tcp", &v)?)?;
        }
        for w in &model.warnings {
            eprintln!("warning: {w}");
        }
        Ok(LoadedRobot { model, report_link })
    }

    /// The robot for `ik`: with `--tip LINK` on a built-in robot, IK places that link (the
    /// chain base → LINK is solved; the joints after it do not move it).
    pub fn load_for_ik(&self) -> Result<IkRobot, CliError> {
        let LoadedRobot { model, report_link } = self.load()?;
        let Some(li) = report_link else {
            let chain = model.clone();
            return Ok(IkRobot {
                model,
                chain,
                tip_link: None,
            });
        };
        let tip = model.links[li].name.clone();
        let builtin = BuiltinRobot::find(&model.name).ok_or_else(|| {
            CliError::BadInput(format!(
                "--tip '{tip}': '{}' is not a built-in robot",
                model.name
            ))
        })?;
        let chain = builtin
            .load_chain(builtin.base, &tip)
            .map_err(|e| CliError::BadInput(format!("--tip '{tip}': no joint moves it ({e})")))?;
        if chain.joint_names[..] != model.joint_names[..chain.dof()] {
            return Err(CliError::BadInput(format!(
                "--tip '{tip}': the chain to it ({}) is not the start of the robot's ({})",
                chain.joint_names.join(", "),
                model.joint_names.join(", ")
            )));
        }
        Ok(IkRobot {
            model,
            chain,
            tip_link: Some(li),
        })
    }
}

/// Non-empty, non-comment lines of a batch file, with their 1-based line numbers.
pub fn batch_lines(path: &str) -> Result<Vec<(usize, String)>, CliError> {
    let text = std::fs::read_to_string(path).map_err(|source| CliError::Io {
        path: path.to_string(),
        source,
    })?;
    Ok(text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim().to_string()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
        .collect())
}

/// Parses every line with `parse`, collecting all problems before failing; each item comes with
/// its 1-based line number in the file.
pub fn parse_batch<T>(
    path: &str,
    parse: impl Fn(&str) -> Result<T, CliError>,
) -> Result<Vec<(usize, T)>, CliError> {
    let mut items = Vec::new();
    let mut problems = Vec::new();
    for (line, text) in batch_lines(path)? {
        match parse(&text) {
            Ok(v) => items.push((line, v)),
            Err(e) => problems.push(format!("{path}:{line}: {e}")),
        }
    }
    if !problems.is_empty() {
        return Err(CliError::BadInput(problems.join("\n")));
    }
    if items.is_empty() {
        return Err(CliError::BadInput(format!("{path}: no entries")));
    }
    Ok(items)
}
