//! Forward kinematics, the geometric Jacobian and conditioning measures on a compiled chain.
//!
//! Algorithms are free functions over an immutable [`RobotModel`] and a reusable [`Data`]
//! workspace (the Pinocchio split): nothing allocates after `Data::new`.

use crate::model::{JointKind, RobotModel, Rt};
use crate::spatial::Pose;
use nalgebra::{DMatrix, Vector3, Vector6};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum KinematicsError {
    #[error("expected {expected} joint values, got {got}")]
    WrongDof { expected: usize, got: usize },
    #[error("link '{0}' is not on the chain")]
    UnknownLink(String),
}

/// Workspace for one model: joint frames, TCP pose and Jacobian of the last evaluation.
#[derive(Debug, Clone)]
pub struct Data {
    /// `base_T_joint_i`, aligned frame of joint i after its motion (z = joint axis).
    pub(crate) frames: Vec<Rt>,
    pub(crate) base_T_tcp: Rt,
    /// Jacobian columns [vx vy vz wx wy wz] at the TCP origin, in base axes.
    pub(crate) jac: Vec<Vector6<f64>>,
}

impl Data {
    pub fn new(model: &RobotModel) -> Data {
        Data {
            frames: vec![Rt::IDENTITY; model.dof()],
            base_T_tcp: Rt::IDENTITY,
            jac: vec![Vector6::zeros(); model.dof()],
        }
    }

    /// TCP pose of the last `forward_kinematics`/`jacobian` call.
    pub fn base_T_tcp(&self) -> Pose {
        self.base_T_tcp.to_pose()
    }

    pub fn base_T_tcp_rt(&self) -> &Rt {
        &self.base_T_tcp
    }

    /// The Jacobian of the last `jacobian` call as a 6×n matrix.
    pub fn jacobian_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_fn(6, self.jac.len(), |r, c| self.jac[c][r])
    }

    pub fn jacobian_columns(&self) -> &[Vector6<f64>] {
        &self.jac
    }
}

#[inline]
fn check_dof(model: &RobotModel, q: &[f64]) -> Result<(), KinematicsError> {
    if q.len() != model.dof() {
        return Err(KinematicsError::WrongDof {
            expected: model.dof(),
            got: q.len(),
        });
    }
    Ok(())
}

/// Computes every joint frame and the TCP pose; returns `base_T_tcp`.
#[inline]
pub fn forward_kinematics<'a>(
    model: &RobotModel,
    data: &'a mut Data,
    q: &[f64],
) -> Result<&'a Rt, KinematicsError> {
    check_dof(model, q)?;
    let mut cur = Rt::IDENTITY;
    for i in 0..q.len() {
        let mut f = model.origins[i].apply_to(&cur);
        match model.kinds[i] {
            JointKind::Revolute | JointKind::Continuous => {
                // libm's sincos shares one range reduction: about half the cost of std's sin_cos here.
                let (s, c) = libm::sincos(q[i]);
                let c0 = f.r.column(0).into_owned();
                let c1 = f.r.column(1).into_owned();
                f.r.set_column(0, &(c0 * c + c1 * s));
                f.r.set_column(1, &(c1 * c - c0 * s));
            }
            JointKind::Prismatic => {
                let z = f.r.column(2).into_owned();
                f.t += z * q[i];
            }
        }
        data.frames[i] = f;
        cur = f;
    }
    data.base_T_tcp = cur.compose(&model.last_T_tcp);
    Ok(&data.base_T_tcp)
}

/// Forward kinematics plus the geometric Jacobian at the TCP origin (rows vx vy vz wx wy wz,
/// base axes). Read it from `data.jacobian_columns()` or `data.jacobian_matrix()`.
#[inline]
pub fn jacobian(model: &RobotModel, data: &mut Data, q: &[f64]) -> Result<(), KinematicsError> {
    forward_kinematics(model, data, q)?;
    let pe = data.base_T_tcp.t;
    for i in 0..q.len() {
        let f = &data.frames[i];
        let z: Vector3<f64> = f.r.column(2).into_owned();
        data.jac[i] = if model.kinds[i].is_rotational() {
            let v = z.cross(&(pe - f.t));
            Vector6::new(v.x, v.y, v.z, z.x, z.y, z.z)
        } else {
            Vector6::new(z.x, z.y, z.z, 0.0, 0.0, 0.0)
        };
    }
    Ok(())
}

/// Pose of chain link `link` (index into `model.links`) after `forward_kinematics`.
pub fn base_T_link_at(model: &RobotModel, data: &Data, link: usize) -> Pose {
    let l = &model.links[link];
    match l.after_joint {
        Some(j) => data.frames[j].compose(&l.offset).to_pose(),
        None => l.offset.to_pose(),
    }
}

/// Pose of the named chain link at configuration q.
pub fn base_T_link(
    model: &RobotModel,
    data: &mut Data,
    q: &[f64],
    link: &str,
) -> Result<Pose, KinematicsError> {
    let idx = model
        .link_index(link)
        .ok_or_else(|| KinematicsError::UnknownLink(link.to_string()))?;
    forward_kinematics(model, data, q)?;
    Ok(base_T_link_at(model, data, idx))
}

/// Flange (tip link) pose at configuration q, without the TCP offset.
pub fn base_T_flange(
    model: &RobotModel,
    data: &mut Data,
    q: &[f64],
) -> Result<Pose, KinematicsError> {
    forward_kinematics(model, data, q)?;
    let last = data.frames[q.len() - 1];
    Ok(last.compose(&model.last_T_tip).to_pose())
}

/// Geometric Jacobian (6×n) at the origin of chain link `link` (index into `model.links`),
/// after `forward_kinematics`: joints after the link contribute zero columns.
pub fn link_jacobian_at(model: &RobotModel, data: &Data, link: usize) -> DMatrix<f64> {
    let n = model.dof();
    let mut j = DMatrix::zeros(6, n);
    let Some(last) = model.links[link].after_joint else {
        return j;
    };
    let pe = data.frames[last].compose(&model.links[link].offset).t;
    for i in 0..=last {
        let f = &data.frames[i];
        let z: Vector3<f64> = f.r.column(2).into_owned();
        let (v, w) = if model.kinds[i].is_rotational() {
            (z.cross(&(pe - f.t)), z)
        } else {
            (z, Vector3::zeros())
        };
        for r in 0..3 {
            j[(r, i)] = v[r];
            j[(r + 3, i)] = w[r];
        }
    }
    j
}

/// Yoshikawa's manipulability sqrt(det(J J^T)) (or sqrt(det(J^T J)) for chains under 6 DoF),
/// from the last `jacobian` call.
pub fn manipulability(data: &Data) -> f64 {
    let j = data.jacobian_matrix();
    let det = if j.ncols() >= 6 {
        (&j * j.transpose()).determinant()
    } else {
        (j.transpose() * &j).determinant()
    };
    det.max(0.0).sqrt()
}

/// Smallest singular value of the Jacobian of the last `jacobian` call (of the 6 for chains of
/// 6 or more joints); 0 at a singularity.
pub fn smallest_singular_value(data: &Data) -> f64 {
    let sv = data.jacobian_matrix().singular_values();
    let k = sv.len().min(6);
    sv.iter().take(k).copied().fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrong_dof_is_an_error() {
        let model = RobotModel::builtin("panda").unwrap();
        let mut data = Data::new(&model);
        assert_eq!(
            forward_kinematics(&model, &mut data, &[0.0; 6]).unwrap_err(),
            KinematicsError::WrongDof {
                expected: 7,
                got: 6
            }
        );
    }
}
