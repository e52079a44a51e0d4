//! Static obstacles in the world frame: the bin (floor + four walls) and any other primitives.

use super::narrow::{Part, StaticPart};
use super::shapes::{check_pose_finite, NamedPrimitive, Primitive};
use super::CollisionError;
use crate::model::Rt;
use crate::spatial::Pose;
use nalgebra::{Translation3, UnitQuaternion};

/// An open bin from plain numbers.
///
/// Bin frame: origin at the centre of the inner floor surface, z up (out of the bin), x and y
/// along the inner edges. The floor spans z ∈ [−floor_thickness, 0] under the inner area; the
/// walls stand around it from z = −floor_thickness to z = wall_height (measured from the inner
/// floor surface). Walls perpendicular to x (`bin.wall_x_plus` / `bin.wall_x_minus`) run the full
/// outer width in y, so the corners are closed.
#[derive(Debug, Clone, PartialEq)]
pub struct Bin {
    pub world_T_bin: Pose,
    /// Inner length along x and y (m).
    pub inner_size: [f64; 2],
    pub wall_thickness: f64,
    pub wall_height: f64,
    pub floor_thickness: f64,
}

impl Bin {
    pub fn validate(&self) -> Result<(), CollisionError> {
        let mut problems = Vec::new();
        for (field, v) in [
            ("inner_size[0]", self.inner_size[0]),
            ("inner_size[1]", self.inner_size[1]),
            ("wall_thickness", self.wall_thickness),
            ("wall_height", self.wall_height),
            ("floor_thickness", self.floor_thickness),
        ] {
            if !(v.is_finite() && v > 0.0) {
                problems.push(format!("{field} must be finite and > 0 (got {v})"));
            }
        }
        if !problems.is_empty() {
            return Err(CollisionError::InvalidShape {
                what: "bin".into(),
                problem: problems.join("; "),
            });
        }
        check_pose_finite("bin world_T_bin", &self.world_T_bin)
    }

    /// The five boxes in the world frame: `bin.floor`, `bin.wall_x_plus`, `bin.wall_x_minus`,
    /// `bin.wall_y_plus`, `bin.wall_y_minus`.
    pub fn parts(&self) -> Result<Vec<NamedPrimitive>, CollisionError> {
        self.validate()?;
        let [ix, iy] = self.inner_size;
        let (t, h, f) = (self.wall_thickness, self.wall_height, self.floor_thickness);
        let zc = 0.5 * (h - f);
        let wall_z = h + f;
        let place = |name: &str, x: f64, y: f64, z: f64, size: [f64; 3]| {
            let bin_T_part =
                Pose::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity());
            NamedPrimitive::new(name, self.world_T_bin * bin_T_part, Primitive::Box { size })
        };
        let xw = 0.5 * (ix + t);
        let yw = 0.5 * (iy + t);
        Ok(vec![
            place("bin.floor", 0.0, 0.0, -0.5 * f, [ix, iy, f]),
            place("bin.wall_x_plus", xw, 0.0, zc, [t, iy + 2.0 * t, wall_z]),
            place("bin.wall_x_minus", -xw, 0.0, zc, [t, iy + 2.0 * t, wall_z]),
            place("bin.wall_y_plus", 0.0, yw, zc, [ix, t, wall_z]),
            place("bin.wall_y_minus", 0.0, -yw, zc, [ix, t, wall_z]),
        ])
    }
}

/// A compiled list of static obstacles in the world frame. Names must be unique within a set.
#[derive(Debug, Clone, Default)]
pub struct ObstacleSet {
    pub(crate) items: Vec<StaticPart>,
}

impl ObstacleSet {
    pub fn new() -> ObstacleSet {
        ObstacleSet::default()
    }

    pub fn from_bin(bin: &Bin) -> Result<ObstacleSet, CollisionError> {
        let mut s = ObstacleSet::new();
        s.add_bin(bin)?;
        Ok(s)
    }

    /// Obstacles (or neighbouring objects' approximate shapes) posed in the world frame.
    pub fn from_primitives(items: &[NamedPrimitive]) -> Result<ObstacleSet, CollisionError> {
        let mut s = ObstacleSet::new();
        for it in items {
            s.add(it)?;
        }
        Ok(s)
    }

    pub fn add_bin(&mut self, bin: &Bin) -> Result<(), CollisionError> {
        for p in bin.parts()? {
            self.add(&p)?;
        }
        Ok(())
    }

    /// Adds one obstacle posed in the world frame.
    pub fn add(&mut self, item: &NamedPrimitive) -> Result<(), CollisionError> {
        check_pose_finite(&item.name, &item.pose)?;
        if self.items.iter().any(|s| s.part.name == item.name) {
            return Err(CollisionError::InvalidShape {
                what: format!("obstacle '{}'", item.name),
                problem: "the name is used twice".into(),
            });
        }
        let part = Part::new(&item.name, item.primitive, Rt::from_pose(&item.pose))?;
        self.items.push(StaticPart::new(part));
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    pub fn names(&self) -> Vec<&str> {
        self.items.iter().map(|s| s.part.name.as_str()).collect()
    }
}
