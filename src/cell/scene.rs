//! The cell's collision scene: the bin, the tool, the eye-in-hand camera body and the arm,
//! built from the config for the checks of `collision`.

use super::{Cell, CellError, Gripper};
use crate::collision::{
    Bin, CameraBody, CollisionData, ObstacleSet, ParallelGripper, RobotGeometry,
    SelfCollisionSettings, SuctionCup, ToolGeometry, ToolShapes,
};
use crate::perception::CameraMount;

/// Housing of an eye-in-hand depth camera, [x, y, z] (m): a RealSense D435 is 90 × 25 × 25 mm.
/// The config does not describe the housing yet, so this size is assumed for every cell.
pub const CAMERA_BODY_SIZE: [f64; 3] = [0.090, 0.025, 0.025];

/// Clearance the open tool must keep from the bin at the grasp pose itself (m): the object lies
/// on the floor, so the full margin cannot apply there, but the tool must not touch it.
pub const GRASP_CONTACT_MARGIN: f64 = 0.0005;

pub struct CellScene {
    pub obstacles: ObstacleSet,
    pub tool_geometry: ToolGeometry,
    /// The tool, open.
    pub tool: ToolShapes,
    pub robot: RobotGeometry,
    /// Name of the tool's body in `robot` ("gripper" or "suction").
    pub tool_body: &'static str,
}

/// Tool geometry from the config's gripper. The config gives the fingers (or the cup diameter)
/// only; the palm and the cup body are sized from them, as stated here.
pub fn tool_geometry(gripper: &Gripper) -> ToolGeometry {
    match *gripper {
        Gripper::ParallelJaw {
            max_opening,
            finger_size,
        } => {
            // Config: [across the closing direction, thickness along it, length]; collision:
            // [thickness along x, width along y, length along z].
            let [across, thickness, length] = finger_size;
            ToolGeometry::ParallelGripper(ParallelGripper {
                max_opening,
                finger_size: [thickness, across, length],
                // A palm as wide as the open fingers and 30 mm deep.
                palm_size: [max_opening + 2.0 * thickness, across, 0.030],
                fingertip_z: 0.0,
            })
        }
        Gripper::Suction { diameter } => ToolGeometry::SuctionCup(SuctionCup {
            cup_diameter: diameter,
            cup_length: 0.015,
            stem_diameter: 0.5 * diameter,
            stem_length: 0.050,
        }),
    }
}

pub fn collision_scene(cell: &Cell) -> Result<CellScene, CellError> {
    let build = |e: crate::collision::CollisionError| CellError::Build {
        cell: cell.config.name.clone(),
        problems: vec![format!("collision scene: {e}")],
    };
    let b = &cell.config.bin;
    let bin = Bin {
        world_T_bin: b.world_T_bin,
        inner_size: b.inner_size,
        wall_thickness: b.wall_thickness,
        wall_height: b.height,
        floor_thickness: b.floor_thickness,
    };
    let obstacles = ObstacleSet::from_bin(&bin).map_err(build)?;
    let tool_geometry = tool_geometry(&cell.config.tool.gripper);
    let tool = ToolShapes::new(&tool_geometry, None).map_err(build)?;
    let camera = match cell.perception.mount {
        CameraMount::EyeInHand { flange_T_cam } => {
            Some(CameraBody::behind_lens(flange_T_cam, CAMERA_BODY_SIZE))
        }
        CameraMount::EyeToHand { .. } => None,
    };
    let robot = RobotGeometry::new(
        &cell.robot,
        Some(&tool),
        camera.as_ref(),
        &SelfCollisionSettings::default(),
    )
    .map_err(build)?;
    Ok(CellScene {
        obstacles,
        tool_body: tool_geometry.name(),
        tool_geometry,
        tool,
        robot,
    })
}

/// Collision verdict of one planned motion, per contiguous run of phases.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MotionCollision {
    pub clear: bool,
    /// Margin against the bin for the arm, camera and tool (m).
    pub margin: f64,
    pub runs: Vec<PhaseRunCheck>,
    /// The tool at the grasp pose against the bin with the small `GRASP_CONTACT_MARGIN`: it may
    /// come close to the floor (the object lies on it) but must not cut into anything.
    pub grasp_pose: Option<crate::collision::DistanceReport>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct PhaseRunCheck {
    pub phases: Vec<&'static str>,
    /// Tool–floor contact allowed in this run (the last centimetres before and after the grasp).
    pub tool_floor_contact_allowed: bool,
    pub report: crate::collision::TrajectoryReport,
}

impl MotionCollision {
    /// "time t: a – b at d mm" of the first collision, for messages.
    pub fn describe(&self) -> String {
        if let Some(g) = &self.grasp_pose {
            if g.collides {
                if let Some(c) = &g.closest {
                    return format!(
                        "at the grasp pose: {} – {} at {:.1} mm",
                        c.a,
                        c.b,
                        c.distance * 1e3
                    );
                }
            }
        }
        for r in &self.runs {
            if let Some(e) = &r.report.first_collision {
                return format!(
                    "collision at t = {:.3} s: {} – {} at {:.1} mm",
                    e.time,
                    e.pair.a,
                    e.pair.b,
                    e.pair.distance * 1e3
                );
            }
        }
        "clear".into()
    }
}

/// Checks a planned joint trajectory against the bin (and itself). Phases approach → grasp →
/// lift may bring the tool to the bin floor, so tool–floor contact is allowed there and the
/// grasp pose itself is checked for penetration instead; everything else keeps the margin.
pub fn check_motion(
    cell: &Cell,
    scene: &CellScene,
    trajectory: &crate::trajectory::Trajectory,
    base_T_grasp: Option<&crate::spatial::Pose>,
) -> Result<MotionCollision, CellError> {
    use crate::collision::{
        check_tool_pose, check_trajectory, PoseCheckSettings, TrajectoryCheckSettings,
        TrajectoryStatus,
    };
    use crate::trajectory::Phase;
    let build = |e: crate::collision::CollisionError| CellError::Build {
        cell: cell.config.name.clone(),
        problems: vec![format!("collision check: {e}")],
    };
    let n = trajectory.dof;
    let near = |p: Phase| matches!(p, Phase::ApproachToGrasp | Phase::Lift);
    let mut data = CollisionData::new(&cell.robot);
    let mut runs = Vec::new();
    let mut start = 0;
    let len = trajectory.t.len();
    while start < len {
        let is_near = near(trajectory.phase[start]);
        let mut end = start;
        while end < len && near(trajectory.phase[end]) == is_near {
            end += 1;
        }
        // Include the boundary sample of the next run so no motion between runs goes unchecked.
        let last = (end + 1).min(len);
        let samples: Vec<(f64, &[f64])> = (start..last)
            .map(|i| (trajectory.t[i], &trajectory.q[i * n..(i + 1) * n]))
            .collect();
        let mut settings = TrajectoryCheckSettings::default();
        if is_near {
            settings
                .allowed_contacts
                .push((scene.tool_body.to_string(), "bin.floor".to_string()));
        }
        let report = check_trajectory(
            &cell.robot,
            &scene.robot,
            &mut data,
            &cell.world_T_base,
            &samples,
            &[&scene.obstacles],
            &settings,
        )
        .map_err(build)?;
        let mut phases: Vec<&'static str> = Vec::new();
        for p in &trajectory.phase[start..end] {
            if phases.last() != Some(&p.name()) {
                phases.push(p.name());
            }
        }
        runs.push(PhaseRunCheck {
            phases,
            tool_floor_contact_allowed: is_near,
            report,
        });
        start = end;
    }
    let grasp_pose = match base_T_grasp {
        Some(g) => Some(
            check_tool_pose(
                &scene.tool,
                &(cell.world_T_base * g),
                &[&scene.obstacles],
                &PoseCheckSettings {
                    margin: GRASP_CONTACT_MARGIN,
                },
            )
            .map_err(build)?,
        ),
        None => None,
    };
    let clear = runs
        .iter()
        .all(|r| r.report.status == TrajectoryStatus::Clear)
        && grasp_pose.as_ref().is_none_or(|g| !g.collides);
    Ok(MotionCollision {
        clear,
        margin: TrajectoryCheckSettings::default().margin,
        runs,
        grasp_pose,
    })
}
