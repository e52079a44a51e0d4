//! A whole joint trajectory (or one configuration): every link, the tool and the camera against
//! the static obstacles, plus self-collision between the checked body pairs.
//!
//! Between samples the motion is taken as linear in joint space. The check walks the trajectory
//! by conservative advancement: at a checked configuration q_a every body k has a clearance
//! d_k (a lower bound, exact for the pairs that matter); a point of body k moves by at most
//! Σ_i lever_ik |q_i − q_a,i| (see [`RobotGeometry::lever_arms`]), and along linear segments the
//! largest |q_i − q_a,i| is reached at a sample. The walk skips samples while every body's
//! possible motion stays within its budget max(d_k − margin/2, margin/2), and inserts an
//! interpolated configuration inside a segment when the budget runs out there. So, between
//! checked configurations, nothing moves closer than half the margin to anything it was
//! clear of, and no body moves more than half the margin when it is already near.
//!
//! Reported: the first checked configuration that violates a margin (time, pair) or, when clear,
//! the minimum distance over the checked configurations and a lower bound over the whole path.

use super::narrow::{
    apply, axis_lower_bound, exact_distance, exact_distance_static, pair_details, StaticPart,
};
use super::pose_check::{flatten, static_pair_report};
use super::robot::{CollisionData, RobotGeometry};
use super::scene::ObstacleSet;
use super::shapes::check_pose_finite;
use super::{check_margin, problems_to_result, CollisionError, DistanceReport, PairReport};
use crate::model::{RobotModel, Rt};
use crate::spatial::Pose;

/// Bounds below this are refined to covering spheres even when no exact distance is needed:
/// tighter clearances mean longer steps.
const REFINE_BELOW: f64 = 0.1;

#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryCheckSettings {
    /// Bodies (links, tool, camera) against static obstacles (m).
    pub margin: f64,
    /// Between checked body pairs of the arm (m). The default is 2 mm: the AUBO-i3's estimated
    /// capsules come within 4 mm of each other at q = 0. Keep it at most the
    /// [`super::SelfCollisionSettings::contact_tolerance`] the pair list was built with.
    pub self_collision_margin: f64,
    pub check_self_collision: bool,
    /// Stop at the first checked configuration in collision (the report then covers the
    /// trajectory up to there).
    pub stop_at_first_collision: bool,
    /// (body, obstacle) pairs that may touch, e.g. ("panda_link0", "table") for the mounting
    /// surface. Names are checked.
    pub allowed_contacts: Vec<(String, String)>,
}

impl Default for TrajectoryCheckSettings {
    fn default() -> Self {
        TrajectoryCheckSettings {
            margin: 0.005,
            self_collision_margin: 0.002,
            check_self_collision: true,
            stop_at_first_collision: true,
            allowed_contacts: Vec::new(),
        }
    }
}

impl TrajectoryCheckSettings {
    pub fn validate(&self) -> Result<(), CollisionError> {
        let mut problems = Vec::new();
        check_margin(&mut problems, "margin", self.margin);
        check_margin(
            &mut problems,
            "self_collision_margin",
            self.self_collision_margin,
        );
        problems_to_result(problems)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PairKind {
    /// A body of the arm against a static obstacle.
    Static,
    /// Two bodies of the arm.
    SelfCollision,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TrajectoryStatus {
    Clear,
    Collision,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CollisionEvent {
    pub time: f64,
    /// The configuration lies on the segment from sample `segment` to `segment + 1`, at
    /// `fraction` of it (0 = on the sample).
    pub segment: usize,
    pub fraction: f64,
    pub kind: PairKind,
    pub pair: PairReport,
    pub q: Vec<f64>,
    /// The previous checked configuration (clear): the margin may already have been violated
    /// after it by up to half the margin.
    pub previous_checked_time: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrajectoryReport {
    pub status: TrajectoryStatus,
    pub margin: f64,
    pub self_collision_margin: f64,
    pub first_collision: Option<CollisionEvent>,
    /// Checked configurations in collision (1 when stopping at the first).
    pub colliding_configurations: usize,
    /// Minimum static distance over the checked configurations (m), its pair and time.
    pub min_distance: f64,
    pub closest: Option<PairReport>,
    pub closest_time: Option<f64>,
    pub min_self_distance: f64,
    pub closest_self: Option<PairReport>,
    pub closest_self_time: Option<f64>,
    /// Lower bound of every static distance along the checked part of the path, between checked
    /// configurations too (>= margin / 2 when the status is clear).
    pub clearance_lower_bound: f64,
    pub self_clearance_lower_bound: f64,
    pub samples: usize,
    pub checked_configurations: usize,
    /// Of those, how many lie strictly between two samples.
    pub interpolated_configurations: usize,
}

/// Static and self-collision distances of one configuration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ConfigurationReport {
    pub collides: bool,
    pub obstacles: DistanceReport,
    pub self_collision: DistanceReport,
}

/// The smallest exact distance found in one evaluation.
#[derive(Debug, Clone, Copy)]
struct Best {
    d: f64,
    /// Static: (body, part, obstacle); self: (pair, part a, part b).
    idx: (usize, usize, usize),
}

impl Best {
    const NONE: Best = Best {
        d: f64::INFINITY,
        idx: (usize::MAX, 0, 0),
    };
    fn found(&self) -> bool {
        self.idx.0 != usize::MAX
    }
}

/// Per-check context: flattened obstacles and the allowed-contact mask.
struct Scene<'a> {
    obs: Vec<&'a StaticPart>,
    /// allowed[body * obs.len() + obstacle]
    allowed: Vec<bool>,
}

impl<'a> Scene<'a> {
    fn new(
        geom: &RobotGeometry,
        sets: &[&'a ObstacleSet],
        allowed_contacts: &[(String, String)],
    ) -> Result<Scene<'a>, CollisionError> {
        let obs = flatten(sets);
        let mut allowed = vec![false; geom.bodies.len() * obs.len()];
        for (b, o) in allowed_contacts {
            let bi = geom.body_index(b)?;
            let matches: Vec<usize> = (0..obs.len()).filter(|&i| obs[i].part.name == *o).collect();
            if matches.is_empty() {
                return Err(CollisionError::UnknownName {
                    role: "obstacle in allowed_contacts",
                    name: o.clone(),
                    known: obs.iter().map(|s| s.part.name.clone()).collect(),
                });
            }
            for oi in matches {
                allowed[bi * obs.len() + oi] = true;
            }
        }
        Ok(Scene { obs, allowed })
    }
}

/// Reusable buffers of the evaluations.
struct Scratch {
    body_d: Vec<f64>,
    pair_d: Vec<f64>,
    /// Body-level lower bounds, [body * n_obs + obstacle] (INFINITY where allowed).
    lbs: Vec<f64>,
    pair_lbs: Vec<f64>,
}

impl Scratch {
    fn new(geom: &RobotGeometry, scene: &Scene) -> Scratch {
        Scratch {
            body_d: vec![0.0; geom.bodies.len()],
            pair_d: vec![0.0; geom.pairs.len()],
            lbs: vec![0.0; geom.bodies.len() * scene.obs.len()],
            pair_lbs: vec![0.0; geom.pairs.len()],
        }
    }
}

fn argmin(v: &[f64]) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, &x) in v.iter().enumerate() {
        if best.is_none_or(|(_, b)| x < b) {
            best = Some((i, x));
        }
    }
    best.map(|(i, _)| i)
}

/// Static clearances of every body at the posed frames of `data` into `sc.body_d` (lower
/// bounds; exact for pairs that can beat `best` or break the margin). Updates `best`.
/// The pair with the smallest bound goes first, so `best` prunes the rest early.
fn eval_static(
    geom: &RobotGeometry,
    data: &CollisionData,
    scene: &Scene,
    margin: f64,
    best: &mut Best,
    sc: &mut Scratch,
) -> Result<(), CollisionError> {
    let n_obs = scene.obs.len();
    for (k, body) in geom.bodies.iter().enumerate() {
        let bc = apply(&data.world_T_frame[body.frame()], &body.center);
        for (oi, o) in scene.obs.iter().enumerate() {
            sc.lbs[k * n_obs + oi] = if scene.allowed[k * n_obs + oi] {
                f64::INFINITY
            } else {
                o.signed_point_distance(&bc) - body.radius
            };
        }
        sc.body_d[k] = f64::INFINITY;
    }
    let first = argmin(&sc.lbs);
    if let Some(f) = first {
        refine_static(geom, data, scene, margin, best, sc, f)?;
    }
    for idx in 0..sc.lbs.len() {
        if Some(idx) != first {
            refine_static(geom, data, scene, margin, best, sc, idx)?;
        }
    }
    Ok(())
}

fn refine_static(
    geom: &RobotGeometry,
    data: &CollisionData,
    scene: &Scene,
    margin: f64,
    best: &mut Best,
    sc: &mut Scratch,
    idx: usize,
) -> Result<(), CollisionError> {
    let n_obs = scene.obs.len();
    let (k, oi) = (idx / n_obs, idx % n_obs);
    let lb = sc.lbs[idx];
    if lb == f64::INFINITY {
        return Ok(());
    }
    let dk = &mut sc.body_d[k];
    if lb >= best.d.max(margin).max(REFINE_BELOW) {
        *dk = dk.min(lb);
        return Ok(());
    }
    let body = &geom.bodies[k];
    let w = &data.world_T_frame[body.frame()];
    let o = scene.obs[oi];
    for (pi, part) in body.parts.iter().enumerate() {
        let exact_below = best.d.max(margin);
        let lb = o.signed_point_distance(&apply(w, &part.center)) - part.radius;
        if lb >= exact_below.max(REFINE_BELOW) {
            *dk = dk.min(lb);
            continue;
        }
        let lb = o.cover_lower_bound(w, part);
        if lb >= exact_below {
            *dk = dk.min(lb);
            continue;
        }
        let lb = lb.max(axis_lower_bound(w, part, &Rt::IDENTITY, &o.part));
        if lb >= exact_below {
            *dk = dk.min(lb);
            continue;
        }
        let d = exact_distance_static(w, part, o)?;
        *dk = dk.min(d);
        if d < best.d {
            *best = Best {
                d,
                idx: (k, pi, oi),
            };
        }
    }
    Ok(())
}

/// Distances of the self-collision pairs into `sc.pair_d` (lower bounds; exact where they can
/// beat `best` or break the margin). Updates `best`.
fn eval_self(
    geom: &RobotGeometry,
    data: &CollisionData,
    margin: f64,
    best: &mut Best,
    sc: &mut Scratch,
) -> Result<(), CollisionError> {
    for (k, pair) in geom.pairs.iter().enumerate() {
        let (a, b) = (&geom.bodies[pair.a], &geom.bodies[pair.b]);
        let ca = apply(&data.world_T_frame[a.frame()], &a.center);
        let cb = apply(&data.world_T_frame[b.frame()], &b.center);
        sc.pair_lbs[k] = (ca - cb).norm() - a.radius - b.radius;
    }
    let first = argmin(&sc.pair_lbs);
    if let Some(f) = first {
        refine_self(geom, data, margin, best, sc, f)?;
    }
    for k in 0..geom.pairs.len() {
        if Some(k) != first {
            refine_self(geom, data, margin, best, sc, k)?;
        }
    }
    Ok(())
}

fn refine_self(
    geom: &RobotGeometry,
    data: &CollisionData,
    margin: f64,
    best: &mut Best,
    sc: &mut Scratch,
    k: usize,
) -> Result<(), CollisionError> {
    let lb = sc.pair_lbs[k];
    if lb >= best.d.max(margin).max(REFINE_BELOW) {
        sc.pair_d[k] = lb;
        return Ok(());
    }
    let pair = &geom.pairs[k];
    let (a, b) = (&geom.bodies[pair.a], &geom.bodies[pair.b]);
    let wa = &data.world_T_frame[a.frame()];
    let wb = &data.world_T_frame[b.frame()];
    let mut dk = f64::INFINITY;
    for (ia, pa) in a.parts.iter().enumerate() {
        let ca = apply(wa, &pa.center);
        for (ib, pb) in b.parts.iter().enumerate() {
            let exact_below = best.d.max(margin);
            let lb = (ca - apply(wb, &pb.center)).norm() - pa.radius - pb.radius;
            if lb >= exact_below {
                dk = dk.min(lb);
                continue;
            }
            // Sphere/capsule pairs are exact and cheap; others get a separating-axis bound.
            if pa.round.is_none() || pb.round.is_none() {
                let lb = lb.max(axis_lower_bound(wa, pa, wb, pb));
                if lb >= exact_below {
                    dk = dk.min(lb);
                    continue;
                }
            }
            let d = exact_distance(wa, pa, wb, pb)?;
            dk = dk.min(d);
            if d < best.d {
                *best = Best {
                    d,
                    idx: (k, ia, ib),
                };
            }
        }
    }
    sc.pair_d[k] = dk;
    Ok(())
}

fn static_report(
    geom: &RobotGeometry,
    data: &CollisionData,
    scene: &Scene,
    best: &Best,
) -> Result<Option<PairReport>, CollisionError> {
    if !best.found() {
        return Ok(None);
    }
    let (k, pi, oi) = best.idx;
    let body = &geom.bodies[k];
    let mut r = static_pair_report(
        &data.world_T_frame[body.frame()],
        &body.parts[pi],
        scene.obs[oi],
    )?;
    r.distance = best.d;
    Ok(Some(r))
}

fn self_report(
    geom: &RobotGeometry,
    data: &CollisionData,
    best: &Best,
) -> Result<Option<PairReport>, CollisionError> {
    if !best.found() {
        return Ok(None);
    }
    let (k, ia, ib) = best.idx;
    let pair = &geom.pairs[k];
    let (a, b) = (&geom.bodies[pair.a], &geom.bodies[pair.b]);
    let (_, pa, pb) = pair_details(
        &data.world_T_frame[a.frame()],
        &a.parts[ia],
        &data.world_T_frame[b.frame()],
        &b.parts[ib],
    )?;
    Ok(Some(PairReport {
        a: a.parts[ia].name.clone(),
        b: b.parts[ib].name.clone(),
        distance: best.d,
        point_a: [pa.x, pa.y, pa.z],
        point_b: [pb.x, pb.y, pb.z],
    }))
}

fn checked_pose(what: &str, p: &Pose) -> Result<Rt, CollisionError> {
    check_pose_finite(what, p)?;
    Ok(Rt::from_pose(p))
}

/// Static obstacles and self-collision at one configuration `q`, exact minimum distances.
pub fn check_configuration(
    model: &RobotModel,
    geom: &RobotGeometry,
    data: &mut CollisionData,
    world_T_base: &Pose,
    q: &[f64],
    obstacles: &[&ObstacleSet],
    settings: &TrajectoryCheckSettings,
) -> Result<ConfigurationReport, CollisionError> {
    settings.validate()?;
    geom.check_model(model)?;
    if q.len() != model.dof() {
        return Err(CollisionError::BadSample {
            index: 0,
            problem: format!("expected {} joint values, got {}", model.dof(), q.len()),
        });
    }
    if let Some(i) = q.iter().position(|v| !v.is_finite()) {
        return Err(CollisionError::BadSample {
            index: 0,
            problem: format!("q[{i}] is not finite ({})", q[i]),
        });
    }
    let scene = Scene::new(geom, obstacles, &settings.allowed_contacts)?;
    let mut sc = Scratch::new(geom, &scene);
    data.update(model, &checked_pose("world_T_base", world_T_base)?, q)?;
    let mut bs = Best::NONE;
    eval_static(geom, data, &scene, settings.margin, &mut bs, &mut sc)?;
    let mut bself = Best::NONE;
    if settings.check_self_collision {
        eval_self(
            geom,
            data,
            settings.self_collision_margin,
            &mut bself,
            &mut sc,
        )?;
    }
    let obstacles = DistanceReport {
        margin: settings.margin,
        collides: bs.d < settings.margin,
        min_distance: bs.d,
        closest: static_report(geom, data, &scene, &bs)?,
    };
    let self_collision = DistanceReport {
        margin: settings.self_collision_margin,
        collides: bself.d < settings.self_collision_margin,
        min_distance: bself.d,
        closest: self_report(geom, data, &bself)?,
    };
    Ok(ConfigurationReport {
        collides: obstacles.collides || self_collision.collides,
        obstacles,
        self_collision,
    })
}

/// Checks a joint trajectory given as (time, q) samples, linear in joint space between samples.
/// Times must not decrease; every q must have the model's number of joints.
pub fn check_trajectory<Q: AsRef<[f64]>>(
    model: &RobotModel,
    geom: &RobotGeometry,
    data: &mut CollisionData,
    world_T_base: &Pose,
    samples: &[(f64, Q)],
    obstacles: &[&ObstacleSet],
    settings: &TrajectoryCheckSettings,
) -> Result<TrajectoryReport, CollisionError> {
    settings.validate()?;
    geom.check_model(model)?;
    let world_T_base = checked_pose("world_T_base", world_T_base)?;
    let n = model.dof();
    for (index, (t, q)) in samples.iter().enumerate() {
        let q = q.as_ref();
        let problem = if q.len() != n {
            Some(format!("expected {n} joint values, got {}", q.len()))
        } else if !t.is_finite() {
            Some(format!("time is not finite ({t})"))
        } else if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            Some(format!("q[{i}] is not finite ({})", q[i]))
        } else if index > 0 && *t < samples[index - 1].0 {
            Some(format!(
                "time {t} is before the previous sample's {}",
                samples[index - 1].0
            ))
        } else {
            None
        };
        if let Some(problem) = problem {
            return Err(CollisionError::BadSample { index, problem });
        }
    }
    let blocks = Blocks::new(samples, n);
    let scene = Scene::new(geom, obstacles, &settings.allowed_contacts)?;
    let mut sc = Scratch::new(geom, &scene);
    let (margin, smargin) = (settings.margin, settings.self_collision_margin);
    let check_self = settings.check_self_collision;

    let mut report = TrajectoryReport {
        status: TrajectoryStatus::Clear,
        margin,
        self_collision_margin: smargin,
        first_collision: None,
        colliding_configurations: 0,
        min_distance: f64::INFINITY,
        closest: None,
        closest_time: None,
        min_self_distance: f64::INFINITY,
        closest_self: None,
        closest_self_time: None,
        clearance_lower_bound: f64::INFINITY,
        self_clearance_lower_bound: f64::INFINITY,
        samples: samples.len(),
        checked_configurations: 0,
        interpolated_configurations: 0,
    };
    if samples.is_empty() {
        return Ok(report);
    }

    let np = if check_self { geom.pairs.len() } else { 0 };
    let mut w: Vec<f64> = vec![0.0; n];
    let mut dev: Vec<f64> = vec![0.0; n];
    let mut step_dev: Vec<f64> = vec![0.0; n];
    let mut qa = samples[0].1.as_ref().to_vec();
    let mut q_next = qa.clone();
    // The anchor: on segment `seg` at `frac` (frac 0 = on the sample).
    let (mut seg, mut frac) = (0usize, 0.0f64);
    // Running minima, with where they were found (reports are built once, at the end).
    let mut global = Best::NONE;
    let mut global_self = Best::NONE;
    let mut global_at = (0usize, 0.0f64);
    let mut global_self_at = (0usize, 0.0f64);
    let mut previous_checked: Option<f64> = None;

    loop {
        let t_a = time_at(samples, seg, frac);
        data.update(model, &world_T_base, &qa)?;
        report.checked_configurations += 1;
        if frac > 0.0 {
            report.interpolated_configurations += 1;
        }
        let mut bs = Best {
            d: global.d,
            idx: (usize::MAX, 0, 0),
        };
        eval_static(geom, data, &scene, margin, &mut bs, &mut sc)?;
        let mut bself = Best {
            d: global_self.d,
            idx: (usize::MAX, 0, 0),
        };
        if check_self {
            eval_self(geom, data, smargin, &mut bself, &mut sc)?;
        }
        if bs.found() {
            global = bs;
            global_at = (seg, frac);
        }
        if bself.found() {
            global_self = bself;
            global_self_at = (seg, frac);
        }

        // A margin violation here? Entries below the margin are exact by construction.
        let static_hit = sc.body_d.iter().any(|&d| d < margin);
        let self_hit = sc.pair_d[..np].iter().any(|&d| d < smargin);
        if static_hit || self_hit {
            report.status = TrajectoryStatus::Collision;
            report.colliding_configurations += 1;
            if report.first_collision.is_none() {
                let (kind, pair) = if static_hit {
                    (PairKind::Static, worst_static(geom, data, &scene, margin)?)
                } else {
                    (PairKind::SelfCollision, worst_self(geom, data, smargin)?)
                };
                report.first_collision = Some(CollisionEvent {
                    time: t_a,
                    segment: seg,
                    fraction: frac,
                    kind,
                    pair,
                    q: qa.clone(),
                    previous_checked_time: previous_checked,
                });
            }
            if settings.stop_at_first_collision {
                break;
            }
        }
        previous_checked = Some(t_a);

        // Motion budget of each body and pair; w_i = max over them of lever_i / budget.
        w.iter_mut().for_each(|v| *v = 0.0);
        for (k, body) in geom.bodies.iter().enumerate() {
            let budget = (sc.body_d[k] - 0.5 * margin).max(0.5 * margin);
            for (wi, l) in w.iter_mut().zip(&body.lever) {
                *wi = wi.max(l / budget);
            }
        }
        for k in 0..np {
            let budget = (sc.pair_d[k] - 0.5 * smargin).max(0.5 * smargin);
            for (wi, l) in w.iter_mut().zip(&geom.pairs[k].lever) {
                *wi = wi.max(l / budget);
            }
        }

        // Walk forward while Σ w_i max|q_i − q_a,i| <= 1, a whole block at a time where the
        // block's joint ranges allow it.
        dev.iter_mut().for_each(|v| *v = 0.0);
        let mut prev: Option<usize> = None; // None: the anchor itself
        let mut next: Option<(usize, f64)> = None;
        let mut k = seg + 1;
        while k < samples.len() {
            if k % BLOCK == 0 && k + BLOCK <= samples.len() {
                let b = k / BLOCK;
                let (lo, hi) = (
                    &blocks.lo[b * n..(b + 1) * n],
                    &blocks.hi[b * n..(b + 1) * n],
                );
                let mut load = 0.0;
                for i in 0..n {
                    let d = (hi[i] - qa[i]).abs().max((lo[i] - qa[i]).abs());
                    load += w[i] * dev[i].max(d);
                }
                if load <= 1.0 {
                    for i in 0..n {
                        let d = (hi[i] - qa[i]).abs().max((lo[i] - qa[i]).abs());
                        dev[i] = dev[i].max(d);
                    }
                    k += BLOCK;
                    prev = Some(k - 1);
                    continue;
                }
            }
            let qk = samples[k].1.as_ref();
            let mut load = 0.0;
            for ((wi, di), (x, a)) in w.iter().zip(&dev).zip(qk.iter().zip(&qa)) {
                load += wi * di.max((x - a).abs());
            }
            if load <= 1.0 {
                for (di, (x, a)) in dev.iter_mut().zip(qk.iter().zip(&qa)) {
                    *di = di.max((x - a).abs());
                }
                prev = Some(k);
                k += 1;
                continue;
            }
            // The budget runs out on the segment from the previous point to sample k: along
            // it the deviation is at most dev + u |Δ|.
            let qp: &[f64] = match prev {
                Some(j) => samples[j].1.as_ref(),
                None => &qa,
            };
            let (mut base, mut slope) = (0.0, 0.0);
            for i in 0..n {
                base += w[i] * dev[i];
                slope += w[i] * (qk[i] - qp[i]).abs();
            }
            let u = if slope > 0.0 {
                ((1.0 - base) / slope).clamp(0.0, 1.0)
            } else {
                1.0
            };
            // Map u on [previous point, q_k] to a fraction of segment k − 1.
            let start_frac = if prev.is_none() { frac } else { 0.0 };
            let f = start_frac + u * (1.0 - start_frac);
            next = Some(if f >= 1.0 { (k, 0.0) } else { (k - 1, f) });
            break;
        }
        let next = match next {
            // Guard against a stalled walk (budgets >= margin/2 and finite levers rule it out,
            // but a zero-length step would loop forever).
            Some((s2, f2)) if s2 == seg && f2 <= frac => {
                let f = (frac + 1e-9).min(1.0);
                Some(if f >= 1.0 { (seg + 1, 0.0) } else { (seg, f) })
            }
            other => other,
        };
        // Bound over the step just taken (to `next`, or to the end).
        step_dev.copy_from_slice(&dev);
        if let Some((s2, f2)) = next {
            config_at(samples, s2, f2, &mut q_next);
            for i in 0..n {
                step_dev[i] = step_dev[i].max((q_next[i] - qa[i]).abs());
            }
        }
        for (k, body) in geom.bodies.iter().enumerate() {
            let moved: f64 = body.lever.iter().zip(&step_dev).map(|(l, d)| l * d).sum();
            report.clearance_lower_bound = report.clearance_lower_bound.min(sc.body_d[k] - moved);
        }
        for k in 0..np {
            let moved: f64 = geom.pairs[k]
                .lever
                .iter()
                .zip(&step_dev)
                .map(|(l, d)| l * d)
                .sum();
            report.self_clearance_lower_bound =
                report.self_clearance_lower_bound.min(sc.pair_d[k] - moved);
        }
        match next {
            None => break,
            Some((s2, f2)) => {
                (seg, frac) = (s2, f2);
                qa.copy_from_slice(&q_next);
            }
        }
    }

    // Reports of the minima, at the configurations where they were found.
    if global.found() {
        config_at(samples, global_at.0, global_at.1, &mut qa);
        data.update(model, &world_T_base, &qa)?;
        report.min_distance = global.d;
        report.closest = static_report(geom, data, &scene, &global)?;
        report.closest_time = Some(time_at(samples, global_at.0, global_at.1));
    }
    if global_self.found() {
        config_at(samples, global_self_at.0, global_self_at.1, &mut qa);
        data.update(model, &world_T_base, &qa)?;
        report.min_self_distance = global_self.d;
        report.closest_self = self_report(geom, data, &global_self)?;
        report.closest_self_time = Some(time_at(samples, global_self_at.0, global_self_at.1));
    }
    if !check_self {
        report.self_clearance_lower_bound = f64::INFINITY;
    }
    Ok(report)
}

/// Samples per block of the walk's block skipping.
const BLOCK: usize = 16;

/// Per-joint range of every full block of `BLOCK` samples (block b = samples b*BLOCK ..).
struct Blocks {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Blocks {
    fn new<Q: AsRef<[f64]>>(samples: &[(f64, Q)], n: usize) -> Blocks {
        let nb = samples.len() / BLOCK;
        let mut lo = vec![f64::INFINITY; nb * n];
        let mut hi = vec![f64::NEG_INFINITY; nb * n];
        for b in 0..nb {
            let (l, h) = (&mut lo[b * n..(b + 1) * n], &mut hi[b * n..(b + 1) * n]);
            for (_, q) in &samples[b * BLOCK..(b + 1) * BLOCK] {
                for ((li, hi), v) in l.iter_mut().zip(h.iter_mut()).zip(q.as_ref()) {
                    *li = li.min(*v);
                    *hi = hi.max(*v);
                }
            }
        }
        Blocks { lo, hi }
    }
}

fn time_at<Q: AsRef<[f64]>>(samples: &[(f64, Q)], seg: usize, frac: f64) -> f64 {
    if frac == 0.0 || seg + 1 >= samples.len() {
        samples[seg].0
    } else {
        samples[seg].0 + frac * (samples[seg + 1].0 - samples[seg].0)
    }
}

fn config_at<Q: AsRef<[f64]>>(samples: &[(f64, Q)], seg: usize, frac: f64, out: &mut [f64]) {
    let a = samples[seg].1.as_ref();
    if frac == 0.0 || seg + 1 >= samples.len() {
        out.copy_from_slice(a);
        return;
    }
    let b = samples[seg + 1].1.as_ref();
    for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
        *o = x + frac * (y - x);
    }
}

/// The deepest static pair at the posed configuration (exact over all pairs below the margin).
fn worst_static(
    geom: &RobotGeometry,
    data: &CollisionData,
    scene: &Scene,
    margin: f64,
) -> Result<PairReport, CollisionError> {
    let mut bs = Best::NONE;
    let mut sc = Scratch::new(geom, scene);
    eval_static(geom, data, scene, margin, &mut bs, &mut sc)?;
    static_report(geom, data, scene, &bs)?.ok_or_else(|| CollisionError::BadSample {
        index: 0,
        problem: "internal: collision without a pair".into(),
    })
}

fn worst_self(
    geom: &RobotGeometry,
    data: &CollisionData,
    margin: f64,
) -> Result<PairReport, CollisionError> {
    let mut bs = Best::NONE;
    let mut sc = Scratch {
        body_d: Vec::new(),
        pair_d: vec![0.0; geom.pairs.len()],
        lbs: Vec::new(),
        pair_lbs: vec![0.0; geom.pairs.len()],
    };
    eval_self(geom, data, margin, &mut bs, &mut sc)?;
    self_report(geom, data, &bs)?.ok_or_else(|| CollisionError::BadSample {
        index: 0,
        problem: "internal: collision without a pair".into(),
    })
}
