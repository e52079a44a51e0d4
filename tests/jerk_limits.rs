//! Jerk limits (the Panda's, from robots/limits.toml) are checked on every sample of a plan,
//! a phase whose jerk is over them is slowed and re-tracked, plan.json reports the peak use, and
//! `check-motion` checks jerk on a trajectory file. Every jerk here is computed in the test from
//! the samples' times and commanded velocities: the second difference of the velocity held over
//! each sample, the arm at rest before the first and stopped after the last.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use pickcell::kinematics::{forward_kinematics, Data};
use pickcell::model::RobotModel;
use pickcell::spatial::Pose;
use pickcell::trajectory::{
    plan_grasp, plan_joint_move, AfterLift, CartesianLimits, JointMoveSettings, Phase,
    PlanSettings, Trajectory,
};
use std::path::Path;

const PANDA_VIEW: [f64; 7] = [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785];

fn fk(m: &RobotModel, q: &[f64]) -> Pose {
    forward_kinematics(m, &mut Data::new(m), q)
        .unwrap()
        .to_pose()
}

/// Per joint, the jerk of every sample and of the stop after the last (two more values), from
/// t and qdot only (`period`: the sample period, used only when there is a single sample).
fn jerk_of(t: &[f64], qdot: &[f64], n: usize, joint: usize, period: f64) -> Vec<(f64, f64)> {
    let len = t.len();
    let h = |k: usize| {
        if len < 2 {
            period
        } else if k == 0 {
            t[1] - t[0]
        } else if k < len {
            t[k] - t[k - 1]
        } else {
            t[len - 1] - t[len - 2]
        }
    };
    let v = |k: isize| {
        if k < 0 || k as usize >= len {
            0.0
        } else {
            qdot[k as usize * n + joint]
        }
    };
    let mut out = Vec::new();
    let (mut a_prev, mut time) = (0.0, t[0]);
    for k in 0..len + 2 {
        let hk = h(k.min(len));
        time = t.get(k).copied().unwrap_or(time + hk);
        let a = if k <= len {
            (v(k as isize) - v(k as isize - 1)) / hk
        } else {
            0.0
        };
        out.push((time, (a - a_prev) / hk));
        a_prev = a;
    }
    out
}

/// The largest |jerk| / limit over all joints with a limit: (ratio, joint, time).
fn worst_jerk(m: &RobotModel, s: &Trajectory) -> (f64, usize, f64) {
    let n = m.dof();
    let mut worst = (0.0, 0, 0.0);
    for (i, l) in m.limits.iter().enumerate() {
        let Some(lim) = l.jerk else { continue };
        for (t, j) in jerk_of(&s.t, &s.qdot, n, i, s.dt) {
            if j.abs() / lim > worst.0 {
                worst = (j.abs() / lim, i, t);
            }
        }
    }
    worst
}

fn max_abs_jerk(m: &RobotModel, s: &Trajectory, joint: usize) -> f64 {
    jerk_of(&s.t, &s.qdot, m.dof(), joint, s.dt)
        .iter()
        .fold(0.0f64, |a, (_, j)| a.max(j.abs()))
}

/// A grasp to the side of the Panda's view pose with a fast near segment, ending at the lift.
fn fast_near_grasp(m: &RobotModel) -> (Pose, PlanSettings) {
    let view = fk(m, &PANDA_VIEW);
    let grasp = Pose::from_parts(
        Translation3::new(0.45, -0.25, 0.15),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.0) * view.rotation,
    );
    let settings = PlanSettings {
        near: CartesianLimits {
            linear_velocity: 0.5,
            linear_acceleration: 5.0,
            angular_velocity: 3.0,
            angular_acceleration: 20.0,
        },
        ..PlanSettings::default()
    };
    (grasp, settings)
}

#[test]
fn a_panda_plan_over_a_jerk_limit_is_slowed_until_every_sample_is_within_it() {
    // Joint 7 with a stricter jerk limit (a cell can give one with robot.joint_limits): this
    // grasp's motion, timed for the velocity and acceleration limits only, needs more.
    let mut model = RobotModel::builtin("panda").unwrap();
    let j7 = 6;
    let strict = 20.0;
    model.limits[j7].jerk = None;
    let (grasp, settings) = fast_near_grasp(&model);
    let free = plan_grasp(&model, &PANDA_VIEW, &grasp, &AfterLift::Stop, &settings).unwrap();
    assert!(free.is_ok(), "{}", free.result.status.describe());
    let unslowed = max_abs_jerk(&model, &free.result.samples, j7);
    assert!(
        unslowed > 1.5 * strict,
        "the motion without the limit needs only {unslowed:.1} rad/s^3 on joint 7"
    );

    model.limits[j7].jerk = Some(strict);
    let plan = plan_grasp(&model, &PANDA_VIEW, &grasp, &AfterLift::Stop, &settings).unwrap();
    assert!(plan.is_ok(), "{}", plan.result.status.describe());
    let s = &plan.result.samples;
    let (ratio, joint, t) = worst_jerk(&model, s);
    assert!(
        ratio <= 1.0 + 1e-9,
        "joint {} at t = {t:.3} s uses {ratio:.3} of its jerk limit",
        joint + 1
    );
    // It was slowed for it: longer than the plan without the limit, and re-tracked.
    let duration = |p: &pickcell::trajectory::GraspPlan| *p.result.samples.t.last().unwrap();
    assert!(
        duration(&plan) > duration(&free) * 1.05,
        "{} s against {} s without the jerk limit",
        duration(&plan),
        duration(&free)
    );
    let scale = |p: &pickcell::trajectory::GraspPlan| -> Vec<f64> {
        p.result
            .summary
            .time_scale
            .iter()
            .map(|s| s.factor)
            .collect()
    };
    assert!(
        scale(&plan)
            .iter()
            .zip(scale(&free))
            .any(|(a, b)| *a > b * 1.05),
        "no phase slower than without the limit: {:?} vs {:?}",
        scale(&plan),
        scale(&free)
    );
    // The summary's peak jerk use is what the samples show.
    let summary = serde_json::to_value(&plan.result.summary).unwrap();
    let peak = summary["peak_jerk"]["ratio"].as_f64().unwrap_or(f64::NAN);
    assert!(
        (peak - ratio).abs() <= 1e-9 * ratio.max(1.0),
        "{peak} vs {ratio}"
    );
    eprintln!(
        "joint 7 jerk {unslowed:.1} rad/s^3 unslowed; limit {strict}: slowed from {:.3} s to {:.3} s (phase scales {:?} against {:?}), peak use {ratio:.3}",
        duration(&free),
        duration(&plan),
        scale(&plan),
        scale(&free)
    );
}

#[test]
fn a_too_fast_panda_move_is_refused_for_jerk_keeping_only_samples_within_it() {
    // A 2 mm move in a few tens of milliseconds, with the Panda's own limits: at 1 kHz the first
    // samples already ask for more jerk than the joints allow.
    let model = RobotModel::builtin("panda").unwrap();
    let view = fk(&model, &PANDA_VIEW);
    let d = 0.002;
    let fast = CartesianLimits {
        linear_velocity: 1.0,
        linear_acceleration: 50.0,
        angular_velocity: 3.0,
        angular_acceleration: 30.0,
    };
    let settings = PlanSettings {
        far: fast,
        near: fast,
        approach_distance: d,
        lift_distance: d,
        max_time_scaling_iterations: 0,
        ..PlanSettings::default()
    };
    let grasp = Pose::from_parts(
        Translation3::from(view.translation.vector + Vector3::new(0.0, 0.0, -2.0 * d)),
        view.rotation,
    );
    let once = plan_grasp(
        &model,
        &PANDA_VIEW,
        &grasp,
        &AfterLift::ToView(view),
        &settings,
    )
    .unwrap();
    let status = serde_json::to_value(&once.result.status).unwrap();
    assert_eq!(status["status"], "limit_violation", "{status}");
    assert_eq!(status["kind"], "jerk", "{status}");
    assert_eq!(status["phase"], "view_to_approach", "{status}");
    // What the failed run kept is within the limit (the stop after it is not part of a failed
    // run, so only the samples count here).
    let s = &once.result.samples;
    for (i, l) in model.limits.iter().enumerate() {
        let lim = l.jerk.unwrap();
        let js = jerk_of(&s.t, &s.qdot, model.dof(), i, s.dt);
        for (t, j) in &js[..s.len().min(js.len())] {
            assert!(
                j.abs() <= lim,
                "joint {} keeps {j:.1} rad/s^3 at t = {t:.3}",
                i + 1
            );
        }
    }
    // With time scaling the same motion plans, every sample (and the stop) within the limits.
    let scaled = PlanSettings {
        max_time_scaling_iterations: 6,
        ..settings
    };
    let plan = plan_grasp(
        &model,
        &PANDA_VIEW,
        &grasp,
        &AfterLift::ToView(view),
        &scaled,
    )
    .unwrap();
    assert!(plan.is_ok(), "{}", plan.result.status.describe());
    let (ratio, joint, t) = worst_jerk(&model, &plan.result.samples);
    assert!(ratio <= 1.0 + 1e-9, "joint {} at {t}: {ratio}", joint + 1);
}

#[test]
fn a_joint_move_keeps_a_jerk_limit() {
    // Joint moves are timed from the velocity and acceleration limits; a jerk limit below what
    // that timing needs must lengthen the move.
    let mut model = RobotModel::builtin("panda").unwrap();
    let q0 = PANDA_VIEW.to_vec();
    let mut q1 = q0.clone();
    q1[0] += 1.0;
    let s = JointMoveSettings::default();
    for l in &mut model.limits {
        l.jerk = None;
    }
    let free = plan_joint_move(&model, &q0, &q1, Phase::ToPlace, &s).unwrap();
    let unslowed = max_abs_jerk(&model, &free, 0);
    let strict = unslowed / 3.0;
    model.limits[0].jerk = Some(strict);
    let traj = plan_joint_move(&model, &q0, &q1, Phase::ToPlace, &s).unwrap();
    let worst = max_abs_jerk(&model, &traj, 0);
    assert!(
        worst <= strict * (1.0 + 1e-6),
        "joint 1: {worst:.3} rad/s^3 against {strict:.3} (unslowed {unslowed:.3})"
    );
    assert!(traj.len() > free.len());
}

fn pickcell(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

/// The Panda's jerk limits read from robots/limits.toml by the test itself.
fn panda_jerk_limits() -> Vec<(String, f64)> {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/limits.toml"))
            .unwrap();
    let doc: toml::Table = text.parse().unwrap();
    let joints = doc["panda"]["joints"].as_table().unwrap();
    let mut out: Vec<(String, f64)> = joints
        .iter()
        .map(|(n, v)| (n.clone(), v["jerk"].as_float().unwrap()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    fn read(path: &Path) -> Csv {
        let text = std::fs::read_to_string(path).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect();
        Csv { header, rows }
    }

    fn column(&self, name: &str) -> Vec<f64> {
        let c = self.header.iter().position(|h| h == name).unwrap();
        self.rows.iter().map(|r| r[c].parse().unwrap()).collect()
    }

    fn write(&self, path: &Path) {
        let mut text = self.header.join(",");
        text.push('\n');
        for r in &self.rows {
            text.push_str(&r.join(","));
            text.push('\n');
        }
        std::fs::write(path, text).unwrap();
    }
}

#[test]
fn plan_json_reports_the_jerk_limits_and_their_peak_use_and_check_motion_checks_jerk() {
    let out = std::env::temp_dir().join(format!("pickcell_jerk_{}", std::process::id()));
    let out_s = out.to_str().unwrap();
    let (code, _, err) = pickcell(&[
        "plan",
        "--cell",
        "panda_auto_parts",
        "--perception",
        "tests/data/perception/panda_auto_parts_readme.json",
        "--out",
        out_s,
        "--no-plots",
    ]);
    assert_eq!(code, 0, "{err}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).unwrap()).unwrap();
    let plan = &doc["plan"];
    // The limits checked are the side file's.
    let mut used: Vec<(String, f64)> = plan["limits"]["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| {
            (
                j["name"].as_str().unwrap().to_string(),
                j["jerk"].as_f64().unwrap(),
            )
        })
        .collect();
    used.sort_by(|a, b| a.0.cmp(&b.0));
    assert_eq!(used, panda_jerk_limits());
    // The peak use agrees with the jerk of trajectory.csv.
    let csv = Csv::read(&out.join("trajectory.csv"));
    let t = csv.column("t");
    let n = 7;
    let mut qdot = vec![0.0; t.len() * n];
    for i in 0..n {
        for (k, v) in csv.column(&format!("qd{}", i + 1)).into_iter().enumerate() {
            qdot[k * n + i] = v;
        }
    }
    let limits = panda_jerk_limits();
    let names: Vec<String> = (1..=n).map(|i| format!("panda_joint{i}")).collect();
    let mut worst = (0.0f64, String::new());
    for (i, name) in names.iter().enumerate() {
        let lim = limits.iter().find(|(j, _)| j == name).unwrap().1;
        for (_, j) in jerk_of(&t, &qdot, n, i, f64::NAN) {
            if j.abs() / lim > worst.0 {
                worst = (j.abs() / lim, name.clone());
            }
        }
    }
    let peak = &plan["tracking"]["peak_jerk"];
    let ratio = peak["ratio"].as_f64().unwrap();
    assert!(
        (ratio - worst.0).abs() <= 1e-6 * worst.0,
        "{peak} vs {worst:?}"
    );
    assert_eq!(peak["joint"], worst.1.as_str());
    assert!(ratio < 1.0);

    // check-motion passes the plan's own trajectory, jerk included.
    let traj = out.join("trajectory.csv");
    let (code, stdout, err) = pickcell(&[
        "check-motion",
        "--cell",
        "panda_auto_parts",
        "--trajectory",
        traj.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["within_limits"], true);

    // A kink in one commanded velocity: joint 2 speeds up by 4 mrad/s for one sample mid-way.
    // Its acceleration changes by 4 rad/s^2 (within 7.5 rad/s^2 with what it had), its jerk by
    // 4000 rad/s^3, over the joint's 3750.
    let mut kinked = Csv::read(&traj);
    let c = kinked.header.iter().position(|h| h == "qd2").unwrap();
    let k = kinked.rows.len() / 2;
    let v0: f64 = kinked.rows[k][c].parse().unwrap();
    kinked.rows[k][c] = format!("{}", v0 + 0.004);
    let bad = out.join("kinked.csv");
    kinked.write(&bad);
    let (code, stdout, err) = pickcell(&[
        "check-motion",
        "--cell",
        "panda_auto_parts",
        "--trajectory",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(
        v["clear"], true,
        "the kink moves the arm by micrometres only"
    );
    assert_eq!(v["within_limits"], false);
    let kinds = v["limits"]["kinds"].as_array().unwrap();
    let of = |kind: &str| kinds.iter().find(|x| x["kind"] == kind).unwrap();
    assert_eq!(of("acceleration")["violations"], 0);
    assert_eq!(of("jerk")["first"]["joint"], "panda_joint2");
    assert!(err.contains("jerk limit"), "{err}");
    std::fs::remove_dir_all(&out).ok();
}
