//! URDF validation and compilation of the base → tip chain.

use super::shapes::shapes_of_link;
use super::{ChainLink, JointKind, JointLimits, JointOrigin, ModelError, RobotModel, Rt};
use crate::spatial::rotation_from_rpy;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use std::collections::{HashMap, HashSet};
use std::path::Path;

pub(super) fn compile_urdf_str(
    text: &str,
    origin: Option<&Path>,
    base: &str,
    tip: &str,
) -> Result<RobotModel, ModelError> {
    let xml_error = |message: String| ModelError::Xml {
        origin: origin.map(Path::to_path_buf),
        message,
    };
    check_xml_shape(text).map_err(xml_error)?;
    let robot = urdf_rs::read_from_string(text).map_err(|e| xml_error(e.to_string()))?;
    compile_robot(robot, base, tip)
}

/// Largest URDF text read (bytes): far above any real robot description.
pub const MAX_URDF_BYTES: usize = 64 << 20;
/// Deepest element nesting accepted: a URDF needs 5 levels (robot/link/collision/geometry/box).
pub const MAX_URDF_DEPTH: usize = 64;

/// Refuses what the XML parser would choke on before it runs: text over [`MAX_URDF_BYTES`],
/// nesting deeper than [`MAX_URDF_DEPTH`] (the recursive parser overflows the stack) and
/// document type declarations (entity expansion bombs; URDF uses none).
fn check_xml_shape(text: &str) -> Result<(), String> {
    if text.len() > MAX_URDF_BYTES {
        return Err(format!(
            "{} bytes, more than the {MAX_URDF_BYTES} a URDF may have",
            text.len()
        ));
    }
    let b = text.as_bytes();
    let (mut i, mut depth) = (0usize, 0usize);
    let skip_to = |from: usize, end: &str| {
        text[from..]
            .find(end)
            .map_or(b.len(), |k| from + k + end.len())
    };
    while i < b.len() {
        if b[i] != b'<' {
            i += 1;
            continue;
        }
        let rest = &text[i..];
        if rest.starts_with("<!--") {
            i = skip_to(i, "-->");
        } else if rest.starts_with("<![CDATA[") {
            i = skip_to(i, "]]>");
        } else if rest.starts_with("<!") {
            return Err(
                "a document type declaration (<!DOCTYPE / <!ENTITY) is not accepted in a URDF"
                    .into(),
            );
        } else if rest.starts_with("<?") {
            i = skip_to(i, "?>");
        } else if rest.starts_with("</") {
            depth = depth.saturating_sub(1);
            i = skip_to(i, ">");
        } else {
            // An opening tag: find its end outside quoted attribute values.
            let mut j = i + 1;
            let mut quote = None;
            while j < b.len() {
                match (quote, b[j]) {
                    (None, b'"' | b'\'') => quote = Some(b[j]),
                    (Some(q), c) if c == q => quote = None,
                    (None, b'>') => break,
                    _ => {}
                }
                j += 1;
            }
            let self_closing = j > i + 1 && j < b.len() && b[j - 1] == b'/';
            if !self_closing {
                depth += 1;
                if depth > MAX_URDF_DEPTH {
                    return Err(format!(
                        "elements nest deeper than {MAX_URDF_DEPTH} levels (at byte {i})"
                    ));
                }
            }
            i = j + 1;
        }
    }
    Ok(())
}

fn finite(
    element: &'static str,
    name: &str,
    field: &str,
    values: &[f64],
) -> Result<(), ModelError> {
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            let field = if values.len() > 1 {
                format!("{field}[{i}]")
            } else {
                field.to_string()
            };
            return Err(ModelError::NotFinite {
                element,
                name: name.to_string(),
                field,
                value: *v,
            });
        }
    }
    Ok(())
}

/// Checks the whole tree, so that `k` (which panics on some malformed trees) only sees valid input.
fn validate_tree(robot: &urdf_rs::Robot) -> Result<(), ModelError> {
    let mut link_names = HashSet::new();
    for l in &robot.links {
        if !link_names.insert(l.name.as_str()) {
            return Err(ModelError::DuplicateName {
                kind: "link",
                name: l.name.clone(),
            });
        }
        for c in &l.collision {
            finite("link", &l.name, "collision origin xyz", &c.origin.xyz.0)?;
            finite("link", &l.name, "collision origin rpy", &c.origin.rpy.0)?;
        }
    }
    let mut joint_names = HashSet::new();
    let mut parents_of: HashMap<&str, Vec<String>> = HashMap::new();
    for j in &robot.joints {
        if !joint_names.insert(j.name.as_str()) {
            return Err(ModelError::DuplicateName {
                kind: "joint",
                name: j.name.clone(),
            });
        }
        for (role, link) in [("parent", &j.parent.link), ("child", &j.child.link)] {
            if !link_names.contains(link.as_str()) {
                return Err(ModelError::UnknownLink {
                    joint: j.name.clone(),
                    role,
                    link: link.clone(),
                });
            }
        }
        parents_of
            .entry(j.child.link.as_str())
            .or_default()
            .push(j.name.clone());
        finite("joint", &j.name, "origin xyz", &j.origin.xyz.0)?;
        finite("joint", &j.name, "origin rpy", &j.origin.rpy.0)?;
        finite("joint", &j.name, "axis", &j.axis.xyz.0)?;
        finite("joint", &j.name, "limit lower", &[j.limit.lower])?;
        finite("joint", &j.name, "limit upper", &[j.limit.upper])?;
        finite("joint", &j.name, "limit velocity", &[j.limit.velocity])?;
        finite("joint", &j.name, "limit effort", &[j.limit.effort])?;
        let uses_range = matches!(
            j.joint_type,
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Prismatic
        );
        if uses_range && j.limit.lower > j.limit.upper {
            return Err(ModelError::LimitsInverted {
                joint: j.name.clone(),
                lower: j.limit.lower,
                upper: j.limit.upper,
            });
        }
    }
    for (link, joints) in &parents_of {
        if joints.len() > 1 {
            return Err(ModelError::MultipleParents {
                link: link.to_string(),
                joints: joints.clone(),
            });
        }
    }
    // A loop of joints would make the tree walk endless.
    let parent_link: HashMap<&str, &str> = robot
        .joints
        .iter()
        .map(|j| (j.child.link.as_str(), j.parent.link.as_str()))
        .collect();
    for start in parent_link.keys() {
        let mut link = *start;
        for _ in 0..=parent_link.len() {
            match parent_link.get(link) {
                Some(p) => link = p,
                None => break,
            }
            if link == *start {
                return Err(ModelError::KinematicLoop {
                    link: start.to_string(),
                });
            }
        }
    }
    for j in &robot.joints {
        if let Some(m) = &j.mimic {
            if !joint_names.contains(m.joint.as_str()) {
                return Err(ModelError::MimicTargetMissing {
                    joint: j.name.clone(),
                    mimics: m.joint.clone(),
                });
            }
        }
    }
    Ok(())
}

/// URDF ignores the `<limit>` range of fixed, continuous, floating and planar joints, but k
/// asserts lower <= upper for every joint it converts; clear those ranges so that a harmless
/// leftover cannot panic the tree build. (Inverted ranges of revolute and prismatic joints were
/// already rejected.)
fn without_meaningless_limits(mut robot: urdf_rs::Robot) -> urdf_rs::Robot {
    for j in &mut robot.joints {
        let uses_range = matches!(
            j.joint_type,
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Prismatic
        );
        if !uses_range {
            j.limit.lower = 0.0;
            j.limit.upper = 0.0;
        }
    }
    robot
}

/// A constant rotation Q with Q e_z = axis.
fn align_z_to(axis: &Vector3<f64>) -> Matrix3<f64> {
    let z = Vector3::z();
    let q = UnitQuaternion::rotation_between(&z, axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    q.to_rotation_matrix().into_inner()
}

fn urdf_origin(pose: &urdf_rs::Pose) -> Rt {
    Rt {
        r: rotation_from_rpy(pose.rpy.0)
            .to_rotation_matrix()
            .into_inner(),
        t: Vector3::from(pose.xyz.0),
    }
}

fn from_k_isometry(iso: &k::nalgebra::Isometry3<f64>) -> Rt {
    let r = iso.rotation.to_rotation_matrix();
    let m = r.matrix();
    Rt {
        r: Matrix3::from_fn(|i, j| m[(i, j)]),
        t: Vector3::new(
            iso.translation.vector.x,
            iso.translation.vector.y,
            iso.translation.vector.z,
        ),
    }
}

pub(super) fn compile_robot(
    robot: urdf_rs::Robot,
    base: &str,
    tip: &str,
) -> Result<RobotModel, ModelError> {
    validate_tree(&robot)?;
    let robot = without_meaningless_limits(robot);
    let all_links = || {
        robot
            .links
            .iter()
            .map(|l| l.name.clone())
            .collect::<Vec<_>>()
    };
    for (role, link) in [("base", base), ("tip", tip)] {
        if !robot.links.iter().any(|l| l.name == link) {
            return Err(ModelError::LinkNotFound {
                role,
                link: link.to_string(),
                available: all_links(),
            });
        }
    }

    // k builds the tree; we walk it from the tip up to the base.
    let tree = k::Chain::<f64>::from(&robot);
    let tip_node = tree
        .find_link(tip)
        .ok_or_else(|| ModelError::LinkNotFound {
            role: "tip",
            link: tip.to_string(),
            available: all_links(),
        })?;
    let mut chain_nodes = Vec::new();
    let mut found_base = false;
    for node in tip_node.iter_ancestors() {
        let is_base = node
            .link()
            .as_ref()
            .map(|l| l.name == base)
            .unwrap_or(false);
        if is_base {
            found_base = true;
            break;
        }
        chain_nodes.push(node);
    }
    if !found_base {
        return Err(ModelError::NoSerialChain {
            base: base.to_string(),
            tip: tip.to_string(),
        });
    }
    chain_nodes.reverse();

    let urdf_joints: HashMap<&str, &urdf_rs::Joint> =
        robot.joints.iter().map(|j| (j.name.as_str(), j)).collect();
    let urdf_links: HashMap<&str, &urdf_rs::Link> =
        robot.links.iter().map(|l| (l.name.as_str(), l)).collect();

    let mut joint_names = Vec::new();
    let mut kinds = Vec::new();
    let mut limits = Vec::new();
    let mut origins = Vec::new();
    let mut warnings = Vec::new();
    let mut links = vec![ChainLink {
        name: base.to_string(),
        after_joint: None,
        offset: Rt::IDENTITY,
        shapes: urdf_links
            .get(base)
            .map(|l| shapes_of_link(l))
            .unwrap_or_default(),
    }];
    // `pending` = (frame of last moving joint after motion) _T_ (current link frame).
    let mut pending = Rt::IDENTITY;

    for node in &chain_nodes {
        let kj = node.joint();
        let name = kj.name.clone();
        let uj = urdf_joints.get(name.as_str()).copied();
        let Some(uj) = uj else {
            // Only k's synthetic root has no URDF joint, and it is never below the base.
            continue;
        };
        // Cross-check: k's origin must equal our reading of the URDF origin.
        let k_origin = from_k_isometry(kj.origin());
        let our_origin = urdf_origin(&uj.origin);
        debug_assert!((k_origin.r - our_origin.r).abs().max() < 1e-12);
        debug_assert!((k_origin.t - our_origin.t).abs().max() < 1e-12);

        let kind = match uj.joint_type {
            urdf_rs::JointType::Fixed => None,
            urdf_rs::JointType::Revolute => Some(JointKind::Revolute),
            urdf_rs::JointType::Continuous => Some(JointKind::Continuous),
            urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
            ref other => {
                return Err(ModelError::UnsupportedJointType {
                    joint: name,
                    kind: format!("{other:?}").to_lowercase(),
                })
            }
        };
        if let (Some(_), Some(m)) = (kind, &uj.mimic) {
            return Err(ModelError::MimicOnChain {
                joint: name,
                mimics: m.joint.clone(),
            });
        }
        // The frame after this joint's motion, relative to the last moving frame.
        let origin = pending.compose(&our_origin);
        match kind {
            None => {
                pending = origin;
            }
            Some(kind) => {
                let axis = Vector3::from(uj.axis.xyz.0);
                if axis.norm() < 1e-12 {
                    return Err(ModelError::ZeroAxis { joint: name });
                }
                let q = align_z_to(&axis.normalize());
                let mut aligned = origin.r * q;
                // URDF rpy of multiples of pi/2 leave 1e-17 dust; snap it so the FK loop can
                // use the permutation form (the snapped matrix is the exact rotation).
                aligned.iter_mut().for_each(|v| {
                    if v.abs() < 1e-15 {
                        *v = 0.0;
                    } else if (v.abs() - 1.0).abs() < 1e-15 {
                        *v = v.signum();
                    }
                });
                origins.push(JointOrigin::new(&Rt {
                    r: aligned,
                    t: origin.t,
                }));
                // The link frame is the aligned frame rotated back by Q^T.
                pending = Rt {
                    r: q.transpose(),
                    t: Vector3::zeros(),
                };
                let l = &uj.limit;
                let (lower, upper) = match kind {
                    JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
                    _ => (l.lower, l.upper),
                };
                for (field, value) in [("velocity", l.velocity), ("effort", l.effort)] {
                    if value < 0.0 {
                        return Err(ModelError::NegativeLimit {
                            joint: name,
                            field,
                            value,
                        });
                    }
                }
                if l.velocity == 0.0 {
                    warnings.push(format!(
                        "joint '{name}': velocity limit not given (0 in the URDF)"
                    ));
                }
                limits.push(JointLimits {
                    lower,
                    upper,
                    velocity: (l.velocity > 0.0).then_some(l.velocity),
                    effort: (l.effort > 0.0).then_some(l.effort),
                    acceleration: None,
                    jerk: None,
                });
                joint_names.push(name.clone());
                kinds.push(kind);
            }
        }
        let child = uj.child.link.as_str();
        links.push(ChainLink {
            name: child.to_string(),
            after_joint: joint_names.len().checked_sub(1),
            offset: pending,
            shapes: urdf_links
                .get(child)
                .map(|l| shapes_of_link(l))
                .unwrap_or_default(),
        });
    }
    if joint_names.is_empty() {
        return Err(ModelError::NoMovingJoint {
            base: base.to_string(),
            tip: tip.to_string(),
        });
    }
    let last_T_tip = pending;
    Ok(RobotModel {
        name: robot.name.clone(),
        base: base.to_string(),
        tip: tip.to_string(),
        joint_names,
        kinds,
        limits,
        origins,
        last_T_tip,
        tip_T_tcp: Rt::IDENTITY,
        last_T_tcp: last_T_tip,
        links,
        warnings,
        urdf: robot,
    })
}
