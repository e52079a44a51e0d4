//! Object models: keypoints in the CAD (`object`) frame, grasp frames `object_T_grasp`, the
//! symmetry, the estimator that applies, and simple primitive shapes for rendering.

use crate::model::ShapeGeometry;
use crate::spatial::Pose;
use nalgebra::{Matrix3, Translation3, Unit, UnitQuaternion, Vector3};

/// One keypoint of the topological skeleton, TS_N of seed 001, in the object frame (m).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelKeypoint {
    pub name: String,
    pub position: Vector3<f64>,
}

/// A grasp frame on the object. Its z axis is the tool's approach direction into the object.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspFrame {
    pub name: String,
    pub object_T_grasp: Pose,
    /// The keypoint this grasp point coincides with or hangs from (seed 001, Remark 1), if any.
    pub keypoint: Option<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Symmetry {
    None,
    /// Free rotation about `axis` (a unit direction through the object origin), seed 000.
    Axisymmetric {
        axis: Unit<Vector3<f64>>,
    },
    /// A thin plate that looks the same from both faces (seed 002). The object frame sits on the
    /// centre of the face with the keypoints (z = outward normal); turning the plate over maps it
    /// onto itself with `flip = Translation(0, 0, -thickness) * Rx(pi)`.
    PlanarTwoSided {
        thickness: f64,
    },
}

impl Symmetry {
    pub fn name(&self) -> &'static str {
        match self {
            Symmetry::None => "none",
            Symmetry::Axisymmetric { .. } => "axisymmetric",
            Symmetry::PlanarTwoSided { .. } => "planar_two_sided",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    /// Seed 001, Algorithms 1-2, plus a rigid least-squares fit of all visible keypoints.
    KeypointTriples,
    /// Seed 000: two keypoints on a generatrix plus the PCA normal of the depth around one.
    AxisymmetricPca,
    /// Seed 002: a plane fitted to the depth around the target, z facing the camera.
    Planar,
}

impl EstimatorKind {
    pub fn name(&self) -> &'static str {
        match self {
            EstimatorKind::KeypointTriples => "keypoint_triples",
            EstimatorKind::AxisymmetricPca => "axisymmetric_pca",
            EstimatorKind::Planar => "planar",
        }
    }
}

/// A primitive of the object's shape, posed in the object frame (conventions of
/// [`crate::model::ShapeGeometry`]: boxes by full size, cylinders and capsules along local z).
#[derive(Debug, Clone, PartialEq)]
pub struct ShapePrimitive {
    pub geometry: ShapeGeometry,
    pub object_T_shape: Pose,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ObjectModel {
    /// The detector's class name for this object.
    pub name: String,
    pub keypoints: Vec<ModelKeypoint>,
    pub grasps: Vec<GraspFrame>,
    pub symmetry: Symmetry,
    pub estimator: EstimatorKind,
    /// Union of primitives; used to render synthetic depth and by the simulated cell.
    pub shape: Vec<ShapePrimitive>,
}

/// Frame on the generatrix of an axisymmetric model (seed 000, Eq. 2): origin at keypoint A,
/// i along AB, j the outward surface normal at A, k = i × j.
pub fn axis_frame_in_object(model: &ObjectModel) -> Option<Pose> {
    let Symmetry::Axisymmetric { axis } = model.symmetry else {
        return None;
    };
    let a = model.keypoints.first()?.position;
    let b = model.keypoints.get(1)?.position;
    let i = (b - a).try_normalize(1e-9)?;
    // Outward normal at A: A's offset from the axis, perpendicular to it.
    let radial = a - axis.into_inner() * a.dot(&axis);
    let j = (radial - i * radial.dot(&i)).try_normalize(1e-9)?;
    let k = i.cross(&j);
    Some(frame_from_axes(&a, &i, &j, &k))
}

/// Pose with origin `o` and orthonormal axes i, j, k (columns of the rotation).
pub fn frame_from_axes(
    o: &Vector3<f64>,
    i: &Vector3<f64>,
    j: &Vector3<f64>,
    k: &Vector3<f64>,
) -> Pose {
    let r = Matrix3::from_columns(&[*i, *j, *k]);
    let rot = nalgebra::Rotation3::from_matrix_unchecked(r);
    Pose::from_parts(
        Translation3::from(*o),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

impl ObjectModel {
    pub fn keypoint_index(&self, name: &str) -> Option<usize> {
        self.keypoints.iter().position(|k| k.name == name)
    }

    /// The pose that the symmetry makes equivalent to `object` and that best faces a viewer at
    /// `viewer_in_object` (a point in the object frame): for axisymmetric models the rotation
    /// about the axis that turns keypoint A's generatrix towards the viewer; for two-sided plates
    /// the face towards the viewer. Returns `object_T_equivalent`.
    pub fn facing_equivalent(&self, viewer_in_object: &Vector3<f64>) -> Pose {
        match self.symmetry {
            Symmetry::None => Pose::identity(),
            Symmetry::Axisymmetric { axis } => {
                let Some(a) = self.keypoints.first().map(|k| k.position) else {
                    return Pose::identity();
                };
                let ax = axis.into_inner();
                let ra = a - ax * a.dot(&ax);
                let rv = viewer_in_object - ax * viewer_in_object.dot(&ax);
                if ra.norm() < 1e-12 || rv.norm() < 1e-12 {
                    return Pose::identity();
                }
                // Signed angle from ra to rv about the axis.
                let angle = ax.dot(&ra.cross(&rv)).atan2(ra.dot(&rv));
                Pose::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&axis, angle),
                )
            }
            Symmetry::PlanarTwoSided { thickness } => {
                if viewer_in_object.z >= 0.0 {
                    Pose::identity()
                } else {
                    Pose::from_parts(
                        Translation3::new(0.0, 0.0, -thickness),
                        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
                    )
                }
            }
        }
    }

    /// Every problem with the model, each naming its field under `what` (e.g. "object").
    pub fn problems(&self, what: &str) -> Vec<String> {
        let mut p = Vec::new();
        if self.name.trim().is_empty() {
            p.push(format!("{what}.name: must not be empty"));
        }
        for (i, k) in self.keypoints.iter().enumerate() {
            if k.name.trim().is_empty() {
                p.push(format!("{what}.keypoints[{i}].name: must not be empty"));
            }
            if self.keypoints[..i].iter().any(|o| o.name == k.name) {
                p.push(format!(
                    "{what}.keypoints[{i}].name: duplicate keypoint name '{}'",
                    k.name
                ));
            }
            if !k.position.iter().all(|v| v.is_finite()) {
                p.push(format!("{what}.keypoints[{i}].position: not finite"));
            }
        }
        if self.grasps.is_empty() {
            p.push(format!(
                "{what}.grasps: the model needs at least one grasp frame"
            ));
        }
        for (i, g) in self.grasps.iter().enumerate() {
            if self.grasps[..i].iter().any(|o| o.name == g.name) {
                p.push(format!(
                    "{what}.grasps[{i}].name: duplicate grasp name '{}'",
                    g.name
                ));
            }
        }
        let n = self.keypoints.len();
        match self.estimator {
            EstimatorKind::KeypointTriples => {
                if n < 3 {
                    p.push(format!(
                        "{what}.keypoints: the keypoint_triples estimator needs at least 3 keypoints, got {n}"
                    ));
                } else if !has_non_collinear_triple(&self.keypoints) {
                    p.push(format!(
                        "{what}.keypoints: all keypoints are collinear; keypoint_triples needs a triangle"
                    ));
                }
                if matches!(self.symmetry, Symmetry::Axisymmetric { .. }) {
                    p.push(format!(
                        "{what}.symmetry: keypoint_triples cannot estimate an axisymmetric body; use axisymmetric_pca"
                    ));
                }
            }
            EstimatorKind::AxisymmetricPca => match self.symmetry {
                Symmetry::Axisymmetric { axis } => {
                    if n < 2 {
                        p.push(format!(
                            "{what}.keypoints: axisymmetric_pca needs 2 keypoints A and B on one generatrix, got {n}"
                        ));
                    } else {
                        let a = self.keypoints[0].position;
                        let b = self.keypoints[1].position;
                        let ab = b - a;
                        if ab.norm() < 1e-4 {
                            p.push(format!(
                                "{what}.keypoints: A ('{}') and B ('{}') are less than 0.1 mm apart",
                                self.keypoints[0].name, self.keypoints[1].name
                            ));
                        } else if ab.normalize().cross(&axis).norm() > 0.02 {
                            p.push(format!(
                                "{what}.keypoints: A and B must lie on a generatrix, parallel to the symmetry axis (angle {:.2}°)",
                                ab.normalize().cross(&axis).norm().asin().to_degrees()
                            ));
                        }
                        let radial = a - axis.into_inner() * a.dot(&axis);
                        if radial.norm() < 1e-4 {
                            p.push(format!(
                                "{what}.keypoints[0]: A must lie on the side surface, off the axis (it is {:.2e} m from it)",
                                radial.norm()
                            ));
                        }
                    }
                }
                _ => p.push(format!(
                    "{what}.symmetry: axisymmetric_pca needs symmetry kind 'axisymmetric' with an axis"
                )),
            },
            EstimatorKind::Planar => {
                for (i, k) in self.keypoints.iter().enumerate() {
                    if k.position.z.abs() > 1e-6 {
                        p.push(format!(
                            "{what}.keypoints[{i}].position: planar models keep keypoints on the face plane z = 0, got z = {}",
                            k.position.z
                        ));
                    }
                }
                if matches!(self.symmetry, Symmetry::Axisymmetric { .. }) {
                    p.push(format!(
                        "{what}.symmetry: the planar estimator needs symmetry 'none' or 'planar_two_sided'"
                    ));
                }
            }
        }
        if let Symmetry::PlanarTwoSided { thickness } = self.symmetry {
            if !(thickness.is_finite() && thickness > 0.0) {
                p.push(format!(
                    "{what}.symmetry.thickness: must be positive, got {thickness}"
                ));
            }
        }
        for (i, s) in self.shape.iter().enumerate() {
            let ok = match &s.geometry {
                ShapeGeometry::Box { size } => size.iter().all(|v| v.is_finite() && *v > 0.0),
                ShapeGeometry::Cylinder { radius, length }
                | ShapeGeometry::Capsule { radius, length } => {
                    radius.is_finite() && *radius > 0.0 && length.is_finite() && *length >= 0.0
                }
                ShapeGeometry::Sphere { radius } => radius.is_finite() && *radius > 0.0,
                ShapeGeometry::Mesh { .. } => {
                    p.push(format!(
                        "{what}.shape[{i}]: meshes are not supported, use primitives"
                    ));
                    true
                }
            };
            if !ok {
                p.push(format!(
                    "{what}.shape[{i}]: sizes must be positive and finite"
                ));
            }
        }
        p
    }
}

fn has_non_collinear_triple(k: &[ModelKeypoint]) -> bool {
    let n = k.len();
    for a in 0..n {
        for b in a + 1..n {
            for c in b + 1..n {
                let ab = k[b].position - k[a].position;
                let ac = k[c].position - k[a].position;
                if ab.cross(&ac).norm() > 1e-8 {
                    return true;
                }
            }
        }
    }
    false
}
