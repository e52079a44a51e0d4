//! Free-space moves in joint space: every joint follows the same quintic time law, so the TCP
//! path is the straight line in joint space and all joints start and stop together. Used for
//! the transfer to the place pose and back, where no Cartesian path is prescribed.

use super::time_law::QuinticTimeLaw;

/// Peak |d³σ/dτ³| of the normalised quintic σ(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (at τ = 0 and 1).
const QUINTIC_PEAK_JERK: f64 = 60.0;
use super::{Phase, TrajectoryError};
use crate::kinematics::{jacobian, manipulability, smallest_singular_value, Data};
use crate::model::RobotModel;

/// Limits of a joint move as fractions of each joint's velocity and acceleration limit.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct JointMoveSettings {
    pub dt: f64,
    /// Fraction of the velocity limits (0, 1].
    pub velocity_scale: f64,
    /// Fraction of the acceleration limits (0, 1].
    pub acceleration_scale: f64,
}

impl Default for JointMoveSettings {
    fn default() -> Self {
        JointMoveSettings {
            dt: 0.001,
            velocity_scale: 0.5,
            acceleration_scale: 0.5,
        }
    }
}

impl JointMoveSettings {
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        let mut bad = Vec::new();
        if !(self.dt.is_finite() && self.dt > 0.0) {
            bad.push(format!("dt must be > 0, got {}", self.dt));
        }
        for (name, v) in [
            ("velocity_scale", self.velocity_scale),
            ("acceleration_scale", self.acceleration_scale),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                bad.push(format!("{name} must be in (0, 1], got {v}"));
            }
        }
        if bad.is_empty() {
            Ok(())
        } else {
            Err(TrajectoryError::InvalidInput {
                what: "joint move settings".into(),
                reason: bad.join("; "),
            })
        }
    }
}

/// A synchronised quintic move from `q0` to `q1`, sampled at `settings.dt` (samples from t = 0
/// to the end inclusive), labelled `phase`. Both ends must be inside the position limits; the
/// duration is the shortest for which every joint keeps its scaled velocity and acceleration
/// limits and, where it has one, its jerk limit (unscaled: the quintic's peak jerk is
/// 60 |Δq| / T³, at its start and end). The `desired` and `reached` poses are the TCP at each sample (errors 0).
pub fn plan_joint_move(
    model: &RobotModel,
    q0: &[f64],
    q1: &[f64],
    phase: Phase,
    settings: &JointMoveSettings,
) -> Result<super::Trajectory, TrajectoryError> {
    settings.validate()?;
    let n = model.dof();
    for (what, q) in [("start", q0), ("goal", q1)] {
        if q.len() != n {
            return Err(TrajectoryError::InvalidInput {
                what: format!("joint move {what}"),
                reason: format!("expected {n} joint values, got {}", q.len()),
            });
        }
        for (i, &v) in q.iter().enumerate() {
            let lim = &model.limits[i];
            if !v.is_finite() || !lim.contains(v) {
                return Err(TrajectoryError::InvalidInput {
                    what: format!("joint move {what}"),
                    reason: format!(
                        "joint '{}' = {v} is outside its limits [{}, {}]",
                        model.joint_names[i], lim.lower, lim.upper
                    ),
                });
            }
        }
    }
    let mut duration = 0.0f64;
    for i in 0..n {
        let lim = &model.limits[i];
        let joint = &model.joint_names[i];
        let v = lim
            .velocity
            .ok_or_else(|| TrajectoryError::MissingJointLimit {
                joint: joint.clone(),
                what: "velocity",
            })?;
        let a = lim
            .acceleration
            .ok_or_else(|| TrajectoryError::MissingJointLimit {
                joint: joint.clone(),
                what: "acceleration",
            })?;
        let dq = (q1[i] - q0[i]).abs();
        let d = QuinticTimeLaw::min_duration(
            dq,
            v * settings.velocity_scale,
            a * settings.acceleration_scale,
        )?;
        duration = duration.max(d);
        if let Some(j) = lim.jerk {
            duration = duration.max((QUINTIC_PEAK_JERK * dq / j).cbrt());
        }
    }
    // Whole control periods, so the last sample lands exactly on q1.
    let steps = (duration / settings.dt).ceil().max(1.0) as usize;
    let law = QuinticTimeLaw::new(1.0, steps as f64 * settings.dt)?;
    let mut traj = super::Trajectory {
        dof: n,
        dt: settings.dt,
        ..Default::default()
    };
    let mut data = Data::new(model);
    let mut q = vec![0.0; n];
    for k in 0..=steps {
        let t = k as f64 * settings.dt;
        let (s, ds, dds) = law.eval(t);
        for i in 0..n {
            let dq = q1[i] - q0[i];
            q[i] = if k == steps { q1[i] } else { q0[i] + s * dq };
            traj.q.push(q[i]);
            traj.qdot.push(ds * dq);
            traj.qddot.push(dds * dq);
        }
        jacobian(model, &mut data, &q)?;
        let pose = data.base_T_tcp();
        traj.t.push(t);
        traj.reached.push(pose);
        traj.desired.push(pose);
        traj.position_error.push(0.0);
        traj.orientation_error.push(0.0);
        traj.sigma_min.push(smallest_singular_value(&data));
        traj.manipulability.push(manipulability(&data));
        traj.phase.push(phase);
        traj.bounded.push(false);
    }
    Ok(traj)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quintic move run backwards is the move planned the other way: same samples, velocities
    /// negated, accelerations kept, poses retraced.
    #[test]
    fn a_reversed_move_is_the_move_planned_back() {
        let model = RobotModel::builtin("aubo_i3").unwrap();
        let q0 = model.mid_configuration();
        let q1: Vec<f64> = q0
            .iter()
            .enumerate()
            .map(|(i, v)| v + 0.2 - 0.07 * i as f64)
            .collect();
        let s = JointMoveSettings::default();
        let there = plan_joint_move(&model, &q0, &q1, Phase::ToPlace, &s).unwrap();
        let back = plan_joint_move(&model, &q1, &q0, Phase::ToView, &s).unwrap();
        let rev = there.reversed(Phase::ToView);
        assert_eq!(rev.len(), back.len());
        assert_eq!(rev.phase, back.phase);
        for k in 0..rev.len() {
            assert!((rev.t[k] - back.t[k]).abs() < 1e-9, "t at {k}");
            for (name, a, b) in [
                ("q", rev.q_at(k), back.q_at(k)),
                ("qdot", rev.qdot_at(k), back.qdot_at(k)),
                ("qddot", rev.qddot_at(k), back.qddot_at(k)),
            ] {
                for (x, y) in a.iter().zip(b) {
                    assert!((x - y).abs() < 1e-9, "{name} at sample {k}: {x} vs {y}");
                }
            }
            let d = rev.reached[k].translation.vector - back.reached[k].translation.vector;
            assert!(d.norm() < 1e-9, "reached pose at sample {k}");
        }
        // Twice reversed is the original.
        let twice = rev.reversed(Phase::ToPlace);
        assert_eq!(twice.q, there.q);
        assert_eq!(twice.qdot, there.qdot);
        assert_eq!(twice.phase, there.phase);
    }
}
