//! FK, Jacobian, CLIK step and IK on the compiled chain, against the same operations done with
//! the `k` crate on the same URDF in the same run. `cargo bench --bench kinematics`.
//! Before the criterion groups it runs the IK sweep of the target (10 000 random
//! reachable targets per robot from the mid-range seed) and prints success rate and latency
//! percentiles, then the best-of-batches times of ours against k (steadier under load than the
//! criterion means).

use criterion::{criterion_group, criterion_main, Criterion};
use k::nalgebra as na30;
use pickcell::ik::{clik_step, solve_ik, ClikSettings, IkSettings, Target, Workspace};
use pickcell::kinematics::{forward_kinematics, jacobian, Data};
use pickcell::model::{RobotModel, BUILTIN_ROBOTS};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Instant;

fn random_q(model: &RobotModel, rng: &mut ChaCha8Rng) -> Vec<f64> {
    model
        .limits
        .iter()
        .map(|l| rng.random_range(l.lower..=l.upper))
        .collect()
}

struct KArm {
    arm: k::SerialChain<f64>,
}

impl KArm {
    fn new(urdf: &str, base: &str, tip: &str) -> KArm {
        let robot = urdf_rs::read_from_string(urdf).expect("built-in URDF parses");
        let tree = k::Chain::<f64>::from(&robot);
        let tip_node = tree.find_link(tip).expect("tip link").clone();
        let base_node = tree.find_link(base).expect("base link").clone();
        let arm = k::SerialChain::from_end_to_root(&tip_node, &base_node);
        KArm { arm }
    }
}

/// The baseline CLIK step with k: FK + Jacobian + damped solve + quaternion error.
fn k_clik_step(karm: &KArm, q: &[f64], target: &na30::Isometry3<f64>, qdot: &mut [f64]) {
    karm.arm.set_joint_positions_unchecked(q);
    let tcp = karm
        .arm
        .update_transforms()
        .last()
        .copied()
        .unwrap_or_else(na30::Isometry3::identity);
    let j = k::jacobian(&karm.arm);
    let e_p = target.translation.vector - tcp.translation.vector;
    let (ce, cd) = (tcp.rotation, target.rotation);
    let (eta_e, eps_e) = (ce.w, ce.imag());
    let (mut eta_d, mut eps_d) = (cd.w, cd.imag());
    if eta_e * eta_d + eps_e.dot(&eps_d) < 0.0 {
        eta_d = -eta_d;
        eps_d = -eps_d;
    }
    let e_o = eps_d * eta_e - eps_e * eta_d - eps_d.cross(&eps_e);
    let b = na30::DVector::from_column_slice(&[
        100.0 * e_p.x,
        100.0 * e_p.y,
        100.0 * e_p.z,
        100.0 * e_o.x,
        100.0 * e_o.y,
        100.0 * e_o.z,
    ]);
    let a = &j * j.transpose() + na30::DMatrix::identity(6, 6) * 1e-12;
    if let Some(ch) = a.cholesky() {
        let y = ch.solve(&b);
        let out = j.transpose() * y;
        qdot.copy_from_slice(out.as_slice());
    }
}

fn ik_sweep() {
    println!("IK sweep: 10000 targets per robot = FK of uniform random q in the limits, seed = mid-range");
    for b in &BUILTIN_ROBOTS {
        let model = b.load().expect("built-in loads");
        let mut data = Data::new(&model);
        let mut ws = Workspace::new(&model);
        let settings = IkSettings::default();
        let mut rng = ChaCha8Rng::seed_from_u64(2024);
        let seed = model.mid_configuration();
        let n = 10_000;
        let mut times = Vec::with_capacity(n);
        let mut ok = 0;
        for _ in 0..n {
            let q = random_q(&model, &mut rng);
            let target = forward_kinematics(&model, &mut data, &q)
                .expect("dof")
                .to_pose();
            let t0 = Instant::now();
            let r = solve_ik(&model, &mut ws, &target, &seed, &settings).expect("valid input");
            times.push(t0.elapsed().as_secs_f64() * 1e6);
            // Success is judged on an independent FK of the returned q.
            let reached = forward_kinematics(&model, &mut data, &r.q)
                .expect("dof")
                .to_pose();
            let ep = (reached.translation.vector - target.translation.vector).norm();
            let eo = reached.rotation.angle_to(&target.rotation);
            if r.success() && ep < 1e-6 && eo < 1e-6 && model.within_limits(&r.q) {
                ok += 1;
            }
        }
        times.sort_by(|a, b| a.total_cmp(b));
        println!(
            "  {:8} success {:.2} % ({ok}/{n}), median {:.1} us, p90 {:.1} us, p99 {:.1} us, max {:.0} us",
            b.name,
            100.0 * ok as f64 / n as f64,
            times[n / 2],
            times[n * 9 / 10],
            times[n * 99 / 100],
            times[n - 1]
        );
    }
}

/// Best of `BATCHES` timed batches of `CALLS` calls, in ns per call. Another process taking
/// the core only lengthens some batches, so the minimum moves much less with machine load than
/// criterion's mean does.
fn best_ns(mut op: impl FnMut(usize)) -> f64 {
    const BATCHES: usize = 200;
    const CALLS: usize = 500;
    let mut best = f64::INFINITY;
    for _ in 0..BATCHES {
        let t0 = Instant::now();
        for i in 0..CALLS {
            op(i);
        }
        best = best.min(t0.elapsed().as_secs_f64() * 1e9 / CALLS as f64);
    }
    best
}

/// Ours against k with `best_ns`, printed before the criterion groups.
fn best_of_batches() {
    println!("best of 200 batches x 500 calls, ns per call (ours / k = ratio):");
    for b in &BUILTIN_ROBOTS {
        let model = b.load().expect("built-in loads");
        let karm = KArm::new(b.urdf, b.base, b.flange);
        let mut data = Data::new(&model);
        let mut ws = Workspace::new(&model);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let qs: Vec<Vec<f64>> = (0..64).map(|_| random_q(&model, &mut rng)).collect();
        let targets: Vec<_> = qs
            .iter()
            .map(|q| {
                let dq: Vec<f64> = q.iter().map(|v| v + 0.01).collect();
                forward_kinematics(&model, &mut data, &dq)
                    .expect("dof")
                    .to_pose()
            })
            .collect();
        let k_targets: Vec<_> = targets.iter().map(to_k_pose).collect();
        let settings = ClikSettings::default();
        let mut qdot = vec![0.0; model.dof()];
        let n = qs.len();
        let fk = best_ns(|i| {
            black_box(
                forward_kinematics(&model, &mut data, black_box(&qs[i % n]))
                    .map(|r| r.t.x)
                    .ok(),
            );
        });
        let k_fk = best_ns(|i| {
            karm.arm
                .set_joint_positions_unchecked(black_box(&qs[i % n]));
            black_box(karm.arm.end_transform());
        });
        let jac = best_ns(|i| {
            black_box(jacobian(&model, &mut data, black_box(&qs[i % n])).ok());
            black_box(data.jacobian_columns()[0][0]);
        });
        let k_jac = best_ns(|i| {
            karm.arm
                .set_joint_positions_unchecked(black_box(&qs[i % n]));
            karm.arm.update_transforms();
            black_box(k::jacobian(&karm.arm));
        });
        let clik = best_ns(|i| {
            let t = Target::pose(&targets[i % n]);
            black_box(
                clik_step(
                    &model,
                    &mut ws,
                    black_box(&qs[i % n]),
                    &t,
                    &settings,
                    &mut qdot,
                )
                .ok(),
            );
        });
        let k_clik = best_ns(|i| {
            k_clik_step(&karm, black_box(&qs[i % n]), &k_targets[i % n], &mut qdot);
            black_box(qdot[0]);
        });
        println!(
            "  {:8} fk {fk:.1} / {k_fk:.1} = {:.3}, jacobian {jac:.1} / {k_jac:.1} = {:.3}, clik_step {clik:.1} / {k_clik:.1} = {:.3}",
            b.name,
            fk / k_fk,
            jac / k_jac,
            clik / k_clik
        );
    }
}

fn to_k_pose(p: &pickcell::spatial::Pose) -> na30::Isometry3<f64> {
    let t = p.translation.vector;
    let r = p.rotation;
    na30::Isometry3::from_parts(
        na30::Translation3::new(t.x, t.y, t.z),
        na30::UnitQuaternion::new_normalize(na30::Quaternion::new(r.w, r.i, r.j, r.k)),
    )
}

fn benches(c: &mut Criterion) {
    ik_sweep();
    best_of_batches();
    for b in &BUILTIN_ROBOTS {
        let model = b.load().expect("built-in loads");
        let karm = KArm::new(b.urdf, b.base, b.flange);
        let mut data = Data::new(&model);
        let mut ws = Workspace::new(&model);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let qs: Vec<Vec<f64>> = (0..64).map(|_| random_q(&model, &mut rng)).collect();
        let targets: Vec<_> = qs
            .iter()
            .map(|q| {
                let dq: Vec<f64> = q.iter().map(|v| v + 0.01).collect();
                forward_kinematics(&model, &mut data, &dq)
                    .expect("dof")
                    .to_pose()
            })
            .collect();
        let k_targets: Vec<na30::Isometry3<f64>> = targets.iter().map(to_k_pose).collect();
        let mut g = c.benchmark_group(b.name);
        let mut i = 0usize;
        g.bench_function("fk", |bn| {
            bn.iter(|| {
                i = (i + 1) % qs.len();
                black_box(
                    forward_kinematics(&model, &mut data, black_box(&qs[i]))
                        .map(|r| r.t.x)
                        .ok(),
                );
            })
        });
        g.bench_function("k_fk", |bn| {
            bn.iter(|| {
                i = (i + 1) % qs.len();
                karm.arm.set_joint_positions_unchecked(black_box(&qs[i]));
                black_box(karm.arm.end_transform());
            })
        });
        g.bench_function("jacobian", |bn| {
            bn.iter(|| {
                i = (i + 1) % qs.len();
                black_box(jacobian(&model, &mut data, black_box(&qs[i])).ok());
                black_box(data.jacobian_columns()[0][0]);
            })
        });
        g.bench_function("k_jacobian", |bn| {
            bn.iter(|| {
                i = (i + 1) % qs.len();
                karm.arm.set_joint_positions_unchecked(black_box(&qs[i]));
                karm.arm.update_transforms();
                black_box(k::jacobian(&karm.arm));
            })
        });
        let settings = ClikSettings::default();
        let mut qdot = vec![0.0; model.dof()];
        g.bench_function("clik_step", |bn| {
            bn.iter(|| {
                i = (i + 1) % qs.len();
                let t = Target::pose(&targets[i]);
                black_box(
                    clik_step(&model, &mut ws, black_box(&qs[i]), &t, &settings, &mut qdot).ok(),
                );
            })
        });
        g.bench_function("k_clik_step", |bn| {
            bn.iter(|| {
                i = (i + 1) % qs.len();
                k_clik_step(&karm, black_box(&qs[i]), &k_targets[i], &mut qdot);
                black_box(qdot[0]);
            })
        });
        let ik_settings = IkSettings::default();
        let seed = model.mid_configuration();
        let ik_targets: Vec<_> = qs
            .iter()
            .map(|q| {
                forward_kinematics(&model, &mut data, q)
                    .expect("dof")
                    .to_pose()
            })
            .collect();
        g.bench_function("ik_solve", |bn| {
            bn.iter(|| {
                i = (i + 1) % ik_targets.len();
                black_box(solve_ik(&model, &mut ws, &ik_targets[i], &seed, &ik_settings).ok());
            })
        });
        g.finish();
    }
}

criterion_group! {
    name = kinematics;
    config = Criterion::default().sample_size(50).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(kinematics);
