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

/// Columns of a rotation matrix (nalgebra's column-major storage).
type Cols = [[f64; 3]; 3];

#[inline(always)]
fn cols(r: &nalgebra::Matrix3<f64>) -> &Cols {
    &r.data.0
}

/// A 3-vector as a pair (x, y) and a scalar z: on these halves the frame arithmetic compiles
/// to fewer SIMD shuffles than on flat `[f64; 3]` (Panda frame loop alone: 941 instead of 992
/// instructions, ~9 % faster).
#[derive(Clone, Copy)]
struct V3 {
    xy: [f64; 2],
    z: f64,
}

impl V3 {
    #[inline(always)]
    fn load(a: &[f64; 3]) -> V3 {
        V3 {
            xy: [a[0], a[1]],
            z: a[2],
        }
    }

    #[inline(always)]
    fn array(self) -> [f64; 3] {
        [self.xy[0], self.xy[1], self.z]
    }

    #[inline(always)]
    fn scale(self, k: f64) -> V3 {
        V3 {
            xy: [self.xy[0] * k, self.xy[1] * k],
            z: self.z * k,
        }
    }

    #[inline(always)]
    fn add(self, o: V3) -> V3 {
        V3 {
            xy: [self.xy[0] + o.xy[0], self.xy[1] + o.xy[1]],
            z: self.z + o.z,
        }
    }

    #[inline(always)]
    fn sub(self, o: V3) -> V3 {
        V3 {
            xy: [self.xy[0] - o.xy[0], self.xy[1] - o.xy[1]],
            z: self.z - o.z,
        }
    }
}

/// `r * p` summed in the order of nalgebra's `Matrix3 * Vector3`, ((r0 p0 + r1 p1) + r2 p2), so
/// results stay bit-identical to the composed-`Rt` form.
#[inline(always)]
fn rotate(r: &Cols, p: &[f64; 3]) -> V3 {
    let v = V3::load(&r[0]).scale(p[0]);
    v.add(V3::load(&r[1]).scale(p[1]))
        .add(V3::load(&r[2]).scale(p[2]))
}

/// `a * b` (rotation part: each column of `b` rotated by `a`).
#[inline(always)]
fn compose(a: &Rt, b: &Rt) -> Rt {
    let (r, m) = (cols(&a.r), cols(&b.r));
    let t = V3::load(&a.t.into()).add(rotate(r, &b.t.into()));
    rt([rotate(r, &m[0]), rotate(r, &m[1]), rotate(r, &m[2])], t)
}

#[inline(always)]
fn rt(r: [V3; 3], t: V3) -> Rt {
    Rt {
        r: nalgebra::Matrix3::from_data(nalgebra::ArrayStorage(r.map(V3::array))),
        t: Vector3::from(t.array()),
    }
}

/// `base_T_joint` after the motion of one joint, from the previous joint frame `prev`.
#[inline(always)]
fn joint_frame(prev: &Rt, origin: &JointOrigin, kind: JointKind, qi: f64, sc: (f64, f64)) -> Rt {
    let r = cols(&prev.r);
    let t = V3::load(&prev.t.into()).add(rotate(r, &origin.translation.into()));
    if kind == JointKind::Prismatic {
        let out = origin.rotation.right_multiply(&prev.r);
        let z = V3::load(&cols(&out)[2]);
        return Rt {
            r: out,
            t: Vector3::from(t.add(z.scale(qi)).array()),
        };
    }
    let (s, c) = sc;
    // Columns (a, b, z) of prev * origin rotation; (a, b) turned by the joint angle.
    let (a, b, z, ca, sa, cb, sb) = match &origin.rotation {
        ConstRotation::SignedPermutation { src, sign } => {
            let a = V3::load(&r[src[0] as usize]);
            let b = V3::load(&r[src[1] as usize]);
            let z = V3::load(&r[src[2] as usize]).scale(sign[2]);
            // The signs fold into c and s exactly (multiplying by ±1 only flips a sign).
            (a, b, z, c * sign[0], s * sign[0], c * sign[1], s * sign[1])
        }
        ConstRotation::General(m) => {
            let m = cols(m);
            let (a, b, z) = (rotate(r, &m[0]), rotate(r, &m[1]), rotate(r, &m[2]));
            (a, b, z, c, s, c, s)
        }
    };
    let x = a.scale(ca).add(b.scale(sb));
    let y = b.scale(cb).sub(a.scale(sa));
    rt([x, y, z], t)
}

/// Computes every joint frame and the TCP pose; returns `base_T_tcp`.
#[inline]
pub fn forward_kinematics<'a>(
    model: &RobotModel,
    data: &'a mut Data,
    q: &[f64],
) -> Result<&'a Rt, KinematicsError> {
    check_dof(model, q)?;
    let n = q.len();
    let (origins, kinds, frames) = (
        &model.origins[..n],
        &model.kinds[..n],
        &mut data.frames[..n],
    );
    for i in 0..n {
        // sincos is called in the frame loop rather than in a pass of its own (the out-of-order
        // core then overlaps the sines of the next joints with this joint's frame), and first
        // in the iteration, where no vector register is live across the call. (Unused for a
        // prismatic joint: computing it anyway keeps the loop free of a branch.)
        let sc = libm::sincos(q[i]);
        // The previous frame is read where it was stored: the permuted column loads index
        // memory, and a running copy on the stack would be stored twice.
        let prev = if i == 0 {
            &Rt::IDENTITY
        } else {
            &frames[i - 1]
        };
        frames[i] = joint_frame(prev, &origins[i], kinds[i], q[i], sc);
    }
    let last = data.frames.last().unwrap_or(&Rt::IDENTITY);
    let tcp = &model.last_T_tcp;
    data.base_T_tcp = if tcp.r == Rt::IDENTITY.r {
        // A tip without a rotation of its own (the usual flange): the product would only copy.
        let t = V3::load(&last.t.into()).add(rotate(cols(&last.r), &tcp.t.into()));
        Rt {
            r: last.r,
            t: Vector3::from(t.array()),
        }
    } else {
        compose(last, tcp)
    };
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
