//! Pinhole cameras and where the camera sits on the cell (seed 001, Eq. 3).
//!
//! Pixel convention (OpenCV): the centre of pixel (column i, row j) is at (u, v) = (i, j), so the
//! image covers -0.5 <= u < width - 0.5 and -0.5 <= v < height - 0.5. The camera frame is the
//! optical frame: x right, y down, z forward.

use crate::spatial::Pose;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Focal lengths and principal point, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// Problems with the values, each naming its field under `what`.
    pub fn problems(&self, what: &str) -> Vec<String> {
        let mut p = Vec::new();
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                p.push(format!(
                    "{what}.{name}: must be a positive finite number of pixels, got {v}"
                ));
            }
        }
        for (name, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                p.push(format!("{what}.{name}: must be finite, got {v}"));
            }
        }
        p
    }
}

/// A pinhole camera without distortion (images are assumed rectified) and its image size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PinholeCamera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl PinholeCamera {
    pub fn new(width: u32, height: u32, k: Intrinsics) -> PinholeCamera {
        PinholeCamera {
            width,
            height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
        }
    }

    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
        }
    }

    pub fn problems(&self, what: &str) -> Vec<String> {
        let mut p = self.intrinsics().problems(what);
        if self.width == 0 || self.height == 0 {
            p.push(format!(
                "{what}: image size must be at least 1x1, got {}x{}",
                self.width, self.height
            ));
        }
        p
    }

    /// Pixel of a camera-frame point; None behind (or on) the image plane.
    #[inline]
    pub fn project(&self, p_cam: &Vector3<f64>) -> Option<[f64; 2]> {
        if p_cam.z <= 0.0 {
            return None;
        }
        Some([
            self.fx * p_cam.x / p_cam.z + self.cx,
            self.fy * p_cam.y / p_cam.z + self.cy,
        ])
    }

    /// Direction through pixel (u, v), scaled to z = 1.
    #[inline]
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// Camera-frame point at pixel (u, v) with depth z (along the optical axis).
    #[inline]
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Vector3<f64> {
        self.ray(u, v) * z
    }

    #[inline]
    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= -0.5 && v >= -0.5 && u < self.width as f64 - 0.5 && v < self.height as f64 - 0.5
    }

    /// Index (column, row) of the pixel that contains (u, v), when inside the image.
    #[inline]
    pub fn pixel_index(&self, u: f64, v: f64) -> Option<(usize, usize)> {
        if !self.contains(u, v) {
            return None;
        }
        Some(((u + 0.5).floor() as usize, (v + 0.5).floor() as usize))
    }
}

/// The depths a camera measures, along its optical axis (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DepthRange {
    pub min: f64,
    pub max: f64,
}

impl DepthRange {
    /// Problems with the values, naming `min_key` and `max_key`.
    pub fn problems(&self, min_key: &str, max_key: &str) -> Vec<String> {
        let mut p = Vec::new();
        if !(self.min.is_finite() && self.min >= 0.0) {
            p.push(format!("{min_key}: must be >= 0, got {}", self.min));
        }
        if !(self.max.is_finite() && self.max > self.min) {
            p.push(format!(
                "{max_key}: must be finite and above {min_key} ({}), got {}",
                self.min, self.max
            ));
        }
        p
    }
}

/// Where the camera is: on the flange (eye-in-hand) or fixed in the cell (eye-to-hand).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CameraMount {
    EyeInHand { flange_T_cam: Pose },
    EyeToHand { base_T_cam: Pose },
}

impl CameraMount {
    pub fn is_eye_in_hand(&self) -> bool {
        matches!(self, CameraMount::EyeInHand { .. })
    }

    /// `base_T_cam` at capture time (seed 001, Eq. 3: T = T_e T_c^e). An eye-in-hand camera needs
    /// the capture-time flange pose; a fixed camera ignores it.
    pub fn base_T_cam(&self, base_T_flange: Option<&Pose>) -> Option<Pose> {
        match self {
            CameraMount::EyeInHand { flange_T_cam } => base_T_flange.map(|f| f * flange_T_cam),
            CameraMount::EyeToHand { base_T_cam } => Some(*base_T_cam),
        }
    }
}
