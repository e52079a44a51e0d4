//! Poses, rotations and their conversions at file boundaries.
//!
//! Poses are `nalgebra::Isometry3<f64>`; a variable named `a_T_b` maps points in frame b into
//! frame a. Quaternions in files are `[x, y, z, w]`; matrices in JSON are row-major.

mod interpolate;

pub use interpolate::{slerp_shortest, Se3Path};

use nalgebra::{Isometry3, Matrix3, Matrix4, Quaternion, Translation3, UnitQuaternion, Vector3};

pub type Pose = Isometry3<f64>;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SpatialError {
    #[error("{what}: value {index} is not finite ({value})")]
    NotFinite {
        what: String,
        index: usize,
        value: f64,
    },
    #[error("{what}: quaternion has norm {norm}, expected 1 (tolerance 1e-6)")]
    QuaternionNotUnit { what: String, norm: f64 },
    #[error("{what}: expected {expected} values, got {got}")]
    WrongLength {
        what: String,
        expected: usize,
        got: usize,
    },
    #[error("{what}: rotation part is not orthonormal with det +1 (error {error:e})")]
    NotARotation { what: String, error: f64 },
    #[error("{what}: last row must be [0, 0, 0, 1], got {row:?}")]
    BadHomogeneousRow { what: String, row: [f64; 4] },
}

fn check_finite(what: &str, values: &[f64]) -> Result<(), SpatialError> {
    for (index, &value) in values.iter().enumerate() {
        if !value.is_finite() {
            return Err(SpatialError::NotFinite {
                what: what.to_string(),
                index,
                value,
            });
        }
    }
    Ok(())
}

/// Unit quaternion from `[x, y, z, w]`. A norm away from 1 by more than 1e-6 is an error
/// rather than being silently normalised.
pub fn quat_from_xyzw(what: &str, q: [f64; 4]) -> Result<UnitQuaternion<f64>, SpatialError> {
    check_finite(what, &q)?;
    let quat = Quaternion::new(q[3], q[0], q[1], q[2]);
    let norm = quat.norm();
    if (norm - 1.0).abs() > 1e-6 {
        return Err(SpatialError::QuaternionNotUnit {
            what: what.to_string(),
            norm,
        });
    }
    Ok(UnitQuaternion::new_normalize(quat))
}

pub fn quat_to_xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

/// Pose from `x, y, z, qx, qy, qz, qw`.
pub fn pose_from_xyz_xyzw(what: &str, v: &[f64]) -> Result<Pose, SpatialError> {
    if v.len() != 7 {
        return Err(SpatialError::WrongLength {
            what: what.to_string(),
            expected: 7,
            got: v.len(),
        });
    }
    check_finite(what, v)?;
    let rot = quat_from_xyzw(what, [v[3], v[4], v[5], v[6]])?;
    Ok(Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        rot,
    ))
}

/// `[x, y, z, qx, qy, qz, qw]` of a pose.
pub fn pose_to_xyz_xyzw(p: &Pose) -> [f64; 7] {
    let t = p.translation.vector;
    let q = quat_to_xyzw(&p.rotation);
    [t.x, t.y, t.z, q[0], q[1], q[2], q[3]]
}

/// Row-major 4×4 matrix of a pose, as written in JSON files.
pub fn pose_to_rows(p: &Pose) -> [[f64; 4]; 4] {
    let m = p.to_homogeneous();
    let mut rows = [[0.0; 4]; 4];
    for (r, row) in rows.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = m[(r, c)];
        }
    }
    rows
}

/// Pose from a row-major 4×4 homogeneous matrix; checks orthonormality (tolerance 1e-6) and
/// the last row instead of silently re-orthonormalising.
pub fn pose_from_rows(what: &str, rows: &[[f64; 4]; 4]) -> Result<Pose, SpatialError> {
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    check_finite(what, &flat)?;
    let last = rows[3];
    if last[0].abs() > 1e-9
        || last[1].abs() > 1e-9
        || last[2].abs() > 1e-9
        || (last[3] - 1.0).abs() > 1e-9
    {
        return Err(SpatialError::BadHomogeneousRow {
            what: what.to_string(),
            row: last,
        });
    }
    let m = Matrix4::from_fn(|r, c| rows[r][c]);
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    rotation_from_matrix(what, &r)
        .map(|rot| Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), rot))
}

/// Unit quaternion of a rotation matrix that must already be a rotation (tolerance 1e-6).
pub fn rotation_from_matrix(
    what: &str,
    r: &Matrix3<f64>,
) -> Result<UnitQuaternion<f64>, SpatialError> {
    check_finite(what, r.as_slice())?;
    let ortho_err = (r.transpose() * r - Matrix3::identity()).abs().max();
    let det = r.determinant();
    if ortho_err > 1e-6 || (det - 1.0).abs() > 1e-6 {
        return Err(SpatialError::NotARotation {
            what: what.to_string(),
            error: ortho_err.max((det - 1.0).abs()),
        });
    }
    Ok(UnitQuaternion::from_matrix(r))
}

/// Rotation from URDF roll-pitch-yaw (fixed axes X, then Y, then Z: R = Rz(y) Ry(p) Rx(r)).
pub fn rotation_from_rpy(rpy: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2])
}

/// Orientation error of seed 001, Eq. (6), from unit quaternions:
/// e_o = eta_e * eps_d - eta_d * eps_e - S(eps_d) * eps_e, in the frame both are expressed in.
/// The desired quaternion is taken in the hemisphere of the current one, so the error always
/// points along the shorter rotation.
#[inline]
pub fn quaternion_error(
    current: &UnitQuaternion<f64>,
    desired: &UnitQuaternion<f64>,
) -> Vector3<f64> {
    let (eta_e, eps_e) = (current.w, current.imag());
    let (mut eta_d, mut eps_d) = (desired.w, desired.imag());
    if eta_e * eta_d + eps_e.dot(&eps_d) < 0.0 {
        eta_d = -eta_d;
        eps_d = -eps_d;
    }
    eps_d * eta_e - eps_e * eta_d - eps_d.cross(&eps_e)
}

/// Angle in radians of the rotation between two orientations (0..pi).
pub fn rotation_angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

/// Skew-symmetric matrix S(v) such that S(v) w = v × w.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_error_is_zero_at_target_and_points_along_small_rotation() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        assert!(quaternion_error(&q, &q).norm() < 1e-15);
        // The same orientation in the other hemisphere has zero error too.
        let neg = UnitQuaternion::new_unchecked(-q.into_inner());
        assert!(quaternion_error(&q, &neg).norm() < 1e-15);
        // A small rotation about world z: error ~ angle/2 * z (world axes).
        let d = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1e-3) * q;
        let e = quaternion_error(&q, &d);
        assert!((e - Vector3::new(0.0, 0.0, 0.5e-3)).norm() < 1e-9, "{e}");
    }

    #[test]
    fn rows_round_trip_and_reject_non_rotations() {
        let p = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.4, 0.5, -0.6),
        );
        let back = pose_from_rows("p", &pose_to_rows(&p)).unwrap();
        assert!((back.to_homogeneous() - p.to_homogeneous()).abs().max() < 1e-12);
        let mut rows = pose_to_rows(&p);
        rows[0][0] *= 2.0;
        assert!(matches!(
            pose_from_rows("p", &rows),
            Err(SpatialError::NotARotation { .. })
        ));
        let mut rows = pose_to_rows(&p);
        rows[3][3] = 0.5;
        assert!(matches!(
            pose_from_rows("p", &rows),
            Err(SpatialError::BadHomogeneousRow { .. })
        ));
    }

    #[test]
    fn pose_text_rejects_bad_quaternions() {
        assert!(pose_from_xyz_xyzw("t", &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).is_ok());
        assert!(matches!(
            pose_from_xyz_xyzw("t", &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0]),
            Err(SpatialError::QuaternionNotUnit { .. })
        ));
        assert!(matches!(
            pose_from_xyz_xyzw("t", &[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0]),
            Err(SpatialError::NotFinite { index: 1, .. })
        ));
        assert!(matches!(
            pose_from_xyz_xyzw("t", &[0.0; 6]),
            Err(SpatialError::WrongLength {
                expected: 7,
                got: 6,
                ..
            })
        ));
    }
}
