#![allow(non_snake_case)]
//! The re-view flies to the view perception reports, and every view it may fly to sees the
//! object: the centre within the camera's depth range and the object inside the image.

use pickcell::cell::{collision_scene, plan_pick, plan_settings, Cell, PickMotion};
use pickcell::kinematics::{base_T_flange, Data};
use pickcell::perception::{estimate_grasps, CameraMount, Capture, Decision, PerceptionInput};
use pickcell::spatial::Pose;
use std::path::Path;

fn few_keypoints(cell: &str) -> PerceptionInput {
    let dir = Path::new("tests/data/perception");
    PerceptionInput::from_file(&dir.join(format!("{cell}_few_keypoints.json"))).unwrap()
}

fn flange_T_cam(cell: &Cell) -> Pose {
    match cell.perception.mount {
        CameraMount::EyeInHand { flange_T_cam } => flange_T_cam,
        CameraMount::EyeToHand { .. } => panic!("{}: not eye-in-hand", cell.config.name),
    }
}

/// The camera where the arm ends, by FK of the last joint sample (not the planner's own poses).
fn camera_at_end(cell: &Cell, q: &[f64]) -> Pose {
    let mut data = Data::new(&cell.robot);
    base_T_flange(&cell.robot, &mut data, q).unwrap() * flange_T_cam(cell)
}

#[test]
fn the_review_arc_ends_at_the_view_that_plan_reports() {
    for name in ["panda_auto_parts", "aubo_i3_bobbins"] {
        let cell = Cell::resolve(name).unwrap();
        let scene = collision_scene(&cell).unwrap();
        let input = few_keypoints(name);
        let depth = input
            .load_depth(Path::new("tests/data/perception"))
            .unwrap();
        let d = depth.as_ref().map(|(img, cam)| (img, *cam));
        let q0 = cell.view_configurations[0].clone();
        let settings = plan_settings(&cell).unwrap();
        let pick = plan_pick(&cell, &scene, &input, d, &q0, &settings).unwrap();
        let PickMotion::Review { plan, view } = &pick.motion else {
            panic!("{name}: expected a re-view: {:?}", pick.tried);
        };
        let review = pick.grasps.review.as_ref().unwrap();
        let target = review.views[*view].base_T_cam;
        let s = &plan.result.samples;
        let end = camera_at_end(&cell, s.q_at(s.len() - 1));
        let dp = (end.translation.vector - target.translation.vector).norm();
        let da = end.rotation.angle_to(&target.rotation);
        assert!(
            dp < 1e-3 && da < 0.1f64.to_radians(),
            "{name}: the arc ends {:.1} mm / {:.3}° from the reported view",
            dp * 1e3,
            da.to_degrees()
        );
        // The end sees the centre from within the depth range.
        let c = end.inverse_transform_point(&nalgebra::Point3::from(review.centre_base));
        let (lo, hi) = (cell.config.camera.min_depth, cell.config.camera.max_depth);
        assert!(
            c.z >= lo && c.z <= hi,
            "{name}: centre {c} outside [{lo}, {hi}]"
        );
    }
}

#[test]
fn every_offered_review_view_sees_the_object_whole_within_the_depth_range() {
    for name in ["panda_auto_parts", "aubo_i3_bobbins"] {
        let cell = Cell::resolve(name).unwrap();
        let input = few_keypoints(name);
        let depth = input
            .load_depth(Path::new("tests/data/perception"))
            .unwrap();
        let cap = Capture::new(
            &input,
            Some(&cell.robot),
            depth.as_ref().map(|(i, c)| (i, *c)),
        )
        .unwrap();
        let report = estimate_grasps(&cell.perception, &cap).unwrap();
        assert_eq!(report.decision, Decision::Review, "{name}");
        let review = report.review.as_ref().unwrap();
        assert!(!review.views.is_empty());
        // The object's extent: its keypoints' radius about their centroid, recomputed here.
        let kp: Vec<_> = cell
            .config
            .object
            .keypoints
            .iter()
            .map(|k| k.position)
            .collect();
        let centroid = kp.iter().sum::<nalgebra::Vector3<f64>>() / kp.len() as f64;
        let radius = kp.iter().map(|p| (p - centroid).norm()).fold(0.0, f64::max);
        let cam = input.camera;
        for v in &review.views {
            let c = v
                .base_T_cam
                .inverse_transform_point(&nalgebra::Point3::from(review.centre_base));
            assert!(
                c.z >= cell.config.camera.min_depth && c.z <= cell.config.camera.max_depth,
                "{name}: view at {:.1}° puts the centre {:.3} m deep",
                v.angle.to_degrees(),
                c.z
            );
            for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
                let p = c.coords + nalgebra::Vector3::new(dx, dy, 0.0) * radius;
                let (u, v_px) = (cam.fx * p.x / p.z + cam.cx, cam.fy * p.y / p.z + cam.cy);
                assert!(
                    u >= -0.5
                        && u < cam.width as f64 - 0.5
                        && v_px >= -0.5
                        && v_px < cam.height as f64 - 0.5,
                    "{name}: view at {:.1}°: object point at pixel ({u:.0}, {v_px:.0})",
                    v.angle.to_degrees()
                );
            }
        }
    }
}

#[test]
fn a_review_view_closer_than_min_depth_is_rejected_with_its_reason() {
    let mut cell = Cell::resolve("panda_auto_parts").unwrap();
    // Every view on the circle is about as far from the centre as the capture: demand more.
    cell.perception.depth_range.min = 2.0;
    cell.perception.depth_range.max = 3.0;
    let input = few_keypoints("panda_auto_parts");
    let depth = input
        .load_depth(Path::new("tests/data/perception"))
        .unwrap();
    let cap = Capture::new(
        &input,
        Some(&cell.robot),
        depth.as_ref().map(|(i, c)| (i, *c)),
    )
    .unwrap();
    let report = estimate_grasps(&cell.perception, &cap).unwrap();
    assert!(
        report.review.is_none(),
        "a view that cannot see it is not offered"
    );
    let r = report
        .rejected
        .iter()
        .find(|r| r.code == "cannot_review")
        .expect("the object is rejected as cannot_review");
    assert!(r.reason.contains("min_depth"), "{}", r.reason);
}

#[test]
fn when_the_first_review_view_collides_the_next_one_on_the_circle_is_flown() {
    let base = Cell::resolve("panda_auto_parts").unwrap();
    let input = few_keypoints("panda_auto_parts");
    let depth = input
        .load_depth(Path::new("tests/data/perception"))
        .unwrap();
    let d = depth.as_ref().map(|(img, cam)| (img, *cam));
    let q0 = base.view_configurations[0].clone();
    let settings = plan_settings(&base).unwrap();
    let scene = collision_scene(&base).unwrap();
    let first = plan_pick(&base, &scene, &input, d, &q0, &settings).unwrap();
    let PickMotion::Review { view: 0, .. } = &first.motion else {
        panic!(
            "the first view should plan in the plain cell: {:?}",
            first.tried
        );
    };
    let review = first.grasps.review.as_ref().unwrap();
    assert!(review.views.len() >= 2);
    // A ball where the camera ends for the first view.
    let mut cell = base.clone();
    let world_T_cam = cell.world_T_base * review.views[0].base_T_cam;
    cell.config
        .obstacles
        .push(pickcell::cell::config::ObstacleConfig {
            name: "ball_at_first_view".into(),
            world_T_obstacle: world_T_cam,
            shape: pickcell::model::ShapeGeometry::Sphere { radius: 0.008 },
            allowed_contacts: Vec::new(),
        });
    let scene = collision_scene(&cell).unwrap();
    let pick = plan_pick(&cell, &scene, &input, d, &q0, &settings).unwrap();
    let PickMotion::Review { plan, view } = &pick.motion else {
        panic!("expected another view: {:?}", pick.tried);
    };
    assert!(*view >= 1, "flew view {view}");
    assert!(
        pick.tried
            .iter()
            .any(|t| t.variant == "review_circle" && t.stage == "collision"),
        "{:?}",
        pick.tried
    );
    let s = &plan.result.samples;
    let end = camera_at_end(&cell, s.q_at(s.len() - 1));
    let target = pick.grasps.review.as_ref().unwrap().views[*view].base_T_cam;
    assert!((end.translation.vector - target.translation.vector).norm() < 1e-3);
}

/// The Panda example scene (tests/perception.rs generates the committed capture from it), seen
/// again from where the re-view arc ends: the object the re-view was for is in the image, with
/// enough keypoints for its estimator.
#[test]
fn after_the_review_arc_the_camera_sees_the_object_again() {
    use pickcell::perception::synthetic::SyntheticSettings;
    let cell = Cell::resolve("panda_auto_parts").unwrap();
    let scene = collision_scene(&cell).unwrap();
    let input = few_keypoints("panda_auto_parts");
    let depth = input
        .load_depth(Path::new("tests/data/perception"))
        .unwrap();
    let d = depth.as_ref().map(|(img, cam)| (img, *cam));
    let q0 = cell.view_configurations[0].clone();
    let settings = plan_settings(&cell).unwrap();
    let pick = plan_pick(&cell, &scene, &input, d, &q0, &settings).unwrap();
    let PickMotion::Review { plan, .. } = &pick.motion else {
        panic!("expected a re-view: {:?}", pick.tried);
    };
    let review = pick.grasps.review.as_ref().unwrap();
    let s = &plan.result.samples;
    let q_end = s.q_at(s.len() - 1);
    let objects = cell.random_bin_objects(5, 0.3, 2025);
    let synth = SyntheticSettings {
        seed: 2025,
        ..SyntheticSettings::default()
    };
    let before = cell.synthetic_capture(&q0, &objects, &synth).unwrap();
    let after = cell.synthetic_capture(q_end, &objects, &synth).unwrap();
    let visible = |cap: &pickcell::perception::synthetic::SyntheticCapture| {
        cap.input
            .objects
            .iter()
            .find(|o| o.id == Some(review.object_id))
            .map(|o| o.visible_count())
    };
    assert!(
        visible(&before).is_some(),
        "the object is in the capture view"
    );
    let needed = cell.perception.min_visible_keypoints() as usize;
    let n = visible(&after).expect("the re-view sees the object");
    assert!(
        n >= needed,
        "{n} visible keypoints after the re-view, {needed} needed"
    );
}
