//! Hand-eye calibration on seeded synthetic data: exactness, noise, outliers, degenerate
//! motions, uncertainty, determinism, bad input, and the `calibrate solve` command.

use nalgebra::{Matrix3, Vector3};
use pickcell::calibration::synthetic::{
    generate, Corruption, Motion, NoiseLevel, SyntheticData, SyntheticSettings,
};
use pickcell::calibration::{
    calibrate, parse_dataset, CalibrationError, CalibrationReport, CalibrationSettings,
    ClosedFormMethod, Mode, NoiseModel, SolveStatus, UncertaintyMethod,
};
use pickcell::spatial::{pose_from_rows, quat_from_xyzw, Pose};
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

const MODES: [Mode; 2] = [Mode::EyeInHand, Mode::EyeToHand];

fn camera_noise() -> NoiseLevel {
    NoiseLevel {
        rotation_rad: 0.5f64.to_radians(),
        translation_m: 0.002,
    }
}

fn synth(mode: Mode, seed: u64, noise: NoiseLevel, outliers: f64, motion: Motion) -> SyntheticData {
    generate(&SyntheticSettings {
        mode,
        seed,
        camera_noise: noise,
        outlier_fraction: outliers,
        motion,
        ..Default::default()
    })
}

/// Rotation error (rad) and translation error (m) of an estimate.
fn error(estimate: &Pose, truth: &Pose) -> (f64, f64) {
    (
        estimate.rotation.angle_to(&truth.rotation),
        (estimate.translation.vector - truth.translation.vector).norm(),
    )
}

fn solve(d: &SyntheticData, settings: &CalibrationSettings) -> CalibrationReport {
    calibrate(&d.samples, d.mode, settings).expect("valid synthetic input")
}

#[test]
fn noise_free_data_give_the_truth_in_both_modes_and_with_both_closed_forms() {
    for mode in MODES {
        for method in [ClosedFormMethod::ParkMartin, ClosedFormMethod::Shah] {
            for seed in 0..3 {
                let d = synth(mode, seed, NoiseLevel::default(), 0.0, Motion::Spread);
                let settings = CalibrationSettings {
                    closed_form: method,
                    ..Default::default()
                };
                let r = solve(&d, &settings);
                assert_eq!(
                    r.status,
                    SolveStatus::Converged,
                    "{mode:?} {method:?} {seed}"
                );
                let (er, et) = error(&r.X, &d.X);
                assert!(
                    er < 1e-6 && et < 1e-6,
                    "{mode:?} {method:?} {seed}: X off by {er} rad {et} m"
                );
                let (er, et) = error(&r.target, &d.target);
                assert!(
                    er < 1e-6 && et < 1e-6,
                    "{mode:?} {method:?} {seed}: target off by {er} rad {et} m"
                );
                let (er, et) = error(&r.closed_form_X, &d.X);
                assert!(
                    er < 1e-6 && et < 1e-6,
                    "{mode:?} {method:?} closed form off by {er} {et}"
                );
                assert!(
                    r.rejected.is_empty(),
                    "{mode:?} {seed}: rejected {:?}",
                    r.rejected
                );
                assert!(r.warnings.is_empty(), "{mode:?} {seed}: {:?}", r.warnings);
                assert!(r
                    .residuals
                    .iter()
                    .all(|s| s.rotation_rad < 1e-9 && s.translation_m < 1e-9));
            }
        }
    }
}

#[test]
fn noisy_data_stay_within_accuracy_bounds() {
    for mode in MODES {
        let mut worst = (0.0f64, 0.0f64);
        for seed in 0..10 {
            let d = synth(mode, seed, camera_noise(), 0.0, Motion::Spread);
            let r = solve(&d, &CalibrationSettings::default());
            assert_eq!(
                r.status,
                SolveStatus::Converged,
                "{mode:?} seed {seed}: {:?}",
                r.warnings
            );
            assert!(
                r.rejected.is_empty(),
                "{mode:?} seed {seed}: rejected {:?}",
                r.rejected
            );
            let (er, et) = error(&r.X, &d.X);
            worst = (worst.0.max(er), worst.1.max(et));
            // The estimated per-axis noise is close to the generator's.
            let ratio_r = r.noise.rotation_rad / camera_noise().rotation_rad;
            let ratio_t = r.noise.translation_m / camera_noise().translation_m;
            assert!(
                (0.6..1.5).contains(&ratio_r),
                "{mode:?} {seed}: sigma_R ratio {ratio_r}"
            );
            assert!(
                (0.6..1.5).contains(&ratio_t),
                "{mode:?} {seed}: sigma_t ratio {ratio_t}"
            );
        }
        assert!(
            worst.0 < 0.8f64.to_radians() && worst.1 < 0.006,
            "{mode:?}: worst error {:.3} deg {:.2} mm",
            worst.0.to_degrees(),
            worst.1 * 1e3
        );
    }
}

#[test]
fn twenty_percent_outliers_are_rejected_by_index_and_the_result_stays_accurate() {
    for mode in MODES {
        let (mut rot, mut tra) = (Vec::new(), Vec::new());
        for seed in 0..10 {
            let d = synth(mode, seed, camera_noise(), 0.2, Motion::Spread);
            assert_eq!(d.corrupted.len(), 4);
            let r = solve(&d, &CalibrationSettings::default());
            assert_eq!(r.status, SolveStatus::Converged, "{mode:?} seed {seed}");
            assert_eq!(r.rejected, d.corrupted_indices(), "{mode:?} seed {seed}");
            for &(i, kind) in &d.corrupted {
                assert!(!r.residuals[i].inlier);
                let w = r
                    .warnings
                    .iter()
                    .find(|w| w.starts_with(&format!("sample {i} rejected")))
                    .unwrap_or_else(|| panic!("no warning for sample {i}: {:?}", r.warnings));
                if kind == Corruption::Flip {
                    assert!(w.contains("flipped 180°"), "{w}");
                }
            }
            let (er, et) = error(&r.X, &d.X);
            rot.push(er);
            tra.push(et);
        }
        rot.sort_by(f64::total_cmp);
        tra.sort_by(f64::total_cmp);
        // The target: under 0.5° and 5 mm at 0.5°/2 mm noise with N = 20 (median and worst).
        assert!(
            rot[5] < 0.5f64.to_radians() && tra[5] < 0.005,
            "{mode:?}: median {rot:?} {tra:?}"
        );
        assert!(
            rot[9] < 1f64.to_radians() && tra[9] < 0.006,
            "{mode:?}: worst {rot:?} {tra:?}"
        );
    }
}

#[test]
fn outliers_are_found_without_noise_too() {
    for mode in MODES {
        let d = synth(mode, 11, NoiseLevel::default(), 0.3, Motion::Spread);
        let r = solve(&d, &CalibrationSettings::default());
        assert_eq!(r.rejected, d.corrupted_indices(), "{mode:?}");
        let (er, et) = error(&r.X, &d.X);
        assert!(er < 1e-6 && et < 1e-6, "{mode:?}: {er} {et}");
    }
}

#[test]
fn most_samples_bad_or_wrong_mode_is_a_failed_solve_not_a_silent_result() {
    let d = synth(Mode::EyeInHand, 5, camera_noise(), 0.6, Motion::Spread);
    let r = solve(&d, &CalibrationSettings::default());
    assert!(!r.status.success(), "60 % outliers: {:?}", r.status);

    let d = synth(Mode::EyeInHand, 6, camera_noise(), 0.0, Motion::Spread);
    let r = calibrate(&d.samples, Mode::EyeToHand, &CalibrationSettings::default()).unwrap();
    assert!(!r.status.success(), "wrong mode: {:?}", r.status);
    assert!(
        r.warnings.iter().any(|w| w.contains("check the mode")),
        "{:?}",
        r.warnings
    );
}

#[test]
fn rotations_about_one_axis_are_reported_degenerate_with_that_axis() {
    for mode in MODES {
        for noise in [NoiseLevel::default(), camera_noise()] {
            let d = synth(mode, 3, noise, 0.0, Motion::SingleAxis);
            let truth_axis = d.degenerate_axis.expect("single-axis data know their axis");
            let r = solve(&d, &CalibrationSettings::default());
            assert_eq!(r.status, SolveStatus::Degenerate, "{mode:?} {noise:?}");
            let deg = r.degeneracy.as_ref().expect("degeneracy reported");
            assert_eq!(deg.frame, mode.x_parent_frame());
            let angle = deg
                .axis
                .angle(&truth_axis)
                .min(deg.axis.angle(&-truth_axis));
            assert!(
                angle < 2f64.to_radians(),
                "{mode:?}: axis {} vs {truth_axis}",
                deg.axis
            );
            let named = format!("[{:.3}, {:.3}, {:.3}]", deg.axis.x, deg.axis.y, deg.axis.z);
            let w = r
                .warnings
                .iter()
                .find(|w| w.contains("nearly parallel"))
                .expect("warning");
            assert!(
                w.contains(&named) && w.contains(mode.x_parent_frame()),
                "{w}"
            );
            // The uncertainty names the translation along the axis as unobservable.
            let u = r.uncertainty.as_ref().unwrap();
            let along = u.unobservable.iter().any(|d| {
                let t = Vector3::new(d[0], d[1], d[2]);
                t.norm() > 0.99 && t.normalize().dot(&truth_axis).abs() > 0.999
            });
            assert!(
                along,
                "{mode:?} {noise:?}: unobservable {:?}",
                u.unobservable
            );
            for k in 0..3 {
                if truth_axis[k].abs() > 0.05 {
                    assert_eq!(u.translation_std_m[k], None, "{mode:?} axis {k}");
                }
            }
        }
        // Well-spread motions raise no such warning.
        let d = synth(mode, 3, camera_noise(), 0.0, Motion::Spread);
        let r = solve(&d, &CalibrationSettings::default());
        assert!(
            r.degeneracy.is_none() && r.axis_spread_rad > 20f64.to_radians(),
            "{mode:?}"
        );
    }
}

/// Mahalanobis check: the predicted covariance of X matches the actual errors over seeds.
#[test]
fn covariance_and_bootstrap_uncertainty_match_the_actual_errors() {
    for mode in MODES {
        let (mut d2_t, mut d2_r) = (0.0, 0.0);
        let seeds = 30;
        for seed in 100..100 + seeds {
            let d = synth(mode, seed, camera_noise(), 0.0, Motion::Spread);
            let r = solve(&d, &CalibrationSettings::default());
            let u = r.uncertainty.as_ref().unwrap();
            assert_eq!(u.frame, mode.x_parent_frame());
            let et = r.X.translation.vector - d.X.translation.vector;
            let er = (r.X.rotation * d.X.rotation.inverse()).scaled_axis();
            let ct: Matrix3<f64> = u.covariance.fixed_view::<3, 3>(0, 0).into_owned();
            let cr: Matrix3<f64> = u.covariance.fixed_view::<3, 3>(3, 3).into_owned();
            d2_t += (et.transpose() * ct.try_inverse().unwrap() * et)[0];
            d2_r += (er.transpose() * cr.try_inverse().unwrap() * er)[0];
        }
        // Each is chi-square with 3 degrees of freedom: mean 3.
        let (mt, mr) = (d2_t / seeds as f64, d2_r / seeds as f64);
        assert!(
            (1.8..4.5).contains(&mt) && (1.8..4.5).contains(&mr),
            "{mode:?}: {mt} {mr}"
        );

        let d = synth(mode, 1, camera_noise(), 0.0, Motion::Spread);
        let cov = solve(&d, &CalibrationSettings::default())
            .uncertainty
            .unwrap();
        let settings = CalibrationSettings {
            uncertainty: UncertaintyMethod::Bootstrap {
                resamples: 200,
                seed: 4,
            },
            ..Default::default()
        };
        let boot = solve(&d, &settings).uncertainty.unwrap();
        assert_eq!((boot.method, boot.resamples), ("bootstrap", 200));
        for k in 0..3 {
            for (a, b) in [
                (boot.translation_std_m[k], cov.translation_std_m[k]),
                (boot.rotation_std_rad[k], cov.rotation_std_rad[k]),
            ] {
                let ratio = a.unwrap() / b.unwrap();
                assert!(
                    (0.5..2.0).contains(&ratio),
                    "{mode:?} axis {k}: bootstrap/covariance {ratio}"
                );
            }
        }
    }
}

#[test]
fn same_seed_same_result_bit_for_bit() {
    for mode in MODES {
        let settings = CalibrationSettings {
            uncertainty: UncertaintyMethod::Bootstrap {
                resamples: 20,
                seed: 9,
            },
            ..Default::default()
        };
        let make = || synth(mode, 42, camera_noise(), 0.2, Motion::Spread);
        let (d1, d2) = (make(), make());
        assert_eq!(d1, d2);
        let (a, b) = (solve(&d1, &settings), solve(&d2, &settings));
        assert_eq!(a.X.to_homogeneous(), b.X.to_homogeneous());
        assert_eq!(a.target.to_homogeneous(), b.target.to_homogeneous());
        assert_eq!(a.uncertainty, b.uncertainty);
        assert_eq!(a.to_json(), b.to_json());
        // More random minimal sets than exist exhaustively, so the seed is used.
        let mut s = settings.clone();
        s.outliers.max_hypotheses = 200;
        assert_eq!(
            solve(&d1, &s).X.to_homogeneous(),
            solve(&d2, &s).X.to_homogeneous()
        );
    }
}

#[test]
fn fixed_noise_model_and_settings_validation() {
    let d = synth(Mode::EyeToHand, 2, camera_noise(), 0.0, Motion::Spread);
    let settings = CalibrationSettings {
        refine: pickcell::calibration::RefineSettings {
            noise: NoiseModel::Fixed {
                rotation_rad: camera_noise().rotation_rad,
                translation_m: camera_noise().translation_m,
            },
            ..Default::default()
        },
        ..Default::default()
    };
    let r = solve(&d, &settings);
    assert_eq!(r.noise.rotation_rad, camera_noise().rotation_rad);
    let (er, et) = error(&r.X, &d.X);
    assert!(er < 0.8f64.to_radians() && et < 0.006);

    let mut bad = CalibrationSettings::default();
    bad.outliers.threshold_sigma = -1.0;
    bad.refine.max_iterations = 0;
    bad.degeneracy.fail_axis_spread_rad = 1.0;
    match bad.validate() {
        Err(CalibrationError::Settings(p)) => {
            assert_eq!(p.len(), 3, "{p:?}");
            assert!(p[0].starts_with("outliers.threshold_sigma"), "{p:?}");
            assert!(p.iter().any(|m| m.starts_with("refine.max_iterations")));
            assert!(p
                .iter()
                .any(|m| m.starts_with("degeneracy.fail_axis_spread_rad")));
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        calibrate(&d.samples, Mode::EyeToHand, &bad),
        Err(CalibrationError::Settings(_))
    ));
    assert_eq!(
        calibrate(
            &d.samples[..2],
            Mode::EyeToHand,
            &CalibrationSettings::default()
        )
        .unwrap_err(),
        CalibrationError::TooFewSamples(2)
    );
}

// ----- committed data files -----

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/calibration")
}

/// The committed example data sets and the generator settings that make them.
fn fixtures() -> Vec<(&'static str, SyntheticSettings)> {
    let noisy = |mode, seed, outliers, motion| SyntheticSettings {
        mode,
        seed,
        camera_noise: camera_noise(),
        outlier_fraction: outliers,
        motion,
        ..Default::default()
    };
    vec![
        (
            "eye_in_hand_clean.json",
            SyntheticSettings {
                n_samples: 10,
                seed: 1,
                ..Default::default()
            },
        ),
        (
            "eye_in_hand_outliers.json",
            noisy(Mode::EyeInHand, 2, 0.2, Motion::Spread),
        ),
        (
            "eye_to_hand_outliers.json",
            noisy(Mode::EyeToHand, 3, 0.2, Motion::Spread),
        ),
        (
            "eye_in_hand_degenerate.json",
            SyntheticSettings {
                n_samples: 10,
                ..noisy(Mode::EyeInHand, 4, 0.0, Motion::SingleAxis)
            },
        ),
    ]
}

/// Bad inputs, each derived from a small valid data set.
fn bad_fixtures() -> Vec<(&'static str, String)> {
    let base = generate(&SyntheticSettings {
        n_samples: 5,
        seed: 5,
        ..Default::default()
    })
    .dataset()
    .to_json();
    let text = |v: &Value| serde_json::to_string_pretty(v).unwrap();
    let mut nan = base.clone();
    nan["samples"][1]["cam_T_target"][0][3] = Value::String("@NAN@".into());
    nan["samples"][3]["base_T_flange"][2][1] = Value::String("@INF@".into());
    let nan = text(&nan)
        .replace("\"@NAN@\"", "NaN")
        .replace("\"@INF@\"", "-Infinity");
    let mut non_rigid = base.clone();
    let v = non_rigid["samples"][2]["base_T_flange"][0][0]
        .as_f64()
        .unwrap();
    non_rigid["samples"][2]["base_T_flange"][0][0] = (v * 1.5 + 0.1).into();
    non_rigid["samples"][4]["cam_T_target"][3] = serde_json::json!([0.0, 0.0, 0.0, 2.0]);
    let mut too_few = base.clone();
    too_few["samples"].as_array_mut().unwrap().truncate(2);
    let mut bad_mode = base.clone();
    bad_mode["mode"] = "eye_on_hand".into();
    let mut no_mode = base.clone();
    no_mode.as_object_mut().unwrap().remove("mode");
    vec![
        ("bad_nan.json", nan),
        ("bad_non_rigid.json", text(&non_rigid)),
        ("bad_too_few.json", text(&too_few)),
        ("bad_mode.json", text(&bad_mode)),
        ("no_mode.json", text(&no_mode)),
    ]
}

/// Rewrites the committed data files: `cargo test --test calibration -- --ignored regenerate`.
#[test]
#[ignore]
fn regenerate_data_files() {
    std::fs::create_dir_all(data_dir()).unwrap();
    for (name, s) in fixtures() {
        let text = serde_json::to_string_pretty(&generate(&s).dataset().to_json()).unwrap();
        std::fs::write(data_dir().join(name), text + "\n").unwrap();
    }
    for (name, text) in bad_fixtures() {
        std::fs::write(data_dir().join(name), text + "\n").unwrap();
    }
}

#[test]
fn committed_data_files_are_what_the_generator_makes() {
    for (name, s) in fixtures() {
        let text = std::fs::read_to_string(data_dir().join(name)).unwrap();
        let file = parse_dataset(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let made = generate(&s);
        assert_eq!(file.mode, Some(s.mode), "{name}");
        assert_eq!(file.samples.len(), made.samples.len(), "{name}");
        for (a, b) in file.samples.iter().zip(&made.samples) {
            for (p, q) in [
                (a.base_T_flange, b.base_T_flange),
                (a.cam_T_target, b.cam_T_target),
            ] {
                assert!(
                    (p.to_homogeneous() - q.to_homogeneous()).amax() < 1e-12,
                    "{name}"
                );
            }
        }
    }
    for (name, text) in bad_fixtures() {
        let file = std::fs::read_to_string(data_dir().join(name)).unwrap();
        assert_eq!(file.trim_end(), text, "{name}");
    }
}

#[test]
fn parse_reports_every_problem_with_its_path() {
    let read = |name: &str| std::fs::read_to_string(data_dir().join(name)).unwrap();
    let problems = |name: &str| match parse_dataset(&read(name)) {
        Err(CalibrationError::Input(p)) => p.iter().map(|p| p.to_string()).collect::<Vec<_>>(),
        other => panic!("{name}: {other:?}"),
    };
    let p = problems("bad_nan.json");
    assert_eq!(p.len(), 2, "{p:?}");
    assert!(
        p[0].starts_with("samples[1].cam_T_target[0][3]: NaN is not a finite number"),
        "{p:?}"
    );
    assert!(
        p[1].starts_with("samples[3].base_T_flange[2][1]: -Infinity"),
        "{p:?}"
    );
    let p = problems("bad_non_rigid.json");
    assert_eq!(p.len(), 2, "{p:?}");
    assert!(
        p[0].starts_with("samples[2].base_T_flange: not a rigid transform"),
        "{p:?}"
    );
    assert!(
        p[1].starts_with("samples[4].cam_T_target: not a rigid transform"),
        "{p:?}"
    );
    let p = problems("bad_too_few.json");
    assert!(
        p[0].contains("need at least 3 samples") && p[0].contains("got 2"),
        "{p:?}"
    );
    let p = problems("bad_mode.json");
    assert!(
        p[0].starts_with("mode: mode 'eye_on_hand' is not one of"),
        "{p:?}"
    );
    assert_eq!(parse_dataset(&read("no_mode.json")).unwrap().mode, None);

    let p = match parse_dataset(
        r#"{"mode": "eye_in_hand", "extra": 1, "samples": [{"base_T_flange": [[1,0,0,0]],
            "cam_T_target": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]], "image": "a.png"}]}"#,
    ) {
        Err(CalibrationError::Input(p)) => p.iter().map(|p| p.to_string()).collect::<Vec<_>>(),
        other => panic!("{other:?}"),
    };
    assert_eq!(p.len(), 4, "{p:?}");
    assert!(p[0].starts_with("extra: unknown field"), "{p:?}");
    assert!(p[1].starts_with("samples[0].image: unknown field"), "{p:?}");
    assert!(
        p[2].starts_with("samples[0].base_T_flange: expected 4 rows, got 1"),
        "{p:?}"
    );
    assert!(
        p[3].starts_with("samples: need at least 3 samples"),
        "{p:?}"
    );
}

// ----- the command -----

fn run_cli(args: &[&str]) -> (i32, Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args(args)
        .output()
        .expect("run pickcell");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let json = if stdout.trim().is_empty() {
        Value::Null
    } else {
        serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"))
    };
    (
        out.status.code().unwrap_or(-1),
        json,
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

fn file(name: &str) -> String {
    data_dir().join(name).to_string_lossy().to_string()
}

fn rows(v: &Value) -> [[f64; 4]; 4] {
    let mut m = [[0.0; 4]; 4];
    for (r, row) in m.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = v[r][c].as_f64().unwrap();
        }
    }
    m
}

#[test]
fn cli_solves_the_committed_data_sets() {
    for (name, s) in fixtures() {
        let truth = generate(&s);
        let (code, out, stderr) = run_cli(&["calibrate", "solve", "--data", &file(name)]);
        let degenerate = s.motion == Motion::SingleAxis;
        assert_eq!(code, if degenerate { 1 } else { 0 }, "{name}: {stderr}");
        for key in [
            "mode",
            "X",
            "target",
            "rotation_residual_deg",
            "translation_residual_mm",
            "rejected",
            "warnings",
            "uncertainty",
            "toml",
        ] {
            assert!(out.get(key).is_some(), "{name}: no {key}");
        }
        assert_eq!(out["mode"], s.mode.name());
        assert_eq!(
            out["rotation_residual_deg"]["per_sample"]
                .as_array()
                .unwrap()
                .len(),
            s.n_samples
        );
        if degenerate {
            assert_eq!(out["status"], "degenerate");
            assert!(out["degeneracy"]["axis"].is_array());
            continue;
        }
        let rejected: Vec<usize> = serde_json::from_value(out["rejected"].clone()).unwrap();
        assert_eq!(rejected, truth.corrupted_indices(), "{name}");
        let x = pose_from_rows("X", &rows(&out["X"])).unwrap();
        let (er, et) = error(&x, &truth.X);
        assert!(er < 0.5f64.to_radians() && et < 0.005, "{name}: {er} {et}");

        // The TOML snippet parses and holds the same X.
        let snippet: toml::Table = out["toml"].as_str().unwrap().parse().unwrap();
        let cam = &snippet["camera"][s.mode.x_name()];
        let p: Vec<f64> = cam["position"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_float().unwrap())
            .collect();
        let q: Vec<f64> = cam["quaternion_xyzw"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_float().unwrap())
            .collect();
        let rot = quat_from_xyzw("toml", [q[0], q[1], q[2], q[3]]).unwrap();
        assert!(rot.angle_to(&x.rotation) < 1e-9, "{name}");
        assert!(
            (Vector3::new(p[0], p[1], p[2]) - x.translation.vector).norm() < 1e-12,
            "{name}"
        );
    }
}

#[test]
fn cli_mode_flag_fills_in_or_must_agree() {
    let (code, out, _) = run_cli(&[
        "calibrate",
        "solve",
        "--data",
        &file("no_mode.json"),
        "--mode",
        "eye_in_hand",
    ]);
    assert_eq!(code, 0);
    assert_eq!(out["mode"], "eye_in_hand");
    let (code, out, stderr) = run_cli(&["calibrate", "solve", "--data", &file("no_mode.json")]);
    assert_eq!((code, out), (2, Value::Null));
    assert!(stderr.contains("no \"mode\" in the file"), "{stderr}");
    let (code, _, stderr) = run_cli(&[
        "calibrate",
        "solve",
        "--data",
        &file("eye_in_hand_clean.json"),
        "--mode",
        "eye_to_hand",
    ]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("the file says mode \"eye_in_hand\" but --mode is eye_to_hand"),
        "{stderr}"
    );
    let (code, _, _) = run_cli(&[
        "calibrate",
        "solve",
        "--data",
        &file("eye_in_hand_clean.json"),
        "--mode",
        "sideways",
    ]);
    assert_eq!(code, 2);
}

#[test]
fn cli_bad_input_exits_2_naming_the_sample_and_field() {
    for (name, expected) in [
        (
            "bad_nan.json",
            "samples[1].cam_T_target[0][3]: NaN is not a finite number",
        ),
        (
            "bad_non_rigid.json",
            "samples[2].base_T_flange: not a rigid transform",
        ),
        ("bad_too_few.json", "need at least 3 samples"),
        (
            "bad_mode.json",
            "mode 'eye_on_hand' is not one of eye_in_hand, eye_to_hand",
        ),
        ("does_not_exist.json", "cannot read"),
    ] {
        let (code, out, stderr) = run_cli(&["calibrate", "solve", "--data", &file(name)]);
        assert_eq!(code, 2, "{name}: {stderr}");
        assert_eq!(out, Value::Null, "{name}: nothing on stdout");
        assert!(stderr.contains(expected), "{name}: {stderr}");
    }
    let (code, _, stderr) = run_cli(&[
        "calibrate",
        "solve",
        "--data",
        &file("eye_in_hand_clean.json"),
        "--bootstrap",
        "1",
    ]);
    assert_eq!(code, 2);
    assert!(stderr.contains("resamples"), "{stderr}");
}

/// Writes the data sets of the OpenCV comparison in `benches/README.md` (our format, plus a
/// `.truth.json` beside each):
/// `PICKCELL_CALIB_SETS=DIR cargo test --test calibration -- --ignored comparison_sets`.
#[test]
#[ignore]
fn write_comparison_sets() {
    let Ok(dir) = std::env::var("PICKCELL_CALIB_SETS") else {
        panic!("set PICKCELL_CALIB_SETS to the output directory");
    };
    let seeds: u64 = std::env::var("PICKCELL_CALIB_SEEDS").map_or(100, |s| s.parse().unwrap());
    let robot = NoiseLevel {
        rotation_rad: 0.1f64.to_radians(),
        translation_m: 0.0005,
    };
    let cases = [
        ("clean", NoiseLevel::default(), NoiseLevel::default(), 0.0),
        ("noise", camera_noise(), NoiseLevel::default(), 0.0),
        ("noise_robot", camera_noise(), robot, 0.0),
        ("outliers", camera_noise(), NoiseLevel::default(), 0.2),
    ];
    std::fs::create_dir_all(&dir).unwrap();
    for mode in MODES {
        for (case, camera_noise, robot_noise, outlier_fraction) in cases {
            for seed in 0..seeds {
                let d = generate(&SyntheticSettings {
                    mode,
                    seed,
                    camera_noise,
                    robot_noise,
                    outlier_fraction,
                    ..Default::default()
                });
                let name = format!("{dir}/{}_{case}_{seed}", mode.name());
                std::fs::write(format!("{name}.json"), d.dataset().to_json().to_string()).unwrap();
                let truth = serde_json::json!({
                    "X": pickcell::spatial::pose_to_rows(&d.X),
                    "target": pickcell::spatial::pose_to_rows(&d.target),
                    "corrupted": d.corrupted_indices()});
                std::fs::write(format!("{name}.truth.json"), truth.to_string()).unwrap();
            }
        }
    }
}
