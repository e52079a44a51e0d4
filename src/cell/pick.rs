//! One pick, planned: perception → ranked grasps → for each candidate object in rank order, its
//! grasp and the alternatives of `collision::alternatives` (other grasp frames, rotations about
//! the symmetry axis, the 180° flip, tilts away from the nearest wall), each checked cheaply at
//! the grasp pose first (open tool and camera against the bin, the obstacles and the neighbouring
//! objects), then planned and checked along the whole motion; the first that plans cleanly is
//! chosen (or the re-view circle). The same call serves `pickcell plan` and the simulated cell.

use super::scene::{
    check_grasp_motion, check_motion, clearance_groups, held_object, neighbour_shapes,
    object_primitives, CellScene, GroupSets, MotionCollision,
};
use super::{Cell, CellError};
use crate::collision::{
    points_in_swept_tool, rank_grasp_alternatives_grouped, AlternativeKind, AlternativeSettings,
    AlternativesReport, ApproachLimit, GraspOption, GraspSymmetry, ObstacleSet,
};
use crate::perception::CameraMount;
use crate::perception::{
    estimate_grasps, Capture, DepthImage, GraspCandidate, GraspReport, PerceptionInput,
    PinholeCamera, ReviewRequest, Symmetry,
};
use crate::spatial::Pose;
use crate::trajectory::{
    plan_grasp, plan_review_circle, tcp_T_cam_from_flange, AfterLift, CartesianLimits, GraspPlan,
    PlanSettings, ReviewArc, ReviewPlan,
};
use nalgebra::Vector3;

/// Planner settings from the cell's `[motion]` section (everything else at its defaults).
pub fn plan_settings(cell: &Cell) -> Result<PlanSettings, CellError> {
    let m = &cell.config.motion;
    let limits = |s: &super::SegmentLimits| CartesianLimits {
        linear_velocity: s.max_linear_velocity,
        linear_acceleration: s.max_linear_acceleration,
        angular_velocity: s.max_angular_velocity,
        angular_acceleration: s.max_angular_acceleration,
    };
    // The planner takes absolute times t_a (end of the far segment) and t_f = t_a + near.
    let t_f = match (m.far.duration, m.near.duration) {
        (Some(far), Some(near)) => Some(far + near),
        (None, Some(_)) => {
            return Err(CellError::Build {
                cell: cell.config.name.clone(),
                problems: vec![
                    "motion.near.duration: give motion.far.duration as well (the grasp time is t_a + near)"
                        .into(),
                ],
            })
        }
        (_, None) => None,
    };
    Ok(PlanSettings {
        approach_distance: m.approach_distance,
        lift_distance: m.lift_distance,
        lift_direction: match m.lift {
            crate::cell::config::LiftMode::Approach => None,
            crate::cell::config::LiftMode::Up => {
                // World up in base axes.
                let up = cell.base_T_world().rotation * nalgebra::Vector3::z();
                Some([up.x, up.y, up.z])
            }
        },
        far: limits(&m.far),
        near: limits(&m.near),
        t_a: m.far.duration,
        t_f,
        dt: 1.0 / m.controller_rate_hz,
        ..PlanSettings::default()
    })
}

/// An option the planner tried and did not use.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RejectedCandidate {
    pub object_id: u64,
    /// The grasp frame and the alternative, e.g. "pin_left (tilted 10° away from bin.wall_x_plus)".
    pub grasp: String,
    /// `as_detected`, `other_grasp`, `axial_rotation`, `flipped_180`, `tilted` (see
    /// [`AlternativeKind::variant`]), `review_circle`, or `alternatives` for the summary of
    /// options left unplanned.
    pub variant: &'static str,
    /// Where it failed: `grasp_pose` (the pose check before planning), `motion` (planning or
    /// tracking), `collision` (the planned motion), `not_planned` (the per-object limit of
    /// motion plans was reached).
    pub stage: &'static str,
    pub reason: String,
}

/// The alternatives searched for one candidate object.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ObjectAlternatives {
    pub object_id: u64,
    /// The grasp frame perception chose.
    pub grasp: String,
    /// Every pose checked, in order of cost (`chosen` there is the first clear pose), and what
    /// was not generated.
    #[serde(flatten)]
    pub report: AlternativesReport,
    /// Index into `tried` of the alternative whose motion was chosen.
    pub used: Option<usize>,
    /// Motions planned for this object.
    pub motion_plans: usize,
    /// The neighbouring objects' shapes the poses were checked against.
    pub neighbours: Vec<String>,
}

#[derive(Debug, Clone)]
pub enum PickMotion {
    /// `candidate` indexes `grasps.candidates`; `base_T_grasp` is the pose actually planned:
    /// the candidate's own or one of its alternatives (`alternative`, `variant` its short name).
    Grasp {
        candidate: usize,
        variant: &'static str,
        alternative: AlternativeKind,
        base_T_grasp: Pose,
        plan: Box<GraspPlan>,
        /// Depth points no model explains inside the open tool along the final approach: 0
        /// unless no alternative without them planned (then the fewest of those that did).
        unexplained_depth_points: usize,
    },
    Review {
        plan: Box<ReviewPlan>,
        /// Index into `grasps.review.views` of the view the arc flies to.
        view: usize,
    },
    /// No candidate planned (or none was found); see `tried` and `grasps.rejected`.
    None,
}

#[derive(Debug, Clone)]
pub struct PickPlan {
    pub grasps: GraspReport,
    pub motion: PickMotion,
    /// Options that failed, in the order tried.
    pub tried: Vec<RejectedCandidate>,
    /// The alternative search of every candidate object tried, in rank order.
    pub alternatives: Vec<ObjectAlternatives>,
    /// The last failed motion plan, kept so a caller can report why nothing planned.
    pub last_failure: Option<Box<GraspPlan>>,
    /// Collision check of the chosen motion (clear whenever a motion was chosen).
    pub collision: Option<MotionCollision>,
}

impl PickPlan {
    pub fn ok(&self) -> bool {
        !matches!(self.motion, PickMotion::None)
    }
}

/// The model's other grasp frames on the candidate's object (world frame), those approachable
/// within the perception's `max_approach_tilt`, nearest the camera first (perception's own
/// choice among grasps); the others are returned as notes.
fn other_grasps(
    cell: &Cell,
    grasps: &GraspReport,
    c: &GraspCandidate,
) -> (Vec<GraspOption>, Vec<String>) {
    let model = &cell.config.object;
    let down = -cell.up_base();
    let max_tilt = cell.perception.filters.max_approach_tilt;
    let cam = grasps.base_T_cam.translation.vector;
    let mut options: Vec<(f64, GraspOption)> = Vec::new();
    let mut notes = Vec::new();
    for (g, frame) in model.grasps.iter().enumerate() {
        if g == c.grasp_index {
            continue;
        }
        let base_T_grasp = c.base_T_object * frame.object_T_grasp;
        let tilt = (base_T_grasp.rotation * Vector3::z()).angle(&down);
        if tilt > max_tilt {
            notes.push(format!(
                "other grasp '{}': approaches {:.1}° from straight down, over perception.max_approach_tilt ({:.1}°)",
                frame.name,
                tilt.to_degrees(),
                max_tilt.to_degrees()
            ));
            continue;
        }
        options.push((
            (base_T_grasp.translation.vector - cam).norm(),
            GraspOption {
                name: frame.name.clone(),
                world_T_grasp: cell.world_T_base * base_T_grasp,
            },
        ));
    }
    options.sort_by(|a, b| a.0.total_cmp(&b.0));
    (options.into_iter().map(|(_, o)| o).collect(), notes)
}

/// The re-view motion chosen, and every view that did not plan.
struct PlannedReview {
    motion: PickMotion,
    tried: Vec<RejectedCandidate>,
    collision: Option<MotionCollision>,
}

/// Plans the arc to each of perception's re-view poses in order until one tracks and is clear;
/// the arc ends exactly at that pose (the one reported as the chosen view).
fn plan_review(
    cell: &Cell,
    scene: &CellScene,
    q0: &[f64],
    review: &ReviewRequest,
    settings: &PlanSettings,
) -> Result<PlannedReview, CellError> {
    let build = |problems: Vec<String>| CellError::Build {
        cell: cell.config.name.clone(),
        problems,
    };
    let CameraMount::EyeInHand { flange_T_cam } = cell.perception.mount else {
        return Err(build(vec![
            "a re-view request needs an eye-in-hand camera".into()
        ]));
    };
    let tcp_T_cam = tcp_T_cam_from_flange(&cell.robot, &flange_T_cam);
    let mut tried = Vec::new();
    for (i, view) in review.views.iter().enumerate() {
        let rejected = |stage: &'static str, reason: String| RejectedCandidate {
            object_id: review.object_id,
            grasp: format!("review_circle ({:+.1}°)", view.angle.to_degrees()),
            variant: "review_circle",
            stage,
            reason,
        };
        let arc = ReviewArc {
            centre: review.centre_base,
            axis: cell.up_base(),
            angle: view.angle,
            end: Some(view.base_T_cam),
        };
        let plan = match plan_review_circle(&cell.robot, q0, &tcp_T_cam, &arc, settings) {
            Ok(plan) => plan,
            Err(e) => {
                tried.push(rejected("motion", e.to_string()));
                continue;
            }
        };
        if !plan.is_ok() {
            tried.push(rejected("motion", plan.result.status.describe()));
            continue;
        }
        let check = check_motion(cell, scene, &plan.result.samples, None)?;
        if !check.clear {
            tried.push(rejected("collision", check.describe()));
            continue;
        }
        return Ok(PlannedReview {
            motion: PickMotion::Review {
                plan: Box::new(plan),
                view: i,
            },
            tried,
            collision: Some(check),
        });
    }
    Ok(PlannedReview {
        motion: PickMotion::None,
        tried,
        collision: None,
    })
}

/// Runs grasp estimation on one capture and plans the motion from `q0`: the re-view circle when
/// perception asks for it, otherwise, candidate by candidate in rank order, the grasp and its
/// alternatives (see the module docs) until one plans and is clear of collisions; the motion
/// returns to the cell's first view pose after the lift. A motion that collides is never chosen.
pub fn plan_pick(
    cell: &Cell,
    scene: &CellScene,
    input: &PerceptionInput,
    depth: Option<(&DepthImage, PinholeCamera)>,
    q0: &[f64],
    settings: &PlanSettings,
) -> Result<PickPlan, CellError> {
    let build = |problems: Vec<String>| CellError::Build {
        cell: cell.config.name.clone(),
        problems,
    };
    let cap =
        Capture::new(input, Some(&cell.robot), depth).map_err(|e| build(vec![e.to_string()]))?;
    let grasps = estimate_grasps(&cell.perception, &cap).map_err(|e| build(vec![e.to_string()]))?;
    let view_q = cell
        .view_configurations
        .first()
        .ok_or_else(|| build(vec!["view_poses: the cell has no view pose".into()]))?;
    let after = match cell.base_T_tcp(view_q) {
        Some(p) => AfterLift::ToView(p),
        None => AfterLift::Stop,
    };

    if let Some(review) = &grasps.review {
        let planned = plan_review(cell, scene, q0, review, settings)?;
        return Ok(PickPlan {
            grasps,
            motion: planned.motion,
            tried: planned.tried,
            alternatives: Vec::new(),
            last_failure: None,
            collision: planned.collision,
        });
    }

    let cfg = &scene.settings;
    let alt_settings = AlternativeSettings {
        margin: cfg.margin,
        axial_step: cfg.axial_step,
        tilt_step: cfg.tilt_step,
        max_tilt: cfg.max_tilt,
        // Every alternative's pose is checked (they are cheap); motions are planned for the
        // clear ones in order until one succeeds.
        stop_at_first_clear: false,
        // A parallel-jaw grasp turned 180° about its approach axis is the same grasp for the
        // fingers but may be far easier for the wrist (the last joint unwinds), so every
        // alternative is followed by its flip.
        flip_each: true,
        approach_limit: Some(ApproachLimit {
            down: -Vector3::z(),
            max_angle: cell.perception.filters.max_approach_tilt,
        }),
    };
    let collision_err =
        |e: crate::collision::CollisionError| build(vec![format!("grasp alternatives: {e}")]);
    let parallel = scene.tool.is_parallel_gripper();
    let base_T_world = cell.base_T_world();
    let mut tried = Vec::new();
    let mut alternatives = Vec::new();
    let mut last_failure = None;
    let sweep = cell.config.motion.approach_distance;
    // Alternatives whose final approach meets depth points no model explains: tried only when
    // no other alternative of any candidate plans (a finger may well push a neighbour aside,
    // but a clear approach is better). (candidate, alternative, point count, what they were.)
    let mut deferred: Vec<(usize, usize, usize, String)> = Vec::new();
    // Plans one alternative's motion and checks it: the plan and its check, or why not.
    let try_motion = |c: &GraspCandidate,
                      world_T_grasp: &Pose,
                      neighbours: &ObstacleSet|
     -> Result<MotionTry, CellError> {
        let base_T_grasp = base_T_world * world_T_grasp;
        let plan = plan_grasp(&cell.robot, q0, &base_T_grasp, &after, settings)
            .map_err(|e| build(vec![e.to_string()]))?;
        let verdict = if plan.is_ok() {
            let held = held_object(cell, c, &base_T_grasp)?;
            let check = check_grasp_motion(cell, scene, &plan, neighbours, Some(&held))?;
            if check.clear {
                Ok(check)
            } else {
                Err(("collision", format!("collision: {}", check.describe())))
            }
        } else {
            Err(("motion", plan.result.status.describe()))
        };
        Ok((base_T_grasp, plan, verdict))
    };
    let frame_of = |c: &GraspCandidate, kind: &AlternativeKind| -> String {
        match kind {
            AlternativeKind::OtherGrasp { name, .. } => name.clone(),
            _ => c.grasp_name.clone(),
        }
    };
    for (i, c) in grasps.candidates.iter().enumerate() {
        let neighbours = neighbour_shapes(cell, &grasps, c.object_id)?;
        let unmodelled = if cfg.min_depth_points > 0 {
            depth_points_near(cell, scene, &grasps, depth, c, sweep)
                .map(|points| Ok::<_, CellError>((points, target_shape(cell, c)?)))
                .transpose()?
        } else {
            None
        };
        let sets = GroupSets::new(scene, &neighbours);
        let groups = clearance_groups(scene, &neighbours, &sets);
        let (others, notes) = other_grasps(cell, &grasps, c);
        let world_T_object = cell.world_T_base * c.base_T_object;
        let symmetry = match cell.config.object.symmetry {
            Symmetry::Axisymmetric { axis } => GraspSymmetry::Axial {
                point: world_T_object.translation.vector,
                axis: world_T_object.rotation * axis.into_inner(),
            },
            _ => GraspSymmetry::None,
        };
        let mut report = rank_grasp_alternatives_grouped(
            &(cell.world_T_base * c.base_T_grasp),
            &others,
            &symmetry,
            &groups,
            parallel,
            &alt_settings,
        )
        .map_err(collision_err)?;
        report.skipped.extend(notes);
        let mut entry = ObjectAlternatives {
            object_id: c.object_id,
            grasp: c.grasp_name.clone(),
            report,
            used: None,
            motion_plans: 0,
            neighbours: neighbours.names().iter().map(|s| s.to_string()).collect(),
        };
        let mut not_planned = 0;
        for (k, t) in entry.report.tried.iter().enumerate() {
            let frame = frame_of(c, &t.kind);
            let reject = |stage: &'static str, reason: String| RejectedCandidate {
                object_id: c.object_id,
                grasp: format!("{frame} ({})", t.kind.describe()),
                variant: t.kind.variant(),
                stage,
                reason,
            };
            if !t.clear {
                let why = t.rejection.clone().unwrap_or_else(|| "collides".into());
                tried.push(reject("grasp_pose", format!("grasp pose: {why}")));
                continue;
            }
            if let Some((points, target)) = &unmodelled {
                let hits = points_in_swept_tool(
                    &scene.tool,
                    &t.world_T_grasp,
                    points,
                    sweep,
                    cfg.neighbour_margin,
                    &[target, &scene.obstacles],
                    cfg.depth_point_tolerance,
                )
                .map_err(collision_err)?;
                if hits.count >= cfg.min_depth_points as usize {
                    let why = format!(
                        "depth: {} points no model explains inside {} along the final approach \
                         (within {} m; collision.min_depth_points = {})",
                        hits.count,
                        hits.part.as_deref().unwrap_or("the tool"),
                        cfg.neighbour_margin,
                        cfg.min_depth_points
                    );
                    tried.push(reject("depth_points", format!("{why}; deferred")));
                    deferred.push((i, k, hits.count, why));
                    continue;
                }
            }
            if entry.motion_plans >= cfg.max_motion_plans as usize {
                not_planned += 1;
                continue;
            }
            entry.motion_plans += 1;
            let (base_T_grasp, plan, verdict) = try_motion(c, &t.world_T_grasp, &neighbours)?;
            match verdict {
                Ok(check) => {
                    let kind = t.kind.clone();
                    entry.used = Some(k);
                    alternatives.push(entry);
                    let motion = grasp_motion(i, kind, base_T_grasp, plan, 0);
                    return Ok(chosen(
                        grasps,
                        motion,
                        check,
                        tried,
                        alternatives,
                        last_failure,
                    ));
                }
                Err((stage, reason)) => {
                    tried.push(reject(stage, reason));
                    last_failure = Some(Box::new(plan));
                }
            }
        }
        if not_planned > 0 {
            tried.push(RejectedCandidate {
                object_id: c.object_id,
                grasp: c.grasp_name.clone(),
                variant: "alternatives",
                stage: "not_planned",
                reason: format!(
                    "{not_planned} more alternative(s) with a clear grasp pose not planned: collision.max_motion_plans = {} reached",
                    cfg.max_motion_plans
                ),
            });
        }
        alternatives.push(entry);
    }
    // Second pass: the deferred alternatives, fewest points first (the more of the tool's
    // volume an unseen object fills, the harder the push), rank order among equals.
    deferred.sort_by_key(|d| d.2);
    for (i, k, count, points) in deferred {
        let c = &grasps.candidates[i];
        let entry = &alternatives[i];
        let t = &entry.report.tried[k];
        let (kind, world_T_grasp) = (t.kind.clone(), t.world_T_grasp);
        let reject = |stage: &'static str, reason: String| RejectedCandidate {
            object_id: c.object_id,
            grasp: format!("{} ({})", frame_of(c, &kind), kind.describe()),
            variant: kind.variant(),
            stage,
            reason,
        };
        if entry.motion_plans >= cfg.max_motion_plans as usize {
            tried.push(reject(
                "not_planned",
                format!(
                    "{points}; not planned: collision.max_motion_plans = {} reached",
                    cfg.max_motion_plans
                ),
            ));
            continue;
        }
        let neighbours = neighbour_shapes(cell, &grasps, c.object_id)?;
        alternatives[i].motion_plans += 1;
        let (base_T_grasp, plan, verdict) = try_motion(c, &world_T_grasp, &neighbours)?;
        match verdict {
            Ok(check) => {
                // Planned despite the points: say so.
                tried.push(reject(
                    "depth_points",
                    format!("{points}; used: nothing else plans"),
                ));
                alternatives[i].used = Some(k);
                let motion = grasp_motion(i, kind, base_T_grasp, plan, count);
                return Ok(chosen(
                    grasps,
                    motion,
                    check,
                    tried,
                    alternatives,
                    last_failure,
                ));
            }
            Err((stage, reason)) => {
                tried.push(reject(stage, format!("{reason} (and {points})")));
                last_failure = Some(Box::new(plan));
            }
        }
    }
    Ok(PickPlan {
        grasps,
        motion: PickMotion::None,
        tried,
        alternatives,
        last_failure,
        collision: None,
    })
}

/// One alternative's motion: its base-frame grasp, the plan, and the plan's collision check or
/// why it failed (stage, reason).
type MotionTry = (
    Pose,
    GraspPlan,
    Result<MotionCollision, (&'static str, String)>,
);

/// The plan of a chosen grasp motion, with everything tried on the way.
fn chosen(
    grasps: GraspReport,
    motion: PickMotion,
    check: MotionCollision,
    tried: Vec<RejectedCandidate>,
    alternatives: Vec<ObjectAlternatives>,
    last_failure: Option<Box<GraspPlan>>,
) -> PickPlan {
    PickPlan {
        grasps,
        motion,
        tried,
        alternatives,
        last_failure,
        collision: Some(check),
    }
}

fn grasp_motion(
    candidate: usize,
    alternative: AlternativeKind,
    base_T_grasp: Pose,
    plan: GraspPlan,
    unexplained_depth_points: usize,
) -> PickMotion {
    PickMotion::Grasp {
        candidate,
        variant: alternative.variant(),
        alternative,
        base_T_grasp,
        plan: Box::new(plan),
        unexplained_depth_points,
    }
}

/// The depth points (world frame) within reach of the tool anywhere along a candidate's final
/// approach: a ball about the grasp point of the tool's reach plus the approach length. None
/// without a depth image.
fn depth_points_near(
    cell: &Cell,
    scene: &CellScene,
    grasps: &GraspReport,
    depth: Option<(&DepthImage, PinholeCamera)>,
    c: &GraspCandidate,
    sweep: f64,
) -> Option<Vec<Vector3<f64>>> {
    let (img, cam) = depth?;
    // The depth camera shares the colour camera's optical centre and axes.
    let p = c.cam_T_grasp.translation.vector;
    let radius = scene.tool.reach() + sweep + cell.config.collision.neighbour_margin;
    if !(p.z.is_finite() && p.z > 1e-3) {
        return Some(Vec::new());
    }
    // Pixels of the ball: its centre's projection ± the radius seen at the ball's near side.
    let z_near = (p.z - radius).max(0.05);
    let r_px = (cam.fx.max(cam.fy) * radius / z_near).ceil();
    let (u, v) = (cam.fx * p.x / p.z + cam.cx, cam.fy * p.y / p.z + cam.cy);
    let clamp = |x: f64, n: usize| x.clamp(0.0, n as f64 - 1.0) as usize;
    let (c0, c1) = (clamp(u - r_px, img.width), clamp(u + r_px, img.width));
    let (r0, r1) = (clamp(v - r_px, img.height), clamp(v + r_px, img.height));
    // At most ~40 000 pixels visited: a coarser stride on a large window.
    let area = ((c1 + 1 - c0) * (r1 + 1 - r0)) as f64;
    let stride = (area / 40_000.0).sqrt().ceil().max(1.0) as usize;
    let world_T_cam = cell.world_T_base * grasps.base_T_cam;
    let mut out = Vec::new();
    for row in (r0..=r1).step_by(stride) {
        for col in (c0..=c1).step_by(stride) {
            let Some(z) = img.get(col, row) else {
                continue;
            };
            let q = cam.back_project(col as f64, row as f64, z);
            if (q - p).norm() <= radius {
                out.push((world_T_cam * nalgebra::Point3::from(q)).coords);
            }
        }
    }
    Some(out)
}

/// The object model's primitives at a candidate's estimated pose (world frame).
fn target_shape(cell: &Cell, c: &GraspCandidate) -> Result<ObstacleSet, CellError> {
    let build = |e: crate::collision::CollisionError| CellError::Build {
        cell: cell.config.name.clone(),
        problems: vec![format!("target shape: {e}")],
    };
    ObstacleSet::from_primitives(&object_primitives(cell, c).map_err(build)?).map_err(build)
}

/// A planned nudge: the tool pressed lightly on top of an object that no grasp reaches and
/// dragged, which rolls or slides it into the open; then back to the view. A bobbin along a
/// wall (a finger would have to go between tube and wall) is dragged away from the wall; one
/// locked in the pile, away from its nearest estimated neighbour.
#[derive(Debug, Clone)]
pub struct NudgePlan {
    pub object_id: u64,
    /// Where the tool presses (base frame) and the unit drag direction (base frame, level).
    pub press_point: Vector3<f64>,
    pub direction: Vector3<f64>,
    /// What it is dragged away from: `wall` or `neighbour`.
    pub away_from: &'static str,
    pub plan: GraspPlan,
    pub collision: MotionCollision,
}

/// How a nudge presses and drags.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct NudgeSettings {
    /// How far the tool tip goes below the top of the object (m).
    pub press_depth: f64,
    /// Drag length (m).
    pub drag: f64,
    /// Objects whose centre is this close to a wall are dragged away from it (m).
    pub max_wall_distance: f64,
    /// When none is that close to a wall: objects whose nearest estimated neighbour's centre is
    /// this close are dragged away from it (m; 0 = never), as long as the drag ends
    /// `max_wall_distance` from the walls.
    pub max_neighbour_distance: f64,
}

impl Default for NudgeSettings {
    fn default() -> Self {
        NudgeSettings {
            press_depth: 0.002,
            drag: 0.04,
            max_wall_distance: 0.06,
            max_neighbour_distance: 0.06,
        }
    }
}

impl NudgeSettings {
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        for (k, v) in [
            ("press_depth", self.press_depth),
            ("drag", self.drag),
            ("max_wall_distance", self.max_wall_distance),
            ("max_neighbour_distance", self.max_neighbour_distance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                p.push(format!("nudge.{k} must be a finite number >= 0, got {v}"));
            }
        }
        p
    }
}

/// Plans a nudge: first of the candidates (in rank order) that lie within `max_wall_distance`
/// of a wall, dragged away from the nearest wall; failing that, of the candidates whose nearest
/// estimated neighbour lies within `max_neighbour_distance`, dragged away from that neighbour.
/// The tool goes straight down over the centroid of the object's model keypoints (which lie on
/// its visible top), the fingers (if any) straddling that point across the drag, pressed
/// `press_depth` in, then dragged `drag`. `Err(reasons)`, one per candidate and pass, when no
/// candidate qualifies or no such motion plans clear of the cell.
pub fn plan_nudge(
    cell: &Cell,
    scene: &CellScene,
    grasps: &GraspReport,
    q0: &[f64],
    settings: &PlanSettings,
    nudge: &NudgeSettings,
) -> Result<Result<NudgePlan, Vec<String>>, CellError> {
    let model = &cell.perception.model;
    if model.keypoints.is_empty() {
        return Ok(Err(vec![
            "the object model has no keypoints to press on".into()
        ]));
    }
    let view = match cell
        .view_configurations
        .first()
        .and_then(|q| cell.base_T_tcp(q))
    {
        Some(v) => v,
        None => return Ok(Err(vec!["no view pose to return to".into()])),
    };
    let mut reasons = Vec::new();
    let up = cell.up_base();
    let base_T_bin = cell.base_T_bin();
    let bin_T_base = base_T_bin.inverse();
    let [lx, ly] = cell.config.bin.inner_size;
    // Distance to the nearest wall and its inward normal (bin frame) of a point (base frame).
    let nearest_wall = |p: &Vector3<f64>| -> (f64, Vector3<f64>) {
        let p_bin = bin_T_base * nalgebra::Point3::from(*p);
        [
            (0.5 * lx - p_bin.x, Vector3::new(-1.0, 0.0, 0.0)),
            (0.5 * lx + p_bin.x, Vector3::new(1.0, 0.0, 0.0)),
            (0.5 * ly - p_bin.y, Vector3::new(0.0, -1.0, 0.0)),
            (0.5 * ly + p_bin.y, Vector3::new(0.0, 1.0, 0.0)),
        ]
        .into_iter()
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap_or((f64::INFINITY, Vector3::zeros()))
    };
    let level = |d: Vector3<f64>| (d - up * d.dot(&up)).try_normalize(1e-9);
    // One keypoint centroid per estimated object, in rank order.
    let mut objects: Vec<(u64, Vector3<f64>)> = Vec::new();
    for c in &grasps.candidates {
        if objects.iter().any(|(id, _)| *id == c.object_id) {
            continue;
        }
        let centroid = model
            .keypoints
            .iter()
            .map(|k| (c.base_T_object * nalgebra::Point3::from(k.position)).coords)
            .sum::<Vector3<f64>>()
            / model.keypoints.len() as f64;
        objects.push((c.object_id, centroid));
    }
    if objects.is_empty() {
        return Ok(Err(vec!["no estimated object to nudge".into()]));
    }
    // The drags worth trying, in order: away from walls first, then, for objects locked in
    // the pile, away from the nearest neighbour.
    let mut drags = Vec::new();
    for &(id, centroid) in &objects {
        let (wall_distance, inward) = nearest_wall(&centroid);
        if wall_distance > nudge.max_wall_distance {
            reasons.push(format!(
                "object {id}: {:.0} mm from the nearest wall (nudges within {:.0} mm)",
                wall_distance * 1e3,
                nudge.max_wall_distance * 1e3
            ));
        } else if let Some(d) = level(base_T_bin.rotation * inward) {
            drags.push(Drag {
                object_id: id,
                centroid,
                direction: d,
                away_from: "wall",
            });
        }
    }
    for &(id, centroid) in &objects {
        let Some((gap, other, from)) = objects
            .iter()
            .filter(|(o, _)| *o != id)
            .map(|(o, p)| ((p - centroid).norm(), *o, *p))
            .min_by(|a, b| a.0.total_cmp(&b.0))
        else {
            reasons.push(format!(
                "object {id}: no estimated neighbour to drag away from"
            ));
            continue;
        };
        if gap > nudge.max_neighbour_distance {
            reasons.push(format!(
                "object {id}: nearest neighbour {:.0} mm away (nudges within {:.0} mm)",
                gap * 1e3,
                nudge.max_neighbour_distance * 1e3
            ));
            continue;
        }
        let Some(d) = level(centroid - from) else {
            continue;
        };
        let (end_wall, _) = nearest_wall(&(centroid + d * nudge.drag));
        if end_wall < nudge.max_wall_distance {
            reasons.push(format!(
                "object {id}: dragged away from object {other} it would end {:.0} mm from a wall",
                end_wall * 1e3
            ));
            continue;
        }
        drags.push(Drag {
            object_id: id,
            centroid,
            direction: d,
            away_from: "neighbour",
        });
    }
    for drag in drags {
        match plan_drag(cell, scene, q0, settings, nudge, &view, drag)? {
            Ok(plan) => return Ok(Ok(plan)),
            Err(mut r) => reasons.append(&mut r),
        }
    }
    Ok(Err(reasons))
}

/// One object to drag: its keypoint centroid and the level unit drag direction (base frame).
struct Drag {
    object_id: u64,
    centroid: Vector3<f64>,
    direction: Vector3<f64>,
    away_from: &'static str,
}

/// The press-and-drag motion of one object, either way round about the approach axis: the
/// plan, or why neither plans clear.
fn plan_drag(
    cell: &Cell,
    scene: &CellScene,
    q0: &[f64],
    settings: &PlanSettings,
    nudge: &NudgeSettings,
    view: &Pose,
    drag: Drag,
) -> Result<Result<NudgePlan, Vec<String>>, CellError> {
    let Drag {
        object_id,
        centroid,
        direction: d,
        away_from,
    } = drag;
    let up = cell.up_base();
    let tip_z = match scene.tool_geometry {
        crate::collision::ToolGeometry::ParallelGripper(g) => g.fingertip_z,
        crate::collision::ToolGeometry::SuctionCup(_) => 0.0,
    };
    let mut reasons = Vec::new();
    let press = centroid - up * nudge.press_depth;
    let tcp = press + up * tip_z;
    let mut s = settings.clone();
    s.lift_direction = Some([d.x, d.y, d.z]);
    s.lift_distance = nudge.drag;
    // TCP straight down, its x (the closing direction) across the drag, either way round.
    for sign in [1.0, -1.0] {
        let z = -up;
        let x = up.cross(&d).normalize() * sign;
        let y = z.cross(&x);
        let base_T_press = crate::perception::model::frame_from_axes(&tcp, &x, &y, &z);
        let after = AfterLift::ToView(*view);
        let plan = match plan_grasp(&cell.robot, q0, &base_T_press, &after, &s) {
            Ok(p) if p.is_ok() => p,
            Ok(p) => {
                reasons.push(format!(
                    "object {object_id}: {}",
                    p.result.status.describe()
                ));
                continue;
            }
            Err(e) => {
                reasons.push(format!("object {object_id}: {e}"));
                continue;
            }
        };
        let collision = check_motion(cell, scene, &plan.result.samples, None)?;
        if !collision.clear {
            reasons.push(format!(
                "object {object_id}: collision: {}",
                collision.describe()
            ));
            continue;
        }
        return Ok(Ok(NudgePlan {
            object_id,
            press_point: press,
            direction: d,
            away_from,
            plan,
            collision,
        }));
    }
    Ok(Err(reasons))
}
