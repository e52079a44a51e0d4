//! From the simulated cell to the perception layer, and the simulated cell from a [`Cell`].
//!
//! [`to_perception`] turns a [`Capture`] into exactly what a real detector and RGB-D sensor
//! hand over: a [`PerceptionInput`] (the JSON shape of `tests/data/perception/*.json`) and the
//! depth image with its camera, the two things [`crate::cell::plan_pick`] takes. Conventions,
//! checked against `perception`:
//! - keypoints and boxes are in the colour camera's pixels (`[camera]` of the cell), OpenCV
//!   pixel centres, COCO visibility, one entry per model keypoint in the model's order (the sim
//!   object is built from the same model, so its keypoint order is the model's);
//! - depth is metres along the optical axis in the depth camera's pixels, which shares the
//!   colour camera's optical centre and axes (a registered pair), so 3D points come out in the
//!   colour camera frame; "no data" is NaN (the sim writes 0, the perception layer accepts
//!   both);
//! - the colour → depth pixel map of the perception setup must be the rendered depth image's:
//!   for cells without `[camera.depth]` it is computed from the two cameras (nothing to do);
//!   with `[camera.depth]` and a depth resolution other than the configured one, plan with
//!   [`cell_for_sensor`] (checked: a stale map is an error, not a silent offset);
//! - robot state: eye-in-hand inputs carry `q` (the controller's reading, the true q by
//!   default), so `base_T_flange` comes from the cell's FK exactly as on the real robot; the sim
//!   arm must stand at the cell's `world_T_base` ([`arm_for_cell`]);
//! - ids: `objects[i].id = i`, per capture as from a real detector (no identity across
//!   captures); [`SimPerception::truth_of`] maps an id back to the simulated object.

use super::arm::{ArmSettings, SimArm};
use super::camera::SimCamera;
use super::camera::{CameraMount as SimMount, CameraView, Capture, CaptureNoise, DetectionTruth};
use super::gripper::{ParallelJawSpec, SuctionSpec, ToolSpec};
use super::world::WorldSettings;
use super::world::{invalid, BinSpec, ObjectPrimitive, ObjectSpec, SimWorld, TableSpec};
use super::SimError;
use crate::cell::Cell;
use crate::collision::ToolGeometry;
use crate::perception::input::BBox;
use crate::perception::{
    CameraMount, DepthImage, Detection, ObjectModel, PerceptionInput, PinholeCamera, PixelMap,
    Symmetry,
};

/// How the simulated RGB-D sensor of a cell is built ([`sim_camera`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SensorSettings {
    /// Depth image size (px); None: the depth camera's own size (`[camera.depth]`, else the
    /// colour camera: depth registered to colour). The intrinsics are scaled to it.
    ///
    /// The seed cells' depth lookups are tuned in depth pixels for their own resolution: at
    /// 160 × 120 the AUBO cell's bobbin tube is ~5 depth pixels wide and its PCA (150 points
    /// within 12 mm of A) cannot be filled, so every bobbin asks for a re-view.
    pub depth_size: Option<[u32; 2]>,
    pub noise: CaptureNoise,
    /// See [`SimCamera::occlusion_tolerance`].
    pub occlusion_tolerance: f64,
    /// Objects whose visible mask fraction is below this are not detected at all.
    pub min_mask_area_ratio: f64,
}

impl Default for SensorSettings {
    fn default() -> Self {
        SensorSettings {
            depth_size: None,
            noise: CaptureNoise::default(),
            occlusion_tolerance: 0.001,
            min_mask_area_ratio: 0.05,
        }
    }
}

pub fn view_of(c: &PinholeCamera) -> CameraView {
    CameraView {
        width: c.width,
        height: c.height,
        fx: c.fx,
        fy: c.fy,
        cx: c.cx,
        cy: c.cy,
    }
}

pub fn pinhole_of(v: &CameraView) -> PinholeCamera {
    PinholeCamera {
        width: v.width,
        height: v.height,
        fx: v.fx,
        fy: v.fy,
        cx: v.cx,
        cy: v.cy,
    }
}

/// The cell's RGB-D camera in the simulator: the colour camera of `[camera]`, the depth camera
/// of `[camera.depth]` (or the colour camera) scaled to `depth_size`, mounted on the flange
/// (`flange_T_cam`) or fixed at `world_T_base * base_T_cam`, with the cell's depth range.
pub fn sim_camera(cell: &Cell, s: &SensorSettings) -> Result<SimCamera, SimError> {
    let c = &cell.config.camera;
    let color = view_of(&c.camera);
    let native = c.depth.as_ref().map_or(color, |d| view_of(&d.camera));
    let mut p = Vec::new();
    let depth = match s.depth_size {
        Some([w, h]) if w == 0 || h == 0 => {
            p.push(format!("depth_size must be at least 1x1, got {w}x{h}"));
            native
        }
        Some([w, h]) => native.scaled_to(w, h),
        None => native,
    };
    let mount = match c.mount {
        CameraMount::EyeInHand { flange_T_cam } => SimMount::EyeInHand { flange_T_cam },
        CameraMount::EyeToHand { base_T_cam } => SimMount::Fixed {
            world_T_cam: cell.world_T_base * base_T_cam,
        },
    };
    let cam = SimCamera {
        mount,
        color,
        depth,
        min_depth: c.min_depth,
        max_depth: c.max_depth,
        noise: s.noise.clone(),
        occlusion_tolerance: s.occlusion_tolerance,
        min_mask_area_ratio: s.min_mask_area_ratio,
    };
    p.extend(cam.problems());
    invalid("sensor settings", p)?;
    Ok(cam)
}

/// The colour → depth pixel map the perception setup needs for depth images of `depth`, when
/// the cell has a `[camera.depth]` (None otherwise: perception then derives it from the two
/// cameras). Without `rgb_to_depth` it is `K_depth K_colour⁻¹`; a configured `rgb_to_depth` is
/// composed with the rescaling from the configured depth size to `depth`'s (pixel centres kept).
pub fn depth_pixel_map(cell: &Cell, depth: &CameraView) -> Option<PixelMap> {
    let d = cell.config.camera.depth.as_ref()?;
    let colour = &cell.config.camera.camera;
    match d.rgb_to_depth {
        None => Some(PixelMap::between(colour, &pinhole_of(depth))),
        Some(PixelMap(m)) => {
            let sx = depth.width as f64 / d.camera.width as f64;
            let sy = depth.height as f64 / d.camera.height as f64;
            Some(PixelMap([
                [sx * m[0][0], sx * m[0][1], sx * m[0][2] + 0.5 * sx - 0.5],
                [sy * m[1][0], sy * m[1][1], sy * m[1][2] + 0.5 * sy - 0.5],
            ]))
        }
    }
}

/// The cell as the controller must plan with it when depth comes from `camera`: the same cell,
/// its colour → depth pixel map set for the rendered depth resolution.
pub fn cell_for_sensor(cell: &Cell, camera: &SimCamera) -> Cell {
    let mut out = cell.clone();
    if cell.config.camera.depth.is_some() {
        out.perception.pixel_map = depth_pixel_map(cell, &camera.depth);
    }
    out
}

/// Mass and surface of the simulated objects (the cell config does not describe them).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ObjectPhysics {
    /// kg
    pub mass: f64,
    pub friction: f64,
    pub restitution: f64,
}

impl ObjectPhysics {
    /// The values of the built-in object of the same class ([`ObjectSpec::bobbin`],
    /// [`ObjectSpec::usb_pack`], [`ObjectSpec::auto_part`]), else 1000 kg/m³ of the model's
    /// primitives, friction 0.5, restitution 0.1.
    pub fn for_model(model: &ObjectModel) -> ObjectPhysics {
        let builtin = [
            ObjectSpec::bobbin(),
            ObjectSpec::usb_pack(),
            ObjectSpec::auto_part(),
        ];
        if let Some(b) = builtin.iter().find(|b| b.class == model.name) {
            return ObjectPhysics {
                mass: b.mass,
                friction: b.friction,
                restitution: b.restitution,
            };
        }
        let volume = ObjectSpec {
            class: model.name.clone(),
            shape: primitives(model),
            mass: 1.0,
            friction: 0.5,
            restitution: 0.1,
            keypoints: vec![],
            symmetry_axis: None,
            two_sided_thickness: None,
        }
        .volume();
        ObjectPhysics {
            mass: 1000.0 * volume,
            friction: 0.5,
            restitution: 0.1,
        }
    }
}

fn primitives(model: &ObjectModel) -> Vec<ObjectPrimitive> {
    model
        .shape
        .iter()
        .map(|s| ObjectPrimitive {
            geometry: s.geometry.clone(),
            object_T_shape: s.object_T_shape,
        })
        .collect()
}

/// The cell's object as a sim object: class = the model's name, the model's primitives and
/// keypoints (same order), its symmetry axis for axisymmetric models.
pub fn object_spec(cell: &Cell, physics: &ObjectPhysics) -> Result<ObjectSpec, SimError> {
    let m = &cell.config.object;
    let spec = ObjectSpec {
        class: m.name.clone(),
        shape: primitives(m),
        mass: physics.mass,
        friction: physics.friction,
        restitution: physics.restitution,
        keypoints: m.keypoints.iter().map(|k| k.position).collect(),
        symmetry_axis: match m.symmetry {
            Symmetry::Axisymmetric { axis } => Some(axis.into_inner()),
            _ => None,
        },
        two_sided_thickness: match m.symmetry {
            Symmetry::PlanarTwoSided { thickness } => Some(thickness),
            _ => None,
        },
    };
    spec.validate()?;
    Ok(spec)
}

/// The cell's bin (`[bin]`) with the given wall and floor friction.
pub fn bin_spec(cell: &Cell, friction: f64) -> BinSpec {
    let b = &cell.config.bin;
    BinSpec {
        world_T_bin: b.world_T_bin,
        inner_size: b.inner_size,
        wall_thickness: b.wall_thickness,
        height: b.height,
        floor_thickness: b.floor_thickness,
        friction,
    }
}

/// A world with the cell's bin (friction 0.5) on a table 0.1 m larger on every side; no
/// objects yet (drop them with [`SimWorld::drop_objects`] and [`object_spec`]).
pub fn world_for_cell(cell: &Cell, settings: WorldSettings) -> Result<SimWorld, SimError> {
    let bin = bin_spec(cell, 0.5);
    let table = TableSpec::under_bin(&bin, 0.1);
    SimWorld::new(settings, bin, Some(table))
}

/// The cell's tool as a sim tool: the collision geometry of `cell::scene::tool_geometry` (same
/// fingers, palm and cup) with the config's finger force and otherwise the sim's default
/// dynamics (60 kPa vacuum).
pub fn tool_spec(cell: &Cell) -> ToolSpec {
    match crate::cell::scene::tool_geometry(&cell.config.tool) {
        ToolGeometry::ParallelGripper(g) => {
            let mut s = ParallelJawSpec::new(g.max_opening, g.finger_size);
            s.palm_size = g.palm_size;
            s.fingertip_z = g.fingertip_z;
            if let crate::cell::config::Gripper::ParallelJaw { force, .. } =
                cell.config.tool.gripper
            {
                s.max_force = force;
            }
            ToolSpec::ParallelJaw(s)
        }
        ToolGeometry::SuctionCup(c) => {
            let mut s = SuctionSpec::new(c.cup_diameter);
            s.cup_length = c.cup_length;
            s.stem_diameter = c.stem_diameter;
            s.stem_length = c.stem_length;
            s.compliance = c.bellows_stroke;
            ToolSpec::Suction(s)
        }
    }
}

/// The cell's robot (with its TCP) at the cell's `world_T_base`, in configuration `q0`.
pub fn arm_for_cell(
    world: &mut SimWorld,
    cell: &Cell,
    q0: &[f64],
    settings: &ArmSettings,
) -> Result<SimArm, SimError> {
    SimArm::new(world, &cell.robot, &cell.world_T_base, q0, settings)
}

/// What the perception layer gets from one simulated capture, plus the truth behind it.
#[derive(Debug, Clone, PartialEq)]
pub struct SimPerception {
    pub input: PerceptionInput,
    /// Metres along the optical axis, NaN where there is no data.
    pub depth: DepthImage,
    pub depth_camera: PinholeCamera,
    /// `truth[id]` belongs to the detection with that id (ids are the capture's order).
    pub truth: Vec<DetectionTruth>,
}

impl SimPerception {
    /// The depth argument of [`crate::cell::plan_pick`] and `perception::Capture::new`.
    pub fn depth(&self) -> Option<(&DepthImage, PinholeCamera)> {
        Some((&self.depth, self.depth_camera))
    }

    /// The simulated object behind a detection id (None for ids the capture did not make).
    pub fn truth_of(&self, object_id: u64) -> Option<&DetectionTruth> {
        usize::try_from(object_id)
            .ok()
            .and_then(|i| self.truth.get(i))
    }
}

/// Converts a capture for the perception layer of `cell` (see the module docs for the
/// conventions). `q_reading` is the controller's reading of the joints at capture time (None:
/// the capture's true q); `review_attempt` counts the re-views already made for this pick.
pub fn to_perception(
    cell: &Cell,
    cap: &Capture,
    q_reading: Option<&[f64]>,
    review_attempt: u32,
) -> Result<SimPerception, SimError> {
    let mut p = Vec::new();
    let colour = cell.config.camera.camera;
    if cap.color != view_of(&colour) {
        p.push(format!(
            "the capture's colour camera {:?} is not the cell's [camera] {colour:?}",
            cap.color
        ));
    }
    let (w, h) = (
        cap.depth_view.width as usize,
        cap.depth_view.height as usize,
    );
    if cap.depth.len() != w * h {
        p.push(format!(
            "the depth image has {} pixels, its {w}x{h} camera needs {}",
            cap.depth.len(),
            w * h
        ));
    }
    if let Some(have) = cell.perception.pixel_map {
        let want = depth_pixel_map(cell, &cap.depth_view)
            .unwrap_or_else(|| PixelMap::between(&colour, &pinhole_of(&cap.depth_view)));
        let off = have
            .0
            .iter()
            .flatten()
            .zip(want.0.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if off > 1e-9 {
            p.push(format!(
                "the cell's colour -> depth pixel map {:?} is not the one of the {w}x{h} depth image {:?}; plan with sim::cell_for_sensor",
                have.0, want.0
            ));
        }
    }
    let q = match cell.perception.mount {
        CameraMount::EyeInHand { .. } => match q_reading.map(<[f64]>::to_vec).or(cap.q.clone()) {
            Some(q) => Some(q),
            None => {
                p.push("an eye-in-hand capture needs the joint positions (capture with the arm, or give q_reading)".into());
                None
            }
        },
        CameraMount::EyeToHand { .. } => None,
    };
    invalid("capture", p)?;
    let objects = cap
        .detections
        .iter()
        .enumerate()
        .map(|(i, d)| Detection {
            id: Some(i as u64),
            class: d.class.clone(),
            score: d.score,
            bbox: BBox {
                u_min: d.bbox.u_min,
                v_min: d.bbox.v_min,
                u_max: d.bbox.u_max,
                v_max: d.bbox.v_max,
            },
            mask_area_ratio: d.mask_area_ratio,
            keypoints: d.keypoints.clone(),
            keypoints_cam: None,
        })
        .collect();
    let input = PerceptionInput {
        camera: colour,
        base_T_flange: None,
        q,
        depth: None,
        objects,
        review_attempt,
    };
    let depth = DepthImage {
        width: w,
        height: h,
        data: cap
            .depth
            .iter()
            .map(|&z| if z > 0.0 { z } else { f32::NAN })
            .collect(),
    };
    Ok(SimPerception {
        input,
        depth,
        depth_camera: pinhole_of(&cap.depth_view),
        truth: cap.detections.iter().map(|d| d.truth.clone()).collect(),
    })
}
