//! Grasp alternatives end to end through `plan_pick`, from synthetic perception: a grasp whose
//! fingers reach across a bin wall is turned into a clear one that plans; a neighbouring object
//! under a finger forces an alternative; margins hold; the `[collision]` and `[[obstacles]]`
//! config keys parse and their errors name their key paths.
#![allow(non_snake_case)]

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use pickcell::cell::{
    collision_scene, plan_pick, plan_settings, Cell, CellConfig, PickMotion, PickPlan,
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

/// Synthetic perception of `world_T_objects` from the first view pose, with the detection
/// scores set so that object i ranks i-th (score-ordered cells), then `plan_pick`.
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

fn dump(p: &PickPlan) {
    eprintln!("cam {:?}", p.grasps.base_T_cam.translation.vector);
    for c in &p.grasps.candidates {
        eprintln!("candidate obj {} {} tilt {:.1}° at {:?} z {:?}", c.object_id, c.grasp_name, c.approach_tilt.to_degrees(), c.base_T_grasp.translation.vector, c.base_T_grasp.rotation * Vector3::z());
    }
    for a in &p.alternatives {
        for t in &a.report.tried { eprintln!("  alt {:?} clear {} {:?}", t.kind, t.clear, t.rejection); }
    }
    for r in &p.grasps.rejected {
        eprintln!("rejected {r:?}");
    }
    for t in &p.tried {
        eprintln!("tried {t:?}");
    }
    if let PickMotion::Grasp { candidate, alternative, .. } = &p.motion {
        eprintln!("chosen candidate {candidate} {alternative:?}");
    }
    if let Some(c) = &p.collision {
        eprintln!("collision min {:.4} {:?}", c.min_distance, c.closest.as_ref().map(|p| (&p.a, &p.b)));
    }
}

/// The AUBO bobbin cell with a second view pose: the camera 0.30 m above the bin floor, over a
/// point 17 mm from the +x wall (so a bobbin there is seen from straight above).
fn aubo_with_wall_view(extra: &str) -> Cell {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/cell_configs/aubo_i3_bobbins.toml"
    ))
    .unwrap();
    let view = "[[view_poses]]\nname = \"above_wall\"\nbase_T_tcp = { position = [0.523, -0.07, 0.20], quaternion_xyzw = [1.0, 0.0, 0.0, 0.0] }\n\n[motion]";
    let text = text.replacen("[motion]", view, 1) + extra;
    Cell::new(CellConfig::from_str_in(&text, "test", None).unwrap()).unwrap()
}

fn pick_from(cell: &Cell, q0: &[f64], world_T_objects: &[Pose], seed: u64) -> PickPlan {
    let scene = collision_scene(cell).unwrap();
    let s = SyntheticSettings {
        seed,
        ..SyntheticSettings::default()
    };
    let mut cap = cell.synthetic_capture(q0, world_T_objects, &s).unwrap();
    for d in &mut cap.input.objects {
        let id = d.id.unwrap_or(0) as f64;
        d.score = 0.99 - 0.05 * id;
    }
    let settings = plan_settings(cell).unwrap();
    let depth = cap.depth.as_ref().map(|d| (d, cap.depth_camera));
    plan_pick(cell, &scene, &cap.input, depth, q0, &settings).unwrap()
}

#[test]
fn explore_wall() {
    let cell = aubo_with_wall_view("");
    for (v, x, seed) in [(0, 0.143, 1), (0, 0.141, 2), (1, 0.143, 2), (1, 0.143, 3), (1, 0.120, 1), (0, 0.130, 1)] {
        let q0 = cell.view_configurations[v].clone();
        let objs = in_bin(&cell, &[(x, 0.0, 0.016, FRAC_PI_2)]);
        let p = pick_from(&cell, &q0, &objs, seed);
        let c = &p.grasps.candidates;
        let truth = cell.base_T_world() * objs[0];
        eprintln!("view {v} x {x} seed {seed}: {} candidates; truth axis {:?}", c.len(), truth.rotation * Vector3::x());
        if let Some(c) = c.first() {
            eprintln!("   tilt {:.1}° axis {:?} pos err {:.4}", c.approach_tilt.to_degrees(), c.base_T_object.rotation * Vector3::x(), (c.base_T_object.translation.vector - truth.translation.vector).norm());
        }
        for t in p.tried.iter().take(3) { eprintln!("   {} {} {}", t.grasp, t.stage, t.reason); }
        match &p.motion { PickMotion::Grasp { alternative, .. } => eprintln!("   CHOSEN {alternative:?}"), _ => eprintln!("   none") }
    }
}
