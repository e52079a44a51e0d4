//! A held object, rigid with the TCP, checked along the motions after the grip (lift, back to
//! the view pose, transfer to the place pose).
//!
//! The object starts where it lay: against the floor, maybe against a wall or a neighbour, and
//! its estimated shape may even overlap them by the estimation error. So each (object part,
//! obstacle) pair must keep `min(margin, d0 − contact_allowance)` along the motion, d0 being its
//! clearance at the grasp: a pair that started well clear keeps the full margin; one that lay
//! near or against the obstacle may come at most `contact_allowance` closer than it lay (the
//! drift of a lift that is not quite parallel to a wall or a neighbour), never further. A flange
//! that swings into a wall during the lift, or a bobbin dragged into its neighbour, collides; a
//! bobbin lifted off the floor, or along the wall it lay against, does not.
//!
//! The check walks the poses in order and measures every pair at a pose whenever any point of
//! the object may have moved by the smallest slack (distance minus required clearance) left at
//! the last measured pose, or by [`HeldCheckSettings::resolution`], whichever is larger
//! (conservative advancement on the object's bounding radius about the TCP). Between measured
//! poses no pair can therefore come closer than its required clearance minus the resolution.

use super::narrow::{apply, exact_distance_static};
use super::pose_check::{flatten, static_pair_report};
use super::scene::ObstacleSet;
use super::shapes::ToolShapes;
use super::{CollisionError, PairReport};
use crate::model::Rt;
use crate::spatial::Pose;

/// Settings of [`check_held`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct HeldCheckSettings {
    /// Clearance a pair that started clear must keep (m); 0 = only contact counts.
    pub margin: f64,
    /// Largest motion of the object between two measured poses when every pair has slack (m).
    pub resolution: f64,
    /// How much closer than it lay at the grasp a pair may come, where that is within the
    /// margin (m).
    pub contact_allowance: f64,
}

impl Default for HeldCheckSettings {
    fn default() -> Self {
        HeldCheckSettings {
            margin: 0.005,
            resolution: 0.0005,
            contact_allowance: 0.001,
        }
    }
}

/// One pair's clearance at the grasp and what it must keep.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HeldPairStart {
    pub part: String,
    pub obstacle: String,
    /// Signed distance at the grasp pose (m).
    pub at_grasp: f64,
    /// What it must keep (m; see the module docs).
    pub required: f64,
}

/// Where the held object came closer than a pair allows.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HeldViolation {
    /// Index of the pose in the checked sequence, and its time (s).
    pub index: usize,
    pub time: f64,
    pub pair: PairReport,
    /// The pair's clearance at the grasp and what it had to keep (m).
    pub at_grasp: f64,
    pub required: f64,
}

/// Result of [`check_held`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HeldCheckReport {
    pub settings: HeldCheckSettings,
    pub collides: bool,
    pub first_violation: Option<HeldViolation>,
    /// Smallest distance minus required clearance over every measured pose (m): negative when
    /// it collides; `f64::INFINITY` (JSON null) without obstacles.
    pub min_slack: f64,
    /// Pairs whose required clearance is below the margin (they lay against each other).
    pub started_in_contact: Vec<HeldPairStart>,
    /// Poses given and poses measured.
    pub poses: usize,
    pub measured: usize,
}

/// What a pair at clearance `d0` at the grasp must keep: min(margin, d0 − contact_allowance).
pub fn required_clearance(d0: f64, settings: &HeldCheckSettings) -> f64 {
    settings.margin.min(d0 - settings.contact_allowance)
}

/// Checks the held object `held` (parts in the TCP frame) along `world_T_tcp` poses, each with
/// its time, against `obstacles`; `world_T_tcp_grasp` is where it was gripped (its parts there
/// give each pair's required clearance).
pub fn check_held(
    held: &ToolShapes,
    world_T_tcp_grasp: &Pose,
    poses: &[(f64, Pose)],
    obstacles: &[&ObstacleSet],
    settings: &HeldCheckSettings,
) -> Result<HeldCheckReport, CollisionError> {
    let mut problems = Vec::new();
    if !(settings.margin.is_finite() && settings.margin >= 0.0) {
        problems.push(format!(
            "held margin must be finite and >= 0 (got {})",
            settings.margin
        ));
    }
    super::check_margin(&mut problems, "held resolution", settings.resolution);
    super::check_margin(
        &mut problems,
        "held contact_allowance",
        settings.contact_allowance,
    );
    super::problems_to_result(problems)?;
    let obs = flatten(obstacles);
    let parts = &held.parts;
    let reach = held.reach();
    let grasp = Rt::from_pose(world_T_tcp_grasp);
    let mut required = vec![0.0; parts.len() * obs.len()];
    let mut at_grasp = vec![0.0; parts.len() * obs.len()];
    let mut started_in_contact = Vec::new();
    for (pi, p) in parts.iter().enumerate() {
        for (oi, o) in obs.iter().enumerate() {
            let d = exact_distance_static(&grasp, p, o)?;
            let r = required_clearance(d, settings);
            required[pi * obs.len() + oi] = r;
            at_grasp[pi * obs.len() + oi] = d;
            if r < settings.margin {
                started_in_contact.push(HeldPairStart {
                    part: p.name.clone(),
                    obstacle: o.part.name.clone(),
                    at_grasp: d,
                    required: r,
                });
            }
        }
    }
    let mut report = HeldCheckReport {
        settings: *settings,
        collides: false,
        first_violation: None,
        min_slack: f64::INFINITY,
        started_in_contact,
        poses: poses.len(),
        measured: 0,
    };
    if obs.is_empty() || parts.is_empty() {
        return Ok(report);
    }
    let mut last: Option<(Pose, f64)> = None;
    for (index, (time, pose)) in poses.iter().enumerate() {
        let is_last = index + 1 == poses.len();
        if let Some((at, slack)) = &last {
            let moved = (pose.translation.vector - at.translation.vector).norm()
                + pose.rotation.angle_to(&at.rotation) * reach;
            if moved < slack.max(settings.resolution) && !is_last {
                continue;
            }
        }
        let w = Rt::from_pose(pose);
        report.measured += 1;
        let mut slack = f64::INFINITY;
        for (pi, p) in parts.iter().enumerate() {
            for (oi, o) in obs.iter().enumerate() {
                let need = required[pi * obs.len() + oi];
                // Bounding spheres first: most obstacles are far from the object.
                let centre = apply(&w, &p.center);
                let bound = o.signed_point_distance(&centre) - p.radius - need;
                if bound >= slack {
                    continue;
                }
                let d = exact_distance_static(&w, p, o)?;
                let s = d - need;
                slack = slack.min(s);
                if s < 0.0 && report.first_violation.is_none() {
                    report.collides = true;
                    report.first_violation = Some(HeldViolation {
                        index,
                        time: *time,
                        pair: static_pair_report(&w, p, o)?,
                        at_grasp: at_grasp[pi * obs.len() + oi],
                        required: need,
                    });
                }
            }
        }
        report.min_slack = report.min_slack.min(slack);
        if report.collides {
            break;
        }
        last = Some((*pose, slack.max(0.0)));
    }
    Ok(report)
}
