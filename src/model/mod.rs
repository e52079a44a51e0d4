//! URDF → kinematic tree (`k`) → immutable compiled serial chain for the hot path.
//!
//! The compiled chain re-expresses every joint so that it moves about (or along) its local z
//! axis: a joint with axis `a` gets a constant rotation `Q` with `Q e_z = a` folded into the
//! constant transform before it, and `Q^T` into the one after. Forward kinematics then needs only
//! one constant transform and one elementary z rotation per joint.

mod builtin;
mod compile;
mod limits_file;
mod shapes;

pub use builtin::{builtin_names, BuiltinRobot, BUILTIN_ROBOTS, LIMITS_TOML};
pub use limits_file::{LimitsFile, RobotExtraLimits};
pub use shapes::{LinkShape, ShapeGeometry};

use crate::spatial::Pose;
use nalgebra::{Matrix3, Vector3};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("cannot read URDF file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("malformed URDF{}: {message}", origin_suffix(.origin))]
    Xml {
        origin: Option<PathBuf>,
        message: String,
    },
    #[error("{role} link '{link}' not found in the URDF (links: {})", .available.join(", "))]
    LinkNotFound {
        role: &'static str,
        link: String,
        available: Vec<String>,
    },
    #[error(
        "no serial chain from base '{base}' to tip '{tip}': '{base}' is not an ancestor of '{tip}'"
    )]
    NoSerialChain { base: String, tip: String },
    #[error("the chain from '{base}' to '{tip}' has no moving joint")]
    NoMovingJoint { base: String, tip: String },
    #[error("joint '{joint}' has unsupported type '{kind}' (supported: revolute, continuous, prismatic, fixed)")]
    UnsupportedJointType { joint: String, kind: String },
    #[error("{element} '{name}': {field} is not finite ({value})")]
    NotFinite {
        element: &'static str,
        name: String,
        field: String,
        value: f64,
    },
    #[error("joint '{joint}': lower limit {lower} is above upper limit {upper}")]
    LimitsInverted {
        joint: String,
        lower: f64,
        upper: f64,
    },
    #[error("joint '{joint}': {field} limit must be >= 0, got {value}")]
    NegativeLimit {
        joint: String,
        field: &'static str,
        value: f64,
    },
    #[error("joint '{joint}': axis is zero")]
    ZeroAxis { joint: String },
    #[error("joint '{joint}' mimics '{mimics}': mimic joints on the chain are not supported; give the chain without them or make the joint fixed")]
    MimicOnChain { joint: String, mimics: String },
    #[error("joint '{joint}' mimics '{mimics}', which does not exist")]
    MimicTargetMissing { joint: String, mimics: String },
    #[error("duplicate {kind} name '{name}'")]
    DuplicateName { kind: &'static str, name: String },
    #[error("link '{link}' is the child of more than one joint ({joints:?})")]
    MultipleParents { link: String, joints: Vec<String> },
    #[error("link '{link}' is part of a kinematic loop")]
    KinematicLoop { link: String },
    #[error("joint '{joint}' refers to {role} link '{link}', which does not exist")]
    UnknownLink {
        joint: String,
        role: &'static str,
        link: String,
    },
    #[error("unknown robot '{name}' (built-in: {}; or give a path to a .urdf file)", .known.join(", "))]
    UnknownRobot { name: String, known: Vec<String> },
    #[error("limits file: {0}")]
    LimitsFile(String),
    #[error("tool offset flange_T_tcp is not finite")]
    ToolNotFinite,
}

fn origin_suffix(origin: &Option<PathBuf>) -> String {
    origin
        .as_ref()
        .map(|p| format!(" in {}", p.display()))
        .unwrap_or_default()
}

/// How a compiled joint moves about/along its local z axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JointKind {
    Revolute,
    /// Revolute without position limits.
    Continuous,
    Prismatic,
}

impl JointKind {
    pub fn is_rotational(self) -> bool {
        !matches!(self, JointKind::Prismatic)
    }
}

/// Limits of one joint. Position limits are infinite for continuous joints. A velocity or effort
/// of 0 in the URDF means "not given" and becomes `None`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JointLimits {
    pub lower: f64,
    pub upper: f64,
    pub velocity: Option<f64>,
    pub effort: Option<f64>,
    pub acceleration: Option<f64>,
    pub jerk: Option<f64>,
}

impl JointLimits {
    pub fn contains(&self, q: f64) -> bool {
        q >= self.lower && q <= self.upper
    }
    pub fn mid(&self) -> f64 {
        if self.lower.is_finite() && self.upper.is_finite() {
            0.5 * (self.lower + self.upper)
        } else {
            0.0
        }
    }
}

/// A rigid transform as rotation matrix + translation: the representation of the hot path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rt {
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
}

impl Rt {
    pub const IDENTITY: Rt = Rt {
        r: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        t: Vector3::new(0.0, 0.0, 0.0),
    };

    pub fn from_pose(p: &Pose) -> Rt {
        Rt {
            r: p.rotation.to_rotation_matrix().into_inner(),
            t: p.translation.vector,
        }
    }

    pub fn to_pose(&self) -> Pose {
        let rot = nalgebra::Rotation3::from_matrix_unchecked(self.r);
        Pose::from_parts(
            nalgebra::Translation3::from(self.t),
            nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
        )
    }

    #[inline(always)]
    pub fn compose(&self, other: &Rt) -> Rt {
        Rt {
            r: self.r * other.r,
            t: self.t + self.r * other.t,
        }
    }
}

/// A coordinate axis, used as a column index that the compiler knows is in 0..3.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Axis {
    X = 0,
    Y = 1,
    Z = 2,
}

impl Axis {
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];
}

/// A constant rotation as applied on the right of a running rotation, R * C. Most joint
/// origins of real arms are signed axis permutations (rpy of multiples of pi/2), for which the
/// product is a reordering of R's columns with sign flips and needs no multiplication.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConstRotation {
    /// Column j of R * C is `sign[j] * R.column(src[j])`.
    SignedPermutation {
        src: [Axis; 3],
        sign: [f64; 3],
    },
    General(Matrix3<f64>),
}

impl ConstRotation {
    /// Classifies `c` exactly: a signed permutation only when every entry is exactly 0 or ±1.
    pub fn new(c: &Matrix3<f64>) -> ConstRotation {
        let mut src = [Axis::X; 3];
        let mut sign = [0.0; 3];
        for j in 0..3 {
            let col = c.column(j);
            let nonzero: Vec<usize> = (0..3).filter(|&i| col[i] != 0.0).collect();
            if nonzero.len() != 1 || col[nonzero[0]].abs() != 1.0 {
                return ConstRotation::General(*c);
            }
            src[j] = Axis::ALL[nonzero[0]];
            sign[j] = col[nonzero[0]];
        }
        ConstRotation::SignedPermutation { src, sign }
    }

    #[inline(always)]
    pub fn right_multiply(&self, r: &Matrix3<f64>) -> Matrix3<f64> {
        match self {
            ConstRotation::SignedPermutation { src, sign } => {
                let c0 = r.column(src[0] as usize) * sign[0];
                let c1 = r.column(src[1] as usize) * sign[1];
                let c2 = r.column(src[2] as usize) * sign[2];
                Matrix3::from_columns(&[c0, c1, c2])
            }
            ConstRotation::General(c) => r * c,
        }
    }
}

/// Constant transform in front of a joint, in the form the FK loop applies it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointOrigin {
    pub rotation: ConstRotation,
    pub translation: Vector3<f64>,
}

impl JointOrigin {
    pub fn new(rt: &Rt) -> JointOrigin {
        JointOrigin {
            rotation: ConstRotation::new(&rt.r),
            translation: rt.t,
        }
    }

    /// `frame * self`.
    #[inline(always)]
    pub fn apply_to(&self, frame: &Rt) -> Rt {
        Rt {
            r: self.rotation.right_multiply(&frame.r),
            t: frame.t + frame.r * self.translation,
        }
    }
}

/// A link on the compiled chain and where it sits: `frame_T_link`, where `frame` is the frame of
/// the moving joint just before it (or the base when `after_joint` is `None`).
#[derive(Debug, Clone)]
pub struct ChainLink {
    pub name: String,
    pub after_joint: Option<usize>,
    pub offset: Rt,
    /// Collision primitives of this link, posed in the link frame.
    pub shapes: Vec<LinkShape>,
}

/// Immutable compiled serial chain. Build it once; share it; pair it with a
/// [`crate::kinematics::Data`] workspace per thread.
#[derive(Debug, Clone)]
pub struct RobotModel {
    pub name: String,
    pub base: String,
    pub tip: String,
    pub joint_names: Vec<String>,
    pub kinds: Vec<JointKind>,
    pub limits: Vec<JointLimits>,
    /// Constant transform from the previous joint frame (after its motion; the base for joint 0)
    /// to joint i's aligned frame, before its motion.
    pub(crate) origins: Vec<JointOrigin>,
    /// `last joint frame _T_ tip link`.
    pub(crate) last_T_tip: Rt,
    /// `tip_T_tcp`: the tool centre point offset from the tip (flange) link.
    pub(crate) tip_T_tcp: Rt,
    pub(crate) last_T_tcp: Rt,
    pub links: Vec<ChainLink>,
    /// Notes found while compiling that are not errors (e.g. velocity limits missing).
    pub warnings: Vec<String>,
    /// The parsed URDF, kept so other layers (physics) load the same parse.
    pub urdf: urdf_rs::Robot,
}

impl RobotModel {
    pub fn dof(&self) -> usize {
        self.joint_names.len()
    }

    /// Load a built-in robot by name (`panda`, `aubo_i3`, `vs6556`) with its side-file limits.
    pub fn builtin(name: &str) -> Result<RobotModel, ModelError> {
        let b = BuiltinRobot::find(name).ok_or_else(|| ModelError::UnknownRobot {
            name: name.to_string(),
            known: builtin_names(),
        })?;
        b.load()
    }

    /// Load a chain from a URDF file.
    pub fn from_urdf_file(path: &Path, base: &str, tip: &str) -> Result<RobotModel, ModelError> {
        let io = |source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        };
        // Refuse a huge file before reading it into memory.
        let size = std::fs::metadata(path).map_err(io)?.len();
        if size > compile::MAX_URDF_BYTES as u64 {
            return Err(ModelError::Xml {
                origin: Some(path.to_path_buf()),
                message: format!(
                    "{size} bytes, more than the {} a URDF may have",
                    compile::MAX_URDF_BYTES
                ),
            });
        }
        let text = std::fs::read_to_string(path).map_err(io)?;
        compile::compile_urdf_str(&text, Some(path), base, tip)
    }

    /// Load a chain from URDF text.
    pub fn from_urdf_str(text: &str, base: &str, tip: &str) -> Result<RobotModel, ModelError> {
        compile::compile_urdf_str(text, None, base, tip)
    }

    /// The same model with a tool centre point `flange_T_tcp` (flange = the tip link).
    pub fn with_tcp(mut self, flange_T_tcp: &Pose) -> Result<RobotModel, ModelError> {
        let tcp = Rt::from_pose(flange_T_tcp);
        if !(tcp.r.iter().all(|v| v.is_finite()) && tcp.t.iter().all(|v| v.is_finite())) {
            return Err(ModelError::ToolNotFinite);
        }
        self.tip_T_tcp = tcp;
        self.last_T_tcp = self.last_T_tip.compose(&tcp);
        Ok(self)
    }

    pub fn flange_T_tcp(&self) -> Pose {
        self.tip_T_tcp.to_pose()
    }

    /// Attach accelerations and jerks from a limits side file.
    pub fn apply_extra_limits(&mut self, extra: &RobotExtraLimits) -> Result<(), ModelError> {
        for (joint, lim) in &extra.joints {
            let i = self
                .joint_names
                .iter()
                .position(|n| n == joint)
                .ok_or_else(|| {
                    ModelError::LimitsFile(format!(
                        "joint '{joint}' is not on the chain of '{}' ({})",
                        self.name,
                        self.joint_names.join(", ")
                    ))
                })?;
            self.limits[i].acceleration = Some(lim.acceleration);
            self.limits[i].jerk = lim.jerk;
        }
        Ok(())
    }

    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Middle of each joint range (0 for continuous joints).
    pub fn mid_configuration(&self) -> Vec<f64> {
        self.limits.iter().map(JointLimits::mid).collect()
    }

    /// First joint (index, value) outside its position limits.
    pub fn first_limit_violation(&self, q: &[f64]) -> Option<(usize, f64)> {
        q.iter()
            .zip(&self.limits)
            .enumerate()
            .find(|(_, (v, l))| !l.contains(**v))
            .map(|(i, (v, _))| (i, *v))
    }

    pub fn within_limits(&self, q: &[f64]) -> bool {
        self.first_limit_violation(q).is_none()
    }
}
