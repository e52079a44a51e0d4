//! Hand-eye calibration pose planning (`cell::calibration_plan`), the simulated target with
//! planar PnP (`sim::calibration_target`), and `pickcell calibrate plan | run --sim`.
#![allow(non_snake_case)]

use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use pickcell::calibration::Mode;
use pickcell::cell::calibration_plan::{
    plan_calibration_poses, CalibrationPlan, CalibrationPlanError, CalibrationPlanSettings,
    PlanStatus, TargetBoard, TargetMount,
};
use pickcell::cell::{collision_scene, Cell};
use pickcell::collision::{
    check_configuration, CollisionData, NamedPrimitive, ObstacleSet, Primitive,
    TrajectoryCheckSettings,
};
use pickcell::kinematics::{base_T_flange, Data};
use pickcell::sim::calibration_target::{planar_pnp, PnpSettings, PnpStatus};
use pickcell::sim::CameraView;
use pickcell::spatial::Pose;
use std::process::Command;

const CELLS: [&str; 3] = [
    "aubo_i3_bobbins",
    "panda_auto_parts",
    "denso_vs6556_usb_packs",
];

fn plan(cell: &Cell, n: usize, seed: u64) -> CalibrationPlan {
    let s = CalibrationPlanSettings {
        n_poses: n,
        seed,
        ..CalibrationPlanSettings::default()
    };
    plan_calibration_poses(cell, &TargetBoard::default(), None, &s).expect("plan runs")
}

/// Smallest angle between the rotation axes (as lines) of the motions from pose 0, computed here
/// from FK of the planned q, independently of the planner's bookkeeping.
fn min_axis_angle_from_q(cell: &Cell, mode: Mode, qs: &[Vec<f64>]) -> f64 {
    let mut data = Data::new(&cell.robot);
    let P: Vec<Pose> = qs
        .iter()
        .map(|q| {
            let f = base_T_flange(&cell.robot, &mut data, q).unwrap();
            match mode {
                Mode::EyeInHand => f,
                Mode::EyeToHand => f.inverse(),
            }
        })
        .collect();
    let axes: Vec<Vector3<f64>> = P[1..]
        .iter()
        .map(|p| {
            let m = P[0].inverse() * p;
            m.rotation.axis().expect("a motion that turns").into_inner()
        })
        .collect();
    let mut min = std::f64::consts::PI;
    for i in 0..axes.len() {
        for j in i + 1..axes.len() {
            min = min.min(axes[i].dot(&axes[j]).abs().min(1.0).acos());
        }
    }
    min
}

#[test]
fn planned_poses_are_reachable_collision_free_and_see_the_target_on_every_seed_cell() {
    for name in CELLS {
        let cell = Cell::resolve(name).expect("built-in cell");
        let p = plan(&cell, 15, 0);
        assert_eq!(p.status, PlanStatus::Complete, "{name}: {:?}", p.rejected);
        assert_eq!(p.poses.len(), 15, "{name}");
        let board = TargetBoard::default();
        let camera = cell.config.camera.camera;
        let margin = CalibrationPlanSettings::default().image_margin_px;

        // An independent collision check: a fresh scene and workspace, the board added here.
        let scene = collision_scene(&cell).unwrap();
        let mut data = CollisionData::new(&cell.robot);
        let mut kin = Data::new(&cell.robot);
        let mut extra = Vec::new();
        let eye_in_hand = cell.config.camera.mount.is_eye_in_hand();
        assert_eq!(p.mode == Mode::EyeInHand, eye_in_hand);
        if let TargetMount::World { world_T_target } = p.mount {
            let (target_T_box, size) = board.board_box();
            extra.push(
                ObstacleSet::from_primitives(&[NamedPrimitive::new(
                    "board",
                    world_T_target * target_T_box,
                    Primitive::Box { size },
                )])
                .unwrap(),
            );
        }
        let mut sets: Vec<&ObstacleSet> = vec![&scene.obstacles];
        sets.extend(extra.iter());
        let settings = TrajectoryCheckSettings {
            margin: scene.settings.margin,
            self_collision_margin: scene.settings.self_margin,
            allowed_contacts: scene.allowed_contacts.clone(),
            ..TrajectoryCheckSettings::default()
        };

        for (i, pose) in p.poses.iter().enumerate() {
            let q = &pose.q;
            assert!(
                cell.robot.within_limits(q),
                "{name} pose {i}: outside limits"
            );
            let fk = base_T_flange(&cell.robot, &mut kin, q).unwrap();
            let d = fk.inverse() * pose.base_T_flange;
            assert!(
                d.translation.vector.norm() < 1e-9 && d.rotation.angle() < 1e-9,
                "{name} pose {i}: FK of q is not the planned flange pose"
            );
            let report = check_configuration(
                &cell.robot,
                &scene.robot,
                &mut data,
                &cell.world_T_base,
                q,
                &sets,
                &settings,
            )
            .unwrap();
            assert!(
                !report.collides,
                "{name} pose {i}: collides ({:?} / {:?})",
                report.obstacles.closest, report.self_collision.closest
            );
            // The whole corner grid in the image, with the margin, and within the depth range:
            // camera and target from FK and the config, not from the planner.
            let (base_T_cam, base_T_target) = match (cell.config.camera.mount, p.mount) {
                (
                    pickcell::perception::CameraMount::EyeInHand { flange_T_cam },
                    TargetMount::World { world_T_target },
                ) => (fk * flange_T_cam, cell.base_T_world() * world_T_target),
                (
                    pickcell::perception::CameraMount::EyeToHand { base_T_cam },
                    TargetMount::Flange { flange_T_target },
                ) => (base_T_cam, fk * flange_T_target),
                _ => panic!("{name}: mount does not match the camera"),
            };
            let cam_T_target = base_T_cam.inverse() * base_T_target;
            assert!(
                cam_T_target.inverse().translation.vector.z > 0.0,
                "{name} pose {i}: the camera sees the back of the target"
            );
            for (k, c) in board.corner_points().iter().enumerate() {
                let pc = cam_T_target * Point3::from(*c);
                assert!(
                    pc.z >= cell.config.camera.min_depth && pc.z <= cell.config.camera.max_depth,
                    "{name} pose {i} corner {k}: depth {}",
                    pc.z
                );
                let [u, v] = camera.project(&pc.coords).unwrap();
                assert!(
                    u >= margin - 0.5
                        && v >= margin - 0.5
                        && u <= camera.width as f64 - 0.5 - margin
                        && v <= camera.height as f64 - 0.5 - margin,
                    "{name} pose {i} corner {k}: pixel ({u:.1}, {v:.1}) outside the image margin"
                );
            }
            assert!(pose.view.tilt <= p.settings.max_tilt + 1e-9);
        }

        // Spread: the reported metric is what FK of the poses gives, and it beats the naive
        // choice of the first 15 feasible candidates.
        let qs: Vec<Vec<f64>> = p.poses.iter().map(|x| x.q.clone()).collect();
        let own = min_axis_angle_from_q(&cell, p.mode, &qs);
        assert!(
            (own - p.spread.min_axis_angle).abs() < 1e-9,
            "{name}: own {own} vs reported {}",
            p.spread.min_axis_angle
        );
        let first: Vec<Vec<f64>> = p.feasible.iter().take(15).map(|x| x.q.clone()).collect();
        let naive = min_axis_angle_from_q(&cell, p.mode, &first);
        assert!(
            p.spread.min_axis_angle > naive,
            "{name}: planned spread {:.2}° does not beat the first 15 feasible ({:.2}°)",
            p.spread.min_axis_angle.to_degrees(),
            naive.to_degrees()
        );
        assert!(
            p.spread.min_motion_angle >= p.settings.min_motion_angle,
            "{name}: a motion turns only {:.2}°",
            p.spread.min_motion_angle.to_degrees()
        );
    }
}

#[test]
fn same_seed_same_poses() {
    let cell = Cell::resolve("aubo_i3_bobbins").unwrap();
    let a = plan(&cell, 6, 7);
    let b = plan(&cell, 6, 7);
    let qa: Vec<&Vec<f64>> = a.poses.iter().map(|p| &p.q).collect();
    let qb: Vec<&Vec<f64>> = b.poses.iter().map(|p| &p.q).collect();
    assert_eq!(qa, qb);
    let c = plan(&cell, 6, 8);
    let qc: Vec<&Vec<f64>> = c.poses.iter().map(|p| &p.q).collect();
    assert_ne!(qa, qc, "another seed should give other poses");
}

#[test]
fn target_mount_must_match_the_camera() {
    let cell = Cell::resolve("aubo_i3_bobbins").unwrap();
    let s = CalibrationPlanSettings::default();
    let err = plan_calibration_poses(
        &cell,
        &TargetBoard::default(),
        Some(TargetMount::Flange {
            flange_T_target: Pose::identity(),
        }),
        &s,
    )
    .unwrap_err();
    assert!(matches!(err, CalibrationPlanError::Setup { .. }), "{err}");
    assert!(err.to_string().contains("eye in hand"), "{err}");
    let bad = CalibrationPlanSettings {
        n_poses: 2,
        ..CalibrationPlanSettings::default()
    };
    let err = plan_calibration_poses(&cell, &TargetBoard::default(), None, &bad).unwrap_err();
    assert!(err.to_string().contains("at least 3"), "{err}");
}

fn view() -> CameraView {
    CameraView {
        width: 640,
        height: 480,
        fx: 600.0,
        fy: 610.0,
        cx: 320.5,
        cy: 239.0,
    }
}

fn project(v: &CameraView, cam_T_target: &Pose, xy: &[[f64; 2]]) -> Vec<[f64; 2]> {
    xy.iter()
        .map(|p| {
            v.project(&(cam_T_target * Point3::new(p[0], p[1], 0.0)).coords)
                .unwrap()
        })
        .collect()
}

fn grid() -> Vec<[f64; 2]> {
    TargetBoard::default()
        .corner_points()
        .iter()
        .map(|c| [c.x, c.y])
        .collect()
}

#[test]
fn planar_pnp_recovers_the_pose_exactly_and_under_noise() {
    let v = view();
    let cam_T_target = Pose::from_parts(
        Translation3::new(0.03, -0.02, 0.45),
        UnitQuaternion::from_euler_angles(2.7, 0.4, -0.9),
    );
    let xy = grid();
    let px = project(&v, &cam_T_target, &xy);
    let r = planar_pnp(&v, &xy, &px, &PnpSettings::default()).unwrap();
    assert_eq!(r.status, PnpStatus::Converged);
    let d = r.cam_T_target.inverse() * cam_T_target;
    assert!(d.translation.vector.norm() < 1e-9, "{d}");
    assert!(d.rotation.angle() < 1e-9);
    assert!(r.rms_px < 1e-6);

    // 0.5 px noise (a fixed pseudo-random pattern): the refinement lowers the reprojection
    // error of the homography pose, and the pose is within 1 mm / 0.2°.
    let noisy: Vec<[f64; 2]> = px
        .iter()
        .enumerate()
        .map(|(k, [u, v])| {
            let a = (k as f64 * 12.9898).sin() * 43758.5453;
            let b = (k as f64 * 78.233).sin() * 12345.6789;
            [u + (a - a.floor() - 0.5), v + (b - b.floor() - 0.5)]
        })
        .collect();
    let r = planar_pnp(&v, &xy, &noisy, &PnpSettings::default()).unwrap();
    assert_eq!(r.status, PnpStatus::Converged);
    assert!(r.rms_px <= r.initial_rms_px + 1e-12);
    let d = r.cam_T_target.inverse() * cam_T_target;
    assert!(
        d.translation.vector.norm() < 1e-3,
        "{}",
        d.translation.vector.norm()
    );
    assert!(d.rotation.angle().to_degrees() < 0.2);

    // Collinear points do not determine a pose: a status, not an error.
    let line: Vec<[f64; 2]> = (0..6).map(|k| [0.02 * k as f64, 0.0]).collect();
    let px = project(&v, &cam_T_target, &line);
    let r = planar_pnp(&v, &line, &px, &PnpSettings::default()).unwrap();
    assert_eq!(r.status, PnpStatus::Degenerate);
    // Too few points is malformed input.
    assert!(planar_pnp(&v, &xy[..3], &px[..3], &PnpSettings::default()).is_err());
}

fn pickcell(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args(args)
        .output()
        .expect("the binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn calibrate_run_sim_recovers_the_true_hand_eye_transform() {
    for cell in CELLS {
        let (code, stdout, stderr) = pickcell(&[
            "calibrate",
            "run",
            "--sim",
            "--cell",
            cell,
            "--seed",
            "3",
            "--noise-px",
            "0.5",
        ]);
        let v: serde_json::Value = serde_json::from_str(stdout.trim())
            .unwrap_or_else(|e| panic!("{cell}: stdout is JSON ({e}): {stdout}\n{stderr}"));
        assert_eq!(code, 0, "{cell}: {stderr}\n{}", v["error"]);
        let e = &v["error"];
        let rot = e["rotation_deg"].as_f64().unwrap();
        let tra = e["translation_mm"].as_f64().unwrap();
        assert!(rot < 1.0 && tra < 5.0, "{cell}: {rot}° / {tra} mm");
        // The truth is off the config's value, and the solve got much closer than that.
        let nominal_rot = e["nominal_rotation_deg"].as_f64().unwrap();
        assert!((nominal_rot - 1.0).abs() < 1e-9, "{cell}: {nominal_rot}");
        assert!(
            rot < 0.5 * nominal_rot,
            "{cell}: {rot}° vs the nominal {nominal_rot}°"
        );
        assert!(e["within_threshold"].as_bool().unwrap());
        // Same shape as `calibrate solve`, plus the truth.
        for key in [
            "mode",
            "X",
            "target",
            "rotation_residual_deg",
            "translation_residual_mm",
            "rejected",
            "warnings",
            "truth",
        ] {
            assert!(v.get(key).is_some(), "{cell}: no '{key}'");
        }
    }
}

#[test]
fn calibrate_plan_cli_prints_poses_and_spread() {
    let (code, stdout, stderr) = pickcell(&[
        "calibrate",
        "plan",
        "--cell",
        "panda_auto_parts",
        "--n",
        "5",
        "--seed",
        "1",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let poses = v["poses"].as_array().unwrap();
    assert_eq!(poses.len(), 5);
    for p in poses {
        assert_eq!(p["q"].as_array().unwrap().len(), 7);
        assert_eq!(p["base_T_flange"].as_array().unwrap().len(), 4);
    }
    assert!(v["spread"]["min_axis_angle_deg"].as_f64().unwrap() > 0.0);
    assert!(v["spread"]["tilt_deg"]["max"].as_f64().is_some());
}

#[test]
fn calibrate_plan_and_run_reject_bad_input_with_exit_2() {
    let (code, _, stderr) =
        pickcell(&["calibrate", "plan", "--cell", "aubo_i3_bobbins", "--n", "2"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("--n: need at least 3 poses"), "{stderr}");
    let (code, _, stderr) = pickcell(&["calibrate", "plan", "--cell", "no_such_cell"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("no_such_cell"), "{stderr}");
    assert!(
        stderr.contains("aubo_i3_bobbins"),
        "the known cells are listed: {stderr}"
    );
    // Every problem at once.
    let (code, _, stderr) = pickcell(&[
        "calibrate",
        "plan",
        "--cell",
        "aubo_i3_bobbins",
        "--n",
        "1",
        "--target-size",
        "0.2",
        "--flange-T-target",
        "0,0,0,0,0,0,1",
    ]);
    assert_eq!(code, 2);
    for needle in ["--n", "--target-size", "--flange-T-target"] {
        assert!(stderr.contains(needle), "missing {needle}: {stderr}");
    }
    let (code, _, stderr) = pickcell(&["calibrate", "run", "--cell", "aubo_i3_bobbins"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("--sim"), "{stderr}");
}

#[test]
fn calibrate_run_sim_without_noise_is_exact() {
    // Every frame convention of the loop (plan, sim, PnP, solve, truth) must line up: without
    // pixel noise the true X comes back to rounding error.
    for cell in CELLS {
        let (code, stdout, stderr) = pickcell(&[
            "calibrate",
            "run",
            "--sim",
            "--cell",
            cell,
            "--n",
            "6",
            "--noise-px",
            "0",
        ]);
        assert_eq!(code, 0, "{cell}: {stderr}");
        let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
        let e = &v["error"];
        for key in ["rotation_deg", "target_rotation_deg"] {
            assert!(e[key].as_f64().unwrap() < 1e-8, "{cell}: {key} {}", e[key]);
        }
        for key in ["translation_mm", "target_translation_mm"] {
            assert!(e[key].as_f64().unwrap() < 1e-8, "{cell}: {key} {}", e[key]);
        }
    }
}
