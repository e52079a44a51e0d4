//! Time laws, grasp and re-view paths, and their CLIK tracking on the three built-in robots.
//! Everything a plan claims is re-measured here: poses by forward kinematics of the recorded
//! joint positions, velocities and accelerations from the samples, singular values by SVD.
#![allow(non_snake_case)]

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use pickcell::kinematics::{forward_kinematics, jacobian, smallest_singular_value, Data};
use pickcell::model::RobotModel;
use pickcell::spatial::Pose;
use pickcell::trajectory::{
    plan_grasp, plan_review_circle, quintic_normalised, track, write_trajectory_csv, AfterLift,
    CartesianLimits, CartesianPath, GraspPath, GraspPathSpec, LimitKind, Phase, PlanSettings,
    QuinticTimeLaw, ReviewArc, ReviewCirclePath, TrackStatus, Trajectory, TrajectoryError,
    QUINTIC_PEAK_ACCELERATION, QUINTIC_PEAK_VELOCITY,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

const ROBOTS: [&str; 3] = ["panda", "aubo_i3", "vs6556"];

/// A view configuration per robot: the TCP about 0.4-0.5 m above the table, z pointing down,
/// away from singularities and joint limits.
fn view_q(name: &str) -> Vec<f64> {
    match name {
        "panda" => vec![0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785],
        "aubo_i3" => vec![0.0, -0.126, 1.155, 0.289, 1.571, 0.0],
        "vs6556" => vec![0.0, 0.095, 2.014, 0.0, 1.033, 0.0],
        _ => unreachable!(),
    }
}

/// Box (base frame) in front of each robot that grasps are sampled from.
fn grasp_box(name: &str) -> ([f64; 3], [f64; 3]) {
    match name {
        "panda" => ([0.38, -0.20, 0.12], [0.58, 0.20, 0.32]),
        "aubo_i3" => ([0.30, -0.25, 0.10], [0.45, 0.05, 0.25]),
        "vs6556" => ([0.38, -0.18, 0.12], [0.52, 0.18, 0.30]),
        _ => unreachable!(),
    }
}

fn fk(m: &RobotModel, q: &[f64]) -> Pose {
    forward_kinematics(m, &mut Data::new(m), q)
        .unwrap()
        .to_pose()
}

fn down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI)
}

/// A grasp in the robot's box: the view orientation turned about the vertical by up to
/// ±1.2 rad and tilted by up to ~0.3 rad, so the approach axis points roughly down.
fn random_grasp(name: &str, view: &Pose, rng: &mut ChaCha8Rng) -> Pose {
    let (lo, hi) = grasp_box(name);
    let p = Vector3::from_fn(|i, _| rng.random_range(lo[i]..hi[i]));
    let tilt = UnitQuaternion::from_scaled_axis(Vector3::new(
        rng.random_range(-0.2..0.2),
        rng.random_range(-0.2..0.2),
        0.0,
    ));
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-1.2..1.2));
    Pose::from_parts(Translation3::from(p), tilt * yaw * view.rotation)
}

fn position_error(a: &Pose, b: &Pose) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

fn angle_error(a: &Pose, b: &Pose) -> f64 {
    a.rotation.angle_to(&b.rotation)
}

/// Re-checks every sample of a trajectory against the model's limits and the settings'
/// thresholds, from the samples alone (poses by FK, accelerations from velocity differences,
/// the integration from position differences, singular values by SVD every 10 samples).
fn assert_within_limits(m: &RobotModel, traj: &Trajectory, s: &PlanSettings, what: &str) {
    let n = m.dof();
    let dt = traj.dt;
    let mut data = Data::new(m);
    let rel = 1e-9;
    for k in 0..traj.len() {
        let q = traj.q_at(k);
        let qd = traj.qdot_at(k);
        let t = traj.t[k];
        assert!(
            (t - k as f64 * dt).abs() < 1e-12,
            "{what}: sample {k} at t = {t}"
        );
        for i in 0..n {
            let l = &m.limits[i];
            assert!(
                l.contains(q[i]),
                "{what}: t = {t}: joint {i} at {} outside [{}, {}]",
                q[i],
                l.lower,
                l.upper
            );
            let v = l.velocity.unwrap();
            assert!(
                qd[i].abs() <= v * (1.0 + rel),
                "{what}: t = {t}: joint {i} velocity {} > {v}",
                qd[i]
            );
            let prev = if k == 0 { 0.0 } else { traj.qdot_at(k - 1)[i] };
            let acc = (qd[i] - prev) / dt;
            let a = l.acceleration.unwrap();
            assert!(
                acc.abs() <= a * (1.0 + rel) + 1e-9,
                "{what}: t = {t}: joint {i} acceleration {acc} > {a}"
            );
            assert!(
                (traj.qddot_at(k)[i] - acc).abs() <= 1e-9 * (1.0 + acc.abs()),
                "{what}: qddot column"
            );
            assert!(
                qd[i].abs() * dt <= s.max_joint_step,
                "{what}: t = {t}: joint {i} jumps"
            );
            if k + 1 < traj.len() {
                let next = traj.q_at(k + 1)[i];
                assert!(
                    (next - q[i] - qd[i] * dt).abs() < 1e-12,
                    "{what}: q is not the integral of qdot at t = {t}"
                );
            }
        }
        let reached = fk(m, q);
        assert!(
            position_error(&reached, &traj.reached[k]) < 1e-12,
            "{what}: reached column at t = {t}"
        );
        let ep = position_error(&reached, &traj.desired[k]);
        let eo = angle_error(&reached, &traj.desired[k]);
        assert!(
            ep <= s.max_position_error && eo <= s.max_orientation_error,
            "{what}: t = {t}: tracking error {ep:e} m {eo:e} rad"
        );
        assert!(
            (ep - traj.position_error[k]).abs() < 1e-12,
            "{what}: position error column"
        );
        assert!(
            (eo - traj.orientation_error[k]).abs() < 1e-7,
            "{what}: orientation error column"
        );
        if k % 10 == 0 {
            jacobian(m, &mut data, q).unwrap();
            let sigma = smallest_singular_value(&data);
            assert!(
                sigma >= s.min_singular_value,
                "{what}: t = {t}: sigma_min {sigma} (SVD)"
            );
            assert!(
                (sigma - traj.sigma_min[k]).abs() < 1e-3 * sigma.max(1.0),
                "{what}: sigma column {} vs SVD {sigma}",
                traj.sigma_min[k]
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Time law

#[test]
fn quintic_boundary_conditions_and_peak_values() {
    for (l, t) in [(0.3, 1.7), (1.0, 1.0), (0.05, 0.4), (2.5, 3.3)] {
        let law = QuinticTimeLaw::new(l, t).unwrap();
        let (s0, v0, a0) = law.eval(0.0);
        let (s1, v1, a1) = law.eval(t);
        assert!(
            s0.abs() < 1e-15 && v0.abs() < 1e-15 && a0.abs() < 1e-15,
            "start {s0} {v0} {a0}"
        );
        assert!(
            (s1 - l).abs() < 1e-12 && v1.abs() < 1e-12 && a1.abs() < 1e-12,
            "end {s1} {v1} {a1}"
        );
        // Held outside [0, T].
        assert_eq!(law.eval(-0.1), (0.0, 0.0, 0.0));
        assert_eq!(law.eval(t + 0.1), (l, 0.0, 0.0));
        // Peaks found by dense sampling of finite differences of s(t) alone.
        let n = 200_000;
        let h = t / n as f64;
        let s = |k: usize| law.eval(k as f64 * h).0;
        let (mut vmax, mut amax) = (0.0f64, 0.0f64);
        for k in 1..n {
            let v = (s(k + 1) - s(k - 1)) / (2.0 * h);
            let a = (s(k + 1) - 2.0 * s(k) + s(k - 1)) / (h * h);
            vmax = vmax.max(v.abs());
            amax = amax.max(a.abs());
            // The analytic derivatives agree with the differences.
            let (_, va, aa) = law.eval(k as f64 * h);
            assert!(
                (va - v).abs() < 1e-6 * (1.0 + v.abs()),
                "velocity at t = {}",
                k as f64 * h
            );
            if k % 1000 == 0 {
                assert!(
                    (aa - a).abs() < 1e-3 * (1.0 + a.abs()),
                    "acceleration at t = {}: {aa} vs {a}",
                    k as f64 * h
                );
            }
        }
        let v_expected = 15.0 * l / (8.0 * t);
        let a_expected = 10.0 * l / (3f64.sqrt() * t * t);
        assert!(
            (vmax - v_expected).abs() < 1e-6 * v_expected,
            "peak velocity {vmax} vs {v_expected}"
        );
        assert!(
            (amax - a_expected).abs() < 1e-4 * a_expected,
            "peak acceleration {amax} vs {a_expected}"
        );
        assert!((law.peak_velocity() - v_expected).abs() < 1e-12 * v_expected);
        assert!((law.peak_acceleration() - a_expected).abs() < 1e-12 * a_expected);
    }
}

#[test]
fn quintic_duration_from_limits_meets_the_binding_limit() {
    // Velocity-bound (long move, high acceleration) and acceleration-bound cases.
    for (l, v, a) in [(1.0, 0.2, 10.0), (0.1, 5.0, 0.5), (0.4, 0.5, 1.0)] {
        let law = QuinticTimeLaw::from_limits(l, v, a).unwrap();
        let t = law.duration;
        assert!(
            (t - (15.0 * l / (8.0 * v)).max((10.0 * l / (3f64.sqrt() * a)).sqrt())).abs() < 1e-12
        );
        assert!(law.peak_velocity() <= v * (1.0 + 1e-12));
        assert!(law.peak_acceleration() <= a * (1.0 + 1e-12));
        let tight = (law.peak_velocity() / v).max(law.peak_acceleration() / a);
        assert!(
            (tight - 1.0).abs() < 1e-12,
            "one limit is met exactly, got {tight}"
        );
    }
    assert_eq!(QuinticTimeLaw::min_duration(0.0, 1.0, 1.0).unwrap(), 0.0);
    assert!(matches!(
        QuinticTimeLaw::min_duration(-0.1, 1.0, 1.0),
        Err(TrajectoryError::InvalidInput { .. })
    ));
    assert!(QuinticTimeLaw::min_duration(0.1, 0.0, 1.0).is_err());
    assert!(QuinticTimeLaw::min_duration(0.1, 1.0, -1.0).is_err());
    assert!(QuinticTimeLaw::min_duration(0.1, f64::NAN, 1.0).is_err());
    assert!(QuinticTimeLaw::min_duration(0.1, 1.0, f64::INFINITY).is_err());
    // Normalised form: σ(1/2) = 1/2 by symmetry, the documented peak constants.
    assert!((quintic_normalised(0.5).0 - 0.5).abs() < 1e-15);
    assert!((quintic_normalised(0.5).1 - QUINTIC_PEAK_VELOCITY).abs() < 1e-15);
    assert!((QUINTIC_PEAK_ACCELERATION - 10.0 / 3f64.sqrt()).abs() < 1e-15);
}

// ---------------------------------------------------------------------------------------------
// Grasp path geometry

fn test_spec() -> GraspPathSpec {
    PlanSettings::default().grasp_path_spec()
}

fn sample_poses() -> (Pose, Pose, Pose) {
    let view = Pose::from_parts(
        Translation3::new(0.45, 0.02, 0.50),
        UnitQuaternion::from_euler_angles(0.1, -0.05, 0.3) * down(),
    );
    let grasp = Pose::from_parts(
        Translation3::new(0.55, -0.12, 0.15),
        UnitQuaternion::from_euler_angles(-0.2, 0.15, -0.9) * down(),
    );
    let place = Pose::from_parts(
        Translation3::new(0.20, 0.40, 0.30),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 1.2) * down(),
    );
    (view, grasp, place)
}

/// Velocity of a pose path by central differences: (v, ω) in base axes.
fn fd_twist(path: &dyn CartesianPath, t: f64, h: f64) -> (Vector3<f64>, Vector3<f64>) {
    let a = path.point_at(t - h).0.pose;
    let b = path.point_at(t + h).0.pose;
    let v = (b.translation.vector - a.translation.vector) / (2.0 * h);
    let w = (b.rotation * a.rotation.inverse()).scaled_axis() / (2.0 * h);
    (v, w)
}

#[test]
fn grasp_path_follows_eq4_and_its_twist_matches_finite_differences() {
    let (view, grasp, place) = sample_poses();
    let spec = test_spec();
    let path = GraspPath::new(&view, &grasp, &AfterLift::ToPlace(place), &spec).unwrap();
    let names: Vec<Phase> = path.phases().iter().map(|p| p.phase).collect();
    assert_eq!(
        names,
        [
            Phase::ViewToApproach,
            Phase::ApproachToGrasp,
            Phase::Lift,
            Phase::ToPlace
        ]
    );
    let z_g = grasp.rotation * Vector3::z();
    let p_a = grasp.translation.vector - z_g * spec.approach_distance;
    let (t_a, t_f) = (path.t_a(), path.t_f());
    let at = |t: f64| path.point_at(t).0.pose;
    assert!(position_error(&at(0.0), &view) < 1e-15 && angle_error(&at(0.0), &view) < 1e-12);
    assert!(
        (at(t_a).translation.vector - p_a).norm() < 1e-12,
        "p_a at t_a"
    );
    assert!(angle_error(&at(t_a), &grasp) < 1e-9, "R_g at t_a");
    assert!(position_error(&at(t_f), &grasp) < 1e-12, "p_g at t_f");
    // Eq. (4): on the straight line p0 → p_a, then p_a → p_g; orientation held after t_a.
    for k in 1..50 {
        let t = t_a * k as f64 / 50.0;
        let p = at(t).translation.vector - view.translation.vector;
        let dir = (p_a - view.translation.vector).normalize();
        assert!(
            (p - dir * p.dot(&dir)).norm() < 1e-12,
            "far segment leaves the line at {t}"
        );
        let t2 = t_a + (t_f - t_a) * k as f64 / 50.0;
        let p2 = at(t2).translation.vector - p_a;
        assert!(
            (p2 - z_g * p2.dot(&z_g)).norm() < 1e-12,
            "near segment leaves the approach axis at {t2}"
        );
        assert!(
            angle_error(&at(t2), &grasp) < 1e-9,
            "orientation not held at {t2}"
        );
        // The orientation follows the position's normalised law: same fraction of the arc.
        let frac_p = p.norm() / (p_a - view.translation.vector).norm();
        let frac_r =
            view.rotation.angle_to(&at(t).rotation) / view.rotation.angle_to(&grasp.rotation);
        assert!(
            (frac_p - frac_r).abs() < 1e-9,
            "slerp fraction {frac_r} vs position fraction {frac_p}"
        );
    }
    // Lift back along the approach axis, then the place pose.
    let lift = path.base_T_lift;
    assert!(
        (lift.translation.vector - (grasp.translation.vector - z_g * spec.lift_distance)).norm()
            < 1e-12
    );
    assert!(
        position_error(&at(path.duration()), &place) < 1e-12
            && angle_error(&at(path.duration()), &place) < 1e-9
    );
    // The twist is the derivative of the pose, everywhere, boundaries included.
    let h = 1e-6;
    let mut worst = (0.0f64, 0.0f64);
    let n = 2000;
    for k in 1..n {
        let t = path.duration() * k as f64 / n as f64;
        let (pt, _) = path.point_at(t);
        let (v, w) = fd_twist(&path, t, h);
        worst.0 = worst.0.max((pt.linear_velocity - v).norm());
        worst.1 = worst.1.max((pt.angular_velocity - w).norm());
    }
    for t in [t_a, t_f, path.phases()[2].end] {
        let (pt, _) = path.point_at(t);
        assert!(
            pt.linear_velocity.norm() < 1e-12 && pt.angular_velocity.norm() < 1e-12,
            "at rest at {t}"
        );
    }
    assert!(
        worst.0 < 1e-7 && worst.1 < 1e-7,
        "twist vs finite differences: {worst:?}"
    );
    // Every segment keeps its Cartesian limits, one of them met exactly.
    for seg in path.segments() {
        let (mut v, mut w) = (0.0f64, 0.0f64);
        for k in 0..=4000 {
            let (pt, _) = path.point_at(seg.start + seg.duration * k as f64 / 4000.0);
            v = v.max(pt.linear_velocity.norm());
            w = w.max(pt.angular_velocity.norm());
        }
        assert!(
            v <= seg.limits.linear_velocity * (1.0 + 1e-9),
            "{}: {v}",
            seg.phase
        );
        assert!(
            w <= seg.limits.angular_velocity * (1.0 + 1e-9),
            "{}: {w}",
            seg.phase
        );
        // Durations are whole ticks of dt, at most one tick above the shortest.
        let ticks = seg.duration / spec.tick.unwrap();
        assert!(
            (ticks - ticks.round()).abs() < 1e-6
                && seg.duration - seg.min_duration < spec.tick.unwrap() + 1e-12
        );
    }
}

#[test]
fn explicit_times_are_used_or_rejected_with_the_limit() {
    let (view, grasp, _) = sample_poses();
    let base = GraspPath::new(&view, &grasp, &AfterLift::Stop, &test_spec()).unwrap();
    let (t_a0, t_f0) = (base.t_a(), base.t_f());
    let slow = GraspPathSpec {
        t_a: Some(t_a0 + 0.5),
        t_f: Some(t_f0 + 1.5),
        ..test_spec()
    };
    let p = GraspPath::new(&view, &grasp, &AfterLift::Stop, &slow).unwrap();
    assert!((p.t_a() - (t_a0 + 0.5)).abs() < 1e-9 && (p.t_f() - (t_f0 + 1.5)).abs() < 1e-9);
    let fast_a = GraspPathSpec {
        t_a: Some(t_a0 * 0.8),
        ..test_spec()
    };
    match GraspPath::new(&view, &grasp, &AfterLift::Stop, &fast_a) {
        Err(e @ TrajectoryError::ExplicitTimeTooShort { name: "t_a", .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("t_a") && msg.contains("limits"), "{msg}");
        }
        other => panic!("expected t_a too short, got {other:?}"),
    }
    let fast_f = GraspPathSpec {
        t_f: Some(t_a0 + (t_f0 - t_a0) * 0.5),
        ..test_spec()
    };
    assert!(matches!(
        GraspPath::new(&view, &grasp, &AfterLift::Stop, &fast_f),
        Err(TrajectoryError::ExplicitTimeTooShort { name: "t_f", .. })
    ));
    let inverted = GraspPathSpec {
        t_a: Some(2.0),
        t_f: Some(1.0),
        ..test_spec()
    };
    assert!(matches!(
        GraspPath::new(&view, &grasp, &AfterLift::Stop, &inverted),
        Err(TrajectoryError::InvalidSettings(_))
    ));
}

// ---------------------------------------------------------------------------------------------
// Re-view circle

fn look_at(camera: Vector3<f64>, centre: Vector3<f64>, up: Vector3<f64>) -> UnitQuaternion<f64> {
    let z = (centre - camera).normalize();
    let x = up.cross(&z).normalize();
    let y = z.cross(&x);
    UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]))
}

#[test]
fn review_circle_keeps_the_optical_axis_on_the_centre() {
    let centre = Vector3::new(0.5, 0.05, 0.1);
    let cam0 = Vector3::new(0.45, 0.0, 0.45);
    let base_T_cam0 = Pose::from_parts(
        Translation3::from(cam0),
        look_at(cam0, centre, Vector3::x()),
    );
    let tcp_T_cam = Pose::from_parts(
        Translation3::new(0.05, 0.0, -0.03),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2),
    );
    let limits = PlanSettings::default().far;
    // The end: the start offset turned by 0.6 rad about the vertical, moved to 0.3 m from the
    // centre along its line of sight, looking at the centre.
    let turned = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.6) * (cam0 - centre);
    let cam1 = centre + turned.normalize() * 0.3;
    let arc = ReviewArc {
        centre,
        axis: Vector3::new(0.0, 0.0, 2.0),
        angle: 0.6,
        end: Some(Pose::from_parts(
            Translation3::from(cam1),
            look_at(cam1, centre, Vector3::x()),
        )),
    };
    let path = ReviewCirclePath::new(&base_T_cam0, &tcp_T_cam, &arc, &limits, Some(1e-3)).unwrap();
    assert!(path.initial_misalignment() < 1e-9);
    let d = path.duration();
    let cam_at = |t: f64| path.camera_pose_at(t);
    for k in 0..=100 {
        let t = d * k as f64 / 100.0;
        let cam = cam_at(t);
        let z = cam.rotation * Vector3::z();
        let to_c = (centre - cam.translation.vector).normalize();
        assert!(
            z.angle(&to_c) < 1e-9,
            "optical axis off the centre by {} at t = {t}",
            z.angle(&to_c)
        );
        // The TCP pose is the camera pose times cam_T_tcp.
        let tcp = path.point_at(t).0.pose;
        let cam_from_tcp = tcp * tcp_T_cam;
        assert!(
            position_error(&cam_from_tcp, &cam) < 1e-12 && angle_error(&cam_from_tcp, &cam) < 1e-9
        );
    }
    let (c0, c1) = (cam_at(0.0), cam_at(d));
    assert!(position_error(&c0, &base_T_cam0) < 1e-12 && angle_error(&c0, &base_T_cam0) < 1e-9);
    assert!(
        ((c1.translation.vector - centre).norm() - 0.3).abs() < 1e-12,
        "end radius"
    );
    // The arc turns by the angle about the (normalised) axis: compare horizontal bearings.
    let bearing = |p: Vector3<f64>| (p.y - centre.y).atan2(p.x - centre.x);
    let turned = bearing(c1.translation.vector) - bearing(cam0);
    assert!((turned - 0.6).abs() < 1e-9, "turned {turned}");
    // Twist of the TCP vs finite differences.
    let h = 1e-6;
    for k in 1..400 {
        let t = d * k as f64 / 400.0;
        let (pt, i) = path.point_at(t);
        assert_eq!(path.phases()[i].phase, Phase::ReviewArc);
        let (v, w) = fd_twist(&path, t, h);
        assert!(
            (pt.linear_velocity - v).norm() < 1e-7 && (pt.angular_velocity - w).norm() < 1e-7,
            "twist at {t}"
        );
        assert!(pt.linear_velocity.norm() <= limits.linear_velocity * (1.0 + 1e-9));
        assert!(pt.angular_velocity.norm() <= limits.angular_velocity * (1.0 + 1e-9));
    }

    // A camera looking past the centre is turned onto it by the end of the arc.
    let off = Pose::from_parts(
        Translation3::from(cam0),
        look_at(cam0, centre, Vector3::x()) * UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0),
    );
    let p2 = ReviewCirclePath::new(&off, &tcp_T_cam, &arc, &limits, Some(1e-3)).unwrap();
    assert!((p2.initial_misalignment() - 0.1).abs() < 1e-9);
    let end = p2.camera_pose_at(p2.duration());
    let z = end.rotation * Vector3::z();
    assert!(z.angle(&(centre - end.translation.vector)) < 1e-9);
    // Bad input is an error.
    let behind = Pose::from_parts(
        Translation3::from(cam0),
        look_at(cam0, cam0 * 2.0 - centre, Vector3::x()),
    );
    assert!(ReviewCirclePath::new(&behind, &tcp_T_cam, &arc, &limits, None).is_err());
    let zero_axis = ReviewArc {
        axis: Vector3::zeros(),
        ..arc
    };
    assert!(ReviewCirclePath::new(&base_T_cam0, &tcp_T_cam, &zero_axis, &limits, None).is_err());
    let bad_radius = ReviewArc {
        end: Some(Pose::from_parts(
            Translation3::from(centre),
            UnitQuaternion::identity(),
        )),
        ..arc
    };
    assert!(ReviewCirclePath::new(&base_T_cam0, &tcp_T_cam, &bad_radius, &limits, None).is_err());
}

#[test]
fn review_circle_plans_on_the_panda() {
    let m = RobotModel::builtin("panda").unwrap();
    let q0 = view_q("panda");
    let tcp_T_cam = Pose::from_parts(
        Translation3::new(0.05, 0.0, 0.02),
        UnitQuaternion::identity(),
    );
    let cam = fk(&m, &q0) * tcp_T_cam;
    // The centre on the optical axis 0.4 m ahead; circle 0.5 rad about the vertical.
    let centre = cam.translation.vector + cam.rotation * Vector3::new(0.0, 0.0, 0.4);
    let arc = ReviewArc {
        centre,
        axis: Vector3::z(),
        angle: 0.5,
        end: None,
    };
    let settings = PlanSettings::default();
    let plan = plan_review_circle(&m, &q0, &tcp_T_cam, &arc, &settings).unwrap();
    assert!(plan.is_ok(), "{}", plan.result.status.describe());
    let traj = &plan.result.samples;
    assert_within_limits(&m, traj, &settings, "review");
    // The camera of the reached poses keeps looking at the centre (within the tracking error).
    for k in (0..traj.len()).step_by(50) {
        let c = fk(&m, traj.q_at(k)) * tcp_T_cam;
        let z = c.rotation * Vector3::z();
        assert!(
            z.angle(&(centre - c.translation.vector)) < 1e-3,
            "camera axis off at t = {}",
            traj.t[k]
        );
    }
    let json = serde_json::to_value(plan.summary(&m)).unwrap();
    assert_eq!(json["motion"], "review_circle");
    assert_eq!(json["phases"][0]["name"], "review_arc");
}

// ---------------------------------------------------------------------------------------------
// Tracking

#[test]
fn tracked_grasp_passes_the_approach_point_and_ends_at_the_grasp() {
    let settings = PlanSettings::default();
    for name in ROBOTS {
        let m = RobotModel::builtin(name).unwrap();
        let q0 = view_q(name);
        let view = fk(&m, &q0);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let grasp = random_grasp(name, &view, &mut rng);
        let plan = plan_grasp(&m, &q0, &grasp, &AfterLift::Stop, &settings).unwrap();
        assert!(plan.is_ok(), "{name}: {}", plan.result.status.describe());
        let traj = &plan.result.samples;
        let z_g = grasp.rotation * Vector3::z();
        let p_a = Pose::from_parts(
            Translation3::from(grasp.translation.vector - z_g * 0.10),
            grasp.rotation,
        );
        let (t_a, t_f) = (plan.path.t_a(), plan.path.t_f());
        let ka = traj.index_at(t_a).unwrap();
        let kf = traj.index_at(t_f).unwrap();
        assert!(
            (traj.t[ka] - t_a).abs() < 1e-9 && (traj.t[kf] - t_f).abs() < 1e-9,
            "{name}: phase ends on samples"
        );
        let at_a = fk(&m, traj.q_at(ka));
        let at_f = fk(&m, traj.q_at(kf));
        let (ea, oa) = (position_error(&at_a, &p_a), angle_error(&at_a, &grasp));
        let (ef, of) = (position_error(&at_f, &grasp), angle_error(&at_f, &grasp));
        eprintln!(
            "{name}: at t_a {ea:.1e} m {:.1e} deg, at t_f {ef:.1e} m {:.1e} deg",
            oa.to_degrees(),
            of.to_degrees()
        );
        assert!(
            ea < 1e-4 && oa < 0.05f64.to_radians(),
            "{name}: at t_a {ea:e} m {oa:e} rad"
        );
        assert!(
            ef < 1e-4 && of < 0.05f64.to_radians(),
            "{name}: at t_f {ef:e} m {of:e} rad"
        );
        // The motion ends at the lift pose, at rest.
        let last = traj.len() - 1;
        let end = fk(&m, traj.q_at(last));
        assert!(position_error(&end, &plan.path.base_T_lift) < 1e-4);
        // Stopping after the last sample keeps the acceleration limits.
        for (i, v) in traj.qdot_at(last).iter().enumerate() {
            let a = m.limits[i].acceleration.unwrap();
            assert!(
                v.abs() / traj.dt <= a,
                "{name}: cannot stop joint {i} from {v}"
            );
        }
        let final_speed = traj
            .qdot_at(last)
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        eprintln!("{name}: final joint speed {final_speed:.1e} rad/s");
        assert_within_limits(&m, traj, &settings, name);
    }
}

#[test]
fn random_grasps_respect_every_limit_on_all_three_robots() {
    let settings = PlanSettings::default();
    for name in ROBOTS {
        let m = RobotModel::builtin(name).unwrap();
        let q0 = view_q(name);
        let view = fk(&m, &q0);
        let mut rng = ChaCha8Rng::seed_from_u64(2024);
        let (mut scaled, mut worst_v, mut worst_a) = (0, 0.0f64, 0.0f64);
        for i in 0..10 {
            let grasp = random_grasp(name, &view, &mut rng);
            let plan = plan_grasp(&m, &q0, &grasp, &AfterLift::ToView(view), &settings).unwrap();
            let what = format!("{name} grasp {i}");
            assert!(plan.is_ok(), "{what}: {}", plan.result.status.describe());
            assert_within_limits(&m, &plan.result.samples, &settings, &what);
            let s = &plan.result.summary;
            // The summary agrees with the samples.
            let max_pe = plan
                .result
                .samples
                .position_error
                .iter()
                .cloned()
                .fold(0.0, f64::max);
            assert_eq!(s.max_position_error.value, max_pe);
            assert_eq!(s.samples, plan.result.samples.len());
            scaled += (s.runs > 1) as usize;
            worst_v = worst_v.max(s.peak_velocity.as_ref().unwrap().ratio);
            worst_a = worst_a.max(s.peak_acceleration.as_ref().unwrap().ratio);
        }
        eprintln!("{name}: 10 plans ok, {scaled} time-scaled, peak joint velocity {worst_v:.2} and acceleration {worst_a:.2} of the limits");
    }
}

#[test]
fn time_scaling_slows_a_path_the_joints_cannot_follow() {
    let m = RobotModel::builtin("panda").unwrap();
    let q0 = view_q("panda");
    let view = fk(&m, &q0);
    let grasp = Pose::from_parts(
        Translation3::new(0.45, -0.25, 0.15),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.0) * view.rotation,
    );
    // Cartesian limits far beyond what the joints can do.
    let fast = CartesianLimits {
        linear_velocity: 3.0,
        linear_acceleration: 30.0,
        angular_velocity: 10.0,
        angular_acceleration: 100.0,
    };
    let settings = PlanSettings {
        far: fast,
        ..PlanSettings::default()
    };
    let plan = plan_grasp(&m, &q0, &grasp, &AfterLift::ToView(view), &settings).unwrap();
    assert!(plan.is_ok(), "{}", plan.result.status.describe());
    let s = &plan.result.summary;
    assert!(s.runs > 1, "no re-tracking happened");
    let far_scale = s
        .time_scale
        .iter()
        .find(|p| p.phase == Phase::ViewToApproach)
        .unwrap()
        .factor;
    assert!(
        far_scale > 1.5,
        "view_to_approach stretched only {far_scale}"
    );
    assert_within_limits(&m, &plan.result.samples, &settings, "time-scaled");
    // Without scaling the same path is not tracked within the limits as planned: it either
    // fails naming the phase and joint, or leans on the bounded QP step.
    let once = PlanSettings {
        max_time_scaling_iterations: 0,
        ..settings.clone()
    };
    let plan0 = plan_grasp(&m, &q0, &grasp, &AfterLift::ToView(view), &once).unwrap();
    assert_within_limits(&m, &plan0.result.samples, &once, "unscaled");
    match &plan0.result.status {
        TrackStatus::Ok => assert!(plan0.result.summary.bounded_steps > 0),
        TrackStatus::TrackingError { phase, .. } => assert_eq!(*phase, Phase::ViewToApproach),
        TrackStatus::LimitViolation {
            phase, kind, joint, ..
        } => {
            assert_eq!(*phase, Phase::ViewToApproach);
            assert!(
                matches!(kind, LimitKind::Velocity | LimitKind::Acceleration),
                "{kind:?} {joint}"
            );
        }
        other => panic!("unexpected {other:?}"),
    }
    eprintln!(
        "unscaled: {}; scaled x{far_scale:.2} in {} runs",
        plan0.result.status.describe(),
        s.runs
    );
}

#[test]
fn unreachable_grasp_fails_clearly() {
    let m = RobotModel::builtin("panda").unwrap();
    let q0 = view_q("panda");
    let view = fk(&m, &q0);
    let far_away = Pose::from_parts(Translation3::new(2.0, 0.3, 0.2), view.rotation);
    let settings = PlanSettings::default();
    let plan = plan_grasp(&m, &q0, &far_away, &AfterLift::Stop, &settings).unwrap();
    match &plan.result.status {
        TrackStatus::Unreachable {
            phase,
            position_error,
            ..
        } => {
            assert_eq!(
                *phase,
                Phase::ViewToApproach,
                "the approach point is the first unreachable pose"
            );
            assert!(*position_error > 0.5);
        }
        other => panic!("expected unreachable, got {other:?}"),
    }
    assert!(plan.result.samples.is_empty());
    assert!(plan.result.status.describe().contains("unreachable"));
    // Without the IK check, tracking itself stops, naming where, and emits nothing outside
    // the limits.
    let unchecked = PlanSettings {
        check_reachability: false,
        ..settings.clone()
    };
    let plan = plan_grasp(&m, &q0, &far_away, &AfterLift::Stop, &unchecked).unwrap();
    match &plan.result.status {
        TrackStatus::LimitViolation { phase, t, .. }
        | TrackStatus::Singular { phase, t, .. }
        | TrackStatus::TrackingError { phase, t, .. } => {
            assert_eq!(*phase, Phase::ViewToApproach);
            assert!(*t > 0.0 && *t < plan.path.t_a());
        }
        other => panic!("expected a tracking failure, got {other:?}"),
    }
    eprintln!(
        "2 m away without IK check: {}",
        plan.result.status.describe()
    );
    assert_within_limits(&m, &plan.result.samples, &unchecked, "unreachable");
    let json = serde_json::to_value(plan.summary(&m)).unwrap();
    assert_ne!(json["status"], "ok");
    assert_eq!(json["phase"], "view_to_approach");
}

#[test]
fn grasp_at_a_wrist_singularity_fails_clearly() {
    // VS6556: joint 5 at 0 aligns the axes of joints 4 and 6.
    let m = RobotModel::builtin("vs6556").unwrap();
    let q0 = view_q("vs6556");
    let mut q_sing = q0.clone();
    q_sing[1] += 0.25;
    q_sing[3] = 0.4;
    q_sing[4] = 0.0;
    let grasp = fk(&m, &q_sing);
    let mut data = Data::new(&m);
    jacobian(&m, &mut data, &q_sing).unwrap();
    assert!(
        smallest_singular_value(&data) < 1e-9,
        "the grasp configuration is singular"
    );
    let settings = PlanSettings::default();
    let plan = plan_grasp(&m, &q0, &grasp, &AfterLift::Stop, &settings).unwrap();
    match &plan.result.status {
        TrackStatus::Singular {
            phase,
            sigma_min,
            threshold,
            t,
        } => {
            assert!(*sigma_min < *threshold);
            assert!(
                matches!(phase, Phase::ViewToApproach | Phase::ApproachToGrasp),
                "{phase}"
            );
            assert!(*t > 0.0);
        }
        other => panic!("expected singular, got {other:?}"),
    }
    eprintln!("wrist singularity: {}", plan.result.status.describe());
    assert_within_limits(&m, &plan.result.samples, &settings, "singular");
}

#[test]
fn tracking_thresholds_are_checked() {
    // A too-tight tracking threshold makes an otherwise fine plan fail with a tracking-error
    // status: the thresholds are live.
    let m = RobotModel::builtin("panda").unwrap();
    let q0 = view_q("panda");
    let view = fk(&m, &q0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let grasp = random_grasp("panda", &view, &mut rng);
    let settings = PlanSettings {
        max_position_error: 1e-9,
        max_time_scaling_iterations: 0,
        ..PlanSettings::default()
    };
    let plan = plan_grasp(&m, &q0, &grasp, &AfterLift::Stop, &settings).unwrap();
    assert!(
        matches!(
            plan.result.status,
            TrackStatus::TrackingError {
                at_waypoint: false,
                ..
            }
        ),
        "{:?}",
        plan.result.status
    );
    // The same path tracked directly (no scaling) gives the same first failure.
    let r = track(&m, &q0, &plan.path, &settings.track_settings()).unwrap();
    assert_eq!(r.status, plan.result.status);
}

// ---------------------------------------------------------------------------------------------
// Settings, summary, CSV

#[test]
fn settings_report_every_problem_and_reject_unknown_keys() {
    let bad = PlanSettings {
        approach_distance: -0.1,
        dt: 0.0,
        min_singular_value: f64::NAN,
        far: CartesianLimits {
            linear_velocity: 0.0,
            ..PlanSettings::default().far
        },
        ..PlanSettings::default()
    };
    match bad.validate() {
        Err(TrajectoryError::InvalidSettings(p)) => {
            let keys: Vec<&str> = p.iter().map(|p| p.key.as_str()).collect();
            assert!(!keys.contains(&"tick"), "{keys:?}");
            for k in [
                "approach_distance",
                "dt",
                "min_singular_value",
                "far.linear_velocity",
            ] {
                assert!(keys.contains(&k), "{k} missing from {keys:?}");
            }
        }
        other => panic!("expected invalid settings, got {other:?}"),
    }
    let m = RobotModel::builtin("panda").unwrap();
    let q0 = view_q("panda");
    let (_, grasp, _) = sample_poses();
    assert!(matches!(
        plan_grasp(&m, &q0, &grasp, &AfterLift::Stop, &bad),
        Err(TrajectoryError::InvalidSettings(_))
    ));
    assert!(plan_grasp(
        &m,
        &q0[..6],
        &grasp,
        &AfterLift::Stop,
        &PlanSettings::default()
    )
    .is_err());
    let mut outside = q0.clone();
    outside[3] = 0.5;
    assert!(matches!(
        plan_grasp(
            &m,
            &outside,
            &grasp,
            &AfterLift::Stop,
            &PlanSettings::default()
        ),
        Err(TrajectoryError::StartOutsideLimits { .. })
    ));
    // TOML: partial settings take the defaults, unknown keys are rejected.
    let s: PlanSettings = toml::from_str("approach_distance = 0.08\nt_a = 2.0\n[near]\nlinear_velocity = 0.05\nlinear_acceleration = 0.2\nangular_velocity = 0.3\nangular_acceleration = 0.6\n").unwrap();
    assert_eq!(s.approach_distance, 0.08);
    assert_eq!(s.t_a, Some(2.0));
    assert_eq!(s.near.linear_velocity, 0.05);
    assert_eq!(s.far, PlanSettings::default().far);
    assert!(toml::from_str::<PlanSettings>("approach_distanse = 0.08\n").is_err());
    assert!(toml::from_str::<PlanSettings>("[clik]\ngain = 3.0\n").is_err());
}

#[test]
fn summary_and_csv_describe_the_plan() {
    let m = RobotModel::builtin("panda").unwrap();
    let q0 = view_q("panda");
    let view = fk(&m, &q0);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let grasp = random_grasp("panda", &view, &mut rng);
    let settings = PlanSettings::default();
    let plan = plan_grasp(&m, &q0, &grasp, &AfterLift::ToView(view), &settings).unwrap();
    assert!(plan.is_ok());
    let json = serde_json::to_value(plan.summary(&m)).unwrap();
    assert_eq!(json["status"], "ok");
    assert_eq!(json["motion"], "grasp");
    let names: Vec<&str> = json["phases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["view_to_approach", "approach_to_grasp", "lift", "to_view"]
    );
    assert_eq!(json["t_a"].as_f64().unwrap(), plan.path.t_a());
    assert_eq!(json["phases"][1]["end"].as_f64().unwrap(), plan.path.t_f());
    assert_eq!(json["limits"]["joints"].as_array().unwrap().len(), 7);
    assert!(
        json["tracking"]["max_position_error"]["value"]
            .as_f64()
            .unwrap()
            < 1e-3
    );
    assert!(
        json["tracking"]["min_manipulability"]["value"]
            .as_f64()
            .unwrap()
            > 0.0
    );

    let mut buf = Vec::new();
    write_trajectory_csv(&mut buf, &plan.result.samples).unwrap();
    let text = String::from_utf8(buf).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,q1,q2,q3,q4,q5,q6,q7,qd1,qd2,qd3,qd4,qd5,qd6,qd7,x,y,z,qx,qy,qz,qw,phase"
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), plan.result.samples.len());
    // A row reads back to the samples exactly.
    let k = rows.len() / 2;
    let cols: Vec<&str> = rows[k].split(',').collect();
    assert_eq!(cols.len(), 23);
    let vals: Vec<f64> = cols[..22].iter().map(|c| c.parse().unwrap()).collect();
    let traj = &plan.result.samples;
    assert_eq!(vals[0], traj.t[k]);
    assert_eq!(&vals[1..8], traj.q_at(k));
    assert_eq!(&vals[8..15], traj.qdot_at(k));
    let p = traj.reached[k];
    assert_eq!(
        vals[15..18],
        [p.translation.x, p.translation.y, p.translation.z]
    );
    assert_eq!(
        vals[18..22],
        [p.rotation.i, p.rotation.j, p.rotation.k, p.rotation.w]
    );
    assert_eq!(cols[22], traj.phase[k].name());
}

#[test]
fn plans_are_deterministic() {
    let m = RobotModel::builtin("aubo_i3").unwrap();
    let q0 = view_q("aubo_i3");
    let view = fk(&m, &q0);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let grasp = random_grasp("aubo_i3", &view, &mut rng);
    let a = plan_grasp(
        &m,
        &q0,
        &grasp,
        &AfterLift::ToView(view),
        &PlanSettings::default(),
    )
    .unwrap();
    let b = plan_grasp(
        &m,
        &q0,
        &grasp,
        &AfterLift::ToView(view),
        &PlanSettings::default(),
    )
    .unwrap();
    assert_eq!(a.result.samples, b.result.samples);
    assert_eq!(a.result.status, b.result.status);
}
