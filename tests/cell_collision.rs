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

    let clear = check_grasp_motion(&cell, &scene, &plan, &ObstacleSet::new(), None).unwrap();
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
    let m = check_grasp_motion(&cell, &scene, &plan, &neighbours, None).unwrap();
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

/// Least distance from the open fingers (and palm), with the TCP on grasp `g`, to the parts of
/// the object that do not contain the grasp point (a pin's neighbours: the boss, the plate).
fn open_tool_clearance_beside(cell: &Cell, g: usize) -> f64 {
    use pickcell::collision::{check_tool_pose, NamedPrimitive, ObstacleSet, PoseCheckSettings};
    use pickcell::collision::{Primitive, ToolShapes};
    let model = &cell.config.object;
    let object_T_grasp = model.grasps[g].object_T_grasp;
    let grasp_point = object_T_grasp.translation.vector;
    let others: Vec<NamedPrimitive> = model
        .shape
        .iter()
        .enumerate()
        .filter(|(_, s)| {
            // The shape holding the grasp point is what the fingers close on.
            let local = s.object_T_shape.inverse() * nalgebra::Point3::from(grasp_point);
            match s.geometry {
                pickcell::model::ShapeGeometry::Cylinder { radius, length } => {
                    local.x.hypot(local.y) > radius || local.z.abs() > 0.5 * length
                }
                pickcell::model::ShapeGeometry::Box { size } => {
                    (0..3).any(|k| local[k].abs() > 0.5 * size[k])
                }
                _ => true,
            }
        })
        .map(|(i, s)| {
            NamedPrimitive::new(
                format!("shape[{i}]"),
                s.object_T_shape,
                Primitive::from_link_geometry("object", &s.geometry).unwrap(),
            )
        })
        .collect();
    assert!(others.len() < model.shape.len(), "grasp {g} is in no shape");
    let obstacles = ObstacleSet::from_primitives(&others).unwrap();
    let tool = pickcell::cell::tool_geometry(&cell.config.tool);
    let shapes = ToolShapes::new(&tool, None).unwrap();
    let r = check_tool_pose(
        &shapes,
        &object_T_grasp,
        &[&obstacles],
        &PoseCheckSettings::default(),
    )
    .unwrap();
    r.min_distance
}

#[test]
fn the_open_fingers_clear_the_cover_beside_every_pin() {
    let cell = Cell::resolve("panda_auto_parts").unwrap();
    for (g, grasp) in cell.config.object.grasps.iter().enumerate() {
        let d = open_tool_clearance_beside(&cell, g);
        assert!(
            d >= 0.005,
            "grasp '{}': open tool {d} m from the part",
            grasp.name
        );
    }
    // Opened to the hand's full 80 mm, the inner finger of a side pin stands over the boss's rim
    // 1 mm above it: a descent that sags a millimetre pushes the cover.
    let mut wide = cell.clone();
    if let pickcell::cell::config::Gripper::ParallelJaw {
        open_width,
        max_opening,
        ..
    } = &mut wide.config.tool.gripper
    {
        *open_width = Some(*max_opening);
    }
    let g = wide
        .config
        .object
        .grasps
        .iter()
        .position(|g| g.name == "pin_left")
        .unwrap();
    let d = open_tool_clearance_beside(&wide, g);
    assert!(d < 0.002, "fully open: {d} m");
}
