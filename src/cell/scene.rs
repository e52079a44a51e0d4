//! The cell's collision scene: the bin, the config's static obstacles, the tool, the camera body
//! and the arm, built from the config for the checks of `collision`; and the checks of one
//! planned motion (whole trajectory, grasp pose, approach and retreat sweeps).

use super::config::CollisionConfig;
use super::{Cell, CellError, Gripper};
use crate::collision::{
    check_held, check_tool_pose_grouped, sweep_tool, Bin, CameraBody, ClearanceGroup,
    CollisionData, CollisionError, DistanceReport, HeldCheckReport, HeldCheckSettings,
    NamedPrimitive, ObstacleSet, PairReport, ParallelGripper, Primitive, RobotGeometry,
    SelfCollisionSettings, SuctionCup, SweepReport, SweepSettings, ToolGeometry, ToolShapes,
    TrajectoryReport,
};
use crate::perception::{CameraMount, GraspReport};
use crate::spatial::Pose;
use crate::trajectory::GraspPlan;
use nalgebra::{Translation3, UnitQuaternion};

pub struct CellScene {
    /// Everything static, world frame: the bin, the config's `[[obstacles]]` and the housing of a
    /// fixed camera when its size is given. The whole-trajectory check runs against this.
    pub obstacles: ObstacleSet,
    /// `obstacles` without the bin floor: the tool at and near the grasp keeps the full margin
    /// from these.
    pub above_floor: ObstacleSet,
    /// The bin floor alone: the object lies on it, so the tool keeps only
    /// `settings.floor_contact_margin` from it near the grasp.
    pub floor: ObstacleSet,
    pub tool_geometry: ToolGeometry,
    /// The tool, open.
    pub tool: ToolShapes,
    /// An eye-in-hand camera's housing as a part rigid with the TCP (for grasp-pose checks and
    /// sweeps); `None` for a fixed camera.
    pub camera: Option<ToolShapes>,
    pub robot: RobotGeometry,
    /// Name of the tool's body in `robot` ("gripper" or "suction").
    pub tool_body: &'static str,
    /// (robot body, obstacle) pairs that may touch anywhere (the obstacles' `allowed_contacts`).
    pub allowed_contacts: Vec<(String, String)>,
    /// Margins and the alternative search, from the config's `[collision]`.
    pub settings: CollisionConfig,
}

/// Tool geometry from the config's tool. The config gives the fingers (or the cup diameter)
/// only; the palm and the cup body are sized from them, as stated here, and a cup's stem reaches
/// back to the flange.
pub fn tool_geometry(tool: &crate::cell::config::ToolConfig) -> ToolGeometry {
    match tool.gripper {
        Gripper::ParallelJaw {
            max_opening,
            finger_size,
            fingertip_z,
            open_width,
            ..
        } => {
            // Config: [across the closing direction, thickness along it, length]; collision:
            // [thickness along x, width along y, length along z].
            let [across, thickness, length] = finger_size;
            ToolGeometry::ParallelGripper(ParallelGripper {
                // The fingers never open wider than the width the cell commands.
                max_opening: open_width.unwrap_or(max_opening),
                finger_size: [thickness, across, length],
                // A palm as wide as the open fingers and 30 mm deep.
                palm_size: [max_opening + 2.0 * thickness, across, 0.030],
                fingertip_z,
            })
        }
        Gripper::Suction { diameter } => ToolGeometry::SuctionCup(SuctionCup {
            cup_diameter: diameter,
            cup_length: 0.015,
            stem_diameter: 0.5 * diameter,
            // From the cup to the flange (the TCP's distance along its axis), at least 50 mm.
            stem_length: (tool.flange_T_tcp.translation.vector.norm() - 0.015).max(0.050),
            // As the sim's default cup (`sim::SuctionSpec::new`).
            bellows_stroke: 0.005,
        }),
    }
}

/// A primitive of the config (object shapes, obstacles) as a collision primitive.
fn primitive(what: &str, g: &crate::model::ShapeGeometry) -> Result<Primitive, CollisionError> {
    Primitive::from_link_geometry(what, g)
}

pub fn collision_scene(cell: &Cell) -> Result<CellScene, CellError> {
    let fail = |problems: Vec<String>| CellError::Build {
        cell: cell.config.name.clone(),
        problems,
    };
    let build = |e: CollisionError| fail(vec![format!("collision scene: {e}")]);
    let c = &cell.config;
    let b = &c.bin;
    let bin = Bin {
        world_T_bin: b.world_T_bin,
        inner_size: b.inner_size,
        wall_thickness: b.wall_thickness,
        wall_height: b.height,
        floor_thickness: b.floor_thickness,
    };
    let mut statics = bin.parts().map_err(build)?;
    let floor_index = statics
        .iter()
        .position(|p| p.name == "bin.floor")
        .ok_or_else(|| fail(vec!["collision scene: the bin has no floor".into()]))?;
    let floor_part = statics.remove(floor_index);
    for (i, o) in c.obstacles.iter().enumerate() {
        let prim = primitive(&format!("obstacles[{i}] '{}'", o.name), &o.shape).map_err(build)?;
        statics.push(NamedPrimitive::new(&o.name, o.world_T_obstacle, prim));
    }
    let mut in_hand = None;
    match (c.camera.mount, c.camera.body_size) {
        (CameraMount::EyeInHand { flange_T_cam }, Some(size)) => {
            in_hand = Some(CameraBody::behind_lens(flange_T_cam, size));
        }
        (CameraMount::EyeToHand { base_T_cam }, Some(size)) => {
            // A fixed camera's housing is a static obstacle, placed as behind_lens places it.
            let cam_T_body = Pose::from_parts(
                Translation3::new(0.0, 0.0, -0.5 * size[2]),
                UnitQuaternion::identity(),
            );
            statics.push(NamedPrimitive::new(
                "camera.body",
                cell.world_T_base * base_T_cam * cam_T_body,
                Primitive::Box { size },
            ));
        }
        (_, None) => {}
    }
    let above_floor = ObstacleSet::from_primitives(&statics).map_err(build)?;
    let floor = ObstacleSet::from_primitives(std::slice::from_ref(&floor_part)).map_err(build)?;
    statics.push(floor_part);
    let obstacles = ObstacleSet::from_primitives(&statics).map_err(build)?;

    let tool_geometry = tool_geometry(&c.tool);
    let tool = ToolShapes::new(&tool_geometry, None).map_err(build)?;
    let camera = match &in_hand {
        Some(body) => Some(
            ToolShapes::from_parts(&[])
                .and_then(|t| t.with_camera(body, &c.tool.flange_T_tcp))
                .map_err(build)?,
        ),
        None => None,
    };
    let robot = RobotGeometry::new(
        &cell.robot,
        Some(&tool),
        in_hand.as_ref(),
        &SelfCollisionSettings {
            contact_tolerance: c.collision.self_margin,
            ..SelfCollisionSettings::default()
        },
    )
    .map_err(build)?;
    let bodies = robot.body_names();
    let mut allowed_contacts = Vec::new();
    let mut problems = Vec::new();
    for (i, o) in c.obstacles.iter().enumerate() {
        for (k, body) in o.allowed_contacts.iter().enumerate() {
            if bodies.contains(&body.as_str()) {
                allowed_contacts.push((body.clone(), o.name.clone()));
            } else {
                problems.push(format!(
                    "obstacles[{i}].allowed_contacts[{k}]: no robot body '{body}' (bodies: {})",
                    bodies.join(", ")
                ));
            }
        }
    }
    if !problems.is_empty() {
        return Err(fail(problems));
    }
    Ok(CellScene {
        obstacles,
        above_floor,
        floor,
        tool_body: tool_geometry.name(),
        tool_geometry,
        tool,
        camera,
        robot,
        allowed_contacts,
        settings: c.collision,
    })
}

/// The approximate shapes (the object model's primitives at the estimated pose, world frame) of
/// every candidate object except `target`, named `object_ID.shapeK`.
pub fn neighbour_shapes(
    cell: &Cell,
    grasps: &GraspReport,
    target: u64,
) -> Result<ObstacleSet, CellError> {
    let build = |e: CollisionError| CellError::Build {
        cell: cell.config.name.clone(),
        problems: vec![format!("neighbouring objects: {e}")],
    };
    let mut items = Vec::new();
    let mut seen = Vec::new();
    for c in &grasps.candidates {
        if c.object_id == target || seen.contains(&c.object_id) {
            continue;
        }
        seen.push(c.object_id);
        items.extend(object_primitives(cell, c).map_err(build)?);
    }
    ObstacleSet::from_primitives(&items).map_err(build)
}

/// A candidate's object: the model's primitives at its estimated pose (world frame), named
/// `object_ID.shapeK`.
pub fn object_primitives(
    cell: &Cell,
    c: &crate::perception::GraspCandidate,
) -> Result<Vec<NamedPrimitive>, CollisionError> {
    let world_T_object = cell.world_T_base * c.base_T_object;
    let mut items = Vec::new();
    for (k, s) in cell.config.object.shape.iter().enumerate() {
        let name = format!("object_{}.shape{k}", c.object_id);
        let prim = primitive(&name, &s.geometry)?;
        items.push(NamedPrimitive::new(
            name,
            world_T_object * s.object_T_shape,
            prim,
        ));
    }
    Ok(items)
}

/// The object the tool holds after the grip: its estimated shape rigid with the TCP.
#[derive(Debug, Clone)]
pub struct HeldObject {
    pub object_id: u64,
    /// The model's primitives in the TCP frame.
    pub shapes: ToolShapes,
    /// The TCP at the grasp (world frame): each pair's required clearance is measured there.
    pub world_T_tcp_grasp: Pose,
}

/// The candidate's object as gripped at `base_T_grasp` (the TCP pose of the grasp planned;
/// [`HeldObject::gripped_at`] moves the grip to where the arm really closed).
pub fn held_object(
    cell: &Cell,
    c: &crate::perception::GraspCandidate,
    base_T_grasp: &Pose,
) -> Result<HeldObject, CellError> {
    let build = |e: CollisionError| CellError::Build {
        cell: cell.config.name.clone(),
        problems: vec![format!("held object: {e}")],
    };
    let world_T_tcp = cell.world_T_base * base_T_grasp;
    let tcp_T_world = world_T_tcp.inverse();
    let parts: Vec<NamedPrimitive> = object_primitives(cell, c)
        .map_err(build)?
        .into_iter()
        .map(|p| NamedPrimitive::new(p.name, tcp_T_world * p.pose, p.primitive))
        .collect();
    Ok(HeldObject {
        object_id: c.object_id,
        shapes: ToolShapes::from_parts(&parts).map_err(build)?,
        world_T_tcp_grasp: world_T_tcp,
    })
}

impl HeldObject {
    /// The same object gripped with the TCP at `world_T_tcp` (the reached grasp sample: the
    /// clearances at the grasp are then measured where the tracked motion starts).
    pub fn gripped_at(&self, world_T_tcp: Pose) -> HeldObject {
        HeldObject {
            world_T_tcp_grasp: world_T_tcp,
            ..self.clone()
        }
    }
}

/// One check of the held object along part of a motion.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HeldSegmentCheck {
    /// The phases covered, e.g. ["lift"], ["to_view"], ["to_place"].
    pub phases: Vec<&'static str>,
    /// "static obstacles" or "neighbours".
    pub against: &'static str,
    pub report: HeldCheckReport,
}

/// Checks `held` along the samples `range` of `trajectory` against `obstacles`.
fn check_held_samples(
    cell: &Cell,
    held: &HeldObject,
    trajectory: &crate::trajectory::Trajectory,
    range: std::ops::Range<usize>,
    obstacles: &ObstacleSet,
    against: &'static str,
    margin: f64,
) -> Result<HeldSegmentCheck, CellError> {
    let poses: Vec<(f64, Pose)> = range
        .clone()
        .map(|k| (trajectory.t[k], cell.world_T_base * trajectory.reached[k]))
        .collect();
    let report = check_held(
        &held.shapes,
        &held.world_T_tcp_grasp,
        &poses,
        &[obstacles],
        &HeldCheckSettings {
            margin,
            ..HeldCheckSettings::default()
        },
    )
    .map_err(|e| CellError::Build {
        cell: cell.config.name.clone(),
        problems: vec![format!("held object check: {e}")],
    })?;
    let mut phases: Vec<&'static str> = Vec::new();
    for p in &trajectory.phase[range] {
        if phases.last() != Some(&p.name()) {
            phases.push(p.name());
        }
    }
    Ok(HeldSegmentCheck {
        phases,
        against,
        report,
    })
}

/// The pair families of a grasp-pose check or sweep, each with its margin: the tool against the
/// walls and obstacles (`margin`) and the floor (`floor_contact_margin`), the camera housing
/// against everything static (`margin`), both against the neighbours (`neighbour_margin`).
pub fn clearance_groups<'a>(
    scene: &'a CellScene,
    neighbours: &'a ObstacleSet,
    sets: &'a GroupSets<'a>,
) -> Vec<ClearanceGroup<'a>> {
    let s = &scene.settings;
    let mut g = vec![
        ClearanceGroup {
            label: "tool vs walls and obstacles",
            parts: &scene.tool,
            obstacles: &sets.above_floor,
            margin: s.margin,
        },
        ClearanceGroup {
            label: "tool vs bin floor",
            parts: &scene.tool,
            obstacles: &sets.floor,
            margin: s.floor_contact_margin,
        },
    ];
    if !neighbours.is_empty() {
        g.push(ClearanceGroup {
            label: "tool vs neighbours",
            parts: &scene.tool,
            obstacles: &sets.neighbours,
            margin: s.neighbour_margin,
        });
    }
    if let Some(cam) = &scene.camera {
        g.push(ClearanceGroup {
            label: "camera vs static obstacles",
            parts: cam,
            obstacles: &sets.all,
            margin: s.margin,
        });
        if !neighbours.is_empty() {
            g.push(ClearanceGroup {
                label: "camera vs neighbours",
                parts: cam,
                obstacles: &sets.neighbours,
                margin: s.neighbour_margin,
            });
        }
    }
    g
}

/// The obstacle-set slices [`clearance_groups`] borrows (kept by the caller).
pub struct GroupSets<'a> {
    pub above_floor: [&'a ObstacleSet; 1],
    pub floor: [&'a ObstacleSet; 1],
    pub all: [&'a ObstacleSet; 1],
    pub neighbours: [&'a ObstacleSet; 1],
}

impl<'a> GroupSets<'a> {
    pub fn new(scene: &'a CellScene, neighbours: &'a ObstacleSet) -> GroupSets<'a> {
        GroupSets {
            above_floor: [&scene.above_floor],
            floor: [&scene.floor],
            all: [&scene.obstacles],
            neighbours: [neighbours],
        }
    }
}

/// Collision verdict of one planned motion.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MotionCollision {
    pub clear: bool,
    /// Margin against the static obstacles for the arm, camera and tool (m).
    pub margin: f64,
    /// All margins and the alternative search used.
    pub settings: CollisionConfig,
    /// Smallest distance found by any of the checks below (m), and its pair.
    pub min_distance: f64,
    pub closest: Option<PairReport>,
    /// The whole trajectory, per contiguous run of phases.
    pub runs: Vec<PhaseRunCheck>,
    /// The open tool (and an eye-in-hand camera) at the grasp pose: against the walls and
    /// obstacles with `margin`, the floor with `floor_contact_margin` (the object lies on it),
    /// the neighbours with `neighbour_margin`.
    pub grasp_pose: Option<DistanceReport>,
    /// The approach (approach point → grasp) and retreat (grasp → lift point) segments, swept
    /// continuously with the same pair families and margins as the grasp pose.
    pub sweeps: Vec<SegmentSweep>,
    /// Names of the neighbouring objects' shapes checked against.
    pub neighbours: Vec<String>,
    /// The held object along the motion after the grip (see [`crate::collision::held`]).
    pub held: Vec<HeldSegmentCheck>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct PhaseRunCheck {
    pub phases: Vec<&'static str>,
    /// Tool–floor contact allowed in this run (the last centimetres before and after the grasp).
    pub tool_floor_contact_allowed: bool,
    pub report: TrajectoryReport,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct SegmentSweep {
    /// "approach" or "retreat".
    pub segment: &'static str,
    /// Which parts against which obstacles (e.g. "tool vs bin floor").
    pub pairs: &'static str,
    pub report: SweepReport,
}

impl MotionCollision {
    /// "time t: a – b at d mm" of the first collision, for messages.
    pub fn describe(&self) -> String {
        if let Some(g) = &self.grasp_pose {
            if g.collides {
                if let Some(c) = &g.closest {
                    return format!(
                        "at the grasp pose: {} – {} at {:.1} mm (margin {:.1} mm)",
                        c.a,
                        c.b,
                        c.distance * 1e3,
                        g.margin * 1e3
                    );
                }
            }
        }
        for s in &self.sweeps {
            if s.report.collides {
                let r = &s.report;
                let pair = r.impact.as_ref().or(r.closest.as_ref());
                if let Some(p) = pair {
                    return format!(
                        "{} sweep at {:.0} % of the segment: {} – {} at {:.1} mm (margin {:.1} mm)",
                        s.segment,
                        100.0 * r.time_of_impact.or(r.closest_fraction).unwrap_or(0.0),
                        p.a,
                        p.b,
                        p.distance * 1e3,
                        r.margin * 1e3
                    );
                }
            }
        }
        for h in &self.held {
            if let Some(v) = &h.report.first_violation {
                return format!(
                    "held object at t = {:.3} s ({}): {} – {} at {:.1} mm (it lay {:.1} mm away at the grasp and must keep {:.1} mm)",
                    v.time,
                    h.phases.join(", "),
                    v.pair.a,
                    v.pair.b,
                    v.pair.distance * 1e3,
                    v.at_grasp * 1e3,
                    v.required * 1e3
                );
            }
        }
        for r in &self.runs {
            if let Some(e) = &r.report.first_collision {
                return format!(
                    "collision at t = {:.3} s: {} – {} at {:.1} mm",
                    e.time,
                    e.pair.a,
                    e.pair.b,
                    e.pair.distance * 1e3
                );
            }
        }
        "clear".into()
    }

    fn note(&mut self, d: f64, pair: Option<&PairReport>) {
        if d < self.min_distance {
            self.min_distance = d;
            self.closest = pair.cloned();
        }
    }
}

/// Checks a planned joint trajectory against the static obstacles (and itself). Phases
/// approach → grasp → lift may bring the tool to the bin floor, so tool–floor contact is allowed
/// there and the grasp pose itself is checked instead (with `floor_contact_margin` against the
/// floor, the full margin against everything else); everything else keeps the margin.
pub fn check_motion(
    cell: &Cell,
    scene: &CellScene,
    trajectory: &crate::trajectory::Trajectory,
    base_T_grasp: Option<&Pose>,
) -> Result<MotionCollision, CellError> {
    let none = ObstacleSet::new();
    check_motion_with(cell, scene, trajectory, base_T_grasp, &none)
}

/// [`check_motion`] of a grasp plan, plus the neighbouring objects at the grasp pose, the
/// approach and retreat segments swept continuously, and the held object after the grip: along
/// the lift against the static obstacles and the neighbours, then against the static obstacles.
pub fn check_grasp_motion(
    cell: &Cell,
    scene: &CellScene,
    plan: &GraspPlan,
    neighbours: &ObstacleSet,
    held: Option<&HeldObject>,
) -> Result<MotionCollision, CellError> {
    let build = |e: CollisionError| CellError::Build {
        cell: cell.config.name.clone(),
        problems: vec![format!("collision check: {e}")],
    };
    let path = &plan.path;
    let mut m = check_motion_with(
        cell,
        scene,
        &plan.result.samples,
        Some(&path.base_T_grasp),
        neighbours,
    )?;
    let w = &cell.world_T_base;
    let sets = GroupSets::new(scene, neighbours);
    let groups = clearance_groups(scene, neighbours, &sets);
    let grasp = w * path.base_T_grasp;
    for (segment, from, to) in [
        ("approach", w * path.base_T_approach, grasp),
        ("retreat", grasp, w * path.base_T_lift),
    ] {
        if (from.translation.vector - to.translation.vector).norm() < 1e-12
            && from.rotation.angle_to(&to.rotation) < 1e-12
        {
            continue;
        }
        for g in &groups {
            let report = sweep_tool(
                g.parts,
                &from,
                &to,
                g.obstacles,
                &SweepSettings {
                    margin: g.margin,
                    ..SweepSettings::default()
                },
            )
            .map_err(build)?;
            m.note(report.min_distance, report.closest.as_ref());
            m.clear &= !report.collides;
            m.sweeps.push(SegmentSweep {
                segment,
                pairs: g.label,
                report,
            });
        }
    }
    if let Some(held) = held {
        check_held_after_grip(cell, scene, &plan.result.samples, neighbours, held, &mut m)?;
    }
    Ok(m)
}

/// The held object from the grasp (the last approach sample) on: the lift against the static
/// obstacles (margin) and the neighbours (contact only), the rest against the static obstacles.
fn check_held_after_grip(
    cell: &Cell,
    scene: &CellScene,
    traj: &crate::trajectory::Trajectory,
    neighbours: &ObstacleSet,
    held: &HeldObject,
    m: &mut MotionCollision,
) -> Result<(), CellError> {
    use crate::trajectory::Phase;
    let n = traj.len();
    let Some(grasp) = traj.grasp_sample() else {
        return Ok(());
    };
    let lift_end = (grasp..n)
        .find(|&k| traj.phase[k] != Phase::ApproachToGrasp && traj.phase[k] != Phase::Lift)
        .unwrap_or(n);
    let s = &scene.settings;
    let held = &held.gripped_at(cell.world_T_base * traj.reached[grasp]);
    let mut checks = vec![check_held_samples(
        cell,
        held,
        traj,
        grasp..lift_end,
        &scene.obstacles,
        "static obstacles",
        s.margin,
    )?];
    if !neighbours.is_empty() {
        checks.push(check_held_samples(
            cell,
            held,
            traj,
            grasp..lift_end,
            neighbours,
            "neighbours",
            // The object leaves the pile it lay in: what counts is dragging a neighbour along
            // (contact), not the gap the fingers needed on the way in.
            0.0,
        )?);
    }
    if lift_end < n {
        // From the last lift sample, so the motion between the two runs is covered.
        checks.push(check_held_samples(
            cell,
            held,
            traj,
            lift_end.saturating_sub(1)..n,
            &scene.obstacles,
            "static obstacles",
            s.margin,
        )?);
    }
    for c in checks {
        m.clear &= !c.report.collides;
        m.held.push(c);
    }
    Ok(())
}

/// [`check_motion`] of a motion made while holding `held` (the transfer to the place pose).
pub fn check_motion_holding(
    cell: &Cell,
    scene: &CellScene,
    trajectory: &crate::trajectory::Trajectory,
    held: &HeldObject,
) -> Result<MotionCollision, CellError> {
    let mut m = check_motion(cell, scene, trajectory, None)?;
    let c = check_held_samples(
        cell,
        held,
        trajectory,
        0..trajectory.len(),
        &scene.obstacles,
        "static obstacles",
        scene.settings.margin,
    )?;
    m.clear &= !c.report.collides;
    m.held.push(c);
    Ok(m)
}

fn check_motion_with(
    cell: &Cell,
    scene: &CellScene,
    trajectory: &crate::trajectory::Trajectory,
    base_T_grasp: Option<&Pose>,
    neighbours: &ObstacleSet,
) -> Result<MotionCollision, CellError> {
    use crate::collision::{check_trajectory, TrajectoryCheckSettings, TrajectoryStatus};
    use crate::trajectory::Phase;
    let build = |e: CollisionError| CellError::Build {
        cell: cell.config.name.clone(),
        problems: vec![format!("collision check: {e}")],
    };
    let cfg = &scene.settings;
    let n = trajectory.dof;
    let near = |p: Phase| matches!(p, Phase::ApproachToGrasp | Phase::Lift);
    let mut data = CollisionData::new(&cell.robot);
    let mut runs = Vec::new();
    let mut start = 0;
    let len = trajectory.t.len();
    while start < len {
        let is_near = near(trajectory.phase[start]);
        let mut end = start;
        while end < len && near(trajectory.phase[end]) == is_near {
            end += 1;
        }
        // Include the boundary sample of the next run so no motion between runs goes unchecked.
        let last = (end + 1).min(len);
        let samples: Vec<(f64, &[f64])> = (start..last)
            .map(|i| (trajectory.t[i], &trajectory.q[i * n..(i + 1) * n]))
            .collect();
        let mut settings = TrajectoryCheckSettings {
            margin: cfg.margin,
            self_collision_margin: cfg.self_margin,
            allowed_contacts: scene.allowed_contacts.clone(),
            ..TrajectoryCheckSettings::default()
        };
        if is_near {
            settings
                .allowed_contacts
                .push((scene.tool_body.to_string(), "bin.floor".to_string()));
        }
        let report = check_trajectory(
            &cell.robot,
            &scene.robot,
            &mut data,
            &cell.world_T_base,
            &samples,
            &[&scene.obstacles],
            &settings,
        )
        .map_err(build)?;
        let mut phases: Vec<&'static str> = Vec::new();
        for p in &trajectory.phase[start..end] {
            if phases.last() != Some(&p.name()) {
                phases.push(p.name());
            }
        }
        runs.push(PhaseRunCheck {
            phases,
            tool_floor_contact_allowed: is_near,
            report,
        });
        start = end;
    }
    let grasp_pose = match base_T_grasp {
        Some(g) => {
            let sets = GroupSets::new(scene, neighbours);
            let groups = clearance_groups(scene, neighbours, &sets);
            Some(check_tool_pose_grouped(&groups, &(cell.world_T_base * g)).map_err(build)?)
        }
        None => None,
    };
    let clear = runs
        .iter()
        .all(|r| r.report.status == TrajectoryStatus::Clear)
        && grasp_pose.as_ref().is_none_or(|g| !g.collides);
    let mut m = MotionCollision {
        clear,
        margin: cfg.margin,
        settings: *cfg,
        min_distance: f64::INFINITY,
        closest: None,
        runs: Vec::new(),
        grasp_pose,
        sweeps: Vec::new(),
        neighbours: neighbours.names().iter().map(|s| s.to_string()).collect(),
        held: Vec::new(),
    };
    for r in &runs {
        match &r.report.first_collision {
            Some(e) => m.note(e.pair.distance, Some(&e.pair)),
            None => m.note(r.report.min_distance, r.report.closest.as_ref()),
        }
    }
    if let Some(g) = &m.grasp_pose.clone() {
        m.note(g.min_distance, g.closest.as_ref());
    }
    m.runs = runs;
    Ok(m)
}
