//! The README and the program agree: every ```json and ```toml block of README.md is a file of
//! the repository (named in an `<!-- example: PATH -->` line just above it) that the program
//! accepts, and what `ik --help` offers works (`--tip`), with batch output naming the line each
//! result belongs to.

use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn pickcell(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text.trim()).unwrap_or(serde_json::Value::Null)
}

struct Example {
    /// ```json or ```toml
    lang: String,
    /// The path named above the block, if any.
    file: Option<String>,
    text: String,
    line: usize,
}

/// Every fenced json or toml block of the markdown, with the file named on the line above it.
fn examples(markdown: &str) -> Vec<Example> {
    let lines: Vec<&str> = markdown.lines().collect();
    let mut out = Vec::new();
    let mut k = 0;
    while k < lines.len() {
        let lang = lines[k]
            .trim_start()
            .strip_prefix("```")
            .unwrap_or("")
            .trim();
        if lang == "json" || lang == "toml" {
            let above = lines[..k].iter().rev().find(|l| !l.trim().is_empty());
            let file = above
                .and_then(|l| l.trim().strip_prefix("<!-- example:"))
                .and_then(|rest| rest.split_whitespace().next())
                .map(String::from);
            let end = (k + 1..lines.len())
                .find(|&j| lines[j].trim_start().starts_with("```"))
                .unwrap_or_else(|| panic!("README.md:{}: unclosed block", k + 1));
            let mut text = lines[k + 1..end].join("\n");
            text.push('\n');
            out.push(Example {
                lang: lang.to_string(),
                file,
                text,
                line: k + 1,
            });
            k = end;
        }
        k += 1;
    }
    out
}

/// `grasps` accepts the perception input and finds a grasp in it (its depth image is looked up
/// next to the file).
fn perception_is_accepted(cell: &str, file: &Path) -> Result<(), String> {
    let (code, stdout, err) = pickcell(&[
        "grasps",
        "--cell",
        cell,
        "--perception",
        file.to_str().unwrap(),
    ]);
    let v = json(&stdout);
    if code != 0 || v["decision"] != "grasp" {
        return Err(format!(
            "grasps --cell {cell} exits {code} ({}): {err}",
            v["decision"]
        ));
    }
    Ok(())
}

/// The `[camera]` entry `calibrate solve` prints, as the README shows it, is what the program
/// prints for that data, and a cell config with its `flange_T_cam` line put in is accepted.
fn calibration_toml_is_accepted(text: &str) -> Result<(), String> {
    let doc: toml::Table = text.parse().map_err(|e| format!("not TOML: {e}"))?;
    let shown = doc
        .get("camera")
        .and_then(|c| c.get("flange_T_cam"))
        .ok_or("no camera.flange_T_cam")?;
    let position = |v: &toml::Value| -> Vec<f64> {
        v["position"]
            .as_array()
            .map(|a| a.iter().filter_map(|x| x.as_float()).collect())
            .unwrap_or_default()
    };
    let (code, stdout, err) = pickcell(&[
        "calibrate",
        "solve",
        "--data",
        "tests/data/calibration/eye_in_hand_outliers.json",
    ]);
    if code != 0 {
        return Err(format!("calibrate solve exits {code}: {err}"));
    }
    let printed: toml::Table = json(&stdout)["toml"]
        .as_str()
        .unwrap_or("")
        .parse()
        .map_err(|e| format!("the printed toml does not parse: {e}"))?;
    let (a, b) = (
        position(shown),
        position(&printed["camera"]["flange_T_cam"]),
    );
    if a.len() != 3 || b.len() != 3 || a.iter().zip(&b).any(|(x, y)| (x - y).abs() > 1e-6) {
        return Err(format!(
            "flange_T_cam position {a:?}, the program prints {b:?}"
        ));
    }
    // The README's instructions: replace the flange_T_cam line of the [camera] table with it.
    let line = text
        .lines()
        .find(|l| l.starts_with("flange_T_cam"))
        .ok_or("no flange_T_cam line")?;
    let config = std::fs::read_to_string(root().join("cell_configs/panda_auto_parts.toml"))
        .map_err(|e| e.to_string())?;
    let old = config
        .lines()
        .find(|l| l.starts_with("flange_T_cam"))
        .ok_or("the seed config has no flange_T_cam line")?;
    let dir = scratch("calib");
    let cfg = dir.join("cell.toml");
    std::fs::write(&cfg, config.replace(old, line)).map_err(|e| e.to_string())?;
    let (code, stdout, err) = pickcell(&["check", cfg.to_str().unwrap()]);
    std::fs::remove_dir_all(&dir).ok();
    if code == 2 || json(&stdout)["valid"] != true {
        return Err(format!("check refuses the config with it: {err}"));
    }
    Ok(())
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pickcell_readme_{name}_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// How each example file is checked; an example without an entry fails the test.
fn check_example(file: &str, text: &str) -> Result<(), String> {
    match file {
        "tests/data/perception/panda_auto_parts_readme.json" => {
            perception_is_accepted("panda_auto_parts", &root().join(file))
        }
        "docs/examples/calibrate_solve_eye_in_hand_outliers.toml" => {
            calibration_toml_is_accepted(text)
        }
        other => Err(format!(
            "no check for {other}: add one to tests/readme_examples.rs"
        )),
    }
}

#[test]
fn every_json_and_toml_example_in_the_readme_is_a_file_the_program_accepts() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let found = examples(&readme);
    assert!(
        found.iter().any(|e| e.lang == "json") && found.iter().any(|e| e.lang == "toml"),
        "expected json and toml examples in README.md, found {}",
        found.len()
    );
    let mut problems = Vec::new();
    for e in &found {
        let Some(file) = &e.file else {
            problems.push(format!(
                "README.md:{}: a ```{} block without an <!-- example: PATH --> line above it",
                e.line, e.lang
            ));
            continue;
        };
        let on_disk = std::fs::read_to_string(root().join(file)).unwrap_or_default();
        if on_disk != e.text {
            problems.push(format!(
                "README.md:{}: the block is not the text of {file}",
                e.line
            ));
            continue;
        }
        if let Err(why) = check_example(file, &e.text) {
            problems.push(format!("README.md:{} ({file}): {why}", e.line));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_readme_check_refuses_the_old_perception_example() {
    // The example the README used to show: quaternion norm 1.00023, 3 keypoints for a
    // 6-keypoint model. With its depth image beside it, grasps still refuses it.
    let old = r#"{"camera": {"width": 640, "height": 480, "fx": 615, "fy": 615, "cx": 319.5, "cy": 239.5},
 "base_T_flange": {"position": [0.435, 0, 0.55], "quaternion_xyzw": [0.924, -0.383, 0, 0]},
 "depth": {"path": "panda_auto_parts_depth.png", "format": "png_mm", "width": 640, "height": 480},
 "objects": [{"id": 0, "class": "oil_separator_cover", "score": 0.80,
              "bbox": {"u_min": 202, "v_min": 79, "u_max": 414, "v_max": 317},
              "mask_area_ratio": 0.95,
              "keypoints": [[241.2, 242.1, 1], [314.7, 117.9, 2], [0, 0, 0]]}],
 "review_attempt": 0}
"#;
    let dir = scratch("old");
    std::fs::copy(
        root().join("tests/data/perception/panda_auto_parts_depth.png"),
        dir.join("panda_auto_parts_depth.png"),
    )
    .unwrap();
    let file = dir.join("old.json");
    std::fs::write(&file, old).unwrap();
    let why = perception_is_accepted("panda_auto_parts", &file).unwrap_err();
    std::fs::remove_dir_all(&dir).ok();
    assert!(why.contains("exits 2"), "{why}");
    assert!(
        why.contains("quaternion") || why.contains("keypoints"),
        "{why}"
    );
}

fn fk_tip(q: &str, tip: &str) -> serde_json::Value {
    let (code, stdout, err) = pickcell(&["fk", "--robot", "panda", "--q", q, "--tip", tip]);
    assert_eq!(code, 0, "{err}");
    json(&stdout)
}

fn pose_arg(v: &serde_json::Value, position: &str, quaternion: &str) -> String {
    v[position]
        .as_array()
        .unwrap()
        .iter()
        .chain(v[quaternion].as_array().unwrap())
        .map(|x| x.as_f64().unwrap().to_string())
        .collect::<Vec<_>>()
        .join(",")
}

#[test]
fn ik_tip_places_the_link_that_fk_tip_reports() {
    let (_, help, _) = pickcell(&["ik", "--help"]);
    assert!(help.contains("--tip"), "{help}");
    // A pose panda_link4 reaches, from fk; ik --tip panda_link4 must reach it again, checked by
    // fk of the configuration ik returns.
    let q = "0.3,-0.6,0.2,-2.1,0.4,1.5,0.2";
    let want = fk_tip(q, "panda_link4");
    let target = pose_arg(&want, "position", "quaternion_xyzw");
    let (code, stdout, err) = pickcell(&[
        "ik",
        "--robot",
        "panda",
        "--tip",
        "panda_link4",
        "--target",
        &target,
    ]);
    assert_eq!(code, 0, "{err}");
    let r = json(&stdout);
    assert_eq!(r["success"], true, "{r}");
    assert_eq!(r["tip"], "panda_link4");
    let q_ik: Vec<String> = r["q"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap().to_string())
        .collect();
    assert_eq!(q_ik.len(), 7, "the whole robot's configuration");
    let got = fk_tip(&q_ik.join(","), "panda_link4");
    assert_eq!(got["within_limits"], true);
    let p = |v: &serde_json::Value| -> Vec<f64> {
        v["position"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let d: f64 = p(&got)
        .iter()
        .zip(p(&want))
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    assert!(d < 1e-6, "panda_link4 is {d} m from the target");
    let dot: f64 = got["quaternion_xyzw"]
        .as_array()
        .unwrap()
        .iter()
        .zip(want["quaternion_xyzw"].as_array().unwrap())
        .map(|(a, b)| a.as_f64().unwrap() * b.as_f64().unwrap())
        .sum();
    assert!(dot.abs() > 1.0 - 1e-9, "orientation off: |q1.q2| = {dot}");
}

#[test]
fn batch_output_names_the_line_and_index_of_each_target() {
    let dir = scratch("batch");
    // Targets between comments and blank lines: the line numbers are those of the file.
    let lines = [
        "# targets for the panda",
        "",
        "0.4,0.1,0.4,1,0,0,0",
        "# the next one is out of reach",
        "2.0,0.0,0.4,1,0,0,0",
        "",
        "0.45,-0.1,0.35,1,0,0,0",
    ];
    let file = dir.join("targets.txt");
    std::fs::write(&file, lines.join("\n")).unwrap();
    let (code, stdout, _) = pickcell(&[
        "ik",
        "--robot",
        "panda",
        "--target-file",
        file.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "one target is out of reach");
    let out: Vec<serde_json::Value> = stdout.lines().map(json).collect();
    let expected: Vec<(usize, &str)> = lines
        .iter()
        .enumerate()
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
        .map(|(i, l)| (i + 1, *l))
        .collect();
    assert_eq!(out.len(), expected.len());
    for (index, (v, (line, text))) in out.iter().zip(&expected).enumerate() {
        assert_eq!(v["index"], index, "{v}");
        assert_eq!(v["line"], *line, "{v}");
        assert_eq!(v["success"], !text.starts_with("2.0"), "line {line}: {v}");
    }
    // fk batches too.
    let qfile = dir.join("q.txt");
    std::fs::write(&qfile, "# home\n\n0,-0.785,0,-2.356,0,1.571,0.785\n").unwrap();
    let (code, stdout, err) = pickcell(&[
        "fk",
        "--robot",
        "panda",
        "--q-file",
        qfile.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v = json(&stdout);
    assert_eq!(
        (v["index"].as_u64(), v["line"].as_u64()),
        (Some(0), Some(3))
    );
    std::fs::remove_dir_all(&dir).ok();
}
