//! Random grasps in the bins of the three seed cells, planned with each cell's own motion
//! settings: whatever plans stays inside every joint limit on every sample, most grasps plan,
//! and the ones that do not fail with a named status.

use pickcell::cell::{plan_settings, Cell};
use pickcell::trajectory::{plan_grasp, AfterLift};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn random_grasps_in_the_seed_cells_respect_every_limit() {
    for name in [
        "aubo_i3_bobbins",
        "panda_auto_parts",
        "denso_vs6556_usb_packs",
    ] {
        let cell = Cell::resolve(name).unwrap();
        let settings = plan_settings(&cell).unwrap();
        let q0 = cell.view_configurations[0].clone();
        let view = cell.base_T_tcp(&q0).unwrap();
        let b = &cell.config.bin;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let n = cell.robot.dof();
        let (mut ok, trials) = (0, 6);
        for _ in 0..trials {
            // A top-down grasp 1-3 cm above the floor, 4 cm clear of the walls, random yaw.
            let x = rng.random_range(-0.5..0.5) * (b.inner_size[0] - 0.08);
            let y = rng.random_range(-0.5..0.5) * (b.inner_size[1] - 0.08);
            let z = rng.random_range(0.01..0.03);
            let yaw = rng.random_range(-1.5..1.5);
            let mut g = cell.top_down_pose_in_bin(x, y, z);
            g.rotation *=
                nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), yaw);
            let plan =
                plan_grasp(&cell.robot, &q0, &g, &AfterLift::ToView(view), &settings).unwrap();
            let s = &plan.result.samples;
            for k in 0..s.t.len() {
                for j in 0..n {
                    let l = &cell.robot.limits[j];
                    let (q, qd, qdd) = (s.q[k * n + j], s.qdot[k * n + j], s.qddot[k * n + j]);
                    assert!(l.contains(q), "{name} t={}: joint {j} at {q}", s.t[k]);
                    assert!(
                        qd.abs() <= l.velocity.unwrap() * (1.0 + 1e-9),
                        "{name} t={}: qd{j} {qd}",
                        s.t[k]
                    );
                    assert!(
                        qdd.abs() <= l.acceleration.unwrap() * (1.0 + 1e-9),
                        "{name} t={}: qdd{j} {qdd}",
                        s.t[k]
                    );
                }
            }
            if plan.is_ok() {
                ok += 1;
            } else {
                assert!(!plan.result.status.describe().is_empty());
            }
        }
        assert!(
            ok * 2 >= trials,
            "{name}: only {ok} of {trials} random bin grasps planned"
        );
    }
}

#[test]
fn the_lift_follows_the_cells_lift_mode() {
    // The AUBO cell backs out along the approach axis (fingers around a tube); the DENSO cell's
    // suction cup lifts straight up, even from a tilted face.
    for (name, up) in [("aubo_i3_bobbins", false), ("denso_vs6556_usb_packs", true)] {
        let cell = Cell::resolve(name).unwrap();
        let settings = plan_settings(&cell).unwrap();
        let q0 = cell.view_configurations[0].clone();
        let tilt = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), 0.3);
        let mut g = cell.top_down_pose_in_bin(0.02, 0.01, 0.02);
        g.rotation *= tilt;
        let plan = plan_grasp(&cell.robot, &q0, &g, &AfterLift::Stop, &settings).unwrap();
        let lift = plan.path.base_T_lift.translation.vector - g.translation.vector;
        assert!(
            (lift.norm() - cell.config.motion.lift_distance).abs() < 1e-9,
            "{name}"
        );
        let world_up = cell.base_T_world().rotation * nalgebra::Vector3::z();
        let back_out = -(g.rotation * nalgebra::Vector3::z());
        let expected = if up { world_up } else { back_out };
        assert!(
            (lift.normalize() - expected).norm() < 1e-9,
            "{name}: lift along {lift:?}, expected {expected:?}"
        );
    }
}
