//! The perception input: what a detector saw in one capture, in JSON.

use super::camera::{Intrinsics, PinholeCamera};
use super::depth::{DepthFormat, DepthImage};
use super::pose_spec::PoseSpec;
use super::PerceptionError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// COCO visibility flags.
pub const NOT_FOUND: u8 = 0;
pub const OCCLUDED: u8 = 1;
pub const VISIBLE: u8 = 2;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceptionInput {
    /// The colour camera the keypoints and boxes are in.
    pub camera: PinholeCamera,
    /// Flange pose at capture time (eye-in-hand), or give `q`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_T_flange: Option<PoseSpec>,
    /// Joint positions at capture time (rad or m), to compute `base_T_flange`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<DepthSpec>,
    pub objects: Vec<Detection>,
    /// How many re-views were already made for this pick (0 = the first view).
    #[serde(default)]
    pub review_attempt: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthSpec {
    /// Relative paths are relative to the JSON file.
    pub path: String,
    pub format: DepthFormat,
    /// Required for `f32_m`; for PNG, checked against the file when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<u32>,
    /// Intrinsics of the depth image (default: the colour camera's, i.e. depth registered to colour).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intrinsics: Option<Intrinsics>,
}

/// Pixel box [u_min, v_min] - [u_max, v_max].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BBox {
    pub u_min: f64,
    pub v_min: f64,
    pub u_max: f64,
    pub v_max: f64,
}

impl BBox {
    pub fn centre(&self) -> (f64, f64) {
        (
            0.5 * (self.u_min + self.u_max),
            0.5 * (self.v_min + self.v_max),
        )
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Detection {
    /// Unique per capture; defaults to the index in `objects`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<u64>,
    pub class: String,
    pub score: f64,
    pub bbox: BBox,
    /// Visible mask area over the full-object area (seed 002).
    pub mask_area_ratio: f64,
    /// `[u, v, visibility]` per model keypoint, in the model's order.
    pub keypoints: Vec<[f64; 3]>,
    /// Camera-frame 3D keypoints (m) when depth was looked up upstream; null where unknown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keypoints_cam: Option<Vec<Option<[f64; 3]>>>,
}

impl Detection {
    pub fn visibility(&self, k: usize) -> u8 {
        self.keypoints[k][2] as u8
    }
    pub fn visible_count(&self) -> usize {
        self.keypoints
            .iter()
            .filter(|k| k[2] == VISIBLE as f64)
            .count()
    }
}

impl PerceptionInput {
    /// The id of object `i`.
    pub fn object_id(&self, i: usize) -> u64 {
        self.objects[i].id.unwrap_or(i as u64)
    }

    /// Every problem with the input, each naming its field. `n_keypoints` is the model's count.
    pub fn problems(&self, n_keypoints: usize) -> Vec<String> {
        let mut p = self.camera.problems("camera");
        let cam = &self.camera;
        if let Some(q) = &self.q {
            for (i, v) in q.iter().enumerate() {
                if !v.is_finite() {
                    p.push(format!("q[{i}]: not finite ({v})"));
                }
            }
        }
        if self.base_T_flange.is_some() && self.q.is_some() {
            p.push("base_T_flange, q: give one of them, not both".into());
        }
        if let Some(bf) = &self.base_T_flange {
            if let Err(e) = bf.to_pose("base_T_flange") {
                p.push(e.to_string());
            }
        }
        if let Some(d) = &self.depth {
            if d.path.trim().is_empty() {
                p.push("depth.path: must not be empty".into());
            }
            if d.format == DepthFormat::F32M && (d.width.is_none() || d.height.is_none()) {
                p.push("depth.width, depth.height: required for format f32_m".into());
            }
            if let Some(k) = &d.intrinsics {
                p.extend(k.problems("depth.intrinsics"));
            }
            let size = (d.width.unwrap_or(cam.width), d.height.unwrap_or(cam.height));
            if d.intrinsics.is_none() && size != (cam.width, cam.height) {
                p.push(format!(
                    "depth.intrinsics: the depth image is {}x{} and the camera {}x{}; give the depth camera's intrinsics",
                    size.0, size.1, cam.width, cam.height
                ));
            }
        }
        let mut ids = std::collections::BTreeMap::new();
        for (i, o) in self.objects.iter().enumerate() {
            let w = format!("objects[{i}]");
            let id = self.object_id(i);
            if let Some(prev) = ids.insert(id, i) {
                p.push(format!("{w}.id: id {id} is also used by objects[{prev}]"));
            }
            if o.class.trim().is_empty() {
                p.push(format!("{w}.class: must not be empty"));
            }
            if !(o.score.is_finite() && (0.0..=1.0).contains(&o.score)) {
                p.push(format!("{w}.score: must be in [0, 1], got {}", o.score));
            }
            if !(o.mask_area_ratio.is_finite() && o.mask_area_ratio >= 0.0) {
                p.push(format!(
                    "{w}.mask_area_ratio: must be a finite number >= 0, got {}",
                    o.mask_area_ratio
                ));
            }
            let b = &o.bbox;
            if ![b.u_min, b.v_min, b.u_max, b.v_max]
                .iter()
                .all(|v| v.is_finite())
            {
                p.push(format!("{w}.bbox: values must be finite"));
            } else {
                if b.u_min >= b.u_max || b.v_min >= b.v_max {
                    p.push(format!(
                        "{w}.bbox: needs u_min < u_max and v_min < v_max, got [{}, {}] - [{}, {}]",
                        b.u_min, b.v_min, b.u_max, b.v_max
                    ));
                }
                let (uc, vc) = b.centre();
                if !cam.contains(uc, vc) {
                    p.push(format!(
                        "{w}.bbox: centre ({uc}, {vc}) is outside the {}x{} image",
                        cam.width, cam.height
                    ));
                }
            }
            if o.keypoints.len() != n_keypoints {
                p.push(format!(
                    "{w}.keypoints: the model has {n_keypoints} keypoints, got {} (give all of them in the model's order, [0, 0, 0] where not found)",
                    o.keypoints.len()
                ));
            }
            for (k, kp) in o.keypoints.iter().enumerate() {
                let [u, v, vis] = *kp;
                if !(vis == 0.0 || vis == 1.0 || vis == 2.0) {
                    p.push(format!(
                        "{w}.keypoints[{k}]: visibility must be 0 (not found), 1 (occluded) or 2 (visible), got {vis}"
                    ));
                    continue;
                }
                if vis > 0.0 {
                    if !(u.is_finite() && v.is_finite()) {
                        p.push(format!(
                            "{w}.keypoints[{k}]: pixel ({u}, {v}) is not finite"
                        ));
                    } else if !cam.contains(u, v) {
                        p.push(format!(
                            "{w}.keypoints[{k}]: pixel ({u}, {v}) is outside the {}x{} image",
                            cam.width, cam.height
                        ));
                    }
                }
            }
            if let Some(kc) = &o.keypoints_cam {
                if kc.len() != o.keypoints.len() {
                    p.push(format!(
                        "{w}.keypoints_cam: {} entries for {} keypoints",
                        kc.len(),
                        o.keypoints.len()
                    ));
                }
                for (k, pt) in kc.iter().enumerate() {
                    if let Some(pt) = pt {
                        if !pt.iter().all(|v| v.is_finite()) {
                            p.push(format!("{w}.keypoints_cam[{k}]: not finite"));
                        } else if pt[2] <= 0.0 {
                            p.push(format!(
                                "{w}.keypoints_cam[{k}]: z = {} is not in front of the camera",
                                pt[2]
                            ));
                        }
                    }
                }
            }
        }
        p
    }

    /// Reads and parses a perception file (no model checks: see [`Self::problems`]).
    pub fn from_file(path: &Path) -> Result<PerceptionInput, PerceptionError> {
        let text = std::fs::read_to_string(path).map_err(|e| PerceptionError::Input {
            problems: vec![format!("cannot read {}: {e}", path.display())],
        })?;
        Self::from_json_str(&text)
    }

    /// Parses JSON. Non-standard `NaN` / `Infinity` literals (as Python writes them) are reported
    /// with the path of every field that holds one.
    pub fn from_json_str(text: &str) -> Result<PerceptionInput, PerceptionError> {
        let (patched, found) = crate::json_text::mark_non_finite_tokens(text);
        if found {
            let value: serde_json::Value =
                serde_json::from_str(&patched).map_err(|e| PerceptionError::Input {
                    problems: vec![format!("not valid JSON: {e}")],
                })?;
            let mut problems = Vec::new();
            find_markers(&value, String::new(), &mut problems);
            return Err(PerceptionError::Input { problems });
        }
        serde_json::from_str(text).map_err(|e| PerceptionError::Input {
            problems: vec![format!("{e}")],
        })
    }

    /// Loads the depth image the input names, with relative paths taken from `base_dir`.
    pub fn load_depth(
        &self,
        base_dir: &Path,
    ) -> Result<Option<(DepthImage, PinholeCamera)>, PerceptionError> {
        let Some(d) = &self.depth else {
            return Ok(None);
        };
        let path = resolve(base_dir, &d.path);
        if !path.is_file() {
            return Err(PerceptionError::Input {
                problems: vec![format!(
                    "depth.path: file {} does not exist",
                    path.display()
                )],
            });
        }
        let size = d.width.zip(d.height);
        let img = DepthImage::load(&path, d.format, size)?;
        let k = d.intrinsics.unwrap_or(self.camera.intrinsics());
        if d.intrinsics.is_none()
            && (img.width, img.height) != (self.camera.width as usize, self.camera.height as usize)
        {
            return Err(PerceptionError::Input {
                problems: vec![format!(
                    "depth.intrinsics: the depth image is {}x{} and the camera {}x{}; give the depth camera's intrinsics",
                    img.width, img.height, self.camera.width, self.camera.height
                )],
            });
        }
        let cam = PinholeCamera::new(img.width as u32, img.height as u32, k);
        Ok(Some((img, cam)))
    }
}

fn resolve(base_dir: &Path, p: &str) -> PathBuf {
    let path = Path::new(p);
    if path.is_absolute() {
        path.to_path_buf()
    } else {
        base_dir.join(path)
    }
}

fn find_markers(v: &serde_json::Value, path: String, out: &mut Vec<String>) {
    match v {
        serde_json::Value::String(s) => {
            if let Some(tok) = crate::json_text::marked_token(s) {
                let at = if path.is_empty() {
                    "(top level)".to_string()
                } else {
                    path
                };
                out.push(format!(
                    "{at}: {tok} is not a valid value (numbers must be finite)"
                ));
            }
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                find_markers(x, format!("{path}[{i}]"), out);
            }
        }
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                find_markers(x, p, out);
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_literals_are_reported_with_their_paths() {
        let text = r#"{"camera": {"width": 10, "height": 10, "fx": NaN, "fy": 1, "cx": 5, "cy": 5},
                      "objects": [{"class": "a", "score": 1, "bbox": {"u_min": 0, "v_min": 0, "u_max": 1, "v_max": 1},
                      "mask_area_ratio": 1, "keypoints": [[1, -Infinity, 2]]}], "note": "NaN in a string"}"#;
        let Err(PerceptionError::Input { problems }) = PerceptionInput::from_json_str(text) else {
            panic!("expected an input error");
        };
        assert_eq!(problems.len(), 2, "{problems:?}");
        assert!(problems[0].starts_with("camera.fx: NaN"), "{problems:?}");
        assert!(
            problems[1].starts_with("objects[0].keypoints[0][1]: -Infinity"),
            "{problems:?}"
        );
    }
}
