//! Collision checks (parry3d-f64). `cargo bench --bench collision`.
//!
//! Scene: a Panda at the world origin with a parallel-jaw gripper (TCP 0.11 m from the flange)
//! and an eye-in-hand camera housing, an open bin (0.40 × 0.30 × 0.15 m, 1 cm walls) in front
//! of it at x = 0.5 m, and a camera post beside the bin.
//! - `trajectory/panda_3s_above_bin`: a 3 s trajectory, 3001 samples at 1 kHz, interpolated in
//!   joint space (quintic time law) between two IK solutions with the TCP 0.30 m above the bin
//!   floor, gripper pointing down: every link, the tool and the camera against the scene, plus
//!   self-collision. Target: < 1 ms.
//! - `trajectory/panda_3s_into_bin`: the same, going down into the bin to 4 cm above the floor,
//!   3 cm from a wall (more checked configurations near the walls).
//! - `pose/gripper_vs_bin_near_wall`, `pose/gripper_vs_bin_centre`: one gripper (palm + two
//!   fingers) distance query against the bin's five boxes, with the closest pair and witness
//!   points. Target: < 2 µs.
//! - `sweep/approach_10cm`: the gripper swept 10 cm down into the bin (shape casts and the
//!   exact minimum distance along the line).
//! - `alternatives/aubo_bobbin_at_wall`: the grasp-alternative search of `plan_pick` for a
//!   bobbin whose flanges are 5 mm from a wall in the AUBO cell (built-in `aubo_i3_bobbins`):
//!   every alternative (rotations about the bobbin axis, tilts, each with its 180° flip) checked
//!   at the grasp pose, tool and camera against walls, floor and a neighbouring bobbin, each
//!   family with its own margin.

#![allow(non_snake_case)]

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use pickcell::collision::{
    check_tool_pose, check_trajectory, sweep_tool, Bin, CameraBody, CollisionData, NamedPrimitive,
    ObstacleSet, ParallelGripper, PoseCheckSettings, Primitive, RobotGeometry,
    SelfCollisionSettings, SweepSettings, ToolGeometry, ToolShapes, TrajectoryCheckSettings,
};
use pickcell::ik::{solve_ik, IkSettings, Workspace};
use pickcell::model::RobotModel;
use pickcell::spatial::Pose;
use std::hint::black_box;

fn pose(x: f64, y: f64, z: f64, r: UnitQuaternion<f64>) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), r)
}

fn down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

struct Scene {
    model: RobotModel,
    geom: RobotGeometry,
    tool: ToolShapes,
    obstacles: ObstacleSet,
}

fn gripper() -> ToolGeometry {
    ToolGeometry::ParallelGripper(ParallelGripper {
        max_opening: 0.08,
        finger_size: [0.012, 0.02, 0.05],
        palm_size: [0.2, 0.06, 0.06],
        fingertip_z: 0.0,
    })
}

fn scene() -> Scene {
    let flange_T_tcp = pose(0.0, 0.0, 0.11, UnitQuaternion::identity());
    let model = RobotModel::builtin("panda")
        .expect("built-in")
        .with_tcp(&flange_T_tcp)
        .expect("finite");
    let tool = ToolShapes::new(&gripper(), None).expect("valid gripper");
    let camera = CameraBody::behind_lens(
        pose(0.0, 0.07, 0.03, UnitQuaternion::identity()),
        [0.09, 0.025, 0.025],
    );
    let geom = RobotGeometry::new(
        &model,
        Some(&tool),
        Some(&camera),
        &SelfCollisionSettings::default(),
    )
    .expect("geometry");
    let bin = Bin {
        world_T_bin: pose(0.5, 0.0, 0.0, UnitQuaternion::identity()),
        inner_size: [0.4, 0.3],
        wall_thickness: 0.01,
        wall_height: 0.15,
        floor_thickness: 0.01,
    };
    let mut obstacles = ObstacleSet::from_bin(&bin).expect("bin");
    obstacles
        .add(&NamedPrimitive::new(
            "camera_post",
            pose(0.5, 0.45, 0.5, UnitQuaternion::identity()),
            Primitive::Cylinder {
                radius: 0.03,
                length: 1.0,
            },
        ))
        .expect("post");
    let tool = tool.with_camera(&camera, &flange_T_tcp).expect("camera");
    Scene {
        model,
        geom,
        tool,
        obstacles,
    }
}

fn ik(model: &RobotModel, target: &Pose) -> Vec<f64> {
    let mut ws = Workspace::new(model);
    let seed = [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785];
    let r = solve_ik(model, &mut ws, target, &seed, &IkSettings::default()).expect("ik runs");
    assert!(r.success(), "IK failed for {target:?}");
    r.q
}

/// 3001 samples at 1 kHz from qa to qb with a quintic time law.
fn joint_trajectory(qa: &[f64], qb: &[f64]) -> Vec<(f64, Vec<f64>)> {
    (0..=3000)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let s = t / 3.0;
            let h = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
            (t, qa.iter().zip(qb).map(|(a, b)| a + h * (b - a)).collect())
        })
        .collect()
}

fn benches(c: &mut Criterion) {
    let sc = scene();
    let settings = TrajectoryCheckSettings::default();
    let mut data = CollisionData::new(&sc.model);
    let qa = ik(&sc.model, &pose(0.42, -0.08, 0.30, down()));
    let qb = ik(&sc.model, &pose(0.58, 0.08, 0.30, down()));
    let qc = ik(&sc.model, &pose(0.5, 0.05, 0.04, down()));
    let above = joint_trajectory(&qa, &qb);
    let into = joint_trajectory(&qa, &qc);
    for (name, traj) in [("above_bin", &above), ("into_bin", &into)] {
        let r = check_trajectory(
            &sc.model,
            &sc.geom,
            &mut data,
            &Pose::identity(),
            traj,
            &[&sc.obstacles],
            &settings,
        )
        .expect("check runs");
        eprintln!(
            "panda_3s_{name}: {:?}, checked {} configurations ({} interpolated) of {} samples; \
             min distance {:.4} m ({:?}), min self distance {:.4} m ({:?}), lower bound {:.4} m",
            r.status,
            r.checked_configurations,
            r.interpolated_configurations,
            r.samples,
            r.min_distance,
            r.closest.as_ref().map(|p| (&p.a, &p.b)),
            r.min_self_distance,
            r.closest_self.as_ref().map(|p| (&p.a, &p.b)),
            r.clearance_lower_bound,
        );
    }

    let mut g = c.benchmark_group("trajectory");
    for (name, traj) in [("panda_3s_above_bin", &above), ("panda_3s_into_bin", &into)] {
        g.bench_function(name, |b| {
            b.iter(|| {
                check_trajectory(
                    &sc.model,
                    &sc.geom,
                    &mut data,
                    &Pose::identity(),
                    black_box(traj),
                    &[&sc.obstacles],
                    &settings,
                )
                .expect("check runs")
            })
        });
    }
    g.finish();

    let bin_only = ObstacleSet::from_bin(&Bin {
        world_T_bin: pose(0.5, 0.0, 0.0, UnitQuaternion::identity()),
        inner_size: [0.4, 0.3],
        wall_thickness: 0.01,
        wall_height: 0.15,
        floor_thickness: 0.01,
    })
    .expect("bin");
    let gripper_only = ToolShapes::new(&gripper(), None).expect("gripper");
    let ps = PoseCheckSettings::default();
    // Fingers along y, 2 cm from the +x wall (inner face at x = 0.7), 2 cm above the floor.
    let near = pose(
        0.65,
        0.0,
        0.02,
        down() * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
    );
    let centre = pose(0.5, 0.0, 0.05, down());
    let mut g = c.benchmark_group("pose");
    for (name, p) in [
        ("gripper_vs_bin_near_wall", near),
        ("gripper_vs_bin_centre", centre),
    ] {
        let r = check_tool_pose(&gripper_only, &p, &[&bin_only], &ps).expect("check");
        eprintln!(
            "{name}: min distance {:.4} m {:?}",
            r.min_distance,
            r.closest.as_ref().map(|p| (&p.a, &p.b))
        );
        g.bench_function(name, |b| {
            b.iter(|| {
                check_tool_pose(&gripper_only, black_box(&p), &[&bin_only], &ps).expect("check")
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("sweep");
    let start = pose(0.6, 0.05, 0.14, down());
    let end = pose(0.6, 0.05, 0.04, down());
    let ss = SweepSettings::default();
    g.bench_function("approach_10cm", |b| {
        b.iter(|| {
            sweep_tool(&sc.tool, black_box(&start), &end, &[&sc.obstacles], &ss).expect("sweep")
        })
    });
    g.finish();

    alternatives(c);
}

fn alternatives(c: &mut Criterion) {
    use pickcell::cell::scene::{clearance_groups, GroupSets};
    use pickcell::cell::{collision_scene, Cell};
    use pickcell::collision::{
        rank_grasp_alternatives_grouped, AlternativeSettings, ApproachLimit, GraspSymmetry,
    };
    let cell = Cell::resolve("aubo_i3_bobbins").expect("built-in cell");
    let scene = collision_scene(&cell).expect("scene");
    let bin = cell.config.bin.world_T_bin;
    // Bobbin along the +x wall (axis along y, 16 mm above the floor, flanges 5 mm from the
    // wall), fingers closing across the axis towards the wall, approach straight down.
    let x = 0.5 * cell.config.bin.inner_size[0] - 0.005 - 0.016;
    let axis_point = bin * nalgebra::Point3::new(x, 0.0, 0.016);
    let world_T_grasp = pose(axis_point.x, axis_point.y, axis_point.z, down());
    // A neighbouring bobbin lying across, 6 cm away.
    let mut neighbour = Vec::new();
    for (k, s) in cell.config.object.shape.iter().enumerate() {
        let place = bin * pose(x - 0.12, 0.0, 0.016, UnitQuaternion::identity());
        neighbour.push(NamedPrimitive::new(
            format!("object_1.shape{k}"),
            place * s.object_T_shape,
            pickcell::collision::Primitive::from_link_geometry("bobbin", &s.geometry)
                .expect("primitive"),
        ));
    }
    let neighbours = ObstacleSet::from_primitives(&neighbour).expect("neighbours");
    let sets = GroupSets::new(&scene, &neighbours);
    let groups = clearance_groups(&scene, &neighbours, &sets);
    let cfg = &scene.settings;
    let settings = AlternativeSettings {
        margin: cfg.margin,
        axial_step: cfg.axial_step,
        tilt_step: cfg.tilt_step,
        max_tilt: cfg.max_tilt,
        stop_at_first_clear: false,
        flip_each: true,
        approach_limit: Some(ApproachLimit {
            down: -Vector3::z(),
            max_angle: cell.perception.filters.max_approach_tilt,
        }),
    };
    let symmetry = GraspSymmetry::Axial {
        point: axis_point.coords,
        axis: bin.rotation * Vector3::y(),
    };
    let run = || {
        rank_grasp_alternatives_grouped(
            black_box(&world_T_grasp),
            &[],
            &symmetry,
            &groups,
            true,
            &settings,
        )
        .expect("alternatives")
    };
    let r = run();
    eprintln!(
        "aubo_bobbin_at_wall: {} poses checked ({} clear, first clear: {:?}), {} skipped",
        r.tried.len(),
        r.tried.iter().filter(|t| t.clear).count(),
        r.chosen.map(|i| r.tried[i].kind.describe()),
        r.skipped.len()
    );
    let mut g = c.benchmark_group("alternatives");
    g.bench_function("aubo_bobbin_at_wall", |b| b.iter(run));
    g.finish();
}

criterion_group!(collision, benches);
criterion_main!(collision);
