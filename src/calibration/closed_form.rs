//! Closed-form estimates: Park-Martin for AX = XB over all motion pairs, Shah for the
//! robot-world form `P_i X B_i = Z`, and the linear least squares for the translations.

use super::ClosedFormMethod;
use crate::spatial::Pose;
use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, SMatrix, Translation3, UnitQuaternion, Vector3,
};

/// Rotations whose angle is within this of pi have an ill-defined axis sign; Park-Martin
/// skips such pairs when enough others remain.
const NEAR_PI: f64 = 170.0 * std::f64::consts::PI / 180.0;

/// The nearest rotation (Frobenius norm) to a 3×3 matrix.
pub fn project_to_so3(m: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let svd = m.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return UnitQuaternion::identity();
    };
    let d = (u * v_t).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    UnitQuaternion::from_matrix(&r)
}

/// Every motion pair (i < j) of `P_i X B_i = Z`: `A X = X B'` with `A = P_j⁻¹ P_i` and
/// `B' = B_j B_i⁻¹`.
pub fn motion_pairs(P: &[Pose], B: &[Pose]) -> Vec<(Pose, Pose)> {
    let n = P.len();
    let mut pairs = Vec::with_capacity(n * n.saturating_sub(1) / 2);
    for i in 0..n {
        for j in i + 1..n {
            pairs.push((P[j].inverse() * P[i], B[j] * B[i].inverse()));
        }
    }
    pairs
}

/// Park-Martin rotation of AX = XB: the rotation R minimising `Σ |log R_A - R log R_B|²`
/// (orthogonal Procrustes by SVD, which stays a proper rotation even for rank-deficient data).
pub fn park_martin_rotation(motions: &[(Pose, Pose)]) -> UnitQuaternion<f64> {
    let logs = |skip_near_pi: bool| {
        let mut h = Matrix3::zeros();
        let mut used = 0usize;
        for (a, b) in motions {
            let (ra, rb) = (a.rotation, b.rotation);
            if skip_near_pi && (ra.angle() > NEAR_PI || rb.angle() > NEAR_PI) {
                continue;
            }
            h += ra.scaled_axis() * rb.scaled_axis().transpose();
            used += 1;
        }
        (h, used)
    };
    let (mut h, used) = logs(true);
    if used < 2 {
        h = logs(false).0;
    }
    project_to_so3(&h)
}

/// Park-Martin AX = XB: rotation as above, translation from `(R_A - I) t = R t_B - t_A`.
pub fn axxb_park_martin(motions: &[(Pose, Pose)]) -> Pose {
    let rot = park_martin_rotation(motions);
    let r = rot.to_rotation_matrix().into_inner();
    let m = motions.len();
    let mut a = DMatrix::zeros(3 * m, 3);
    let mut b = DVector::zeros(3 * m);
    for (k, (ma, mb)) in motions.iter().enumerate() {
        let ra = ma.rotation.to_rotation_matrix().into_inner();
        a.fixed_view_mut::<3, 3>(3 * k, 0)
            .copy_from(&(ra - Matrix3::identity()));
        let rhs = r * mb.translation.vector - ma.translation.vector;
        b.fixed_rows_mut::<3>(3 * k).copy_from(&rhs);
    }
    let t = least_squares(a, b);
    Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), rot)
}

/// Chordal mean of `R_P_i R_X R_B_i`, the rotation of Z given that of X.
pub fn target_rotation(P: &[Pose], B: &[Pose], rot_X: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let mut sum = Matrix3::zeros();
    for (p, b) in P.iter().zip(B) {
        sum += (p.rotation * rot_X * b.rotation)
            .to_rotation_matrix()
            .into_inner();
    }
    project_to_so3(&sum)
}

/// Shah's closed form for the rotations of `P_i X B_i = Z`: `R_P R_X = R_Z R_B^T` is linear
/// in `(vec R_X, vec R_Z)`; the solution is the null vector of the stacked Kronecker system.
pub fn shah_rotations(P: &[Pose], B: &[Pose]) -> (UnitQuaternion<f64>, UnitQuaternion<f64>) {
    let mut normal = SMatrix::<f64, 18, 18>::zeros();
    let eye = Matrix3::<f64>::identity();
    for (p, b) in P.iter().zip(B) {
        let rp = p.rotation.to_rotation_matrix().into_inner();
        let rb = b.rotation.to_rotation_matrix().into_inner();
        let mut k = SMatrix::<f64, 9, 18>::zeros();
        k.fixed_view_mut::<9, 9>(0, 0)
            .copy_from(&eye.kronecker(&rp));
        k.fixed_view_mut::<9, 9>(0, 9)
            .copy_from(&(-rb.kronecker(&eye)));
        normal += k.transpose() * k;
    }
    let eig = normal.symmetric_eigen();
    let (mut best, mut best_val) = (0, f64::INFINITY);
    for (i, &v) in eig.eigenvalues.iter().enumerate() {
        if v < best_val {
            best = i;
            best_val = v;
        }
    }
    let v = eig.eigenvectors.column(best);
    // vec() is column-major, as nalgebra stores matrices.
    let rx = Matrix3::from_column_slice(&v.as_slice()[0..9]);
    let rz = Matrix3::from_column_slice(&v.as_slice()[9..18]);
    let det = rx.determinant();
    let scale = if det.abs() > 0.0 {
        det.signum() / det.abs().cbrt()
    } else {
        1.0
    };
    (project_to_so3(&(rx * scale)), project_to_so3(&(rz * scale)))
}

/// Translations of X and Z given their rotations, by linear least squares over all samples:
/// `R_P_i t_X - t_Z = -R_P_i R_X t_B_i - t_P_i`.
pub fn translations(
    P: &[Pose],
    B: &[Pose],
    rot_X: &UnitQuaternion<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let n = P.len();
    let mut a = DMatrix::zeros(3 * n, 6);
    let mut rhs = DVector::zeros(3 * n);
    for (i, (p, b)) in P.iter().zip(B).enumerate() {
        let rp = p.rotation.to_rotation_matrix().into_inner();
        a.fixed_view_mut::<3, 3>(3 * i, 0).copy_from(&rp);
        a.fixed_view_mut::<3, 3>(3 * i, 3)
            .copy_from(&(-Matrix3::identity()));
        let r = -(p.rotation * rot_X * b.translation.vector) - p.translation.vector;
        rhs.fixed_rows_mut::<3>(3 * i).copy_from(&r);
    }
    let t = least_squares(a, rhs);
    (
        Vector3::new(t[0], t[1], t[2]),
        Vector3::new(t[3], t[4], t[5]),
    )
}

/// Closed-form `(X, Z)` of `P_i X B_i = Z` over all samples given.
pub fn robot_world(P: &[Pose], B: &[Pose], method: ClosedFormMethod) -> (Pose, Pose) {
    let (rot_X, rot_Z) = match method {
        ClosedFormMethod::ParkMartin => {
            let rot_X = park_martin_rotation(&motion_pairs(P, B));
            (rot_X, target_rotation(P, B, &rot_X))
        }
        ClosedFormMethod::Shah => shah_rotations(P, B),
    };
    let (t_X, t_Z) = translations(P, B, &rot_X);
    (
        Isometry3::from_parts(t_X.into(), rot_X),
        Isometry3::from_parts(t_Z.into(), rot_Z),
    )
}

/// Minimum-norm least squares (SVD): an unobservable direction gets no arbitrary value.
fn least_squares(a: DMatrix<f64>, b: DVector<f64>) -> DVector<f64> {
    let cols = a.ncols();
    let svd = a.svd(true, true);
    let smax = svd.singular_values.max();
    svd.solve(&b, smax * 1e-12)
        .unwrap_or_else(|_| DVector::zeros(cols))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(t: [f64; 3], r: [f64; 3]) -> Pose {
        Isometry3::new(Vector3::from(t), Vector3::from(r))
    }

    fn problem() -> (Vec<Pose>, Vec<Pose>, Pose, Pose) {
        let x = pose([0.05, -0.02, 0.1], [0.1, -0.3, 1.2]);
        let z = pose([0.6, 0.1, -0.2], [3.0, 0.2, -0.1]);
        let ps = [
            pose([0.4, 0.0, 0.5], [0.0, 0.0, 0.0]),
            pose([0.5, 0.1, 0.4], [0.5, 0.0, 0.2]),
            pose([0.3, -0.2, 0.6], [0.0, 0.6, -0.3]),
            pose([0.45, 0.05, 0.55], [-0.4, 0.2, 0.9]),
        ];
        let bs: Vec<Pose> = ps.iter().map(|p| (p * x).inverse() * z).collect();
        (ps.to_vec(), bs, x, z)
    }

    #[test]
    fn both_closed_forms_are_exact_on_noise_free_data() {
        let (ps, bs, x, z) = problem();
        for method in [ClosedFormMethod::ParkMartin, ClosedFormMethod::Shah] {
            let (xe, ze) = robot_world(&ps, &bs, method);
            assert!(
                (xe.to_homogeneous() - x.to_homogeneous()).abs().max() < 1e-9,
                "{method:?}"
            );
            assert!(
                (ze.to_homogeneous() - z.to_homogeneous()).abs().max() < 1e-9,
                "{method:?}"
            );
        }
        let xe = axxb_park_martin(&motion_pairs(&ps, &bs));
        assert!((xe.to_homogeneous() - x.to_homogeneous()).abs().max() < 1e-9);
    }
}
