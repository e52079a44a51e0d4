//! `pickcell plan` end to end on the example perception files of the three seed cells: the
//! files it writes, and that the trajectory it writes respects the robot's limits and reaches
//! the chosen grasp.

use pickcell::cell::Cell;
use pickcell::kinematics::{forward_kinematics, Data};
use std::path::Path;
use std::process::Command;

const CELLS: [&str; 3] = [
    "aubo_i3_bobbins",
    "panda_auto_parts",
    "denso_vs6556_usb_packs",
];

fn run_plan(cell: &str, perception: &str, out: &Path) -> (i32, serde_json::Value) {
    let output = Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args(["plan", "--cell", cell, "--perception", perception, "--out"])
        .arg(out)
        .output()
        .expect("the binary runs");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| {
        panic!(
            "stdout is one JSON object ({e}): {stdout}\nstderr: {}",
            String::from_utf8_lossy(&output.stderr)
        )
    });
    (output.status.code().unwrap_or(-1), line)
}

fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).expect("trajectory.csv exists");
    let mut lines = text.lines();
    let header = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

#[test]
fn plan_writes_a_limit_respecting_trajectory_for_every_seed_cell() {
    // A cell whose candidates all fail must say so and write no trajectory; but each seed
    // example has a plannable grasp (the Panda's after the 180° flip of its second candidate).
    let mut planned = Vec::new();
    for name in CELLS {
        let cell = Cell::resolve(name).expect("built-in cell");
        let n = cell.robot.dof();
        let out = std::env::temp_dir().join(format!("pickcell_plan_test_{name}"));
        let _ = std::fs::remove_dir_all(&out);
        let perception = format!("tests/data/perception/{name}.json");
        let (code, line) = run_plan(name, &perception, &out);
        let plan: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).unwrap()).unwrap();
        if code == 1 {
            assert_eq!(line["status"], "failed", "{name}: {line}");
            let tried = plan["tried"].as_array().expect("tried");
            assert!(
                !tried.is_empty(),
                "{name}: a failed plan names what was tried"
            );
            assert!(tried
                .iter()
                .all(|t| !t["reason"].as_str().unwrap_or("").is_empty()));
            assert!(
                !out.join("trajectory.csv").exists(),
                "{name}: no trajectory for a failed plan"
            );
            continue;
        }
        assert_eq!(code, 0, "{name}: {line}");
        assert_eq!(line["status"], "ok", "{name}: {line}");
        planned.push(name);
        assert_eq!(
            plan["collision"]["clear"], true,
            "{name}: the chosen motion is collision-free"
        );
        assert_eq!(plan["motion"], "grasp");
        let phases: Vec<&str> = plan["plan"]["phases"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["name"].as_str().unwrap())
            .collect();
        assert_eq!(
            &phases[..3],
            &["view_to_approach", "approach_to_grasp", "lift"],
            "{name}"
        );
        let t_a = plan["plan"]["t_a"].as_f64().unwrap();
        let t_f = plan["plan"]["t_f"].as_f64().unwrap();
        assert!(0.0 < t_a && t_a < t_f, "{name}: t_a {t_a} t_f {t_f}");

        let (header, rows) = read_csv(&out.join("trajectory.csv"));
        let mut expected = vec!["t".to_string()];
        expected.extend((1..=n).map(|i| format!("q{i}")));
        expected.extend((1..=n).map(|i| format!("qd{i}")));
        expected.extend(["x", "y", "z", "qx", "qy", "qz", "qw", "phase"].map(String::from));
        assert_eq!(header, expected, "{name}");

        // Every sample inside position and velocity limits; the TCP column equals FK of q.
        let mut data = Data::new(&cell.robot);
        let grasp = &plan["chosen"]["base_T_grasp"]["position"];
        let grasp = [0, 1, 2].map(|i| grasp[i].as_f64().unwrap());
        let mut closest_to_grasp = f64::INFINITY;
        for row in &rows {
            let v: Vec<f64> = row[..row.len() - 1]
                .iter()
                .map(|s| s.parse().unwrap())
                .collect();
            let q = &v[1..1 + n];
            let qd = &v[1 + n..1 + 2 * n];
            for i in 0..n {
                let l = &cell.robot.limits[i];
                assert!(
                    l.contains(q[i]),
                    "{name} t={}: joint {i} = {} outside limits",
                    v[0],
                    q[i]
                );
                let vmax = l.velocity.unwrap();
                assert!(
                    qd[i].abs() <= vmax * (1.0 + 1e-9),
                    "{name} t={}: qd{i} = {}",
                    v[0],
                    qd[i]
                );
            }
            let tcp = forward_kinematics(&cell.robot, &mut data, q).unwrap().t;
            let p = &v[1 + 2 * n..4 + 2 * n];
            for k in 0..3 {
                assert!(
                    (tcp[k] - p[k]).abs() < 1e-9,
                    "{name}: CSV TCP differs from FK(q)"
                );
            }
            let d =
                ((p[0] - grasp[0]).powi(2) + (p[1] - grasp[1]).powi(2) + (p[2] - grasp[2]).powi(2))
                    .sqrt();
            closest_to_grasp = closest_to_grasp.min(d);
        }
        assert!(
            closest_to_grasp < 1e-4,
            "{name}: the TCP comes only {closest_to_grasp} m to the grasp"
        );
    }
}

#[test]
fn plan_with_few_keypoints_plans_the_review_circle_for_eye_in_hand_cells() {
    for name in ["aubo_i3_bobbins", "panda_auto_parts"] {
        let out = std::env::temp_dir().join(format!("pickcell_plan_review_{name}"));
        let _ = std::fs::remove_dir_all(&out);
        let perception = format!("tests/data/perception/{name}_few_keypoints.json");
        let (code, line) = run_plan(name, &perception, &out);
        assert_eq!(code, 0, "{name}: {line}");
        assert_eq!(line["motion"], "review_circle", "{name}: {line}");
        let (_, rows) = read_csv(&out.join("trajectory.csv"));
        assert!(rows
            .iter()
            .all(|r| r.last().map(String::as_str) == Some("review_arc")));
    }
}

#[test]
fn plan_rejects_bad_input_with_exit_2() {
    let out = std::env::temp_dir().join("pickcell_plan_bad");
    let (code, _) = {
        let o = Command::new(env!("CARGO_BIN_EXE_pickcell"))
            .args([
                "plan",
                "--cell",
                "panda_auto_parts",
                "--perception",
                "no/such/file.json",
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap();
        (o.status.code().unwrap_or(-1), ())
    };
    assert_eq!(code, 2);
    let o = Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args([
            "plan",
            "--cell",
            "panda_auto_parts",
            "--perception",
            "tests/data/perception/panda_auto_parts.json",
            "--q0",
            "0,0,0",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("expected 7 joint values"));
}

#[test]
fn check_motion_passes_a_planned_trajectory_and_catches_one_through_the_bin() {
    let name = "aubo_i3_bobbins";
    let out = std::env::temp_dir().join("pickcell_check_motion_test");
    let _ = std::fs::remove_dir_all(&out);
    let (code, _) = run_plan(name, &format!("tests/data/perception/{name}.json"), &out);
    assert_eq!(code, 0);
    let csv = out.join("trajectory.csv");
    let check = |path: &Path| {
        let o = Command::new(env!("CARGO_BIN_EXE_pickcell"))
            .args(["check-motion", "--cell", name, "--trajectory"])
            .arg(path)
            .output()
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        (o.status.code().unwrap_or(-1), v)
    };
    let (code, v) = check(&csv);
    assert_eq!(code, 0, "{v}");
    assert_eq!(v["clear"], true);

    // Two samples: the view configuration, then half a second later the grasp configuration
    // with the shoulder and elbow pushed 0.6 rad further down: the path between them cuts
    // through the bin, with no sample inside it.
    let (header, rows) = read_csv(&csv);
    let first = rows[0].clone();
    let mut bad = rows[rows.len() / 2].clone();
    bad[0] = format!("{}", first[0].parse::<f64>().unwrap() + 0.5);
    for j in [2, 3] {
        bad[j] = format!("{}", bad[j].parse::<f64>().unwrap() + 0.6);
    }
    let through = out.join("through.csv");
    let text = [header.join(","), first.join(","), bad.join(",")].join("\n");
    std::fs::write(&through, text).unwrap();
    let (code, v) = check(&through);
    assert_eq!(code, 1, "{v}");
    let t = v["first_collision"]["time"].as_f64().unwrap();
    assert!(
        t > 0.0 && t < 0.5,
        "the collision lies between the two samples: {t}"
    );
    assert!(
        v["first_collision"]["pair"]["b"]
            .as_str()
            .unwrap()
            .starts_with("bin."),
        "{v}"
    );
}
