//! Differential (CLIK), bounded (QP) and position-level inverse kinematics on the built-in
//! robots. Every error is measured here with forward kinematics, not read from the solvers'
//! own reports.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector, Isometry3, Translation3, UnitQuaternion, Vector3};
use pickcell::ik::{
    bounded_step, clik_step, qp_step, solve_ik, ClikSettings, IkError, IkSettings, IkStatus,
    QpBounds, QpSettings, QpStatus, Target, Workspace,
};
use pickcell::kinematics::{forward_kinematics, jacobian, smallest_singular_value, Data};
use pickcell::model::RobotModel;
use pickcell::spatial::{quaternion_error, Pose};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

const ROBOTS: [&str; 3] = ["panda", "aubo_i3", "vs6556"];

/// A well-conditioned start configuration of each robot (checked in `starts_are_regular`).
fn start(name: &str) -> Vec<f64> {
    match name {
        "panda" => vec![
            0.0,
            -FRAC_PI_4,
            0.0,
            -3.0 * FRAC_PI_4,
            0.0,
            FRAC_PI_2,
            FRAC_PI_4,
        ],
        "aubo_i3" => vec![0.0, 0.3, 1.5, 0.5, 1.2, 0.0],
        "vs6556" => vec![0.0, 0.3, 1.2, 0.0, 0.8, 0.0],
        _ => unreachable!(),
    }
}

fn tcp_pose(m: &RobotModel, d: &mut Data, q: &[f64]) -> Pose {
    forward_kinematics(m, d, q).unwrap().to_pose()
}

/// (position error m, orientation error rad) of the TCP at q against `target`.
fn pose_error(m: &RobotModel, d: &mut Data, q: &[f64], target: &Pose) -> (f64, f64) {
    let p = tcp_pose(m, d, q);
    (
        (p.translation.vector - target.translation.vector).norm(),
        p.rotation.angle_to(&target.rotation),
    )
}

fn sigma_min(m: &RobotModel, q: &[f64]) -> f64 {
    let mut d = Data::new(m);
    jacobian(m, &mut d, q).unwrap();
    smallest_singular_value(&d)
}

fn random_q(m: &RobotModel, rng: &mut ChaCha8Rng, margin: f64) -> Vec<f64> {
    m.limits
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

/// start + U(-r, r) per joint, redrawn until inside the limits.
fn near(m: &RobotModel, rng: &mut ChaCha8Rng, q0: &[f64], r: f64) -> Vec<f64> {
    loop {
        let q: Vec<f64> = q0.iter().map(|v| v + rng.random_range(-r..r)).collect();
        if m.within_limits(&q) {
            return q;
        }
    }
}

#[test]
fn starts_are_regular() {
    // The CLIK tests below assume a start away from singularities (no damping there).
    for name in ROBOTS {
        let m = RobotModel::builtin(name).unwrap();
        let q = start(name);
        assert!(m.within_limits(&q), "{name}");
        let s = sigma_min(&m, &q);
        assert!(
            s > ClikSettings::default().singular_threshold,
            "{name}: sigma_min {s}"
        );
    }
}

#[test]
fn clik_converges_on_reachable_targets() {
    // dt = 1 ms, gains 100/s: a contraction by ~(1 - 0.1) per step, so 3 s is thousands of time
    // constants; the loop stops early once both errors are below 1e-9.
    let dt = 1e-3;
    let settings = ClikSettings::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for name in ROBOTS {
        let m = RobotModel::builtin(name).unwrap();
        let mut ws = Workspace::new(&m);
        let mut d = Data::new(&m);
        let q0 = start(name);
        let mut worst = (0.0f64, 0.0f64, 0usize);
        for t in 0..50 {
            let goal_q = near(&m, &mut rng, &q0, 0.3);
            let goal = tcp_pose(&m, &mut d, &goal_q);
            let target = Target::pose(&goal);
            let mut q = q0.clone();
            let mut qdot = vec![0.0; m.dof()];
            let mut steps = 0;
            for _ in 0..3000 {
                let (ep, eo) = pose_error(&m, &mut d, &q, &goal);
                if ep < 1e-9 && eo < 1e-9 {
                    break;
                }
                clik_step(&m, &mut ws, &q, &target, &settings, &mut qdot).unwrap();
                for (v, qd) in q.iter_mut().zip(&qdot) {
                    *v += qd * dt;
                }
                steps += 1;
            }
            let (ep, eo) = pose_error(&m, &mut d, &q, &goal);
            assert!(
                ep < 1e-6 && eo < 1e-6,
                "{name} target {t}: error {ep:e} m, {eo:e} rad after {steps} steps"
            );
            worst = (worst.0.max(ep), worst.1.max(eo), worst.2.max(steps));
        }
        eprintln!(
            "{name}: worst final error {:.1e} m {:.1e} rad, most steps {}",
            worst.0, worst.1, worst.2
        );
    }
}

/// Tracks p(t) = p0 + v t, R(t) = exp(w t) R0 from 2 mm / 0.5 mrad off for 1 s; returns the
/// largest position and orientation errors after the first 50 ms and after 0.5 s.
fn track_line(name: &str, feed_forward: bool) -> ((f64, f64), (f64, f64)) {
    let m = RobotModel::builtin(name).unwrap();
    let mut ws = Workspace::new(&m);
    let mut d = Data::new(&m);
    let settings = ClikSettings::default();
    let dt = 1e-3;
    // Towards the base and down: from these starts that keeps every arm away from its
    // stretched (elbow) singularity, so the test measures tracking, not damping.
    let v = Vector3::new(-0.05, 0.03, -0.04);
    let w = Vector3::new(0.1, -0.2, 0.3);
    let mut q = start(name);
    let p_start = tcp_pose(&m, &mut d, &q);
    let p0 = p_start.translation.vector + Vector3::new(0.002, 0.0, -0.001);
    let r0 = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 5e-4, 0.0)) * p_start.rotation;
    let goal = |t: f64| {
        Isometry3::from_parts(
            Translation3::from(p0 + v * t),
            UnitQuaternion::from_scaled_axis(w * t) * r0,
        )
    };
    let mut qdot = vec![0.0; m.dof()];
    let mut worst = (0.0f64, 0.0f64);
    let mut steady = (0.0f64, 0.0f64);
    for k in 0..1000 {
        let t = k as f64 * dt;
        let g = goal(t);
        let target = Target {
            position: g.translation.vector,
            orientation: g.rotation,
            linear_velocity: if feed_forward { v } else { Vector3::zeros() },
            angular_velocity: if feed_forward { w } else { Vector3::zeros() },
        };
        let info = clik_step(&m, &mut ws, &q, &target, &settings, &mut qdot).unwrap();
        assert_eq!(
            info.damping, 0.0,
            "{name}: the path at t = {t} passes near a singularity"
        );
        for (qi, qd) in q.iter_mut().zip(&qdot) {
            *qi += qd * dt;
        }
        let t1 = t + dt;
        if t1 >= 0.05 - 1e-12 {
            let (ep, eo) = pose_error(&m, &mut d, &q, &goal(t1));
            worst = (worst.0.max(ep), worst.1.max(eo));
            if t1 >= 0.5 {
                steady = (steady.0.max(ep), steady.1.max(eo));
            }
        }
    }
    (worst, steady)
}

#[test]
fn clik_tracks_a_moving_target_with_feed_forward() {
    for name in ROBOTS {
        // With v_d the residual is the Euler discretisation error (~1e-7 here). The initial
        // error decays as e^(-K t) in position (2 mm -> 1.4e-5 m after 50 ms) and as
        // e^(-K t / 2) in orientation, since the gain acts on the quaternion error, about half
        // the rotation vector (0.5 mrad -> 4e-5 rad after 50 ms).
        let ((ep, eo), (sp, so)) = track_line(name, true);
        assert!(
            ep < 1e-4 && eo < 1e-4,
            "{name}: tracking error {ep:e} m {eo:e} rad"
        );
        // Once the transient is gone (e^-50 in position, e^-25 in orientation at 0.5 s) only
        // the Euler error of q += qdot dt is left, ~dt |Jdot qdot| / K: ~1e-7 m in position
        // and, with the gain halved on the quaternion error and wrist speeds up to ~0.7 rad/s
        // (|Jdot qdot| ~ |qdot|^2 in rotation), up to ~1e-5 rad in orientation.
        assert!(
            sp < 1e-6 && so < 2e-5,
            "{name}: steady tracking error {sp:e} m {so:e} rad"
        );
        // Without the feed-forward twist the lag is |v|/K ~ 7e-4 m: the test would fail,
        // which shows it measures the feed-forward.
        let ((ep_lag, _), _) = track_line(name, false);
        assert!(
            ep_lag > 1e-4,
            "{name}: lag without feed-forward only {ep_lag:e}"
        );
        eprintln!("{name}: with v_d {ep:.1e} m {eo:.1e} rad (steady {sp:.1e} m {so:.1e} rad); without {ep_lag:.1e} m");
    }
}

/// Normalised squared distance to mid-range, the function the null-space term descends.
fn distance_to_mid(m: &RobotModel, q: &[f64]) -> f64 {
    q.iter()
        .zip(&m.limits)
        .map(|(v, l)| ((v - l.mid()) / (l.upper - l.lower)).powi(2))
        .sum()
}

#[test]
fn nullspace_moves_panda_to_mid_range_without_moving_the_tcp() {
    let m = RobotModel::builtin("panda").unwrap();
    let mut d = Data::new(&m);
    // A start whose self-motion manifold (the 1-D set of configurations with the same TCP
    // pose) runs well towards mid-range; from other starts the constrained minimum of the
    // distance can be close by, and there is little to move.
    let q0 = vec![-1.2, 0.3, 1.4, -1.8, -0.9, 2.2, 0.3];
    assert!(m.within_limits(&q0));
    assert!(sigma_min(&m, &q0) > 0.05, "start must not be damped");
    let hold = tcp_pose(&m, &mut d, &q0);
    let target = Target::pose(&hold);
    let dt = 1e-3;
    for gain in [20.0, 0.0] {
        let settings = ClikSettings {
            nullspace_gain: gain,
            ..ClikSettings::default()
        };
        let mut ws = Workspace::new(&m);
        let mut q = q0.clone();
        let mut qdot = vec![0.0; 7];
        let mut w_prev = distance_to_mid(&m, &q);
        let mut worst = (0.0f64, 0.0f64);
        for _ in 0..2000 {
            clik_step(&m, &mut ws, &q, &target, &settings, &mut qdot).unwrap();
            for (qi, qd) in q.iter_mut().zip(&qdot) {
                *qi += qd * dt;
            }
            let (ep, eo) = pose_error(&m, &mut d, &q, &hold);
            worst = (worst.0.max(ep), worst.1.max(eo));
            // d w/dt = -k |P grad w|^2 <= 0 for the projected gradient; 1e-12 allows the
            // O(dt^2) Euler term.
            let w = distance_to_mid(&m, &q);
            assert!(
                w <= w_prev + 1e-12,
                "gain {gain}: distance to mid rose {w_prev} -> {w}"
            );
            w_prev = w;
        }
        // The TCP is held to the Euler drift of the null-space motion, corrected by the
        // task gain: far below 1e-6.
        assert!(
            worst.0 < 1e-6 && worst.1 < 1e-6,
            "gain {gain}: TCP moved {:e} m {:e} rad",
            worst.0,
            worst.1
        );
        let w0 = distance_to_mid(&m, &q0);
        let moved = q
            .iter()
            .zip(&q0)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if gain > 0.0 {
            assert!(
                w_prev < 0.9 * w0,
                "distance to mid only went {w0} -> {w_prev}"
            );
            assert!(moved > 1e-2, "joints moved only {moved}");
            eprintln!(
                "nullspace gain {gain}: distance to mid {w0:.4} -> {w_prev:.4}, TCP error {:.1e} m",
                worst.0
            );
        } else {
            // Zero task error and no null-space term: qdot is rounding (~1e-14 rad/s).
            assert!(moved < 1e-9, "joints moved {moved} with nullspace_gain = 0");
        }
    }
}

#[test]
fn damping_switches_on_only_near_singularities() {
    let m = RobotModel::builtin("vs6556").unwrap();
    let settings = ClikSettings::default();
    let mut d = Data::new(&m);
    // q = 0: J4 and J6 coaxial, exactly singular (kinematics_reference.rs checks the SVD).
    let q = vec![0.0; 6];
    assert!(sigma_min(&m, &q) < 1e-10);
    let p = tcp_pose(&m, &mut d, &q);
    // A target 1 cm to the side and slightly rotated about the singular wrist direction.
    let goal = Isometry3::from_parts(
        Translation3::from(p.translation.vector + Vector3::new(0.01, 0.005, 0.0)),
        UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.02)) * p.rotation,
    );
    let target = Target::pose(&goal);
    let mut ws = Workspace::new(&m);
    let mut qdot = vec![0.0; 6];
    let info = clik_step(&m, &mut ws, &q, &target, &settings, &mut qdot).unwrap();
    assert!(qdot.iter().all(|v| v.is_finite()), "{qdot:?}");
    assert!(
        info.damping > 0.0 && info.damping <= settings.damping_max,
        "damping {}",
        info.damping
    );
    assert!(
        info.sigma_min < settings.singular_threshold,
        "sigma estimate {}",
        info.sigma_min
    );
    // DLS bound: |J^T (J J^T + l^2 I)^-1 b| <= |b| max_s s/(s^2 + l^2) = |b| / (2 l).
    let mut b = DVector::zeros(6);
    let tcp = tcp_pose(&m, &mut d, &q);
    let e_p = (goal.translation.vector - tcp.translation.vector) * settings.gain_position;
    let e_o = quaternion_error(&tcp.rotation, &goal.rotation) * settings.gain_orientation;
    for i in 0..3 {
        b[i] = e_p[i];
        b[i + 3] = e_o[i];
    }
    let norm = qdot.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(
        norm <= b.norm() / (2.0 * info.damping) * (1.0 + 1e-9),
        "|qdot| {norm} > |b|/2l"
    );

    // A regular configuration: no damping at all.
    let q = start("vs6556");
    let s = sigma_min(&m, &q);
    assert!(s > settings.singular_threshold, "{s}");
    let p = tcp_pose(&m, &mut d, &q);
    let goal = Isometry3::from_parts(
        Translation3::from(p.translation.vector + Vector3::new(0.01, 0.0, 0.0)),
        p.rotation,
    );
    let info = clik_step(&m, &mut ws, &q, &Target::pose(&goal), &settings, &mut qdot).unwrap();
    assert_eq!(info.damping, 0.0);
    // The step is the exact inverse: J qdot = K e.
    let mut d2 = Data::new(&m);
    jacobian(&m, &mut d2, &q).unwrap();
    let jq = d2.jacobian_matrix() * DVector::from_column_slice(&qdot);
    let want = Vector3::new(0.01, 0.0, 0.0) * settings.gain_position;
    for i in 0..3 {
        assert!((jq[i] - want[i]).abs() < 1e-9, "J qdot = {jq}");
        assert!(jq[i + 3].abs() < 1e-9, "J qdot = {jq}");
    }
}

#[test]
fn solve_ik_reaches_random_targets_inside_the_limits() {
    let settings = IkSettings::default();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    for name in ROBOTS {
        let m = RobotModel::builtin(name).unwrap();
        let mut ws = Workspace::new(&m);
        let mut d = Data::new(&m);
        let seed = m.mid_configuration();
        let n = 300;
        let mut failures = Vec::new();
        let mut iters = 0u64;
        let mut worst = (0.0f64, 0.0f64);
        for t in 0..n {
            let q_true = random_q(&m, &mut rng, 0.0);
            let goal = tcp_pose(&m, &mut d, &q_true);
            let res = solve_ik(&m, &mut ws, &goal, &seed, &settings).unwrap();
            iters += res.iterations as u64;
            assert_eq!(res.q.len(), m.dof());
            assert!(
                m.within_limits(&res.q),
                "{name} target {t}: q outside limits ({:?}) status {:?}",
                m.first_limit_violation(&res.q),
                res.status
            );
            if res.success() {
                let (ep, eo) = pose_error(&m, &mut d, &res.q, &goal);
                assert!(
                    ep < 1e-6 && eo < 1e-6,
                    "{name} target {t}: converged but off by {ep:e} m {eo:e} rad"
                );
                worst = (worst.0.max(ep), worst.1.max(eo));
            } else {
                failures.push(t);
            }
        }
        let rate = 1.0 - failures.len() as f64 / n as f64;
        eprintln!(
            "{name}: success {:.1} % ({} failures {failures:?}), mean {:.0} iterations, worst {:.1e} m {:.1e} rad",
            100.0 * rate,
            failures.len(),
            iters as f64 / n as f64,
            worst.0,
            worst.1
        );
        assert!(
            rate >= 0.99,
            "{name}: success rate {rate}, failures {failures:?}"
        );
    }
}

#[test]
fn solve_ik_is_deterministic() {
    let settings = IkSettings::default();
    for name in ROBOTS {
        let m = RobotModel::builtin(name).unwrap();
        let mut d = Data::new(&m);
        let seed = m.mid_configuration();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let goals: Vec<Pose> = (0..30)
            .map(|_| {
                let q = random_q(&m, &mut rng, 0.0);
                tcp_pose(&m, &mut d, &q)
            })
            .collect();
        for (i, g) in goals.iter().enumerate() {
            let a = solve_ik(&m, &mut Workspace::new(&m), g, &seed, &settings).unwrap();
            let b = solve_ik(&m, &mut Workspace::new(&m), g, &seed, &settings).unwrap();
            assert_eq!(a.q, b.q, "{name} goal {i}: second run differs");
            assert_eq!(a.status, b.status, "{name} goal {i}");
            assert_eq!(a.iterations, b.iterations, "{name} goal {i}");
            assert_eq!(a.restarts, b.restarts, "{name} goal {i}");
        }
    }
}

#[test]
fn solve_ik_does_not_depend_on_workspace_history() {
    // A workspace reused across solves (the normal way to call it in a loop) must give the
    // same answer as a fresh one: same target and seed, same q, bit for bit.
    let settings = IkSettings::default();
    for name in ROBOTS {
        let m = RobotModel::builtin(name).unwrap();
        let mut d = Data::new(&m);
        let seed = m.mid_configuration();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut reused = Workspace::new(&m);
        for i in 0..30 {
            let q = random_q(&m, &mut rng, 0.0);
            let g = tcp_pose(&m, &mut d, &q);
            let a = solve_ik(&m, &mut Workspace::new(&m), &g, &seed, &settings).unwrap();
            let c = solve_ik(&m, &mut reused, &g, &seed, &settings).unwrap();
            assert_eq!(
                a.q, c.q,
                "{name} goal {i}: reused workspace gives another q"
            );
            assert_eq!(a.iterations, c.iterations, "{name} goal {i}");
        }
    }
}

#[test]
fn solve_ik_unreachable_target_stays_inside_limits() {
    for name in ROBOTS {
        let m = RobotModel::builtin(name).unwrap();
        let mut d = Data::new(&m);
        let mut ws = Workspace::new(&m);
        let seed = m.mid_configuration();
        let p = tcp_pose(&m, &mut d, &seed);
        let goal = Isometry3::from_parts(
            Translation3::from(p.translation.vector + Vector3::new(2.0, 0.0, 0.0)),
            p.rotation,
        );
        let res = solve_ik(&m, &mut ws, &goal, &seed, &IkSettings::default()).unwrap();
        assert_eq!(res.status, IkStatus::MaxIterations, "{name}");
        assert!(!res.success());
        assert!(
            m.within_limits(&res.q),
            "{name}: {:?}",
            m.first_limit_violation(&res.q)
        );
        // The reported error is the true error of the returned q, and these arms reach < 1.5 m.
        let (ep, eo) = pose_error(&m, &mut d, &res.q, &goal);
        assert!(
            (ep - res.position_error_m).abs() < 1e-9,
            "{name}: {ep} vs {}",
            res.position_error_m
        );
        assert!(
            (eo - res.orientation_error_rad).abs() < 1e-6,
            "{name}: {eo} vs {}",
            res.orientation_error_rad
        );
        assert!(ep > 0.5, "{name}: {ep}");
    }
}

#[test]
fn solve_ik_rejects_malformed_input() {
    let m = RobotModel::builtin("panda").unwrap();
    let mut ws = Workspace::new(&m);
    let goal = Pose::identity();
    let err = solve_ik(&m, &mut ws, &goal, &[0.0; 6], &IkSettings::default()).unwrap_err();
    assert_eq!(
        err,
        IkError::WrongLength {
            what: "seed",
            expected: 7,
            got: 6
        }
    );
    let mut seed = m.mid_configuration();
    seed[2] = f64::NAN;
    assert!(matches!(
        solve_ik(&m, &mut ws, &goal, &seed, &IkSettings::default()),
        Err(IkError::NonFinite { .. })
    ));
    let bad = Isometry3::from_parts(
        Translation3::new(f64::NAN, 0.0, 0.0),
        UnitQuaternion::identity(),
    );
    assert!(matches!(
        solve_ik(
            &m,
            &mut ws,
            &bad,
            &m.mid_configuration(),
            &IkSettings::default()
        ),
        Err(IkError::NonFinite { .. })
    ));
    let settings = IkSettings {
        max_iterations: 0,
        ..IkSettings::default()
    };
    assert!(matches!(
        solve_ik(&m, &mut ws, &goal, &m.mid_configuration(), &settings),
        Err(IkError::InvalidSetting {
            field: "max_iterations",
            ..
        })
    ));
}

/// ||J x - b||^2 + mu ||x||^2 with b = v_d + K e, all computed here.
fn qp_objective(m: &RobotModel, q: &[f64], target: &Target, s: &QpSettings, x: &[f64]) -> f64 {
    let mut d = Data::new(m);
    jacobian(m, &mut d, q).unwrap();
    let j: DMatrix<f64> = d.jacobian_matrix();
    let tcp = d.base_T_tcp();
    let e_p = target.position - tcp.translation.vector;
    let e_o = quaternion_error(&tcp.rotation, &target.orientation);
    let lin = target.linear_velocity + e_p * s.clik.gain_position;
    let ang = target.angular_velocity + e_o * s.clik.gain_orientation;
    let b = DVector::from_column_slice(&[lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]);
    let x = DVector::from_column_slice(x);
    (&j * &x - b).norm_squared() + s.regularisation * x.norm_squared()
}

#[test]
fn qp_step_keeps_its_bounds() {
    let dt = 0.004;
    let settings = QpSettings::default();
    // Bound checks: the solver result is projected onto [lb, ub], so only the rounding of
    // q + qdot dt (1e-15 rad) and of prev +- a dt separates it from the limits.
    let tol = 1e-12;
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    for name in ROBOTS {
        let m = RobotModel::builtin(name).unwrap();
        let mut d = Data::new(&m);
        let n = m.dof();
        let vel: Vec<f64> = m.limits.iter().map(|l| l.velocity.unwrap()).collect();
        let acc: Vec<f64> = m.limits.iter().map(|l| l.acceleration.unwrap()).collect();
        let mut exceeded = 0;
        let mut solved = 0;
        let cases = 60;
        for c in 0..cases {
            // A state inside the limits, sometimes with a joint 1 mrad from a limit; a far
            // target (the plain step with gains 100/s asks for tens of rad/s).
            let mut q = random_q(&m, &mut rng, 0.05);
            // |prev| <= v/2 and a dt < v/2 for these robots, so the velocity and acceleration
            // bounds are consistent...
            let mut prev: Vec<f64> = vel
                .iter()
                .map(|v| rng.random_range(-0.5 * v..0.5 * v))
                .collect();
            if c % 3 == 0 {
                let i = rng.random_range(0..n);
                let l = &m.limits[i];
                q[i] = if rng.random_bool(0.5) {
                    l.upper - 1e-3
                } else {
                    l.lower + 1e-3
                };
                // ... and a joint 1 mrad from a limit starts at rest, so that it can stop in
                // time (moving at v/2 towards the limit it could not: that case is infeasible,
                // see contradictory_bounds_are_reported_as_infeasible).
                prev[i] = 0.0;
            }
            let q_goal = random_q(&m, &mut rng, 0.0);
            let goal = tcp_pose(&m, &mut d, &q_goal);
            let target = Target::pose(&goal);
            let use_prev = c % 2 == 0;
            let bounds = QpBounds {
                dt,
                qdot_prev: use_prev.then_some(prev.as_slice()),
            };
            let mut plain = vec![0.0; n];
            clik_step(
                &m,
                &mut Workspace::new(&m),
                &q,
                &target,
                &settings.clik,
                &mut plain,
            )
            .unwrap();
            if plain.iter().zip(&vel).any(|(qd, v)| qd.abs() > *v) {
                exceeded += 1;
            }
            for (label, res) in [
                (
                    "qp_step",
                    qp_step(&m, &mut Workspace::new(&m), &q, &target, &settings, &bounds).unwrap(),
                ),
                (
                    "bounded_step",
                    bounded_step(&m, &mut Workspace::new(&m), &q, &target, &settings, &bounds)
                        .unwrap(),
                ),
            ] {
                let ctx = format!("{name} case {c} {label}");
                assert!(
                    matches!(
                        res.status,
                        QpStatus::Solved | QpStatus::AlmostSolved | QpStatus::Unconstrained
                    ),
                    "{ctx}: status {:?}",
                    res.status
                );
                if label == "qp_step" {
                    assert_ne!(
                        res.status,
                        QpStatus::Unconstrained,
                        "{ctx}: qp_step always solves"
                    );
                    solved += 1;
                }
                assert_eq!(res.qdot.len(), n);
                for i in 0..n {
                    let qd = res.qdot[i];
                    let l = &m.limits[i];
                    assert!(
                        qd >= res.lower[i] && qd <= res.upper[i],
                        "{ctx}: joint {i} {qd} outside [{}, {}]",
                        res.lower[i],
                        res.upper[i]
                    );
                    assert!(
                        qd.abs() <= vel[i] + tol,
                        "{ctx}: joint {i} speed {qd} > {}",
                        vel[i]
                    );
                    let q1 = q[i] + qd * dt;
                    assert!(
                        q1 <= l.upper + tol && q1 >= l.lower - tol,
                        "{ctx}: joint {i} would reach {q1}"
                    );
                    if use_prev {
                        assert!(
                            (qd - prev[i]).abs() <= acc[i] * dt + tol,
                            "{ctx}: joint {i} accelerates {}",
                            (qd - prev[i]) / dt
                        );
                    }
                }
                // Optimality sanity: no worse than two other feasible points, the plain step
                // and zero, each clipped into the box (zero itself is outside it when qdot_prev
                // is far from 0). Relative 1e-6: the interior-point gap tolerance is 1e-8.
                let clip = |x: &[f64]| -> Vec<f64> {
                    (0..n)
                        .map(|i| x[i].clamp(res.lower[i], res.upper[i]))
                        .collect()
                };
                let f = qp_objective(&m, &q, &target, &settings, &res.qdot);
                let f_clip = qp_objective(&m, &q, &target, &settings, &clip(&plain));
                let f_zero = qp_objective(&m, &q, &target, &settings, &clip(&vec![0.0; n]));
                assert!(
                    f <= f_clip * (1.0 + 1e-6) + 1e-9,
                    "{ctx}: objective {f} > clipped plain step {f_clip}"
                );
                assert!(
                    f <= f_zero * (1.0 + 1e-6) + 1e-9,
                    "{ctx}: objective {f} > zero step {f_zero}"
                );
            }
        }
        // The test is about active bounds: nearly every case must have needed them.
        assert!(
            exceeded >= cases * 9 / 10,
            "{name}: only {exceeded} cases exceeded velocity limits"
        );
        assert_eq!(solved, cases);
    }
}

#[test]
fn bounded_step_is_the_plain_step_when_no_bound_is_active() {
    let dt = 0.004;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for name in ROBOTS {
        let m = RobotModel::builtin(name).unwrap();
        let mut d = Data::new(&m);
        let n = m.dof();
        // Null-space term off, so that the plain step is the least-squares step the QP solves.
        let settings = QpSettings {
            clik: ClikSettings {
                nullspace_gain: 0.0,
                ..ClikSettings::default()
            },
            ..QpSettings::default()
        };
        let bounds = QpBounds {
            dt,
            qdot_prev: None,
        };
        let q0 = start(name);
        for c in 0..20 {
            let q = near(&m, &mut rng, &q0, 0.2);
            let s = sigma_min(&m, &q);
            let p = tcp_pose(&m, &mut d, &q);
            // 0.1 mm / 0.1 mrad off: the plain step is ~1e-2 rad/s, far inside every bound.
            let goal = Isometry3::from_parts(
                Translation3::from(p.translation.vector + Vector3::new(1e-4, -5e-5, 5e-5)),
                UnitQuaternion::from_scaled_axis(Vector3::new(1e-4, 0.0, -1e-4)) * p.rotation,
            );
            let target = Target::pose(&goal);
            let mut plain = vec![0.0; n];
            let info = clik_step(
                &m,
                &mut Workspace::new(&m),
                &q,
                &target,
                &settings.clik,
                &mut plain,
            )
            .unwrap();
            let res =
                bounded_step(&m, &mut Workspace::new(&m), &q, &target, &settings, &bounds).unwrap();
            assert_eq!(res.status, QpStatus::Unconstrained, "{name} case {c}");
            // Same computation on a fresh workspace: identical up to rounding.
            for i in 0..n {
                assert!(
                    (res.qdot[i] - plain[i]).abs() <= 1e-15,
                    "{name} case {c}: {:?} vs {plain:?}",
                    res.qdot
                );
            }
            // The forced QP lands on the same step. The regularisation mu ||x||^2 moves the
            // least-squares solution by at most mu / sigma_min^2 relative, in joint space for
            // the 6-DoF arms and in task space (J x) for all; twice that bound leaves room for
            // the interior-point tolerance. For the Panda the self-motion direction has
            // curvature mu only, so its joint-space solution is only loosely determined by the
            // solver's 1e-8 gap: 1e-3 relative there.
            if info.damping == 0.0 {
                let res =
                    qp_step(&m, &mut Workspace::new(&m), &q, &target, &settings, &bounds).unwrap();
                assert!(
                    matches!(res.status, QpStatus::Solved | QpStatus::AlmostSolved),
                    "{:?}",
                    res.status
                );
                let bias = settings.regularisation / (s * s);
                let x_plain = DVector::from_column_slice(&plain);
                let x_qp = DVector::from_column_slice(&res.qdot);
                let mut dj = Data::new(&m);
                jacobian(&m, &mut dj, &q).unwrap();
                let j = dj.jacobian_matrix();
                let task_diff = (&j * (&x_qp - &x_plain)).norm();
                let task_tol = 2.0 * bias * (&j * &x_plain).norm() + 1e-9;
                assert!(
                    task_diff <= task_tol,
                    "{name} case {c}: J qdot differs by {task_diff:e} (tol {task_tol:e})"
                );
                let diff = (&x_qp - &x_plain).norm();
                let tol = if n == 6 { 2.0 * bias } else { 1e-3 } * x_plain.norm() + 1e-9;
                assert!(diff <= tol, "{name} case {c}: QP step differs from the plain step by {diff:e} (tol {tol:e})");
            }
        }
    }
}

#[test]
fn contradictory_bounds_are_reported_as_infeasible() {
    let dt = 0.004;
    for name in ROBOTS {
        let m = RobotModel::builtin(name).unwrap();
        let mut d = Data::new(&m);
        let q = start(name);
        let target = Target::pose(&tcp_pose(&m, &mut d, &q));
        // Joint 2 already moves at 3x its velocity limit: it cannot brake to the limit in one
        // step (a dt << 2 v), so the acceleration bound contradicts the velocity bound.
        let mut prev = vec![0.0; m.dof()];
        let v = m.limits[1].velocity.unwrap();
        let a = m.limits[1].acceleration.unwrap();
        assert!(a * dt < 2.0 * v);
        prev[1] = 3.0 * v;
        let bounds = QpBounds {
            dt,
            qdot_prev: Some(&prev),
        };
        for res in [
            qp_step(
                &m,
                &mut Workspace::new(&m),
                &q,
                &target,
                &QpSettings::default(),
                &bounds,
            )
            .unwrap(),
            bounded_step(
                &m,
                &mut Workspace::new(&m),
                &q,
                &target,
                &QpSettings::default(),
                &bounds,
            )
            .unwrap(),
        ] {
            assert_eq!(
                res.status,
                QpStatus::Infeasible {
                    joint: Some(m.joint_names[1].clone())
                },
                "{name}"
            );
            assert!(!res.ok());
        }
    }
}

#[test]
fn qp_step_rejects_malformed_bounds() {
    let m = RobotModel::builtin("aubo_i3").unwrap();
    let mut d = Data::new(&m);
    let q = start("aubo_i3");
    let target = Target::pose(&tcp_pose(&m, &mut d, &q));
    let mut ws = Workspace::new(&m);
    let s = QpSettings::default();
    let prev = [0.0; 5];
    let r = qp_step(
        &m,
        &mut ws,
        &q,
        &target,
        &s,
        &QpBounds {
            dt: 0.004,
            qdot_prev: Some(&prev),
        },
    );
    assert!(
        matches!(
            r,
            Err(IkError::WrongLength {
                what: "qdot_prev",
                expected: 6,
                got: 5
            })
        ),
        "{r:?}"
    );
    let r = qp_step(
        &m,
        &mut ws,
        &q,
        &target,
        &s,
        &QpBounds {
            dt: 0.0,
            qdot_prev: None,
        },
    );
    assert!(
        matches!(r, Err(IkError::InvalidSetting { field: "dt", .. })),
        "{r:?}"
    );
}
