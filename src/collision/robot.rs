//! The arm's collision bodies (URDF primitives, the tool, the camera housing) posed by FK, the
//! self-collision pair list, and per-joint motion bounds for conservative advancement.
//!
//! Like Pinocchio's `GeometryModel`: built once from an immutable [`RobotModel`], used with a
//! per-thread [`CollisionData`] workspace.

use super::narrow::{apply, exact_distance, Part, V3};
use super::shapes::{CameraBody, ToolShapes};
use super::{problems_to_result, CollisionError};
use crate::kinematics::{forward_kinematics, Data};
use crate::model::{JointKind, RobotModel, Rt};
use crate::spatial::Pose;
use rand::{Rng, SeedableRng};

/// How the self-collision pair list is built.
#[derive(Debug, Clone, PartialEq)]
pub struct SelfCollisionSettings {
    /// Random configurations (uniform within the joint limits; continuous joints over [−π, π])
    /// used to find pairs that touch in every configuration. 0 disables that search.
    pub samples: usize,
    pub seed: u64,
    /// A pair counts as touching when its distance is at most this (m). Pairs closer than the
    /// self-collision margin in every configuration can never meet it, so keep this at least
    /// that margin (the default equals the default margin).
    pub contact_tolerance: f64,
    /// Further pairs to skip, by body name (link names, the tool `gripper` / `suction`, `camera`).
    pub extra_exclusions: Vec<(String, String)>,
}

impl Default for SelfCollisionSettings {
    fn default() -> Self {
        SelfCollisionSettings {
            samples: 1000,
            seed: 0,
            contact_tolerance: 0.002,
            extra_exclusions: Vec::new(),
        }
    }
}

impl SelfCollisionSettings {
    pub fn validate(&self) -> Result<(), CollisionError> {
        let mut problems = Vec::new();
        if !self.contact_tolerance.is_finite() {
            problems.push(format!(
                "contact_tolerance must be finite (got {})",
                self.contact_tolerance
            ));
        }
        problems_to_result(problems)
    }
}

/// Why a body pair is not checked for self-collision.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ExclusionReason {
    /// Parent and child in the chain (their housings overlap by construction).
    Adjacent,
    /// No moving joint between them: their distance never changes.
    Rigid,
    /// In contact in every sampled configuration (like MoveIt's "Always").
    AlwaysInContact { samples: usize },
    /// Asked for by the caller.
    User,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExcludedPair {
    pub a: String,
    pub b: String,
    pub reason: ExclusionReason,
}

/// One rigid body of the arm: all its parts are posed in the frame of the moving joint it
/// follows (the base when `joint` is `None`).
#[derive(Debug, Clone)]
pub(crate) struct Body {
    pub name: String,
    pub joint: Option<usize>,
    pub parts: Vec<Part>,
    /// Bounding sphere in the joint frame.
    pub center: V3,
    pub radius: f64,
    /// lever[i] bounds |dp/dq_i| over every point p of the body and every configuration.
    pub lever: Vec<f64>,
}

impl Body {
    /// Index into [`CollisionData::world_T_frame`].
    #[inline]
    pub(crate) fn frame(&self) -> usize {
        self.joint.map_or(0, |j| j + 1)
    }
}

#[derive(Debug, Clone)]
pub(crate) struct SelfPair {
    pub a: usize,
    pub b: usize,
    /// Bound of the relative motion of the two bodies per unit |Δq_i|.
    pub lever: Vec<f64>,
}

/// The arm's collision geometry for one [`RobotModel`], tool and camera.
#[derive(Debug, Clone)]
pub struct RobotGeometry {
    model_name: String,
    dof: usize,
    n_links: usize,
    pub(crate) bodies: Vec<Body>,
    pub(crate) pairs: Vec<SelfPair>,
    /// Body pairs not checked for self-collision, and why.
    pub excluded: Vec<ExcludedPair>,
}

/// Workspace of the collision queries on a robot (FK and posed frames). One per thread.
#[derive(Debug, Clone)]
pub struct CollisionData {
    pub(crate) kin: Data,
    /// `world_T_frame`: index 0 is the base, index j + 1 is joint j's frame.
    pub(crate) world_T_frame: Vec<Rt>,
}

impl CollisionData {
    pub fn new(model: &RobotModel) -> CollisionData {
        CollisionData {
            kin: Data::new(model),
            world_T_frame: vec![Rt::IDENTITY; model.dof() + 1],
        }
    }

    /// Runs FK and poses every joint frame in the world.
    pub(crate) fn update(
        &mut self,
        model: &RobotModel,
        world_T_base: &Rt,
        q: &[f64],
    ) -> Result<(), CollisionError> {
        forward_kinematics(model, &mut self.kin, q)?;
        self.world_T_frame[0] = *world_T_base;
        for (j, f) in self.kin.frames.iter().enumerate() {
            self.world_T_frame[j + 1] = world_T_base.compose(f);
        }
        Ok(())
    }
}

impl RobotGeometry {
    /// Builds the bodies from `model.links[*].shapes` (meshes are an error naming the link), the
    /// tool (parts in the TCP frame, e.g. [`ToolShapes::new`]; the TCP is `model`'s) and the
    /// camera housing, then the self-collision pairs: every pair minus adjacent and rigidly
    /// connected ones, those touching in every sampled configuration, and the caller's.
    pub fn new(
        model: &RobotModel,
        tool: Option<&ToolShapes>,
        camera: Option<&CameraBody>,
        settings: &SelfCollisionSettings,
    ) -> Result<RobotGeometry, CollisionError> {
        settings.validate()?;
        let dof = model.dof();
        let last = dof - 1;
        let mut bodies: Vec<Body> = Vec::new();
        // Chain index of each body's link (tool and camera count as children of the tip link).
        let mut chain_pos: Vec<usize> = Vec::new();
        for (li, link) in model.links.iter().enumerate() {
            if link.shapes.is_empty() {
                continue;
            }
            let mut parts = Vec::new();
            for s in &link.shapes {
                let prim = super::Primitive::from_link_geometry(&link.name, &s.geometry)?;
                parts.push(Part::new(
                    &link.name,
                    prim,
                    link.offset.compose(&s.link_T_shape),
                )?);
            }
            bodies.push(Body::new(&link.name, link.after_joint, parts));
            chain_pos.push(li);
        }
        let tip_pos = model.links.len() - 1;
        if let Some(tool) = tool {
            let name = tool
                .parts
                .first()
                .and_then(|p| p.name.split('.').next())
                .unwrap_or("tool")
                .to_string();
            let mut parts = Vec::new();
            for p in &tool.parts {
                parts.push(Part::new(
                    &p.name,
                    p.primitive,
                    model.last_T_tcp.compose(&p.frame_T_part),
                )?);
            }
            if !parts.is_empty() {
                bodies.push(Body::new(&name, Some(last), parts));
                chain_pos.push(tip_pos + 1);
            }
        }
        if let Some(cam) = camera {
            let p = cam.part(&Pose::identity())?;
            let part = Part::new(
                &p.name,
                p.primitive,
                model.last_T_tip.compose(&Rt::from_pose(&p.pose)),
            )?;
            bodies.push(Body::new("camera", Some(last), vec![part]));
            chain_pos.push(tip_pos + 1);
        }
        for i in 0..bodies.len() {
            for j in 0..i {
                if bodies[i].name == bodies[j].name {
                    return Err(CollisionError::InvalidShape {
                        what: format!("robot body '{}'", bodies[i].name),
                        problem: "the name is used twice (tool or camera named like a link)".into(),
                    });
                }
            }
        }
        for b in &mut bodies {
            b.lever = lever_arms(model, b)?;
        }

        let known: Vec<String> = bodies.iter().map(|b| b.name.clone()).collect();
        let find = |n: &str| -> Result<usize, CollisionError> {
            known
                .iter()
                .position(|k| k == n)
                .ok_or_else(|| CollisionError::UnknownName {
                    role: "robot body in a self-collision exclusion",
                    name: n.to_string(),
                    known: known.clone(),
                })
        };
        let mut user = Vec::new();
        for (a, b) in &settings.extra_exclusions {
            user.push((find(a)?, find(b)?));
        }

        let mut excluded = Vec::new();
        let mut candidates = Vec::new();
        for b in 0..bodies.len() {
            for a in 0..b {
                let reason = if bodies[a].joint == bodies[b].joint {
                    Some(ExclusionReason::Rigid)
                } else if chain_pos[a].abs_diff(chain_pos[b]) == 1 {
                    Some(ExclusionReason::Adjacent)
                } else if user
                    .iter()
                    .any(|&(x, y)| (x, y) == (a, b) || (x, y) == (b, a))
                {
                    Some(ExclusionReason::User)
                } else {
                    None
                };
                match reason {
                    Some(reason) => excluded.push(ExcludedPair {
                        a: bodies[a].name.clone(),
                        b: bodies[b].name.clone(),
                        reason,
                    }),
                    None => candidates.push((a, b)),
                }
            }
        }

        let always = always_in_contact(model, &bodies, &candidates, settings)?;
        let mut pairs = Vec::new();
        for (k, &(a, b)) in candidates.iter().enumerate() {
            if always[k] {
                excluded.push(ExcludedPair {
                    a: bodies[a].name.clone(),
                    b: bodies[b].name.clone(),
                    reason: ExclusionReason::AlwaysInContact {
                        samples: settings.samples,
                    },
                });
                continue;
            }
            // Joints at or before the first body's move both bodies alike.
            let first = bodies[a].joint.min(bodies[b].joint);
            let hi = if bodies[a].joint <= bodies[b].joint {
                b
            } else {
                a
            };
            let lever = bodies[hi]
                .lever
                .iter()
                .enumerate()
                .map(|(i, &l)| {
                    if first.is_some_and(|f| i <= f) {
                        0.0
                    } else {
                        l
                    }
                })
                .collect();
            pairs.push(SelfPair { a, b, lever });
        }

        Ok(RobotGeometry {
            model_name: model.name.clone(),
            dof,
            n_links: model.links.len(),
            bodies,
            pairs,
            excluded,
        })
    }

    /// Names of the bodies (links with shapes, then the tool, then `camera`).
    pub fn body_names(&self) -> Vec<&str> {
        self.bodies.iter().map(|b| b.name.as_str()).collect()
    }

    /// The checked self-collision pairs, by body name.
    pub fn self_collision_pairs(&self) -> Vec<(&str, &str)> {
        self.pairs
            .iter()
            .map(|p| {
                (
                    self.bodies[p.a].name.as_str(),
                    self.bodies[p.b].name.as_str(),
                )
            })
            .collect()
    }

    /// Per-body bound on the speed of any of its points per unit joint speed, |dp/dq_i| (m/rad
    /// or m/m), as used for conservative advancement.
    pub fn lever_arms(&self) -> Vec<(&str, &[f64])> {
        self.bodies
            .iter()
            .map(|b| (b.name.as_str(), b.lever.as_slice()))
            .collect()
    }

    pub(crate) fn check_model(&self, model: &RobotModel) -> Result<(), CollisionError> {
        if model.name != self.model_name
            || model.dof() != self.dof
            || model.links.len() != self.n_links
        {
            return Err(CollisionError::ModelMismatch {
                built: self.model_name.clone(),
                built_dof: self.dof,
                built_links: self.n_links,
                given: model.name.clone(),
                given_dof: model.dof(),
                given_links: model.links.len(),
            });
        }
        Ok(())
    }

    pub(crate) fn body_index(&self, name: &str) -> Result<usize, CollisionError> {
        self.bodies
            .iter()
            .position(|b| b.name == name)
            .ok_or_else(|| CollisionError::UnknownName {
                role: "robot body",
                name: name.to_string(),
                known: self.bodies.iter().map(|b| b.name.clone()).collect(),
            })
    }
}

impl Body {
    fn new(name: &str, joint: Option<usize>, parts: Vec<Part>) -> Body {
        // Bounding sphere around the centroid of the part centres.
        let n = parts.len() as f64;
        let center = parts.iter().map(|p| p.center).sum::<V3>() / n;
        let radius = parts
            .iter()
            .map(|p| (p.center - center).norm() + p.radius)
            .fold(0.0, f64::max);
        Body {
            name: name.to_string(),
            joint,
            parts,
            center,
            radius,
            lever: Vec::new(),
        }
    }
}

/// Upper bounds of |dp/dq_i| for points p of `body`, valid in every configuration: the
/// distance from joint i's axis to the body, bounded by the chain's constant segment lengths.
fn lever_arms(model: &RobotModel, body: &Body) -> Result<Vec<f64>, CollisionError> {
    let n = model.dof();
    let mut lever = vec![0.0; n];
    let Some(j) = body.joint else {
        return Ok(lever);
    };
    // Extent of the body around joint j's origin and around its axis (z of frame j).
    let mut full: f64 = 0.0;
    let mut radial: f64 = 0.0;
    for p in &body.parts {
        for (c, r) in &p.cover {
            full = full.max(c.norm() + r);
            radial = radial.max((c.x * c.x + c.y * c.y).sqrt() + r);
        }
    }
    // Largest prismatic travel after each joint frame (0 for revolute joints).
    let mut travel = vec![0.0; n];
    for (i, tr) in travel.iter_mut().enumerate() {
        if model.kinds[i] == JointKind::Prismatic {
            let l = &model.limits[i];
            let m = l.lower.abs().max(l.upper.abs());
            if !m.is_finite() {
                return Err(CollisionError::UnboundedPrismatic {
                    joint: model.joint_names[i].clone(),
                });
            }
            *tr = m;
        }
    }
    for i in 0..=j {
        if model.kinds[i] == JointKind::Prismatic {
            lever[i] = 1.0;
            continue;
        }
        if i == j {
            lever[i] = radial;
            continue;
        }
        let t = model.origins[i + 1].translation;
        let mut r = (t.x * t.x + t.y * t.y).sqrt() + travel[i + 1];
        r += ((i + 2)..=j)
            .map(|m| model.origins[m].translation.norm() + travel[m])
            .sum::<f64>();
        lever[i] = r + full;
    }
    Ok(lever)
}

/// For each candidate pair, whether it touched in every sampled configuration.
fn always_in_contact(
    model: &RobotModel,
    bodies: &[Body],
    candidates: &[(usize, usize)],
    settings: &SelfCollisionSettings,
) -> Result<Vec<bool>, CollisionError> {
    let mut always = vec![settings.samples > 0; candidates.len()];
    if settings.samples == 0 || candidates.is_empty() {
        return Ok(always);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(settings.seed);
    let mut data = CollisionData::new(model);
    let mut q = vec![0.0; model.dof()];
    for _ in 0..settings.samples {
        if !always.iter().any(|&a| a) {
            break;
        }
        for (v, l) in q.iter_mut().zip(&model.limits) {
            let (lo, hi) = if l.lower.is_finite() && l.upper.is_finite() {
                (l.lower, l.upper)
            } else {
                (-std::f64::consts::PI, std::f64::consts::PI)
            };
            *v = if hi > lo {
                rng.random_range(lo..=hi)
            } else {
                lo
            };
        }
        data.update(model, &Rt::IDENTITY, &q)?;
        for (k, &(a, b)) in candidates.iter().enumerate() {
            if !always[k] {
                continue;
            }
            let d = body_distance(&data, &bodies[a], &bodies[b])?;
            if d > settings.contact_tolerance {
                always[k] = false;
            }
        }
    }
    Ok(always)
}

/// Exact minimum distance between two bodies at the posed frames of `data`.
pub(crate) fn body_distance(
    data: &CollisionData,
    a: &Body,
    b: &Body,
) -> Result<f64, CollisionError> {
    let wa = &data.world_T_frame[a.frame()];
    let wb = &data.world_T_frame[b.frame()];
    let mut best = f64::INFINITY;
    for pa in &a.parts {
        let ca = apply(wa, &pa.center);
        for pb in &b.parts {
            let cb = apply(wb, &pb.center);
            if (ca - cb).norm() - pa.radius - pb.radius >= best {
                continue;
            }
            best = best.min(exact_distance(wa, pa, wb, pb)?);
        }
    }
    Ok(best)
}
