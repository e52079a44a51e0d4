//! Fault injection (`pickcell::sim::faults`): the faults file, and one test per fault class
//! showing that it is applied, counted and deterministic (same seed, same corruption), plus the
//! perception layer rejecting garbage with errors instead of panicking.
#![allow(non_snake_case)]

use nalgebra::{UnitQuaternion, Vector3};
use pickcell::cell::{collision_scene, plan_pick, plan_settings, Cell};
use pickcell::ik::{solve_ik, IkSettings, Workspace};
use pickcell::perception::synthetic::{SyntheticCapture, SyntheticSettings};
use pickcell::perception::{
    estimate_grasps, Capture, Decision, GraspReport, PerceptionError, PerceptionInput,
};
use pickcell::sim::{
    arm_for_cell, object_spec, tool_spec, world_for_cell, ArmSettings, FaultConfig, FaultInjector,
    GarbageKind, ObjectPhysics, SimError, WorldSettings,
};
use pickcell::spatial::Pose;
use std::path::PathBuf;

const CELLS: [&str; 3] = [
    "aubo_i3_bobbins",
    "panda_auto_parts",
    "denso_vs6556_usb_packs",
];

fn data(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/faults")
        .join(file)
}

fn cell(name: &str) -> Cell {
    Cell::resolve(name).expect("built-in cell")
}

fn config(text: &str) -> FaultConfig {
    FaultConfig::from_toml_str(text, "test").expect("valid faults")
}

/// A seeded synthetic capture of `n` objects in the cell's bin, from its first view pose.
fn synthetic(cell: &Cell, n: usize, seed: u64) -> SyntheticCapture {
    let q = cell.view_configurations[0].clone();
    let objects = cell.random_bin_objects(n, 0.2, 100 + seed);
    let s = SyntheticSettings {
        seed,
        ..SyntheticSettings::default()
    };
    cell.synthetic_capture(&q, &objects, &s).expect("capture")
}

fn estimate(
    cell: &Cell,
    input: &PerceptionInput,
    cap: &SyntheticCapture,
) -> Result<GraspReport, PerceptionError> {
    let depth = cap.depth.as_ref().map(|d| (d, cap.depth_camera));
    let c = Capture::new(input, Some(&cell.robot), depth)?;
    estimate_grasps(&cell.perception, &c)
}

fn keypoints(input: &PerceptionInput) -> Vec<[f64; 3]> {
    input
        .objects
        .iter()
        .flat_map(|d| d.keypoints.iter().copied())
        .collect()
}

fn bits(v: &[[f64; 3]]) -> Vec<u64> {
    v.iter().flatten().map(|x| x.to_bits()).collect()
}

// ---------------------------------------------------------------------------------------------
// The faults file

#[test]
fn example_file_switches_every_fault_on() {
    let c = FaultConfig::load(&data("all_faults.toml")).unwrap();
    assert_eq!(c.active().len(), 9, "{:?}", c.active());
    assert_eq!(c.keypoint_noise.std_px, 2.0);
    assert_eq!(c.torque_saturation.joints, vec![1, 2]);
    assert_eq!(c.perception_garbage.kinds.len(), GarbageKind::ALL.len());
    let p = FaultConfig::load(&data("perception_only.toml")).unwrap();
    assert_eq!(
        p.active(),
        vec!["keypoint_noise", "missing_keypoints", "depth_noise"]
    );
}

#[test]
fn no_file_and_an_empty_file_inject_nothing() {
    assert_eq!(config(""), FaultConfig::default());
    assert!(FaultConfig::default().active().is_empty());
    let cell = cell("panda_auto_parts");
    let cap = synthetic(&cell, 3, 1);
    let mut input = cap.input.clone();
    let mut depth = cap.depth.clone().unwrap();
    let mut f = FaultInjector::new(FaultConfig::default(), 5).unwrap();
    for _ in 0..20 {
        let what = f.corrupt_perception(&mut input, Some(&mut depth));
        assert!(!what.dropout && what.garbage.is_none(), "{what:?}");
        assert!(f.slip(1.0).is_none());
    }
    assert_eq!(input, cap.input);
    let same = depth
        .data
        .iter()
        .zip(&cap.depth.as_ref().unwrap().data)
        .all(|(a, b)| a.to_bits() == b.to_bits());
    assert!(same, "the depth image changed");
    let q = cell.view_configurations[0].clone();
    assert_eq!(f.read_encoders(&q), q);
    assert_eq!(f.hand_eye_offset(), Pose::identity());
    let believed = f.believed_cell(&cell);
    assert_eq!(believed.perception.mount, cell.perception.mount);
    let s = f.stats();
    assert_eq!(s.perception_calls, 20);
    assert_eq!(
        s.dropouts + s.keypoints_noised + s.keypoints_removed + s.depth_holes + s.slips,
        0
    );
}

#[test]
fn bad_faults_file_reports_every_problem_with_its_key_path() {
    let Err(SimError::Invalid { what, problems }) = FaultConfig::load(&data("bad.toml")) else {
        panic!("bad.toml must be rejected");
    };
    assert!(what.contains("bad.toml"), "{what}");
    let expect = [
        "gravity: unknown key",
        "keypoint_noise.outlier_probabilty: unknown key",
        "keypoint_noise.std_px: must be finite and >= 0",
        "missing_keypoints.probability: must be a probability",
        "hand_eye.translation:",
        "torque_saturation.effort_scale: must be in (0, 1]",
        "slip.probability:",
        "perception_garbage.kinds:",
        "perception_garbage.encoder_noise: unknown key",
    ];
    for e in expect {
        assert!(
            problems.iter().any(|p| p.starts_with(e)),
            "no problem starting with '{e}' in {problems:#?}"
        );
    }
    assert_eq!(problems.len(), expect.len(), "{problems:#?}");
    assert!(problems.iter().any(|p| p.contains("cosmic_rays")));
    // Not TOML at all: one problem, from the parser.
    assert!(FaultConfig::from_toml_str("[slip", "x").is_err());
    // A section that is not a table.
    let Err(SimError::Invalid { problems, .. }) = FaultConfig::from_toml_str("slip = 1", "x")
    else {
        panic!()
    };
    assert_eq!(problems, vec!["slip: expected a table, got integer"]);
}

// ---------------------------------------------------------------------------------------------
// One test per fault class

#[test]
fn keypoint_noise_and_outliers_are_applied_and_seeded() {
    let cell = cell("panda_auto_parts");
    let cap = synthetic(&cell, 4, 2);
    let c = config("[keypoint_noise]\nstd_px = 2.0\noutlier_probability = 0.2\noutlier_px = 40.0");
    let run = |seed: u64| {
        let mut f = FaultInjector::new(c.clone(), seed).unwrap();
        let mut input = cap.input.clone();
        let what = f.corrupt_perception(&mut input, None);
        (input, what, f.stats().clone())
    };
    let (a, what, stats) = run(7);
    let found = keypoints(&cap.input).iter().filter(|k| k[2] > 0.0).count() as u64;
    assert!(found >= 10, "only {found} keypoints found");
    assert_eq!(what.keypoints_noised, found);
    assert_eq!(stats.keypoints_noised, found);
    assert!(what.keypoint_outliers > 0 && what.keypoint_outliers < found);
    // Moved keypoints stay in the image with their flags, or are reported not found.
    let (before, after) = (keypoints(&cap.input), keypoints(&a));
    let mut moved = Vec::new();
    for (b, k) in before.iter().zip(&after) {
        if b[2] == 0.0 {
            assert_eq!(b, k);
        } else if k[2] == 0.0 {
            assert_eq!(k, &[0.0, 0.0, 0.0]);
        } else {
            assert_eq!(b[2], k[2]);
            moved.push(((k[0] - b[0]).powi(2) + (k[1] - b[1]).powi(2)).sqrt());
        }
    }
    assert_eq!(
        moved.len() as u64 + what.keypoints_pushed_out,
        found,
        "{what:?}"
    );
    assert!(moved.iter().all(|d| *d > 0.0));
    assert!(
        moved.iter().any(|d| *d > 10.0),
        "no outlier moved far: {moved:?}"
    );
    let (b, _, _) = run(7);
    assert_eq!(bits(&keypoints(&a)), bits(&keypoints(&b)), "same seed");
    let (other, _, _) = run(8);
    assert_ne!(
        bits(&keypoints(&a)),
        bits(&keypoints(&other)),
        "another seed"
    );
    // Pure noise: σ measured over many calls.
    let mut f = FaultInjector::new(config("[keypoint_noise]\nstd_px = 2.0"), 3).unwrap();
    let mut d2 = Vec::new();
    for _ in 0..100 {
        let mut input = cap.input.clone();
        f.corrupt_perception(&mut input, None);
        for (b, k) in before.iter().zip(keypoints(&input)) {
            if b[2] > 0.0 && k[2] > 0.0 {
                d2.push(k[0] - b[0]);
                d2.push(k[1] - b[1]);
            }
        }
    }
    let std = (d2.iter().map(|d| d * d).sum::<f64>() / d2.len() as f64).sqrt();
    assert!((std / 2.0 - 1.0).abs() < 0.05, "σ {std} px, expected 2");
}

#[test]
fn missing_keypoints_are_removed_at_the_configured_rate() {
    let cell = cell("denso_vs6556_usb_packs");
    let cap = synthetic(&cell, 4, 3);
    let c = config("[missing_keypoints]\nprobability = 0.3");
    let found = keypoints(&cap.input).iter().filter(|k| k[2] > 0.0).count();
    let run = |seed: u64| {
        let mut f = FaultInjector::new(c.clone(), seed).unwrap();
        let mut removed = 0;
        let mut last = cap.input.clone();
        for _ in 0..200 {
            let mut input = cap.input.clone();
            removed += f.corrupt_perception(&mut input, None).keypoints_removed;
            last = input;
        }
        assert_eq!(f.stats().keypoints_removed, removed);
        (removed, last)
    };
    let (removed, a) = run(11);
    let rate = removed as f64 / (200 * found) as f64;
    assert!((rate - 0.3).abs() < 0.03, "removed {rate}");
    let now = keypoints(&a).iter().filter(|k| k[2] > 0.0).count();
    assert!(now < found);
    assert_eq!(
        keypoints(&a).len(),
        keypoints(&cap.input).len(),
        "count kept"
    );
    let (removed_b, b) = run(11);
    assert_eq!(removed, removed_b);
    assert_eq!(a, b);
}

#[test]
fn depth_noise_and_holes_are_applied_and_seeded() {
    let cell = cell("aubo_i3_bobbins");
    let cap = synthetic(&cell, 2, 4);
    let clean = cap.depth.clone().unwrap();
    let valid = clean.valid_count();
    assert!(valid > 10_000);
    let c = config("[depth_noise]\nstd = 0.003\nhole_probability = 0.1");
    let run = |seed: u64| {
        let mut f = FaultInjector::new(c.clone(), seed).unwrap();
        let mut input = cap.input.clone();
        let mut d = clean.clone();
        let what = f.corrupt_perception(&mut input, Some(&mut d));
        assert_eq!(input, cap.input, "depth faults leave the detections alone");
        (d, what)
    };
    let (a, what) = run(1);
    assert_eq!(what.depth_holes + what.depth_pixels_noised, valid as u64);
    let rate = what.depth_holes as f64 / valid as f64;
    assert!((rate - 0.1).abs() < 0.01, "hole rate {rate}");
    assert_eq!(a.valid_count(), valid - what.depth_holes as usize);
    let diffs: Vec<f64> = a
        .data
        .iter()
        .zip(&clean.data)
        .filter(|(n, c)| n.is_finite() && c.is_finite())
        .map(|(n, c)| (*n - *c) as f64)
        .collect();
    let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
    let std = (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / diffs.len() as f64).sqrt();
    assert!(mean.abs() < 1e-4, "mean {mean}");
    assert!((std / 0.003 - 1.0).abs() < 0.05, "σ {std}");
    let (b, _) = run(1);
    let same = a
        .data
        .iter()
        .zip(&b.data)
        .all(|(x, y)| x.to_bits() == y.to_bits());
    assert!(same, "same seed, same depth");
    let (c2, _) = run(2);
    assert!(a
        .data
        .iter()
        .zip(&c2.data)
        .any(|(x, y)| x.to_bits() != y.to_bits()));
    // The estimators cope: holes and 3 mm noise still give a grasp.
    let noisy = SyntheticCapture {
        depth: Some(a),
        ..cap.clone()
    };
    let report = estimate(&cell, &cap.input, &noisy).unwrap();
    assert_ne!(report.decision, Decision::NothingToGrasp, "{report:?}");
}

#[test]
fn one_fault_class_does_not_shift_another_ones_stream() {
    let cell = cell("panda_auto_parts");
    let cap = synthetic(&cell, 3, 5);
    let kp = config("[keypoint_noise]\nstd_px = 1.0");
    let both = config("[keypoint_noise]\nstd_px = 1.0\n[depth_noise]\nstd = 0.002\n[missing_keypoints]\nprobability = 0.0");
    let noised = |c: &FaultConfig| {
        let mut f = FaultInjector::new(c.clone(), 9).unwrap();
        let mut input = cap.input.clone();
        let mut d = cap.depth.clone().unwrap();
        f.corrupt_perception(&mut input, Some(&mut d));
        keypoints(&input)
    };
    assert_eq!(bits(&noised(&kp)), bits(&noised(&both)));
}

#[test]
fn hand_eye_error_moves_the_believed_grasps_by_the_offset() {
    for name in CELLS {
        let cell = cell(name);
        let c = config("[hand_eye]\ntranslation = [0.004, -0.003, 0.0]");
        let f = FaultInjector::new(c, 1).unwrap();
        let believed = f.believed_cell(&cell);
        assert_eq!(believed.perception.mount, believed.config.camera.mount);
        assert_ne!(believed.perception.mount, cell.perception.mount);
        assert!((f.stats().hand_eye_translation - 0.005).abs() < 1e-12);
        let cap = synthetic(&cell, 1, 6);
        let truth = estimate(&cell, &cap.input, &cap).unwrap();
        let off = estimate(&believed, &cap.input, &cap).unwrap();
        let (Some(a), Some(b)) = (truth.candidates.first(), off.candidates.first()) else {
            panic!("{name}: no candidate: {truth:?}");
        };
        // A pure translation of the camera frame moves every estimated point by its length.
        let d = (b.base_T_grasp.translation.vector - a.base_T_grasp.translation.vector).norm();
        assert!((d - 0.005).abs() < 1e-9, "{name}: moved {d} m");
        let turn = a.base_T_grasp.rotation.angle_to(&b.base_T_grasp.rotation);
        assert!(turn < 1e-9, "{name}: turned {turn} rad");
    }
    // The random part is seeded, constant for an injector, and of the configured size.
    let c = config("[hand_eye]\nrandom_translation = 0.002\nrandom_rotation = 0.01");
    let a = FaultInjector::new(c.clone(), 3).unwrap().hand_eye_offset();
    let b = FaultInjector::new(c.clone(), 3).unwrap().hand_eye_offset();
    let other = FaultInjector::new(c, 4).unwrap().hand_eye_offset();
    assert_eq!(a, b);
    assert_ne!(a, other);
    assert!((a.translation.vector.norm() - 0.002).abs() < 1e-12);
    assert!((a.rotation.angle() - 0.01).abs() < 1e-12);
}

#[test]
fn encoder_noise_is_applied_to_every_reading_and_seeded() {
    let cell = cell("aubo_i3_bobbins");
    let q = cell.view_configurations[0].clone();
    let c = config("[encoder_noise]\nstd = 0.001");
    let readings = |seed: u64| {
        let mut f = FaultInjector::new(c.clone(), seed).unwrap();
        let r: Vec<Vec<f64>> = (0..2000).map(|_| f.read_encoders(&q)).collect();
        assert_eq!(f.stats().encoder_reads, 2000);
        assert!(f.stats().max_encoder_error > 0.002);
        r
    };
    let a = readings(1);
    let e: Vec<f64> = a
        .iter()
        .flat_map(|r| r.iter().zip(&q).map(|(x, t)| x - t))
        .collect();
    let mean = e.iter().sum::<f64>() / e.len() as f64;
    let std = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
    assert!(
        mean.abs() < 5e-5 && (std / 0.001 - 1.0).abs() < 0.03,
        "{mean} {std}"
    );
    assert_eq!(a, readings(1));
    assert_ne!(a, readings(2));
}

#[test]
fn torque_saturation_scales_the_chosen_effort_limits() {
    let cell = cell("panda_auto_parts");
    let mut world = world_for_cell(&cell, WorldSettings::default()).unwrap();
    let q = cell.view_configurations[0].clone();
    let mut arm = arm_for_cell(&mut world, &cell, &q, &ArmSettings::default()).unwrap();
    let nominal = arm.effort_limits().to_vec();
    let mut f = FaultInjector::new(
        config("[torque_saturation]\neffort_scale = 0.25\njoints = [1, 3]"),
        0,
    )
    .unwrap();
    f.apply_torque_saturation(&mut arm).unwrap();
    for (j, (now, was)) in arm.effort_limits().iter().zip(&nominal).enumerate() {
        let want = if j == 1 || j == 3 { 0.25 * was } else { *was };
        assert_eq!(*now, want, "joint {j}");
    }
    assert_eq!(f.stats().effort_scale, Some(0.25));
    assert_eq!(f.stats().saturated_joints, vec![1, 3]);
    // A joint the arm does not have is an error naming the key.
    let mut g = FaultInjector::new(
        config("[torque_saturation]\neffort_scale = 0.5\njoints = [7]"),
        0,
    )
    .unwrap();
    let Err(SimError::Invalid { problems, .. }) = g.apply_torque_saturation(&mut arm) else {
        panic!("joint 7 of 7 must be refused");
    };
    assert!(
        problems[0].starts_with("torque_saturation.joints[0]"),
        "{problems:?}"
    );
    // Off: the limits are left alone.
    let before = arm.effort_limits().to_vec();
    FaultInjector::none()
        .apply_torque_saturation(&mut arm)
        .unwrap();
    assert_eq!(arm.effort_limits(), &before[..]);
}

#[test]
fn slip_is_drawn_per_lift_and_lowers_the_grip_or_breaks_the_seal() {
    let c = config("[slip]\nprobability = 0.3\nforce_scale = 0.05");
    let draws = |seed: u64| {
        let mut f = FaultInjector::new(c.clone(), seed).unwrap();
        let e: Vec<_> = (0..1000).map(|_| f.slip(2.0)).collect();
        assert_eq!(f.stats().lifts, 1000);
        assert_eq!(
            f.stats().slips as usize,
            e.iter().filter(|x| x.is_some()).count()
        );
        e
    };
    let a = draws(5);
    let n = a.iter().flatten().count();
    assert!(
        (250..350).contains(&n),
        "{n} slips in 1000 lifts at p = 0.3"
    );
    assert!(a
        .iter()
        .flatten()
        .all(|e| (0.0..2.0).contains(&e.at) && e.force_scale == 0.05));
    assert_eq!(a, draws(5));
    assert_ne!(a, draws(6));
    let event = a.iter().flatten().next().copied().unwrap();

    // Parallel jaw: the squeeze force drops and the old one is returned for the restore.
    let cell = cell("aubo_i3_bobbins");
    let mut world = world_for_cell(&cell, WorldSettings::default()).unwrap();
    let q = cell.view_configurations[0].clone();
    let mut arm = arm_for_cell(&mut world, &cell, &q, &ArmSettings::kinematic()).unwrap();
    assert!(matches!(
        event.apply(&mut world, &mut arm),
        Err(SimError::NoTool(_))
    ));
    arm.attach_tool(&mut world, &tool_spec(&cell)).unwrap();
    let before = event.apply(&mut world, &mut arm).unwrap();
    let jaw = arm.tool.as_mut().unwrap().parallel_jaw().unwrap();
    assert_eq!(before, Some(20.0));
    assert!((jaw.spec.max_force - 1.0).abs() < 1e-12);

    // Suction: a sealed pack is let go, with the reason.
    let cell = self::cell("denso_vs6556_usb_packs");
    let mut world = world_for_cell(&cell, WorldSettings::default()).unwrap();
    let spec = object_spec(&cell, &ObjectPhysics::for_model(&cell.config.object)).unwrap();
    let floor = cell.config.bin.world_T_bin;
    let pack = world
        .add_object(&spec, &(floor * Pose::translation(0.0, 0.0, 0.0025)))
        .unwrap();
    world.run_for(0.2);
    let top = cell.base_T_world() * world.object_pose(pack).unwrap();
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let target = Pose::from_parts(
        (top.translation.vector + Vector3::new(0.0, 0.0, 0.0005)).into(),
        down,
    );
    let mut ws = Workspace::new(&cell.robot);
    let ik = solve_ik(
        &cell.robot,
        &mut ws,
        &target,
        &cell.robot.mid_configuration(),
        &IkSettings::default(),
    )
    .unwrap();
    assert!(ik.success());
    let mut arm = arm_for_cell(&mut world, &cell, &ik.q, &ArmSettings::kinematic()).unwrap();
    arm.attach_tool(&mut world, &tool_spec(&cell)).unwrap();
    let still = vec![0.0; ik.q.len()];
    for _ in 0..5 {
        arm.command(&ik.q, &still).unwrap();
        arm.step(&mut world, 1e-3).unwrap();
    }
    let seal = arm
        .tool
        .as_mut()
        .unwrap()
        .suction()
        .unwrap()
        .activate(&mut world);
    assert!(seal.sealed, "{seal:?}");
    assert_eq!(event.apply(&mut world, &mut arm).unwrap(), None);
    let cup = arm.tool.as_mut().unwrap().suction().unwrap();
    assert_eq!(cup.held_object(), None);
    assert!(cup.detached.as_ref().unwrap().contains("injected slip"));
}

#[test]
fn perception_dropout_returns_nothing_and_the_estimate_is_empty() {
    let cell = cell("panda_auto_parts");
    let cap = synthetic(&cell, 3, 7);
    let c = config("[perception_dropout]\nprobability = 0.4");
    let run = |seed: u64| {
        let mut f = FaultInjector::new(c.clone(), seed).unwrap();
        let mut pattern = Vec::new();
        for _ in 0..200 {
            let mut input = cap.input.clone();
            let what = f.corrupt_perception(&mut input, None);
            assert_eq!(what.dropout, input.objects.is_empty());
            if what.dropout {
                let report = estimate(&cell, &input, &cap).unwrap();
                assert_eq!(report.decision, Decision::NothingToGrasp);
                assert!(report.candidates.is_empty() && report.rejected.is_empty());
            }
            pattern.push(what.dropout);
        }
        assert_eq!(
            f.stats().dropouts as usize,
            pattern.iter().filter(|d| **d).count()
        );
        pattern
    };
    let a = run(1);
    let n = a.iter().filter(|d| **d).count();
    assert!((60..100).contains(&n), "{n} dropouts in 200 at p = 0.4");
    assert_eq!(a, run(1));
    assert_ne!(a, run(2));
}

#[test]
fn garbage_is_rejected_with_errors_by_the_perception_layer_never_a_panic() {
    for name in CELLS {
        let cell = cell(name);
        let cap = synthetic(&cell, 2, 8);
        assert!(estimate(&cell, &cap.input, &cap).is_ok());
        let scene = collision_scene(&cell).unwrap();
        let settings = plan_settings(&cell).unwrap();
        let q0 = cell.view_configurations[0].clone();
        for kind in GarbageKind::ALL {
            let text = format!(
                "[perception_garbage]\nprobability = 1.0\nkinds = [\"{}\"]",
                kind.name()
            );
            for (seed, input0) in [
                (1u64, cap.input.clone()),
                (2, {
                    // Garbage with nothing detected makes up a detection.
                    let mut empty = cap.input.clone();
                    empty.objects.clear();
                    empty
                }),
            ] {
                let mut f = FaultInjector::new(config(&text), seed).unwrap();
                let mut input = input0.clone();
                let mut depth = cap.depth.clone();
                let what = f.corrupt_perception(&mut input, depth.as_mut());
                assert_eq!(what.garbage, Some(kind));
                assert_eq!(f.stats().garbage[kind.name()], 1);
                assert_ne!(input, input0, "{name} {kind:?}: nothing changed");
                let Err(PerceptionError::Input { problems }) = estimate(&cell, &input, &cap) else {
                    panic!("{name} {kind:?}: garbage accepted");
                };
                assert!(!problems.is_empty());
                assert!(
                    problems.iter().all(|p| p.starts_with("objects[")),
                    "{name} {kind:?}: {problems:?}"
                );
                // The planner passes the error on.
                let d = cap.depth.as_ref().map(|d| (d, cap.depth_camera));
                assert!(plan_pick(&cell, &scene, &input, d, &q0, &settings).is_err());
                // Same seed, same garbage (NaN-aware comparison).
                let mut g = FaultInjector::new(config(&text), seed).unwrap();
                let mut again = input0.clone();
                g.corrupt_perception(&mut again, None);
                assert_eq!(
                    serde_json::to_string(&again).unwrap(),
                    serde_json::to_string(&input).unwrap()
                );
            }
        }
    }
}

#[test]
fn non_finite_robot_state_and_depth_are_errors_or_holes() {
    // Garbage beyond the detector's: NaN joints, a NaN flange pose, NaN and negative depth.
    let cell = cell("panda_auto_parts");
    let cap = synthetic(&cell, 1, 9);
    let mut input = cap.input.clone();
    let n = cell.robot.dof();
    input.base_T_flange = None;
    input.q = Some(vec![f64::NAN; n]);
    assert!(estimate(&cell, &input, &cap).is_err());
    input.q = Some(vec![f64::INFINITY; n]);
    assert!(estimate(&cell, &input, &cap).is_err());
    let mut depth = cap.depth.clone().unwrap();
    for (i, z) in depth.data.iter_mut().enumerate() {
        *z = match i % 3 {
            0 => f32::NAN,
            1 => -1.0,
            _ => f32::INFINITY,
        };
    }
    let garbage_depth = SyntheticCapture {
        depth: Some(depth),
        ..cap.clone()
    };
    // No valid depth: the object lacks data (a re-view), not an error and not a panic.
    let report = estimate(&cell, &cap.input, &garbage_depth).unwrap();
    assert!(report.candidates.is_empty(), "{report:?}");
}

#[test]
fn a_depth_image_that_does_not_match_its_camera_is_an_error() {
    let cell = cell("aubo_i3_bobbins");
    let cap = synthetic(&cell, 1, 10);
    let depth = cap.depth.clone().unwrap();
    let mut short = depth.clone();
    short.data.truncate(depth.data.len() / 2);
    let mut small_camera = cap.depth_camera;
    small_camera.width /= 2;
    for (img, cam) in [(&short, cap.depth_camera), (&depth, small_camera)] {
        let Err(PerceptionError::Input { problems }) =
            Capture::new(&cap.input, Some(&cell.robot), Some((img, cam)))
        else {
            panic!("a mismatched depth image must be refused");
        };
        assert!(problems[0].starts_with("depth: the image"), "{problems:?}");
    }
}
