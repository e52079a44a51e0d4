//! The seed cells' collision scenes: view poses are clear, and a motion driven through the bin
//! wall is caught by the same check `pickcell plan` gates on; the approach sweep catches what
//! the grasp-pose check cannot.
#![allow(non_snake_case)]

use pickcell::cell::{collision_scene, Cell, CellScene};
use pickcell::collision::{
    check_trajectory, CollisionData, TrajectoryCheckSettings, TrajectoryStatus,
};

const CELLS: [&str; 3] = [
    "aubo_i3_bobbins",
    "panda_auto_parts",
    "denso_vs6556_usb_packs",
];

/// The check `pickcell plan` runs away from the grasp: the cell's margins, and only the contacts
/// its obstacles allow (the robot's base on its table).
fn scene_settings(scene: &CellScene) -> TrajectoryCheckSettings {
    TrajectoryCheckSettings {
        margin: scene.settings.margin,
        self_collision_margin: scene.settings.self_margin,
        allowed_contacts: scene.allowed_contacts.clone(),
        ..TrajectoryCheckSettings::default()
    }
}

#[test]
fn view_poses_of_the_seed_cells_are_collision_free() {
    for name in CELLS {
        let cell = Cell::resolve(name).unwrap();
        let scene = collision_scene(&cell).unwrap();
        let mut data = CollisionData::new(&cell.robot);
        for (view, q) in cell.config.view_poses.iter().zip(&cell.view_configurations) {
            let samples = [(0.0, q.as_slice())];
            let r = check_trajectory(
                &cell.robot,
                &scene.robot,
                &mut data,
                &cell.world_T_base,
                &samples,
                &[&scene.obstacles],
                &scene_settings(&scene),
            )
            .unwrap();
            assert_eq!(
                r.status,
                TrajectoryStatus::Clear,
                "{name} view '{}': {:?}",
                view.name,
                r.first_collision
            );
            assert!(r.min_distance >= r.margin, "{name} view '{}'", view.name);
        }
    }
}

#[test]
fn a_tool_driven_into_the_bin_floor_is_caught() {
    // Move the TCP from the view pose to 2 cm below the bin's inner floor centre (IK); the
    // joint-space path between the two configurations must be reported as a collision.
    use pickcell::ik::{solve_ik, IkSettings, Workspace};
    for name in CELLS {
        let cell = Cell::resolve(name).unwrap();
        let scene = collision_scene(&cell).unwrap();
        let q0 = cell.view_configurations[0].clone();
        let view = cell.base_T_tcp(&q0).unwrap();
        let bin = cell.base_T_bin();
        let mut below = view;
        below.translation.vector = bin.translation.vector;
        below.translation.vector.z -= 0.02;
        let mut ws = Workspace::new(&cell.robot);
        let ik = solve_ik(&cell.robot, &mut ws, &below, &q0, &IkSettings::default()).unwrap();
        assert!(
            ik.success(),
            "{name}: the pose below the floor is reachable"
        );
        let samples = [(0.0, q0.as_slice()), (1.0, ik.q.as_slice())];
        let mut data = CollisionData::new(&cell.robot);
        let r = check_trajectory(
            &cell.robot,
            &scene.robot,
            &mut data,
            &cell.world_T_base,
            &samples,
            &[&scene.obstacles],
            &scene_settings(&scene),
        )
        .unwrap();
        assert_eq!(r.status, TrajectoryStatus::Collision, "{name}");
        let e = r.first_collision.unwrap();
        assert!(e.time > 0.0 && e.time <= 1.0, "{name}: {e:?}");
    }
}

#[test]
fn the_approach_sweep_catches_what_the_grasp_pose_check_cannot() {
    // A straight-down grasp in the middle of the AUBO box, and a neighbouring object's shape
    // hanging on the approach axis 8.5 cm above it: clear of the tool at the grasp pose and at the
    // approach point (10 cm above), but in the way of the approach and the retreat between them.
    use nalgebra::{Translation3, UnitQuaternion};
    use pickcell::cell::{check_grasp_motion, plan_settings};
    use pickcell::collision::{NamedPrimitive, ObstacleSet, Primitive};
    use pickcell::spatial::Pose;
    use pickcell::trajectory::{plan_grasp, AfterLift};
    let cell = Cell::resolve("aubo_i3_bobbins").unwrap();
    let scene = collision_scene(&cell).unwrap();
    let q0 = cell.view_configurations[0].clone();
    let base_T_grasp = cell.top_down_pose_in_bin(0.0, 0.0, 0.02);
    let after = AfterLift::ToView(cell.base_T_tcp(&q0).unwrap());
    let settings = plan_settings(&cell).unwrap();
    let plan = plan_grasp(&cell.robot, &q0, &base_T_grasp, &after, &settings).unwrap();
    assert!(plan.is_ok(), "{}", plan.result.status.describe());

    let clear = check_grasp_motion(&cell, &scene, &plan, &ObstacleSet::new()).unwrap();
    assert!(clear.clear, "{}", clear.describe());
    assert!(clear.sweeps.iter().all(|s| !s.report.collides));

    let world_T_grasp = cell.world_T_base * base_T_grasp;
    let above = world_T_grasp.translation.vector + nalgebra::Vector3::new(0.0, 0.0, 0.085);
    let hanging = NamedPrimitive::new(
        "object_9.shape0",
        Pose::from_parts(Translation3::from(above), UnitQuaternion::identity()),
        Primitive::Sphere { radius: 0.005 },
    );
    let neighbours = ObstacleSet::from_primitives(&[hanging]).unwrap();
    let m = check_grasp_motion(&cell, &scene, &plan, &neighbours).unwrap();
    let g = m.grasp_pose.as_ref().unwrap();
    assert!(!g.collides, "the grasp pose itself is clear: {g:?}");
    assert!(!m.clear);
    let hit = m
        .sweeps
        .iter()
        .find(|s| s.report.collides)
        .expect("a sweep collides");
    assert_eq!(hit.segment, "approach");
    assert_eq!(hit.pairs, "tool vs neighbours");
    let toi = hit.report.time_of_impact.unwrap();
    assert!(toi > 0.0 && toi < 1.0, "{:?}", hit.report);
    assert_eq!(hit.report.impact.as_ref().unwrap().b, "object_9.shape0");
    assert!(m
        .sweeps
        .iter()
        .any(|s| s.segment == "retreat" && s.report.collides));
    assert!(
        m.describe().starts_with("approach sweep"),
        "{}",
        m.describe()
    );
    assert!(m.neighbours == vec!["object_9.shape0".to_string()]);
}
