//! Forward kinematics, the geometric Jacobian and conditioning measures on a compiled chain.
//!
//! Algorithms are free functions over an immutable [`RobotModel`] and a reusable [`Data`]
//! workspace (the Pinocchio split): nothing allocates after `Data::new`.

use crate::model::{ConstRotation, JointKind, JointOrigin, RobotModel, Rt};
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
    /// (sin q_i, cos q_i) of rotational joints, computed in a pass of their own so that the
    /// frame loop has no calls (a call spills every vector register).
    sincos: Vec<(f64, f64)>,
}

impl Data {
    pub fn new(model: &RobotModel) -> Data {
        Data {
            frames: vec![Rt::IDENTITY; model.dof()],
            base_T_tcp: Rt::IDENTITY,
            jac: vec![Vector6::zeros(); model.dof()],
            sincos: vec![(0.0, 1.0); model.dof()],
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

/// Columns of a rotation matrix (nalgebra's column-major storage).
type Cols = [[f64; 3]; 3];

#[inline(always)]
fn cols(r: &nalgebra::Matrix3<f64>) -> &Cols {
    &r.data.0
}

/// `r * p` summed in the order of nalgebra's `Matrix3 * Vector3`, ((r0 p0 + r1 p1) + r2 p2), so
/// results stay bit-identical to the composed-`Rt` form.
#[inline(always)]
fn rotate(r: &Cols, p: &[f64; 3]) -> [f64; 3] {
    let mut v = [0.0; 3];
    for k in 0..3 {
        v[k] = r[0][k] * p[0] + r[1][k] * p[1] + r[2][k] * p[2];
    }
    v
}

#[inline(always)]
fn add3(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Columns (a, b) of the origin's rotated frame turned by the joint angle: (c a + s b, c b - s a).
#[inline(always)]
fn turn(a: &[f64; 3], ca: f64, sa: f64, b: &[f64; 3], cb: f64, sb: f64) -> ([f64; 3], [f64; 3]) {
    let mut x = [0.0; 3];
    let mut y = [0.0; 3];
    for k in 0..3 {
        x[k] = a[k] * ca + b[k] * sb;
        y[k] = b[k] * cb - a[k] * sa;
    }
    (x, y)
}

/// `base_T_joint` after the motion of one joint, from the previous joint frame `prev`.
#[inline(always)]
fn joint_frame(prev: &Rt, origin: &JointOrigin, kind: JointKind, qi: f64, sc: (f64, f64)) -> Rt {
    let r = cols(&prev.r);
    let t = add3(&prev.t.into(), &rotate(r, &origin.translation.into()));
    let out: Cols;
    let mut t = t;
    match kind {
        JointKind::Revolute | JointKind::Continuous => {
            let (s, c) = sc;
            match &origin.rotation {
                ConstRotation::SignedPermutation { src, sign } => {
                    // The signs fold into c and s exactly (multiplying by ±1 only flips a sign).
                    let (a, b) = (&r[src[0] as usize], &r[src[1] as usize]);
                    let z = &r[src[2] as usize];
                    let (x, y) = turn(a, c * sign[0], s * sign[0], b, c * sign[1], s * sign[1]);
                    out = [x, y, [z[0] * sign[2], z[1] * sign[2], z[2] * sign[2]]];
                }
                ConstRotation::General(m) => {
                    let m = cols(m);
                    let (a, b, z) = (rotate(r, &m[0]), rotate(r, &m[1]), rotate(r, &m[2]));
                    let (x, y) = turn(&a, c, s, &b, c, s);
                    out = [x, y, z];
                }
            }
        }
        JointKind::Prismatic => {
            out = cols(&origin.rotation.right_multiply(&prev.r)).to_owned();
            for k in 0..3 {
                t[k] += out[2][k] * qi;
            }
        }
    }
    Rt {
        r: nalgebra::Matrix3::from_data(nalgebra::ArrayStorage(out)),
        t: Vector3::from(t),
    }
}

/// Computes every joint frame and the TCP pose; returns `base_T_tcp`.
#[inline]
pub fn forward_kinematics<'a>(
    model: &RobotModel,
    data: &'a mut Data,
    q: &[f64],
) -> Result<&'a Rt, KinematicsError> {
    check_dof(model, q)?;
    for ((sc, kind), &qi) in data.sincos.iter_mut().zip(&model.kinds).zip(q) {
        if kind.is_rotational() {
            // libm's sincos shares one range reduction: about half the cost of std's sin_cos here.
            *sc = libm::sincos(qi);
        }
    }
    let joints = model
        .origins
        .iter()
        .zip(&model.kinds)
        .zip(q)
        .zip(&data.sincos);
    for (i, (((origin, kind), &qi), &sc)) in joints.enumerate() {
        // The previous frame is read where it was stored: the permuted column loads index
        // memory, and a running copy on the stack would be stored twice.
        let (done, rest) = data.frames.split_at_mut(i);
        let prev = done.last().unwrap_or(&Rt::IDENTITY);
        if let Some(f) = rest.first_mut() {
            *f = joint_frame(prev, origin, *kind, qi, sc);
        }
    }
    let last = data.frames.last().unwrap_or(&Rt::IDENTITY);
    data.base_T_tcp = last.compose(&model.last_T_tcp);
    Ok(&data.base_T_tcp)
}

/// Forward kinematics plus the geometric Jacobian at the TCP origin (rows vx vy vz wx wy wz,
/// base axes). Read it from `data.jacobian_columns()` or `data.jacobian_matrix()`.
#[inline]
pub fn jacobian(model: &RobotModel, data: &mut Data, q: &[f64]) -> Result<(), KinematicsError> {
    forward_kinematics(model, data, q)?;
    let pe = data.base_T_tcp.t;
    for ((col, f), kind) in data.jac.iter_mut().zip(&data.frames).zip(&model.kinds) {
        let z = &cols(&f.r)[2];
        *col = if kind.is_rotational() {
            let d = [pe.x - f.t.x, pe.y - f.t.y, pe.z - f.t.z];
            Vector6::new(
                z[1] * d[2] - z[2] * d[1],
                z[2] * d[0] - z[0] * d[2],
                z[0] * d[1] - z[1] * d[0],
                z[0],
                z[1],
                z[2],
            )
        } else {
            Vector6::new(z[0], z[1], z[2], 0.0, 0.0, 0.0)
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
