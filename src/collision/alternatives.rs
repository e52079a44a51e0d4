//! Alternatives for a colliding grasp, tried in order of cost:
//! 1. the caller's other grasp frames for the object (in the caller's order);
//! 2. for objects symmetric about an axis, rotations about that axis (±step, ±2·step, …);
//! 3. for a parallel-jaw gripper, the 180° flip about the approach axis;
//! 4. tilts of the approach direction away from the nearest obstacle across the approach axis
//!    (rotation about the grasp point, palm away from it), in steps up to a maximum angle.
//!
//! With [`AlternativeSettings::flip_each`] every alternative is followed by its own flip instead
//! of item 3 (for the planner: the flip changes nothing for the fingers but a lot for the wrist).
//!
//! Each candidate gets a [`DistanceReport`] from [`check_tool_pose_grouped`] (one margin per
//! family of pairs, e.g. a small one against the floor the object lies on); the first clear one
//! is chosen. When none is clear the caller moves on to the next-ranked object. Alternatives
//! whose approach leans further from straight down than [`ApproachLimit`] allows are not
//! checked but listed in `skipped`.

use super::narrow::{nvec, pvec, V3};
use super::pose_check::{check_tool_pose_grouped, flatten, ClearanceGroup};
use super::scene::ObstacleSet;
use super::shapes::{check_pose_finite, ToolShapes};
use super::{check_margin, problems_to_result, CollisionError, DistanceReport};
use crate::model::Rt;
use crate::spatial::{pose_to_xyz_xyzw, Pose};
use nalgebra::{Translation3, Unit, UnitQuaternion, Vector3};

/// What the object looks like under rotation.
#[derive(Debug, Clone, PartialEq)]
pub enum GraspSymmetry {
    None,
    /// The object is the same after any rotation about the world axis `axis` through `point`
    /// (a cylinder or bobbin about its own axis).
    Axial {
        point: Vector3<f64>,
        axis: Vector3<f64>,
    },
}

/// Another grasp frame of the same object, posed in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspOption {
    pub name: String,
    pub world_T_grasp: Pose,
}

/// Approach directions (grasp z) allowed for an alternative: at most `max_angle` from `down`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachLimit {
    /// Straight down in the world (unit or not).
    pub down: Vector3<f64>,
    /// rad, in [0, pi].
    pub max_angle: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct AlternativeSettings {
    /// Safety margin of every pose check of [`rank_grasp_alternatives`] (m); the grouped form
    /// takes one margin per group instead.
    pub margin: f64,
    /// Step of the rotations about the symmetry axis (rad).
    pub axial_step: f64,
    /// Step of the tilts (rad).
    pub tilt_step: f64,
    /// Largest tilt of the approach direction (rad).
    pub max_tilt: f64,
    /// Stop at the first clear alternative (otherwise all are tried and reported).
    pub stop_at_first_clear: bool,
    /// For a parallel gripper, follow every alternative by its own 180° flip (the same finger
    /// placement, often a much easier wrist), instead of flipping only the base grasp.
    pub flip_each: bool,
    /// Alternatives leaning further from straight down are skipped (the base grasp is always
    /// checked).
    pub approach_limit: Option<ApproachLimit>,
}

impl Default for AlternativeSettings {
    fn default() -> Self {
        AlternativeSettings {
            margin: 0.005,
            axial_step: 15f64.to_radians(),
            tilt_step: 5f64.to_radians(),
            max_tilt: 30f64.to_radians(),
            stop_at_first_clear: true,
            flip_each: false,
            approach_limit: None,
        }
    }
}

impl AlternativeSettings {
    pub fn validate(&self) -> Result<(), CollisionError> {
        let mut problems = Vec::new();
        check_margin(&mut problems, "margin", self.margin);
        let pi = std::f64::consts::PI;
        if !(self.axial_step.is_finite() && self.axial_step > 0.0 && self.axial_step <= pi) {
            problems.push(format!(
                "axial_step must be in (0, pi] (got {})",
                self.axial_step
            ));
        }
        if !(self.tilt_step.is_finite() && self.tilt_step > 0.0) {
            problems.push(format!(
                "tilt_step must be finite and > 0 (got {})",
                self.tilt_step
            ));
        }
        if !(self.max_tilt.is_finite() && (0.0..0.5 * pi).contains(&self.max_tilt)) {
            problems.push(format!(
                "max_tilt must be in [0, pi/2) (got {})",
                self.max_tilt
            ));
        }
        if let Some(l) = &self.approach_limit {
            let ok = l.down.iter().all(|v| v.is_finite()) && l.down.norm() > 1e-9;
            if !ok {
                problems.push(format!(
                    "approach_limit.down must be finite and non-zero (got {:?})",
                    l.down
                ));
            }
            if !(l.max_angle.is_finite() && (0.0..=pi).contains(&l.max_angle)) {
                problems.push(format!(
                    "approach_limit.max_angle must be in [0, pi] (got {})",
                    l.max_angle
                ));
            }
        }
        problems_to_result(problems)
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum AlternativeKind {
    Base,
    OtherGrasp {
        index: usize,
        name: String,
    },
    AxialRotation {
        angle: f64,
    },
    Flip,
    /// Another alternative turned 180° about its approach axis (with `flip_each`).
    Flipped {
        of: Box<AlternativeKind>,
    },
    Tilt {
        angle: f64,
        away_from: String,
    },
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TriedAlternative {
    #[serde(flatten)]
    pub kind: AlternativeKind,
    /// `world_T_grasp` as [x, y, z, qx, qy, qz, qw].
    pub pose: [f64; 7],
    #[serde(skip)]
    pub world_T_grasp: Pose,
    pub check: DistanceReport,
    pub clear: bool,
    /// Why it was rejected (None when clear).
    pub rejection: Option<String>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AlternativesReport {
    pub tried: Vec<TriedAlternative>,
    /// Index into `tried` of the first clear alternative.
    pub chosen: Option<usize>,
    /// Alternatives that could not be generated, and why (e.g. no tilt direction).
    pub skipped: Vec<String>,
}

impl AlternativeKind {
    /// Words for messages: "as detected", "rotated 30° about the object axis", ….
    pub fn describe(&self) -> String {
        match self {
            AlternativeKind::Base => "as detected".into(),
            AlternativeKind::OtherGrasp { name, .. } => format!("other grasp '{name}'"),
            AlternativeKind::AxialRotation { angle } => {
                format!("rotated {:+.0}° about the object axis", angle.to_degrees())
            }
            AlternativeKind::Flip => "flipped 180° about the approach axis".into(),
            AlternativeKind::Flipped { of } => format!("{}, flipped 180°", of.describe()),
            AlternativeKind::Tilt { angle, away_from } => {
                format!("tilted {:.0}° away from {away_from}", angle.to_degrees())
            }
        }
    }

    /// A short fixed name: as_detected, other_grasp, axial_rotation, flipped_180, tilted.
    pub fn variant(&self) -> &'static str {
        match self {
            AlternativeKind::Base => "as_detected",
            AlternativeKind::OtherGrasp { .. } => "other_grasp",
            AlternativeKind::AxialRotation { .. } => "axial_rotation",
            AlternativeKind::Flip | AlternativeKind::Flipped { .. } => "flipped_180",
            AlternativeKind::Tilt { .. } => "tilted",
        }
    }
}

impl AlternativesReport {
    pub fn chosen_pose(&self) -> Option<&Pose> {
        self.chosen.map(|i| &self.tried[i].world_T_grasp)
    }
}

/// Tries `world_T_grasp`, then its alternatives in order of cost (see the module docs), for the
/// tool `tool` (build it open; a parallel-gripper tool enables the flip) against `obstacles`
/// (put neighbouring objects in an [`ObstacleSet`] too), all with `settings.margin`.
pub fn rank_grasp_alternatives(
    world_T_grasp: &Pose,
    other_grasps: &[GraspOption],
    symmetry: &GraspSymmetry,
    tool: &ToolShapes,
    obstacles: &[&ObstacleSet],
    settings: &AlternativeSettings,
) -> Result<AlternativesReport, CollisionError> {
    let groups = [ClearanceGroup {
        label: "tool",
        parts: tool,
        obstacles,
        margin: settings.margin,
    }];
    rank_grasp_alternatives_grouped(
        world_T_grasp,
        other_grasps,
        symmetry,
        &groups,
        tool.is_parallel_gripper(),
        settings,
    )
}

/// [`rank_grasp_alternatives`] with one margin per family of pairs (`groups`, e.g. the tool
/// against the walls, the tool against the floor, a camera housing against everything);
/// `parallel_gripper` enables the flip. `settings.margin` is not used.
pub fn rank_grasp_alternatives_grouped(
    world_T_grasp: &Pose,
    other_grasps: &[GraspOption],
    symmetry: &GraspSymmetry,
    groups: &[ClearanceGroup],
    parallel_gripper: bool,
    settings: &AlternativeSettings,
) -> Result<AlternativesReport, CollisionError> {
    settings.validate()?;
    check_pose_finite("world_T_grasp", world_T_grasp)?;
    for (i, g) in other_grasps.iter().enumerate() {
        check_pose_finite(&format!("other_grasps[{i}] '{}'", g.name), &g.world_T_grasp)?;
    }
    let axis = match symmetry {
        GraspSymmetry::None => None,
        GraspSymmetry::Axial { point, axis } => {
            let ok = point.iter().chain(axis.iter()).all(|v| v.is_finite());
            let axis = Unit::try_new(*axis, 1e-9).filter(|_| ok).ok_or_else(|| {
                CollisionError::InvalidShape {
                    what: "grasp symmetry".into(),
                    problem: format!(
                        "axis must be finite and non-zero (point {point:?}, axis {axis:?})"
                    ),
                }
            })?;
            Some((*point, axis))
        }
    };
    let mut out = AlternativesReport {
        tried: Vec::new(),
        chosen: None,
        skipped: Vec::new(),
    };
    let limit = settings.approach_limit;
    let flip_each = settings.flip_each && parallel_gripper;
    let turn = Pose::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
    );
    // Returns true when the search should stop.
    let try_one = |out: &mut AlternativesReport,
                   kind: AlternativeKind,
                   pose: Pose|
     -> Result<bool, CollisionError> {
        let report = check_tool_pose_grouped(groups, &pose)?;
        let clear = !report.collides;
        let rejection = (!clear).then(|| rejection_text(&report));
        out.tried.push(TriedAlternative {
            kind,
            pose: pose_to_xyz_xyzw(&pose),
            world_T_grasp: pose,
            check: report,
            clear,
            rejection,
        });
        if clear && out.chosen.is_none() {
            out.chosen = Some(out.tried.len() - 1);
        }
        Ok(clear && settings.stop_at_first_clear)
    };
    // The approach limit first (a flip keeps the approach axis, so it shares the verdict), then
    // the pose and, with `flip_each`, its flip.
    let try_pose = |out: &mut AlternativesReport,
                    kind: AlternativeKind,
                    pose: Pose|
     -> Result<bool, CollisionError> {
        if let (Some(l), false) = (limit, kind == AlternativeKind::Base) {
            let lean = (pose.rotation * Vector3::z()).angle(&l.down);
            if lean > l.max_angle + 1e-12 {
                out.skipped.push(format!(
                    "{}{}: the approach leans {:.1}° from straight down, over the limit of {:.1}°",
                    kind.describe(),
                    if flip_each { " (and its flip)" } else { "" },
                    lean.to_degrees(),
                    l.max_angle.to_degrees()
                ));
                return Ok(false);
            }
        }
        if !flip_each {
            return try_one(out, kind, pose);
        }
        let flipped = if kind == AlternativeKind::Base {
            AlternativeKind::Flip
        } else {
            AlternativeKind::Flipped {
                of: Box::new(kind.clone()),
            }
        };
        Ok(try_one(out, kind, pose)? || try_one(out, flipped, pose * turn)?)
    };

    if try_pose(&mut out, AlternativeKind::Base, *world_T_grasp)? {
        return Ok(out);
    }
    for (index, g) in other_grasps.iter().enumerate() {
        let kind = AlternativeKind::OtherGrasp {
            index,
            name: g.name.clone(),
        };
        if try_pose(&mut out, kind, g.world_T_grasp)? {
            return Ok(out);
        }
    }
    if let Some((point, axis)) = axis {
        let pi = std::f64::consts::PI;
        let n = (pi / settings.axial_step - 1e-9).ceil() as usize;
        for k in 1..=n {
            let mag = (k as f64 * settings.axial_step).min(pi);
            let signs: &[f64] = if mag >= pi { &[1.0] } else { &[1.0, -1.0] };
            for &sign in signs {
                let angle = sign * mag;
                let pose = rotate_about(&point, &axis, angle) * world_T_grasp;
                if try_pose(&mut out, AlternativeKind::AxialRotation { angle }, pose)? {
                    return Ok(out);
                }
            }
        }
    } else {
        out.skipped
            .push("rotation about a symmetry axis: the object has none".into());
    }
    if flip_each {
        // Done with each alternative above.
    } else if parallel_gripper {
        let flip = world_T_grasp
            * Pose::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
            );
        if try_pose(&mut out, AlternativeKind::Flip, flip)? {
            return Ok(out);
        }
    } else {
        out.skipped
            .push("180° flip: the tool is not a parallel-jaw gripper".into());
    }
    if settings.max_tilt > 0.0 {
        match tilt_axis(world_T_grasp, groups)? {
            Ok((name, u)) => {
                let n = (settings.max_tilt / settings.tilt_step - 1e-9)
                    .ceil()
                    .max(1.0) as usize;
                let o = world_T_grasp.translation.vector;
                for k in 1..=n {
                    let angle = (k as f64 * settings.tilt_step).min(settings.max_tilt);
                    let pose = rotate_about(&o, &u, angle) * world_T_grasp;
                    let kind = AlternativeKind::Tilt {
                        angle,
                        away_from: name.clone(),
                    };
                    if try_pose(&mut out, kind, pose)? {
                        return Ok(out);
                    }
                }
            }
            Err(why) => out.skipped.push(format!("tilt: {why}")),
        }
    } else {
        out.skipped.push("tilt: the largest tilt is 0".into());
    }
    Ok(out)
}

fn rejection_text(r: &DistanceReport) -> String {
    match &r.closest {
        Some(p) => format!(
            "{} – {} at {:.1} mm < margin {:.1} mm",
            p.a,
            p.b,
            1e3 * p.distance,
            1e3 * r.margin
        ),
        None => "collides".into(),
    }
}

/// `T(p) R(axis, angle) T(−p)` in the world.
fn rotate_about(p: &Vector3<f64>, axis: &Unit<Vector3<f64>>, angle: f64) -> Pose {
    let r = UnitQuaternion::from_axis_angle(axis, angle);
    Pose::from_parts(Translation3::from(p - r * p), r)
}

/// The obstacle tilted away from, and the world rotation axis of the tilt.
type TiltAxis = (String, Unit<Vector3<f64>>);

/// The axis that tilts the palm away from the obstacle with the least slack (distance minus its
/// group's margin) that lies across the approach axis: u = n × z, with n pointing from the
/// obstacle to the grasp point. `Err` says why there is none.
fn tilt_axis(
    world_T_grasp: &Pose,
    groups: &[ClearanceGroup],
) -> Result<Result<TiltAxis, String>, CollisionError> {
    let w = Rt::from_pose(world_T_grasp);
    let o = world_T_grasp.translation.vector;
    let z: V3 = world_T_grasp.rotation * Vector3::z();
    let mut best: Option<(f64, String, Unit<Vector3<f64>>)> = None;
    for g in groups {
        for s in flatten(g.obstacles) {
            // Slack of the group's parts against this obstacle (exact distances).
            let mut d = f64::INFINITY;
            for p in &g.parts.parts {
                d = d.min(super::narrow::exact_distance_static(&w, p, s)?);
            }
            let slack = d - g.margin;
            if best.as_ref().is_some_and(|b| slack >= b.0) {
                continue;
            }
            let proj = s
                .part
                .geom
                .shape()
                .project_point(&s.geom_pose, pvec(&o), false);
            let away = o - nvec(proj.point);
            let away = if proj.is_inside { -away } else { away };
            let lateral = away - z * z.dot(&away);
            // Obstacles along the approach axis (the floor under the object) give no direction.
            if lateral.norm() < 0.2 * away.norm().max(1e-12) || lateral.norm() < 1e-9 {
                continue;
            }
            if let Some(u) = Unit::try_new(lateral.cross(&z), 1e-12) {
                best = Some((slack, s.part.name.clone(), u));
            }
        }
    }
    Ok(match best {
        Some((_, name, u)) => Ok((name, u)),
        None => Err("no obstacle lies across the approach axis".into()),
    })
}
