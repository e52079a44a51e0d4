//! The simulated cell (rapier3d 0.36). `cargo bench --bench sim`.
//!
//! Scene (the one of `/work/shared/notes/simulation.md`): an open bin 0.40 × 0.30 × 0.15 m with
//! 1 cm walls on a table in front of a Panda at the origin, 25 seed-000 bobbins (18 mm tube,
//! 32 mm flanges, 24-sided prisms) dropped from 0.8 m and settled (asleep), the Panda with a
//! parallel-jaw gripper (fingers on prismatic joints).
//! - `drop_25_bobbins[_no_contact_repair]`: world creation, 25 releases 0.1 s apart and
//!   settling (objects awake), with and without the lost-contact repair of `sim::contacts`;
//!   simulated time is printed at setup.
//! - `panda_{multibody,kinematic}_1s[_physics_2ms]`: 1 s joint-space quintic (1000 control ticks
//!   at 1 kHz: `command` + `step(1 ms)`) above the settled pile, back and forth; physics step
//!   1 ms, or 2 ms with the control interpolated. Real-time factor = 1 s / time.
//!   `_no_tool` without the gripper, `_no_tool_no_pile` with an empty bin too (the breakdown).
//! - `depth_160x120`: one depth frame from a fixed camera 0.6 m above the bin, arm in the scene.
//! - `capture_160x120_with_detections`: the same plus keypoints (2 per bobbin, occlusion rays) and
//!   mask area ratios (surface samples, up to two rays each) of the 25 bobbins in a 640 × 480
//!   colour image.
#![allow(non_snake_case)]
// The view configuration is copied from the cell config (0.7854 is its rounding of π/4).
#![allow(clippy::approx_constant)]

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{UnitQuaternion, Vector3};
use pickcell::model::RobotModel;
use pickcell::sim::{
    ArmKind, ArmSettings, BinSpec, CameraMount, CameraView, DropSettings, ObjectSpec,
    ParallelJawSpec, SimArm, SimCamera, SimWorld, TableSpec, ToolSpec, WorldSettings,
};
use pickcell::spatial::Pose;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn bin() -> BinSpec {
    BinSpec {
        world_T_bin: Pose::translation(0.5, 0.0, 0.02),
        inner_size: [0.40, 0.30],
        wall_thickness: 0.01,
        height: 0.15,
        floor_thickness: 0.02,
        friction: 0.5,
    }
}

/// The settled pile (dropped with 1 ms steps), then switched to `physics_dt`.
fn world(physics_dt: f64, repair_lost_contacts: bool) -> (SimWorld, f64) {
    let b = bin();
    let settings = WorldSettings {
        repair_lost_contacts,
        ..Default::default()
    };
    let mut w = SimWorld::new(settings, b.clone(), Some(TableSpec::under_bin(&b, 0.1))).unwrap();
    let r = w
        .drop_objects(&[(ObjectSpec::bobbin(), 25)], &DropSettings::default())
        .unwrap();
    assert!(r.settle.outside_bin.is_empty(), "{:?}", r.settle);
    w.set_physics_dt(physics_dt).unwrap();
    (w, r.release_time + r.settle.time)
}

const QA: [f64; 7] = [0.0, -0.396, 0.0, -2.1768, 0.0, 1.7808, 0.7854];
const QB: [f64; 7] = [0.8, 0.2, -0.5, -1.6, 0.6, 1.9, -0.3];

struct Cell {
    world: SimWorld,
    arm: SimArm,
    forward: bool,
}

fn cell(kind: ArmKind, physics_dt: f64, pile: bool, tool: bool) -> Cell {
    let mut world = if pile {
        world(physics_dt, true).0
    } else {
        let b = bin();
        let settings = WorldSettings {
            physics_dt,
            ..Default::default()
        };
        SimWorld::new(settings, b.clone(), Some(TableSpec::under_bin(&b, 0.1))).unwrap()
    };
    let model = RobotModel::builtin("panda")
        .unwrap()
        .with_tcp(&Pose::translation(0.0, 0.0, 0.1034))
        .unwrap();
    let settings = ArmSettings {
        kind,
        ..Default::default()
    };
    let mut arm = SimArm::new(&mut world, &model, &Pose::identity(), &QA, &settings).unwrap();
    if tool {
        let mut jaw = ParallelJawSpec::new(0.08, [0.008, 0.020, 0.045]);
        jaw.fingertip_z = 0.005;
        arm.attach_tool(&mut world, &ToolSpec::ParallelJaw(jaw))
            .unwrap();
    }
    Cell {
        world,
        arm,
        forward: true,
    }
}

/// One second of control at 1 kHz: a quintic from one end configuration to the other.
fn one_second(c: &mut Cell) {
    let (qa, qb) = if c.forward { (QA, QB) } else { (QB, QA) };
    c.forward = !c.forward;
    let mut q = [0.0; 7];
    let mut v = [0.0; 7];
    for k in 1..=1000 {
        let tau = k as f64 * 1e-3;
        let s = tau.powi(3) * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        let ds = 30.0 * tau * tau * (1.0 - tau).powi(2);
        for i in 0..7 {
            q[i] = qa[i] + s * (qb[i] - qa[i]);
            v[i] = ds * (qb[i] - qa[i]);
        }
        c.arm.command(&q, &v).unwrap();
        c.arm.step(&mut c.world, 1e-3).unwrap();
    }
}

fn camera() -> SimCamera {
    let world_T_cam = Pose::from_parts(
        nalgebra::Translation3::new(0.5, 0.0, 0.62),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    SimCamera::new(
        CameraMount::Fixed { world_T_cam },
        CameraView::with_fov(640, 480, 60f64.to_radians()),
    )
}

fn benches(c: &mut Criterion) {
    for (name, repair) in [
        ("sim/drop_25_bobbins", true),
        ("sim/drop_25_bobbins_no_contact_repair", false),
    ] {
        let (_, t) = world(1e-3, repair);
        eprintln!("{name}: {t:.2} s simulated per run");
        c.bench_function(name, |b| b.iter(|| black_box(world(1e-3, repair))));
    }

    for (name, kind, dt, pile, tool) in [
        (
            "sim/panda_multibody_1s",
            ArmKind::Multibody,
            1e-3,
            true,
            true,
        ),
        (
            "sim/panda_multibody_1s_physics_2ms",
            ArmKind::Multibody,
            2e-3,
            true,
            true,
        ),
        (
            "sim/panda_multibody_1s_no_tool",
            ArmKind::Multibody,
            1e-3,
            true,
            false,
        ),
        (
            "sim/panda_multibody_1s_no_tool_no_pile",
            ArmKind::Multibody,
            1e-3,
            false,
            false,
        ),
        (
            "sim/panda_kinematic_1s",
            ArmKind::Kinematic,
            1e-3,
            true,
            true,
        ),
        (
            "sim/panda_kinematic_1s_physics_2ms",
            ArmKind::Kinematic,
            2e-3,
            true,
            true,
        ),
    ] {
        let mut cell = cell(kind, dt, pile, tool);
        one_second(&mut cell);
        one_second(&mut cell);
        let touching = cell.world.robot_scene_contacts(0.0);
        assert!(
            touching.is_empty(),
            "the arm touches the scene: {touching:?}"
        );
        eprintln!(
            "{name}: max tracking error {:.2e} rad",
            cell.arm.stats().max_error()
        );
        c.bench_function(name, |b| b.iter(|| one_second(&mut cell)));
    }

    let cell = cell(ArmKind::Kinematic, 1e-3, true, true);
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let world_T_cam = cam.world_T_cam(&cell.world, None).unwrap();
    let cap = cam.capture(&cell.world, Some(&cell.arm), &mut rng).unwrap();
    eprintln!(
        "capture: {} detections, {} of {} depth pixels valid",
        cap.detections.len(),
        cap.depth.iter().filter(|z| **z > 0.0).count(),
        cap.depth.len()
    );
    c.bench_function("sim/depth_160x120", |b| {
        b.iter(|| black_box(cam.render_depth(&cell.world, &world_T_cam, &mut rng)))
    });
    c.bench_function("sim/capture_160x120_with_detections", |b| {
        b.iter(|| black_box(cam.capture(&cell.world, Some(&cell.arm), &mut rng).unwrap()))
    });
}

criterion_group! {
    name = sim;
    config = Criterion::default().sample_size(10).warm_up_time(std::time::Duration::from_secs(1)).measurement_time(std::time::Duration::from_secs(5));
    targets = benches
}
criterion_main!(sim);
