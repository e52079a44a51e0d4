//! Filters and ranking of detections; every rejected object carries its reason.

use super::input::Detection;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RankOrder {
    /// Nearest grasp point to the camera first (seeds 001 and 002).
    ClosestFirst,
    /// Highest detection score first (seed 000).
    ScoreFirst,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Filters {
    pub min_score: f64,
    /// Mask completeness: visible over full-object area (seed 002 uses 0.90 and 0.95).
    pub min_mask_area_ratio: f64,
    /// Above this the mask probably merges two objects (seed 002's upper threshold).
    pub max_mask_area_ratio: f64,
    /// Largest angle between a grasp's approach (z) and straight down (rad).
    pub max_approach_tilt: f64,
    pub order: RankOrder,
}

impl Default for Filters {
    fn default() -> Self {
        Filters {
            min_score: 0.5,
            min_mask_area_ratio: 0.9,
            max_mask_area_ratio: 1.2,
            max_approach_tilt: 75f64.to_radians(),
            order: RankOrder::ClosestFirst,
        }
    }
}

impl Filters {
    pub fn problems(&self, what: &str) -> Vec<String> {
        let mut p = Vec::new();
        if !(self.min_score.is_finite() && (0.0..=1.0).contains(&self.min_score)) {
            p.push(format!(
                "{what}.min_score: must be in [0, 1], got {}",
                self.min_score
            ));
        }
        if !(self.min_mask_area_ratio.is_finite() && self.min_mask_area_ratio >= 0.0) {
            p.push(format!(
                "{what}.min_mask_area_ratio: must be >= 0, got {}",
                self.min_mask_area_ratio
            ));
        }
        if !(self.max_mask_area_ratio.is_finite()
            && self.max_mask_area_ratio >= self.min_mask_area_ratio)
        {
            p.push(format!(
                "{what}.max_mask_area_ratio: must be >= min_mask_area_ratio ({}), got {}",
                self.min_mask_area_ratio, self.max_mask_area_ratio
            ));
        }
        if !(self.max_approach_tilt.is_finite()
            && self.max_approach_tilt > 0.0
            && self.max_approach_tilt <= std::f64::consts::PI)
        {
            p.push(format!(
                "{what}.max_approach_tilt: must be in (0, pi] rad, got {}",
                self.max_approach_tilt
            ));
        }
        p
    }
}

/// Why an object was not a candidate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rejection {
    pub object_id: u64,
    pub class: String,
    /// Machine-readable: wrong_class, low_score, incomplete_mask, mask_too_large,
    /// insufficient_data, inconsistent_keypoints, poor_surface_fit, no_approachable_grasp,
    /// review_exhausted, cannot_review.
    pub code: &'static str,
    pub reason: String,
}

/// The filter a detection fails, if any: (code, reason).
pub fn prefilter(d: &Detection, model_name: &str, f: &Filters) -> Option<(&'static str, String)> {
    if d.class != model_name {
        return Some((
            "wrong_class",
            format!(
                "class '{}' is not the cell's object '{model_name}'",
                d.class
            ),
        ));
    }
    if d.score < f.min_score {
        return Some((
            "low_score",
            format!("score {:.3} is below min_score {:.3}", d.score, f.min_score),
        ));
    }
    if d.mask_area_ratio < f.min_mask_area_ratio {
        return Some((
            "incomplete_mask",
            format!(
                "mask_area_ratio {:.3} is below min_mask_area_ratio {:.3} (occluded)",
                d.mask_area_ratio, f.min_mask_area_ratio
            ),
        ));
    }
    if d.mask_area_ratio > f.max_mask_area_ratio {
        return Some((
            "mask_too_large",
            format!(
                "mask_area_ratio {:.3} is above max_mask_area_ratio {:.3} (merged masks?)",
                d.mask_area_ratio, f.max_mask_area_ratio
            ),
        ));
    }
    None
}

/// Sort key: smaller first. `distance` is the camera distance of the object's grasp point (or
/// of its bbox centre when it has no estimate); objects with neither go last.
pub fn rank_key(order: RankOrder, score: f64, distance: Option<f64>) -> (u8, f64) {
    match order {
        RankOrder::ClosestFirst => match distance {
            Some(d) => (0, d),
            None => (1, -score),
        },
        RankOrder::ScoreFirst => (0, -score),
    }
}
