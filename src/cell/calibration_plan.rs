//! Pose-set planning for hand-eye calibration (issue 7, item 4): N flange poses around a planar
//! calibration target that the arm reaches inside its limits, free of collisions, with the whole
//! target in the camera's view, and whose motions turn about well-spread axes.
//!
//! Target frame: origin at the centre of the corner grid, x along a row of corners, y along a
//! column, z the board normal out of the printed face (towards the camera); the corners lie at
//! z = 0 and the board's body lies behind them (z < 0). Eye in hand, the target stands still
//! (default: flat on the bin's inner floor, centred, axes as the bin's); eye to hand, it rides on
//! the flange (default: on an L-bracket beside the tool, printed face in the TCP's xy plane facing
//! back along −z, so that it faces a camera above the bin while the tool points down; a board
//! held face-out at the TCP would need the flange turned up, which arms such as the VS-6556
//! cannot do near the bin; the bracket itself is not modelled). The pattern is taken as
//! identifiable at any roll (a ChArUco board, or a chessboard with one even corner count), so
//! roll is sampled freely.
//!
//! Method ([`plan_calibration_poses`]):
//! 1. Seeded candidate views: the camera on a cone of half-angle `max_tilt` around the target
//!    normal (uniform on the spherical cap), at a distance from the field of view and the depth
//!    range, rolled freely about the line of sight, the target centre offset in the image.
//! 2. Each view gives a flange pose; IK (`ik::solve_ik`, from the cell's view configurations)
//!    must converge inside the joint limits.
//! 3. Collision-free: arm links, tool and camera housing (and a flange-mounted target board) keep
//!    `clearance` (default: the cell's `[collision] margin`) from the bin, the cell's obstacles
//!    and the target board, and the self-collision margin (`collision::check_configuration` on
//!    the cell's collision scene; a flange-mounted board is added to the tool's body).
//! 4. In view: the camera faces the printed side; the four outer corners project (pinhole, the
//!    cell's camera) at least `image_margin_px` inside the image and within the camera's depth
//!    range; lines of sight to nine outline points keep 5 mm from the bin, the cell's obstacles
//!    and the arm (a margin for the camera mount being off before calibration).
//! 5. Selection: the least tilted feasible view is the reference; the others are chosen greedily,
//!    farthest point on the rotation axes (as lines) of their motions from the reference, among
//!    those whose motion turns at least `min_motion_angle`.

use super::scene::collision_scene;
use super::{Cell, CellError};
use crate::calibration::report::axis_spread;
use crate::calibration::Mode;
use crate::collision::{
    check_configuration, check_tool_pose, CollisionData, CollisionError, NamedPrimitive,
    ObstacleSet, PoseCheckSettings, Primitive, RobotGeometry, SelfCollisionSettings, ToolShapes,
    TrajectoryCheckSettings,
};
use crate::ik::{solve_ik, IkSettings, Workspace};
use crate::kinematics::{base_T_flange, Data};
use crate::perception::{CameraMount, PinholeCamera};
use crate::spatial::{pose_to_rows, Pose};
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use std::f64::consts::PI;

/// Sight lines start this far in front of the lens (clear of the camera housing) and stop this
/// far before the target (clear of the board they end on, even at grazing views), m.
const SIGHT_START_GAP: f64 = 0.01;
const SIGHT_END_GAP: f64 = 0.02;
const SIGHT_RADIUS: f64 = 0.0005;
/// A sight line closer than this to anything is blocked (m): the view must survive a camera
/// mount that is off by about a degree and a few millimetres, which is why one calibrates.
const SIGHT_MARGIN: f64 = 0.005;
/// Gap between the TCP axis and the board's edge of the default flange-mounted target (m).
pub const BRACKET_GAP: f64 = 0.04;

#[derive(Debug, thiserror::Error)]
pub enum CalibrationPlanError {
    #[error("invalid calibration plan settings: {}", .0.join("; "))]
    Settings(Vec<String>),
    #[error("calibration target: {}", .0.join("; "))]
    Target(Vec<String>),
    #[error("{0}")]
    Cell(#[from] CellError),
    #[error("cell '{cell}': {problem}")]
    Setup { cell: String, problem: String },
}

/// A planar grid of corners (chessboard-like) on a rigid board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetBoard {
    /// Corners along x (a row) and along y (a column), at least 2 each.
    pub corners: [usize; 2],
    /// Extent of the corner grid along x and y, first to last corner (m).
    pub size: [f64; 2],
    /// Board thickness behind the printed face (m).
    pub thickness: f64,
    /// Board beyond the outer corners on every side (m): the outer squares and a white rim.
    pub border: f64,
}

impl Default for TargetBoard {
    /// OpenCV's 9 × 6 inner-corner chessboard with 25 mm squares on a 5 mm board.
    fn default() -> Self {
        TargetBoard {
            corners: [9, 6],
            size: [0.200, 0.125],
            thickness: 0.005,
            border: 0.035,
        }
    }
}

impl TargetBoard {
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        for (k, n) in self.corners.iter().enumerate() {
            if *n < 2 {
                p.push(format!("corners[{k}]: need at least 2, got {n}"));
            }
        }
        for (k, v) in self.size.iter().enumerate() {
            if !(v.is_finite() && *v > 0.0) {
                p.push(format!("size[{k}]: must be a positive length (m), got {v}"));
            }
        }
        if !(self.thickness.is_finite() && self.thickness > 0.0) {
            p.push(format!(
                "thickness: must be positive (m), got {}",
                self.thickness
            ));
        }
        if !(self.border.is_finite() && self.border >= 0.0) {
            p.push(format!("border: must be >= 0 (m), got {}", self.border));
        }
        p
    }

    /// Distance between neighbouring corners along x and y (m).
    pub fn spacing(&self) -> [f64; 2] {
        [
            self.size[0] / (self.corners[0].max(2) - 1) as f64,
            self.size[1] / (self.corners[1].max(2) - 1) as f64,
        ]
    }

    /// Every corner in the target frame, row by row (y), each row along x.
    pub fn corner_points(&self) -> Vec<Vector3<f64>> {
        let [sx, sy] = self.spacing();
        let (x0, y0) = (-0.5 * self.size[0], -0.5 * self.size[1]);
        let mut out = Vec::with_capacity(self.corners[0] * self.corners[1]);
        for j in 0..self.corners[1] {
            for i in 0..self.corners[0] {
                out.push(Vector3::new(x0 + i as f64 * sx, y0 + j as f64 * sy, 0.0));
            }
        }
        out
    }

    /// The four outer corners of the grid, counter-clockwise from (−x, −y).
    pub fn outer_corners(&self) -> [Vector3<f64>; 4] {
        let (hx, hy) = (0.5 * self.size[0], 0.5 * self.size[1]);
        [
            Vector3::new(-hx, -hy, 0.0),
            Vector3::new(hx, -hy, 0.0),
            Vector3::new(hx, hy, 0.0),
            Vector3::new(-hx, hy, 0.0),
        ]
    }

    /// Outer corners, edge midpoints and the centre: the points whose lines of sight are checked.
    pub fn outline_points(&self) -> Vec<Vector3<f64>> {
        let c = self.outer_corners();
        let mut p: Vec<Vector3<f64>> = c.to_vec();
        for k in 0..4 {
            p.push(0.5 * (c[k] + c[(k + 1) % 4]));
        }
        p.push(Vector3::zeros());
        p
    }

    /// The board as a box: `target_T_box` and its size.
    pub fn board_box(&self) -> (Pose, [f64; 3]) {
        (
            Pose::from_parts(
                Translation3::new(0.0, 0.0, -0.5 * self.thickness),
                UnitQuaternion::identity(),
            ),
            [
                self.size[0] + 2.0 * self.border,
                self.size[1] + 2.0 * self.border,
                self.thickness,
            ],
        )
    }

    fn board_primitive(&self, parent_T_target: &Pose, name: &str) -> NamedPrimitive {
        let (target_T_box, size) = self.board_box();
        NamedPrimitive::new(
            name,
            parent_T_target * target_T_box,
            Primitive::Box { size },
        )
    }
}

/// Where the target is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TargetMount {
    /// Standing still in the cell (eye-in-hand cameras).
    World { world_T_target: Pose },
    /// Carried by the flange (fixed cameras).
    Flange { flange_T_target: Pose },
}

impl TargetMount {
    /// The default for the cell's camera. Eye in hand: flat on the bin's inner floor, centred,
    /// axes as the bin's. Eye to hand: beside the tool on an L-bracket, the printed face in the
    /// TCP's xy plane facing −z (up while the tool points down), the board's edge
    /// [`BRACKET_GAP`] from the TCP axis along +x.
    pub fn default_for(cell: &Cell, board: &TargetBoard) -> TargetMount {
        match cell.config.camera.mount {
            CameraMount::EyeInHand { .. } => TargetMount::World {
                world_T_target: cell.config.bin.world_T_bin
                    * Pose::from_parts(
                        Translation3::new(0.0, 0.0, board.thickness),
                        UnitQuaternion::identity(),
                    ),
            },
            CameraMount::EyeToHand { .. } => {
                let half = 0.5 * board.size[0] + board.border;
                TargetMount::Flange {
                    flange_T_target: cell.robot.flange_T_tcp()
                        * Pose::from_parts(
                            Translation3::new(half + BRACKET_GAP, 0.0, 0.0),
                            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
                        ),
                }
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationPlanSettings {
    /// Poses to plan (at least 3: two independent motions).
    pub n_poses: usize,
    pub seed: u64,
    /// Largest angle between the target normal and the direction to the camera (rad).
    pub max_tilt: f64,
    /// Camera–target distance range (m); None: from the field of view and the depth range.
    pub distance: Option<[f64; 2]>,
    /// The target centre is offset in the image by up to this fraction of the half field of
    /// view, in each image axis.
    pub max_center_offset: f64,
    /// The outer corners stay this far inside the image (px).
    pub image_margin_px: f64,
    /// Clearance of the arm, tool and camera from the bin, the obstacles and the board (m);
    /// None: the cell's `[collision] margin`.
    pub clearance: Option<f64>,
    /// A motion from the reference must turn at least this much to count (its axis is noise
    /// otherwise), rad.
    pub min_motion_angle: f64,
    /// Feasible candidates to collect before selecting; None: 8 × `n_poses`.
    pub candidates: Option<usize>,
    /// Candidate views to try at most; None: 60 × `n_poses`.
    pub max_attempts: Option<usize>,
    pub ik: IkSettings,
}

impl Default for CalibrationPlanSettings {
    fn default() -> Self {
        CalibrationPlanSettings {
            n_poses: 15,
            seed: 0,
            max_tilt: 45f64.to_radians(),
            distance: None,
            max_center_offset: 0.5,
            image_margin_px: 20.0,
            clearance: None,
            min_motion_angle: 10f64.to_radians(),
            candidates: None,
            max_attempts: None,
            // Several seeds are tried per view, so each needs few restarts.
            ik: IkSettings {
                max_iterations: 100,
                max_restarts: 2,
                ..IkSettings::default()
            },
        }
    }
}

impl CalibrationPlanSettings {
    pub fn candidates(&self) -> usize {
        self.candidates.unwrap_or(8 * self.n_poses)
    }

    pub fn max_attempts(&self) -> usize {
        self.max_attempts.unwrap_or(60 * self.n_poses)
    }

    pub fn validate(&self) -> Result<(), CalibrationPlanError> {
        let mut p = Vec::new();
        if self.n_poses < 3 {
            p.push(format!(
                "n_poses: need at least 3 poses (two independent motions), got {}",
                self.n_poses
            ));
        }
        if !(self.max_tilt.is_finite() && self.max_tilt > 0.0 && self.max_tilt < 0.5 * PI) {
            p.push(format!(
                "max_tilt: must be in (0°, 90°), got {:.3}°",
                self.max_tilt.to_degrees()
            ));
        }
        if let Some([lo, hi]) = self.distance {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo) {
                p.push(format!(
                    "distance: need 0 < min <= max (m), got [{lo}, {hi}]"
                ));
            }
        }
        if !(self.max_center_offset.is_finite() && (0.0..1.0).contains(&self.max_center_offset)) {
            p.push(format!(
                "max_center_offset: must be in [0, 1), got {}",
                self.max_center_offset
            ));
        }
        if !(self.image_margin_px.is_finite() && self.image_margin_px >= 0.0) {
            p.push(format!(
                "image_margin_px: must be >= 0, got {}",
                self.image_margin_px
            ));
        }
        if let Some(c) = self.clearance {
            if !(c.is_finite() && c > 0.0) {
                p.push(format!("clearance: must be positive (m), got {c}"));
            }
        }
        if !(self.min_motion_angle.is_finite()
            && self.min_motion_angle >= 0.0
            && self.min_motion_angle < PI)
        {
            p.push(format!(
                "min_motion_angle: must be in [0°, 180°), got {:.3}°",
                self.min_motion_angle.to_degrees()
            ));
        }
        if self.candidates() < self.n_poses {
            p.push(format!(
                "candidates: need at least n_poses = {}, got {}",
                self.n_poses,
                self.candidates()
            ));
        }
        if self.max_attempts() < self.candidates() {
            p.push(format!(
                "max_attempts: need at least candidates = {}, got {}",
                self.candidates(),
                self.max_attempts()
            ));
        }
        if let Err(e) = self.ik.validate() {
            p.push(format!("ik: {e}"));
        }
        if p.is_empty() {
            Ok(())
        } else {
            Err(CalibrationPlanError::Settings(p))
        }
    }
}

/// How the target appears from one camera pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetView {
    /// Pixels of the four outer corners ([`TargetBoard::outer_corners`] order).
    pub corner_pixels: [[f64; 2]; 4],
    /// Smallest and largest depth (camera z) of the outer corners (m).
    pub depth: [f64; 2],
    /// Smallest distance of an outer corner from the image border (px; negative outside).
    pub image_margin_px: f64,
    /// Angle between the target normal and the direction from the target centre to the camera.
    pub tilt: f64,
    /// Distance from the target centre to the camera (m).
    pub distance: f64,
    /// The camera is on the printed side of the target plane.
    pub facing: bool,
}

/// The target's outer corners seen through `camera` at `cam_T_target`; None when a corner is
/// on or behind the image plane.
pub fn target_view(
    camera: &PinholeCamera,
    cam_T_target: &Pose,
    board: &TargetBoard,
) -> Option<TargetView> {
    let mut corner_pixels = [[0.0; 2]; 4];
    let mut depth = [f64::INFINITY, f64::NEG_INFINITY];
    let mut margin = f64::INFINITY;
    let (w, h) = (camera.width as f64, camera.height as f64);
    for (k, c) in board.outer_corners().iter().enumerate() {
        let p = cam_T_target * nalgebra::Point3::from(*c);
        let [u, v] = camera.project(&p.coords)?;
        corner_pixels[k] = [u, v];
        depth[0] = depth[0].min(p.z);
        depth[1] = depth[1].max(p.z);
        margin = margin
            .min(u + 0.5)
            .min(w - 0.5 - u)
            .min(v + 0.5)
            .min(h - 0.5 - v);
    }
    let cam_in_target = cam_T_target.inverse().translation.vector;
    let distance = cam_in_target.norm();
    Some(TargetView {
        corner_pixels,
        depth,
        image_margin_px: margin,
        tilt: (cam_in_target.z / distance).clamp(-1.0, 1.0).acos(),
        distance,
        facing: cam_in_target.z > 0.0,
    })
}

/// One planned pose.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPose {
    /// Index of the candidate view in generation order.
    pub candidate: usize,
    pub q: Vec<f64>,
    /// FK of `q`.
    pub base_T_flange: Pose,
    /// With the config's (nominal) camera mount.
    pub base_T_cam: Pose,
    /// With the nominal target mount.
    pub base_T_target: Pose,
    pub cam_T_target: Pose,
    pub view: TargetView,
    /// Smallest distance of the arm, tool and camera to the bin and the board (m).
    pub clearance: f64,
}

/// Spread of the rotations of a pose set, from its motions `P_ref⁻¹ P_i` (the solver's
/// `P = base_T_flange` eye in hand, `flange_T_base` eye to hand).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotationSpread {
    /// Index (into the pose set) of the reference pose.
    pub reference: usize,
    /// Smallest angle between the rotation axes, taken as lines, of any two motions from the
    /// reference (rad); 0 with fewer than two motions.
    pub min_axis_angle: f64,
    /// The two poses whose motions have the closest axes.
    pub closest_pair: Option<[usize; 2]>,
    /// Smallest and largest rotation angle of a motion from the reference (rad).
    pub min_motion_angle: f64,
    pub max_motion_angle: f64,
    /// The solver's axis spread over all pairs ([`crate::calibration::report::axis_spread`]).
    pub axis_spread: f64,
    /// Smallest and largest view tilt (rad).
    pub min_tilt: f64,
    pub max_tilt: f64,
}

impl RotationSpread {
    pub fn to_json(&self) -> Value {
        json!({
            "reference": self.reference,
            "min_axis_angle_deg": self.min_axis_angle.to_degrees(),
            "closest_pair": self.closest_pair,
            "min_motion_rotation_deg": self.min_motion_angle.to_degrees(),
            "max_motion_rotation_deg": self.max_motion_angle.to_degrees(),
            "axis_spread_deg": self.axis_spread.to_degrees(),
            "tilt_deg": {"min": self.min_tilt.to_degrees(), "max": self.max_tilt.to_degrees()},
        })
    }
}

/// Rotation axis (unit, sign made canonical) and angle of a motion.
fn axis_angle(q: &UnitQuaternion<f64>) -> (Vector3<f64>, f64) {
    match q.axis_angle() {
        Some((axis, angle)) => (axis.into_inner(), angle),
        None => (Vector3::zeros(), 0.0),
    }
}

/// Angle between two axes taken as lines (0 to 90°).
fn line_angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.dot(b).abs().min(1.0).acos()
}

/// [`RotationSpread`] of `base_T_flange` poses with the given view tilts, from `reference`.
pub fn rotation_spread(
    mode: Mode,
    base_T_flange: &[Pose],
    tilts: &[f64],
    reference: usize,
) -> RotationSpread {
    let P: Vec<Pose> = base_T_flange.iter().map(|p| mode.robot_term(p)).collect();
    let motions: Vec<(usize, Vector3<f64>, f64)> = (0..P.len())
        .filter(|&i| i != reference)
        .map(|i| {
            let (a, t) = axis_angle(&(P[reference].inverse() * P[i]).rotation);
            (i, a, t)
        })
        .collect();
    let mut min_axis_angle = if motions.len() >= 2 { PI } else { 0.0 };
    let mut closest_pair = None;
    for (k, (i, a, _)) in motions.iter().enumerate() {
        for (j, b, _) in &motions[k + 1..] {
            let ang = line_angle(a, b);
            if ang < min_axis_angle {
                min_axis_angle = ang;
                closest_pair = Some([*i, *j]);
            }
        }
    }
    let fold =
        |f: fn(f64, f64) -> f64, init: f64, v: &mut dyn Iterator<Item = f64>| v.fold(init, f);
    let min_motion_angle = fold(f64::min, f64::INFINITY, &mut motions.iter().map(|m| m.2));
    let max_motion_angle = fold(f64::max, 0.0, &mut motions.iter().map(|m| m.2));
    RotationSpread {
        reference,
        min_axis_angle,
        closest_pair,
        min_motion_angle: if motions.is_empty() {
            0.0
        } else {
            min_motion_angle
        },
        max_motion_angle,
        axis_spread: if P.len() >= 2 { axis_spread(&P).0 } else { 0.0 },
        min_tilt: if tilts.is_empty() {
            0.0
        } else {
            fold(f64::min, f64::INFINITY, &mut tilts.iter().copied())
        },
        max_tilt: fold(f64::max, 0.0, &mut tilts.iter().copied()),
    }
}

/// [`rotation_spread`] of planned poses, the least tilted as the reference.
pub fn spread_of(mode: Mode, poses: &[PlannedPose]) -> RotationSpread {
    let flanges: Vec<Pose> = poses.iter().map(|p| p.base_T_flange).collect();
    let tilts: Vec<f64> = poses.iter().map(|p| p.view.tilt).collect();
    rotation_spread(mode, &flanges, &tilts, least_tilted(poses))
}

fn least_tilted(poses: &[PlannedPose]) -> usize {
    let mut best = 0;
    for (i, p) in poses.iter().enumerate() {
        if p.view.tilt < poses[best].view.tilt {
            best = i;
        }
    }
    best
}

/// Why candidate views were dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RejectionCounts {
    /// IK did not converge inside the limits from any seed.
    pub unreachable: usize,
    /// Reachable, but every solution collides (or breaks the clearance).
    pub collision: usize,
    /// A corner outside the image margin or the depth range, or the printed side turned away.
    pub out_of_view: usize,
    /// A line of sight to the target blocked by the bin, the board or the arm.
    pub occluded: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanStatus {
    /// `n_poses` poses planned.
    Complete,
    /// Fewer feasible, sufficiently rotated views than asked for were found.
    TooFewPoses,
}

impl PlanStatus {
    pub fn name(self) -> &'static str {
        match self {
            PlanStatus::Complete => "complete",
            PlanStatus::TooFewPoses => "too_few_poses",
        }
    }
}

#[derive(Debug, Clone)]
pub struct CalibrationPlan {
    pub status: PlanStatus,
    pub mode: Mode,
    pub board: TargetBoard,
    pub mount: TargetMount,
    /// The config's camera mount: `flange_T_cam` (eye in hand) or `base_T_cam`.
    pub X_nominal: Pose,
    /// Camera–target distances sampled (m).
    pub distance_range: [f64; 2],
    /// The selected poses, the reference first.
    pub poses: Vec<PlannedPose>,
    pub spread: RotationSpread,
    /// Spread of the naive choice: the first `n_poses` feasible candidates.
    pub baseline: RotationSpread,
    /// Every feasible candidate, in generation order.
    pub feasible: Vec<PlannedPose>,
    pub attempts: usize,
    pub rejected: RejectionCounts,
    /// Clearance used (m).
    pub clearance: f64,
    pub settings: CalibrationPlanSettings,
}

impl CalibrationPlan {
    pub fn to_json(&self, cell: &Cell) -> Value {
        let eye_in_hand = self.mode == Mode::EyeInHand;
        let poses: Vec<Value> = self
            .poses
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let mut v = json!({
                    "index": i,
                    "candidate": p.candidate,
                    "q": p.q,
                    "base_T_flange": pose_to_rows(&p.base_T_flange),
                    "cam_T_target": pose_to_rows(&p.cam_T_target),
                    "tilt_deg": p.view.tilt.to_degrees(),
                    "distance_m": p.view.distance,
                    "depth_m": p.view.depth,
                    "image_margin_px": p.view.image_margin_px,
                    "corner_pixels": p.view.corner_pixels,
                    "clearance_m": p.clearance,
                });
                if eye_in_hand {
                    v["base_T_cam"] = json!(pose_to_rows(&p.base_T_cam));
                } else {
                    v["base_T_target"] = json!(pose_to_rows(&p.base_T_target));
                }
                v
            })
            .collect();
        let mut target = json!({
            "corners": self.board.corners,
            "size_m": self.board.size,
            "spacing_m": self.board.spacing(),
            "thickness_m": self.board.thickness,
            "border_m": self.board.border,
        });
        match self.mount {
            TargetMount::World { world_T_target } => {
                target["world_T_target"] = json!(pose_to_rows(&world_T_target));
                target["base_T_target"] =
                    json!(pose_to_rows(&(cell.base_T_world() * world_T_target)));
            }
            TargetMount::Flange { flange_T_target } => {
                target["flange_T_target"] = json!(pose_to_rows(&flange_T_target));
            }
        }
        let s = &self.settings;
        json!({
            "cell": cell.config.name,
            "mode": self.mode.name(),
            "status": self.status.name(),
            "n_requested": s.n_poses,
            "n_planned": self.poses.len(),
            "seed": s.seed,
            "target": target,
            "camera": {self.mode.x_name(): pose_to_rows(&self.X_nominal)},
            "poses": poses,
            "spread": self.spread.to_json(),
            "baseline_first_feasible": self.baseline.to_json(),
            "candidates": {
                "attempts": self.attempts,
                "feasible": self.feasible.len(),
                "rejected": {
                    "unreachable": self.rejected.unreachable,
                    "collision": self.rejected.collision,
                    "out_of_view": self.rejected.out_of_view,
                    "occluded": self.rejected.occluded,
                },
            },
            "settings": {
                "max_tilt_deg": s.max_tilt.to_degrees(),
                "distance_m": self.distance_range,
                "max_center_offset": s.max_center_offset,
                "image_margin_px": s.image_margin_px,
                "clearance_m": self.clearance,
                "min_motion_angle_deg": s.min_motion_angle.to_degrees(),
            },
        })
    }
}

/// The distance range at which the target fits the image whole with the margin: from 1.3 times
/// the distance where it fills it face-on (so tilts and image offsets still fit) to about twice
/// that, inside the depth range.
pub fn default_distance_range(
    cell: &Cell,
    board: &TargetBoard,
    s: &CalibrationPlanSettings,
) -> Result<[f64; 2], String> {
    let c = &cell.config.camera;
    let k = &c.camera;
    let (hw, hh) = (
        0.5 * k.width as f64 - s.image_margin_px,
        0.5 * k.height as f64 - s.image_margin_px,
    );
    if hw <= 0.0 || hh <= 0.0 {
        return Err(format!(
            "an image margin of {} px leaves nothing of the {}x{} image",
            s.image_margin_px, k.width, k.height
        ));
    }
    let fit = (k.fx * 0.5 * board.size[0] / hw).max(k.fy * 0.5 * board.size[1] / hh);
    let reach = 0.5 * board.size[0].hypot(board.size[1]) * s.max_tilt.sin();
    let lo = (1.3 * fit).max(c.min_depth + reach + 0.02);
    let hi = (c.max_depth - reach).min((2.2 * fit).max(lo + 0.15));
    if hi < lo {
        return Err(format!(
            "the {} x {} m corner grid cannot be seen whole inside the depth range [{}, {}] m",
            board.size[0], board.size[1], c.min_depth, c.max_depth
        ));
    }
    Ok([lo, hi])
}

/// A seeded camera pose in the target frame.
fn sample_target_T_cam(
    rng: &mut ChaCha8Rng,
    s: &CalibrationPlanSettings,
    range: [f64; 2],
    camera: &PinholeCamera,
) -> Pose {
    let cos_t = rng.random_range(s.max_tilt.cos()..=1.0);
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let phi = rng.random_range(-PI..PI);
    let d = rng.random_range(range[0]..=range[1]);
    let roll = rng.random_range(-PI..PI);
    let off_x = rng.random_range(-1.0..=1.0) * s.max_center_offset;
    let off_y = rng.random_range(-1.0..=1.0) * s.max_center_offset;
    let c = Vector3::new(d * sin_t * phi.cos(), d * sin_t * phi.sin(), d * cos_t);
    // Look at the target centre, roll about the line of sight, then turn the camera so that the
    // centre appears off the optical axis.
    let z = -c / d;
    let x_ref = if z.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let x0 = (x_ref - z * z.dot(&x_ref)).normalize();
    let y0 = z.cross(&x0);
    let look = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[x0, y0, z]),
    ));
    let half_x = (0.5 * camera.width as f64 / camera.fx).atan();
    let half_y = (0.5 * camera.height as f64 / camera.fy).atan();
    let turn = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), off_y * half_y)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), off_x * half_x);
    let rot = look * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll) * turn;
    Pose::from_parts(Translation3::from(c), rot)
}

/// Thin capsules from just in front of the camera to just before each outline point (world).
fn sight_lines(
    world_T_cam: &Pose,
    world_T_target: &Pose,
    board: &TargetBoard,
) -> Vec<NamedPrimitive> {
    let o = world_T_cam.translation.vector;
    board
        .outline_points()
        .iter()
        .enumerate()
        .filter_map(|(k, p)| {
            let p = (world_T_target * nalgebra::Point3::from(*p)).coords;
            let d = p - o;
            let len = d.norm() - SIGHT_START_GAP - SIGHT_END_GAP;
            if len <= 0.0 {
                return None;
            }
            let dir = d.normalize();
            let mid = o + dir * (SIGHT_START_GAP + 0.5 * len);
            let rot = UnitQuaternion::rotation_between(&Vector3::z(), &dir)
                .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI));
            Some(NamedPrimitive::new(
                format!("sight_line.{k}"),
                Pose::from_parts(Translation3::from(mid), rot),
                Primitive::Capsule {
                    radius: SIGHT_RADIUS,
                    length: len,
                },
            ))
        })
        .collect()
}

enum Verdict {
    Feasible(Box<PlannedPose>),
    Unreachable,
    Collision,
    OutOfView,
    Occluded,
}

struct Planner<'a> {
    cell: &'a Cell,
    board: &'a TargetBoard,
    s: &'a CalibrationPlanSettings,
    geometry: RobotGeometry,
    obstacles: Vec<ObstacleSet>,
    clearance: f64,
    self_margin: f64,
    /// (robot body, obstacle) pairs the cell allows to touch.
    allowed_contacts: Vec<(String, String)>,
    eye_in_hand: bool,
    /// Eye in hand: the fixed target; eye to hand: the fixed camera (base frame).
    base_T_fixed: Pose,
    /// Eye in hand: flange_T_cam; eye to hand: flange_T_target.
    flange_T_moving: Pose,
    ws: Workspace,
    kin: Data,
    cdata: CollisionData,
}

impl Planner<'_> {
    fn fail(&self, e: CollisionError) -> CalibrationPlanError {
        CalibrationPlanError::Setup {
            cell: self.cell.config.name.clone(),
            problem: format!("collision check: {e}"),
        }
    }

    fn evaluate(
        &mut self,
        candidate: usize,
        target_T_cam: &Pose,
        seeds: &[Vec<f64>],
    ) -> Result<Verdict, CalibrationPlanError> {
        let cell = self.cell;
        let base_T_flange_goal = if self.eye_in_hand {
            self.base_T_fixed * target_T_cam * self.flange_T_moving.inverse()
        } else {
            self.base_T_fixed * target_T_cam.inverse() * self.flange_T_moving.inverse()
        };
        // The view itself does not depend on the arm: reject it before any IK.
        let camera = cell.config.camera.camera;
        let cam_T_target = target_T_cam.inverse();
        match target_view(&camera, &cam_T_target, self.board) {
            Some(v) if self.view_ok(&v) => {}
            _ => return Ok(Verdict::OutOfView),
        }
        let base_T_tcp_goal = base_T_flange_goal * cell.robot.flange_T_tcp();
        let clearance_settings = TrajectoryCheckSettings {
            margin: self.clearance,
            self_collision_margin: self.self_margin,
            allowed_contacts: self.allowed_contacts.clone(),
            ..TrajectoryCheckSettings::default()
        };
        let mut reached = false;
        for seed in seeds {
            let r = solve_ik(
                &cell.robot,
                &mut self.ws,
                &base_T_tcp_goal,
                seed,
                &self.s.ik,
            )
            .map_err(|e| CalibrationPlanError::Setup {
                cell: cell.config.name.clone(),
                problem: format!("IK: {e}"),
            })?;
            if !r.success() || !cell.robot.within_limits(&r.q) {
                continue;
            }
            reached = true;
            let obstacles: Vec<&ObstacleSet> = self.obstacles.iter().collect();
            let report = check_configuration(
                &cell.robot,
                &self.geometry,
                &mut self.cdata,
                &cell.world_T_base,
                &r.q,
                &obstacles,
                &clearance_settings,
            )
            .map_err(|e| self.fail(e))?;
            if report.collides {
                continue;
            }
            // Recompute everything from FK of the solution, not from the goal.
            let base_T_flange = base_T_flange(&cell.robot, &mut self.kin, &r.q).map_err(|e| {
                CalibrationPlanError::Setup {
                    cell: cell.config.name.clone(),
                    problem: format!("FK: {e}"),
                }
            })?;
            let (base_T_cam, base_T_target) = if self.eye_in_hand {
                (base_T_flange * self.flange_T_moving, self.base_T_fixed)
            } else {
                (self.base_T_fixed, base_T_flange * self.flange_T_moving)
            };
            let cam_T_target = base_T_cam.inverse() * base_T_target;
            let view = match target_view(&camera, &cam_T_target, self.board) {
                Some(v) if self.view_ok(&v) => v,
                _ => return Ok(Verdict::OutOfView),
            };
            if !self.sight_clear(&r.q, &base_T_cam, &base_T_target)? {
                return Ok(Verdict::Occluded);
            }
            return Ok(Verdict::Feasible(Box::new(PlannedPose {
                candidate,
                q: r.q,
                base_T_flange,
                base_T_cam,
                base_T_target,
                cam_T_target,
                view,
                clearance: report.obstacles.min_distance,
            })));
        }
        Ok(if reached {
            Verdict::Collision
        } else {
            Verdict::Unreachable
        })
    }

    fn view_ok(&self, v: &TargetView) -> bool {
        let c = &self.cell.config.camera;
        v.facing
            && v.tilt <= self.s.max_tilt + 1e-9
            && v.image_margin_px >= self.s.image_margin_px
            && v.depth[0] >= c.min_depth
            && v.depth[1] <= c.max_depth
    }

    /// Lines of sight to the outline points, clear of the cell's static obstacles and of the arm,
    /// tool and camera housing at q (and a flange-mounted board: its own face cannot hide it,
    /// but a tilted view may graze its edge).
    fn sight_clear(
        &mut self,
        q: &[f64],
        base_T_cam: &Pose,
        base_T_target: &Pose,
    ) -> Result<bool, CalibrationPlanError> {
        let cell = self.cell;
        let w = cell.world_T_base;
        let lines = sight_lines(&(w * base_T_cam), &(w * base_T_target), self.board);
        let tool = ToolShapes::from_parts(&lines).map_err(|e| self.fail(e))?;
        // The cell's obstacles only: a board lying in the cell cannot hide its own face.
        let statics = [&self.obstacles[0]];
        let margin = PoseCheckSettings {
            margin: SIGHT_MARGIN,
        };
        if check_tool_pose(&tool, &Pose::identity(), &statics, &margin)
            .map_err(|e| self.fail(e))?
            .collides
        {
            return Ok(false);
        }
        let set = ObstacleSet::from_primitives(&lines).map_err(|e| self.fail(e))?;
        let settings = TrajectoryCheckSettings {
            margin: SIGHT_MARGIN,
            check_self_collision: false,
            ..TrajectoryCheckSettings::default()
        };
        let r = check_configuration(
            &cell.robot,
            &self.geometry,
            &mut self.cdata,
            &w,
            q,
            &[&set],
            &settings,
        )
        .map_err(|e| self.fail(e))?;
        Ok(!r.obstacles.collides)
    }
}

/// Greedy farthest-point selection on the motion axes; returns indices into `feasible`, the
/// reference first.
fn select(mode: Mode, feasible: &[PlannedPose], n: usize, min_motion_angle: f64) -> Vec<usize> {
    if feasible.is_empty() {
        return Vec::new();
    }
    let reference = least_tilted(feasible);
    let p_ref_inv = mode
        .robot_term(&feasible[reference].base_T_flange)
        .inverse();
    let motions: Vec<(Vector3<f64>, f64)> = feasible
        .iter()
        .map(|p| axis_angle(&(p_ref_inv * mode.robot_term(&p.base_T_flange)).rotation))
        .collect();
    let eligible: Vec<usize> = (0..feasible.len())
        .filter(|&i| i != reference && motions[i].1 >= min_motion_angle)
        .collect();
    let mut chosen = vec![reference];
    let mut taken = vec![false; feasible.len()];
    taken[reference] = true;
    while chosen.len() < n {
        // Score: the smallest line angle to the axes chosen so far (π before the first);
        // ties go to the larger rotation, then the earlier candidate.
        let mut best: Option<(f64, f64, usize)> = None;
        for &i in &eligible {
            if taken[i] {
                continue;
            }
            let score = chosen[1..]
                .iter()
                .map(|&j| line_angle(&motions[i].0, &motions[j].0))
                .fold(PI, f64::min);
            let better = match best {
                None => true,
                Some((bs, ba, _)) => {
                    score > bs + 1e-12 || (score > bs - 1e-12 && motions[i].1 > ba)
                }
            };
            if better {
                best = Some((score, motions[i].1, i));
            }
        }
        let Some((_, _, i)) = best else { break };
        taken[i] = true;
        chosen.push(i);
    }
    chosen
}

/// Plans calibration poses for the cell's camera; `mount` None = [`TargetMount::default_for`].
/// An eye-in-hand camera needs a [`TargetMount::World`] target, a fixed one a
/// [`TargetMount::Flange`] target.
pub fn plan_calibration_poses(
    cell: &Cell,
    board: &TargetBoard,
    mount: Option<TargetMount>,
    s: &CalibrationPlanSettings,
) -> Result<CalibrationPlan, CalibrationPlanError> {
    s.validate()?;
    let bp = board.problems();
    if !bp.is_empty() {
        return Err(CalibrationPlanError::Target(bp));
    }
    let setup = |problem: String| CalibrationPlanError::Setup {
        cell: cell.config.name.clone(),
        problem,
    };
    let mount = mount.unwrap_or_else(|| TargetMount::default_for(cell, board));
    let (mode, X_nominal) = match cell.config.camera.mount {
        CameraMount::EyeInHand { flange_T_cam } => (Mode::EyeInHand, flange_T_cam),
        CameraMount::EyeToHand { base_T_cam } => (Mode::EyeToHand, base_T_cam),
    };
    let distance_range = match s.distance {
        Some(d) => d,
        None => default_distance_range(cell, board, s).map_err(setup)?,
    };
    let scene = collision_scene(cell)?;
    let clearance = s.clearance.unwrap_or(scene.settings.margin);
    let self_margin = scene.settings.self_margin;
    let allowed_contacts = scene.allowed_contacts.clone();
    let mut obstacles = vec![scene.obstacles];
    let (geometry, base_T_fixed, flange_T_moving) = match (mode, mount) {
        (Mode::EyeInHand, TargetMount::World { world_T_target }) => {
            let board_set =
                ObstacleSet::from_primitives(&[board.board_primitive(&world_T_target, "target")])
                    .map_err(|e| setup(format!("target board: {e}")))?;
            obstacles.push(board_set);
            (scene.robot, cell.base_T_world() * world_T_target, X_nominal)
        }
        (Mode::EyeToHand, TargetMount::Flange { flange_T_target }) => {
            // The board rides with the tool: add it to the tool's body (in the TCP frame).
            let tcp_T_target = cell.robot.flange_T_tcp().inverse() * flange_T_target;
            let tool = ToolShapes::new(&scene.tool_geometry, None)
                .and_then(|t| t.with_attached(&[board.board_primitive(&tcp_T_target, "target")]))
                .map_err(|e| setup(format!("tool with target: {e}")))?;
            let geometry = RobotGeometry::new(
                &cell.robot,
                Some(&tool),
                None,
                &SelfCollisionSettings {
                    contact_tolerance: self_margin,
                    ..SelfCollisionSettings::default()
                },
            )
            .map_err(|e| setup(format!("collision geometry: {e}")))?;
            (geometry, X_nominal, flange_T_target)
        }
        (Mode::EyeInHand, TargetMount::Flange { .. }) => {
            return Err(setup(
                "the camera is on the flange (eye in hand), so the target must stand still: give \
                 its pose in the world, not on the flange"
                    .into(),
            ))
        }
        (Mode::EyeToHand, TargetMount::World { .. }) => {
            return Err(setup(
                "the camera is fixed (eye to hand), so the target must ride on the flange: give \
                 flange_T_target, not a pose in the world"
                    .into(),
            ))
        }
    };
    let mut planner = Planner {
        cell,
        board,
        s,
        geometry,
        obstacles,
        clearance,
        self_margin,
        allowed_contacts,
        eye_in_hand: mode == Mode::EyeInHand,
        base_T_fixed,
        flange_T_moving,
        ws: Workspace::new(&cell.robot),
        kin: Data::new(&cell.robot),
        cdata: CollisionData::new(&cell.robot),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
    let mut feasible: Vec<PlannedPose> = Vec::new();
    let mut rejected = RejectionCounts::default();
    let mut attempts = 0;
    let base_seeds: Vec<Vec<f64>> = cell
        .view_configurations
        .iter()
        .cloned()
        .chain(std::iter::once(cell.robot.mid_configuration()))
        .collect();
    while feasible.len() < s.candidates() && attempts < s.max_attempts() {
        let target_T_cam =
            sample_target_T_cam(&mut rng, s, distance_range, &cell.config.camera.camera);
        // The last feasible solution first: neighbouring views are often one wrist turn away.
        let seeds: Vec<Vec<f64>> = feasible
            .last()
            .map(|p| p.q.clone())
            .into_iter()
            .chain(base_seeds.iter().cloned())
            .collect();
        match planner.evaluate(attempts, &target_T_cam, &seeds)? {
            Verdict::Feasible(p) => feasible.push(*p),
            Verdict::Unreachable => rejected.unreachable += 1,
            Verdict::Collision => rejected.collision += 1,
            Verdict::OutOfView => rejected.out_of_view += 1,
            Verdict::Occluded => rejected.occluded += 1,
        }
        attempts += 1;
    }
    let chosen = select(mode, &feasible, s.n_poses, s.min_motion_angle);
    let poses: Vec<PlannedPose> = chosen.iter().map(|&i| feasible[i].clone()).collect();
    let baseline_set: Vec<PlannedPose> = feasible.iter().take(s.n_poses).cloned().collect();
    Ok(CalibrationPlan {
        status: if poses.len() >= s.n_poses {
            PlanStatus::Complete
        } else {
            PlanStatus::TooFewPoses
        },
        mode,
        board: *board,
        mount,
        X_nominal,
        distance_range,
        spread: spread_of(mode, &poses),
        baseline: spread_of(mode, &baseline_set),
        poses,
        feasible,
        attempts,
        rejected,
        clearance,
        settings: s.clone(),
    })
}
