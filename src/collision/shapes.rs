//! Collision primitives, the tool and the camera body (data only; queries are in sibling files).

use super::narrow::Part;
use super::CollisionError;
use crate::model::{Rt, ShapeGeometry};
use crate::spatial::Pose;
use nalgebra::{Translation3, UnitQuaternion};

/// A convex primitive in its own frame. Cylinders and capsules have their axis along the local z.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Primitive {
    /// Full edge lengths [x, y, z], centred on the origin.
    Box {
        size: [f64; 3],
    },
    /// Full height `length` along z, centred on the origin.
    Cylinder {
        radius: f64,
        length: f64,
    },
    /// `length` is the cylinder part along z without the two caps (URDF convention): the capsule
    /// reaches `length / 2 + radius` from its centre.
    Capsule {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
}

impl Primitive {
    /// Checks every dimension; `what` names the shape in the message.
    pub fn validate(&self, what: &str) -> Result<(), CollisionError> {
        let mut problems = Vec::new();
        let mut positive = |field: &str, v: f64| {
            if !(v.is_finite() && v > 0.0) {
                problems.push(format!("{field} must be finite and > 0 (got {v})"));
            }
        };
        match *self {
            Primitive::Box { size } => {
                positive("size[0]", size[0]);
                positive("size[1]", size[1]);
                positive("size[2]", size[2]);
            }
            Primitive::Cylinder { radius, length } => {
                positive("radius", radius);
                positive("length", length);
            }
            Primitive::Capsule { radius, length } => {
                positive("radius", radius);
                if !(length.is_finite() && length >= 0.0) {
                    problems.push(format!("length must be finite and >= 0 (got {length})"));
                }
            }
            Primitive::Sphere { radius } => positive("radius", radius),
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(CollisionError::InvalidShape {
                what: what.to_string(),
                problem: problems.join("; "),
            })
        }
    }

    /// The primitive of a URDF collision element; meshes are rejected naming the link.
    pub fn from_link_geometry(link: &str, g: &ShapeGeometry) -> Result<Primitive, CollisionError> {
        let p = match g {
            ShapeGeometry::Box { size } => Primitive::Box { size: *size },
            ShapeGeometry::Cylinder { radius, length } => Primitive::Cylinder {
                radius: *radius,
                length: *length,
            },
            ShapeGeometry::Capsule { radius, length } => Primitive::Capsule {
                radius: *radius,
                length: *length,
            },
            ShapeGeometry::Sphere { radius } => Primitive::Sphere { radius: *radius },
            ShapeGeometry::Mesh { filename } => {
                return Err(CollisionError::MeshNotSupported {
                    link: link.to_string(),
                    filename: filename.clone(),
                })
            }
        };
        p.validate(&format!("link '{link}' collision shape"))?;
        Ok(p)
    }
}

/// A named primitive posed in a parent frame (the world for obstacles, the TCP for tool parts).
#[derive(Debug, Clone, PartialEq)]
pub struct NamedPrimitive {
    pub name: String,
    /// `parent_T_shape`.
    pub pose: Pose,
    pub primitive: Primitive,
}

impl NamedPrimitive {
    pub fn new(name: impl Into<String>, pose: Pose, primitive: Primitive) -> Self {
        NamedPrimitive {
            name: name.into(),
            pose,
            primitive,
        }
    }
}

/// A parallel-jaw gripper in the TCP frame: two finger boxes closing along x, approach along +z
/// (out of the fingertips, into the object), the palm box directly behind the fingers (−z).
///
/// Finger `finger_left` sits on the −x side, `finger_right` on +x; their pads (inner faces) are
/// at x = ∓opening/2, their tips at z = `fingertip_z`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParallelGripper {
    /// Largest distance between the finger pads (m).
    pub max_opening: f64,
    /// Each finger: [thickness along x, width along y, length along z] (m).
    pub finger_size: [f64; 3],
    /// Palm box [x, y, z] (m), centred on the approach axis.
    pub palm_size: [f64; 3],
    /// z of the fingertips in the TCP frame (m): 0 puts them at the TCP, a positive value lets
    /// them reach past it (deeper into the object).
    pub fingertip_z: f64,
}

/// A suction cup in the TCP frame: the lip at z = 0 (the TCP), the cup behind it along −z, then
/// the stem.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuctionCup {
    pub cup_diameter: f64,
    pub cup_length: f64,
    pub stem_diameter: f64,
    pub stem_length: f64,
    /// The bellows at the lip (m, < `cup_length`): it folds when the lip is pressed on a face,
    /// so the rigid cup starts this far behind the lip.
    #[serde(default)]
    pub bellows_stroke: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ToolGeometry {
    ParallelGripper(ParallelGripper),
    SuctionCup(SuctionCup),
}

impl ToolGeometry {
    pub fn is_parallel_gripper(&self) -> bool {
        matches!(self, ToolGeometry::ParallelGripper(_))
    }

    /// Prefix of the part names: `gripper` or `suction`.
    pub fn name(&self) -> &'static str {
        match self {
            ToolGeometry::ParallelGripper(_) => "gripper",
            ToolGeometry::SuctionCup(_) => "suction",
        }
    }

    pub fn validate(&self) -> Result<(), CollisionError> {
        let mut problems = Vec::new();
        let mut positive = |field: &str, v: f64| {
            if !(v.is_finite() && v > 0.0) {
                problems.push(format!("{field} must be finite and > 0 (got {v})"));
            }
        };
        match self {
            ToolGeometry::ParallelGripper(g) => {
                positive("max_opening", g.max_opening);
                for (i, v) in g.finger_size.iter().enumerate() {
                    positive(&format!("finger_size[{i}]"), *v);
                }
                for (i, v) in g.palm_size.iter().enumerate() {
                    positive(&format!("palm_size[{i}]"), *v);
                }
                if !g.fingertip_z.is_finite() {
                    problems.push(format!(
                        "fingertip_z must be finite (got {})",
                        g.fingertip_z
                    ));
                }
            }
            ToolGeometry::SuctionCup(s) => {
                positive("cup_diameter", s.cup_diameter);
                positive("cup_length", s.cup_length);
                positive("stem_diameter", s.stem_diameter);
                positive("stem_length", s.stem_length);
                if !(s.bellows_stroke.is_finite()
                    && s.bellows_stroke >= 0.0
                    && s.bellows_stroke < s.cup_length)
                {
                    problems.push(format!(
                        "bellows_stroke must be in [0, cup_length = {}), got {}",
                        s.cup_length, s.bellows_stroke
                    ));
                }
            }
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(CollisionError::InvalidShape {
                what: format!("tool '{}'", self.name()),
                problem: problems.join("; "),
            })
        }
    }

    /// The tool's parts in the TCP frame. A parallel gripper takes its commanded opening
    /// (`None` = fully open); a suction cup takes `None`. An opening outside
    /// [0, max_opening] is an error, not clamped.
    pub fn parts(&self, opening: Option<f64>) -> Result<Vec<NamedPrimitive>, CollisionError> {
        self.validate()?;
        let at = |x: f64, y: f64, z: f64| {
            Pose::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
        };
        match self {
            ToolGeometry::ParallelGripper(g) => {
                let w = opening.unwrap_or(g.max_opening);
                if !(w.is_finite() && (0.0..=g.max_opening).contains(&w)) {
                    return Err(CollisionError::OpeningOutOfRange {
                        opening: w,
                        max_opening: g.max_opening,
                    });
                }
                let [fx, _, fz] = g.finger_size;
                let xf = 0.5 * w + 0.5 * fx;
                let zf = g.fingertip_z - 0.5 * fz;
                let zp = g.fingertip_z - fz - 0.5 * g.palm_size[2];
                let finger = Primitive::Box {
                    size: g.finger_size,
                };
                Ok(vec![
                    NamedPrimitive::new(
                        "gripper.palm",
                        at(0.0, 0.0, zp),
                        Primitive::Box { size: g.palm_size },
                    ),
                    NamedPrimitive::new("gripper.finger_left", at(-xf, 0.0, zf), finger),
                    NamedPrimitive::new("gripper.finger_right", at(xf, 0.0, zf), finger),
                ])
            }
            ToolGeometry::SuctionCup(s) => {
                if let Some(opening) = opening {
                    return Err(CollisionError::OpeningOnSuction { opening });
                }
                Ok(vec![
                    NamedPrimitive::new(
                        "suction.cup",
                        at(0.0, 0.0, -0.5 * (s.cup_length + s.bellows_stroke)),
                        Primitive::Cylinder {
                            radius: 0.5 * s.cup_diameter,
                            length: s.cup_length - s.bellows_stroke,
                        },
                    ),
                    NamedPrimitive::new(
                        "suction.stem",
                        at(0.0, 0.0, -s.cup_length - 0.5 * s.stem_length),
                        Primitive::Cylinder {
                            radius: 0.5 * s.stem_diameter,
                            length: s.stem_length,
                        },
                    ),
                ])
            }
        }
    }
}

/// The eye-in-hand camera's housing: a box posed by `flange_T_cam` (cam = optical frame, x right,
/// y down, z forward) and `cam_T_body`.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraBody {
    pub flange_T_cam: Pose,
    /// Box size [x, y, z] in the body frame (m).
    pub size: [f64; 3],
    /// Where the box centre sits in the optical frame.
    pub cam_T_body: Pose,
}

impl CameraBody {
    /// A housing whose front face is the optical centre's plane: the box lies behind the lens,
    /// centred on the optical axis.
    pub fn behind_lens(flange_T_cam: Pose, size: [f64; 3]) -> CameraBody {
        CameraBody {
            flange_T_cam,
            size,
            cam_T_body: Pose::from_parts(
                Translation3::new(0.0, 0.0, -0.5 * size[2]),
                UnitQuaternion::identity(),
            ),
        }
    }

    /// `flange_T_body` of the housing box.
    pub fn flange_T_body(&self) -> Pose {
        self.flange_T_cam * self.cam_T_body
    }

    pub(crate) fn part(&self, flange_T_frame: &Pose) -> Result<NamedPrimitive, CollisionError> {
        let p = NamedPrimitive::new(
            "camera.body",
            flange_T_frame.inverse() * self.flange_T_body(),
            Primitive::Box { size: self.size },
        );
        check_pose_finite("camera.body", &p.pose)?;
        p.primitive.validate("camera.body")?;
        Ok(p)
    }
}

pub(crate) fn check_pose_finite(what: &str, p: &Pose) -> Result<(), CollisionError> {
    let ok = p.translation.vector.iter().all(|v| v.is_finite())
        && p.rotation.coords.iter().all(|v| v.is_finite());
    if ok {
        Ok(())
    } else {
        Err(CollisionError::PoseNotFinite {
            what: what.to_string(),
        })
    }
}

/// A compiled set of parts rigid with the TCP: the tool at one opening, optionally the camera
/// housing and anything held (for retreat). Build once, query many times.
#[derive(Debug, Clone)]
pub struct ToolShapes {
    pub(crate) parts: Vec<Part>,
    parallel_gripper: bool,
}

impl ToolShapes {
    /// The tool at `opening` (see [`ToolGeometry::parts`]).
    pub fn new(tool: &ToolGeometry, opening: Option<f64>) -> Result<ToolShapes, CollisionError> {
        let mut s = ToolShapes::from_parts(&tool.parts(opening)?)?;
        s.parallel_gripper = tool.is_parallel_gripper();
        Ok(s)
    }

    /// Any parts given in the TCP frame.
    pub fn from_parts(parts: &[NamedPrimitive]) -> Result<ToolShapes, CollisionError> {
        let mut out = ToolShapes {
            parts: Vec::new(),
            parallel_gripper: false,
        };
        out.push(parts)?;
        Ok(out)
    }

    /// Adds the camera housing; `flange_T_tcp` is the robot's tool offset.
    pub fn with_camera(
        mut self,
        camera: &CameraBody,
        flange_T_tcp: &Pose,
    ) -> Result<ToolShapes, CollisionError> {
        let p = camera.part(flange_T_tcp)?;
        self.push(std::slice::from_ref(&p))?;
        Ok(self)
    }

    /// Adds held objects (or a mount) given in the TCP frame.
    pub fn with_attached(mut self, parts: &[NamedPrimitive]) -> Result<ToolShapes, CollisionError> {
        self.push(parts)?;
        Ok(self)
    }

    /// Built from a parallel-jaw gripper (the 180° flip about the approach axis is then a
    /// distinct grasp worth trying).
    pub fn is_parallel_gripper(&self) -> bool {
        self.parallel_gripper
    }

    /// Radius of a sphere about the TCP that holds every part (m).
    pub fn reach(&self) -> f64 {
        self.parts
            .iter()
            .map(|p| p.center.norm() + p.radius)
            .fold(0.0, f64::max)
    }

    pub fn part_names(&self) -> Vec<&str> {
        self.parts.iter().map(|p| p.name.as_str()).collect()
    }

    fn push(&mut self, parts: &[NamedPrimitive]) -> Result<(), CollisionError> {
        for p in parts {
            check_pose_finite(&p.name, &p.pose)?;
            self.parts
                .push(Part::new(&p.name, p.primitive, Rt::from_pose(&p.pose))?);
        }
        Ok(())
    }
}
