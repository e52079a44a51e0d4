//! `robots/limits.toml`: accelerations and jerks, which URDF cannot hold.

use super::ModelError;
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointExtraLimits {
    pub acceleration: f64,
    #[serde(default)]
    pub jerk: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RobotExtraLimits {
    pub source: String,
    #[serde(default)]
    pub estimated: bool,
    pub joints: BTreeMap<String, JointExtraLimits>,
}

/// The whole side file: robot name → limits.
#[derive(Debug, Clone, PartialEq)]
pub struct LimitsFile(pub BTreeMap<String, RobotExtraLimits>);

impl LimitsFile {
    pub fn parse(text: &str) -> Result<LimitsFile, ModelError> {
        let map: BTreeMap<String, RobotExtraLimits> =
            toml::from_str(text).map_err(|e| ModelError::LimitsFile(e.to_string()))?;
        let mut problems = Vec::new();
        for (robot, r) in &map {
            for (joint, j) in &r.joints {
                if !(j.acceleration.is_finite() && j.acceleration > 0.0) {
                    problems.push(format!(
                        "{robot}.joints.{joint}.acceleration must be a positive number, got {}",
                        j.acceleration
                    ));
                }
                if let Some(jerk) = j.jerk {
                    if !(jerk.is_finite() && jerk > 0.0) {
                        problems.push(format!(
                            "{robot}.joints.{joint}.jerk must be a positive number, got {jerk}"
                        ));
                    }
                }
            }
        }
        if problems.is_empty() {
            Ok(LimitsFile(map))
        } else {
            Err(ModelError::LimitsFile(problems.join("; ")))
        }
    }

    pub fn robot(&self, name: &str) -> Option<&RobotExtraLimits> {
        self.0.get(name)
    }
}
