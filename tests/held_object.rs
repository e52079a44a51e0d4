#![allow(non_snake_case)]
//! The held object is checked, rigid with the TCP, along every motion after the grip: each
//! (object part, obstacle) pair keeps min(margin, its clearance at the grasp − 1 mm).

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use pickcell::cell::{
    check_grasp_motion, check_motion, check_motion_holding, collision_scene, plan_settings, Cell,
    HeldObject,
};
use pickcell::collision::{
    check_held, HeldCheckSettings, NamedPrimitive, ObstacleSet, Primitive, ToolShapes,
};
use pickcell::spatial::Pose;
use pickcell::trajectory::{plan_grasp, plan_joint_move, AfterLift, JointMoveSettings, Phase};

fn at(x: f64, y: f64, z: f64) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

/// A rod from the TCP along `dir` (TCP frame) to `reach` (capsule radius 8 mm).
fn rod_along(reach: f64, dir: Vector3<f64>) -> ToolShapes {
    let r = 0.008;
    let d = dir.normalize();
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &d).unwrap();
    ToolShapes::from_parts(&[NamedPrimitive::new(
        "object_7.shape0",
        Pose::from_parts(Translation3::from(d * (0.5 * reach)), rot),
        Primitive::Capsule {
            radius: r,
            length: reach - 2.0 * r,
        },
    )])
    .unwrap()
}

fn rod(reach: f64) -> ToolShapes {
    rod_along(reach, Vector3::y())
}

/// A wall whose face is the plane y = `face`, on the +y side.
fn wall(face: f64) -> ObstacleSet {
    ObstacleSet::from_primitives(&[NamedPrimitive::new(
        "wall",
        at(0.0, face + 0.05, 0.0),
        Primitive::Box {
            size: [1.0, 0.1, 1.0],
        },
    )])
    .unwrap()
}

fn line(from: Vector3<f64>, to: Vector3<f64>, n: usize) -> Vec<(f64, Pose)> {
    (0..=n)
        .map(|i| {
            let s = i as f64 / n as f64;
            let p = from + (to - from) * s;
            (s, at(p.x, p.y, p.z))
        })
        .collect()
}

#[test]
fn a_held_object_that_moves_into_a_wall_collides_and_one_that_moves_away_does_not() {
    // The rod reaches y = 0.1; the wall's face is 10 mm beyond it.
    let held = rod(0.1);
    let w = wall(0.11);
    let settings = HeldCheckSettings::default();
    let grasp = at(0.0, 0.0, 0.0);
    let into = line(Vector3::zeros(), Vector3::new(0.0, 0.02, 0.05), 200);
    let r = check_held(&held, &grasp, &into, &[&w], &settings).unwrap();
    assert!(r.collides, "{r:?}");
    let v = r.first_violation.as_ref().unwrap();
    assert_eq!(
        (v.pair.a.as_str(), v.pair.b.as_str()),
        ("object_7.shape0", "wall")
    );
    // It collides once it is closer than the 5 mm margin, i.e. after 5 of the 20 mm.
    let moved_y = into[v.index].1.translation.vector.y;
    assert!(
        moved_y > 0.0049 && moved_y < 0.0056,
        "violation at y = {moved_y}"
    );
    let up = line(Vector3::zeros(), Vector3::new(0.0, -0.01, 0.1), 200);
    let r = check_held(&held, &grasp, &up, &[&w], &settings).unwrap();
    assert!(!r.collides, "{r:?}");
    assert!(r.started_in_contact.is_empty());
}

#[test]
fn a_held_object_that_lay_against_a_wall_may_slide_along_it_but_not_press_into_it() {
    // 1 mm from the wall at the grasp: below the margin, so that pair may come 1 mm closer (the
    // contact allowance), to touching, but no further.
    let held = rod(0.1);
    let w = wall(0.101);
    let settings = HeldCheckSettings::default();
    let grasp = at(0.0, 0.0, 0.0);
    let along = line(Vector3::zeros(), Vector3::new(0.0, 0.0, 0.1), 100);
    let r = check_held(&held, &grasp, &along, &[&w], &settings).unwrap();
    assert!(!r.collides, "{r:?}");
    assert_eq!(r.started_in_contact.len(), 1);
    assert!(r.started_in_contact[0].required.abs() < 1e-9);
    let drag = line(Vector3::zeros(), Vector3::new(0.0, 0.0009, 0.1), 100);
    let r = check_held(&held, &grasp, &drag, &[&w], &settings).unwrap();
    assert!(
        !r.collides,
        "0.9 mm of drag towards the wall is allowed: {r:?}"
    );
    let press = line(Vector3::zeros(), Vector3::new(0.0, 0.0015, 0.1), 100);
    let r = check_held(&held, &grasp, &press, &[&w], &settings).unwrap();
    assert!(r.collides, "{r:?}");
}

/// A grasp in the middle of the AUBO bin whose approach leans 20° towards +y: the lift goes back
/// along the approach axis, up and towards −y.
fn leaning_grasp(cell: &Cell) -> Pose {
    let mut g = cell.top_down_pose_in_bin(0.0, 0.0, 0.02);
    let lean = cell.base_T_world().rotation
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 20f64.to_radians())
        * cell.world_T_base.rotation;
    g.rotation = lean * g.rotation;
    g
}

#[test]
fn an_object_whose_estimate_overlaps_the_floor_may_lift_off_but_not_press_in() {
    // The rod's estimate sinks 2 mm into a floor whose top is z = 0.
    let held = ToolShapes::from_parts(&[NamedPrimitive::new(
        "object_7.shape0",
        at(0.0, 0.0, 0.0),
        Primitive::Sphere { radius: 0.01 },
    )])
    .unwrap();
    let floor = ObstacleSet::from_primitives(&[NamedPrimitive::new(
        "floor",
        at(0.0, 0.0, -0.058),
        Primitive::Box {
            size: [1.0, 1.0, 0.1],
        },
    )])
    .unwrap();
    let settings = HeldCheckSettings::default();
    let grasp = at(0.0, 0.0, 0.0);
    let lift = line(Vector3::zeros(), Vector3::new(0.0, 0.0, 0.1), 100);
    assert!(
        !check_held(&held, &grasp, &lift, &[&floor], &settings)
            .unwrap()
            .collides
    );
    let press = line(Vector3::zeros(), Vector3::new(0.0, 0.0, -0.0015), 100);
    let r = check_held(&held, &grasp, &press, &[&floor], &settings).unwrap();
    assert!(r.collides, "{r:?}");
    assert!(
        (r.started_in_contact[0].required - (-0.002 - settings.contact_allowance)).abs() < 1e-9
    );
}

#[test]
fn a_held_object_that_swings_into_a_wall_during_the_lift_is_caught() {
    let cell = Cell::resolve("aubo_i3_bobbins").unwrap();
    let scene = collision_scene(&cell).unwrap();
    let q0 = cell.view_configurations[0].clone();
    let base_T_grasp = leaning_grasp(&cell);
    let after = AfterLift::ToView(cell.base_T_tcp(&q0).unwrap());
    let settings = plan_settings(&cell).unwrap();
    let plan = plan_grasp(&cell.robot, &q0, &base_T_grasp, &after, &settings).unwrap();
    assert!(plan.is_ok(), "{}", plan.result.status.describe());
    let none = ObstacleSet::new();
    let tool_only = check_grasp_motion(&cell, &scene, &plan, &none, None).unwrap();
    assert!(
        tool_only.clear,
        "the tool alone is clear: {}",
        tool_only.describe()
    );

    // A rod held towards world −y, ending 22 mm from the −y wall
    // (inner face at y = −0.13 in the bin), level; the lift moves it 41 mm towards that wall.
    let world_T_tcp_grasp = cell.world_T_base * base_T_grasp;
    let towards_wall = world_T_tcp_grasp.rotation.inverse() * -Vector3::y();
    let held = HeldObject {
        object_id: 7,
        shapes: rod_along(0.108, towards_wall),
        world_T_tcp_grasp,
    };
    let m = check_grasp_motion(&cell, &scene, &plan, &none, Some(&held)).unwrap();
    assert!(!m.clear, "the held rod must collide: {}", m.describe());
    let hit = m
        .held
        .iter()
        .find(|h| h.report.collides)
        .expect("a held-object check collides");
    assert!(hit.phases.contains(&Phase::Lift.name()), "{:?}", hit.phases);
    let v = hit.report.first_violation.as_ref().unwrap();
    assert_eq!(v.pair.b, "bin.wall_y_minus", "{v:?}");
    assert!(m.describe().contains("held object"), "{}", m.describe());
}

#[test]
fn the_transfer_checks_the_held_object_as_well_as_the_arm() {
    let cell = Cell::resolve("aubo_i3_bobbins").unwrap();
    let scene = collision_scene(&cell).unwrap();
    let q0 = cell.view_configurations[0].clone();
    // A joint move down towards the bin's floor that the arm and tool make clear of it.
    let mut goal = q0.clone();
    let up = cell.base_T_tcp(&q0).unwrap();
    let target = Pose::from_parts(
        Translation3::from(up.translation.vector - cell.up_base() * 0.15),
        up.rotation,
    );
    let mut ws = pickcell::ik::Workspace::new(&cell.robot);
    let ik = pickcell::ik::solve_ik(
        &cell.robot,
        &mut ws,
        &target,
        &q0,
        &pickcell::ik::IkSettings::default(),
    )
    .unwrap();
    assert!(ik.success());
    goal.copy_from_slice(&ik.q);
    let traj = plan_joint_move(
        &cell.robot,
        &q0,
        &goal,
        Phase::ToPlace,
        &JointMoveSettings::default(),
    )
    .unwrap();
    let arm = check_motion(&cell, &scene, &traj, None).unwrap();
    assert!(arm.clear, "{}", arm.describe());
    // Something long hangs below the TCP: 0.4 m along the approach axis.
    let hanging = ToolShapes::from_parts(&[NamedPrimitive::new(
        "object_3.shape0",
        at(0.0, 0.0, 0.2),
        Primitive::Capsule {
            radius: 0.01,
            length: 0.38,
        },
    )])
    .unwrap();
    // Gripped high above everything: every pair must keep the full margin.
    let held = HeldObject {
        object_id: 3,
        shapes: hanging,
        world_T_tcp_grasp: cell.world_T_base * at(0.0, 0.0, 5.0),
    };
    let m = check_motion_holding(&cell, &scene, &traj, &held).unwrap();
    assert!(!m.clear, "{}", m.describe());
    assert!(m.held[0].report.first_violation.is_some());
    assert!(m.held[0].phases.contains(&Phase::ToPlace.name()));
}
