//! Grasp alternatives end to end through `plan_pick`, from synthetic perception: a grasp whose
//! fingers reach across a bin wall is turned into a clear one that plans; a neighbouring object
//! under a finger forces an alternative; margins hold; the `[collision]` and `[[obstacles]]`
//! config keys parse and their errors name their key paths.
#![allow(non_snake_case)]

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use pickcell::cell::{
    collision_scene, plan_pick, plan_settings, Cell, CellConfig, Gripper, PickMotion, PickPlan,
};
use pickcell::collision::AlternativeKind;
use pickcell::perception::synthetic::SyntheticSettings;
use pickcell::spatial::Pose;
use std::f64::consts::FRAC_PI_2;

/// Objects posed in the bin frame: (x, y, z, yaw about the bin's z).
fn in_bin(cell: &Cell, objects: &[(f64, f64, f64, f64)]) -> Vec<Pose> {
    objects
        .iter()
        .map(|&(x, y, z, yaw)| {
            cell.config.bin.world_T_bin
                * Pose::from_parts(
                    Translation3::new(x, y, z),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
                )
        })
        .collect()
}

/// Synthetic perception (seeded noise) of `world_T_objects` from the first view pose, with the
/// detection scores set so that object i ranks i-th in score-ordered cells, then `plan_pick`.
fn pick(cell: &Cell, world_T_objects: &[Pose], seed: u64) -> PickPlan {
    let scene = collision_scene(cell).unwrap();
    let q0 = cell.view_configurations[0].clone();
    let s = SyntheticSettings {
        seed,
        ..SyntheticSettings::default()
    };
    let mut cap = cell.synthetic_capture(&q0, world_T_objects, &s).unwrap();
    for d in &mut cap.input.objects {
        let id = d.id.unwrap_or(0) as f64;
        d.score = 0.99 - 0.05 * id;
    }
    let settings = plan_settings(cell).unwrap();
    let depth = cap.depth.as_ref().map(|d| (d, cap.depth_camera));
    plan_pick(cell, &scene, &cap.input, depth, &q0, &settings).unwrap()
}

fn seed_text(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/cell_configs/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn cell_from(text: &str) -> Cell {
    Cell::new(CellConfig::from_str_in(text, "test", None).unwrap()).unwrap()
}

fn problems_of(text: &str) -> Vec<String> {
    match CellConfig::from_str_in(text, "test", None) {
        Ok(_) => vec![],
        Err(e) => e.problems,
    }
}

/// The chosen motion's checks all keep their margins: every trajectory run, the grasp pose and
/// every sweep.
fn assert_margins_kept(p: &PickPlan, what: &str) {
    let c = p
        .collision
        .as_ref()
        .expect("a chosen motion has its collision check");
    assert!(c.clear, "{what}: {}", c.describe());
    for r in &c.runs {
        assert!(r.report.first_collision.is_none(), "{what}: {:?}", r.report);
        assert!(
            r.report.min_distance >= c.settings.margin,
            "{what}: {:?}",
            r.report.closest
        );
    }
    let g = c.grasp_pose.as_ref().expect("the grasp pose is checked");
    assert!(!g.collides && g.min_distance >= g.margin, "{what}: {g:?}");
    assert_eq!(c.sweeps.len() % 2, 0, "{what}: approach and retreat");
    assert!(c.sweeps.iter().any(|s| s.segment == "approach"));
    assert!(c.sweeps.iter().any(|s| s.segment == "retreat"));
    for s in &c.sweeps {
        assert!(
            !s.report.collides && s.report.min_distance >= s.report.margin,
            "{what}: {} {}: {:?}",
            s.segment,
            s.pairs,
            s.report
        );
    }
    assert!(c.min_distance.is_finite() && c.closest.is_some());
}

/// A bobbin lying along the +x wall of the AUBO box, its flanges 5 mm from the wall: fingers
/// closing across its axis reach across the wall.
fn bobbin_at_wall(cell: &Cell) -> Vec<Pose> {
    let x = 0.5 * cell.config.bin.inner_size[0] - 0.005 - 0.016;
    in_bin(cell, &[(x, 0.0, 0.016, FRAC_PI_2)])
}

/// The seed-000 cell with fingers that end at the TCP. The deployed ones reach 7 mm past it
/// (past the tube axis), and beside a bobbin this close to a wall only some detections (seed 0,
/// not 2) then leave a clear pose; the alternative search is tested with the short fingers,
/// whose every seed here has one.
fn aubo_with_short_fingers() -> String {
    let text = seed_text("aubo_i3_bobbins");
    assert!(text.contains("fingertip_z = 0.007 }"));
    text.replace("fingertip_z = 0.007 }", "fingertip_z = 0.0 }")
}

#[test]
fn a_grasp_with_the_fingers_across_a_wall_is_turned_into_a_clear_one_that_plans() {
    let cell = cell_from(&aubo_with_short_fingers());
    let objects = bobbin_at_wall(&cell);
    // Seeds whose detected approach puts the wall-side finger within the margin of the wall.
    for seed in [0, 2, 3] {
        let p = pick(&cell, &objects, seed);
        let first = &p.tried[0];
        assert_eq!(first.variant, "as_detected", "seed {seed}: {first:?}");
        assert_eq!(first.stage, "grasp_pose", "seed {seed}: {first:?}");
        assert!(
            first.reason.contains("bin.wall_x_plus") && first.reason.contains("gripper."),
            "seed {seed}: {first:?}"
        );
        let alts = &p.alternatives[0];
        let base = &alts.report.tried[0];
        assert_eq!(base.kind, AlternativeKind::Base);
        assert!(base.check.collides && base.check.min_distance < base.check.margin);
        assert_eq!(base.check.closest.as_ref().unwrap().b, "bin.wall_x_plus");
        let PickMotion::Grasp {
            candidate,
            alternative,
            plan,
            base_T_grasp,
            ..
        } = &p.motion
        else {
            panic!("seed {seed}: nothing planned: {:#?}", p.tried);
        };
        assert_eq!(*candidate, 0, "seed {seed}");
        let turned = |k: &AlternativeKind| {
            matches!(
                k,
                AlternativeKind::AxialRotation { .. } | AlternativeKind::Tilt { .. }
            )
        };
        let ok = match alternative {
            AlternativeKind::Flipped { of } => turned(of),
            k => turned(k),
        };
        assert!(ok, "seed {seed}: rotated or tilted, got {alternative:?}");
        assert!(plan.is_ok(), "seed {seed}");
        // The pose planned is the alternative that was used, and it is clear of the wall.
        let used = &alts.report.tried[alts.used.unwrap()];
        assert_eq!(&used.kind, alternative);
        let planned = cell.world_T_base * base_T_grasp;
        assert!((planned.translation.vector - used.world_T_grasp.translation.vector).norm() < 1e-9);
        assert!(
            used.clear && used.check.min_distance >= used.check.margin,
            "{used:?}"
        );
        // The grasp point stays on the bobbin axis: the fingers still close on the tube.
        let detected = p.grasps.candidates[0].base_T_grasp.translation.vector;
        assert!((base_T_grasp.translation.vector - detected).norm() < 1e-9);
        // Everything tried before it was rejected with a reason.
        assert!(p.tried.iter().all(|t| !t.reason.is_empty()));
        assert_margins_kept(&p, &format!("seed {seed}"));
    }
}

#[test]
fn larger_margins_are_respected_by_the_alternatives() {
    let text = aubo_with_short_fingers();
    assert!(text.contains("\nmargin = 0.005\n"));
    let cell = cell_from(&text);
    let objects = bobbin_at_wall(&cell);
    let p5 = pick(&cell, &objects, 2);
    assert!(p5.ok());
    let rejected = |p: &PickPlan| p.tried.iter().filter(|t| t.stage == "grasp_pose").count();
    let mut previous = rejected(&p5);
    for margin in [0.008, 0.012] {
        let cell =
            cell_from(&text.replace("\nmargin = 0.005\n", &format!("\nmargin = {margin}\n")));
        assert_eq!(cell.config.collision.margin, margin);
        let p = pick(&cell, &objects, 2);
        // Every pose rejected against a wall was closer than this margin; every clear one is not.
        for t in &p.alternatives[0].report.tried {
            let pair = t.check.closest.as_ref().unwrap();
            if !t.clear && pair.b.starts_with("bin.wall") {
                assert!(
                    t.check.min_distance < margin && t.check.margin == margin,
                    "{t:?}"
                );
            }
            if t.clear {
                assert!(t.check.min_distance >= t.check.margin, "{t:?}");
            }
        }
        if p.ok() {
            assert_margins_kept(&p, &format!("margin {margin}"));
            assert_eq!(p.collision.as_ref().unwrap().margin, margin);
        } else {
            assert!(p.tried.iter().all(|t| !t.reason.is_empty()));
        }
        // A wider margin never rejects fewer poses before any motion is planned.
        let n = rejected(&p);
        assert!(
            n >= previous,
            "margin {margin}: {n} rejected, {previous} before"
        );
        previous = n;
    }
    assert!(previous > rejected(&p5), "{previous} vs {}", rejected(&p5));
}

/// The Panda cell with the hand opened to its full 80 mm before a grasp (the seed config opens
/// it to 50 mm, which keeps the fingers off neighbouring pins in these scenes).
fn panda_fully_open() -> Cell {
    let mut cell = Cell::resolve("panda_auto_parts").unwrap();
    if let Gripper::ParallelJaw {
        open_width,
        max_opening,
        ..
    } = &mut cell.config.tool.gripper
    {
        *open_width = Some(*max_opening);
    }
    cell
}

#[test]
fn a_neighbour_under_a_finger_forces_another_grasp() {
    // Panda cell, hand fully open: cover 0 with its left pin under the camera (so pin_left is
    // its grasp); cover 1 beside it, turned 90°, its front pin where cover 0's left finger would
    // go.
    let cell = panda_fully_open();
    let alone = in_bin(&cell, &[(0.055, -0.025, 0.006, 0.0)]);
    let both = in_bin(
        &cell,
        &[(0.055, -0.025, 0.006, 0.0), (-0.076, 0.0, 0.006, FRAC_PI_2)],
    );
    let p = pick(&cell, &alone, 1);
    assert_eq!(p.grasps.candidates[0].grasp_name, "pin_left");
    assert!(
        matches!(
            &p.motion,
            PickMotion::Grasp {
                alternative: AlternativeKind::Base,
                ..
            }
        ),
        "alone, the detected grasp plans: {:#?}",
        p.tried
    );

    let p = pick(&cell, &both, 1);
    let c = &p.grasps.candidates;
    assert_eq!((c[0].object_id, c[0].grasp_name.as_str()), (0, "pin_left"));
    let alts = &p.alternatives[0];
    assert!(alts.neighbours.iter().all(|n| n.starts_with("object_1.")));
    assert_eq!(alts.neighbours.len(), cell.config.object.shape.len());
    let base = &alts.report.tried[0];
    assert!(base.check.collides, "{base:?}");
    let pair = base.check.closest.as_ref().unwrap();
    assert!(pair.a.starts_with("gripper.finger"), "{pair:?}");
    assert_eq!(pair.b, "object_1.shape3", "cover 1's front pin: {pair:?}");
    assert_eq!(base.check.margin, cell.config.collision.neighbour_margin);
    assert_eq!(p.tried[0].stage, "grasp_pose");
    assert!(
        p.tried[0].reason.contains("object_1.shape3"),
        "{:?}",
        p.tried[0]
    );
    let PickMotion::Grasp {
        candidate,
        alternative,
        ..
    } = &p.motion
    else {
        panic!("nothing planned: {:#?}", p.tried);
    };
    assert_eq!(
        *candidate, 0,
        "an alternative of the same cover: {:#?}",
        p.tried
    );
    assert!(
        !matches!(alternative, AlternativeKind::Base | AlternativeKind::Flip),
        "{alternative:?}"
    );
    assert_margins_kept(&p, "neighbour");
    let check = p.collision.as_ref().unwrap();
    assert!(check.neighbours.iter().any(|n| n == "object_1.shape3"));
}

#[test]
fn alternatives_and_plans_are_deterministic() {
    let cell = Cell::resolve("aubo_i3_bobbins").unwrap();
    let objects = bobbin_at_wall(&cell);
    let a = pick(&cell, &objects, 2);
    let b = pick(&cell, &objects, 2);
    assert_eq!(
        serde_json::to_string(&a.alternatives).unwrap(),
        serde_json::to_string(&b.alternatives).unwrap()
    );
    assert_eq!(
        serde_json::to_string(&a.tried).unwrap(),
        serde_json::to_string(&b.tried).unwrap()
    );
}

#[test]
fn obstacles_collision_and_camera_body_keys_parse() {
    let aubo = Cell::resolve("aubo_i3_bobbins").unwrap();
    let c = &aubo.config;
    assert_eq!(c.obstacles.len(), 1);
    let table = &c.obstacles[0];
    assert_eq!(table.name, "table");
    assert_eq!(table.allowed_contacts, vec!["base_link".to_string()]);
    // The table top is the plane the base stands on and the box's underside.
    let top = table.world_T_obstacle.translation.z
        + match table.shape {
            pickcell::model::ShapeGeometry::Box { size } => 0.5 * size[2],
            _ => panic!("a box"),
        };
    assert!((top - aubo.world_T_base.translation.z).abs() < 1e-12);
    assert!((top - (c.bin.world_T_bin.translation.z - c.bin.floor_thickness)).abs() < 1e-12);
    assert_eq!(c.camera.body_size, Some([0.090, 0.025, 0.025]));
    assert!((c.collision.max_tilt - 30f64.to_radians()).abs() < 1e-4);
    let scene = collision_scene(&aubo).unwrap();
    assert!(scene.obstacles.names().contains(&"table"));
    assert!(!scene.above_floor.names().contains(&"bin.floor"));
    assert_eq!(scene.floor.names(), vec!["bin.floor"]);
    assert!(scene.camera.is_some());
    assert_eq!(
        scene.allowed_contacts,
        vec![("base_link".to_string(), "table".to_string())]
    );

    // Without [collision] and [[obstacles]] a config still parses, with the defaults.
    let bare = seed_text("panda_auto_parts");
    let start = bare.find("[[obstacles]]").unwrap();
    let end = bare.find("[[view_poses]]").unwrap();
    let bare = format!("{}{}", &bare[..start], &bare[end..]);
    let cfg = CellConfig::from_str_in(&bare, "test", None).unwrap();
    assert!(cfg.obstacles.is_empty());
    assert_eq!(
        cfg.collision,
        pickcell::cell::config::CollisionConfig::default()
    );
    // An eye-in-hand camera without body_size gets the D435 housing.
    assert_eq!(
        cfg.camera.body_size,
        Some(pickcell::cell::config::DEFAULT_CAMERA_BODY_SIZE)
    );

    // A fixed camera's housing is a static obstacle; the mount is in [[obstacles]].
    let denso = Cell::resolve("denso_vs6556_usb_packs").unwrap();
    let scene = collision_scene(&denso).unwrap();
    for n in ["camera.body", "camera_post", "camera_beam", "table"] {
        assert!(scene.obstacles.names().contains(&n), "{n}");
    }
    assert!(scene.camera.is_none());
    let mut cfg = denso.config.clone();
    cfg.camera.body_size = None;
    let scene = collision_scene(&Cell::new(cfg).unwrap()).unwrap();
    assert!(!scene.obstacles.names().contains(&"camera.body"));
}

#[test]
fn errors_of_the_new_keys_name_their_key_paths() {
    let text = seed_text("aubo_i3_bobbins")
        .replace("max_motion_plans = 6", "max_motion_plans = 6\nmax_tries = 3")
        .replace("tilt_step = 0.0873", "tilt_step = \"small\"")
        .replace("\nmargin = 0.005\n", "\nmargin = -0.005\n")
        .replace("max_tilt = 0.5236", "max_tilt = 1.6")
        .replace("body_size = [0.090, 0.025, 0.025]", "body_size = [0.090, 0.0, 0.025]")
        .replace("name = \"table\"", "name = \"table\"\ncolour = \"grey\"")
        + "\n[[obstacles]]\nworld_T_obstacle = { position = [0.0, 0.0, 0.0], quaternion_xyzw = [0.0, 0.0, 0.0, 1.0] }\ntype = \"cone\"\nradius = 0.1\n"
        + "\n[[obstacles]]\nname = \"bin.floor\"\ntype = \"sphere\"\nradius = 0.1\n";
    let p = problems_of(&text);
    eprintln!("{p:#?}");
    // Parse errors come first (the semantic checks run on a config that parsed).
    for e in [
        "collision.max_tries: unknown key",
        "collision.tilt_step:",
        "obstacles[0].colour: unknown key",
        "obstacles[1].name: missing",
        "obstacles[1]: unknown variant `cone`",
        "obstacles[2].world_T_obstacle: missing",
    ] {
        assert!(
            p.iter().any(|m| m.starts_with(e)),
            "missing '{e}' in {p:#?}"
        );
    }
    assert_eq!(p.len(), 6, "{p:#?}");

    let text = seed_text("aubo_i3_bobbins")
        .replace("\nmargin = 0.005\n", "\nmargin = -0.005\n")
        .replace("max_tilt = 0.5236", "max_tilt = 1.6")
        .replace("max_motion_plans = 6", "max_motion_plans = 0")
        .replace("body_size = [0.090, 0.025, 0.025]", "body_size = [0.090, 0.0, 0.025]")
        .replace("size = [1.0, 0.8, 0.04]", "size = [1.0, -0.8, 0.04]")
        + "\n[[obstacles]]\nname = \"bin.floor\"\nworld_T_obstacle = { position = [0.0, 0.0, 0.0], quaternion_xyzw = [0.0, 0.0, 0.0, 1.0] }\ntype = \"sphere\"\nradius = 0.1\n"
        + "\n[[obstacles]]\nname = \"table\"\nworld_T_obstacle = { position = [0.0, 0.0, 0.0], quaternion_xyzw = [0.0, 0.0, 0.0, 1.0] }\ntype = \"cylinder\"\nradius = 0.1\nlength = 0.0\n";
    let p = problems_of(&text);
    eprintln!("{p:#?}");
    for e in [
        "collision.margin: must be positive",
        "collision.max_tilt: must be in [0, pi/2)",
        "collision.max_motion_plans: must be at least 1",
        "camera.body_size: sizes must be positive",
        "obstacles[0].size[1]: must be positive",
        "obstacles[1].name: 'bin.floor' is reserved",
        "obstacles[2].name: duplicate obstacle name 'table'",
        "obstacles[2].length: must be positive",
    ] {
        assert!(
            p.iter().any(|m| m.starts_with(e)),
            "missing '{e}' in {p:#?}"
        );
    }
    assert_eq!(p.len(), 8, "{p:#?}");

    // A contact with a body the robot does not have is caught when the scene is built.
    let text = seed_text("aubo_i3_bobbins").replace(
        "allowed_contacts = [\"base_link\"]",
        "allowed_contacts = [\"base_link\", \"pedestal\"]",
    );
    let err = collision_scene(&cell_from(&text))
        .err()
        .expect("an unknown body");
    let msg = err.to_string();
    assert!(
        msg.contains("obstacles[0].allowed_contacts[1]: no robot body 'pedestal'"),
        "{msg}"
    );
}

/// The ranked grasps of a noise-free synthetic view of `objects` from the first view pose.
fn grasps_seen(cell: &Cell, objects: &[Pose]) -> pickcell::perception::GraspReport {
    use pickcell::perception::{estimate_grasps, Capture};
    let q0 = &cell.view_configurations[0];
    let cap = cell
        .synthetic_capture(q0, objects, &SyntheticSettings::default())
        .unwrap();
    let depth = cap.depth.as_ref().map(|d| (d, cap.depth_camera));
    let capture = Capture::new(&cap.input, Some(&cell.robot), depth).unwrap();
    estimate_grasps(&cell.perception, &capture).unwrap()
}

#[test]
fn a_bobbin_no_grasp_reaches_is_nudged_away_from_its_wall() {
    use pickcell::cell::{plan_nudge, NudgeSettings};
    let cell = Cell::resolve("aubo_i3_bobbins").unwrap();
    let scene = collision_scene(&cell).unwrap();
    let settings = plan_settings(&cell).unwrap();
    let q0 = cell.view_configurations[0].clone();
    // Along the +x wall, flanges touching it: no finger fits between tube and wall.
    let x = 0.5 * cell.config.bin.inner_size[0] - 0.016;
    let objects = in_bin(&cell, &[(x, 0.0, 0.016, FRAC_PI_2)]);
    let cap = cell
        .synthetic_capture(&q0, &objects, &SyntheticSettings::default())
        .unwrap();
    let depth = cap.depth.as_ref().map(|d| (d, cap.depth_camera));
    let p = plan_pick(&cell, &scene, &cap.input, depth, &q0, &settings).unwrap();
    assert!(!p.ok(), "a grasp planned at the wall: {:?}", p.motion);
    let grasps = grasps_seen(&cell, &objects);
    let nudge = NudgeSettings::default();
    let n = plan_nudge(&cell, &scene, &grasps, &q0, &settings, &nudge)
        .unwrap()
        .unwrap_or_else(|r| panic!("no nudge: {r:?}"));
    assert!(n.plan.is_ok() && n.collision.clear);
    // Dragged towards −x of the bin (away from the +x wall), level.
    let d_bin = cell.base_T_bin().rotation.inverse() * n.direction;
    assert!(
        (d_bin - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-9,
        "{d_bin:?}"
    );
    // Pressing on the top of the tube (the keypoints' generatrix), 2 mm in.
    let top = cell.base_T_world() * objects[0] * nalgebra::Point3::new(0.0, 0.0, 0.009);
    assert!(
        (n.press_point - top.coords).norm() < 0.006,
        "press at {:?}, tube top at {:?}",
        n.press_point,
        top.coords
    );
    // In the middle of the bin nothing is nudged, and the reason says why.
    let middle = in_bin(&cell, &[(0.0, 0.0, 0.016, FRAC_PI_2)]);
    let grasps = grasps_seen(&cell, &middle);
    let reasons = plan_nudge(&cell, &scene, &grasps, &q0, &settings, &nudge)
        .unwrap()
        .unwrap_err();
    assert!(
        reasons.iter().any(|r| r.contains("from the nearest wall")),
        "{reasons:?}"
    );
}

#[test]
fn a_bobbin_locked_in_the_pile_is_nudged_away_from_its_neighbour() {
    use pickcell::cell::{plan_nudge, NudgeSettings};
    let cell = Cell::resolve("aubo_i3_bobbins").unwrap();
    let scene = collision_scene(&cell).unwrap();
    let settings = plan_settings(&cell).unwrap();
    let q0 = cell.view_configurations[0].clone();
    // Two parallel bobbins in the middle of the bin, 8 mm between their flanges.
    let objects = in_bin(
        &cell,
        &[
            (-0.02, 0.0, 0.016, FRAC_PI_2),
            (0.02, 0.0, 0.016, FRAC_PI_2),
        ],
    );
    let grasps = grasps_seen(&cell, &objects);
    let nudge = NudgeSettings::default();
    let n = plan_nudge(&cell, &scene, &grasps, &q0, &settings, &nudge)
        .unwrap()
        .unwrap_or_else(|r| panic!("no nudge: {r:?}"));
    assert_eq!(n.away_from, "neighbour");
    assert!(n.plan.is_ok() && n.collision.clear);
    // Level, along the bin's x, away from the other bobbin.
    let c = grasps
        .candidates
        .iter()
        .find(|c| c.object_id == n.object_id)
        .unwrap();
    let centre_bin = cell.base_T_bin().rotation.inverse()
        * (c.base_T_object.translation.vector - cell.base_T_bin().translation.vector);
    let d_bin = cell.base_T_bin().rotation.inverse() * n.direction;
    assert!(d_bin.z.abs() < 1e-9 && d_bin.x.abs() > 0.99, "{d_bin:?}");
    assert!(d_bin.x * centre_bin.x > 0.0, "{d_bin:?} at {centre_bin:?}");
    // Farther apart than the nudge reaches, neither is nudged, and the reason says why.
    let apart = NudgeSettings {
        max_neighbour_distance: 0.03,
        ..nudge
    };
    let reasons = plan_nudge(&cell, &scene, &grasps, &q0, &settings, &apart)
        .unwrap()
        .unwrap_err();
    assert!(
        reasons
            .iter()
            .any(|r| r.contains("nearest neighbour") && r.contains("(nudges within 30 mm)")),
        "{reasons:?}"
    );
}

#[test]
fn a_neighbour_the_detector_missed_is_seen_in_the_depth_and_avoided() {
    // The scene of `a_neighbour_under_a_finger_forces_another_grasp`, but the detector reports
    // only cover 0: cover 1's front pin, where cover 0's left finger would go, is in the depth
    // image only.
    let cell = panda_fully_open();
    let both = in_bin(
        &cell,
        &[(0.055, -0.025, 0.006, 0.0), (-0.076, 0.0, 0.006, FRAC_PI_2)],
    );
    let plan_with = |cell: &Cell| {
        let scene = collision_scene(cell).unwrap();
        let q0 = cell.view_configurations[0].clone();
        let s = SyntheticSettings {
            seed: 1,
            ..SyntheticSettings::default()
        };
        let mut cap = cell.synthetic_capture(&q0, &both, &s).unwrap();
        cap.input.objects.retain(|d| d.id == Some(0));
        let settings = plan_settings(cell).unwrap();
        let depth = cap.depth.as_ref().map(|d| (d, cap.depth_camera));
        plan_pick(cell, &scene, &cap.input, depth, &q0, &settings).unwrap()
    };
    let p = plan_with(&cell);
    assert_eq!(p.grasps.candidates.len(), 1);
    assert_eq!(p.grasps.candidates[0].grasp_name, "pin_left");
    assert!(p.alternatives[0].neighbours.is_empty());
    let deferred: Vec<_> = p
        .tried
        .iter()
        .filter(|t| t.stage == "depth_points")
        .collect();
    assert!(
        deferred
            .iter()
            .any(|t| t.variant == "as_detected" && t.reason.contains("gripper.finger")),
        "{:#?}",
        p.tried
    );
    let PickMotion::Grasp { alternative, .. } = &p.motion else {
        panic!("nothing planned: {:#?}", p.tried);
    };
    assert!(
        !matches!(alternative, AlternativeKind::Base | AlternativeKind::Flip),
        "{alternative:?}"
    );

    // Without the depth check the detected grasp plans, its finger into the unseen pin.
    let mut blind = cell.clone();
    blind.config.collision.min_depth_points = 0;
    let p = plan_with(&blind);
    assert!(p.tried.iter().all(|t| t.stage != "depth_points"));
    assert!(
        matches!(
            &p.motion,
            PickMotion::Grasp {
                alternative: AlternativeKind::Base,
                ..
            }
        ),
        "{:#?}",
        p.tried
    );
}
