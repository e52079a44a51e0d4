//! `pickcell check-motion`: the collision and joint-limit checks of `plan` on an existing
//! trajectory.csv.

use super::perception::load_cell;
use super::{emit, CliError, Outcome};
use crate::cell::{check_motion, collision_scene};
use crate::trajectory::{check_joint_limits, Phase, Trajectory};
use clap::Args;
use serde_json::json;

#[derive(Debug, Args)]
pub struct CheckMotionArgs {
    /// A cell config file or a built-in cell name.
    #[arg(long, default_value = crate::cell::DEFAULT_CELL)]
    pub cell: String,
    /// A trajectory in the format `pickcell plan` writes
    /// (`t,q1..qn,qd1..qdn,x,y,z,qx,qy,qz,qw,phase`).
    #[arg(long)]
    pub trajectory: String,
}

const PHASES: [Phase; 6] = [
    Phase::ViewToApproach,
    Phase::ApproachToGrasp,
    Phase::Lift,
    Phase::ToPlace,
    Phase::ToView,
    Phase::ReviewArc,
];

/// Reads t, q, qdot and phase of every row; every malformed row is reported (up to 20) at once.
fn read_trajectory(path: &str, dof: usize) -> Result<Trajectory, CliError> {
    let text = std::fs::read_to_string(path).map_err(|source| CliError::Io {
        path: path.to_string(),
        source,
    })?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let mut expected = vec!["t".to_string()];
    expected.extend((1..=dof).map(|i| format!("q{i}")));
    expected.extend((1..=dof).map(|i| format!("qd{i}")));
    expected.extend(["x", "y", "z", "qx", "qy", "qz", "qw", "phase"].map(String::from));
    if header != expected {
        return Err(CliError::BadInput(format!(
            "{path}: header must be '{}' for this {dof}-joint robot, got '{}'",
            expected.join(","),
            header.join(",")
        )));
    }
    let mut traj = Trajectory {
        dof,
        ..Trajectory::default()
    };
    let mut problems = Vec::new();
    for (i, line) in lines.enumerate() {
        let row = i + 2;
        let cols: Vec<&str> = line.split(',').collect();
        if cols.len() != expected.len() {
            problems.push(format!(
                "{path}:{row}: {} columns, expected {}",
                cols.len(),
                expected.len()
            ));
            continue;
        }
        let mut values = Vec::with_capacity(1 + 2 * dof);
        for (c, s) in cols[..1 + 2 * dof].iter().enumerate() {
            match s.trim().parse::<f64>() {
                Ok(v) if v.is_finite() => values.push(v),
                _ => problems.push(format!(
                    "{path}:{row}: column '{}' is not a finite number ('{s}')",
                    expected[c]
                )),
            }
        }
        let phase = PHASES
            .iter()
            .find(|p| p.name() == cols[cols.len() - 1].trim());
        if phase.is_none() {
            problems.push(format!(
                "{path}:{row}: unknown phase '{}'",
                cols[cols.len() - 1]
            ));
        }
        if values.len() == 1 + 2 * dof {
            if let Some(&prev) = traj.t.last() {
                if values[0] <= prev {
                    problems.push(format!(
                        "{path}:{row}: time {} does not increase",
                        values[0]
                    ));
                }
            }
            if let Some(p) = phase {
                traj.t.push(values[0]);
                traj.q.extend_from_slice(&values[1..1 + dof]);
                traj.qdot.extend_from_slice(&values[1 + dof..]);
                traj.phase.push(*p);
            }
        }
        if problems.len() >= 20 {
            problems.push("(further rows not checked)".into());
            break;
        }
    }
    if !problems.is_empty() {
        return Err(CliError::BadInput(problems.join("\n")));
    }
    if traj.t.is_empty() {
        return Err(CliError::BadInput(format!("{path}: no samples")));
    }
    Ok(traj)
}

pub fn check_motion_cmd(a: &CheckMotionArgs) -> Result<Outcome, CliError> {
    let cell = load_cell(&a.cell)?;
    let traj = read_trajectory(&a.trajectory, cell.robot.dof())?;
    let scene = collision_scene(&cell).map_err(|e| CliError::BadInput(e.to_string()))?;
    let report =
        check_motion(&cell, &scene, &traj, None).map_err(|e| CliError::BadInput(e.to_string()))?;
    let limits = check_joint_limits(&cell.robot, &traj.t, &traj.q, &traj.qdot)
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    let first = report
        .runs
        .iter()
        .filter_map(|r| r.report.first_collision.as_ref())
        .min_by(|x, y| x.time.total_cmp(&y.time));
    emit(&json!({
        "cell": cell.config.name,
        "trajectory": a.trajectory,
        "samples": traj.t.len(),
        "clear": report.clear,
        "first_collision": first,
        "within_limits": limits.within_limits,
        "limits": limits,
        "report": report,
    }))?;
    let mut failed = false;
    if let Some(e) = first {
        eprintln!(
            "check-motion: collision at t = {:.3} s between {} and {}",
            e.time, e.pair.a, e.pair.b
        );
        failed = true;
    }
    for k in &limits.kinds {
        if let Some(b) = &k.first {
            eprintln!(
                "check-motion: joint '{}' breaks its {} limit at t = {:.3} s ({:.4} against {:.4}; {} samples outside)",
                b.joint,
                k.kind.name(),
                b.t,
                b.value,
                b.limit,
                k.violations
            );
            failed = true;
        }
    }
    for u in &limits.unchecked {
        eprintln!("check-motion: not checked: {u}");
    }
    if failed {
        return Ok(Outcome::Failed);
    }
    eprintln!(
        "check-motion: clear and within the joint limits ({} samples)",
        traj.t.len()
    );
    Ok(Outcome::Ok)
}
