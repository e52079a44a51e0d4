//! The simulated cell's physics core (`pickcell::sim`): settling, determinism, both arms, both
//! tools and the camera. Each test runs a few seconds of simulated time.
#![allow(non_snake_case)]
// Joint values are copied from the cell configs (0.7854, 1.5708 are their roundings).
#![allow(clippy::approx_constant)]

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use pickcell::ik::{solve_ik, IkSettings, Workspace};
use pickcell::kinematics::{base_T_link_at, forward_kinematics, Data};
use pickcell::model::RobotModel;
use pickcell::sim::{
    lift_and_hold, ArmKind, ArmSettings, BinSpec, CameraMount, CameraView, CaptureNoise,
    DropSettings, GraspSettings, ObjectSpec, ParallelJawSpec, SimArm, SimCamera, SimWorld,
    SuctionSpec, TableSpec, ToolSpec, WorldSettings,
};
use pickcell::spatial::Pose;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

fn pose(x: f64, y: f64, z: f64, r: UnitQuaternion<f64>) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), r)
}

/// Seed 000's bin (`cell_configs/aubo_i3_bobbins.toml`) on its table.
fn bin_000() -> BinSpec {
    BinSpec {
        world_T_bin: Pose::translation(0.38, 0.0, 0.82),
        inner_size: [0.28, 0.22],
        wall_thickness: 0.008,
        height: 0.10,
        floor_thickness: 0.02,
        friction: 0.5,
    }
}

/// Seed 001's bin (`cell_configs/panda_auto_parts.toml`), in front of a Panda at the origin.
fn bin_001() -> BinSpec {
    BinSpec {
        world_T_bin: Pose::translation(0.50, 0.0, 0.02),
        inner_size: [0.36, 0.28],
        wall_thickness: 0.008,
        height: 0.12,
        floor_thickness: 0.02,
        friction: 0.5,
    }
}

fn world_with(bin: BinSpec) -> SimWorld {
    let table = TableSpec::under_bin(&bin, 0.1);
    SimWorld::new(WorldSettings::default(), bin, Some(table)).expect("valid world")
}

fn quintic(t: f64, duration: f64) -> (f64, f64) {
    let tau = (t / duration).clamp(0.0, 1.0);
    let s = tau.powi(3) * (10.0 - 15.0 * tau + 6.0 * tau * tau);
    let ds = 30.0 * tau * tau * (1.0 - tau).powi(2) / duration;
    (s, ds)
}

/// A joint-space quintic from `qa` to `qb` in `duration`.
fn joint_path(qa: &[f64], qb: &[f64], duration: f64) -> impl Fn(f64) -> (Vec<f64>, Vec<f64>) {
    let (qa, qb) = (qa.to_vec(), qb.to_vec());
    move |t| {
        let (s, ds) = quintic(t, duration);
        let q = qa.iter().zip(&qb).map(|(a, b)| a + s * (b - a)).collect();
        let v = qa.iter().zip(&qb).map(|(a, b)| ds * (b - a)).collect();
        (q, v)
    }
}

/// A straight TCP line from `a` to `b` (base frame, constant orientation of `a`) as IK samples
/// every ~5 mm, followed with a quintic time law.
fn line_path(
    model: &RobotModel,
    q_seed: &[f64],
    base_T_a: &Pose,
    base_T_b: &Pose,
    duration: f64,
) -> impl Fn(f64) -> (Vec<f64>, Vec<f64>) {
    let mut ws = Workspace::new(model);
    let d = base_T_b.translation.vector - base_T_a.translation.vector;
    let k = ((d.norm() / 0.005).ceil() as usize).max(1);
    let mut samples: Vec<Vec<f64>> = Vec::new();
    let mut seed = q_seed.to_vec();
    for i in 0..=k {
        let p = Pose::from_parts(
            Translation3::from(base_T_a.translation.vector + d * (i as f64 / k as f64)),
            base_T_a.rotation,
        );
        let r = solve_ik(model, &mut ws, &p, &seed, &IkSettings::default()).expect("ik runs");
        assert!(r.success(), "IK failed at sample {i} of the line");
        if let Some(prev) = samples.last() {
            let jump = prev
                .iter()
                .zip(&r.q)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(jump < 0.2, "IK jumped {jump} rad between line samples");
        }
        seed = r.q.clone();
        samples.push(r.q);
    }
    move |t| {
        let (s, ds) = quintic(t, duration);
        let x = s * k as f64;
        let i = (x.floor() as usize).min(k - 1);
        let f = x - i as f64;
        let (a, b) = (&samples[i], &samples[i + 1]);
        let q = a.iter().zip(b).map(|(a, b)| a + f * (b - a)).collect();
        let v = a
            .iter()
            .zip(b)
            .map(|(a, b)| (b - a) * k as f64 * ds)
            .collect();
        (q, v)
    }
}

/// Runs `path` for `duration` at 1 kHz, then holds its end for `hold`.
fn follow(
    world: &mut SimWorld,
    arm: &mut SimArm,
    path: &dyn Fn(f64) -> (Vec<f64>, Vec<f64>),
    duration: f64,
    hold: f64,
) {
    let dt = 1e-3;
    let n = (duration / dt).round() as usize;
    for k in 1..=n {
        let (q, v) = path(k as f64 * dt);
        arm.command(&q, &v).unwrap();
        arm.step(world, dt).unwrap();
    }
    let (q, _) = path(duration);
    let zero = vec![0.0; q.len()];
    for _ in 0..(hold / dt).round() as usize {
        arm.command(&q, &zero).unwrap();
        arm.step(world, dt).unwrap();
    }
}

#[test]
fn dropped_bobbins_come_to_rest_inside_the_bin() {
    let mut world = world_with(bin_000());
    let report = world
        .drop_objects(&[(ObjectSpec::bobbin(), 25)], &DropSettings::default())
        .unwrap();
    assert_eq!(report.objects.len(), 25);
    assert_eq!(report.not_released, 0);
    assert!(
        report.settle.settled,
        "pile still moving: {:?}",
        report.settle
    );
    assert!(
        report.settle.outside_bin.is_empty(),
        "outside: {:?}",
        report.settle.outside_bin
    );
    for i in world.active_objects() {
        let p = world.object_pose(i).unwrap();
        // Resting: on the floor or on other bobbins, never under the floor or above the rim.
        let z = p.translation.z - 0.82;
        assert!(
            (0.008..0.10).contains(&z),
            "object {i} centre at {z} m above the floor"
        );
    }
    let (depth, who) = world.max_penetration();
    assert!(depth < 1e-3, "penetration {depth} m between {who:?}");
}

fn settled_poses(seed: u64) -> Vec<[f32; 7]> {
    let mut world = world_with(bin_000());
    let settings = DropSettings {
        seed,
        settle: pickcell::sim::SettleSettings {
            max_time: 3.0,
            ..Default::default()
        },
        ..Default::default()
    };
    world
        .drop_objects(
            &[(ObjectSpec::bobbin(), 8), (ObjectSpec::usb_pack(), 4)],
            &settings,
        )
        .unwrap();
    world
        .objects
        .iter()
        .map(|o| {
            let p = world.physics.bodies[o.body].position();
            let (t, q) = (p.translation, p.rotation);
            [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
        })
        .collect()
}

#[test]
fn same_seed_same_settled_poses_bit_for_bit() {
    let a = settled_poses(7);
    let b = settled_poses(7);
    let bits =
        |v: &Vec<[f32; 7]>| -> Vec<u32> { v.iter().flatten().map(|x| x.to_bits()).collect() };
    assert_eq!(bits(&a), bits(&b));
    // Printed so that two processes can be compared too (`--nocapture`).
    let digest = bits(&a)
        .iter()
        .fold(0u64, |h, x| h.rotate_left(5) ^ (*x as u64));
    eprintln!("settled-pose digest (seed 7): {digest:016x}");
    let c = settled_poses(8);
    assert_ne!(bits(&a), bits(&c), "another seed must give another pile");
}

fn panda_q_a() -> Vec<f64> {
    vec![0.0, -0.396, 0.0, -2.1768, 0.0, 1.7808, 0.7854]
}

fn panda_q_b() -> Vec<f64> {
    vec![0.8, 0.2, -0.5, -1.6, 0.6, 1.9, -0.3]
}

#[test]
fn kinematic_arm_follows_the_command_exactly() {
    let model = RobotModel::builtin("panda").unwrap();
    let mut world = world_with(bin_001());
    let mut arm = SimArm::new(
        &mut world,
        &model,
        &Pose::identity(),
        &panda_q_a(),
        &ArmSettings::kinematic(),
    )
    .unwrap();
    assert_eq!(arm.kind(), ArmKind::Kinematic);
    let path = joint_path(&panda_q_a(), &panda_q_b(), 1.0);
    let mut data = Data::new(&model);
    for k in 1..=1000 {
        let (q, v) = path(k as f64 * 1e-3);
        arm.command(&q, &v).unwrap();
        arm.step(&mut world, 1e-3).unwrap();
        let (qm, vm) = arm.read(&world);
        assert_eq!(qm, q, "tick {k}");
        assert_eq!(vm, v, "tick {k}");
        if k % 100 == 0 {
            forward_kinematics(&model, &mut data, &q).unwrap();
            for (li, (name, p)) in arm.link_poses(&world).iter().enumerate() {
                let fk = base_T_link_at(&model, &data, li);
                let e = (p.translation.vector - fk.translation.vector).norm();
                assert!(e < 1e-5, "tick {k}, link {name}: {e} m from FK");
            }
        }
    }
    assert_eq!(arm.stats().max_error(), 0.0);
}

/// Measured: 3 s quintic A → B at 1 kHz, gravity compensated: max error 4.7e-4 rad.
const PANDA_TRACKING_BOUND: f64 = 1e-3;

#[test]
fn multibody_panda_tracks_a_joint_path() {
    let model = RobotModel::builtin("panda").unwrap();
    let mut world = world_with(bin_001());
    let mut arm = SimArm::new(
        &mut world,
        &model,
        &Pose::identity(),
        &panda_q_a(),
        &ArmSettings::default(),
    )
    .unwrap();
    let path = joint_path(&panda_q_a(), &panda_q_b(), 3.0);
    follow(&mut world, &mut arm, &path, 3.0, 0.3);
    let stats = arm.stats().clone();
    eprintln!(
        "panda multibody: max {:?} rms {:?} lag {:?} saturated {:?}",
        stats.max_abs_error,
        stats.rms_error(),
        stats.lag(),
        stats.saturated_steps
    );
    assert!(
        stats.max_error() < PANDA_TRACKING_BOUND,
        "max error {}",
        stats.max_error()
    );
    let (q, _) = arm.read(&world);
    let end_err = q
        .iter()
        .zip(&panda_q_b())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(end_err < 1e-3, "settled {end_err} rad from the goal");
    // The multibody's joint convention is the model's: its links sit at FK(q measured).
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &q).unwrap();
    for (li, (name, p)) in arm.link_poses(&world).iter().enumerate() {
        let fk = base_T_link_at(&model, &data, li);
        let e = (p.translation.vector - fk.translation.vector).norm();
        let a = (p.rotation.inverse() * fk.rotation).angle();
        assert!(e < 1e-4 && a < 1e-4, "link {name}: {e} m, {a} rad from FK");
    }
    assert_eq!(stats.limit_violations, 0);
}

fn down_closing_along(y_world: bool) -> UnitQuaternion<f64> {
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
    if y_world {
        down * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI / 2.0)
    } else {
        down
    }
}

#[test]
fn parallel_gripper_closes_on_a_bobbin_and_lifts_it() {
    let flange_T_tcp = pose(
        0.0,
        0.0,
        0.1034,
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -PI / 4.0),
    );
    let model = RobotModel::builtin("panda")
        .unwrap()
        .with_tcp(&flange_T_tcp)
        .unwrap();
    // Fingers on impulse joints to the flange link (the default) and in the arm's multibody.
    for (force, must_hold, in_multibody) in [
        (20.0, true, false),
        (0.05, false, false),
        (20.0, true, true),
    ] {
        let mut world = world_with(bin_001());
        // A bobbin on the floor, axis along world x, resting on its flanges (r = 16 mm).
        let floor_z = 0.02;
        let bobbin = world
            .add_object(
                &ObjectSpec::bobbin(),
                &Pose::translation(0.5, 0.0, floor_z + 0.016),
            )
            .unwrap();
        world.run_for(0.2);
        let obj = world.object_pose(bobbin).unwrap();
        let grasp = Pose::from_parts(obj.translation, down_closing_along(true));
        let above = Pose::translation(0.0, 0.0, 0.15) * grasp;
        let mut ws = Workspace::new(&model);
        let q_above = solve_ik(
            &model,
            &mut ws,
            &above,
            &panda_q_a(),
            &IkSettings::default(),
        )
        .unwrap()
        .q;
        let mut arm = SimArm::new(
            &mut world,
            &model,
            &Pose::identity(),
            &q_above,
            &ArmSettings::default(),
        )
        .unwrap();
        let mut spec = ParallelJawSpec::new(0.08, [0.008, 0.020, 0.045]);
        spec.fingertip_z = 0.005;
        spec.max_force = force;
        spec.fingers_in_multibody = in_multibody;
        arm.attach_tool(&mut world, &ToolSpec::ParallelJaw(spec))
            .unwrap();
        let down = line_path(&model, &q_above, &above, &grasp, 1.5);
        follow(&mut world, &mut arm, &down, 1.5, 0.1);
        let (q_grasp, _) = down(1.5);
        let jaw = arm.tool.as_mut().unwrap().parallel_jaw().unwrap();
        // Open, the fingers straddle the bobbin without touching it.
        assert_eq!(jaw.object_between_fingers(&world), None);
        jaw.close(&mut world);
        let still = joint_path(&q_grasp, &q_grasp, 1.0);
        follow(&mut world, &mut arm, &still, 1.0, 0.0);
        let jaw = arm.tool.as_mut().unwrap().parallel_jaw().unwrap();
        let opening = jaw.opening(&world);
        assert!(
            (opening - 0.018).abs() < 0.002,
            "closed to {opening} m on an 18 mm tube"
        );
        assert_eq!(jaw.object_between_fingers(&world), Some(bobbin));
        let lift = line_path(&model, &q_grasp, &grasp, &above, 1.5);
        let settings = GraspSettings {
            hold_time: 1.0,
            ..Default::default()
        };
        let report =
            lift_and_hold(&mut world, &mut arm, bobbin, &lift, 1.5, 1e-3, settings).unwrap();
        eprintln!("force {force} N: {report:?}");
        assert_eq!(report.held(), must_hold, "{report:?}");
        if must_hold {
            assert!(report.object_rise > 0.14, "{report:?}");
            assert!(report.max_slip < 0.003, "{report:?}");
        }
        assert!(
            world.robot_scene_contacts(0.0).is_empty(),
            "the arm touched the bin"
        );
    }
}

fn vs6556_with_cup() -> (RobotModel, SuctionSpec) {
    let model = RobotModel::builtin("vs6556")
        .unwrap()
        .with_tcp(&Pose::translation(0.0, 0.0, 0.12))
        .unwrap();
    (model, SuctionSpec::new(0.03))
}

#[test]
fn suction_cup_lifts_a_flat_pack_and_refuses_a_tilted_one() {
    let (model, cup) = vs6556_with_cup();
    let bin = BinSpec {
        world_T_bin: Pose::translation(0.45, 0.0, 0.02),
        inner_size: [0.36, 0.30],
        wall_thickness: 0.006,
        height: 0.08,
        floor_thickness: 0.02,
        friction: 0.5,
    };
    let floor = 0.02;
    let q0 = vec![0.0, 0.3, 1.6, 0.0, 1.2, 0.0];
    // Support heights under the pack's +x end: none (flat), ~4° and ~18° of tilt.
    for support in [0.0f64, 0.0056, 0.0247] {
        let mut world = world_with(bin.clone());
        let tilt0 = (support / 0.08).asin();
        if support > 0.0 {
            world
                .add_static_box(
                    &Pose::translation(0.49, 0.0, floor + 0.5 * support),
                    [0.02, 0.08, support],
                    0.6,
                )
                .unwrap();
        }
        // The pack's object frame is on its top face; its −x edge on the floor.
        let rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -tilt0);
        let start = pose(
            0.45 - 0.0505 * (1.0 - tilt0.cos()),
            0.0,
            floor + 0.0025 + 0.0505 * tilt0.sin(),
            rot,
        );
        let pack = world.add_object(&ObjectSpec::usb_pack(), &start).unwrap();
        world.run_for(0.2);
        let p = world.object_pose(pack).unwrap();
        let normal = p.rotation * Vector3::z();
        let tilt = normal.z.acos();
        // Cup straight down over the face centre, its lowest lip point 0.5 mm above the face.
        let top = p.translation.vector;
        let rise = 0.5 * cup.cup_diameter * tilt.tan();
        let contact = pose(
            top.x,
            top.y,
            top.z + rise + 0.0005,
            down_closing_along(false),
        );
        let above = Pose::translation(0.0, 0.0, 0.10) * contact;
        let mut ws = Workspace::new(&model);
        let q_above = solve_ik(&model, &mut ws, &above, &q0, &IkSettings::default())
            .unwrap()
            .q;
        let mut arm = SimArm::new(
            &mut world,
            &model,
            &Pose::identity(),
            &q_above,
            &ArmSettings::kinematic(),
        )
        .unwrap();
        arm.attach_tool(&mut world, &ToolSpec::Suction(cup.clone()))
            .unwrap();
        let down = line_path(&model, &q_above, &above, &contact, 1.0);
        follow(&mut world, &mut arm, &down, 1.0, 0.05);
        let moved = (world.object_pose(pack).unwrap().translation.vector - top).norm();
        assert!(moved < 2e-4, "the approach pushed the pack {moved} m");
        let seal = arm
            .tool
            .as_mut()
            .unwrap()
            .suction()
            .unwrap()
            .activate(&mut world);
        eprintln!("tilt {:.1}°: {seal:?}", tilt.to_degrees());
        assert!((seal.max_tilt - tilt).abs() < 0.01, "{seal:?}");
        if tilt < 5f64.to_radians() {
            assert!(seal.sealed, "{seal:?}");
            assert_eq!(seal.object, Some(pack));
            assert!(seal.max_gap < cup.max_gap, "{seal:?}");
        } else {
            assert!(
                tilt > cup.max_tilt,
                "the support should tilt the pack beyond 15°"
            );
            assert!(!seal.sealed, "{seal:?}");
            assert!(seal.reason.as_ref().unwrap().contains("tilted"), "{seal:?}");
            assert_eq!(
                arm.tool.as_mut().unwrap().suction().unwrap().held_object(),
                None
            );
            continue;
        }
        if support == 0.0 {
            let (q_contact, _) = down(1.0);
            let lift = line_path(&model, &q_contact, &contact, &above, 1.0);
            let settings = GraspSettings {
                hold_time: 1.0,
                ..Default::default()
            };
            let report =
                lift_and_hold(&mut world, &mut arm, pack, &lift, 1.0, 1e-3, settings).unwrap();
            assert!(report.held(), "{report:?}");
            assert!(report.object_rise > 0.095, "{report:?}");
            // Vacuum off: the pack falls.
            arm.tool
                .as_mut()
                .unwrap()
                .suction()
                .unwrap()
                .release(&mut world);
            world.run_for(0.3);
            assert!(world.object_pose(pack).unwrap().translation.z < floor + 0.01);
        }
    }
}

fn camera_above(bin: &BinSpec, height: f64) -> SimCamera {
    let centre = bin.world_T_bin.translation.vector;
    let world_T_cam = pose(
        centre.x,
        centre.y,
        centre.z + height,
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    );
    let color = CameraView::with_fov(640, 480, 60f64.to_radians());
    SimCamera::new(CameraMount::Fixed { world_T_cam }, color)
}

#[test]
fn depth_of_the_bin_floor_matches_the_distance_within_the_noise() {
    let bin = bin_000();
    let world = world_with(bin.clone());
    let mut cam = camera_above(&bin, 0.5);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // The central 40 × 30 pixels see the floor 0.5 m away.
    let centre = |c: &pickcell::sim::Capture| -> Vec<f64> {
        let mut v = Vec::new();
        for j in 45..75 {
            for i in 60..100 {
                v.push(c.depth[j * 160 + i] as f64);
            }
        }
        v
    };
    cam.noise = CaptureNoise::none();
    let exact = cam.capture(&world, None, &mut rng).unwrap();
    assert_eq!(exact.depth.len(), 160 * 120);
    for z in centre(&exact) {
        assert!((z - 0.5).abs() < 1e-5, "noise-free depth {z}");
    }
    cam.noise = CaptureNoise::default();
    let noisy = cam.capture(&world, None, &mut rng).unwrap();
    let z = centre(&noisy);
    let holes = z.iter().filter(|v| **v == 0.0).count();
    let valid: Vec<f64> = z.into_iter().filter(|v| *v > 0.0).collect();
    let n = valid.len() as f64;
    let mean = valid.iter().sum::<f64>() / n;
    let std = (valid.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let sigma = cam.noise.depth_std + cam.noise.depth_std_quadratic * 0.25;
    assert!((mean - 0.5).abs() < 4.0 * sigma / n.sqrt(), "mean {mean}");
    assert!(
        (std / sigma - 1.0).abs() < 0.1,
        "std {std}, expected {sigma}"
    );
    assert!(
        holes > 0 && holes < 30,
        "{holes} holes in 1200 pixels at p = 0.005"
    );
}

#[test]
fn a_keypoint_under_another_object_is_occluded() {
    let bin = bin_000();
    let mut world = world_with(bin.clone());
    let floor = 0.82;
    // Lower pack at the bin centre; upper pack on it, shifted +40 mm in x (its centre of mass
    // still over the lower one), covering the lower's +x corners (keypoints 1 and 2) and its
    // centre (4) but not its −x corners (0 and 3).
    let lower = world
        .add_object(
            &ObjectSpec::usb_pack(),
            &Pose::translation(0.38, 0.0, floor + 0.002),
        )
        .unwrap();
    let upper = world
        .add_object(
            &ObjectSpec::usb_pack(),
            &Pose::translation(0.42, 0.0, floor + 0.0045),
        )
        .unwrap();
    world.run_for(0.3);
    let mut cam = camera_above(&bin, 0.5);
    cam.noise = CaptureNoise::none();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let cap = cam.capture(&world, None, &mut rng).unwrap();
    let det = |i: usize| {
        cap.detections
            .iter()
            .find(|d| d.truth.object == i)
            .unwrap_or_else(|| panic!("object {i} not detected"))
    };
    let (lo, up) = (det(lower), det(upper));
    eprintln!(
        "mask area ratio: lower {} upper {}",
        lo.mask_area_ratio, up.mask_area_ratio
    );
    let vis = |d: &pickcell::sim::SimDetection| {
        d.keypoints.iter().map(|k| k[2] as u8).collect::<Vec<_>>()
    };
    assert_eq!(
        vis(lo),
        vec![2, 1, 1, 2, 1],
        "lower pack: {:?}",
        lo.keypoints
    );
    assert_eq!(
        vis(up),
        vec![2, 2, 2, 2, 2],
        "upper pack: {:?}",
        up.keypoints
    );
    assert!(
        up.mask_area_ratio > 0.99,
        "upper ratio {}",
        up.mask_area_ratio
    );
    // The upper pack hides 61 of the lower's 101 mm: about 40 % of it stays visible.
    assert!(
        (lo.mask_area_ratio - 0.40).abs() < 0.08,
        "lower ratio {}",
        lo.mask_area_ratio
    );
    assert!(up.score > lo.score);
    // Visible keypoints project where the noise-free pinhole model says.
    let cam_T_world = cap.world_T_cam.inverse();
    let p = cam_T_world
        * (world.object_pose(upper).unwrap() * nalgebra::Point3::new(0.0505, 0.0575, 0.0));
    let uv = cap.color.project(&p.coords).unwrap();
    assert!((uv[0] - up.keypoints[2][0]).abs() < 1e-6 && (uv[1] - up.keypoints[2][1]).abs() < 1e-6);
}

#[test]
fn a_block_hiding_only_a_plate_edge_leaves_its_mask_whole() {
    // A pack on the floor seen obliquely (camera 0.3 m to its +x side, 0.5 m up), its +x edge
    // (2 mm tall, facing the camera) hidden behind a 6 mm block 2 mm in front of it (beyond
    // the 1 mm occlusion tolerance); the top face's samples stay in view. A mask's pixel count barely sees the edge; counted by surface
    // samples instead of projected area, the edge would weigh 9 % and the ratio drop to ~0.91.
    let bin = bin_000();
    let mut world = world_with(bin.clone());
    let floor = 0.82;
    let x = 0.33;
    let pack = world
        .add_object(
            &ObjectSpec::usb_pack(),
            &Pose::translation(x, 0.0, floor + 0.002),
        )
        .unwrap();
    world.run_for(0.2);
    let cam_pose = || {
        let tilt = (0.3f64).atan2(0.5);
        pose(
            x + 0.3,
            0.0,
            floor + 0.5,
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), tilt)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
        )
    };
    let ratio = |world: &SimWorld| {
        let color = CameraView::with_fov(640, 480, 60f64.to_radians());
        let mut cam = SimCamera::new(
            CameraMount::Fixed {
                world_T_cam: cam_pose(),
            },
            color,
        );
        cam.noise = CaptureNoise::none();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let cap = cam.capture(world, None, &mut rng).unwrap();
        cap.detections
            .iter()
            .find(|d| d.truth.object == pack)
            .map(|d| d.mask_area_ratio)
            .unwrap_or_else(|| panic!("pack not detected"))
    };
    let alone = ratio(&world);
    assert!(alone > 0.999, "alone: {alone}");
    world
        .add_static_box(
            &Pose::translation(x + 0.0505 + 0.004, 0.0, floor + 0.003),
            [0.004, 0.13, 0.006],
            0.5,
        )
        .unwrap();
    world.run_for(0.01);
    let blocked = ratio(&world);
    assert!(
        blocked > 0.98 && blocked < 0.9995,
        "edge hidden: ratio {blocked} (alone {alone})"
    );
}

#[test]
fn upright_placement_keeps_every_part_top_face_up() {
    let bin = bin_001();
    let mut world = world_with(bin.clone());
    let settings = DropSettings {
        seed: 4,
        drop_height: 0.1,
        upright: Some(10f64.to_radians()),
        settle: pickcell::sim::SettleSettings {
            max_time: 3.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let r = world
        .drop_objects(&[(ObjectSpec::auto_part(), 3)], &settings)
        .unwrap();
    assert_eq!(r.objects.len(), 3, "{r:?}");
    assert!(r.settle.outside_bin.is_empty(), "{r:?}");
    // Top face up: none turned over or on edge (one may lean on another, as measured: 38°).
    for &i in &r.objects {
        let z = world.object_pose(i).unwrap().rotation * Vector3::z();
        assert!(z.z > 60f64.to_radians().cos(), "part {i}: z axis {z:?}");
    }
    // Poured instead, some of 8 parts land upside down or on edge.
    let mut world = world_with(bin);
    let poured = DropSettings {
        upright: None,
        ..settings.clone()
    };
    let r = world
        .drop_objects(&[(ObjectSpec::auto_part(), 8)], &poured)
        .unwrap();
    assert!(r.objects.iter().any(|&i| {
        (world.object_pose(i).unwrap().rotation * Vector3::z()).z < 60f64.to_radians().cos()
    }));
    let bad = DropSettings {
        upright: Some(f64::NAN),
        ..settings
    };
    assert!(bad.problems().iter().any(|p| p.contains("upright")));
}

/// Largest tracking errors measured on the 3 s quintic paths below (rad), per robot: gravity
/// compensated at 1 kHz physics; without compensation; compensated with a 2 ms physics step
/// under the 1 kHz control (interpolated). The bounds are about twice these.
///   panda   4.7e-4 / 5.1e-3 / 9.8e-4
///   aubo_i3 3.6e-4 / 3.3e-3 / 7.3e-4
///   vs6556  6.0e-4 / 4.2e-3 / 1.15e-3
#[test]
fn every_builtin_arm_tracks_a_path_with_its_gains() {
    let cases = [
        ("panda", panda_q_a(), panda_q_b()),
        (
            "aubo_i3",
            vec![0.1309, -0.132, 0.9813, 0.4576, 1.5708, -1.7017],
            vec![0.9, 0.3, 1.5, 0.2, 1.2, -0.9],
        ),
        (
            "vs6556",
            vec![0.0, 0.3, 1.6, 0.0, 1.2, 0.0],
            vec![1.2, 0.0, 1.2, 0.5, 0.8, 1.0],
        ),
    ];
    for (name, qa, qb) in cases {
        for (physics_dt, compensation, bound) in
            [(1e-3, true, 1e-3), (1e-3, false, 1e-2), (2e-3, true, 2e-3)]
        {
            let model = RobotModel::builtin(name).unwrap();
            let bin = bin_001();
            let ws = WorldSettings {
                physics_dt,
                ..Default::default()
            };
            let mut world =
                SimWorld::new(ws, bin.clone(), Some(TableSpec::under_bin(&bin, 0.1))).unwrap();
            let settings = ArmSettings {
                gravity_compensation: compensation,
                ..Default::default()
            };
            let mut arm =
                SimArm::new(&mut world, &model, &Pose::identity(), &qa, &settings).unwrap();
            follow(&mut world, &mut arm, &joint_path(&qa, &qb, 3.0), 3.0, 0.3);
            let st = arm.stats();
            eprintln!(
                "{name} dt {physics_dt} compensation {compensation}: max {:.2e} lag {:?} saturated {:?}",
                st.max_error(),
                st.lag(),
                st.saturated_steps
            );
            assert!(st.max_error() < bound, "{name}: {} rad", st.max_error());
            assert!(st.saturated_steps.iter().all(|s| *s == 0));
            let (q, _) = arm.read(&world);
            let end = q
                .iter()
                .zip(&qb)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(end < bound, "{name}: settled {end} rad from the goal");
        }
    }
}

/// Ten piles of 25 bobbins (seeds 0–9): every bobbin inside the bin, no deep interpenetration.
/// About 15 s in the dev profile: `cargo test --test sim_physics -- --ignored`.
#[test]
#[ignore]
fn piles_over_ten_seeds() {
    let (mut unsettled, mut worst, mut over_1mm) = (0, 0.0f64, 0);
    for seed in 0..10u64 {
        let mut world = world_with(bin_000());
        let r = world
            .drop_objects(
                &[(ObjectSpec::bobbin(), 25)],
                &DropSettings {
                    seed,
                    ..Default::default()
                },
            )
            .unwrap();
        assert!(
            r.settle.outside_bin.is_empty(),
            "seed {seed}: {:?}",
            r.settle
        );
        unsettled += usize::from(!r.settle.settled);
        let (pen, _) = world.max_penetration();
        worst = worst.max(pen);
        over_1mm += world
            .physics
            .narrow_phase
            .contact_pairs()
            .filter(|p| world.pair_penetration(p.collider1, p.collider2) > 1e-3)
            .count();
        eprintln!(
            "seed {seed}: settled {} in {:.2} s, max penetration {:.2} mm",
            r.settle.settled,
            r.settle.time,
            pen * 1e3
        );
    }
    eprintln!(
        "unsettled {unsettled}/10, worst {:.2} mm, {over_1mm} pairs deeper than 1 mm",
        worst * 1e3
    );
    // Measured: worst 0.31 mm, 9 of 10 piles at rest within 5 s.
    assert!(worst < 1e-3, "worst penetration {worst} m");
    assert!(unsettled <= 2, "{unsettled} piles still moving after 5 s");
}

#[test]
fn bad_settings_are_reported_together() {
    let mut bin = bin_000();
    bin.inner_size = [-0.1, 0.2];
    bin.height = f64::NAN;
    let settings = WorldSettings {
        physics_dt: 0.0,
        ..Default::default()
    };
    let Err(pickcell::sim::SimError::Invalid { problems, .. }) = SimWorld::new(settings, bin, None)
    else {
        panic!("expected an invalid-world error");
    };
    assert_eq!(problems.len(), 3, "{problems:?}");
    assert!(problems[0].starts_with("physics_dt"), "{problems:?}");
    assert!(
        problems.iter().any(|p| p.starts_with("bin.inner_size[0]")),
        "{problems:?}"
    );
    assert!(
        problems.iter().any(|p| p.starts_with("bin.height")),
        "{problems:?}"
    );

    let model = RobotModel::builtin("panda").unwrap();
    let mut world = world_with(bin_001());
    let err = SimArm::new(
        &mut world,
        &model,
        &Pose::identity(),
        &[0.0; 6],
        &ArmSettings::default(),
    );
    assert!(matches!(
        err,
        Err(pickcell::sim::SimError::WrongDof {
            expected: 7,
            got: 6,
            ..
        })
    ));
    let mut arm = SimArm::new(
        &mut world,
        &model,
        &Pose::identity(),
        &panda_q_a(),
        &ArmSettings::default(),
    )
    .unwrap();
    assert!(arm.command(&[f64::NAN; 7], &[0.0; 7]).is_err());
    // Outside the limits is executed and counted, not clamped silently.
    let mut q = panda_q_a();
    q[3] = 0.5;
    arm.command(&q, &[0.0; 7]).unwrap();
    assert_eq!(arm.stats().limit_violations, 1);
    assert!(arm
        .stats()
        .first_limit_violation
        .as_ref()
        .unwrap()
        .contains("panda_joint4"));
}
