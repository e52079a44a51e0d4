//! The physics world: gravity along −z, the bin (floor and four walls), a table, objects made
//! of primitives, dropped at seeded poses and settled.
//!
//! Settings that matter (measured, `/work/shared/notes/simulation.md`): `length_unit = 0.1`
//! (with rapier's default 1.0, contacts of these centimetre objects reach 7.8 mm deep), gravity
//! set explicitly (rapier's default is −Y), objects allowed to sleep.

use super::{check_finite, from_rapier, groups, to_rapier, vec_from_rapier, SimError};
use crate::model::ShapeGeometry;
use crate::spatial::Pose;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::math::{Pose as RPose, Vector as RVector};
use rapier3d::parry::bounding_volume::BoundingVolume;
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle, SharedShape,
};
use std::f64::consts::PI;

/// Who owns a collider, stored in the collider's `user_data`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Owner {
    Bin,
    Table,
    Ground,
    /// A box added with [`SimWorld::add_static_box`].
    Fixture,
    /// Index into [`SimWorld::objects`].
    Object(usize),
    /// Index into the arm's `model.links`.
    RobotLink(usize),
    /// A part of the tool (palm, finger, cup).
    Tool(usize),
    Unknown,
}

impl Owner {
    pub(crate) fn encode(self) -> u128 {
        let (kind, index) = match self {
            Owner::Bin => (1u128, 0usize),
            Owner::Table => (2, 0),
            Owner::Ground => (3, 0),
            Owner::Fixture => (7, 0),
            Owner::Object(i) => (4, i),
            Owner::RobotLink(i) => (5, i),
            Owner::Tool(i) => (6, i),
            Owner::Unknown => (0, 0),
        };
        (kind << 64) | index as u128
    }

    pub(crate) fn decode(data: u128) -> Owner {
        let index = (data & u64::MAX as u128) as usize;
        match data >> 64 {
            1 => Owner::Bin,
            2 => Owner::Table,
            3 => Owner::Ground,
            4 => Owner::Object(index),
            5 => Owner::RobotLink(index),
            6 => Owner::Tool(index),
            7 => Owner::Fixture,
            _ => Owner::Unknown,
        }
    }

    pub fn is_robot(self) -> bool {
        matches!(self, Owner::RobotLink(_) | Owner::Tool(_))
    }

    pub fn is_static_scene(self) -> bool {
        matches!(
            self,
            Owner::Bin | Owner::Table | Owner::Ground | Owner::Fixture
        )
    }
}

/// Integration settings of the world.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WorldSettings {
    /// Physics step (s). The controller may tick faster or slower (see `arm`).
    pub physics_dt: f64,
    /// rapier's `length_unit` (m): the typical object size, scales its tolerances.
    pub length_unit: f64,
    /// Gravity in the world frame (m/s²).
    pub gravity: [f64; 3],
    /// rapier solver iterations (substeps) per step, for every island.
    pub solver_iterations: usize,
    /// Extra iterations for islands that hold an object (a pile, a grasp). The arm alone runs
    /// with `solver_iterations`: each iteration costs it 13-19 µs (the multibody dominates the
    /// step), while piles and grasps need the accuracy.
    pub object_extra_solver_iterations: usize,
    /// PGS iterations inside each solver substep (rapier's default: 1). With 1, friction
    /// between the PD multibody arm's finger links and a grasped object does not converge: the
    /// object creeps out of a 20 N grip at mm/s while nothing else touches it (3 of 4 seed-000
    /// attempts held); 3 holds (49 of 49 on the same episodes).
    pub pgs_iterations: usize,
    /// PGS iterations while a parallel-jaw gripper is closed (`SimCell` switches them from the
    /// close to the open, [`SimWorld::set_grasp_pgs`]). With 3, a 40 g bobbin squeezed at 20 N
    /// per finger, with nothing else touching it, slid 1.5–10 mm and turned up to 11.5° in the fingers between
    /// the grip and the end of the 10 s hold (10 single-bobbin AUBO episodes, seeds 500–509).
    /// A rubber-padded grip with 75 times the friction it needs does not creep: the creep is
    /// the solver's. With 16 (and `grasped_object_extra_solver_iterations` = 0): 1.1–1.5 mm,
    /// at most 0.4°.
    pub grasp_pgs_iterations: usize,
    /// Extra solver iterations of the object a parallel jaw holds, instead of
    /// `object_extra_solver_iterations`, from the grip to the release. Every substep rebuilds
    /// the arm's multibody mass matrix, so the grasp's island is cheaper with more PGS
    /// iterations and fewer substeps: 8 PGS iterations with the 2 extra substeps held as well
    /// (at most 1.9 mm, 1.0°) and cost the Panda cell's episode 11 % of its speed; 16 with none
    /// make it 9 % faster than 3 with 2.
    pub grasped_object_extra_solver_iterations: usize,
    /// Objects may fall asleep once at rest (worth 1.3× in the measured scene).
    pub objects_can_sleep: bool,
    /// Continuous collision detection on objects (thin packs falling at 4 m/s move 4 mm per step).
    pub object_ccd: bool,
    /// Angular velocity damping of the objects (1/s): air drag and a little rolling resistance.
    pub object_angular_damping: f64,
    /// Contact stiffness as a spring: natural frequency (Hz) and damping ratio. rapier scales
    /// the spring with the contact's effective mass, so with its defaults (30 Hz, ratio 10)
    /// a light object under a large force sinks in deep: a 40 g bobbin squeezed with 20 N lets
    /// the fingers in by more than its radius.
    pub contact_frequency: f64,
    pub contact_damping_ratio: f64,
    /// rapier 0.36 keeps a pair's contact points unchanged while the pair moves less than this
    /// (m): with its default (0.05 × length_unit = 5 mm here) bobbins in a pile end up 5 mm
    /// inside each other, the new contacts of sub-shapes never generated. 0 turns it off.
    pub contact_recycle_distance: f64,
    /// Check pairs whose contact manifold shows no penetration with an exact contact query and
    /// repair the lost contacts (see `sim::contacts`); without it a few bobbin pairs settle
    /// up to 5 mm inside each other, with it the deepest of ten piles is 0.3 mm.
    pub repair_lost_contacts: bool,
    /// Object cylinders are built as prisms with this many sides (0 = exact parry cylinders).
    /// Exact cylinders lying on their side roll away with accelerating speed in parry 0.31: its
    /// polygonal-feature manifolds keep their contact points while the body turns less than 1°,
    /// so the points trail behind the true contact and the normal force pumps the roll. A
    /// 24-sided prism rests on a facet (flats within ±0.4 % of the radius: ±0.04 mm on the 9 mm
    /// tube) and stops rolling as a real bobbin does.
    pub object_cylinder_facets: usize,
}

impl Default for WorldSettings {
    fn default() -> Self {
        WorldSettings {
            physics_dt: 1e-3,
            length_unit: 0.1,
            gravity: [0.0, 0.0, -9.81],
            solver_iterations: 2,
            object_extra_solver_iterations: 2,
            pgs_iterations: 3,
            grasp_pgs_iterations: 16,
            grasped_object_extra_solver_iterations: 0,
            objects_can_sleep: true,
            object_ccd: true,
            object_angular_damping: 0.5,
            contact_frequency: 250.0,
            contact_damping_ratio: 3.0,
            contact_recycle_distance: 0.0,
            repair_lost_contacts: true,
            object_cylinder_facets: 24,
        }
    }
}

impl WorldSettings {
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        if !(self.physics_dt.is_finite() && self.physics_dt > 0.0 && self.physics_dt <= 0.02) {
            p.push(format!(
                "physics_dt must be in (0, 0.02] s, got {}",
                self.physics_dt
            ));
        }
        if !(self.length_unit.is_finite() && self.length_unit > 0.0) {
            p.push(format!("length_unit must be > 0, got {}", self.length_unit));
        }
        if !self.gravity.iter().all(|g| g.is_finite()) {
            p.push(format!("gravity must be finite, got {:?}", self.gravity));
        }
        if self.pgs_iterations == 0 {
            p.push("pgs_iterations must be >= 1".into());
        }
        if self.grasp_pgs_iterations == 0 {
            p.push("grasp_pgs_iterations must be >= 1".into());
        }
        if self.solver_iterations == 0 {
            p.push("solver_iterations must be >= 1".into());
        }
        if !(self.contact_frequency.is_finite() && self.contact_frequency > 0.0) {
            p.push(format!(
                "contact_frequency must be > 0 Hz, got {}",
                self.contact_frequency
            ));
        }
        if !(self.contact_damping_ratio.is_finite() && self.contact_damping_ratio >= 0.0) {
            p.push(format!(
                "contact_damping_ratio must be >= 0, got {}",
                self.contact_damping_ratio
            ));
        }
        if !(self.contact_recycle_distance.is_finite() && self.contact_recycle_distance >= 0.0) {
            p.push(format!(
                "contact_recycle_distance must be >= 0, got {}",
                self.contact_recycle_distance
            ));
        }
        if self.object_cylinder_facets != 0 && self.object_cylinder_facets < 6 {
            p.push(format!(
                "object_cylinder_facets must be 0 (exact) or >= 6, got {}",
                self.object_cylinder_facets
            ));
        }
        if !(self.object_angular_damping.is_finite() && self.object_angular_damping >= 0.0) {
            p.push(format!(
                "object_angular_damping must be >= 0, got {}",
                self.object_angular_damping
            ));
        }
        p
    }

    pub fn validate(&self) -> Result<(), SimError> {
        invalid("world settings", self.problems())
    }
}

pub(crate) fn invalid(what: &str, problems: Vec<String>) -> Result<(), SimError> {
    if problems.is_empty() {
        Ok(())
    } else {
        Err(SimError::Invalid {
            what: what.to_string(),
            problems,
        })
    }
}

fn positive(p: &mut Vec<String>, name: &str, v: f64) {
    if !(v.is_finite() && v > 0.0) {
        p.push(format!("{name} must be finite and > 0, got {v}"));
    }
}

fn non_negative(p: &mut Vec<String>, name: &str, v: f64) {
    if !(v.is_finite() && v >= 0.0) {
        p.push(format!("{name} must be finite and >= 0, got {v}"));
    }
}

/// An open box. `world_T_bin` is the centre of the inner floor surface, z up out of the bin; the
/// inner size runs along its x and y (the conventions of the cell config).
#[derive(Debug, Clone, PartialEq)]
pub struct BinSpec {
    pub world_T_bin: Pose,
    pub inner_size: [f64; 2],
    pub wall_thickness: f64,
    /// Wall height above the inner floor (m).
    pub height: f64,
    pub floor_thickness: f64,
    pub friction: f64,
}

impl BinSpec {
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        positive(&mut p, "bin.inner_size[0]", self.inner_size[0]);
        positive(&mut p, "bin.inner_size[1]", self.inner_size[1]);
        positive(&mut p, "bin.wall_thickness", self.wall_thickness);
        positive(&mut p, "bin.height", self.height);
        positive(&mut p, "bin.floor_thickness", self.floor_thickness);
        non_negative(&mut p, "bin.friction", self.friction);
        p
    }

    /// The five boxes (bin frame pose, full size): floor, walls at −x, +x, −y, +y.
    pub fn boxes(&self) -> Vec<(Pose, [f64; 3])> {
        let [ix, iy] = self.inner_size;
        let t = self.wall_thickness;
        let f = self.floor_thickness;
        let h = self.height + f;
        let zc = 0.5 * (self.height - f);
        let at = |x: f64, y: f64, z: f64| Pose::translation(x, y, z);
        vec![
            (at(0.0, 0.0, -0.5 * f), [ix + 2.0 * t, iy + 2.0 * t, f]),
            (at(-0.5 * (ix + t), 0.0, zc), [t, iy + 2.0 * t, h]),
            (at(0.5 * (ix + t), 0.0, zc), [t, iy + 2.0 * t, h]),
            (at(0.0, -0.5 * (iy + t), zc), [ix, t, h]),
            (at(0.0, 0.5 * (iy + t), zc), [ix, t, h]),
        ]
    }

    /// Whether a point (world frame) lies over the inner floor, at or above it (within `tol`).
    pub fn contains_point(&self, p_world: &Vector3<f64>, tol: f64) -> bool {
        let p = self.world_T_bin.inverse_transform_point(&(*p_world).into());
        p.x.abs() <= 0.5 * self.inner_size[0] + tol
            && p.y.abs() <= 0.5 * self.inner_size[1] + tol
            && p.z >= -tol
    }
}

/// A table top: `world_T_top` is the centre of the top surface, z up.
#[derive(Debug, Clone, PartialEq)]
pub struct TableSpec {
    pub world_T_top: Pose,
    pub size: [f64; 2],
    pub thickness: f64,
    pub friction: f64,
}

impl TableSpec {
    /// A table the bin stands on, `margin` larger than the bin on every side.
    pub fn under_bin(bin: &BinSpec, margin: f64) -> TableSpec {
        let top = bin.world_T_bin * Pose::translation(0.0, 0.0, -bin.floor_thickness);
        TableSpec {
            world_T_top: top,
            size: [
                bin.inner_size[0] + 2.0 * (bin.wall_thickness + margin),
                bin.inner_size[1] + 2.0 * (bin.wall_thickness + margin),
            ],
            thickness: 0.03,
            friction: 0.5,
        }
    }
}

/// A primitive of an object, posed in the object frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectPrimitive {
    pub geometry: ShapeGeometry,
    pub object_T_shape: Pose,
}

/// An object kind: primitives (conventions of [`ShapeGeometry`]: boxes by full size, cylinders
/// and capsules along local z), its mass and surface, and the detector's model keypoints.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSpec {
    /// Detector class name.
    pub class: String,
    pub shape: Vec<ObjectPrimitive>,
    pub mass: f64,
    pub friction: f64,
    pub restitution: f64,
    /// Model keypoints in the object frame (m).
    pub keypoints: Vec<Vector3<f64>>,
    /// For axisymmetric objects (seed 000): the axis through the object origin. The simulated
    /// detector then reports the keypoints on the generatrix that faces the camera, as the
    /// seed's "dynamic" keypoints are defined.
    pub symmetry_axis: Option<Vector3<f64>>,
    /// For thin plates that look the same from both faces (seed 002): the thickness. The
    /// keypoints are on the +z face; seen from the −z side the detector reports the same
    /// keypoints on the face it sees, i.e. in the frame `T(0, 0, −t) · Rx(π)`.
    pub two_sided_thickness: Option<f64>,
}

fn prim(geometry: ShapeGeometry, object_T_shape: Pose) -> ObjectPrimitive {
    ObjectPrimitive {
        geometry,
        object_T_shape,
    }
}

impl ObjectSpec {
    /// Seed 000's bobbin, as in `cell_configs/aubo_i3_bobbins.toml`: an 18 mm tube 0.10 m long
    /// along the object x axis between two 32 mm × 6 mm flanges at x = ±0.053. Keypoints A, B
    /// on the +z generatrix at x = ∓0.035. 40 g (plastic tube with yarn; an assumption).
    pub fn bobbin() -> ObjectSpec {
        let along_x = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), PI / 2.0);
        let at = |x: f64| Pose::from_parts(Translation3::new(x, 0.0, 0.0), along_x);
        ObjectSpec {
            class: "bobbin".into(),
            shape: vec![
                prim(
                    ShapeGeometry::Cylinder {
                        radius: 0.009,
                        length: 0.100,
                    },
                    at(0.0),
                ),
                prim(
                    ShapeGeometry::Cylinder {
                        radius: 0.016,
                        length: 0.006,
                    },
                    at(-0.053),
                ),
                prim(
                    ShapeGeometry::Cylinder {
                        radius: 0.016,
                        length: 0.006,
                    },
                    at(0.053),
                ),
            ],
            mass: 0.04,
            friction: 0.5,
            restitution: 0.1,
            keypoints: vec![
                Vector3::new(-0.035, 0.0, 0.009),
                Vector3::new(0.035, 0.0, 0.009),
            ],
            symmetry_axis: Some(Vector3::x()),
            two_sided_thickness: None,
        }
    }

    /// Seed 002's USB flash drive pack, as in `cell_configs/denso_vs6556_usb_packs.toml`: a
    /// 101 × 115 × 2 mm box with its top face at z = 0. 20 g (an assumption). Keypoints: the
    /// four corners of the top face and its centre.
    pub fn usb_pack() -> ObjectSpec {
        let (hx, hy) = (0.0505, 0.0575);
        ObjectSpec {
            class: "usb_pack".into(),
            shape: vec![prim(
                ShapeGeometry::Box {
                    size: [0.101, 0.115, 0.002],
                },
                Pose::translation(0.0, 0.0, -0.001),
            )],
            mass: 0.02,
            friction: 0.4,
            restitution: 0.05,
            keypoints: vec![
                Vector3::new(-hx, -hy, 0.0),
                Vector3::new(hx, -hy, 0.0),
                Vector3::new(hx, hy, 0.0),
                Vector3::new(-hx, hy, 0.0),
                Vector3::zeros(),
            ],
            symmetry_axis: None,
            two_sided_thickness: Some(0.002),
        }
    }

    /// Seed 001's crankcase oil separator cover, as in `cell_configs/panda_auto_parts.toml`: a
    /// 160 × 100 × 12 mm plate (top face at z = 6 mm), three 16 mm pins 25 mm tall and a 30 mm
    /// boss. 0.55 kg (cast aluminium; an assumption). Keypoints: the three pin tops, the boss top
    /// and two points on the plate, in the config's order.
    pub fn auto_part() -> ObjectSpec {
        let pin = |x: f64, y: f64| {
            prim(
                ShapeGeometry::Cylinder {
                    radius: 0.008,
                    length: 0.025,
                },
                Pose::translation(x, y, 0.0185),
            )
        };
        ObjectSpec {
            class: "oil_separator_cover".into(),
            shape: vec![
                prim(
                    ShapeGeometry::Box {
                        size: [0.160, 0.100, 0.012],
                    },
                    Pose::identity(),
                ),
                pin(-0.055, 0.025),
                pin(0.055, 0.025),
                pin(0.0, -0.028),
                prim(
                    ShapeGeometry::Cylinder {
                        radius: 0.015,
                        length: 0.012,
                    },
                    Pose::translation(0.0, 0.022, 0.012),
                ),
            ],
            mass: 0.55,
            friction: 0.5,
            restitution: 0.05,
            keypoints: vec![
                Vector3::new(-0.055, 0.025, 0.031),
                Vector3::new(0.055, 0.025, 0.031),
                Vector3::new(0.0, -0.028, 0.031),
                Vector3::new(0.0, 0.022, 0.018),
                Vector3::new(-0.065, -0.035, 0.006),
                Vector3::new(0.065, -0.035, 0.006),
            ],
            symmetry_axis: None,
            two_sided_thickness: None,
        }
    }

    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        if self.class.trim().is_empty() {
            p.push("class must not be empty".into());
        }
        if self.shape.is_empty() {
            p.push("shape: needs at least one primitive".into());
        }
        for (i, s) in self.shape.iter().enumerate() {
            let w = format!("shape[{i}]");
            match &s.geometry {
                ShapeGeometry::Box { size } => {
                    for (k, v) in size.iter().enumerate() {
                        positive(&mut p, &format!("{w}.size[{k}]"), *v);
                    }
                }
                ShapeGeometry::Cylinder { radius, length } => {
                    positive(&mut p, &format!("{w}.radius"), *radius);
                    positive(&mut p, &format!("{w}.length"), *length);
                }
                ShapeGeometry::Capsule { radius, length } => {
                    positive(&mut p, &format!("{w}.radius"), *radius);
                    non_negative(&mut p, &format!("{w}.length"), *length);
                }
                ShapeGeometry::Sphere { radius } => {
                    positive(&mut p, &format!("{w}.radius"), *radius)
                }
                ShapeGeometry::Mesh { filename } => p.push(format!(
                    "{w}: mesh '{filename}' is not supported; give primitives"
                )),
            }
            let t = s.object_T_shape.translation.vector;
            if !t.iter().all(|v| v.is_finite()) {
                p.push(format!("{w}.object_T_shape: not finite"));
            }
        }
        positive(&mut p, "mass", self.mass);
        non_negative(&mut p, "friction", self.friction);
        if !(self.restitution.is_finite() && (0.0..=1.0).contains(&self.restitution)) {
            p.push(format!(
                "restitution must be in [0, 1], got {}",
                self.restitution
            ));
        }
        for (k, kp) in self.keypoints.iter().enumerate() {
            if !kp.iter().all(|v| v.is_finite()) {
                p.push(format!("keypoints[{k}]: not finite"));
            }
        }
        if let Some(t) = self.two_sided_thickness {
            if !(t.is_finite() && t >= 0.0) {
                p.push(format!("two_sided_thickness must be >= 0, got {t}"));
            }
        }
        if let Some(a) = &self.symmetry_axis {
            if !(a.iter().all(|v| v.is_finite()) && a.norm() > 1e-9) {
                p.push("symmetry_axis must be a finite non-zero vector".into());
            }
        }
        p
    }

    pub fn validate(&self) -> Result<(), SimError> {
        invalid(&format!("object '{}'", self.class), self.problems())
    }

    /// Sum of the primitives' volumes (overlaps counted twice; used for the density only).
    pub fn volume(&self) -> f64 {
        self.shape
            .iter()
            .map(|s| geometry_volume(&s.geometry))
            .sum()
    }

    /// Radius of a sphere about the object origin that holds every primitive.
    pub fn bounding_radius(&self) -> f64 {
        self.shape
            .iter()
            .map(|s| s.object_T_shape.translation.vector.norm() + geometry_radius(&s.geometry))
            .fold(0.0, f64::max)
    }

    /// About `n` points spread over the object's outer surface with their outward normals
    /// (object frame). Points inside another primitive of the object are left out.
    pub fn surface_samples(&self, n: usize) -> Vec<SurfaceSample> {
        let areas: Vec<f64> = self
            .shape
            .iter()
            .map(|s| geometry_area(&s.geometry))
            .collect();
        let total: f64 = areas.iter().sum();
        let mut out = Vec::new();
        for (i, s) in self.shape.iter().enumerate() {
            let count = ((n as f64) * areas[i] / total).round().max(4.0) as usize;
            for (p, nrm, area) in sample_geometry(&s.geometry, count) {
                let p_obj = s.object_T_shape * nalgebra::Point3::from(p);
                let n_obj = s.object_T_shape.rotation * nrm;
                let covered = self.shape.iter().enumerate().any(|(j, o)| {
                    j != i && {
                        let local = o.object_T_shape.inverse_transform_point(&p_obj);
                        geometry_contains(&o.geometry, &local.coords, -1e-6)
                    }
                });
                if !covered {
                    out.push(SurfaceSample {
                        position: p_obj.coords,
                        normal: n_obj,
                        area,
                    });
                }
            }
        }
        out
    }
}

fn geometry_volume(g: &ShapeGeometry) -> f64 {
    match g {
        ShapeGeometry::Box { size } => size[0] * size[1] * size[2],
        ShapeGeometry::Cylinder { radius, length } => PI * radius * radius * length,
        ShapeGeometry::Capsule { radius, length } => {
            PI * radius * radius * length + 4.0 / 3.0 * PI * radius.powi(3)
        }
        ShapeGeometry::Sphere { radius } => 4.0 / 3.0 * PI * radius.powi(3),
        ShapeGeometry::Mesh { .. } => 0.0,
    }
}

fn geometry_radius(g: &ShapeGeometry) -> f64 {
    match g {
        ShapeGeometry::Box { size } => {
            0.5 * (size[0].powi(2) + size[1].powi(2) + size[2].powi(2)).sqrt()
        }
        ShapeGeometry::Cylinder { radius, length } => {
            (radius.powi(2) + 0.25 * length.powi(2)).sqrt()
        }
        ShapeGeometry::Capsule { radius, length } => 0.5 * length + radius,
        ShapeGeometry::Sphere { radius } => *radius,
        ShapeGeometry::Mesh { .. } => 0.0,
    }
}

fn geometry_area(g: &ShapeGeometry) -> f64 {
    match g {
        ShapeGeometry::Box { size } => {
            2.0 * (size[0] * size[1] + size[1] * size[2] + size[0] * size[2])
        }
        ShapeGeometry::Cylinder { radius, length } => 2.0 * PI * radius * (radius + length),
        ShapeGeometry::Capsule { radius, length } => {
            2.0 * PI * radius * length + 4.0 * PI * radius * radius
        }
        ShapeGeometry::Sphere { radius } => 4.0 * PI * radius * radius,
        ShapeGeometry::Mesh { .. } => 0.0,
    }
}

/// Whether a point (shape frame) is inside the primitive, `margin` outside its surface (a
/// negative margin shrinks it).
pub(crate) fn geometry_contains(g: &ShapeGeometry, p: &Vector3<f64>, margin: f64) -> bool {
    match g {
        ShapeGeometry::Box { size } => (0..3).all(|k| p[k].abs() <= 0.5 * size[k] + margin),
        ShapeGeometry::Cylinder { radius, length } => {
            p.z.abs() <= 0.5 * length + margin && p.xy().norm() <= radius + margin
        }
        ShapeGeometry::Capsule { radius, length } => {
            let z = p.z.clamp(-0.5 * length, 0.5 * length);
            (p - Vector3::new(0.0, 0.0, z)).norm() <= radius + margin
        }
        ShapeGeometry::Sphere { radius } => p.norm() <= radius + margin,
        ShapeGeometry::Mesh { .. } => false,
    }
}

/// Points on a unit sphere, evenly spread (Fibonacci lattice).
fn fibonacci_sphere(n: usize) -> Vec<Vector3<f64>> {
    let golden = PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = golden * i as f64;
            Vector3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// A point on an object's surface (object frame) with its outward normal and the surface area
/// it stands for (m²): masks weigh samples by their projected area, not by count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceSample {
    pub position: Vector3<f64>,
    pub normal: Vector3<f64>,
    pub area: f64,
}

/// About `n` surface points, outward normals and area elements of one primitive in its own
/// frame.
fn sample_geometry(g: &ShapeGeometry, n: usize) -> Vec<(Vector3<f64>, Vector3<f64>, f64)> {
    let mut out = Vec::with_capacity(n + 8);
    match g {
        ShapeGeometry::Box { size } => {
            let area = geometry_area(g);
            let h = (area / n as f64).sqrt();
            for axis in 0..3 {
                let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
                let na = (size[a] / h).ceil().max(1.0) as usize;
                let nb = (size[b] / h).ceil().max(1.0) as usize;
                let da = size[a] * size[b] / (na * nb) as f64;
                for sign in [-1.0, 1.0] {
                    for i in 0..na {
                        for j in 0..nb {
                            let mut p = Vector3::zeros();
                            p[axis] = sign * 0.5 * size[axis];
                            p[a] = ((i as f64 + 0.5) / na as f64 - 0.5) * size[a];
                            p[b] = ((j as f64 + 0.5) / nb as f64 - 0.5) * size[b];
                            let mut nrm = Vector3::zeros();
                            nrm[axis] = sign;
                            out.push((p, nrm, da));
                        }
                    }
                }
            }
        }
        ShapeGeometry::Cylinder { radius, length } => {
            let area = geometry_area(g);
            let h = (area / n as f64).sqrt();
            let n_around = ((2.0 * PI * radius / h).ceil() as usize).max(6);
            let n_along = ((length / h).ceil() as usize).max(1);
            let da = 2.0 * PI * radius * length / (n_around * n_along) as f64;
            for i in 0..n_around {
                let a = 2.0 * PI * (i as f64 + 0.5) / n_around as f64;
                let nrm = Vector3::new(a.cos(), a.sin(), 0.0);
                for j in 0..n_along {
                    let z = ((j as f64 + 0.5) / n_along as f64 - 0.5) * length;
                    out.push((nrm * *radius + Vector3::new(0.0, 0.0, z), nrm, da));
                }
            }
            let n_rings = ((radius / h).ceil() as usize).max(1);
            for sign in [-1.0, 1.0] {
                for r in 0..n_rings {
                    let rr = radius * (r as f64 + 0.5) / n_rings as f64;
                    let m = ((2.0 * PI * rr / h).ceil() as usize).max(3);
                    let (r0, r1) = (
                        radius * r as f64 / n_rings as f64,
                        radius * (r + 1) as f64 / n_rings as f64,
                    );
                    let da = PI * (r1 * r1 - r0 * r0) / m as f64;
                    for k in 0..m {
                        let a = 2.0 * PI * (k as f64 + 0.5) / m as f64;
                        out.push((
                            Vector3::new(rr * a.cos(), rr * a.sin(), sign * 0.5 * length),
                            Vector3::new(0.0, 0.0, sign),
                            da,
                        ));
                    }
                }
            }
        }
        ShapeGeometry::Capsule { radius, length } => {
            let sphere_n =
                ((n as f64) * 4.0 * radius / (4.0 * radius + 2.0 * length)).ceil() as usize;
            let sphere_n = sphere_n.max(8);
            let da = 4.0 * PI * radius * radius / sphere_n as f64;
            for d in fibonacci_sphere(sphere_n) {
                let shift = if d.z >= 0.0 {
                    0.5 * length
                } else {
                    -0.5 * length
                };
                out.push((d * *radius + Vector3::new(0.0, 0.0, shift), d, da));
            }
            if *length > 0.0 {
                let side = ShapeGeometry::Cylinder {
                    radius: *radius,
                    length: *length,
                };
                out.extend(
                    sample_geometry(&side, n.saturating_sub(sphere_n).max(4))
                        .into_iter()
                        .filter(|(_, nrm, _)| nrm.z.abs() < 0.5),
                );
            }
        }
        ShapeGeometry::Sphere { radius } => {
            let count = n.max(8);
            let da = 4.0 * PI * radius * radius / count as f64;
            for d in fibonacci_sphere(count) {
                out.push((d * *radius, d, da));
            }
        }
        ShapeGeometry::Mesh { .. } => {}
    }
    out
}

/// rapier shape of a primitive, with the extra local rotation it needs (parry cylinders stand
/// along y, URDF ones along z).
pub(crate) fn rapier_shape(g: &ShapeGeometry) -> Option<(SharedShape, RPose)> {
    let f = |v: f64| v as f32;
    Some(match g {
        ShapeGeometry::Box { size } => (
            SharedShape::cuboid(f(0.5 * size[0]), f(0.5 * size[1]), f(0.5 * size[2])),
            RPose::IDENTITY,
        ),
        ShapeGeometry::Cylinder { radius, length } => (
            SharedShape::cylinder(f(0.5 * length), f(*radius)),
            RPose::rotation(RVector::X * std::f32::consts::FRAC_PI_2),
        ),
        ShapeGeometry::Capsule { radius, length } => (
            SharedShape::capsule_z(f(0.5 * length), f(*radius)),
            RPose::IDENTITY,
        ),
        ShapeGeometry::Sphere { radius } => (SharedShape::ball(f(*radius)), RPose::IDENTITY),
        ShapeGeometry::Mesh { .. } => return None,
    })
}

/// A regular prism along z standing in for a cylinder: vertices at a radius that puts the
/// flats and the edges equally far (inside and outside) from the true surface. (Sharp: parry's
/// contacts between rounded shapes go wrong once their cores overlap, and thin exact cylinders
/// lose deep contacts.)
fn prism(radius: f64, length: f64, sides: usize) -> SharedShape {
    let half = std::f64::consts::PI / sides as f64;
    let rv = 2.0 * radius / (1.0 + half.cos());
    let hz = 0.5 * length;
    let mut pts = Vec::with_capacity(2 * sides);
    for k in 0..sides {
        // Vertices half a step off the axes, so facets (not edges) face ±x and ±y.
        let a = half * (2 * k + 1) as f64;
        for z in [-hz, hz] {
            pts.push(RVector::new(
                (rv * a.cos()) as f32,
                (rv * a.sin()) as f32,
                z as f32,
            ));
        }
    }
    SharedShape::convex_hull(&pts).unwrap_or_else(|| {
        // Unreachable for sides >= 6 and positive sizes (validated); keep a cylinder anyway.
        SharedShape::cylinder(hz as f32, radius as f32)
    })
}

/// How objects are dropped into the bin.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DropSettings {
    pub seed: u64,
    /// Release height of the object centre above the inner bin floor (m); 0.8 in seed 000.
    pub drop_height: f64,
    /// Time between two releases (s): objects fall one after another, as out of a hopper.
    pub release_interval: f64,
    /// Keep the release point this far inside the walls, on top of the object's radius (m).
    pub wall_margin: f64,
    /// Random poses tried per release before waiting one more interval.
    pub max_spawn_tries: usize,
    /// `None`: uniformly random orientations (poured from a hopper). `Some(max_tilt)`: each
    /// object's z axis within `max_tilt` (rad) of the bin's up, at a random yaw (parts put in
    /// by hand, top face up, as in seed 001's tests).
    pub upright: Option<f64>,
    pub settle: SettleSettings,
}

impl Default for DropSettings {
    fn default() -> Self {
        DropSettings {
            seed: 0,
            drop_height: 0.8,
            release_interval: 0.1,
            wall_margin: 0.005,
            max_spawn_tries: 50,
            upright: None,
            settle: SettleSettings::default(),
        }
    }
}

impl DropSettings {
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        positive(&mut p, "drop_height", self.drop_height);
        positive(&mut p, "release_interval", self.release_interval);
        non_negative(&mut p, "wall_margin", self.wall_margin);
        if self.max_spawn_tries == 0 {
            p.push("max_spawn_tries must be >= 1".into());
        }
        if let Some(t) = self.upright {
            if !(t.is_finite() && (0.0..=PI).contains(&t)) {
                p.push(format!(
                    "upright: the largest tilt must be in [0, pi] rad, got {t}"
                ));
            }
        }
        p.extend(self.settle.problems());
        p
    }
}

/// When a pile counts as settled: every object below both speeds (or asleep) for `calm_time`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SettleSettings {
    pub max_linear_velocity: f64,
    pub max_angular_velocity: f64,
    pub calm_time: f64,
    /// Simulated time budget (s).
    pub max_time: f64,
}

impl Default for SettleSettings {
    fn default() -> Self {
        SettleSettings {
            max_linear_velocity: 0.01,
            max_angular_velocity: 0.1,
            calm_time: 0.1,
            max_time: 5.0,
        }
    }
}

impl SettleSettings {
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        positive(
            &mut p,
            "settle.max_linear_velocity",
            self.max_linear_velocity,
        );
        positive(
            &mut p,
            "settle.max_angular_velocity",
            self.max_angular_velocity,
        );
        non_negative(&mut p, "settle.calm_time", self.calm_time);
        positive(&mut p, "settle.max_time", self.max_time);
        p
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SettleReport {
    pub settled: bool,
    /// Simulated time spent settling (s).
    pub time: f64,
    pub max_linear_velocity: f64,
    pub max_angular_velocity: f64,
    /// Indices of active objects whose centre is not over the inner bin floor.
    pub outside_bin: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DropReport {
    /// Indices of the objects created, in release order.
    pub objects: Vec<usize>,
    /// Releases that had to wait because every tried pose overlapped a falling object.
    pub waits: usize,
    /// Objects given up on: no free release pose within `MAX_WAITS_PER_OBJECT` intervals (the
    /// pile reaches the release height).
    pub not_released: usize,
    /// Simulated time from the first release to the last (s).
    pub release_time: f64,
    pub settle: SettleReport,
}

/// One object in the world.
#[derive(Debug, Clone)]
pub struct SimObject {
    /// Index into [`SimWorld::specs`].
    pub spec: usize,
    pub body: RigidBodyHandle,
    /// One per primitive of the spec, in its order.
    pub colliders: Vec<ColliderHandle>,
    /// False once removed from the world (the index stays valid).
    pub active: bool,
}

/// The physics world of the cell.
pub struct SimWorld {
    /// The rapier world, public for queries the wrappers do not cover.
    pub physics: PhysicsWorld,
    settings: WorldSettings,
    bin: BinSpec,
    pub specs: Vec<ObjectSpec>,
    /// Object-frame surface samples per spec (for mask area ratios).
    pub(crate) surface: Vec<Vec<SurfaceSample>>,
    pub objects: Vec<SimObject>,
    steps: u64,
    /// Time and step count when `physics_dt` last changed (time = epoch + steps since × dt).
    epoch_time: f64,
    epoch_steps: u64,
}

/// Release intervals one object may wait for a free pose before it is given up.
pub const MAX_WAITS_PER_OBJECT: usize = 50;

/// Surface points sampled per object kind for the mask area ratio.
const SURFACE_SAMPLES: usize = 160;

impl SimWorld {
    /// A world with the bin and, optionally, a table under it.
    pub fn new(
        settings: WorldSettings,
        bin: BinSpec,
        table: Option<TableSpec>,
    ) -> Result<SimWorld, SimError> {
        let mut p = settings.problems();
        p.extend(bin.problems());
        if let Some(t) = &table {
            positive(&mut p, "table.size[0]", t.size[0]);
            positive(&mut p, "table.size[1]", t.size[1]);
            positive(&mut p, "table.thickness", t.thickness);
            non_negative(&mut p, "table.friction", t.friction);
        }
        invalid("world", p)?;
        let mut physics = PhysicsWorld::new();
        if settings.repair_lost_contacts {
            physics.narrow_phase = rapier3d::prelude::NarrowPhase::with_query_dispatcher(
                super::contacts::ContactRepairDispatcher,
            );
        }
        physics.gravity = RVector::new(
            settings.gravity[0] as f32,
            settings.gravity[1] as f32,
            settings.gravity[2] as f32,
        );
        physics.integration_parameters.dt = settings.physics_dt as f32;
        physics.integration_parameters.length_unit = settings.length_unit as f32;
        physics.integration_parameters.num_solver_iterations = settings.solver_iterations;
        physics.integration_parameters.contact_softness =
            rapier3d::prelude::SpringCoefficients::new(
                settings.contact_frequency as f32,
                settings.contact_damping_ratio as f32,
            );
        let ip = &mut physics.integration_parameters;
        ip.num_internal_pgs_iterations = settings.pgs_iterations;
        ip.contact_recycling = settings.contact_recycle_distance > 0.0;
        ip.normalized_contact_recycle_distance =
            (settings.contact_recycle_distance / settings.length_unit) as f32;
        // rapier's static contacts are twice as stiff as the dynamic ones by default; keep that.
        physics.integration_parameters.static_contact_softness =
            rapier3d::prelude::SpringCoefficients::new(
                2.0 * settings.contact_frequency as f32,
                settings.contact_damping_ratio as f32,
            );

        for (bin_T_box, size) in bin.boxes() {
            let c = ColliderBuilder::cuboid(
                0.5 * size[0] as f32,
                0.5 * size[1] as f32,
                0.5 * size[2] as f32,
            )
            .position(to_rapier(&(bin.world_T_bin * bin_T_box)))
            .friction(bin.friction as f32)
            .collision_groups(groups::static_scene())
            .user_data(Owner::Bin.encode());
            physics.colliders.insert(c);
        }
        if let Some(t) = &table {
            let c = ColliderBuilder::cuboid(
                0.5 * t.size[0] as f32,
                0.5 * t.size[1] as f32,
                0.5 * t.thickness as f32,
            )
            .position(to_rapier(
                &(t.world_T_top * Pose::translation(0.0, 0.0, -0.5 * t.thickness)),
            ))
            .friction(t.friction as f32)
            .collision_groups(groups::static_scene())
            .user_data(Owner::Table.encode());
            physics.colliders.insert(c);
        }
        let mut w = SimWorld {
            physics,
            settings,
            bin,
            specs: Vec::new(),
            surface: Vec::new(),
            objects: Vec::new(),
            steps: 0,
            epoch_time: 0.0,
            epoch_steps: 0,
        };
        // One step fills the broad phase, so scene queries work before anything moves.
        w.step();
        Ok(w)
    }

    /// A fixed box (a fixture, a support, an output tray wall): `world_T_box` is its centre.
    pub fn add_static_box(
        &mut self,
        world_T_box: &Pose,
        size: [f64; 3],
        friction: f64,
    ) -> Result<ColliderHandle, SimError> {
        let mut p = Vec::new();
        for (k, v) in size.iter().enumerate() {
            positive(&mut p, &format!("size[{k}]"), *v);
        }
        non_negative(&mut p, "friction", friction);
        check_finite(
            "world_T_box translation",
            world_T_box.translation.vector.as_slice(),
        )?;
        invalid("static box", p)?;
        let c = ColliderBuilder::cuboid(
            0.5 * size[0] as f32,
            0.5 * size[1] as f32,
            0.5 * size[2] as f32,
        )
        .position(to_rapier(world_T_box))
        .friction(friction as f32)
        .collision_groups(groups::static_scene())
        .user_data(Owner::Fixture.encode());
        Ok(self.physics.colliders.insert(c))
    }

    /// A ground plane at height `z` (world frame).
    pub fn add_ground(&mut self, z: f64) {
        // A 20 m slab rather than a half-space: ray casts and AABBs stay finite.
        let c = ColliderBuilder::cuboid(10.0, 10.0, 0.05)
            .translation(RVector::new(0.0, 0.0, z as f32 - 0.05))
            .friction(0.5)
            .collision_groups(groups::static_scene())
            .user_data(Owner::Ground.encode());
        self.physics.colliders.insert(c);
    }

    pub fn settings(&self) -> &WorldSettings {
        &self.settings
    }

    pub fn bin(&self) -> &BinSpec {
        &self.bin
    }

    pub fn physics_dt(&self) -> f64 {
        self.settings.physics_dt
    }

    /// Simulated time (s): physics steps taken × `physics_dt` (exact step count, no drift).
    pub fn time(&self) -> f64 {
        self.epoch_time + (self.steps - self.epoch_steps) as f64 * self.settings.physics_dt
    }

    /// The world time at the end of the next physics step (s).
    pub fn next_step_time(&self) -> f64 {
        self.epoch_time + (self.steps + 1 - self.epoch_steps) as f64 * self.settings.physics_dt
    }

    /// Changes the physics step from now on (e.g. settle a pile at 1 ms, then run at 2 ms).
    pub fn set_physics_dt(&mut self, physics_dt: f64) -> Result<(), SimError> {
        let mut s = self.settings.clone();
        s.physics_dt = physics_dt;
        s.validate()?;
        self.epoch_time = self.time();
        self.epoch_steps = self.steps;
        self.settings.physics_dt = physics_dt;
        self.physics.integration_parameters.dt = physics_dt as f32;
        Ok(())
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// One physics step of `physics_dt`.
    pub fn step(&mut self) {
        self.physics.step();
        self.steps += 1;
    }

    /// Steps the world without an arm for `duration` seconds (rounded up to whole steps).
    pub fn run_for(&mut self, duration: f64) {
        let n = (duration / self.settings.physics_dt - 1e-9).ceil().max(0.0) as u64;
        for _ in 0..n {
            self.step();
        }
    }

    /// Index of a spec equal to `spec`, adding it when new.
    pub fn register_spec(&mut self, spec: &ObjectSpec) -> Result<usize, SimError> {
        if let Some(i) = self.specs.iter().position(|s| s == spec) {
            return Ok(i);
        }
        spec.validate()?;
        self.specs.push(spec.clone());
        self.surface.push(spec.surface_samples(SURFACE_SAMPLES));
        Ok(self.specs.len() - 1)
    }

    /// One collider per primitive, all on the object's body. Not a compound: every pair of
    /// parts is then a convex pair of its own, which the lost-contact repair of `sim::contacts`
    /// can check (it does not reach inside compounds).
    fn object_colliders(
        &self,
        spec: &ObjectSpec,
        index: usize,
    ) -> Result<Vec<ColliderBuilder>, SimError> {
        let facets = self.settings.object_cylinder_facets;
        let density = (spec.mass / spec.volume()) as f32;
        let mut out = Vec::with_capacity(spec.shape.len());
        for s in &spec.shape {
            let shape = match (&s.geometry, facets) {
                (ShapeGeometry::Cylinder { radius, length }, n) if n > 0 => {
                    Some((prism(*radius, *length, n), RPose::IDENTITY))
                }
                (g, _) => rapier_shape(g),
            };
            let (shape, fix) = shape.ok_or_else(|| SimError::MeshObject {
                object: spec.class.clone(),
                filename: match &s.geometry {
                    ShapeGeometry::Mesh { filename } => filename.clone(),
                    _ => String::new(),
                },
            })?;
            out.push(
                ColliderBuilder::new(shape)
                    .position(to_rapier(&s.object_T_shape) * fix)
                    .density(density)
                    .friction(spec.friction as f32)
                    .restitution(spec.restitution as f32)
                    .collision_groups(groups::object())
                    .user_data(Owner::Object(index).encode()),
            );
        }
        Ok(out)
    }

    /// Adds one object at `world_T_object`, at rest. Returns its index.
    pub fn add_object(
        &mut self,
        spec: &ObjectSpec,
        world_T_object: &Pose,
    ) -> Result<usize, SimError> {
        check_finite(
            "world_T_object translation",
            world_T_object.translation.vector.as_slice(),
        )?;
        let spec_index = self.register_spec(spec)?;
        let index = self.objects.len();
        let parts = self.object_colliders(&self.specs[spec_index].clone(), index)?;
        let body = RigidBodyBuilder::dynamic()
            .pose(to_rapier(world_T_object))
            .can_sleep(self.settings.objects_can_sleep)
            .ccd_enabled(self.settings.object_ccd)
            .angular_damping(self.settings.object_angular_damping as f32)
            .additional_solver_iterations(self.settings.object_extra_solver_iterations)
            .build();
        let body = self.physics.bodies.insert(body);
        let colliders = parts
            .into_iter()
            .map(|c| {
                self.physics
                    .colliders
                    .insert_with_parent(c, body, &mut self.physics.bodies)
            })
            .collect();
        self.objects.push(SimObject {
            spec: spec_index,
            body,
            colliders,
            active: true,
        });
        Ok(index)
    }

    /// The grasp's PGS iterations (`grasp_pgs_iterations`) from now on, or the pile's
    /// (`pgs_iterations`) again.
    pub fn set_grasp_pgs(&mut self, gripping: bool) {
        self.physics
            .integration_parameters
            .num_internal_pgs_iterations = if gripping {
            self.settings.grasp_pgs_iterations
        } else {
            self.settings.pgs_iterations
        };
    }

    /// An object's extra solver iterations while a parallel jaw holds it
    /// (`grasped_object_extra_solver_iterations`), or the pile's again. An object removed since
    /// has none to set.
    pub fn set_grasped(&mut self, object: usize, held: bool) {
        let n = if held {
            self.settings.grasped_object_extra_solver_iterations
        } else {
            self.settings.object_extra_solver_iterations
        };
        let body = self
            .objects
            .get(object)
            .filter(|o| o.active)
            .map(|o| o.body);
        if let Some(b) = body.and_then(|h| self.physics.bodies.get_mut(h)) {
            b.set_additional_solver_iterations(n);
        }
    }

    /// Removes an object from the world (it was placed into the output tray); its index stays.
    pub fn remove_object(&mut self, index: usize) -> Result<(), SimError> {
        let count = self.objects.len();
        let o = self
            .objects
            .get_mut(index)
            .ok_or(SimError::NoSuchObject { index, count })?;
        if o.active {
            o.active = false;
            let body = o.body;
            self.physics.remove_body(body);
        }
        Ok(())
    }

    fn check_index(&self, index: usize) -> Result<&SimObject, SimError> {
        let count = self.objects.len();
        self.objects
            .get(index)
            .filter(|o| o.active)
            .ok_or(SimError::NoSuchObject { index, count })
    }

    pub fn object_spec(&self, index: usize) -> Result<&ObjectSpec, SimError> {
        let o = self.check_index(index)?;
        Ok(&self.specs[o.spec])
    }

    pub fn object_pose(&self, index: usize) -> Result<Pose, SimError> {
        let o = self.check_index(index)?;
        Ok(from_rapier(self.physics.bodies[o.body].position()))
    }

    /// Linear and angular velocity of an object (world frame; m/s, rad/s).
    pub fn object_velocity(&self, index: usize) -> Result<(Vector3<f64>, Vector3<f64>), SimError> {
        let o = self.check_index(index)?;
        let b = &self.physics.bodies[o.body];
        Ok((vec_from_rapier(b.linvel()), vec_from_rapier(b.angvel())))
    }

    pub fn object_is_sleeping(&self, index: usize) -> Result<bool, SimError> {
        let o = self.check_index(index)?;
        Ok(self.physics.bodies[o.body].is_sleeping())
    }

    /// Distance from a world point to an object's surface (m; 0 inside it), or infinity for an
    /// object that is not in the world.
    pub fn object_distance_to_point(&self, index: usize, p_world: &Vector3<f64>) -> f64 {
        let Ok(o) = self.check_index(index) else {
            return f64::INFINITY;
        };
        let p = super::vec_to_rapier(p_world);
        o.colliders
            .iter()
            .filter_map(|h| self.physics.colliders.get(*h))
            .map(|c| {
                let pose = collider_pose(&self.physics.bodies, c);
                f64::from(c.shape().distance_to_point(&pose, p, true))
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Objects ever added (removed ones keep their index).
    pub fn object_count(&self) -> usize {
        self.objects.len()
    }

    /// Indices of the objects still in the world.
    pub fn active_objects(&self) -> Vec<usize> {
        (0..self.objects.len())
            .filter(|&i| self.objects[i].active)
            .collect()
    }

    /// Whether an object's centre is over the inner bin floor and not below it (1 mm).
    pub fn object_inside_bin(&self, index: usize) -> Result<bool, SimError> {
        let p = self.object_pose(index)?;
        Ok(self.bin.contains_point(&p.translation.vector, 1e-3))
    }

    /// Teleports an object (zero velocity) and wakes it.
    pub fn set_object_pose(&mut self, index: usize, world_T_object: &Pose) -> Result<(), SimError> {
        let body = self.check_index(index)?.body;
        let b = &mut self.physics.bodies[body];
        b.set_position(to_rapier(world_T_object), true);
        b.set_linvel(RVector::ZERO, true);
        b.set_angvel(RVector::ZERO, true);
        Ok(())
    }

    /// The largest speeds among the active objects (m/s, rad/s).
    pub fn max_object_speeds(&self) -> (f64, f64) {
        let mut v = 0.0f64;
        let mut w = 0.0f64;
        for o in self.objects.iter().filter(|o| o.active) {
            let b = &self.physics.bodies[o.body];
            if b.is_sleeping() {
                continue;
            }
            v = v.max(b.linvel().length() as f64);
            w = w.max(b.angvel().length() as f64);
        }
        (v, w)
    }

    /// Steps until the objects are at rest (see [`SettleSettings`]) or the time budget is spent.
    pub fn settle(&mut self, s: &SettleSettings) -> Result<SettleReport, SimError> {
        invalid("settle settings", s.problems())?;
        let start = self.steps;
        let budget = (s.max_time / self.settings.physics_dt).ceil() as u64;
        let calm_steps = (s.calm_time / self.settings.physics_dt).ceil() as u64;
        let mut calm = 0u64;
        let mut settled = false;
        let (mut v, mut w) = self.max_object_speeds();
        while self.steps - start < budget {
            self.step();
            (v, w) = self.max_object_speeds();
            if v <= s.max_linear_velocity && w <= s.max_angular_velocity {
                calm += 1;
                if calm >= calm_steps {
                    settled = true;
                    break;
                }
            } else {
                calm = 0;
            }
        }
        let outside_bin = self
            .active_objects()
            .into_iter()
            .filter(|&i| !self.object_inside_bin(i).unwrap_or(false))
            .collect();
        Ok(SettleReport {
            settled,
            time: (self.steps - start) as f64 * self.settings.physics_dt,
            max_linear_velocity: v,
            max_angular_velocity: w,
            outside_bin,
        })
    }

    /// Drops `count` objects of each spec into the bin, one every `release_interval`, at seeded
    /// random positions over the inner floor and uniformly random orientations, then settles.
    /// The release order interleaves the specs in the order given.
    pub fn drop_objects(
        &mut self,
        batches: &[(ObjectSpec, usize)],
        d: &DropSettings,
    ) -> Result<DropReport, SimError> {
        invalid("drop settings", d.problems())?;
        let mut order = Vec::new();
        let mut spec_ids = Vec::new();
        for (spec, count) in batches {
            spec_ids.push(self.register_spec(spec)?);
            order.push(*count);
        }
        let mut sequence = Vec::new();
        let most = order.iter().copied().max().unwrap_or(0);
        for k in 0..most {
            for (b, &count) in order.iter().enumerate() {
                if k < count {
                    sequence.push(spec_ids[b]);
                }
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(d.seed);
        let interval_steps = (d.release_interval / self.settings.physics_dt)
            .round()
            .max(1.0) as u64;
        let start = self.steps;
        let mut created = Vec::new();
        let mut waits = 0;
        let mut not_released = 0;
        for spec_id in sequence {
            let spec = self.specs[spec_id].clone();
            let r = spec.bounding_radius();
            let hx = (0.5 * self.bin.inner_size[0] - r - d.wall_margin).max(0.0);
            let hy = (0.5 * self.bin.inner_size[1] - r - d.wall_margin).max(0.0);
            for attempt in 0..=MAX_WAITS_PER_OBJECT {
                let mut placed = None;
                for _ in 0..d.max_spawn_tries {
                    let x = (rng.random::<f64>() * 2.0 - 1.0) * hx;
                    let y = (rng.random::<f64>() * 2.0 - 1.0) * hy;
                    let rot = match d.upright {
                        None => random_rotation(&mut rng),
                        Some(max_tilt) => upright_rotation(&mut rng, max_tilt),
                    };
                    let bin_T_obj = Pose::from_parts(Translation3::new(x, y, d.drop_height), rot);
                    let world_T_obj = self.bin.world_T_bin * bin_T_obj;
                    if self.spawn_is_free(&spec, &world_T_obj)? {
                        placed = Some(world_T_obj);
                        break;
                    }
                }
                match placed {
                    Some(p) => {
                        created.push(self.add_object(&spec, &p)?);
                        break;
                    }
                    None if attempt == MAX_WAITS_PER_OBJECT => not_released += 1,
                    None => {
                        waits += 1;
                        for _ in 0..interval_steps {
                            self.step();
                        }
                    }
                }
            }
            for _ in 0..interval_steps {
                self.step();
            }
        }
        let release_time = (self.steps - start) as f64 * self.settings.physics_dt;
        let settle = self.settle(&d.settle)?;
        Ok(DropReport {
            objects: created,
            waits,
            not_released,
            release_time,
            settle,
        })
    }

    /// Whether an object of `spec` at `world_T_object` would overlap any existing collider.
    fn spawn_is_free(&self, spec: &ObjectSpec, world_T_object: &Pose) -> Result<bool, SimError> {
        let dispatcher = self.physics.narrow_phase.query_dispatcher();
        for part in self.object_colliders(spec, usize::MAX)? {
            let probe = part.build();
            let pose = to_rapier(world_T_object) * *probe.position();
            let aabb = probe.shape().compute_aabb(&pose);
            for (_, c) in self.physics.colliders.iter() {
                if !c.compute_aabb().intersects(&aabb) {
                    continue;
                }
                let pos12 = pose.inv_mul(c.position());
                // An unsupported pair counts as overlapping: better to wait than to spawn inside.
                if dispatcher
                    .intersection_test(&pos12, probe.shape(), c.shape())
                    .map_or(true, |hit| hit.intersecting)
                {
                    return Ok(false);
                }
            }
        }
        Ok(true)
    }

    /// Who owns a collider.
    pub fn owner(&self, collider: ColliderHandle) -> Owner {
        self.physics
            .colliders
            .get(collider)
            .map(|c| Owner::decode(c.user_data))
            .unwrap_or(Owner::Unknown)
    }

    /// The deepest penetration among the colliding pairs the narrow phase tracks (m, >= 0),
    /// with the two owners. Measured exactly (parry contact queries on the current poses, part
    /// by part for compounds), not read from the manifolds, which rapier may recycle stale.
    pub fn max_penetration(&self) -> (f64, Option<(Owner, Owner)>) {
        let mut best = 0.0f64;
        let mut who = None;
        for pair in self.physics.narrow_phase.contact_pairs() {
            let depth = self.pair_penetration(pair.collider1, pair.collider2);
            if depth > best {
                best = depth;
                who = Some((self.owner(pair.collider1), self.owner(pair.collider2)));
            }
        }
        (best, who)
    }

    /// Exact penetration depth between two colliders (m, 0 when apart).
    pub fn pair_penetration(&self, a: ColliderHandle, b: ColliderHandle) -> f64 {
        let (Some(ca), Some(cb)) = (self.physics.colliders.get(a), self.physics.colliders.get(b))
        else {
            return 0.0;
        };
        let dispatcher = self.physics.narrow_phase.query_dispatcher();
        let mut best = 0.0f64;
        let bodies = &self.physics.bodies;
        for (pa, sa) in collider_parts(bodies, ca) {
            for (pb, sb) in collider_parts(bodies, cb) {
                let pos12 = pa.inv_mul(&pb);
                // A positive prediction: parry's `contact` on rounded shapes reports nothing
                // while their cores are apart, even when the rounded borders overlap.
                if let Ok(Some(c)) = dispatcher.contact(&pos12, sa, sb, 0.01) {
                    best = best.max(-c.dist as f64);
                }
            }
        }
        best
    }

    /// Active contacts (penetration deeper than `min_depth`, m; 0 = touching) between the
    /// robot (links, tool) and the static scene (bin, table, ground): `(robot part, other,
    /// depth)`. This is the "collisions" count of the episode report.
    pub fn robot_scene_contacts(&self, min_depth: f64) -> Vec<(Owner, Owner, f64)> {
        let mut out = Vec::new();
        for pair in self.physics.narrow_phase.contact_pairs() {
            let (a, b) = (self.owner(pair.collider1), self.owner(pair.collider2));
            let (robot, other) = if a.is_robot() && b.is_static_scene() {
                (a, b)
            } else if b.is_robot() && a.is_static_scene() {
                (b, a)
            } else {
                continue;
            };
            if !pair.has_any_active_contact() {
                continue;
            }
            let depth = self.pair_penetration(pair.collider1, pair.collider2);
            if depth >= min_depth {
                out.push((robot, other, depth));
            }
        }
        out
    }
}

/// A collider's world pose from its body's current pose (a collider's own pose is only
/// synchronised by the next physics step).
pub(crate) fn collider_pose(
    bodies: &rapier3d::prelude::RigidBodySet,
    c: &rapier3d::prelude::Collider,
) -> RPose {
    match (
        c.parent().and_then(|h| bodies.get(h)),
        c.position_wrt_parent(),
    ) {
        (Some(b), Some(rel)) => *b.position() * *rel,
        _ => *c.position(),
    }
}

/// The convex parts of a collider with their world poses.
fn collider_parts<'a>(
    bodies: &rapier3d::prelude::RigidBodySet,
    c: &'a rapier3d::prelude::Collider,
) -> Vec<(RPose, &'a dyn rapier3d::parry::shape::Shape)> {
    let pose = collider_pose(bodies, c);
    match c.shape().as_compound() {
        Some(comp) => comp
            .shapes()
            .iter()
            .map(|(p, s)| (pose * *p, &**s as &dyn rapier3d::parry::shape::Shape))
            .collect(),
        None => vec![(pose, c.shape())],
    }
}

/// A uniformly random rotation (Shoemake's method).
/// A random yaw about z, then a tilt of at most `max_tilt` about a random horizontal axis.
fn upright_rotation(rng: &mut ChaCha8Rng, max_tilt: f64) -> UnitQuaternion<f64> {
    let yaw = rng.random::<f64>() * 2.0 * PI;
    let axis_angle = rng.random::<f64>() * 2.0 * PI;
    let tilt = rng.random::<f64>() * max_tilt;
    let axis = nalgebra::Unit::new_normalize(Vector3::new(axis_angle.cos(), axis_angle.sin(), 0.0));
    UnitQuaternion::from_axis_angle(&axis, tilt)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
}

pub(crate) fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let a = (1.0 - u1).sqrt();
    let b = u1.sqrt();
    let (t2, t3) = (2.0 * PI * u2, 2.0 * PI * u3);
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
        b * t3.cos(),
        a * t2.sin(),
        a * t2.cos(),
        b * t3.sin(),
    ))
}

/// A standard normal sample (Box–Muller), for seeded sensor noise.
pub(crate) fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}
