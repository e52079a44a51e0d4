//! The three arms of the seeds, compiled into the binary so `--robot panda` works anywhere.

use super::{LimitsFile, ModelError, RobotModel};

#[derive(Debug, Clone, Copy)]
pub struct BuiltinRobot {
    pub name: &'static str,
    pub description: &'static str,
    pub urdf: &'static str,
    pub base: &'static str,
    pub flange: &'static str,
}

pub const LIMITS_TOML: &str = include_str!("../../robots/limits.toml");

pub const BUILTIN_ROBOTS: [BuiltinRobot; 3] = [
    BuiltinRobot {
        name: "panda",
        description: "Franka Emika Panda, 7 DoF (seed 001)",
        urdf: include_str!("../../robots/panda.urdf"),
        base: "panda_link0",
        flange: "panda_link8",
    },
    BuiltinRobot {
        name: "aubo_i3",
        description: "AUBO-i3, 6 DoF (seed 000)",
        urdf: include_str!("../../robots/aubo_i3.urdf"),
        base: "base_link",
        flange: "wrist3_Link",
    },
    BuiltinRobot {
        name: "vs6556",
        description: "DENSO VS-6556, 6 DoF (seed 002)",
        urdf: include_str!("../../robots/vs6556.urdf"),
        base: "base_link",
        flange: "J6",
    },
];

pub fn builtin_names() -> Vec<String> {
    BUILTIN_ROBOTS.iter().map(|b| b.name.to_string()).collect()
}

impl BuiltinRobot {
    pub fn find(name: &str) -> Option<&'static BuiltinRobot> {
        BUILTIN_ROBOTS.iter().find(|b| b.name == name)
    }

    /// The model from base to flange, with the accelerations and jerks of `robots/limits.toml`.
    pub fn load(&self) -> Result<RobotModel, ModelError> {
        self.load_chain(self.base, self.flange)
    }

    /// Any chain of this robot (for example base → an intermediate link).
    pub fn load_chain(&self, base: &str, tip: &str) -> Result<RobotModel, ModelError> {
        let mut model = RobotModel::from_urdf_str(self.urdf, base, tip)?;
        model.name = self.name.to_string();
        let limits = LimitsFile::parse(LIMITS_TOML)?;
        if let Some(extra) = limits.robot(self.name) {
            let on_chain: std::collections::BTreeMap<_, _> = extra
                .joints
                .iter()
                .filter(|(j, _)| model.joint_names.contains(j))
                .map(|(j, l)| (j.clone(), l.clone()))
                .collect();
            model.apply_extra_limits(&super::RobotExtraLimits {
                joints: on_chain,
                ..extra.clone()
            })?;
        }
        Ok(model)
    }
}
