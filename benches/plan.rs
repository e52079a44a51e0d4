//! A full grasp plan for the Panda: view → approach → grasp → lift (Eq. 4 path, quintic time
//! laws, CLIK at 1 kHz with every sample checked). `cargo bench --bench plan`.
//! Before the criterion groups it prints the motion (duration, samples, status) so the number
//! can be read against the ~3 s of motion it covers.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use pickcell::ik::{clik_step, solve_ik, IkSettings, Target, Workspace};
use pickcell::kinematics::{forward_kinematics, Data};
use pickcell::model::RobotModel;
use pickcell::spatial::Pose;
use pickcell::trajectory::{plan_grasp, AfterLift, CartesianPath, GraspPath, PlanSettings};
use std::hint::black_box;

/// The view configuration of the tests (camera looking straight down, ~0.5 m above the table).
const PANDA_VIEW: [f64; 7] = [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785];

fn scenario() -> (RobotModel, Vec<f64>, Pose, PlanSettings) {
    let model = RobotModel::builtin("panda").expect("built-in loads");
    let q0 = PANDA_VIEW.to_vec();
    // A grasp 0.33 m below and in front of the view; the view orientation turned 0.6 rad about
    // the vertical and tilted 0.18 rad.
    let mut data = Data::new(&model);
    let view = forward_kinematics(&model, &mut data, &q0)
        .expect("dof")
        .to_pose();
    let rot = UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.15, 0.0))
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.6)
        * view.rotation;
    let grasp = Pose::from_parts(Translation3::new(0.50, 0.08, 0.18), rot);
    let settings = PlanSettings {
        lift_distance: 0.06,
        ..PlanSettings::default()
    };
    (model, q0, grasp, settings)
}

fn benches(c: &mut Criterion) {
    let (model, q0, grasp, settings) = scenario();
    let plan = plan_grasp(&model, &q0, &grasp, &AfterLift::Stop, &settings).expect("valid input");
    let s = &plan.result.summary;
    println!(
        "panda grasp plan: {:.3} s of motion ({} samples at {} ms), phases {:?}, status {}, \
         runs {}, max error {:.1e} m / {:.1e} rad",
        plan.path.duration(),
        s.samples,
        settings.dt * 1e3,
        plan.path
            .phases()
            .iter()
            .map(|p| (p.phase.name(), (p.end - p.start)))
            .collect::<Vec<_>>(),
        plan.result.status.describe(),
        s.runs,
        s.max_position_error.value,
        s.max_orientation_error.value
    );
    assert!(
        plan.is_ok(),
        "the benchmark scenario must plan: {}",
        plan.result.status.describe()
    );

    let mut g = c.benchmark_group("plan");
    g.bench_function("panda_grasp_full", |b| {
        b.iter(|| {
            let p = plan_grasp(
                &model,
                black_box(&q0),
                black_box(&grasp),
                &AfterLift::Stop,
                &settings,
            )
            .expect("valid input");
            black_box(p.result.samples.len())
        })
    });
    // The same without the IK reachability check of the waypoints: tracking alone.
    let no_check = PlanSettings {
        check_reachability: false,
        ..settings.clone()
    };
    g.bench_function("panda_grasp_tracking_only", |b| {
        b.iter(|| {
            let p = plan_grasp(
                &model,
                black_box(&q0),
                black_box(&grasp),
                &AfterLift::Stop,
                &no_check,
            )
            .expect("valid input");
            black_box(p.result.samples.len())
        })
    });
    // Path construction and one pass of point_at per tick, without tracking.
    let mut data = Data::new(&model);
    let view = forward_kinematics(&model, &mut data, &q0)
        .expect("dof")
        .to_pose();
    let spec = settings.grasp_path_spec();
    g.bench_function("panda_grasp_path_only", |b| {
        b.iter(|| {
            let path = GraspPath::new(&view, &grasp, &AfterLift::Stop, &spec).expect("valid");
            let n = (path.duration() / settings.dt).round() as usize;
            let mut acc = 0.0;
            for k in 0..=n {
                acc += path.point_at(k as f64 * settings.dt).0.pose.translation.x;
            }
            black_box(acc)
        })
    });
    // The floor: the same ticks with only point_at + clik_step + integration (no checks, no
    // sample storage, no QP).
    let clik = settings.clik.clik_settings();
    let path = GraspPath::new(&view, &grasp, &AfterLift::Stop, &spec).expect("valid");
    let mut ws = Workspace::new(&model);
    g.bench_function("panda_bare_clik_loop", |b| {
        b.iter(|| {
            let n = (path.duration() / settings.dt).round() as usize;
            let mut q = q0.clone();
            let mut qdot = vec![0.0; q.len()];
            for k in 0..=n {
                let (pt, _) = path.point_at(k as f64 * settings.dt);
                let target = Target {
                    position: pt.pose.translation.vector,
                    orientation: pt.pose.rotation,
                    linear_velocity: pt.linear_velocity,
                    angular_velocity: pt.angular_velocity,
                };
                clik_step(&model, &mut ws, &q, &target, &clik, &mut qdot).expect("valid");
                for (v, d) in q.iter_mut().zip(&qdot) {
                    *v += d * settings.dt;
                }
            }
            black_box(q[0])
        })
    });
    // The reachability check alone: position IK for the approach, grasp and lift poses.
    let ik = IkSettings {
        tolerance_position: settings.waypoint_position_tolerance * 0.1,
        tolerance_orientation: settings.waypoint_orientation_tolerance * 0.1,
        ..IkSettings::default()
    };
    let poses = [path.base_T_approach, path.base_T_grasp, path.base_T_lift];
    g.bench_function("panda_waypoint_ik", |b| {
        b.iter(|| {
            let mut seed = q0.clone();
            for p in &poses {
                let r = solve_ik(&model, &mut ws, p, &seed, &ik).expect("valid");
                seed = r.q;
            }
            black_box(seed[0])
        })
    });
    g.finish();
}

criterion_group! {
    name = plan;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(3));
    targets = benches
}
criterion_main!(plan);
