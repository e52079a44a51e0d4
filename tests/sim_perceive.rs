//! From the simulated cell to the perception layer (`pickcell::sim::perceive`): objects dropped
//! into each seed cell's bin, seen from the cell's first view pose, converted, estimated by
//! `perception::estimate_grasps`, compared with the simulator's truth, and planned.
#![allow(non_snake_case)]

use pickcell::cell::{collision_scene, plan_pick, plan_settings, Cell, PickMotion};
use pickcell::perception::{
    estimate_grasps, Capture as PerceptionCapture, Decision, DepthView, GraspReport,
    PerceptionInput, PixelMap, Symmetry,
};
use pickcell::sim::perceive::pinhole_of;
use pickcell::sim::{
    arm_for_cell, cell_for_sensor, depth_pixel_map, object_spec, sim_camera, to_perception,
    tool_spec, world_for_cell, ArmSettings, Capture, CaptureNoise, DropSettings, ObjectPhysics,
    SensorSettings, SettleSettings, SimArm, SimCamera, SimError, SimPerception, SimWorld,
    WorldSettings,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

struct Scene {
    cell: Cell,
    world: SimWorld,
    arm: SimArm,
}

/// `n` objects of the cell's kind dropped from 0.25 m into its bin and settled, the arm
/// (kinematic, with its tool) at the cell's first view configuration.
fn scene(name: &str, n: usize, seed: u64) -> Scene {
    let cell = Cell::resolve(name).expect("built-in cell");
    let mut world = world_for_cell(&cell, WorldSettings::default()).expect("world");
    let spec = object_spec(&cell, &ObjectPhysics::for_model(&cell.config.object)).expect("spec");
    let drop = DropSettings {
        seed,
        drop_height: 0.25,
        release_interval: 0.15,
        settle: SettleSettings {
            max_time: 3.0,
            ..SettleSettings::default()
        },
        ..DropSettings::default()
    };
    let report = world.drop_objects(&[(spec, n)], &drop).expect("drop");
    assert_eq!(report.objects.len(), n, "{report:?}");
    assert!(report.settle.outside_bin.is_empty(), "{report:?}");
    let q = cell.view_configurations[0].clone();
    let mut arm = arm_for_cell(&mut world, &cell, &q, &ArmSettings::kinematic()).expect("arm");
    arm.attach_tool(&mut world, &tool_spec(&cell))
        .expect("tool");
    Scene { cell, world, arm }
}

fn capture(s: &Scene, cam: &SimCamera, seed: u64) -> Capture {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    cam.capture(&s.world, Some(&s.arm), &mut rng)
        .expect("capture")
}

fn estimate(cell: &Cell, p: &SimPerception) -> GraspReport {
    let cap = PerceptionCapture::new(&p.input, Some(&cell.robot), p.depth()).expect("capture");
    estimate_grasps(&cell.perception, &cap).expect("estimate")
}

fn median(mut v: Vec<f64>) -> f64 {
    assert!(!v.is_empty());
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Errors (m, rad) of each candidate of a fully visible object (every keypoint visible, mask
/// at least 99 %): the chosen grasp frame against the true one (for axisymmetric models, the
/// grasp point and the axis direction, the rotation about the axis being free).
fn grasp_errors(cell: &Cell, p: &SimPerception, report: &GraspReport) -> Vec<(f64, f64)> {
    let model = &cell.config.object;
    let base_T_world = cell.base_T_world();
    let cam_in_base = report.base_T_cam.translation.vector;
    let mut out = Vec::new();
    for c in &report.candidates {
        let truth = p.truth_of(c.object_id).expect("truth of a candidate");
        let det = &p.input.objects[c.object_id as usize];
        let fully_visible =
            det.mask_area_ratio >= 0.99 && det.keypoints.iter().all(|k| k[2] == 2.0);
        if !fully_visible {
            continue;
        }
        let base_T_object = base_T_world * truth.world_T_object;
        let viewer = base_T_object.inverse() * nalgebra::Point3::from(cam_in_base);
        let base_T_equiv = base_T_object * model.facing_equivalent(&viewer.coords);
        let true_grasp = base_T_equiv * model.grasps[c.grasp_index].object_T_grasp;
        let ep = (c.base_T_grasp.translation.vector - true_grasp.translation.vector).norm();
        let eo = match model.symmetry {
            Symmetry::Axisymmetric { axis } => (base_T_equiv.rotation * axis.into_inner())
                .angle(&(c.base_T_object.rotation * axis.into_inner())),
            _ => c.base_T_grasp.rotation.angle_to(&true_grasp.rotation),
        };
        out.push((ep, eo));
    }
    out
}

/// Grasp errors over seeded scenes; the first capture that yields a grasp candidate is also
/// planned with `plan_pick`, which must return a grasp motion.
fn accuracy(
    name: &str,
    sensor: &SensorSettings,
    seeds: std::ops::Range<u64>,
    per_scene: usize,
) -> (Vec<f64>, Vec<f64>) {
    let (mut ep, mut eo) = (Vec::new(), Vec::new());
    let mut planned = false;
    for seed in seeds {
        let s = scene(name, per_scene, seed);
        let cam = sim_camera(&s.cell, sensor).unwrap();
        let plan_cell = cell_for_sensor(&s.cell, &cam);
        let cap = capture(&s, &cam, seed);
        let p = to_perception(&plan_cell, &cap, None, 0).unwrap();
        let report = estimate(&plan_cell, &p);
        for (a, b) in grasp_errors(&plan_cell, &p, &report) {
            ep.push(a);
            eo.push(b);
        }
        if !planned && report.decision == Decision::Grasp {
            planned = true;
            let scene = collision_scene(&plan_cell).unwrap();
            let settings = plan_settings(&plan_cell).unwrap();
            let q0 = &plan_cell.view_configurations[0];
            let plan = plan_pick(&plan_cell, &scene, &p.input, p.depth(), q0, &settings).unwrap();
            let PickMotion::Grasp {
                candidate, variant, ..
            } = &plan.motion
            else {
                panic!(
                    "{name} seed {seed}: no grasp planned: {:?} / {:?}",
                    plan.tried, plan.grasps.rejected
                );
            };
            let c = &plan.grasps.candidates[*candidate];
            eprintln!(
                "{name} seed {seed}: planned object {} ({}, {variant}) after {} failed candidate(s)",
                c.object_id,
                c.grasp_name,
                plan.tried.len()
            );
        }
    }
    assert!(planned, "{name}: no capture gave a grasp candidate");
    (ep, eo)
}

fn check_accuracy(name: &str) {
    let t = std::time::Instant::now();
    let (ep, eo) = accuracy(name, &SensorSettings::default(), 0..8, 3);
    eprintln!(
        "{name}: {} fully visible candidates, median {:.2} mm / {:.2}°, max {:.2} mm / {:.2}° ({:.1} s)",
        ep.len(),
        median(ep.clone()) * 1e3,
        median(eo.clone()).to_degrees(),
        ep.iter().cloned().fold(0.0, f64::max) * 1e3,
        eo.iter().cloned().fold(0.0, f64::max).to_degrees(),
        t.elapsed().as_secs_f64()
    );
    assert!(
        ep.len() >= 4,
        "{name}: only {} fully visible candidates",
        ep.len()
    );
    assert!(median(ep) < 0.004, "{name}: median position error");
    assert!(median(eo) < 3f64.to_radians(), "{name}: median angle error");
}

#[test]
fn bobbins_are_estimated_within_millimetres() {
    check_accuracy("aubo_i3_bobbins");
}

#[test]
fn auto_parts_are_estimated_within_millimetres() {
    check_accuracy("panda_auto_parts");
}

#[test]
fn usb_packs_are_estimated_within_millimetres() {
    check_accuracy("denso_vs6556_usb_packs");
}

/// Noise-free captures: keypoints are the pinhole projections of the truth, the camera pose
/// the perception layer computes from q is the simulated one, and depth looked up at a
/// keypoint's colour pixel lands on the true keypoint (the depth frame and the colour → depth
/// pixel map agree, the map keeps rays), also at depth resolutions other than the configured
/// one.
#[test]
fn depth_pixels_and_camera_pose_follow_the_perception_conventions() {
    for (name, size) in [
        ("aubo_i3_bobbins", None),
        ("panda_auto_parts", Some([320, 240])),
        ("denso_vs6556_usb_packs", Some([256, 212])),
    ] {
        let mut errors = Vec::new();
        let mut dims = (0, 0);
        // A few piles: upside-down parts show no keypoints at all.
        for seed in 11..16 {
            let s = scene(name, 3, seed);
            let sensor = SensorSettings {
                depth_size: size,
                noise: CaptureNoise::none(),
                ..SensorSettings::default()
            };
            let cam = sim_camera(&s.cell, &sensor).unwrap();
            let cap = capture(&s, &cam, 1);
            if s.cell.config.camera.depth.is_some() && size.is_some() {
                // The configured map is for the 512 x 424 depth camera: refused, not misused.
                let Err(SimError::Invalid { problems, .. }) = to_perception(&s.cell, &cap, None, 0)
                else {
                    panic!("{name}: a stale colour -> depth map must be refused");
                };
                assert!(problems[0].contains("cell_for_sensor"), "{problems:?}");
            }
            let plan_cell = cell_for_sensor(&s.cell, &cam);
            let p = to_perception(&plan_cell, &cap, None, 0).unwrap();
            let n = plan_cell.config.object.keypoints.len();
            dims = (p.depth_camera.width, p.depth_camera.height);
            assert!(!p.input.objects.is_empty(), "{name}: nothing detected");
            assert!(p.input.problems(n).is_empty(), "{:?}", p.input.problems(n));
            let json = serde_json::to_string(&p.input).unwrap();
            assert_eq!(PerceptionInput::from_json_str(&json).unwrap(), p.input);
            assert_eq!(
                p.input.q.is_some(),
                s.cell.perception.mount.is_eye_in_hand()
            );

            let report = estimate(&plan_cell, &p);
            let base_T_cam = s.cell.base_T_world() * cap.world_T_cam;
            let dt = (report.base_T_cam.translation.vector - base_T_cam.translation.vector).norm();
            let dr = report.base_T_cam.rotation.angle_to(&base_T_cam.rotation);
            assert!(
                dt < 1e-5 && dr < 1e-5,
                "{name}: base_T_cam off by {dt} m, {dr} rad"
            );

            let view = DepthView {
                image: &p.depth,
                colour: p.input.camera,
                depth: p.depth_camera,
                map: plan_cell
                    .perception
                    .pixel_map
                    .unwrap_or_else(|| PixelMap::between(&p.input.camera, &p.depth_camera)),
            };
            // The map takes a colour pixel to the depth pixel on the same ray.
            for (u, v) in [
                (0.0, 0.0),
                (0.37, 0.81),
                (0.5, 0.5),
                (0.93, 0.12),
                (1.0, 1.0),
            ] {
                let cam = p.input.camera;
                let (u, v) = (u * (cam.width - 1) as f64, v * (cam.height - 1) as f64);
                let (ud, vd) = view.depth_pixel(u, v);
                let a = cam.ray(u, v).normalize();
                let b = p.depth_camera.ray(ud, vd).normalize();
                assert!((a - b).norm() < 1e-12, "{name}: ({u}, {v}) -> ({ud}, {vd})");
            }
            for (i, d) in p.input.objects.iter().enumerate() {
                let truth = p.truth_of(i as u64).unwrap();
                assert_eq!(d.id, Some(i as u64));
                assert_eq!(d.keypoints.len(), n);
                // The simulated detector reports a two-sided pack's keypoints on its +z face
                // even when that face is down (then only silhouette corners pass as visible):
                // only packs showing that face are compared.
                let viewer_z =
                    (truth.world_T_object.inverse() * cap.world_T_cam.translation.vector).z;
                let hidden_face = matches!(
                    plan_cell.config.object.symmetry,
                    Symmetry::PlanarTwoSided { .. }
                ) && viewer_z < 0.0;
                for (k, kp) in d.keypoints.iter().enumerate() {
                    if kp[2] != 2.0 {
                        continue;
                    }
                    let uv = p.input.camera.project(&truth.keypoints_cam[k]).unwrap();
                    assert!((uv[0] - kp[0]).abs() < 1e-9 && (uv[1] - kp[1]).abs() < 1e-9);
                    if hidden_face {
                        continue;
                    }
                    if let Ok(x) = view.surface_point(kp[0], kp[1], &plan_cell.perception.lookup) {
                        errors.push((x - truth.keypoints_cam[k]).norm());
                    }
                }
            }
            if errors.len() >= 6 {
                break;
            }
        }
        let count = errors.len();
        assert!(count >= 4, "{name}: {count} depth lookups");
        let med = median(errors.clone());
        eprintln!(
            "{name} depth {}x{}: {count} keypoint lookups, median {:.2} mm, max {:.2} mm from the truth",
            dims.0,
            dims.1,
            med * 1e3,
            errors.iter().cloned().fold(0.0, f64::max) * 1e3
        );
        // Corners of a pack mix its 2 mm step to the floor into the window: ~1.5 mm there.
        assert!(med < 2e-3, "{name}: median depth lookup error {med} m");
    }
}

/// The seed cells' perception settings at the 160 x 120 depth image of the real-time target:
/// measured, not asserted beyond "converts and estimates". `cargo test --test sim_perceive --
/// --ignored --nocapture`.
#[test]
#[ignore]
fn accuracy_at_160_by_120_depth() {
    let sensor = SensorSettings {
        depth_size: Some([160, 120]),
        ..SensorSettings::default()
    };
    for name in [
        "aubo_i3_bobbins",
        "panda_auto_parts",
        "denso_vs6556_usb_packs",
    ] {
        let (mut ep, mut eo, mut decisions) = (Vec::new(), Vec::new(), Vec::new());
        for seed in 0..8 {
            let s = scene(name, 3, seed);
            let cam = sim_camera(&s.cell, &sensor).unwrap();
            let plan_cell = cell_for_sensor(&s.cell, &cam);
            let cap = capture(&s, &cam, seed);
            let p = to_perception(&plan_cell, &cap, None, 0).unwrap();
            let report = estimate(&plan_cell, &p);
            decisions.push(report.decision);
            for (a, b) in grasp_errors(&plan_cell, &p, &report) {
                ep.push(a);
                eo.push(b);
            }
        }
        let grasp = decisions.iter().filter(|d| **d == Decision::Grasp).count();
        eprintln!(
            "{name} at 160x120: {grasp} of 8 captures gave a grasp; {} fully visible candidates{}",
            ep.len(),
            if ep.is_empty() {
                String::new()
            } else {
                format!(
                    ", median {:.2} mm / {:.2}°",
                    median(ep) * 1e3,
                    median(eo).to_degrees()
                )
            }
        );
    }
}

#[test]
fn a_configured_rgb_to_depth_map_is_rescaled_with_the_depth_image() {
    let mut cell = Cell::resolve("denso_vs6556_usb_packs").unwrap();
    let colour = cell.config.camera.camera;
    let native = cell.config.camera.depth.as_ref().unwrap().camera;
    // Given explicitly, the K_depth K_colour^-1 map must rescale into the same map as the
    // one computed for the rescaled camera.
    cell.config.camera.depth.as_mut().unwrap().rgb_to_depth =
        Some(PixelMap::between(&colour, &native));
    for size in [[512, 424], [256, 212], [160, 120], [97, 61]] {
        let sensor = SensorSettings {
            depth_size: Some(size),
            ..SensorSettings::default()
        };
        let cam = sim_camera(&cell, &sensor).unwrap();
        let got = depth_pixel_map(&cell, &cam.depth).unwrap();
        let want = PixelMap::between(&colour, &pinhole_of(&cam.depth));
        for (a, b) in got.0.iter().flatten().zip(want.0.iter().flatten()) {
            assert!((a - b).abs() < 1e-9, "{size:?}: {got:?} vs {want:?}");
        }
        assert_eq!(cell_for_sensor(&cell, &cam).perception.pixel_map, Some(got));
    }
    // Cells with depth registered to colour need no map: perception derives it.
    let aubo = Cell::resolve("aubo_i3_bobbins").unwrap();
    let cam = sim_camera(&aubo, &SensorSettings::default()).unwrap();
    assert_eq!(cam.depth, cam.color);
    assert_eq!(depth_pixel_map(&aubo, &cam.depth), None);
    assert_eq!(cell_for_sensor(&aubo, &cam).perception.pixel_map, None);
    let bad = SensorSettings {
        depth_size: Some([0, 120]),
        ..SensorSettings::default()
    };
    assert!(sim_camera(&aubo, &bad).is_err());
}
