//! One pick, planned: perception → ranked grasps → the first candidate whose motion plans
//! cleanly (or the re-view circle). The same call serves `pickcell plan` and the simulated cell.

use super::scene::{check_motion, CellScene, MotionCollision};
use super::{Cell, CellError};
use crate::perception::CameraMount;
use crate::perception::{
    estimate_grasps, Capture, DepthImage, GraspReport, PerceptionInput, PinholeCamera,
};
use crate::trajectory::{
    plan_grasp, plan_review_circle, tcp_T_cam_from_flange, AfterLift, CartesianLimits, GraspPlan,
    PlanSettings, ReviewArc, ReviewPlan,
};
use nalgebra::{UnitQuaternion, Vector3};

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
        far: limits(&m.far),
        near: limits(&m.near),
        t_a: m.far.duration,
        t_f,
        dt: 1.0 / m.controller_rate_hz,
        ..PlanSettings::default()
    })
}

/// A candidate the planner tried and did not use.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RejectedCandidate {
    pub object_id: u64,
    pub grasp: String,
    pub reason: String,
}

#[derive(Debug, Clone)]
pub enum PickMotion {
    /// `candidate` indexes `grasps.candidates`; `base_T_grasp` is the pose actually planned,
    /// the candidate's own (`variant` "as_detected") or its 180° flip about the approach axis.
    Grasp {
        candidate: usize,
        variant: &'static str,
        base_T_grasp: crate::spatial::Pose,
        plan: Box<GraspPlan>,
    },
    Review {
        plan: Box<ReviewPlan>,
    },
    /// No candidate planned (or none was found); see `tried` and `grasps.rejected`.
    None,
}

#[derive(Debug, Clone)]
pub struct PickPlan {
    pub grasps: GraspReport,
    pub motion: PickMotion,
    /// Candidates whose motion failed, in the order tried.
    pub tried: Vec<RejectedCandidate>,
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

/// Runs grasp estimation on one capture and plans the motion from `q0`: the re-view circle when
/// perception asks for it, otherwise the best-ranked candidate whose plan succeeds and is clear
/// of collisions, returning to the cell's first view pose after the lift. A motion that collides
/// is never chosen.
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
        let CameraMount::EyeInHand { flange_T_cam } = cell.perception.mount else {
            return Err(build(vec![
                "a re-view request needs an eye-in-hand camera".into()
            ]));
        };
        let tcp_T_cam = tcp_T_cam_from_flange(&cell.robot, &flange_T_cam);
        let arc = ReviewArc {
            centre: review.centre_base,
            axis: cell.up_base(),
            angle: review.angle,
            radius: Some(review.radius),
        };
        let plan = plan_review_circle(&cell.robot, q0, &tcp_T_cam, &arc, settings)
            .map_err(|e| build(vec![e.to_string()]))?;
        let mut tried = Vec::new();
        let mut collision = None;
        let motion = if !plan.is_ok() {
            tried.push(RejectedCandidate {
                object_id: review.object_id,
                grasp: "review_circle".into(),
                reason: plan.result.status.describe(),
            });
            PickMotion::None
        } else {
            let check = check_motion(cell, scene, &plan.result.samples, None)?;
            if check.clear {
                collision = Some(check);
                PickMotion::Review {
                    plan: Box::new(plan),
                }
            } else {
                tried.push(RejectedCandidate {
                    object_id: review.object_id,
                    grasp: "review_circle".into(),
                    reason: check.describe(),
                });
                PickMotion::None
            }
        };
        return Ok(PickPlan {
            grasps,
            motion,
            tried,
            last_failure: None,
            collision,
        });
    }

    let mut tried = Vec::new();
    let mut last_failure = None;
    // A parallel-jaw grasp turned 180° about its approach axis is the same grasp for the
    // fingers but may be far easier for the wrist (the last joint unwinds), so it is the next
    // thing to try before moving to the next candidate.
    let parallel = matches!(cell.config.tool.gripper, super::Gripper::ParallelJaw { .. });
    let flip = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
    for (i, c) in grasps.candidates.iter().enumerate() {
        let mut variants = vec![("as_detected", c.base_T_grasp)];
        if parallel {
            let mut flipped = c.base_T_grasp;
            flipped.rotation = c.base_T_grasp.rotation * flip;
            variants.push(("flipped_180", flipped));
        }
        for (variant, base_T_grasp) in variants {
            let plan = plan_grasp(&cell.robot, q0, &base_T_grasp, &after, settings)
                .map_err(|e| build(vec![e.to_string()]))?;
            let reason = if plan.is_ok() {
                let check = check_motion(cell, scene, &plan.result.samples, Some(&base_T_grasp))?;
                if check.clear {
                    return Ok(PickPlan {
                        motion: PickMotion::Grasp {
                            candidate: i,
                            variant,
                            base_T_grasp,
                            plan: Box::new(plan),
                        },
                        grasps,
                        tried,
                        last_failure,
                        collision: Some(check),
                    });
                }
                format!("collision: {}", check.describe())
            } else {
                plan.result.status.describe()
            };
            tried.push(RejectedCandidate {
                object_id: c.object_id,
                grasp: format!("{} ({variant})", c.grasp_name),
                reason,
            });
            last_failure = Some(Box::new(plan));
        }
    }
    Ok(PickPlan {
        grasps,
        motion: PickMotion::None,
        tried,
        last_failure,
        collision: None,
    })
}
