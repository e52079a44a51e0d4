//! Outlier detection: least-median-of-squares over minimal sets of three samples (two
//! independent motions), first on rotations alone, then on translations among the rotation
//! inliers; then classification of every sample against a refined fit.
//!
//! Rotation comes first because the typical gross errors of a board detector are rotational:
//! a board flipped 180° in its plane (symmetric pattern, corners numbered from the opposite
//! end) or the mirror solution of planar PnP (tilt reflected about the line of sight). The
//! least median needs no threshold and works with up to half the samples bad; the inlier
//! threshold then comes from the robust scale of the best hypothesis.

use super::closed_form::{motion_pairs, park_martin_rotation, target_rotation, translations};
use super::refine::{median, residual, Residual, Sigma};
use super::{OutlierSettings, Problem};
use crate::spatial::Pose;
use nalgebra::UnitQuaternion;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Median of the chi distribution with 3 degrees of freedom.
const CHI3_MEDIAN: f64 = 1.538_172;

#[derive(Debug, Clone)]
pub struct OutlierSearch {
    /// Indices that passed both stages, ascending.
    pub inliers: Vec<usize>,
    /// Hypotheses scored in the rotation and translation stages.
    pub hypotheses: usize,
}

/// Minimal sets of 3 distinct indices from `pool`: all when there are at most `max`, else
/// `max` seeded random draws.
fn minimal_sets(pool: &[usize], max: usize, rng: &mut ChaCha8Rng) -> Vec<[usize; 3]> {
    let n = pool.len();
    if n < 3 {
        return Vec::new();
    }
    let total = n * (n - 1) * (n - 2) / 6;
    if total <= max {
        let mut sets = Vec::with_capacity(total);
        for a in 0..n {
            for b in a + 1..n {
                for c in b + 1..n {
                    sets.push([pool[a], pool[b], pool[c]]);
                }
            }
        }
        return sets;
    }
    (0..max)
        .map(|_| {
            let a = rng.random_range(0..n);
            let mut b = rng.random_range(0..n - 1);
            if b >= a {
                b += 1;
            }
            let mut c = rng.random_range(0..n - 2);
            for lo in [a.min(b), a.max(b)] {
                if c >= lo {
                    c += 1;
                }
            }
            [pool[a], pool[b], pool[c]]
        })
        .collect()
}

/// Least-median scale of 3-D residual norms, inflated for small samples (Rousseeuw's
/// `1 + 5 / (n - p)` with p = 3 for the minimal set).
fn lmeds_scale(median_norm: f64, n: usize) -> f64 {
    let small = if n > 3 {
        1.0 + 5.0 / (n - 3) as f64
    } else {
        2.0
    };
    median_norm / CHI3_MEDIAN * small
}

fn rotation_angle_residual(
    p: &Pose,
    b: &Pose,
    rot_X: &UnitQuaternion<f64>,
    rot_Z: &UnitQuaternion<f64>,
) -> f64 {
    let predicted = rot_X.inverse() * p.rotation.inverse() * rot_Z;
    b.rotation.angle_to(&predicted)
}

fn translation_residual(p: &Pose, b: &Pose, X: &Pose, Z: &Pose) -> f64 {
    let predicted = X.inverse() * p.inverse() * Z;
    (b.translation.vector - predicted.translation.vector).norm()
}

/// The two least-median stages over `problem`.
pub(crate) fn search(problem: &Problem, settings: &OutlierSettings) -> OutlierSearch {
    let n = problem.len();
    let all: Vec<usize> = (0..n).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let (P, B) = (&problem.P, &problem.B);

    // Stage 1: rotations.
    let mut best_rot = (
        f64::INFINITY,
        UnitQuaternion::identity(),
        UnitQuaternion::identity(),
    );
    let sets = minimal_sets(&all, settings.max_hypotheses, &mut rng);
    let mut hypotheses = sets.len();
    let mut angles = vec![0.0; n];
    for set in &sets {
        let sub = problem.subset(set);
        let rot_X = park_martin_rotation(&motion_pairs(&sub.P, &sub.B));
        let rot_Z = target_rotation(&sub.P, &sub.B, &rot_X);
        for (i, a) in angles.iter_mut().enumerate() {
            *a = rotation_angle_residual(&P[i], &B[i], &rot_X, &rot_Z);
        }
        let med = median(&mut angles.clone());
        if med < best_rot.0 {
            best_rot = (med, rot_X, rot_Z);
        }
    }
    let threshold_rot = (settings.threshold_sigma * lmeds_scale(best_rot.0, n))
        .max(settings.min_rotation_threshold_rad);
    let rot_inliers: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| {
            rotation_angle_residual(&P[i], &B[i], &best_rot.1, &best_rot.2) <= threshold_rot
        })
        .collect();
    if rot_inliers.len() < 3 {
        return OutlierSearch {
            inliers: rot_inliers,
            hypotheses,
        };
    }

    // Stage 2: translations, with the rotations refitted on the rotation inliers.
    let sub = problem.subset(&rot_inliers);
    let rot_X = park_martin_rotation(&motion_pairs(&sub.P, &sub.B));
    let rot_Z = target_rotation(&sub.P, &sub.B, &rot_X);
    let sets = minimal_sets(&rot_inliers, settings.max_hypotheses, &mut rng);
    hypotheses += sets.len();
    let mut best = (f64::INFINITY, Pose::identity(), Pose::identity());
    let mut dists = vec![0.0; rot_inliers.len()];
    for set in &sets {
        let s = problem.subset(set);
        let (t_X, t_Z) = translations(&s.P, &s.B, &rot_X);
        let X = Pose::from_parts(t_X.into(), rot_X);
        let Z = Pose::from_parts(t_Z.into(), rot_Z);
        for (d, &i) in dists.iter_mut().zip(&rot_inliers) {
            *d = translation_residual(&P[i], &B[i], &X, &Z);
        }
        let med = median(&mut dists.clone());
        if med < best.0 {
            best = (med, X, Z);
        }
    }
    let threshold_t = (settings.threshold_sigma * lmeds_scale(best.0, rot_inliers.len()))
        .max(settings.min_translation_threshold_m);
    let inliers = rot_inliers
        .into_iter()
        .filter(|&i| translation_residual(&P[i], &B[i], &best.1, &best.2) <= threshold_t)
        .collect();
    OutlierSearch {
        inliers,
        hypotheses,
    }
}

/// Indices whose residual against a refined fit is within the thresholds: rotation norm at
/// most `max(k σ_R, floor_R)` and translation norm at most `max(k σ_t, floor_t)`.
pub(crate) fn classify(
    residuals: &[Residual],
    sigma: &Sigma,
    settings: &OutlierSettings,
) -> Vec<usize> {
    let (tr, tt) = thresholds(sigma, settings);
    residuals
        .iter()
        .enumerate()
        .filter(|(_, r)| r.rotation.norm() <= tr && r.translation.norm() <= tt)
        .map(|(i, _)| i)
        .collect()
}

/// `(rotation rad, translation m)` rejection thresholds.
pub(crate) fn thresholds(sigma: &Sigma, settings: &OutlierSettings) -> (f64, f64) {
    (
        (settings.threshold_sigma * sigma.rotation_rad).max(settings.min_rotation_threshold_rad),
        (settings.threshold_sigma * sigma.translation_m).max(settings.min_translation_threshold_m),
    )
}

/// Why a rejected sample probably went wrong, from its residual against the fit.
pub fn diagnose(P: &Pose, B: &Pose, X: &Pose, Z: &Pose) -> Option<&'static str> {
    let predicted = X.inverse() * P.inverse() * Z;
    // The error rotation in the target frame: a flip in the board plane is about target z.
    let in_target = predicted.rotation.inverse() * B.rotation;
    let angle = in_target.angle();
    if let Some(axis) = in_target.axis() {
        if angle > 150f64.to_radians() && axis.z.abs() > 0.9 {
            return Some("the board looks flipped 180° in its plane");
        }
    }
    // The planar-PnP mirror pose is the true tilt reflected about the line of sight: an
    // error rotation about an axis perpendicular to the ray to the target.
    let r = residual(P, B, X, Z);
    let ray = predicted.translation.vector;
    if r.rotation.norm() > 5f64.to_radians() && ray.norm() > 0.0 {
        let axis = r.rotation.normalize();
        if axis.dot(&ray.normalize()).abs() < 0.3 {
            return Some("possibly the mirror (tilt-reflected) solution of planar PnP");
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_minimal_sets_are_distinct_and_seeded() {
        let pool: Vec<usize> = (0..30).collect();
        let a = minimal_sets(&pool, 50, &mut ChaCha8Rng::seed_from_u64(7));
        let b = minimal_sets(&pool, 50, &mut ChaCha8Rng::seed_from_u64(7));
        assert_eq!(a, b);
        assert_eq!(a.len(), 50);
        for s in &a {
            assert!(s[0] != s[1] && s[0] != s[2] && s[1] != s[2], "{s:?}");
        }
        let all = minimal_sets(&pool[..6], 50, &mut ChaCha8Rng::seed_from_u64(7));
        assert_eq!(all.len(), 20);
    }
}
