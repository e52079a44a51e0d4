//! Measured points against the tool: what the depth camera saw where no model covers it (a
//! neighbour the detector missed, or found without a pose). The grasp-pose check and the sweeps
//! only know the modelled scene; this query counts depth points inside the tool's final
//! approach.

use super::narrow::V3;
use super::scene::ObstacleSet;
use super::shapes::{check_pose_finite, ToolShapes};
use super::{check_margin, problems_to_result, CollisionError};
use crate::model::Rt;
use crate::spatial::Pose;
use nalgebra::Vector3;

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PointHits {
    /// Points inside the swept, grown tool.
    pub count: usize,
    /// The part the first of them is in.
    pub part: Option<String>,
    /// Points skipped because a model explains them (within `modelled_tolerance` of it).
    pub explained: usize,
}

/// Points (world frame) inside any tool part grown by `margin`, the part swept back along the
/// TCP's −z by `sweep` (the straight final approach, which ends at `world_T_tcp`). Points
/// within `modelled_tolerance` of a `modelled` set (the target's estimated shape, the bin) are
/// not counted: the model-based checks cover those.
pub fn points_in_swept_tool(
    tool: &ToolShapes,
    world_T_tcp: &Pose,
    points: &[Vector3<f64>],
    sweep: f64,
    margin: f64,
    modelled: &[&ObstacleSet],
    modelled_tolerance: f64,
) -> Result<PointHits, CollisionError> {
    check_pose_finite("world_T_tcp", world_T_tcp)?;
    let mut problems = Vec::new();
    check_margin(&mut problems, "margin", margin);
    check_margin(&mut problems, "modelled_tolerance", modelled_tolerance);
    if !(sweep.is_finite() && sweep >= 0.0) {
        problems.push(format!("sweep must be finite and >= 0, got {sweep}"));
    }
    problems_to_result(problems)?;
    let tcp = Rt::from_pose(world_T_tcp);
    // Sweep samples no further apart than the margin (at least 1 mm), so that the union of the
    // grown samples covers the swept part.
    let step = margin.max(0.001);
    let samples = (sweep / step).ceil() as usize;
    let mut hits = PointHits {
        count: 0,
        part: None,
        explained: 0,
    };
    for p in points {
        if !p.iter().all(|v| v.is_finite()) {
            continue;
        }
        // In the TCP frame; the tool at sweep offset s stands at −s along z.
        let local: V3 = tcp.r.tr_mul(&(p - tcp.t));
        let inside = tool.parts.iter().find(|part| {
            // Bounding sphere of the swept part first: most points are far from every part.
            let c = part.center;
            let z_lo = c.z - sweep;
            let dz = if local.z > c.z {
                local.z - c.z
            } else if local.z < z_lo {
                z_lo - local.z
            } else {
                0.0
            };
            let dxy = ((local.x - c.x).powi(2) + (local.y - c.y).powi(2)).sqrt();
            if (dxy * dxy + dz * dz).sqrt() > part.radius + margin {
                return false;
            }
            (0..=samples).any(|k| {
                let s = (k as f64 * step).min(sweep);
                part.signed_point_distance_local(&(local + V3::new(0.0, 0.0, s))) <= margin
            })
        });
        let Some(part) = inside else {
            continue;
        };
        let explained = modelled.iter().any(|set| {
            set.items
                .iter()
                .any(|o| o.signed_point_distance(p) <= modelled_tolerance)
        });
        if explained {
            hits.explained += 1;
            continue;
        }
        if hits.part.is_none() {
            hits.part = Some(part.name.clone());
        }
        hits.count += 1;
    }
    Ok(hits)
}
