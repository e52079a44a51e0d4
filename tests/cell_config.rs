//! Cell configurations: the seed cells parse and make physical sense; every problem of a bad
//! config is reported at once with its key path.
#![allow(non_snake_case)]

use nalgebra::{Point3, Vector3};
use pickcell::cell::{Cell, CellConfig, CellError, Gripper, ViewPoseSpec, BUILTIN_CELLS};
use pickcell::ik::{solve_ik, IkSettings, Workspace};
use pickcell::kinematics::{forward_kinematics, Data};
use pickcell::model::ShapeGeometry;
use pickcell::perception::{CameraMount, EstimatorKind, Symmetry};
use std::path::{Path, PathBuf};

fn config_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("cell_configs")
}

fn all_configs() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(config_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

fn problems_of(text: &str) -> Vec<String> {
    match CellConfig::from_str_in(text, "test", Some(config_dir())) {
        Ok(_) => vec![],
        Err(e) => e.problems,
    }
}

fn seed_text(name: &str) -> String {
    std::fs::read_to_string(config_dir().join(format!("{name}.toml"))).unwrap()
}

#[test]
fn every_config_in_cell_configs_parses_and_builds() {
    let files = all_configs();
    assert!(files.len() >= 3, "{files:?}");
    for f in &files {
        let cfg = CellConfig::load(f).unwrap_or_else(|e| panic!("{e}"));
        let cell = Cell::new(cfg).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert_eq!(cell.view_configurations.len(), cell.config.view_poses.len());
    }
    // The built-in cells are the same files.
    for (name, text) in BUILTIN_CELLS {
        assert_eq!(text, seed_text(name));
        assert_eq!(Cell::resolve(name).unwrap().config.name, name);
    }
    assert!(matches!(
        Cell::resolve("no_such_cell"),
        Err(CellError::Unknown(_))
    ));
}

#[test]
fn seed_cells_follow_their_papers() {
    let aubo = Cell::resolve("aubo_i3_bobbins").unwrap();
    let c = &aubo.config;
    assert_eq!(aubo.robot.name, "aubo_i3");
    assert!(
        matches!(c.tool.gripper, Gripper::ParallelJaw { max_opening, .. } if (max_opening - 0.022).abs() < 1e-12)
    );
    assert!(c.camera.mount.is_eye_in_hand());
    assert_eq!(c.object.estimator, EstimatorKind::AxisymmetricPca);
    assert!(matches!(c.object.symmetry, Symmetry::Axisymmetric { .. }));
    // The grasp section of the bobbin is 18 mm across, inside the 22 mm opening.
    let tube = c.object.shape.iter().find_map(|s| match s.geometry {
        ShapeGeometry::Cylinder { radius, length } if length > 0.05 => Some(radius),
        _ => None,
    });
    assert!((tube.unwrap() * 2.0 - 0.018).abs() < 1e-12);
    // 25 bobbins fit in the box without rising above its walls by more than one bobbin.
    let objs = aubo.random_bin_objects(25, 0.25, 1);
    let bin = c.bin.world_T_bin.inverse();
    assert!(objs
        .iter()
        .all(|o| (bin * o).translation.z < c.bin.height + 0.032));

    let panda = Cell::resolve("panda_auto_parts").unwrap();
    let c = &panda.config;
    assert_eq!(panda.robot.dof(), 7);
    assert!(c.camera.mount.is_eye_in_hand());
    assert!((c.camera.min_depth - 0.28).abs() < 1e-12);
    assert!(c.object.keypoints.len() >= 5);
    assert!(!c.object.grasps.is_empty());
    assert_eq!(c.object.estimator, EstimatorKind::KeypointTriples);
    assert!((c.motion.approach_distance - 0.10).abs() < 1e-12);

    let denso = Cell::resolve("denso_vs6556_usb_packs").unwrap();
    let c = &denso.config;
    assert_eq!(denso.robot.name, "vs6556");
    assert!(matches!(c.camera.mount, CameraMount::EyeToHand { .. }));
    assert!(matches!(c.tool.gripper, Gripper::Suction { .. }));
    assert!(
        matches!(c.object.symmetry, Symmetry::PlanarTwoSided { thickness } if (thickness - 0.002).abs() < 1e-12)
    );
    let pack = c.object.shape.iter().find_map(|s| match s.geometry {
        ShapeGeometry::Box { size } => Some(size),
        _ => None,
    });
    assert_eq!(pack.unwrap(), [0.101, 0.115, 0.002]);
    for cell in [&aubo, &panda, &denso] {
        assert_eq!(cell.config.motion.controller_rate_hz, 1000.0);
    }
}

#[test]
fn seed_cells_are_reachable_and_their_cameras_look_into_the_bin() {
    for (name, _) in BUILTIN_CELLS {
        let cell = Cell::resolve(name).unwrap();
        let c = &cell.config;
        let mut ws = Workspace::new(&cell.robot);
        let mut data = Data::new(&cell.robot);
        // Each view pose: inside the limits, and its TCP pose is an IK solution.
        for q in &cell.view_configurations {
            assert!(cell.robot.within_limits(q), "{name}");
            let tcp = forward_kinematics(&cell.robot, &mut data, q)
                .unwrap()
                .to_pose();
            let r = solve_ik(
                &cell.robot,
                &mut ws,
                &tcp,
                &cell.robot.mid_configuration(),
                &IkSettings::default(),
            )
            .unwrap();
            assert!(r.success(), "{name}: view pose not reachable by IK");
        }
        // The bin: straight-down grasps near its inner corners and centre, and their approach points.
        let b = &c.bin;
        for (sx, sy) in [
            (0.0, 0.0),
            (1.0, 1.0),
            (1.0, -1.0),
            (-1.0, 1.0),
            (-1.0, -1.0),
        ] {
            for z in [0.01, 0.01 + c.motion.approach_distance] {
                let target = cell.top_down_pose_in_bin(
                    sx * (0.5 * b.inner_size[0] - 0.02),
                    sy * (0.5 * b.inner_size[1] - 0.02),
                    z,
                );
                let r = solve_ik(
                    &cell.robot,
                    &mut ws,
                    &target,
                    &cell.view_configurations[0],
                    &IkSettings::default(),
                )
                .unwrap();
                assert!(
                    r.success(),
                    "{name}: bin point ({sx}, {sy}, {z}) not reachable"
                );
                assert!(cell.robot.within_limits(&r.q));
            }
        }
        // The camera at the first view looks down into the bin, the floor within its depth range.
        let q = &cell.view_configurations[0];
        let base_T_cam = cell.base_T_cam(q).unwrap();
        let cam = c.camera.camera;
        let cam_T_bin = base_T_cam.inverse() * cell.base_T_bin();
        for (sx, sy) in [
            (0.0, 0.0),
            (1.0, 1.0),
            (1.0, -1.0),
            (-1.0, 1.0),
            (-1.0, -1.0),
        ] {
            let p = cam_T_bin
                * Point3::new(sx * 0.5 * b.inner_size[0], sy * 0.5 * b.inner_size[1], 0.0);
            let [u, v] = cam
                .project(&p.coords)
                .unwrap_or_else(|| panic!("{name}: bin behind the camera"));
            assert!(
                cam.contains(u, v),
                "{name}: bin point ({sx}, {sy}) at pixel ({u}, {v}) is outside the image"
            );
            assert!(
                p.z > c.camera.min_depth && p.z < c.camera.max_depth,
                "{name}: depth {}",
                p.z
            );
        }
        let optical = base_T_cam.rotation * Vector3::z();
        assert!(
            optical.dot(&cell.up_base()) < -0.9,
            "{name}: the camera does not look down"
        );
        // View poses given as TCP poses were solved by IK to that pose.
        for (v, q) in c.view_poses.iter().zip(&cell.view_configurations) {
            if let ViewPoseSpec::Tcp(target) = &v.pose {
                let reached = cell.base_T_tcp(q).unwrap();
                assert!((reached.translation.vector - target.translation.vector).norm() < 1e-6);
            }
        }
    }
}

#[test]
fn every_problem_is_reported_at_once_with_its_key_path() {
    let text = seed_text("panda_auto_parts")
        .replace("flange_T_tcp = {", "colour = \"red\"\nflange_T_tcp = {")
        .replace("fx = 615.0", "fx = \"wide\"")
        .replace(
            "world_T_bin = { position = [0.50, 0.0, 0.02], quaternion_xyzw = [0.0, 0.0, 0.0, 1.0] }",
            "world_T_bin = { position = [0.50, 0.0, 0.02], quaternion_xyzw = [0.0, 0.0, 0.1, 1.0] }",
        )
        .replace("estimator = \"keypoint_triples\"", "")
        .replace("least_squares = true", "least_squares = true\nransac = 3")
        .replace("max_linear_velocity = 0.05", "max_linear_velocity = 0.05\nmax_jerk = 1.0")
        .replace("name = \"boss\"", "name = \"boss\"\nradius = 0.01")
        .replace("inlier_threshold = 0.008", "inlier_threshold = \"small\"");
    let p = problems_of(&text);
    eprintln!("{p:#?}");
    let expect = [
        "tool.colour: unknown key",
        "camera.fx:",
        "bin.world_T_bin.quaternion_xyzw: quaternion has norm",
        "object.estimator: missing",
        "perception.triples.ransac: unknown key",
        "perception.triples.inlier_threshold:",
        "motion.near.max_jerk: unknown key",
        "object.keypoints[3].radius: unknown key",
    ];
    for e in expect {
        assert!(
            p.iter().any(|m| m.starts_with(e)),
            "missing '{e}' in {p:#?}"
        );
    }
    assert_eq!(p.len(), expect.len(), "{p:#?}");
}

#[test]
fn semantic_problems_are_reported_together() {
    let text = seed_text("denso_vs6556_usb_packs")
        .replace("radius = 0.10", "radius = -0.1")
        .replace(
            "min_mask_area_ratio = 0.95",
            "min_mask_area_ratio = 0.95\nmin_score = 2.0",
        )
        .replace("min_score = 0.6\n", "")
        .replace("diameter = 0.03", "diameter = 0.0")
        .replace("inner_size = [0.36, 0.30]", "inner_size = [0.36, -0.30]")
        .replace(
            "position = [0.0505, 0.0575, 0.0]",
            "position = [0.0505, 0.0575, 0.01]",
        )
        .replace("controller_rate_hz = 1000.0", "controller_rate_hz = 0.0");
    let p = problems_of(&text);
    eprintln!("{p:#?}");
    for e in [
        "review.radius",
        "perception.min_score",
        "tool.gripper.diameter",
        "bin.inner_size",
        "object.keypoints[2].position: planar models keep keypoints on the face plane",
        "motion.controller_rate_hz",
    ] {
        assert!(
            p.iter().any(|m| m.starts_with(e)),
            "missing '{e}' in {p:#?}"
        );
    }
}

#[test]
fn unknown_fields_and_bad_values_are_rejected() {
    let base = seed_text("aubo_i3_bobbins");
    let cases = [
        (base.replace("name = \"aubo_i3_bobbins\"", "name = \"aubo_i3_bobbins\"\nnmae = \"x\""), "nmae: unknown key"),
        (base.replace("[review]", "[reveiw]\nradius = 1.0\n[review]"), "reveiw: unknown key"),
        (base.replace("order = \"score_first\"", "order = \"random\""), "perception.order:"),
        (base.replace("builtin = \"aubo_i3\"", "builtin = \"ur5\""), "robot.builtin: unknown robot 'ur5'"),
        (
            base.replace(
                "flange_T_cam = { position = [0.0, -0.07, 0.02], quaternion_xyzw = [0.0, 0.0, 0.0, 1.0] }",
                "flange_T_cam = { position = [0.0, -0.07, 0.02], quaternion_xyzw = [0.0, 0.0, 0.0, 1.0] }\nbase_T_cam = { position = [0.0, 0.0, 1.0], quaternion_xyzw = [1.0, 0.0, 0.0, 0.0] }",
            ),
            "camera: give flange_T_cam (eye-in-hand) or base_T_cam (eye-to-hand), not both",
        ),
        (base.replace("type = \"parallel_jaw\"", "type = \"magnet\""), "tool.gripper:"),
        (base.replace("axis = [1.0, 0.0, 0.0]", "axis = [1.0, 0.0, 0.5]"), "object.symmetry.axis: must be a unit vector"),
        (base.replace("q = [0.1309, -0.132, 0.9813, 0.4576, 1.5708, -1.7017]", "q = [0.1, 0.2]\nbase_T_tcp = { position = [0.4, 0.0, 0.3], quaternion_xyzw = [1.0, 0.0, 0.0, 0.0] }"), "view_poses[0]: give q or base_T_tcp, not both"),
        (base.replace("[[view_poses]]", "[[view_posse]]"), "view_posse: unknown key"),
        (base.replace("[tool]\n", "[tool]\nflange_T_tcp = 3\n").replacen("flange_T_tcp = { position = [0.0, 0.0, 0.14], quaternion_xyzw = [0.0, 0.0, 0.0, 1.0] }\n", "", 1), "tool.flange_T_tcp:"),
        ("name = \"x\"\n[robot\n".to_string(), "TOML parse error"),
        (base.replace("fingertip_z = 0.007 }", "fingertip_z = 0.05 }"), "tool.gripper.fingertip_z: must be finite and shorter than the finger length"),
        (base.replace("fingertip_z = 0.007 }", "fingertip_z = 0.007, force = -3.0 }"), "tool.gripper.force: must be positive"),
        (base.replace("fingertip_z = 0.007 }", "fingertip_z = 0.007, open_width = 0.03 }"), "tool.gripper.open_width: must be in (0, max_opening = 0.022]"),
        (base.replace("max_motion_plans = 6\n", "max_motion_plans = 6\ndepth_point_tolerance = -0.001\n"), "collision.depth_point_tolerance: must be positive"),
        (base.replace("max_motion_plans = 6\n", "max_motion_plans = 6\nmin_depth_points = -1\n"), "collision.min_depth_points:"),
        (base.replace("lift_distance = 0.12\n", "lift_distance = 0.12\nlift = \"sideways\"\n"), "motion.lift:"),
    ];
    for (text, expected) in cases {
        let p = problems_of(&text);
        assert!(
            p.iter()
                .any(|m| m.starts_with(expected) || m.contains(expected)),
            "expected '{expected}' in {p:#?}"
        );
    }
    // Joint values of the wrong length or outside the limits fail when the cell is built.
    for (q, expected) in [
        ("q = [0.1, 0.2]", "view_poses[0].q: the robot has 6 joints"),
        (
            "q = [0.1309, -0.132, 0.9813, 0.4576, 1.5708, -3.5]",
            "view_poses[0].q[5]: joint",
        ),
    ] {
        let text = base.replace("q = [0.1309, -0.132, 0.9813, 0.4576, 1.5708, -1.7017]", q);
        let cfg = CellConfig::from_str_in(&text, "test", None).unwrap();
        match Cell::new(cfg) {
            Err(CellError::Build { problems, .. }) => assert!(
                problems.iter().any(|p| p.starts_with(expected)),
                "{problems:?}"
            ),
            other => panic!("expected a build error, got {other:?}"),
        }
    }
    // An unreachable TCP view pose.
    let text = base.replace(
        "q = [0.1309, -0.132, 0.9813, 0.4576, 1.5708, -1.7017]",
        "base_T_tcp = { position = [2.0, 0.0, 0.3], quaternion_xyzw = [1.0, 0.0, 0.0, 0.0] }",
    );
    match Cell::new(CellConfig::from_str_in(&text, "test", None).unwrap()) {
        Err(CellError::Build { problems, .. }) => {
            assert!(problems[0].contains("not reachable"), "{problems:?}")
        }
        other => panic!("expected a build error, got {other:?}"),
    }
}

#[test]
fn a_relative_urdf_path_is_taken_from_the_config_file() {
    let dir = std::env::temp_dir().join(format!("pickcell_cfg_{}", std::process::id()));
    std::fs::create_dir_all(dir.join("robots")).unwrap();
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/panda.urdf"),
        dir.join("robots/my_panda.urdf"),
    )
    .unwrap();
    let text = seed_text("panda_auto_parts").replace(
        "builtin = \"panda\"",
        "urdf = \"robots/my_panda.urdf\"\nbase = \"panda_link0\"\ntip = \"panda_link8\"",
    );
    let path = dir.join("cell.toml");
    std::fs::write(&path, &text).unwrap();
    let cfg = CellConfig::load(&path).unwrap();
    let cell = Cell::new(cfg).unwrap();
    assert_eq!(cell.robot.dof(), 7);
    // From a directory where the relative path does not exist, the config names the file.
    std::fs::write(dir.join("robots").join("cell.toml"), &text).unwrap();
    let e = CellConfig::load(&dir.join("robots").join("cell.toml")).unwrap_err();
    assert!(
        e.problems
            .iter()
            .any(|p| p.starts_with("robot.urdf: file") && p.contains("does not exist")),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
