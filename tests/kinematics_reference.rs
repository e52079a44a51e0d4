//! Forward kinematics and the Jacobian of the built-in robots against
//! - `tests/data/reference_kinematics.json` (Pinocchio on the published reference URDFs),
//! - central finite differences of our own FK (with and without a TCP offset),
//! - the `k` crate on the same built-in URDF text,
//!
//! and the conditioning measures against an SVD / eigen-decomposition computed here.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use pickcell::kinematics::{
    base_T_flange, base_T_link, forward_kinematics, jacobian, manipulability,
    smallest_singular_value, Data,
};
use pickcell::model::{RobotModel, BUILTIN_ROBOTS};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

#[derive(Deserialize)]
struct RefFile {
    robots: BTreeMap<String, RefRobot>,
}

#[derive(Deserialize)]
struct RefRobot {
    base: String,
    tip: String,
    joints: Vec<String>,
    samples: Vec<RefSample>,
}

#[derive(Deserialize)]
struct RefLink {
    position: [f64; 3],
    quaternion_xyzw: [f64; 4],
}

#[derive(Deserialize)]
struct RefSample {
    q: Vec<f64>,
    links: BTreeMap<String, RefLink>,
    position: [f64; 3],
    quaternion_xyzw: [f64; 4],
    /// Row-major.
    rotation: [[f64; 3]; 3],
    /// 6 rows (vx vy vz wx wy wz), one column per joint.
    jacobian: Vec<Vec<f64>>,
}

/// Reference entry → built-in robot, and the tolerance (m, rad, Jacobian entries).
///
/// 1e-9: our URDFs reproduce the reference kinematics exactly (same numbers; AUBO with exact
/// pi in both), so only floating-point rounding separates the two implementations
/// (~1e-15 for chains of ~1 m); 1e-9 leaves six orders of margin and still catches any
/// modelling difference (the smallest length in these URDFs is millimetres).
///
/// 1e-4 for `aubo_i3_published`: the published AUBO file writes pi as 3.1416 and pi/2 as
/// 1.5708, ours uses exact pi. The reference README measured the effect as up to 4.7e-6 m,
/// 2.5e-5 rad and 2.3e-5 in Jacobian entries over 200 random configurations; 1e-4 is four
/// times the largest of those, yet a wrong joint sign or a swapped axis would give O(0.1).
const CASES: [(&str, &str, f64); 4] = [
    ("panda", "panda", 1e-9),
    ("aubo_i3_exact_pi", "aubo_i3", 1e-9),
    ("aubo_i3_published", "aubo_i3", 1e-4),
    ("vs6556", "vs6556", 1e-9),
];

fn reference() -> RefFile {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/reference_kinematics.json"
    );
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn quat(xyzw: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        xyzw[3], xyzw[0], xyzw[1], xyzw[2],
    ))
}

fn models() -> Vec<RobotModel> {
    BUILTIN_ROBOTS
        .iter()
        .map(|b| RobotModel::builtin(b.name).unwrap())
        .collect()
}

/// Uniform inside the joint limits, shrunk by `margin` on each side (±pi for unlimited joints).
fn random_q(model: &RobotModel, rng: &mut ChaCha8Rng, margin: f64) -> Vec<f64> {
    model
        .limits
        .iter()
        .map(|l| {
            let (lo, hi) = if l.lower.is_finite() && l.upper.is_finite() {
                (l.lower, l.upper)
            } else {
                (-PI, PI)
            };
            rng.random_range(lo + margin..hi - margin)
        })
        .collect()
}

/// Franka's hand TCP: 0.1034 m along the flange z, rotated -pi/4 about z.
fn hand_tcp() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.1034),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -FRAC_PI_4),
    )
}

#[test]
fn reference_covers_every_builtin_robot() {
    let r = reference();
    let keys: Vec<&str> = r.robots.keys().map(String::as_str).collect();
    let mut expected: Vec<&str> = CASES.iter().map(|c| c.0).collect();
    expected.sort();
    assert_eq!(
        keys, expected,
        "reference robots and the cases tested here differ"
    );
    for b in &BUILTIN_ROBOTS {
        assert!(
            CASES.iter().any(|c| c.1 == b.name),
            "built-in {} has no reference",
            b.name
        );
    }
}

#[test]
fn joint_names_base_and_tip_match_the_reference() {
    let r = reference();
    for (key, name, _) in CASES {
        let rr = &r.robots[key];
        let m = RobotModel::builtin(name).unwrap();
        assert_eq!(m.joint_names, rr.joints, "{key}: joint names/order");
        assert_eq!(m.base, rr.base, "{key}: base");
        assert_eq!(m.tip, rr.tip, "{key}: tip");
        assert!(!rr.samples.is_empty(), "{key}: no samples");
    }
}

#[test]
fn fk_links_and_jacobian_match_the_reference() {
    let r = reference();
    for (key, name, tol) in CASES {
        let rr = &r.robots[key];
        let m = RobotModel::builtin(name).unwrap();
        let mut d = Data::new(&m);
        let mut worst = [0.0f64; 4];
        for (si, s) in rr.samples.iter().enumerate() {
            let ctx = format!("{key} sample {si} q={:?}", s.q);
            assert_eq!(s.q.len(), m.dof(), "{ctx}");
            // Flange.
            let f = base_T_flange(&m, &mut d, &s.q).unwrap();
            let dp = (f.translation.vector - Vector3::from(s.position)).norm();
            let da = f.rotation.angle_to(&quat(s.quaternion_xyzw));
            let rot = f.rotation.to_rotation_matrix().into_inner();
            let dr = (rot - Matrix3::from_fn(|i, j| s.rotation[i][j]))
                .abs()
                .max();
            assert!(dp <= tol, "{ctx}: flange position off by {dp:e}");
            assert!(da <= tol, "{ctx}: flange orientation off by {da:e} rad");
            assert!(dr <= tol, "{ctx}: flange rotation matrix off by {dr:e}");
            // Without a TCP the TCP is the flange.
            let tcp = forward_kinematics(&m, &mut d, &s.q).unwrap().to_pose();
            assert!(
                (tcp.translation.vector - f.translation.vector).norm() < 1e-15,
                "{ctx}"
            );
            // Every chain link of the reference, and nothing more or less on our chain.
            let ours: Vec<&str> = m.links.iter().map(|l| l.name.as_str()).collect();
            let mut theirs: Vec<&str> = s.links.keys().map(String::as_str).collect();
            let mut ours_sorted = ours.clone();
            ours_sorted.sort();
            theirs.sort();
            assert_eq!(ours_sorted, theirs, "{ctx}: chain links");
            for (link, lp) in &s.links {
                let p = base_T_link(&m, &mut d, &s.q, link).unwrap();
                let dp = (p.translation.vector - Vector3::from(lp.position)).norm();
                let da = p.rotation.angle_to(&quat(lp.quaternion_xyzw));
                assert!(dp <= tol, "{ctx}: link {link} position off by {dp:e}");
                assert!(
                    da <= tol,
                    "{ctx}: link {link} orientation off by {da:e} rad"
                );
                worst[2] = worst[2].max(dp.max(da));
            }
            // Jacobian.
            jacobian(&m, &mut d, &s.q).unwrap();
            let j = d.jacobian_matrix();
            assert_eq!(s.jacobian.len(), 6, "{ctx}");
            for (row, ref_row) in s.jacobian.iter().enumerate() {
                assert_eq!(ref_row.len(), m.dof(), "{ctx}");
                for (col, &v) in ref_row.iter().enumerate() {
                    let e = (j[(row, col)] - v).abs();
                    assert!(
                        e <= tol,
                        "{ctx}: J[{row},{col}] = {} vs {v} (off by {e:e})",
                        j[(row, col)]
                    );
                    worst[3] = worst[3].max(e);
                }
            }
            worst[0] = worst[0].max(dp);
            worst[1] = worst[1].max(da);
        }
        eprintln!(
            "{key}: worst flange position {:.1e} m, orientation {:.1e} rad, link pose {:.1e}, Jacobian {:.1e}",
            worst[0], worst[1], worst[2], worst[3]
        );
    }
}

#[test]
fn panda_ready_pose_matches_the_published_value() {
    // reference_robots/README.md, section 1: independent of the JSON file.
    let m = RobotModel::builtin("panda").unwrap();
    let mut d = Data::new(&m);
    let q = [
        0.0,
        -FRAC_PI_4,
        0.0,
        -3.0 * FRAC_PI_4,
        0.0,
        FRAC_PI_2,
        FRAC_PI_4,
    ];
    assert!(m.within_limits(&q));
    let f = base_T_flange(&m, &mut d, &q).unwrap();
    // The README prints 14 digits: 1e-12 covers that rounding.
    let p = Vector3::new(0.30689056659294, 0.0, 0.59028205230284);
    assert!(
        (f.translation.vector - p).norm() < 1e-12,
        "{}",
        f.translation.vector
    );
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let r = Matrix3::new(s, -s, 0.0, -s, -s, 0.0, 0.0, 0.0, -1.0);
    assert!(
        (f.rotation.to_rotation_matrix().into_inner() - r)
            .abs()
            .max()
            < 1e-12
    );
    // With the hand TCP the README gives the familiar z = 0.486882 (6 digits).
    let m = m.with_tcp(&hand_tcp()).unwrap();
    let tcp = forward_kinematics(&m, &mut Data::new(&m), &q).unwrap().t;
    assert!((tcp.z - 0.486882).abs() < 1e-6, "{tcp}");
}

#[test]
fn vs6556_published_poses() {
    // reference_robots/README.md, section 3: q = 0 flange at (-0.015, 0, 0.980), identity;
    // q3 = +pi/2 flange at (0.450, 0, 0.695) with flange z along +x. Exact sums of the DH
    // lengths; 1e-12 is rounding.
    let m = RobotModel::builtin("vs6556").unwrap();
    let mut d = Data::new(&m);
    let f = base_T_flange(&m, &mut d, &[0.0; 6]).unwrap();
    assert!((f.translation.vector - Vector3::new(-0.015, 0.0, 0.98)).norm() < 1e-12);
    assert!(f.rotation.angle() < 1e-12);
    let f = base_T_flange(&m, &mut d, &[0.0, 0.0, FRAC_PI_2, 0.0, 0.0, 0.0]).unwrap();
    assert!(
        (f.translation.vector - Vector3::new(0.45, 0.0, 0.695)).norm() < 1e-12,
        "{}",
        f.translation.vector
    );
    assert!((f.rotation * Vector3::z() - Vector3::x()).norm() < 1e-12);
}

/// The Jacobian by central differences of FK: linear part from TCP positions, angular part from
/// log(R(q+h) R(q-h)^T) / 2h (base axes).
fn numeric_jacobian(m: &RobotModel, d: &mut Data, q: &[f64], h: f64) -> DMatrix<f64> {
    let mut j = DMatrix::zeros(6, m.dof());
    let mut qq = q.to_vec();
    for i in 0..m.dof() {
        qq[i] = q[i] + h;
        let plus = forward_kinematics(m, d, &qq).unwrap().to_pose();
        qq[i] = q[i] - h;
        let minus = forward_kinematics(m, d, &qq).unwrap().to_pose();
        qq[i] = q[i];
        let v = (plus.translation.vector - minus.translation.vector) / (2.0 * h);
        let w = (plus.rotation * minus.rotation.inverse()).scaled_axis() / (2.0 * h);
        for r in 0..3 {
            j[(r, i)] = v[r];
            j[(r + 3, i)] = w[r];
        }
    }
    j
}

#[test]
fn jacobian_matches_finite_differences() {
    // h = 1e-5: truncation error h^2/6 |d^3 p/dq^3| ~ 2e-11 for ~1 m arms, rounding
    // eps/h ~ 2e-11; 1e-8 leaves ~500x margin and still catches a column off by a lever arm
    // of 10 nm.
    let h = 1e-5;
    let tol = 1e-8;
    let mut rng = ChaCha8Rng::seed_from_u64(20240601);
    for base in models() {
        for tcp in [None, Some(hand_tcp())] {
            let m = match tcp {
                Some(t) => base.clone().with_tcp(&t).unwrap(),
                None => base.clone(),
            };
            let mut d = Data::new(&m);
            let mut worst = 0.0f64;
            for _ in 0..50 {
                let q = random_q(&m, &mut rng, 0.0);
                jacobian(&m, &mut d, &q).unwrap();
                let j = d.jacobian_matrix();
                let jn = numeric_jacobian(&m, &mut d, &q, h);
                let e = (&j - &jn).abs().max();
                worst = worst.max(e);
                assert!(
                    e < tol,
                    "{} tcp={:?} q={q:?}: |J - J_fd| = {e:e}\n{j}\n{jn}",
                    m.name,
                    tcp.is_some()
                );
            }
            eprintln!(
                "{} tcp={}: worst |J - J_fd| = {worst:.1e}",
                m.name,
                tcp.is_some()
            );
        }
    }
}

#[test]
fn tcp_offset_composes_with_the_flange() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for base in models() {
        let m = base.clone().with_tcp(&hand_tcp()).unwrap();
        assert!(
            (m.flange_T_tcp().to_homogeneous() - hand_tcp().to_homogeneous())
                .abs()
                .max()
                < 1e-15
        );
        let mut d = Data::new(&m);
        for _ in 0..20 {
            let q = random_q(&m, &mut rng, 0.0);
            let want = base_T_flange(&m, &mut d, &q).unwrap() * hand_tcp();
            let got = forward_kinematics(&m, &mut d, &q).unwrap().to_pose();
            // Same products in another order: rounding only.
            assert!((got.translation.vector - want.translation.vector).norm() < 1e-14);
            assert!(got.rotation.angle_to(&want.rotation) < 1e-14);
            // The flange pose does not depend on the TCP.
            let plain = base_T_flange(&base, &mut Data::new(&base), &q).unwrap();
            let f = base_T_flange(&m, &mut d, &q).unwrap();
            assert!((plain.translation.vector - f.translation.vector).norm() < 1e-15);
        }
    }
}

#[test]
fn fk_and_jacobian_match_the_k_crate() {
    use k::nalgebra as kna;
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for b in &BUILTIN_ROBOTS {
        let m = RobotModel::builtin(b.name).unwrap();
        let mut d = Data::new(&m);
        let robot = urdf_rs::read_from_string(b.urdf).unwrap();
        let tree = k::Chain::<f64>::from(&robot);
        let tip = tree.find_link(b.flange).expect("flange in k tree");
        let arm = k::SerialChain::from_end(tip);
        let names: Vec<String> = arm.iter_joints().map(|j| j.name.clone()).collect();
        assert_eq!(names, m.joint_names, "{}: k's movable joints", b.name);
        for _ in 0..50 {
            // k refuses positions outside the limits: stay 1e-6 inside.
            let q = random_q(&m, &mut rng, 1e-6);
            arm.set_joint_positions(&q).unwrap();
            arm.update_transforms();
            let world_T_tip = arm.end_transform();
            let base_node = tree.find_link(b.base).unwrap();
            let world_T_base = base_node.world_transform().unwrap();
            let base_T_tip: kna::Isometry3<f64> = world_T_base.inverse() * world_T_tip;
            let kt = base_T_tip.translation.vector;
            let kr = base_T_tip.rotation.to_rotation_matrix();
            let kr = kr.matrix();

            let f = base_T_flange(&m, &mut d, &q).unwrap();
            let ours_r = f.rotation.to_rotation_matrix().into_inner();
            // Two double-precision implementations of the same products: 1e-12.
            for i in 0..3 {
                assert!(
                    (f.translation.vector[i] - kt[i]).abs() < 1e-12,
                    "{} q={q:?}",
                    b.name
                );
                for jj in 0..3 {
                    assert!(
                        (ours_r[(i, jj)] - kr[(i, jj)]).abs() < 1e-12,
                        "{} q={q:?}",
                        b.name
                    );
                }
            }
            // k's Jacobian is in world axes at the tip; rotate it into base axes.
            let kj = k::jacobian(&arm);
            let wr = world_T_base.rotation.to_rotation_matrix();
            let wr = wr.matrix();
            jacobian(&m, &mut d, &q).unwrap();
            let j = d.jacobian_matrix();
            for c in 0..m.dof() {
                for part in [0usize, 3] {
                    let wv = Vector3::new(kj[(part, c)], kj[(part + 1, c)], kj[(part + 2, c)]);
                    let r = Matrix3::from_fn(|i, jj| wr[(i, jj)]);
                    let bv = r.transpose() * wv;
                    for i in 0..3 {
                        let e = (j[(part + i, c)] - bv[i]).abs();
                        assert!(
                            e < 1e-12,
                            "{} q={q:?}: J[{},{c}] off by {e:e}",
                            b.name,
                            part + i
                        );
                    }
                }
            }
        }
    }
}

/// Singular values of J (descending) by an SVD computed here.
fn singular_values(j: &DMatrix<f64>) -> Vec<f64> {
    let mut s: Vec<f64> = j
        .clone()
        .svd(false, false)
        .singular_values
        .iter()
        .copied()
        .collect();
    s.sort_by(|a, b| b.partial_cmp(a).unwrap());
    s
}

#[test]
fn manipulability_and_smallest_singular_value_match_an_svd() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for m in models() {
        let mut d = Data::new(&m);
        for _ in 0..50 {
            let q = random_q(&m, &mut rng, 0.0);
            jacobian(&m, &mut d, &q).unwrap();
            let j = d.jacobian_matrix();
            let s = singular_values(&j);
            assert_eq!(s.len(), 6);
            // sqrt(det(J J^T)) = product of the 6 singular values.
            let prod: f64 = s.iter().product();
            let w = manipulability(&d);
            // det of a 6x6 by LU vs product of singular values: relative rounding ~1e-13 for
            // these well-scaled matrices; 1e-9 relative (+1e-15 absolute near 0).
            assert!(
                (w - prod).abs() <= 1e-9 * prod + 1e-15,
                "{} q={q:?}: {w} vs {prod}",
                m.name
            );
            // Smallest singular value, cross-checked also by the eigenvalues of J J^T.
            let smin = smallest_singular_value(&d);
            assert!(
                (smin - s[5]).abs() <= 1e-12,
                "{}: {smin} vs {}",
                m.name,
                s[5]
            );
            let eig = (&j * j.transpose()).symmetric_eigen().eigenvalues;
            let lmin = eig.iter().copied().fold(f64::INFINITY, f64::min).max(0.0);
            // sqrt of an eigenvalue with absolute error ~1e-15: error ~1e-15 / (2 sigma).
            assert!(
                (smin - lmin.sqrt()).abs() <= 1e-9 + 1e-15 / smin.max(1e-12),
                "{}: {smin} vs {}",
                m.name,
                lmin.sqrt()
            );
        }
    }
}

#[test]
fn conditioning_vanishes_at_known_singularities() {
    // VS-6556 at q = 0: arm straight up, q5 = 0 puts the J4 and J6 axes on the same line
    // (both along z through x = -0.015): two equal Jacobian columns, rank 5.
    // Panda at q = 0 (kinematically; joint 4's limits exclude it): joints 1, 3 and 5 all lie
    // on the base z axis (the a = +-0.0825 offsets of joints 4 and 5 cancel), three equal
    // columns, rank <= 5 < 6.
    // AUBO-i3 at q = 0 (straight up): shoulder, elbow and wrist-1 axes are parallel and in one
    // plane with the arm stretched (elbow singularity).
    // Exact singularities: the smallest singular value is rounding, ~1e-16; 1e-10 tolerance.
    for (name, q) in [
        ("vs6556", vec![0.0; 6]),
        ("panda", vec![0.0; 7]),
        ("aubo_i3", vec![0.0; 6]),
    ] {
        let m = RobotModel::builtin(name).unwrap();
        let mut d = Data::new(&m);
        jacobian(&m, &mut d, &q).unwrap();
        let s = singular_values(&d.jacobian_matrix());
        assert!(s[5] < 1e-10, "{name}: SVD sigma_min = {:e}", s[5]);
        assert!(smallest_singular_value(&d) < 1e-10, "{name}");
        assert!(
            manipulability(&d) < 1e-10,
            "{name}: w = {:e}",
            manipulability(&d)
        );
    }
    // And a regular configuration of each is far from singular (sanity of the measure).
    for (name, q) in [
        ("vs6556", vec![0.0, 0.3, 1.2, 0.0, 0.8, 0.0]),
        (
            "panda",
            vec![
                0.0,
                -FRAC_PI_4,
                0.0,
                -3.0 * FRAC_PI_4,
                0.0,
                FRAC_PI_2,
                FRAC_PI_4,
            ],
        ),
        ("aubo_i3", vec![0.0, 0.3, 1.5, 0.5, 1.2, 0.0]),
    ] {
        let m = RobotModel::builtin(name).unwrap();
        let mut d = Data::new(&m);
        jacobian(&m, &mut d, &q).unwrap();
        assert!(
            smallest_singular_value(&d) > 1e-2,
            "{name}: {}",
            smallest_singular_value(&d)
        );
        assert!(manipulability(&d) > 1e-6, "{name}: {}", manipulability(&d));
    }
}
