//! The approach and retreat segments, swept continuously: the tool (and whatever is rigid with
//! the TCP: camera housing, a held object) moves from `world_T_tcp_start` to `world_T_tcp_end`
//! with its TCP on the straight line and, if the orientation changes, a constant angular velocity
//! about the TCP (the slerp of [`crate::spatial::Se3Path`]).
//!
//! The collision decision is continuous: parry's linear shape casts with a target distance of
//! the margin when the orientation is constant; with rotation, conservative advancement on
//! parry's exact distances (parry's nonlinear cast of the part dilated by the margin settles
//! grazing cases). The reported time of impact is a fraction of the segment in [0, 1].

use super::narrow::{apply, exact_distance_static, ppose, pvec, Geom, Part, StaticPart, V3};
use super::pose_check::{closest_static, flatten, static_pair_report};
use super::scene::ObstacleSet;
use super::shapes::{check_pose_finite, ToolShapes};
use super::{check_margin, problems_to_result, CollisionError, PairReport};
use crate::model::Rt;
use crate::spatial::Pose;
use nalgebra::UnitQuaternion;
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::query::{
    cast_shapes, cast_shapes_nonlinear, NonlinearRigidMotion, ShapeCastOptions,
};
use parry3d_f64::shape::{Ball, Capsule, RoundShape, Shape};

#[derive(Debug, Clone, PartialEq)]
pub struct SweepSettings {
    /// The sweep collides where any pair comes closer than this (m).
    pub margin: f64,
    /// With rotation, the minimum distance is searched on this many evenly spaced poses, then
    /// refined around the best one.
    pub rotation_samples: usize,
}

impl Default for SweepSettings {
    fn default() -> Self {
        SweepSettings {
            margin: 0.005,
            rotation_samples: 33,
        }
    }
}

impl SweepSettings {
    pub fn validate(&self) -> Result<(), CollisionError> {
        let mut problems = Vec::new();
        check_margin(&mut problems, "margin", self.margin);
        if self.rotation_samples < 2 {
            problems.push(format!(
                "rotation_samples must be >= 2 (got {})",
                self.rotation_samples
            ));
        }
        problems_to_result(problems)
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SweepReport {
    pub margin: f64,
    /// Some pair comes within the margin somewhere on the segment.
    pub collides: bool,
    /// The orientation changes along the segment (nonlinear casts were used).
    pub rotating: bool,
    /// First fraction of the segment (0 = start, 1 = end) where a pair reaches the margin.
    pub time_of_impact: Option<f64>,
    /// The pair that reaches the margin first, measured at that pose.
    pub impact: Option<PairReport>,
    /// Smallest signed distance along the segment (m); `f64::INFINITY` without obstacles.
    pub min_distance: f64,
    pub closest: Option<PairReport>,
    pub closest_fraction: Option<f64>,
    /// True for pure translation, where each pair's distance is convex along the segment and
    /// its minimum is found by golden-section search. With rotation the minimum is searched on
    /// samples and refined locally, so it can only overestimate the true minimum (the collision
    /// decision itself is continuous either way).
    pub min_distance_exact: bool,
}

struct Motion {
    p0: V3,
    dp: V3,
    r0: UnitQuaternion<f64>,
    /// Rotation vector of `R_end R_start^T` (world axes).
    omega: V3,
}

impl Motion {
    fn at(&self, s: f64) -> Rt {
        let r = UnitQuaternion::from_scaled_axis(self.omega * s) * self.r0;
        Rt {
            r: r.to_rotation_matrix().into_inner(),
            t: self.p0 + self.dp * s,
        }
    }
}

/// Sweeps `tool` from `world_T_tcp_start` to `world_T_tcp_end` against `obstacles`.
pub fn sweep_tool(
    tool: &ToolShapes,
    world_T_tcp_start: &Pose,
    world_T_tcp_end: &Pose,
    obstacles: &[&ObstacleSet],
    settings: &SweepSettings,
) -> Result<SweepReport, CollisionError> {
    settings.validate()?;
    check_pose_finite("world_T_tcp_start", world_T_tcp_start)?;
    check_pose_finite("world_T_tcp_end", world_T_tcp_end)?;
    let obs = flatten(obstacles);
    let parts = &tool.parts;
    let margin = settings.margin;
    let r0 = world_T_tcp_start.rotation;
    let omega = (world_T_tcp_end.rotation * r0.inverse()).scaled_axis();
    let motion = Motion {
        p0: world_T_tcp_start.translation.vector,
        dp: world_T_tcp_end.translation.vector - world_T_tcp_start.translation.vector,
        r0,
        omega,
    };
    let rotating = omega.norm() > 1e-12;
    let w0 = motion.at(0.0);

    // Per-pair lower bound of the distance over the whole sweep, for pruning.
    let mut lbs: Vec<(f64, usize, usize)> = Vec::with_capacity(parts.len() * obs.len());
    for (pi, p) in parts.iter().enumerate() {
        for (oi, o) in obs.iter().enumerate() {
            lbs.push((swept_lower_bound(&motion, rotating, p, o), pi, oi));
        }
    }
    lbs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));

    // Collision: the earliest time of impact among pairs that can reach the margin.
    let mut impact: Option<(f64, usize, usize)> = None;
    for &(lb, pi, oi) in &lbs {
        if lb >= margin {
            break;
        }
        let toi = if rotating {
            toi_rotating(&motion, &w0, &parts[pi], obs[oi], margin)?
        } else {
            toi_linear(&motion, &w0, &parts[pi], obs[oi], margin)?
        };
        if let Some(t) = toi {
            if impact.is_none_or(|(b, _, _)| t < b) {
                impact = Some((t, pi, oi));
            }
        }
    }

    // Minimum distance along the sweep.
    let (min_distance, closest) = if obs.is_empty() || parts.is_empty() {
        (f64::INFINITY, None)
    } else if !rotating {
        let mut best: Option<(f64, f64, usize, usize)> = None;
        for &(lb, pi, oi) in &lbs {
            if best.is_some_and(|b| lb >= b.0) {
                break;
            }
            let f = |s: f64| exact_distance_static(&motion.at(s), &parts[pi], obs[oi]);
            let (s, d) = golden_min(f, 0.0, 1.0)?;
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, s, pi, oi));
            }
        }
        match best {
            Some((d, s, pi, oi)) => (d, Some((s, pi, oi))),
            None => (f64::INFINITY, None),
        }
    } else {
        let n = settings.rotation_samples;
        let mut best: Option<(f64, usize)> = None;
        let eval = |s: f64| -> Result<f64, CollisionError> {
            Ok(closest_static(&motion.at(s), parts, &obs, false)?.map_or(f64::INFINITY, |b| b.d))
        };
        for k in 0..n {
            let d = eval(k as f64 / (n - 1) as f64)?;
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, k));
            }
        }
        let (_, k) = best.unwrap_or((f64::INFINITY, 0));
        let lo = k.saturating_sub(1) as f64 / (n - 1) as f64;
        let hi = (k + 1).min(n - 1) as f64 / (n - 1) as f64;
        let (s, _) = golden_min(eval, lo, hi)?;
        let s_best = if eval(s)? <= eval(k as f64 / (n - 1) as f64)? {
            s
        } else {
            k as f64 / (n - 1) as f64
        };
        match closest_static(&motion.at(s_best), parts, &obs, false)? {
            Some(h) => (h.d, Some((s_best, h.part, h.obstacle))),
            None => (f64::INFINITY, None),
        }
    };

    let closest_report = match closest {
        Some((s, pi, oi)) => {
            let mut r = static_pair_report(&motion.at(s), &parts[pi], obs[oi])?;
            r.distance = min_distance;
            Some((s, r))
        }
        None => None,
    };
    let impact_report = match impact {
        Some((t, pi, oi)) => Some((t, static_pair_report(&motion.at(t), &parts[pi], obs[oi])?)),
        None => None,
    };
    Ok(SweepReport {
        margin,
        collides: impact.is_some() || min_distance < margin,
        rotating,
        time_of_impact: impact_report.as_ref().map(|(t, _)| *t),
        impact: impact_report.map(|(_, r)| r),
        min_distance,
        closest_fraction: closest_report.as_ref().map(|(s, _)| *s),
        closest: closest_report.map(|(_, r)| r),
        min_distance_exact: !rotating,
    })
}

/// Lower bound of the pair's distance over the sweep from the part's covering spheres.
fn swept_lower_bound(m: &Motion, rotating: bool, part: &Part, o: &StaticPart) -> f64 {
    let w0 = m.at(0.0);
    let mut lb = f64::INFINITY;
    for (c, r) in &part.cover {
        let c0 = apply(&w0, c);
        let d = if rotating {
            // Any point moves at most |dp| + angle * (its distance from the TCP).
            let reach = m.dp.norm() + m.omega.norm() * (c0 - m.p0).norm();
            o.signed_point_distance(&c0) - reach
        } else {
            // The signed distance of a convex obstacle is convex along a line.
            golden_min(|s| Ok(o.signed_point_distance(&(c0 + m.dp * s))), 0.0, 1.0)
                .map_or(f64::NEG_INFINITY, |(_, d)| d)
        };
        lb = lb.min(d - r);
    }
    if lb >= 0.0 {
        return lb;
    }
    // Overlapping covers bound nothing about depths: fall back to the bounding sphere.
    let c0 = apply(&w0, &part.center);
    let reach = m.dp.norm() + m.omega.norm() * (c0 - m.p0).norm();
    let d = if rotating {
        o.signed_point_distance(&c0) - reach
    } else {
        golden_min(|s| Ok(o.signed_point_distance(&(c0 + m.dp * s))), 0.0, 1.0)
            .map_or(f64::NEG_INFINITY, |(_, d)| d)
    };
    lb.min(d - part.radius)
}

fn toi_linear(
    m: &Motion,
    w0: &Rt,
    part: &Part,
    o: &StaticPart,
    margin: f64,
) -> Result<Option<f64>, CollisionError> {
    let g1 = ppose(&w0.compose(&part.frame_T_geom));
    let options = ShapeCastOptions {
        max_time_of_impact: 1.0,
        target_distance: margin,
        stop_at_penetration: true,
        compute_impact_geometry_on_penetration: false,
    };
    let hit = cast_shapes(
        &g1,
        pvec(&m.dp),
        part.geom.shape(),
        &o.geom_pose,
        PVec::ZERO,
        o.part.geom.shape(),
        options,
    )
    .map_err(|_| CollisionError::Unsupported {
        a: part.name.clone(),
        b: o.part.name.clone(),
        query: "shape cast",
    })?;
    Ok(hit.map(|h| h.time_of_impact.clamp(0.0, 1.0)))
}

fn toi_nonlinear(
    m: &Motion,
    w0: &Rt,
    part: &Part,
    o: &StaticPart,
    margin: f64,
    start_time: f64,
) -> Result<Option<f64>, CollisionError> {
    let g1 = ppose(&w0.compose(&part.frame_T_geom));
    let local_center = g1.inverse_transform_point(pvec(&m.p0));
    let motion1 = NonlinearRigidMotion::new(g1, local_center, pvec(&m.dp), pvec(&m.omega));
    let motion2 = NonlinearRigidMotion::constant_position(o.geom_pose);
    // The moving part grown by the margin: touching it means coming within the margin.
    let ball;
    let capsule;
    let rcub;
    let rcyl;
    let grown: &dyn Shape = match &part.geom {
        Geom::Ball(b) => {
            ball = Ball::new(b.radius + margin);
            &ball
        }
        Geom::Capsule(c, _) => {
            capsule = Capsule::new(c.segment.a, c.segment.b, c.radius + margin);
            &capsule
        }
        Geom::Cuboid(c) => {
            rcub = RoundShape {
                inner_shape: *c,
                border_radius: margin,
            };
            &rcub
        }
        Geom::Cylinder(c) => {
            rcyl = RoundShape {
                inner_shape: *c,
                border_radius: margin,
            };
            &rcyl
        }
    };
    let hit = cast_shapes_nonlinear(
        &motion1,
        grown,
        &motion2,
        o.part.geom.shape(),
        start_time,
        1.0,
        true,
    )
    .map_err(|_| CollisionError::Unsupported {
        a: part.name.clone(),
        b: o.part.name.clone(),
        query: "nonlinear shape cast",
    })?;
    Ok(hit.map(|h| h.time_of_impact.clamp(0.0, 1.0)))
}

/// Time of impact with rotation: conservative advancement with exact distances (each step no
/// longer than the pair can close in, so no contact is stepped over) until the distance is
/// within 1 µm of the margin. parry's nonlinear cast alone misses that by up to a millimetre
/// either way here; it decides only when the advancement stalls on a grazing approach.
fn toi_rotating(
    m: &Motion,
    w0: &Rt,
    part: &Part,
    o: &StaticPart,
    margin: f64,
) -> Result<Option<f64>, CollisionError> {
    // Any point of the part moves at most |dp| + |omega| * (its distance from the TCP).
    let reach = part.center.norm() + part.radius;
    let vmax = m.dp.norm() + m.omega.norm() * reach;
    let mut t = 0.0;
    for _ in 0..500 {
        let d = exact_distance_static(&m.at(t), part, o)?;
        if d - margin <= 1e-6 {
            return Ok(Some(t));
        }
        t += (d - margin) / vmax;
        if t > 1.0 {
            return Ok(None);
        }
    }
    toi_nonlinear(m, w0, part, o, margin, t)
}

/// Golden-section search for the minimum of a unimodal `f` on [a, b] (both ends included).
fn golden_min(
    f: impl Fn(f64) -> Result<f64, CollisionError>,
    a: f64,
    b: f64,
) -> Result<(f64, f64), CollisionError> {
    const INV_PHI: f64 = 0.618_033_988_749_894_9;
    let (mut lo, mut hi) = (a, b);
    let mut x1 = hi - INV_PHI * (hi - lo);
    let mut x2 = lo + INV_PHI * (hi - lo);
    let mut f1 = f(x1)?;
    let mut f2 = f(x2)?;
    // 40 steps shrink the bracket by 0.618^40 ≈ 4e-9.
    for _ in 0..40 {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - INV_PHI * (hi - lo);
            f1 = f(x1)?;
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + INV_PHI * (hi - lo);
            f2 = f(x2)?;
        }
    }
    let mut best = if f1 <= f2 { (x1, f1) } else { (x2, f2) };
    for x in [a, b] {
        let fx = f(x)?;
        if fx < best.1 {
            best = (x, fx);
        }
    }
    Ok(best)
}
