//! Collision checking: grasp poses near bin walls, alternatives, margins, sweeps, whole
//! trajectories (including a wall passed between two samples) and self-collision.

#![allow(non_snake_case)]

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use pickcell::collision::{
    check_configuration, check_grasp_pose, check_tool_pose, check_trajectory, points_in_swept_tool,
    rank_grasp_alternatives, sweep_tool, AlternativeKind, AlternativeSettings, Bin, CameraBody,
    CollisionData, CollisionError, ExclusionReason, GraspSymmetry, NamedPrimitive, ObstacleSet,
    PairKind, ParallelGripper, PoseCheckSettings, Primitive, RobotGeometry, SelfCollisionSettings,
    SuctionCup, SweepSettings, ToolGeometry, ToolShapes, TrajectoryCheckSettings, TrajectoryStatus,
};
use pickcell::ik::{solve_ik, IkSettings, Workspace};
use pickcell::kinematics::{base_T_link, Data};
use pickcell::model::{RobotModel, ShapeGeometry};
use pickcell::spatial::Pose;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

fn pose(x: f64, y: f64, z: f64, r: UnitQuaternion<f64>) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), r)
}

/// Approach straight down (grasp z = world −z), fingers along world x.
fn down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI)
}

fn about_z(a: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
}

/// A slim parallel gripper: pads 4 cm apart when open, fingers 1 × 1.6 × 6 cm, palm
/// 8 × `palm_y` × 3 cm behind them, fingertips at the TCP.
fn gripper(palm_y: f64) -> ToolGeometry {
    ToolGeometry::ParallelGripper(ParallelGripper {
        max_opening: 0.04,
        finger_size: [0.01, 0.016, 0.06],
        palm_size: [0.08, palm_y, 0.03],
        fingertip_z: 0.0,
    })
}

/// Bin at the world origin: inner floor at z = 0, inner faces at x = ±0.2, y = ±0.15.
fn bin() -> Bin {
    Bin {
        world_T_bin: Pose::identity(),
        inner_size: [0.4, 0.3],
        wall_thickness: 0.01,
        wall_height: 0.15,
        floor_thickness: 0.01,
    }
}

/// An upright cylinder (r 1 cm) standing 5 mm from the +x wall: its centre, at half height.
fn object_near_wall() -> Vector3<f64> {
    Vector3::new(0.2 - 0.005 - 0.01, 0.0, 0.03)
}

const READY: [f64; 7] = [
    0.0,
    -FRAC_PI_4,
    0.0,
    -3.0 * FRAC_PI_4,
    0.0,
    FRAC_PI_2,
    FRAC_PI_4,
];

#[test]
fn fingers_across_a_wall_collide_and_parallel_to_it_are_clear() {
    let obstacles = ObstacleSet::from_bin(&bin()).unwrap();
    let tool = ToolShapes::new(&gripper(0.016), None).unwrap();
    let c = object_near_wall();
    let s = PoseCheckSettings::default();

    let across = pose(c.x, c.y, c.z, down());
    let r = check_grasp_pose(&tool, &across, &[&obstacles], &[], &s).unwrap();
    assert!(r.collides, "{r:?}");
    let pair = r.closest.as_ref().unwrap();
    assert_eq!(pair.b, "bin.wall_x_plus");
    // The right finger's outer face is at 0.185 + 0.02 + 0.01 = 0.215, 5 mm into the wall.
    assert!(r.min_distance < 0.0, "{r:?}");

    let parallel = pose(c.x, c.y, c.z, down() * about_z(FRAC_PI_2));
    let r = check_grasp_pose(&tool, &parallel, &[&obstacles], &[], &s).unwrap();
    assert!(!r.collides, "{r:?}");
    // Fingers and palm are 1.6 cm wide: 0.185 + 0.008 leaves 7 mm to the wall face at 0.2.
    assert!((r.min_distance - 0.007).abs() < 1e-9, "{r:?}");
    assert_eq!(r.closest.as_ref().unwrap().b, "bin.wall_x_plus");

    // A neighbouring object between the fingers' path and the wall side makes it collide again.
    let neighbour = NamedPrimitive::new(
        "object_7",
        pose(c.x, 0.03, 0.03, UnitQuaternion::identity()),
        Primitive::Cylinder {
            radius: 0.01,
            length: 0.06,
        },
    );
    let r = check_grasp_pose(&tool, &parallel, &[&obstacles], &[neighbour], &s).unwrap();
    assert!(r.collides, "{r:?}");
    assert_eq!(r.closest.as_ref().unwrap().b, "object_7");
}

#[test]
fn margins_are_respected() {
    let obstacles = ObstacleSet::from_bin(&bin()).unwrap();
    let tool = ToolShapes::new(&gripper(0.016), None).unwrap();
    // Fingertips 4 mm above the floor in the middle of the bin.
    let p = pose(0.0, 0.0, 0.004, down());
    let r5 = check_tool_pose(
        &tool,
        &p,
        &[&obstacles],
        &PoseCheckSettings { margin: 0.005 },
    )
    .unwrap();
    let r3 = check_tool_pose(
        &tool,
        &p,
        &[&obstacles],
        &PoseCheckSettings { margin: 0.003 },
    )
    .unwrap();
    assert!((r5.min_distance - 0.004).abs() < 1e-9, "{r5:?}");
    assert_eq!(r5.closest.as_ref().unwrap().b, "bin.floor");
    assert!(r5.collides);
    assert!(!r3.collides);
    // Witness points: on the fingertip face and on the floor, 4 mm apart vertically.
    let pair = r5.closest.unwrap();
    assert!(
        (pair.point_a[2] - 0.004).abs() < 1e-9 && pair.point_b[2].abs() < 1e-9,
        "{pair:?}"
    );
    let bad = check_tool_pose(&tool, &p, &[&obstacles], &PoseCheckSettings { margin: 0.0 });
    assert!(matches!(bad, Err(CollisionError::InvalidSettings { .. })));
}

#[test]
fn alternatives_rotate_a_colliding_wall_grasp_about_the_object_axis() {
    let obstacles = ObstacleSet::from_bin(&bin()).unwrap();
    let tool = ToolShapes::new(&gripper(0.016), None).unwrap();
    let c = object_near_wall();
    let base = pose(c.x, c.y, c.z, down());
    let symmetry = GraspSymmetry::Axial {
        point: c,
        axis: Vector3::z(),
    };
    let settings = AlternativeSettings::default();
    let r =
        rank_grasp_alternatives(&base, &[], &symmetry, &tool, &[&obstacles], &settings).unwrap();
    assert!(!r.tried[0].clear);
    assert_eq!(r.tried[0].kind, AlternativeKind::Base);
    assert!(
        r.tried[0]
            .rejection
            .as_ref()
            .unwrap()
            .contains("bin.wall_x_plus"),
        "{:?}",
        r.tried[0]
    );
    let i = r.chosen.expect("a clear alternative");
    let chosen = &r.tried[i];
    match chosen.kind {
        // Only a quarter turn brings the 8 cm palm parallel to the wall.
        AlternativeKind::AxialRotation { angle } => assert!((angle.abs() - FRAC_PI_2).abs() < 1e-9),
        ref k => panic!("expected an axial rotation, got {k:?}"),
    }
    // Everything tried before it was rejected, with a reason.
    assert!(r.tried[..i]
        .iter()
        .all(|t| !t.clear && t.rejection.is_some()));
    // The chosen pose really is clear, checked on its own.
    let p = r.chosen_pose().unwrap();
    let check = check_tool_pose(&tool, p, &[&obstacles], &PoseCheckSettings::default()).unwrap();
    assert!(!check.collides && check.min_distance > 0.005, "{check:?}");
    // The grasp point stays on the object axis.
    assert!((p.translation.vector - c).norm() < 1e-12);
    // What plan.json will carry.
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["tried"][0]["kind"], "base");
    assert_eq!(json["tried"][i]["kind"], "axial_rotation");
    assert_eq!(json["chosen"], i);
    assert!(json["tried"][0]["rejection"]
        .as_str()
        .unwrap()
        .contains("mm < margin 5.0 mm"));
}

#[test]
fn alternatives_tilt_the_palm_away_from_the_wall() {
    let obstacles = ObstacleSet::from_bin(&bin()).unwrap();
    // A palm 5 cm deep (across the wall) that reaches into the wall while the fingers are clear.
    let tool = ToolShapes::new(&gripper(0.05), None).unwrap();
    let c = object_near_wall();
    let base = pose(c.x, c.y, c.z, down() * about_z(FRAC_PI_2));
    let r = rank_grasp_alternatives(
        &base,
        &[],
        &GraspSymmetry::None,
        &tool,
        &[&obstacles],
        &AlternativeSettings::default(),
    )
    .unwrap();
    assert_eq!(r.tried[0].check.closest.as_ref().unwrap().a, "gripper.palm");
    assert!(r
        .tried
        .iter()
        .any(|t| t.kind == AlternativeKind::Flip && !t.clear));
    let i = r.chosen.expect("a clear tilt");
    match &r.tried[i].kind {
        AlternativeKind::Tilt { angle, away_from } => {
            assert_eq!(away_from, "bin.wall_x_plus");
            assert!(*angle > 0.0 && *angle <= 30f64.to_radians() + 1e-12);
        }
        k => panic!("expected a tilt, got {k:?}"),
    }
    // The palm moved away from the wall: the approach direction now leans towards +x.
    let z = r.tried[i].world_T_grasp.rotation * Vector3::z();
    assert!(z.x > 0.0 && z.z < 0.0, "{z}");
    assert!(r.skipped.iter().any(|s| s.contains("symmetry")));
}

#[test]
fn linear_sweep_time_of_impact_and_minimum_distance() {
    let obstacles = ObstacleSet::from_bin(&bin()).unwrap();
    let tool = ToolShapes::new(&gripper(0.016), None).unwrap();
    let s = SweepSettings::default();
    let start = pose(0.0, 0.0, 0.03, down());
    // The palm's +x face starts at 0.04 and reaches the margin (5 mm before 0.2) at 0.155 of 0.2.
    let r = sweep_tool(
        &tool,
        &start,
        &pose(0.2, 0.0, 0.03, down()),
        &[&obstacles],
        &s,
    )
    .unwrap();
    assert!(r.collides && !r.rotating && r.min_distance_exact);
    let toi = r.time_of_impact.unwrap();
    assert!((toi - 0.155 / 0.2).abs() < 1e-6, "{toi}");
    let impact = r.impact.unwrap();
    assert_eq!(
        (impact.a.as_str(), impact.b.as_str()),
        ("gripper.palm", "bin.wall_x_plus")
    );
    assert!((impact.distance - 0.005).abs() < 1e-6, "{impact:?}");

    // Stopping 1 cm short of the wall: clear, closest at the end.
    let r = sweep_tool(
        &tool,
        &start,
        &pose(0.15, 0.0, 0.03, down()),
        &[&obstacles],
        &s,
    )
    .unwrap();
    assert!(!r.collides && r.time_of_impact.is_none());
    assert!((r.min_distance - 0.01).abs() < 1e-7, "{r:?}");
    assert!(r.closest_fraction.unwrap() > 0.999);
}

#[test]
fn rotating_sweep_finds_where_the_fingers_turn_into_the_wall() {
    let obstacles = ObstacleSet::from_bin(&bin()).unwrap();
    let tool = ToolShapes::new(&gripper(0.016), None).unwrap();
    let c = object_near_wall();
    let s = SweepSettings::default();
    let start = pose(c.x, c.y, c.z, down() * about_z(FRAC_PI_2));
    let end = pose(c.x, c.y, c.z, down());
    let r = sweep_tool(&tool, &start, &end, &[&obstacles], &s).unwrap();
    assert!(r.collides && r.rotating);
    let toi = r.time_of_impact.unwrap();
    assert!(toi > 0.0 && toi < 1.0, "{toi}");
    // At the time of impact the tool is at the margin; a little before it, clear.
    let at = |f: f64| {
        let q = UnitQuaternion::from_scaled_axis(
            (end.rotation * start.rotation.inverse()).scaled_axis() * f,
        ) * start.rotation;
        pose(c.x, c.y, c.z, q)
    };
    let ps = PoseCheckSettings::default();
    let d_toi = check_tool_pose(&tool, &at(toi), &[&obstacles], &ps)
        .unwrap()
        .min_distance;
    assert!((d_toi - 0.005).abs() < 1e-5, "{d_toi}");
    let before = check_tool_pose(&tool, &at(toi - 0.02), &[&obstacles], &ps).unwrap();
    assert!(!before.collides, "{before:?}");
}

fn panda_with_gripper(
    tool: &ToolGeometry,
    camera: Option<&CameraBody>,
) -> (RobotModel, RobotGeometry) {
    let model = RobotModel::builtin("panda")
        .unwrap()
        .with_tcp(&pose(0.0, 0.0, 0.09, UnitQuaternion::identity()))
        .unwrap();
    let shapes = ToolShapes::new(tool, None).unwrap();
    let geom = RobotGeometry::new(
        &model,
        Some(&shapes),
        camera,
        &SelfCollisionSettings::default(),
    )
    .unwrap();
    (model, geom)
}

#[test]
fn a_wall_passed_between_two_samples_is_caught() {
    let (model, geom) = panda_with_gripper(&gripper(0.03), None);
    let mut data = CollisionData::new(&model);
    let q0 = READY.to_vec();
    let mut q1 = q0.clone();
    q1[0] += 0.35;
    // A 1 cm plate across the TCP's arc, halfway between the two samples (the TCP moves 10 cm),
    // from 1 cm below the TCP to 4 cm above it (the fingers; link7's capsule ends higher).
    let mut kd = Data::new(&model);
    let r_tcp = base_T_link(&model, &mut kd, &q0, "panda_link8")
        .unwrap()
        .translation
        .vector;
    let radius = r_tcp.xy().norm();
    let mid = 0.175f64;
    let tcp_z = pickcell::kinematics::forward_kinematics(&model, &mut kd, &q0)
        .unwrap()
        .t
        .z;
    let wall = NamedPrimitive::new(
        "thin_wall",
        pose(
            radius * mid.cos(),
            radius * mid.sin(),
            tcp_z + 0.015,
            about_z(mid),
        ),
        Primitive::Box {
            size: [0.06, 0.01, 0.05],
        },
    );
    let obstacles = ObstacleSet::from_primitives(&[wall]).unwrap();
    let settings = TrajectoryCheckSettings::default();
    // Each sample on its own is clear.
    for q in [&q0, &q1] {
        let r = check_configuration(
            &model,
            &geom,
            &mut data,
            &Pose::identity(),
            q,
            &[&obstacles],
            &settings,
        )
        .unwrap();
        assert!(!r.collides, "{r:?}");
    }
    let samples = vec![(0.0, q0.clone()), (1.0, q1.clone())];
    let r = check_trajectory(
        &model,
        &geom,
        &mut data,
        &Pose::identity(),
        &samples,
        &[&obstacles],
        &settings,
    )
    .unwrap();
    assert_eq!(r.status, TrajectoryStatus::Collision);
    let ev = r.first_collision.as_ref().unwrap();
    assert_eq!(ev.kind, PairKind::Static);
    assert_eq!(ev.pair.b, "thin_wall");
    assert!(
        ev.pair.a.starts_with("gripper.") || ev.pair.a.starts_with("panda_link"),
        "{ev:?}"
    );
    assert!(ev.pair.distance < settings.margin);
    assert_eq!(ev.segment, 0);
    assert!(ev.time > 0.0 && ev.time < 1.0 && r.interpolated_configurations > 0);
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["status"], "collision");
    assert_eq!(json["first_collision"]["pair"]["b"], "thin_wall");

    // Dense brute force: the reported time lies between the first configuration closer than the
    // margin and the first closer than half the margin (the walk's guarantee).
    let mut dense = |f: f64| -> f64 {
        let q: Vec<f64> = q0.iter().zip(&q1).map(|(a, b)| a + f * (b - a)).collect();
        let r = check_configuration(
            &model,
            &geom,
            &mut data,
            &Pose::identity(),
            &q,
            &[&obstacles],
            &settings,
        )
        .unwrap();
        r.obstacles.min_distance
    };
    let n = 2000;
    let mut first_below = |limit: f64| {
        (0..=n)
            .map(|k| k as f64 / n as f64)
            .find(|&f| dense(f) < limit)
            .unwrap()
    };
    let t_margin = first_below(settings.margin);
    let t_half = first_below(0.5 * settings.margin);
    assert!(
        ev.time >= t_margin - 1.0 / n as f64 && ev.time <= t_half + 1e-12,
        "{} not in [{t_margin}, {t_half}]",
        ev.time
    );
}

fn panda_above_bin_scene() -> (RobotModel, RobotGeometry, ObstacleSet, Vec<(f64, Vec<f64>)>) {
    let camera = CameraBody::behind_lens(
        pose(0.0, 0.06, 0.02, UnitQuaternion::identity()),
        [0.08, 0.025, 0.025],
    );
    let (model, geom) = panda_with_gripper(&gripper(0.03), Some(&camera));
    let mut b = bin();
    b.world_T_bin = pose(0.5, 0.0, 0.0, UnitQuaternion::identity());
    let obstacles = ObstacleSet::from_bin(&b).unwrap();
    // From the ready pose (TCP 0.5 m up at the bin's near edge) down into the bin: the
    // fingertips end 2 cm above the floor, 7 cm from the nearest wall.
    let qa = READY.to_vec();
    let target = pose(0.57, 0.0, 0.02, down() * about_z(FRAC_PI_2));
    let mut ws = Workspace::new(&model);
    let ik = solve_ik(&model, &mut ws, &target, &READY, &IkSettings::default()).unwrap();
    assert!(ik.success());
    let qb = ik.q;
    let samples = (0..=600)
        .map(|k| {
            let t = k as f64 / 200.0;
            let s = t / 3.0;
            let h = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
            (
                t,
                qa.iter().zip(&qb).map(|(a, b)| a + h * (b - a)).collect(),
            )
        })
        .collect();
    (model, geom, obstacles, samples)
}

#[test]
fn clear_trajectory_agrees_with_a_dense_brute_force_check() {
    let (model, geom, obstacles, samples) = panda_above_bin_scene();
    let mut data = CollisionData::new(&model);
    let settings = TrajectoryCheckSettings::default();
    let r = check_trajectory(
        &model,
        &geom,
        &mut data,
        &Pose::identity(),
        &samples,
        &[&obstacles],
        &settings,
    )
    .unwrap();
    assert_eq!(r.status, TrajectoryStatus::Clear, "{r:?}");
    assert!(
        r.checked_configurations < samples.len() / 4,
        "{}",
        r.checked_configurations
    );
    // Every sample and 3 points inside every segment.
    let (mut min_static, mut min_self) = (f64::INFINITY, f64::INFINITY);
    for w in samples.windows(2) {
        for f in [0.0, 0.25, 0.5, 0.75] {
            let q: Vec<f64> = w[0]
                .1
                .iter()
                .zip(&w[1].1)
                .map(|(a, b)| a + f * (b - a))
                .collect();
            let c = check_configuration(
                &model,
                &geom,
                &mut data,
                &Pose::identity(),
                &q,
                &[&obstacles],
                &settings,
            )
            .unwrap();
            min_static = min_static.min(c.obstacles.min_distance);
            min_self = min_self.min(c.self_collision.min_distance);
        }
    }
    assert!(min_static > settings.margin);
    // The guaranteed bound is below the true minimum; the minimum over checked configurations
    // is above it (they are a subset).
    assert!(
        r.clearance_lower_bound <= min_static + 1e-12,
        "{} > {min_static}",
        r.clearance_lower_bound
    );
    assert!(r.clearance_lower_bound >= 0.5 * settings.margin);
    assert!(r.min_distance >= min_static - 1e-12);
    assert!(r.self_clearance_lower_bound <= min_self + 1e-12);
    assert!(r.min_self_distance >= min_self - 1e-12);
    let closest = r.closest.as_ref().unwrap();
    assert!(closest.b.starts_with("bin."), "{closest:?}");
}

#[test]
fn self_collision_of_a_folded_panda_and_not_at_the_ready_pose() {
    let model = RobotModel::builtin("panda").unwrap();
    let geom = RobotGeometry::new(&model, None, None, &SelfCollisionSettings::default()).unwrap();
    // Franka's capsules of link1 and link3 always touch: found by sampling, not by name.
    assert!(geom.excluded.iter().any(|e| (e.a.as_str(), e.b.as_str())
        == ("panda_link1", "panda_link3")
        && matches!(e.reason, ExclusionReason::AlwaysInContact { .. })));
    assert!(!geom
        .self_collision_pairs()
        .contains(&("panda_link1", "panda_link3")));
    assert!(geom
        .self_collision_pairs()
        .contains(&("panda_link2", "panda_link7")));
    let mut data = CollisionData::new(&model);
    let s = TrajectoryCheckSettings::default();
    let ready =
        check_configuration(&model, &geom, &mut data, &Pose::identity(), &READY, &[], &s).unwrap();
    assert!(!ready.collides, "{ready:?}");
    // Elbow fully folded, wrist bent back onto the shoulder.
    let folded = [0.0, 0.0, 0.0, -3.0, 0.0, 0.2, 0.0];
    let r = check_configuration(
        &model,
        &geom,
        &mut data,
        &Pose::identity(),
        &folded,
        &[],
        &s,
    )
    .unwrap();
    assert!(r.collides && r.self_collision.collides, "{r:?}");
    let pair = r.self_collision.closest.as_ref().unwrap();
    assert_eq!(
        (pair.a.as_str(), pair.b.as_str()),
        ("panda_link2", "panda_link7")
    );
    // Independent check of that distance from FK and the URDF capsules.
    let d = capsule_distance(&model, &folded, "panda_link2", "panda_link7");
    assert!((pair.distance - d).abs() < 1e-9, "{} vs {d}", pair.distance);

    // The same as a trajectory from ready to folded: a self-collision event.
    let samples: Vec<(f64, Vec<f64>)> = (0..=100)
        .map(|k| {
            let f = k as f64 / 100.0;
            (
                f,
                READY
                    .iter()
                    .zip(&folded)
                    .map(|(a, b)| a + f * (b - a))
                    .collect(),
            )
        })
        .collect();
    let t = check_trajectory(
        &model,
        &geom,
        &mut data,
        &Pose::identity(),
        &samples,
        &[],
        &s,
    )
    .unwrap();
    assert_eq!(
        t.first_collision.as_ref().unwrap().kind,
        PairKind::SelfCollision
    );
}

/// Smallest distance between the capsules of two links, by hand (FK + segment distance).
fn capsule_distance(model: &RobotModel, q: &[f64], a: &str, b: &str) -> f64 {
    let mut data = Data::new(model);
    let caps = |name: &str, data: &mut Data| -> Vec<(Vector3<f64>, Vector3<f64>, f64)> {
        let link = &model.links[model.link_index(name).unwrap()];
        let base_T_link = base_T_link(model, data, q, name).unwrap();
        link.shapes
            .iter()
            .map(|s| match s.geometry {
                ShapeGeometry::Capsule { radius, length } => {
                    let link_T_shape = s.link_T_shape.to_pose();
                    let p = |z: f64| {
                        (base_T_link * link_T_shape * nalgebra::Point3::new(0.0, 0.0, z)).coords
                    };
                    (p(-0.5 * length), p(0.5 * length), radius)
                }
                ref g => panic!("not a capsule: {g:?}"),
            })
            .collect()
    };
    let (ca, cb) = (caps(a, &mut data), caps(b, &mut data));
    let mut best = f64::INFINITY;
    for (p1, q1, r1) in &ca {
        for (p2, q2, r2) in &cb {
            // Brute force over a fine grid on both segments, then polish: the distance of two
            // segments is convex in (s, t).
            let f = |s: f64, t: f64| ((p1 + (q1 - p1) * s) - (p2 + (q2 - p2) * t)).norm();
            let grid = (0..=100)
                .flat_map(|i| (0..=100).map(move |j| (i as f64 / 100.0, j as f64 / 100.0)));
            let (mut s, mut t) = grid
                .min_by(|a, b| f(a.0, a.1).total_cmp(&f(b.0, b.1)))
                .unwrap();
            let mut step = 0.01;
            for _ in 0..200 {
                let mut moved = false;
                for (ds, dt) in [(step, 0.0), (-step, 0.0), (0.0, step), (0.0, -step)] {
                    let (s2, t2) = ((s + ds).clamp(0.0, 1.0), (t + dt).clamp(0.0, 1.0));
                    if f(s2, t2) < f(s, t) {
                        (s, t) = (s2, t2);
                        moved = true;
                    }
                }
                if !moved {
                    step *= 0.5;
                }
            }
            best = best.min(f(s, t) - r1 - r2);
        }
    }
    best
}

#[test]
fn three_robots_at_mid_range_are_clear_of_a_bin_in_front() {
    for (name, bin_x) in [("panda", 0.55), ("aubo_i3", 0.45), ("vs6556", 0.55)] {
        let model = RobotModel::builtin(name).unwrap();
        let tool = ToolShapes::new(
            &ToolGeometry::SuctionCup(SuctionCup {
                cup_diameter: 0.03,
                cup_length: 0.02,
                stem_diameter: 0.015,
                stem_length: 0.05,
                bellows_stroke: 0.0,
            }),
            None,
        )
        .unwrap();
        let model = model
            .with_tcp(&pose(0.0, 0.0, 0.07, UnitQuaternion::identity()))
            .unwrap();
        let geom = RobotGeometry::new(&model, Some(&tool), None, &SelfCollisionSettings::default())
            .unwrap();
        let mut b = bin();
        b.world_T_bin = pose(bin_x, 0.0, 0.0, UnitQuaternion::identity());
        let obstacles = ObstacleSet::from_bin(&b).unwrap();
        let mut data = CollisionData::new(&model);
        let q = model.mid_configuration();
        let r = check_configuration(
            &model,
            &geom,
            &mut data,
            &Pose::identity(),
            &q,
            &[&obstacles],
            &TrajectoryCheckSettings::default(),
        )
        .unwrap();
        assert!(!r.collides, "{name}: {r:?}");
        assert!(
            r.obstacles.min_distance.is_finite() && r.obstacles.min_distance > 0.05,
            "{name}: {r:?}"
        );
        // The same bin moved onto the arm is hit.
        let mut kd = Data::new(&model);
        let tcp = pickcell::kinematics::forward_kinematics(&model, &mut kd, &q)
            .unwrap()
            .t;
        // Floor top through the TCP: the cup's lip touches it.
        b.world_T_bin = pose(tcp.x, tcp.y, tcp.z, UnitQuaternion::identity());
        let on_arm = ObstacleSet::from_bin(&b).unwrap();
        let r = check_configuration(
            &model,
            &geom,
            &mut data,
            &Pose::identity(),
            &q,
            &[&on_arm],
            &TrajectoryCheckSettings::default(),
        )
        .unwrap();
        assert!(r.obstacles.collides, "{name}: {r:?}");
    }
}

#[test]
fn bad_inputs_are_errors() {
    // An opening beyond the maximum is not clamped.
    assert!(matches!(
        ToolShapes::new(&gripper(0.016), Some(0.05)),
        Err(CollisionError::OpeningOutOfRange { .. })
    ));
    assert!(matches!(
        gripper(-0.01).validate(),
        Err(CollisionError::InvalidShape { .. })
    ));
    // Mesh collision geometry names the link.
    let urdf = r#"<robot name="m">
      <link name="a"/>
      <link name="b"><collision><geometry><mesh filename="b.stl"/></geometry></collision></link>
      <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
    </robot>"#;
    let model = RobotModel::from_urdf_str(urdf, "a", "b").unwrap();
    match RobotGeometry::new(&model, None, None, &SelfCollisionSettings::default()) {
        Err(CollisionError::MeshNotSupported { link, filename }) => {
            assert_eq!((link.as_str(), filename.as_str()), ("b", "b.stl"));
        }
        other => panic!("expected a mesh error, got {other:?}"),
    }
    // Unknown names in exclusions and allowed contacts.
    let panda = RobotModel::builtin("panda").unwrap();
    let mut s = SelfCollisionSettings::default();
    s.extra_exclusions
        .push(("panda_link2".into(), "panda_hand".into()));
    assert!(matches!(
        RobotGeometry::new(&panda, None, None, &s),
        Err(CollisionError::UnknownName { .. })
    ));
    let geom = RobotGeometry::new(
        &panda,
        None,
        None,
        &SelfCollisionSettings {
            samples: 50,
            ..Default::default()
        },
    )
    .unwrap();
    let mut data = CollisionData::new(&panda);
    let obstacles = ObstacleSet::from_bin(&bin()).unwrap();
    let mut ts = TrajectoryCheckSettings::default();
    ts.allowed_contacts
        .push(("panda_link0".into(), "table".into()));
    assert!(matches!(
        check_configuration(
            &panda,
            &geom,
            &mut data,
            &Pose::identity(),
            &READY,
            &[&obstacles],
            &ts
        ),
        Err(CollisionError::UnknownName { .. })
    ));
    // Trajectory samples: wrong length, time going back.
    let ts = TrajectoryCheckSettings::default();
    let bad = vec![(0.0, READY.to_vec()), (1.0, vec![0.0; 6])];
    assert!(matches!(
        check_trajectory(&panda, &geom, &mut data, &Pose::identity(), &bad, &[], &ts),
        Err(CollisionError::BadSample { index: 1, .. })
    ));
    let back = vec![(1.0, READY.to_vec()), (0.5, READY.to_vec())];
    assert!(matches!(
        check_trajectory(&panda, &geom, &mut data, &Pose::identity(), &back, &[], &ts),
        Err(CollisionError::BadSample { index: 1, .. })
    ));
    // A geometry built for another robot.
    let aubo = RobotModel::builtin("aubo_i3").unwrap();
    let mut adata = CollisionData::new(&aubo);
    assert!(matches!(
        check_configuration(
            &aubo,
            &geom,
            &mut adata,
            &Pose::identity(),
            &[0.0; 6],
            &[],
            &ts
        ),
        Err(CollisionError::ModelMismatch { .. })
    ));
    // Non-finite poses.
    let tool = ToolShapes::new(&gripper(0.016), None).unwrap();
    let nan = pose(f64::NAN, 0.0, 0.0, UnitQuaternion::identity());
    assert!(matches!(
        check_tool_pose(&tool, &nan, &[&obstacles], &PoseCheckSettings::default()),
        Err(CollisionError::PoseNotFinite { .. })
    ));
}

#[test]
fn allowed_contacts_skip_the_mounting_surface() {
    let model = RobotModel::builtin("panda").unwrap();
    let geom = RobotGeometry::new(&model, None, None, &SelfCollisionSettings::default()).unwrap();
    let table = NamedPrimitive::new(
        "table",
        pose(0.0, 0.0, -0.025, UnitQuaternion::identity()),
        Primitive::Box {
            size: [1.0, 1.0, 0.05],
        },
    );
    let obstacles = ObstacleSet::from_primitives(&[table]).unwrap();
    let mut data = CollisionData::new(&model);
    let mut s = TrajectoryCheckSettings::default();
    let r = check_configuration(
        &model,
        &geom,
        &mut data,
        &Pose::identity(),
        &READY,
        &[&obstacles],
        &s,
    )
    .unwrap();
    // The link0/link1 capsules reach below the mounting plane.
    assert!(r.obstacles.collides);
    s.allowed_contacts = vec![
        ("panda_link0".into(), "table".into()),
        ("panda_link1".into(), "table".into()),
    ];
    let r = check_configuration(
        &model,
        &geom,
        &mut data,
        &Pose::identity(),
        &READY,
        &[&obstacles],
        &s,
    )
    .unwrap();
    assert!(!r.collides, "{r:?}");
}

/// The slim gripper pointing down with its TCP at (0, 0, 0.02): the fingers stand at
/// x ∈ ±[0.02, 0.03], |y| ≤ 0.008, z ∈ [0.02, 0.08]; the palm above them.
fn points_case(points: &[Vector3<f64>], sweep: f64, modelled: &[&ObstacleSet]) -> (usize, usize) {
    let tool = ToolShapes::new(&gripper(0.02), None).unwrap();
    let tcp = pose(0.0, 0.0, 0.02, down());
    let h = points_in_swept_tool(&tool, &tcp, points, sweep, 0.002, modelled, 0.003).unwrap();
    (h.count, h.explained)
}

#[test]
fn depth_points_count_inside_the_swept_open_fingers_only() {
    let p = |x: f64, y: f64, z: f64| Vector3::new(x, y, z);
    // Between the pads (where the grasped object is), and beside the fingers: not counted.
    assert_eq!(
        points_case(&[p(0.0, 0.0, 0.02), p(0.0, 0.015, 0.02)], 0.1, &[]).0,
        0
    );
    // Under a fingertip within the margin, in the finger, above it on the approach.
    assert_eq!(points_case(&[p(0.025, 0.0, 0.0185)], 0.0, &[]).0, 1);
    assert_eq!(points_case(&[p(-0.025, 0.0, 0.05)], 0.0, &[]).0, 1);
    assert_eq!(points_case(&[p(0.025, 0.0, 0.15)], 0.0, &[]).0, 0);
    assert_eq!(points_case(&[p(0.025, 0.0, 0.15)], 0.1, &[]).0, 1);
    // Further under the tip than the margin: the fingers never get there.
    assert_eq!(points_case(&[p(0.025, 0.0, 0.015)], 0.1, &[]).0, 0);
    // A point a model explains is skipped, and reported as explained.
    let model = ObstacleSet::from_primitives(&[NamedPrimitive::new(
        "target",
        pose(0.025, 0.0, 0.01, UnitQuaternion::identity()),
        Primitive::Box {
            size: [0.02, 0.02, 0.02],
        },
    )])
    .unwrap();
    assert_eq!(
        points_case(&[p(0.025, 0.0, 0.0215)], 0.0, &[&model]),
        (0, 1)
    );
    // Bad input is an error, not a silent zero.
    let tool = ToolShapes::new(&gripper(0.02), None).unwrap();
    let tcp = pose(0.0, 0.0, 0.02, down());
    assert!(points_in_swept_tool(&tool, &tcp, &[], -0.1, 0.002, &[], 0.003).is_err());
    assert!(points_in_swept_tool(&tool, &tcp, &[], 0.1, f64::NAN, &[], 0.003).is_err());
    let nan = pose(f64::NAN, 0.0, 0.0, down());
    assert!(points_in_swept_tool(&tool, &nan, &[], 0.1, 0.002, &[], 0.003).is_err());
}
