//! SE(3) interpolation: straight-line position, shortest-arc slerp orientation.

use super::Pose;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Slerp from `a` to `b` at fraction `s` along the shorter of the two arcs.
pub fn slerp_shortest(
    a: &UnitQuaternion<f64>,
    b: &UnitQuaternion<f64>,
    s: f64,
) -> UnitQuaternion<f64> {
    let b = if a.coords.dot(&b.coords) < 0.0 {
        UnitQuaternion::new_unchecked(-b.into_inner())
    } else {
        *b
    };
    // nalgebra's slerp returns None only for antipodal inputs, which the flip above excludes
    // except for exact 180° rotations where any axis is correct.
    a.try_slerp(&b, s, 1e-12).unwrap_or_else(|| {
        let rel = a.inverse() * b;
        let axis = rel.axis().unwrap_or(Vector3::z_axis());
        a * UnitQuaternion::from_axis_angle(&axis, rel.angle() * s)
    })
}

/// A straight segment in SE(3) between two poses, parametrised by s in [0, 1].
#[derive(Debug, Clone, Copy)]
pub struct Se3Path {
    pub start: Pose,
    pub end: Pose,
    /// Rotation vector (axis × angle, in the frame the poses are expressed in) from start to end
    /// along the shortest arc.
    pub rotation_vector: Vector3<f64>,
}

impl Se3Path {
    pub fn new(start: Pose, end: Pose) -> Self {
        let mut rel = end.rotation * start.rotation.inverse();
        if rel.w < 0.0 {
            rel = UnitQuaternion::new_unchecked(-rel.into_inner());
        }
        let rotation_vector = rel.scaled_axis();
        Se3Path {
            start,
            end,
            rotation_vector,
        }
    }

    pub fn length_translation(&self) -> f64 {
        (self.end.translation.vector - self.start.translation.vector).norm()
    }

    pub fn angle(&self) -> f64 {
        self.rotation_vector.norm()
    }

    /// Pose at fraction s (not clamped: callers pass s from a time law in [0, 1]).
    pub fn at(&self, s: f64) -> Pose {
        let p = self
            .start
            .translation
            .vector
            .lerp(&self.end.translation.vector, s);
        let r = UnitQuaternion::from_scaled_axis(self.rotation_vector * s) * self.start.rotation;
        Isometry3::from_parts(Translation3::from(p), r)
    }

    /// Linear and angular velocity for a path-fraction rate `ds` (1/s).
    pub fn twist(&self, ds: f64) -> (Vector3<f64>, Vector3<f64>) {
        (
            (self.end.translation.vector - self.start.translation.vector) * ds,
            self.rotation_vector * ds,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_ends_match_and_slerp_agrees() {
        let a = Isometry3::from_parts(
            Translation3::new(0.1, 0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        );
        let b = Isometry3::from_parts(
            Translation3::new(-0.1, 0.5, 0.0),
            UnitQuaternion::from_euler_angles(2.0, -0.4, 2.5),
        );
        let path = Se3Path::new(a, b);
        assert!(
            (path.at(0.0).to_homogeneous() - a.to_homogeneous())
                .abs()
                .max()
                < 1e-12
        );
        assert!(
            (path.at(1.0).to_homogeneous() - b.to_homogeneous())
                .abs()
                .max()
                < 1e-12
        );
        for s in [0.1, 0.5, 0.77] {
            let q = slerp_shortest(&a.rotation, &b.rotation, s);
            assert!(q.angle_to(&path.at(s).rotation) < 1e-12);
        }
        assert!(path.angle() <= std::f64::consts::PI + 1e-12);
    }
}
