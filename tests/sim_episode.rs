//! Closed-loop episodes: the controller of `cell::controller` against the simulated cell.

use pickcell::cell::{Cell, StopReason};
use pickcell::sim::{run_episode, EpisodeReport, EpisodeSettings};

fn short(seed: u64, objects: usize) -> EpisodeSettings {
    let mut s = EpisodeSettings::new(seed, objects);
    // Short holds keep CI fast; the success-rate runs use the seed's 10 s (benches/README.md).
    s.grasp.hold_time = 1.0;
    s
}

fn check_safe(r: &EpisodeReport) {
    assert_eq!(
        r.collisions, 0,
        "robot–bin contacts: {:?}",
        r.collision_events
    );
    assert_eq!(
        r.limit_violations, 0,
        "limit violations: {:?}",
        r.first_limit_violation
    );
}

fn episode_of(name: &str, seed: u64, objects: usize) -> EpisodeReport {
    let cell = Cell::resolve(name).expect("built-in cell");
    let r = run_episode(&cell, &short(seed, objects)).expect("episode runs");
    eprintln!(
        "{name}: {}/{} placed in {} attempts, {:.1} s simulated, RTF {:.1}, stop {:?}, failures {:?}",
        r.placed, r.objects, r.attempts, r.sim_time, r.real_time_factor, r.stop, r.failures_by_cause
    );
    r
}

#[test]
fn aubo_bobbins_short_episode_picks_and_never_collides() {
    let r = episode_of("aubo_i3_bobbins", 1, 3);
    check_safe(&r);
    assert!(r.placed >= 1, "nothing placed: {r:?}");
    check_stop_matches_truth(&r);
}

#[test]
fn panda_auto_parts_short_episode_picks_and_never_collides() {
    let r = episode_of("panda_auto_parts", 2, 2);
    check_safe(&r);
    check_stop_matches_truth(&r);
    assert!(r.placed >= 1, "nothing placed: {r:?}");
}

#[test]
fn denso_usb_packs_short_episode_picks_and_never_collides() {
    let r = episode_of("denso_vs6556_usb_packs", 3, 3);
    check_safe(&r);
    check_stop_matches_truth(&r);
    assert!(r.placed >= 1, "nothing placed: {r:?}");
}

/// A 40 g bobbin squeezed at 20 N per finger with nothing else touching it must stay put in the
/// fingers through the lift, the transfer and the full 10 s hold. With the solver's 3 PGS
/// iterations during the grasp, seeds 500, 502 and 506 slid 5.4, 8.2 and 10.0 mm and turned up
/// to 11.5°; with the grasp's solver settings (`WorldSettings::grasp_pgs_iterations`), 1.2–1.5
/// mm and at most 0.4°.
#[test]
fn a_gripped_bobbin_does_not_creep_in_the_fingers() {
    let cell = Cell::resolve("aubo_i3_bobbins").expect("built-in cell");
    for seed in [500, 502, 506] {
        let r = run_episode(&cell, &EpisodeSettings::new(seed, 1)).expect("episode runs");
        check_safe(&r);
        assert_eq!(r.placed, 1, "seed {seed}: not placed: {r:?}");
        for t in r.attempts_detail.iter().filter(|t| t.object.is_some()) {
            let (slip, turn) = (
                t.max_slip_mm.unwrap_or(f64::NAN),
                t.max_turn_deg.unwrap_or(f64::NAN),
            );
            eprintln!(
                "seed {seed}, attempt {}: slip {slip:.2} mm, turn {turn:.2}°",
                t.attempt
            );
            assert!(
                slip < 3.0 && turn < 3.0,
                "seed {seed}: the bobbin crept: {t:?}"
            );
        }
    }
}

/// "The bin is empty" must be true when the controller says so.
fn check_stop_matches_truth(r: &EpisodeReport) {
    assert!(r.placed + r.remaining_in_bin <= r.objects);
    if r.stop == StopReason::BinEmpty {
        assert_eq!(
            r.remaining_in_bin, 0,
            "stopped as empty with objects left: {r:?}"
        );
    }
}

#[test]
fn same_seed_same_report() {
    let cell = Cell::resolve("aubo_i3_bobbins").expect("built-in cell");
    let s = short(7, 2);
    let strip = |r: EpisodeReport| {
        let mut v = serde_json::to_value(&r).expect("report serialises");
        for key in [
            "wall_time",
            "setup_wall_time",
            "real_time_factor",
            "compute_time_per_pick",
        ] {
            v.as_object_mut().map(|o| o.remove(key));
        }
        for a in v["attempts_detail"].as_array_mut().into_iter().flatten() {
            a.as_object_mut().map(|o| o.remove("compute_time"));
        }
        v
    };
    let a = strip(run_episode(&cell, &s).expect("episode runs"));
    let b = strip(run_episode(&cell, &s).expect("episode runs"));
    assert_eq!(a, b);
    let c = strip(run_episode(&cell, &short(8, 2)).expect("episode runs"));
    assert_ne!(a, c, "a different seed should give a different episode");
}

/// The multibody arm stands where the cell puts it (regression: rapier's multibody forward
/// kinematics used to drop the loader's shift to `world_T_base`).
#[test]
#[allow(non_snake_case)]
fn multibody_arm_stands_at_world_T_base() {
    use pickcell::sim::perceive::{arm_for_cell, world_for_cell};
    use pickcell::sim::{ArmSettings, WorldSettings};
    let cell = Cell::resolve("aubo_i3_bobbins").expect("built-in cell");
    assert!(cell.world_T_base.translation.vector.norm() > 0.5);
    let mut world = world_for_cell(&cell, WorldSettings::default()).expect("world");
    let q = cell.view_configurations[0].clone();
    let arm = arm_for_cell(&mut world, &cell, &q, &ArmSettings::default()).expect("arm");
    let want = cell.world_T_base * cell.base_T_flange(&q).expect("fk");
    let got = arm.flange_pose(&world);
    let err = (want.translation.vector - got.translation.vector).norm();
    assert!(err < 1e-4, "flange {err} m away from world_T_base * FK");
}

/// Every fault class, one at a time and strong enough to matter: the episode never errors or
/// panics, never breaks a limit or touches the bin, and the fault was really injected.
#[test]
fn every_fault_class_is_survived() {
    use pickcell::sim::FaultConfig;
    let cell = Cell::resolve("aubo_i3_bobbins").expect("built-in cell");
    type FaultClass = (&'static str, &'static str, fn(&EpisodeReport) -> bool);
    let classes: [FaultClass; 9] = [
        ("keypoint noise", "[keypoint_noise]\nstd_px = 3.0\noutlier_probability = 0.2\noutlier_px = 40.0", |r| r.faults.keypoint_outliers > 0),
        ("missing keypoints", "[missing_keypoints]\nprobability = 0.3", |r| r.faults.keypoints_removed > 0),
        ("depth noise", "[depth_noise]\nstd = 0.003\nhole_probability = 0.1", |r| r.faults.depth_holes > 0),
        ("hand-eye", "[hand_eye]\ntranslation = [0.003, 0.0, 0.0]\nrotation = [0.0, 0.0, 0.01]", |r| r.faults.hand_eye_translation > 0.0),
        ("encoder noise", "[encoder_noise]\nstd = 0.0005", |r| r.faults.max_encoder_error > 0.0),
        ("torque saturation", "[torque_saturation]\neffort_scale = 0.3", |r| r.faults.effort_scale == Some(0.3)),
        ("slip", "[slip]\nprobability = 1.0\nforce_scale = 0.01", |r| r.faults.slips > 0),
        ("perception dropout", "[perception_dropout]\nprobability = 0.3", |r| r.faults.dropouts > 0),
        ("perception garbage", "[perception_garbage]\nprobability = 0.5\nkinds = [\"nan_keypoint\", \"wrong_keypoint_count\", \"absurd_score\"]", |r| !r.faults.garbage.is_empty()),
    ];
    for (name, toml, injected) in classes {
        let mut s = short(11, 2);
        s.faults = FaultConfig::from_toml_str(toml, name).expect("fault config parses");
        let r = run_episode(&cell, &s).unwrap_or_else(|e| panic!("{name}: episode failed: {e}"));
        eprintln!(
            "{name}: {}/{} placed, {} attempts, stop {:?}, failures {:?}",
            r.placed, r.objects, r.attempts, r.stop, r.failures_by_cause
        );
        check_safe(&r);
        assert!(injected(&r), "{name}: nothing injected: {:?}", r.faults);
    }
}

/// `pickcell sim`: report.json and report.svg, shards, and bad input.
#[test]
fn sim_command_writes_reports_and_splits_shards() {
    use std::process::Command;
    let dir = std::env::temp_dir().join(format!("pickcell_sim_cli_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_pickcell"))
            .arg("sim")
            .args(args)
            .output()
            .expect("pickcell runs")
    };
    let out = dir.to_string_lossy().to_string();
    let o = run(&[
        "--objects",
        "1",
        "--episodes",
        "2",
        "--shard",
        "1/2",
        "--arm",
        "kinematic",
        "--hold-time",
        "0.5",
        "--seed",
        "3",
        "--out",
        &out,
    ]);
    assert!(
        o.status.code() == Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("report"))
            .expect("report.json parses");
    let episodes = report["episodes"].as_array().expect("episodes");
    assert_eq!(episodes.len(), 1, "shard 1/2 of 2 episodes runs one");
    assert_eq!(episodes[0]["episode"], 1);
    assert_eq!(episodes[0]["seed"], 4, "episode k runs with seed S + k");
    assert_eq!(report["total"]["attempts"], episodes[0]["attempts"]);
    let svg = std::fs::read_to_string(dir.join("report.svg")).expect("report.svg");
    assert!(svg.contains("<svg"));
    let stdout: serde_json::Value =
        serde_json::from_slice(&o.stdout).expect("one JSON object on stdout");
    assert_eq!(stdout["total"], report["total"]);
    for bad in [
        &["--shard", "2/2"][..],
        &["--objects", "0"],
        &["--arm", "wobbly"],
        &["--placement", "stacked"],
        &["--drop-height", "-0.2"],
    ] {
        let o = run(bad);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{bad:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
