//! One tool pose against static obstacles: the grasp pose with the gripper open, against the bin,
//! other obstacles and the neighbouring objects' approximate shapes.
//!
//! Broad phase first: each (part, obstacle) pair gets a lower bound from the part's bounding
//! sphere against the obstacle's exact signed distance field; pairs are visited in order of that
//! bound, refined with covering spheres, and only pairs that can still be the nearest get an
//! exact parry distance.

use super::narrow::{
    apply, axis_lower_bound, exact_distance_static, static_details, Part, StaticPart, V3,
};
use super::scene::ObstacleSet;
use super::shapes::{check_pose_finite, NamedPrimitive, ToolShapes};
use super::{check_margin, problems_to_result, CollisionError, DistanceReport, PairReport};
use crate::model::Rt;
use crate::spatial::Pose;

#[derive(Debug, Clone, PartialEq)]
pub struct PoseCheckSettings {
    /// A pair closer than this collides (m).
    pub margin: f64,
}

impl Default for PoseCheckSettings {
    fn default() -> Self {
        PoseCheckSettings { margin: 0.005 }
    }
}

impl PoseCheckSettings {
    pub fn validate(&self) -> Result<(), CollisionError> {
        let mut problems = Vec::new();
        check_margin(&mut problems, "margin", self.margin);
        problems_to_result(problems)
    }
}

/// The tool (parts rigid with the TCP) at `world_T_tcp` against every obstacle of `obstacles`.
pub fn check_tool_pose(
    tool: &ToolShapes,
    world_T_tcp: &Pose,
    obstacles: &[&ObstacleSet],
    settings: &PoseCheckSettings,
) -> Result<DistanceReport, CollisionError> {
    settings.validate()?;
    check_pose_finite("world_T_tcp", world_T_tcp)?;
    let obs = flatten(obstacles);
    let w = Rt::from_pose(world_T_tcp);
    let best = closest_static(&w, &tool.parts, &obs, true)?;
    Ok(report(&tool.parts, &obs, best, settings.margin))
}

/// The grasp pose: the tool (build it open, `ToolShapes::new(tool, None)`) with its TCP at
/// `world_T_grasp`, against the obstacles and the neighbouring objects' approximate shapes
/// (world frame; leave out the object being grasped).
pub fn check_grasp_pose(
    tool: &ToolShapes,
    world_T_grasp: &Pose,
    obstacles: &[&ObstacleSet],
    neighbours: &[NamedPrimitive],
    settings: &PoseCheckSettings,
) -> Result<DistanceReport, CollisionError> {
    if neighbours.is_empty() {
        return check_tool_pose(tool, world_T_grasp, obstacles, settings);
    }
    let n = ObstacleSet::from_primitives(neighbours)?;
    let mut all: Vec<&ObstacleSet> = obstacles.to_vec();
    all.push(&n);
    check_tool_pose(tool, world_T_grasp, &all, settings)
}

/// One family of pairs of a grouped check: parts rigid with the TCP (the tool, a camera housing)
/// against a list of obstacle sets, with its own safety margin.
#[derive(Debug, Clone, Copy)]
pub struct ClearanceGroup<'a> {
    /// For reports, e.g. "tool vs bin floor".
    pub label: &'static str,
    pub parts: &'a ToolShapes,
    pub obstacles: &'a [&'a ObstacleSet],
    pub margin: f64,
}

/// The TCP at `world_T_tcp`, every group checked with its own margin. The report is the pair
/// with the least slack (distance − its group's margin): `margin` is that group's, `collides`
/// is true when any group breaks its margin.
pub fn check_tool_pose_grouped(
    groups: &[ClearanceGroup],
    world_T_tcp: &Pose,
) -> Result<DistanceReport, CollisionError> {
    check_pose_finite("world_T_tcp", world_T_tcp)?;
    let mut problems = Vec::new();
    for g in groups {
        check_margin(&mut problems, &format!("margin of '{}'", g.label), g.margin);
    }
    problems_to_result(problems)?;
    let w = Rt::from_pose(world_T_tcp);
    let mut best: Option<DistanceReport> = None;
    for g in groups {
        let obs = flatten(g.obstacles);
        let hit = closest_static(&w, &g.parts.parts, &obs, true)?;
        let r = report(&g.parts.parts, &obs, hit, g.margin);
        let slack = r.min_distance - r.margin;
        if best
            .as_ref()
            .is_none_or(|b| slack < b.min_distance - b.margin)
        {
            best = Some(r);
        }
    }
    Ok(best.unwrap_or(DistanceReport {
        margin: groups.first().map_or(0.0, |g| g.margin),
        collides: false,
        min_distance: f64::INFINITY,
        closest: None,
    }))
}

pub(crate) fn flatten<'a>(sets: &[&'a ObstacleSet]) -> Vec<&'a StaticPart> {
    sets.iter().flat_map(|s| s.items.iter()).collect()
}

/// The nearest (part, obstacle) pair of a query, exact.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StaticHit {
    pub d: f64,
    pub part: usize,
    pub obstacle: usize,
    /// World witness points, when asked for.
    pub points: Option<(V3, V3)>,
}

/// The nearest pair (`None` without pairs). With `with_points`, exact distances come from
/// closest-point queries, so the winner's witness points cost nothing extra.
pub(crate) fn closest_static(
    w: &Rt,
    parts: &[Part],
    obs: &[&StaticPart],
    with_points: bool,
) -> Result<Option<StaticHit>, CollisionError> {
    // Few pairs (a tool has 2-4 parts, a bin 5 walls): bounds sorted on the stack when they
    // fit, visited nearest first so that the first exact distances prune the rest.
    const STACK: usize = 64;
    let n = parts.len() * obs.len();
    let mut stack = [(0.0f64, 0u32); STACK];
    let mut heap = Vec::new();
    let cand: &mut [(f64, u32)] = if n <= STACK {
        &mut stack[..n]
    } else {
        heap.resize(n, (0.0, 0));
        &mut heap
    };
    for (pi, p) in parts.iter().enumerate() {
        let c = apply(w, &p.center);
        for (oi, o) in obs.iter().enumerate() {
            let idx = pi * obs.len() + oi;
            cand[idx] = (o.signed_point_distance(&c) - p.radius, idx as u32);
        }
    }
    cand.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let mut best: Option<StaticHit> = None;
    for &(lb, idx) in cand.iter() {
        let (pi, oi) = (idx as usize / obs.len(), idx as usize % obs.len());
        let bd = best.map_or(f64::INFINITY, |b| b.d);
        if lb >= bd {
            break;
        }
        if obs[oi].cover_lower_bound(w, &parts[pi]) >= bd
            || axis_lower_bound(w, &parts[pi], &Rt::IDENTITY, &obs[oi].part) >= bd
        {
            continue;
        }
        let (d, points) = if with_points {
            let (d, pa, pb) = static_details(w, &parts[pi], obs[oi])?;
            (d, Some((pa, pb)))
        } else {
            (exact_distance_static(w, &parts[pi], obs[oi])?, None)
        };
        if d < bd {
            best = Some(StaticHit {
                d,
                part: pi,
                obstacle: oi,
                points,
            });
        }
    }
    Ok(best)
}

pub(crate) fn static_pair_report(
    w: &Rt,
    part: &Part,
    obstacle: &StaticPart,
) -> Result<PairReport, CollisionError> {
    let (d, pa, pb) = static_details(w, part, obstacle)?;
    Ok(PairReport {
        a: part.name.clone(),
        b: obstacle.part.name.clone(),
        distance: d,
        point_a: [pa.x, pa.y, pa.z],
        point_b: [pb.x, pb.y, pb.z],
    })
}

pub(crate) fn report(
    parts: &[Part],
    obs: &[&StaticPart],
    best: Option<StaticHit>,
    margin: f64,
) -> DistanceReport {
    match best {
        None => DistanceReport {
            margin,
            collides: false,
            min_distance: f64::INFINITY,
            closest: None,
        },
        Some(h) => {
            let (pa, pb) = h.points.unwrap_or_default();
            DistanceReport {
                margin,
                collides: h.d < margin,
                min_distance: h.d,
                closest: Some(PairReport {
                    a: parts[h.part].name.clone(),
                    b: obs[h.obstacle].part.name.clone(),
                    distance: h.d,
                    point_a: [pa.x, pa.y, pa.z],
                    point_b: [pb.x, pb.y, pb.z],
                }),
            }
        }
    }
}
