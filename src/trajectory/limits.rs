//! Joint limits of a sampled trajectory (t, q, commanded qdot), checked after the fact the way
//! the tracker checks them while tracking (`pickcell check-motion` on a trajectory.csv).
//!
//! The signal is the commanded one: qdot_k is held over [t_k, t_{k+1}); the arm is at rest
//! before t_0 and stops after the last sample. With h_k = t_k − t_{k−1} (h_0 = h_1):
//! qddot_k = (qdot_k − qdot_{k−1}) / h_k and jerk_k = (qddot_k − qddot_{k−1}) / h_k, including the
//! stop (qdot = 0 one period after the last sample, qddot back to 0 one period later). Nothing is
//! filtered: this is what a controller that differentiates its commands sees (see
//! [`super::tracking`] for why the finite differences are not noise here).

use super::tracking::JointExtreme;
use super::{LimitKind, TrajectoryError};
use crate::model::RobotModel;

/// Relative (and absolute) allowance for round-off: the tracker keeps a bounded QP step that
/// meets its bound within 1e-9, so a check of its output must allow the same.
const SLACK: f64 = 1e-9;

/// One sample (or the stop after the last) outside a limit.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LimitBreach {
    pub joint: String,
    pub t: f64,
    pub value: f64,
    pub limit: f64,
}

/// What one kind of limit saw over the trajectory.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct KindReport {
    pub kind: LimitKind,
    /// Largest |value| / limit (velocity, acceleration, jerk; None for position or when no
    /// joint has this limit).
    pub peak: Option<JointExtreme>,
    /// Samples (joint by joint) outside the limit.
    pub violations: usize,
    pub first: Option<LimitBreach>,
    /// The breach farthest outside, relative to its limit.
    pub worst: Option<LimitBreach>,
}

/// The joint limits of a whole trajectory.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LimitReport {
    pub within_limits: bool,
    /// Position, velocity, acceleration, jerk, in that order.
    pub kinds: Vec<KindReport>,
    /// What could not be checked and why (a joint without a jerk limit, a single sample).
    pub unchecked: Vec<String>,
}

struct Accumulator {
    report: KindReport,
    worst_ratio: f64,
}

impl Accumulator {
    fn new(kind: LimitKind) -> Accumulator {
        Accumulator {
            report: KindReport {
                kind,
                peak: None,
                violations: 0,
                first: None,
                worst: None,
            },
            worst_ratio: 0.0,
        }
    }

    /// |value| against `limit` for a rate limit (peak use tracked).
    fn rate(&mut self, model: &RobotModel, i: usize, t: f64, value: f64, limit: f64) {
        let ratio = value.abs() / limit;
        if self.report.peak.as_ref().is_none_or(|p| ratio > p.ratio) {
            self.report.peak = Some(JointExtreme {
                ratio,
                joint: model.joint_names[i].clone(),
                t,
            });
        }
        if value.abs() > limit * (1.0 + SLACK) + SLACK {
            self.breach(model, i, t, value, limit, ratio);
        }
    }

    fn breach(&mut self, model: &RobotModel, i: usize, t: f64, value: f64, limit: f64, ratio: f64) {
        let b = LimitBreach {
            joint: model.joint_names[i].clone(),
            t,
            value,
            limit,
        };
        self.report.violations += 1;
        if self.report.first.is_none() {
            self.report.first = Some(b.clone());
        }
        if ratio > self.worst_ratio || self.report.worst.is_none() {
            self.worst_ratio = ratio;
            self.report.worst = Some(b);
        }
    }
}

/// Checks every sample of (t, q, qdot) against the model's limits; `q` and `qdot` hold one row
/// of `model.dof()` values per time. Errors for inconsistent input (lengths, times that do not
/// increase); limit breaches are in the report.
pub fn check_joint_limits(
    model: &RobotModel,
    t: &[f64],
    q: &[f64],
    qdot: &[f64],
) -> Result<LimitReport, TrajectoryError> {
    let n = model.dof();
    let len = t.len();
    if q.len() != len * n || qdot.len() != len * n {
        return Err(super::invalid(
            "trajectory",
            format!(
                "{len} times need {} joint values and velocities for {n} joints, got {} and {}",
                len * n,
                q.len(),
                qdot.len()
            ),
        ));
    }
    let increases = |k: usize| t[k].partial_cmp(&t[k - 1]) == Some(std::cmp::Ordering::Greater);
    if let Some(k) = (1..len).find(|&k| !increases(k)) {
        return Err(super::invalid(
            "trajectory",
            format!("time {} at sample {k} does not increase", t[k]),
        ));
    }
    let mut pos = Accumulator::new(LimitKind::Position);
    let mut vel = Accumulator::new(LimitKind::Velocity);
    let mut acc = Accumulator::new(LimitKind::Acceleration);
    let mut jerk = Accumulator::new(LimitKind::Jerk);
    let mut unchecked = Vec::new();
    // Joints without a limit of each kind (velocity, acceleration, jerk).
    let mut missing: [Vec<&str>; 3] = Default::default();
    // The period before the first sample and after the last: the neighbouring interval.
    let h = |k: usize| -> Option<f64> {
        match k {
            0 => (len >= 2).then(|| t[1] - t[0]),
            k if k < len => Some(t[k] - t[k - 1]),
            _ => (len >= 2).then(|| t[len - 1] - t[len - 2]),
        }
    };
    if len < 2 {
        unchecked.push("acceleration, jerk: one sample gives no sample period".to_string());
    }
    for (i, l) in model.limits.iter().enumerate() {
        let name = &model.joint_names[i];
        let tol = SLACK * (1.0 + l.upper.abs().max(l.lower.abs()).min(1e3));
        for k in 0..len {
            let v = q[k * n + i];
            if v > l.upper + tol || v < l.lower - tol {
                let limit = if v > l.upper { l.upper } else { l.lower };
                pos.breach(model, i, t[k], v, limit, f64::INFINITY);
            }
        }
        match l.velocity {
            Some(lim) => (0..len).for_each(|k| vel.rate(model, i, t[k], qdot[k * n + i], lim)),
            None => missing[0].push(name),
        }
        if len < 2 {
            continue;
        }
        // Commanded velocity with the rest before and the stop after: v(-1) = v(len) = 0.
        let v = |k: isize| -> f64 {
            if k < 0 || k as usize >= len {
                0.0
            } else {
                qdot[k as usize * n + i]
            }
        };
        let (mut a_prev, mut t_k) = (0.0, t[0]);
        for k in 0..=len + 1 {
            let hk = h(k.min(len)).unwrap_or(f64::NAN);
            t_k = t.get(k).copied().unwrap_or(t_k + hk);
            let a = if k <= len {
                (v(k as isize) - v(k as isize - 1)) / hk
            } else {
                0.0
            };
            if k <= len {
                if let Some(lim) = l.acceleration {
                    acc.rate(model, i, t_k, a, lim);
                }
            }
            if let Some(lim) = l.jerk {
                jerk.rate(model, i, t_k, (a - a_prev) / hk, lim);
            }
            a_prev = a;
        }
        if l.acceleration.is_none() {
            missing[1].push(name);
        }
        if l.jerk.is_none() {
            missing[2].push(name);
        }
    }
    for (what, joints) in ["velocity", "acceleration", "jerk"].iter().zip(&missing) {
        if !joints.is_empty() {
            unchecked.push(format!("{what}: no limit for {}", joints.join(", ")));
        }
    }
    let kinds: Vec<KindReport> = [pos, vel, acc, jerk]
        .into_iter()
        .map(|a| a.report)
        .collect();
    Ok(LimitReport {
        within_limits: kinds.iter().all(|k| k.violations == 0),
        kinds,
        unchecked,
    })
}
