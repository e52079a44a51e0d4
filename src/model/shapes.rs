//! Collision primitives carried by URDF links (data only; queries live in `collision`).

use super::Rt;
use crate::spatial::rotation_from_rpy;
use nalgebra::Vector3;

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum ShapeGeometry {
    Box {
        size: [f64; 3],
    },
    /// Axis along the local z; `length` is the full height.
    Cylinder {
        radius: f64,
        length: f64,
    },
    /// Axis along the local z; `length` is the cylinder part, without the caps.
    Capsule {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    /// Not a primitive: kept so callers can say which link lacks primitives.
    Mesh {
        filename: String,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct LinkShape {
    pub link_T_shape: Rt,
    pub geometry: ShapeGeometry,
}

pub(super) fn shapes_of_link(link: &urdf_rs::Link) -> Vec<LinkShape> {
    link.collision
        .iter()
        .map(|c| LinkShape {
            link_T_shape: Rt {
                r: rotation_from_rpy(c.origin.rpy.0)
                    .to_rotation_matrix()
                    .into_inner(),
                t: Vector3::from(c.origin.xyz.0),
            },
            geometry: match &c.geometry {
                urdf_rs::Geometry::Box { size } => ShapeGeometry::Box { size: size.0 },
                urdf_rs::Geometry::Cylinder { radius, length } => ShapeGeometry::Cylinder {
                    radius: *radius,
                    length: *length,
                },
                urdf_rs::Geometry::Capsule { radius, length } => ShapeGeometry::Capsule {
                    radius: *radius,
                    length: *length,
                },
                urdf_rs::Geometry::Sphere { radius } => ShapeGeometry::Sphere { radius: *radius },
                urdf_rs::Geometry::Mesh { filename, .. } => ShapeGeometry::Mesh {
                    filename: filename.clone(),
                },
            },
        })
        .collect()
}
