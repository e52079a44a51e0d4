//! Alternatives for a colliding grasp, tried in order of cost:
//! 1. the caller's other grasp frames for the object (in the caller's order);
//! 2. for objects symmetric about an axis, rotations about that axis (±step, ±2·step, …);
//! 3. for a parallel-jaw gripper, the 180° flip about the approach axis;
//! 4. tilts of the approach direction away from the nearest wall (rotation about the grasp
//!    point, palm away from the wall), in steps up to a maximum angle.
//!
//! Each candidate gets a [`DistanceReport`] from [`check_tool_pose`]; the first clear one is
//! chosen. When none is clear the caller moves on to the next-ranked object.

use super::narrow::{nvec, pvec, V3};
use super::pose_check::{check_tool_pose, flatten, PoseCheckSettings};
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

#[derive(Debug, Clone, PartialEq)]
pub struct AlternativeSettings {
    /// Safety margin of every pose check (m).
    pub margin: f64,
    /// Step of the rotations about the symmetry axis (rad).
    pub axial_step: f64,
    /// Step of the tilts (rad).
    pub tilt_step: f64,
    /// Largest tilt of the approach direction (rad).
    pub max_tilt: f64,
    /// Stop at the first clear alternative (otherwise all are tried and reported).
    pub stop_at_first_clear: bool,
}

impl Default for AlternativeSettings {
    fn default() -> Self {
        AlternativeSettings {
            margin: 0.005,
            axial_step: 15f64.to_radians(),
            tilt_step: 5f64.to_radians(),
            max_tilt: 30f64.to_radians(),
            stop_at_first_clear: true,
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
        problems_to_result(problems)
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum AlternativeKind {
    Base,
    OtherGrasp { index: usize },
    AxialRotation { angle: f64 },
    Flip,
    Tilt { angle: f64, away_from: String },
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

impl AlternativesReport {
    pub fn chosen_pose(&self) -> Option<&Pose> {
        self.chosen.map(|i| &self.tried[i].world_T_grasp)
    }
}

/// Tries `world_T_grasp`, then its alternatives in order of cost (see the module docs), for the
/// tool `tool` (build it open; a parallel-gripper tool enables the flip) against `obstacles`
/// (put neighbouring objects in an [`ObstacleSet`] too).
pub fn rank_grasp_alternatives(
    world_T_grasp: &Pose,
    other_grasps: &[Pose],
    symmetry: &GraspSymmetry,
    tool: &ToolShapes,
    obstacles: &[&ObstacleSet],
    settings: &AlternativeSettings,
) -> Result<AlternativesReport, CollisionError> {
    settings.validate()?;
    check_pose_finite("world_T_grasp", world_T_grasp)?;
    for (i, g) in other_grasps.iter().enumerate() {
        check_pose_finite(&format!("other_grasps[{i}]"), g)?;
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
    let check = PoseCheckSettings {
        margin: settings.margin,
    };
    let mut out = AlternativesReport {
        tried: Vec::new(),
        chosen: None,
        skipped: Vec::new(),
    };
    // Returns true when the search should stop.
    let try_pose = |out: &mut AlternativesReport,
                    kind: AlternativeKind,
                    pose: Pose|
     -> Result<bool, CollisionError> {
        let report = check_tool_pose(tool, &pose, obstacles, &check)?;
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

    if try_pose(&mut out, AlternativeKind::Base, *world_T_grasp)? {
        return Ok(out);
    }
    for (index, g) in other_grasps.iter().enumerate() {
        if try_pose(&mut out, AlternativeKind::OtherGrasp { index }, *g)? {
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
    if tool.is_parallel_gripper() {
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
        match tilt_axis(world_T_grasp, tool, obstacles)? {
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

/// The axis that tilts the palm away from the nearest obstacle with a direction across the
/// approach axis: u = n × z, with n pointing from the obstacle to the grasp point. `Err` says
/// why there is none.
fn tilt_axis(
    world_T_grasp: &Pose,
    tool: &ToolShapes,
    obstacles: &[&ObstacleSet],
) -> Result<Result<TiltAxis, String>, CollisionError> {
    let obs = flatten(obstacles);
    let w = Rt::from_pose(world_T_grasp);
    let o = world_T_grasp.translation.vector;
    let z: V3 = world_T_grasp.rotation * Vector3::z();
    let mut best: Option<(f64, String, Unit<Vector3<f64>>)> = None;
    for s in &obs {
        // Distance of the tool to this obstacle (exact, over the tool's parts).
        let mut d = f64::INFINITY;
        for p in &tool.parts {
            d = d.min(super::narrow::exact_distance_static(&w, p, s)?);
        }
        if best.as_ref().is_some_and(|b| d >= b.0) {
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
            best = Some((d, s.part.name.clone(), u));
        }
    }
    Ok(match best {
        Some((_, name, u)) => Ok((name, u)),
        None => Err("no obstacle lies across the approach axis".into()),
    })
}
