//! `robots`, `fk` and `ik`.

use super::args::{parse_batch, parse_floats, RobotArgs};
use super::{emit, progress, CliError, Outcome};
use crate::ik::{solve_ik, IkSettings, Workspace};
use crate::kinematics::{base_T_link_at, forward_kinematics, jacobian, link_jacobian_at, Data};
use crate::model::{RobotModel, BUILTIN_ROBOTS};
use crate::spatial::{pose_from_xyz_xyzw, quat_to_xyzw, Pose};
use clap::Args;
use serde_json::json;
use std::time::Instant;

#[derive(Debug, Args)]
pub struct FkArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Joint values "q1,...,qn" (rad or m; may start with a minus sign).
    #[arg(
        long,
        conflicts_with = "q_file",
        required_unless_present = "q_file",
        allow_hyphen_values = true
    )]
    pub q: Option<String>,
    /// One comma-separated configuration per line; prints one JSON object per line.
    #[arg(long)]
    pub q_file: Option<String>,
}

#[derive(Debug, Args)]
pub struct IkArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Target pose in the base frame, "x,y,z,qx,qy,qz,qw": of the TCP, or of the --tip link.
    #[arg(
        long,
        conflicts_with = "target_file",
        required_unless_present = "target_file",
        allow_hyphen_values = true
    )]
    pub target: Option<String>,
    /// One target per line; prints one JSON object per line.
    #[arg(long)]
    pub target_file: Option<String>,
    /// Initial joint values of the whole robot (default: the middle of the joint ranges).
    #[arg(long, allow_hyphen_values = true)]
    pub seed: Option<String>,
}

pub fn robots() -> Result<Outcome, CliError> {
    for b in &BUILTIN_ROBOTS {
        let m = b.load()?;
        let joints: Vec<_> = m
            .joint_names
            .iter()
            .zip(&m.limits)
            .zip(&m.kinds)
            .map(|((n, l), k)| {
                json!({"name": n, "type": k, "lower": l.lower, "upper": l.upper,
                       "velocity": l.velocity, "effort": l.effort,
                       "acceleration": l.acceleration, "jerk": l.jerk})
            })
            .collect();
        emit(
            &json!({"robot": b.name, "description": b.description, "dof": m.dof(),
                     "base": m.base, "flange": m.tip, "joints": joints}),
        )?;
    }
    Ok(Outcome::Ok)
}

fn check_q(model: &RobotModel, q: &[f64]) -> Result<(), CliError> {
    if q.len() != model.dof() {
        return Err(CliError::BadInput(format!(
            "expected {} joint values ({}), got {}",
            model.dof(),
            model.joint_names.join(", "),
            q.len()
        )));
    }
    Ok(())
}

fn pose_json(p: &Pose) -> (serde_json::Value, serde_json::Value) {
    let t = p.translation.vector;
    (json!([t.x, t.y, t.z]), json!(quat_to_xyzw(&p.rotation)))
}

pub fn fk(a: &FkArgs) -> Result<Outcome, CliError> {
    let loaded = a.robot.load()?;
    let model = &loaded.model;
    let configs = match (&a.q, &a.q_file) {
        (Some(q), _) => vec![(None, parse_floats("--q", q)?)],
        (None, Some(path)) => parse_batch(path, |l| {
            let q = parse_floats("configuration", l)?;
            check_q(model, &q)?;
            Ok(q)
        })?
        .into_iter()
        .map(|(line, q)| (Some(line), q))
        .collect(),
        (None, None) => return Err(CliError::BadInput("give --q or --q-file".into())),
    };
    let mut data = Data::new(model);
    let tip_name = match loaded.report_link {
        Some(i) => model.links[i].name.clone(),
        None if a.robot.tcp.is_some() => "tcp".to_string(),
        None => model.tip.clone(),
    };
    for (index, (line, q)) in configs.iter().enumerate() {
        check_q(model, q)?;
        if let Some((i, v)) = model.first_limit_violation(q) {
            eprintln!(
                "warning: joint '{}' = {v} is outside its limits [{}, {}]",
                model.joint_names[i], model.limits[i].lower, model.limits[i].upper
            );
        }
        jacobian(model, &mut data, q)?;
        let (pose, jac) = match loaded.report_link {
            Some(i) => (
                base_T_link_at(model, &data, i),
                link_jacobian_at(model, &data, i),
            ),
            None => (data.base_T_tcp(), data.jacobian_matrix()),
        };
        let rows: Vec<Vec<f64>> = (0..6)
            .map(|r| jac.row(r).iter().copied().collect())
            .collect();
        let (position, quaternion) = pose_json(&pose);
        emit(&json!({"index": index, "line": line,
                     "robot": model.name, "base": model.base, "tip": tip_name, "q": q,
                     "within_limits": model.within_limits(q),
                     "position": position, "quaternion_xyzw": quaternion, "jacobian": rows}))?;
    }
    Ok(Outcome::Ok)
}

pub fn ik(a: &IkArgs) -> Result<Outcome, CliError> {
    let robot = a.robot.load_for_ik()?;
    let (model, chain) = (&robot.model, &robot.chain);
    let parse_target = |text: &str| -> Result<Pose, CliError> {
        Ok(pose_from_xyz_xyzw(
            "target",
            &parse_floats("target", text)?,
        )?)
    };
    let targets: Vec<(Option<usize>, Pose)> = match (&a.target, &a.target_file) {
        (Some(t), _) => vec![(None, parse_target(t)?)],
        (None, Some(path)) => parse_batch(path, parse_target)?
            .into_iter()
            .map(|(line, p)| (Some(line), p))
            .collect(),
        (None, None) => return Err(CliError::BadInput("give --target or --target-file".into())),
    };
    // The seed is a configuration of the whole robot, as for fk --tip.
    let seed = match &a.seed {
        Some(s) => {
            let q = parse_floats("--seed", s)?;
            check_q(model, &q)?;
            if let Some((i, v)) = model.first_limit_violation(&q) {
                eprintln!(
                    "warning: seed joint '{}' = {v} is outside its limits; it is clamped into them",
                    model.joint_names[i]
                );
            }
            q
        }
        None => model.mid_configuration(),
    };
    let k = chain.dof();
    let tip_name = match robot.tip_link {
        Some(i) => model.links[i].name.clone(),
        None if a.robot.tcp.is_some() => "tcp".to_string(),
        None => model.tip.clone(),
    };
    let settings = IkSettings::default();
    let mut ws = Workspace::new(chain);
    let mut data = Data::new(model);
    let mut all_ok = true;
    let pb = progress(targets.len(), "ik");
    for (index, (line, target)) in targets.iter().enumerate() {
        let t0 = Instant::now();
        let r = solve_ik(chain, &mut ws, target, &seed[..k], &settings)?;
        let time_us = t0.elapsed().as_secs_f64() * 1e6;
        // The whole configuration: the solved chain, then the seed (clamped, as the warning
        // says) for the joints past the tip, which do not move it.
        let mut q = r.q.clone();
        q.extend(
            seed[k..]
                .iter()
                .zip(&model.limits[k..])
                .map(|(v, l)| v.clamp(l.lower, l.upper)),
        );
        // Report the reached pose from an independent FK of the returned q on the whole robot.
        let reached = match robot.tip_link {
            Some(i) => {
                jacobian(model, &mut data, &q)?;
                base_T_link_at(model, &data, i)
            }
            None => forward_kinematics(model, &mut data, &q)?.to_pose(),
        };
        let (position, quaternion) = pose_json(&reached);
        all_ok &= r.success();
        emit(&json!({"index": index, "line": line, "tip": tip_name,
                     "success": r.success(), "status": r.status, "q": q,
                     "position_error_m": r.position_error_m,
                     "orientation_error_rad": r.orientation_error_rad,
                     "iterations": r.iterations, "restarts": r.restarts, "time_us": time_us,
                     "reached": {"position": position, "quaternion_xyzw": quaternion}}))?;
        pb.inc(1);
    }
    pb.finish_and_clear();
    if !all_ok {
        eprintln!("ik: not every target converged");
    }
    Ok(if all_ok { Outcome::Ok } else { Outcome::Failed })
}
