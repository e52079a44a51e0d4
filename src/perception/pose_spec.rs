//! Poses as written in files: `{ position = [x, y, z], quaternion_xyzw = [x, y, z, w] }`, or in
//! JSON also a row-major 4×4 homogeneous matrix.

use crate::spatial::{pose_from_rows, quat_from_xyzw, quat_to_xyzw, Pose, SpatialError};
use nalgebra::Translation3;
use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};

/// A pose as read from a file, before its checks (unit quaternion within 1e-6, finite values,
/// orthonormal matrix). Convert with [`PoseSpec::to_pose`].
#[derive(Debug, Clone, PartialEq)]
pub enum PoseSpec {
    PositionQuaternion {
        position: [f64; 3],
        quaternion_xyzw: [f64; 4],
    },
    /// Row-major 4×4 homogeneous matrix.
    Matrix([[f64; 4]; 4]),
}

impl PoseSpec {
    pub fn from_pose(p: &Pose) -> PoseSpec {
        let t = p.translation.vector;
        PoseSpec::PositionQuaternion {
            position: [t.x, t.y, t.z],
            quaternion_xyzw: quat_to_xyzw(&p.rotation),
        }
    }

    /// The checked pose; `what` names the field in the error.
    pub fn to_pose(&self, what: &str) -> Result<Pose, SpatialError> {
        match self {
            PoseSpec::PositionQuaternion {
                position,
                quaternion_xyzw,
            } => {
                for (index, &value) in position.iter().enumerate() {
                    if !value.is_finite() {
                        return Err(SpatialError::NotFinite {
                            what: format!("{what}.position"),
                            index,
                            value,
                        });
                    }
                }
                let q = quat_from_xyzw(&format!("{what}.quaternion_xyzw"), *quaternion_xyzw)?;
                Ok(Pose::from_parts(
                    Translation3::new(position[0], position[1], position[2]),
                    q,
                ))
            }
            PoseSpec::Matrix(rows) => pose_from_rows(what, rows),
        }
    }
}

impl Serialize for PoseSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Pq<'a> {
            position: &'a [f64; 3],
            quaternion_xyzw: &'a [f64; 4],
        }
        match self {
            PoseSpec::PositionQuaternion {
                position,
                quaternion_xyzw,
            } => Pq {
                position,
                quaternion_xyzw,
            }
            .serialize(s),
            PoseSpec::Matrix(m) => m.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for PoseSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = PoseSpec;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "a pose: { position = [x, y, z], quaternion_xyzw = [x, y, z, w] } or a row-major 4x4 matrix",
                )
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<PoseSpec, A::Error> {
                let mut position: Option<[f64; 3]> = None;
                let mut quat: Option<[f64; 4]> = None;
                while let Some(key) = map.next_key::<String>()? {
                    match key.as_str() {
                        "position" => {
                            if position.is_some() {
                                return Err(de::Error::duplicate_field("position"));
                            }
                            position = Some(map.next_value()?);
                        }
                        "quaternion_xyzw" => {
                            if quat.is_some() {
                                return Err(de::Error::duplicate_field("quaternion_xyzw"));
                            }
                            quat = Some(map.next_value()?);
                        }
                        other => {
                            return Err(de::Error::unknown_field(
                                other,
                                &["position", "quaternion_xyzw"],
                            ))
                        }
                    }
                }
                Ok(PoseSpec::PositionQuaternion {
                    position: position.ok_or_else(|| de::Error::missing_field("position"))?,
                    quaternion_xyzw: quat
                        .ok_or_else(|| de::Error::missing_field("quaternion_xyzw"))?,
                })
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<PoseSpec, A::Error> {
                let mut rows = [[0.0; 4]; 4];
                for (i, row) in rows.iter_mut().enumerate() {
                    *row = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &"4 rows of 4 numbers"))?;
                }
                if seq.next_element::<[f64; 4]>()?.is_some() {
                    return Err(de::Error::invalid_length(5, &"4 rows of 4 numbers"));
                }
                Ok(PoseSpec::Matrix(rows))
            }
        }
        d.deserialize_any(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_both_forms_and_rejects_non_unit_quaternions() {
        let a: PoseSpec =
            serde_json::from_str(r#"{"position":[1,2,3],"quaternion_xyzw":[0,0,0,1]}"#).unwrap();
        let b: PoseSpec =
            serde_json::from_str("[[1,0,0,1],[0,1,0,2],[0,0,1,3],[0,0,0,1]]").unwrap();
        let pa = a.to_pose("a").unwrap();
        let pb = b.to_pose("b").unwrap();
        assert!((pa.to_homogeneous() - pb.to_homogeneous()).abs().max() < 1e-12);
        let bad: PoseSpec =
            serde_json::from_str(r#"{"position":[1,2,3],"quaternion_xyzw":[0,0,0,1.1]}"#).unwrap();
        assert!(matches!(
            bad.to_pose("x"),
            Err(SpatialError::QuaternionNotUnit { .. })
        ));
        assert!(
            serde_json::from_str::<PoseSpec>(r#"{"position":[1,2,3],"quat":[0,0,0,1]}"#).is_err()
        );
    }
}
