//! Position-level IK: Gauss-Newton iterations of the damped step, projected onto the joint
//! limits, with deterministic seeded restarts when progress stalls.

use super::clik::{clik_step, ClikSettings, Workspace};
use super::{non_negative, positive, IkError, Target};
use crate::model::RobotModel;
use crate::spatial::Pose;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[derive(Debug, Clone, PartialEq)]
pub struct IkSettings {
    pub tolerance_position: f64,
    pub tolerance_orientation: f64,
    /// Iterations per attempt (the first from the seed, then each restart).
    pub max_iterations: u32,
    pub max_restarts: u32,
    /// Largest change of one joint in one iteration (rad or m).
    pub max_step: f64,
    /// An attempt restarts when the error has not halved over this many iterations.
    pub stall_iterations: u32,
    /// Seed of the restart configurations (same seed, same restarts).
    pub restart_seed: u64,
    /// Step gains: 1 on position and 2 on the quaternion error (about half the rotation vector)
    /// make each iteration a full Gauss-Newton step.
    pub step: ClikSettings,
}

impl Default for IkSettings {
    fn default() -> Self {
        IkSettings {
            tolerance_position: 1e-9,
            tolerance_orientation: 1e-9,
            max_iterations: 150,
            max_restarts: 100,
            max_step: 0.6,
            stall_iterations: 12,
            restart_seed: 0x5eed,
            step: ClikSettings {
                gain_position: 1.0,
                gain_orientation: 2.0,
                damping_max: 0.05,
                singular_threshold: 0.02,
                // Off: with damping the projection is not exact and would stall convergence at
                // the 1e-7 level; limits are handled by projection and restarts instead.
                nullspace_gain: 0.0,
                damping_error_scale: 1e-2,
            },
        }
    }
}

impl IkSettings {
    pub fn validate(&self) -> Result<(), IkError> {
        positive("tolerance_position", self.tolerance_position)?;
        positive("tolerance_orientation", self.tolerance_orientation)?;
        positive("max_step", self.max_step)?;
        non_negative("max_restarts", self.max_restarts as f64)?;
        if self.max_iterations == 0 {
            return Err(IkError::InvalidSetting {
                field: "max_iterations",
                reason: "must be at least 1".into(),
            });
        }
        self.step.validate()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IkStatus {
    Converged,
    /// Every attempt ran out of iterations; `q` is the best configuration found.
    MaxIterations,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct IkResult {
    pub status: IkStatus,
    /// Always inside the joint limits.
    pub q: Vec<f64>,
    pub position_error_m: f64,
    pub orientation_error_rad: f64,
    pub iterations: u32,
    pub restarts: u32,
}

impl IkResult {
    pub fn success(&self) -> bool {
        self.status == IkStatus::Converged
    }
}

fn clamp_to_limits(model: &RobotModel, q: &mut [f64]) {
    for (v, l) in q.iter_mut().zip(&model.limits) {
        *v = v.clamp(l.lower, l.upper);
    }
}

fn random_configuration(model: &RobotModel, rng: &mut ChaCha8Rng, q: &mut [f64]) {
    for (v, l) in q.iter_mut().zip(&model.limits) {
        let (lo, hi) = if l.lower.is_finite() && l.upper.is_finite() {
            (l.lower, l.upper)
        } else {
            (-std::f64::consts::PI, std::f64::consts::PI)
        };
        *v = if hi > lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        };
    }
}

/// Iterates from `seed` (clamped into the limits) to a configuration whose TCP reaches
/// `base_T_target`. Runs to a status; errors only for malformed input.
pub fn solve_ik(
    model: &RobotModel,
    ws: &mut Workspace,
    base_T_target: &Pose,
    seed: &[f64],
    settings: &IkSettings,
) -> Result<IkResult, IkError> {
    settings.validate()?;
    let n = model.dof();
    if seed.len() != n {
        return Err(IkError::WrongLength {
            what: "seed",
            expected: n,
            got: seed.len(),
        });
    }
    if seed.iter().any(|v| !v.is_finite()) {
        return Err(IkError::NonFinite { what: "seed" });
    }
    let target = Target::pose(base_T_target);
    if !(target.position.iter().all(|v| v.is_finite())
        && target.orientation.coords.iter().all(|v| v.is_finite()))
    {
        return Err(IkError::NonFinite { what: "target" });
    }
    // The solve must not depend on what the workspace saw before (reproducible replays).
    ws.reset();
    let mut rng = ChaCha8Rng::seed_from_u64(settings.restart_seed);
    let mut q = seed.to_vec();
    clamp_to_limits(model, &mut q);
    let mut dq = vec![0.0; n];
    let mut best = (f64::INFINITY, q.clone(), f64::INFINITY, f64::INFINITY);
    let mut iterations = 0;

    for attempt in 0..=settings.max_restarts {
        if attempt > 0 {
            random_configuration(model, &mut rng, &mut q);
        }
        let mut window_start_err = f64::INFINITY;
        for it in 0..settings.max_iterations {
            let info = clik_step(model, ws, &q, &target, &settings.step, &mut dq)?;
            iterations += 1;
            let ep = info.position_error.norm();
            let eo = 2.0 * info.orientation_error.norm().min(1.0).asin();
            // Scale-free combined error for ranking attempts.
            let score = ep / settings.tolerance_position + eo / settings.tolerance_orientation;
            if score < best.0 {
                best = (score, q.clone(), ep, eo);
            }
            if ep <= settings.tolerance_position && eo <= settings.tolerance_orientation {
                return Ok(IkResult {
                    status: IkStatus::Converged,
                    q,
                    position_error_m: ep,
                    orientation_error_rad: eo,
                    iterations,
                    restarts: attempt,
                });
            }
            if it % settings.stall_iterations.max(1) == 0 {
                if it > 0 && score > 0.5 * window_start_err {
                    break;
                }
                window_start_err = score;
            }
            let largest = dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let scale = if largest > settings.max_step {
                settings.max_step / largest
            } else {
                1.0
            };
            for (v, d) in q.iter_mut().zip(&dq) {
                *v += d * scale;
            }
            clamp_to_limits(model, &mut q);
        }
    }
    Ok(IkResult {
        status: IkStatus::MaxIterations,
        q: best.1,
        position_error_m: best.2,
        orientation_error_rad: best.3,
        iterations,
        restarts: settings.max_restarts,
    })
}
