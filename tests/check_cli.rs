//! `pickcell check CONFIG` refuses (exit 2) every cell that `plan` or `sim` would refuse, listing
//! every problem at once with its key path, and passes the cells both run. The cells here are
//! the seed Panda cell with its robot given as a URDF file (a copy of robots/panda.urdf),
//! without and with acceleration limits, and with mesh collision geometry on one link.

use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn pickcell(args: &[&str]) -> (i32, serde_json::Value, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let v = serde_json::from_str(stdout.trim()).unwrap_or(serde_json::Value::Null);
    (
        out.status.code().unwrap_or(-1),
        v,
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

/// A scratch directory with `robots/panda.urdf` and `robots/panda_mesh.urdf` (panda_link3's
/// collision capsule replaced by a mesh).
struct Dir(PathBuf);

impl Dir {
    fn new(name: &str) -> Dir {
        let d = std::env::temp_dir().join(format!("pickcell_check_{name}_{}", std::process::id()));
        std::fs::create_dir_all(d.join("robots")).unwrap();
        let urdf = std::fs::read_to_string(root().join("robots/panda.urdf")).unwrap();
        std::fs::write(d.join("robots/panda.urdf"), &urdf).unwrap();
        let start = urdf.find("<link name=\"panda_link3\">").unwrap();
        let at = start + urdf[start..].find("<collision").unwrap();
        let capsule = at + urdf[at..].find("<capsule").unwrap();
        let end = capsule + urdf[capsule..].find("/>").unwrap() + 2;
        let mesh = format!(
            "{}<mesh filename=\"package://franka_description/meshes/collision/link3.stl\"/>{}",
            &urdf[..capsule],
            &urdf[end..]
        );
        std::fs::write(d.join("robots/panda_mesh.urdf"), mesh).unwrap();
        Dir(d)
    }

    fn write(&self, name: &str, text: &str) -> String {
        let p = self.0.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    }
}

impl Drop for Dir {
    fn drop(&mut self) {
        std::fs::remove_dir_all(&self.0).ok();
    }
}

/// The Panda's accelerations and jerks, as robots/limits.toml gives them.
const PANDA_RATES: [(f64, f64); 7] = [
    (15.0, 7500.0),
    (7.5, 3750.0),
    (10.0, 5000.0),
    (12.5, 6250.0),
    (15.0, 7500.0),
    (20.0, 10000.0),
    (20.0, 10000.0),
];

/// The seed Panda cell with `robot` as its `[robot]` table (before `world_T_base`) and `extra`
/// appended after the `[robot]` section.
fn panda_cell(robot: &str, extra: &str) -> String {
    let text = std::fs::read_to_string(root().join("cell_configs/panda_auto_parts.toml")).unwrap();
    let text = text.replace("builtin = \"panda\"", robot);
    let start = text.find("[robot]").unwrap();
    let end = start + 1 + text[start + 1..].find("\n[").unwrap();
    format!("{}\n{extra}\n{}", &text[..end], &text[end..])
}

fn urdf_robot(file: &str) -> String {
    format!("urdf = \"robots/{file}\"\nbase = \"panda_link0\"\ntip = \"panda_link8\"")
}

fn joint_limits() -> String {
    PANDA_RATES
        .iter()
        .enumerate()
        .map(|(i, (a, j))| {
            format!(
                "[robot.joint_limits.panda_joint{}]\nacceleration = {a}\njerk = {j}\n",
                i + 1
            )
        })
        .collect()
}

fn problems(v: &serde_json::Value) -> Vec<String> {
    v["problems"]
        .as_array()
        .unwrap_or(&Vec::new())
        .iter()
        .map(|p| p.as_str().unwrap_or("").to_string())
        .collect()
}

fn plan(cell: &str, out: &Path) -> i32 {
    let (code, _, _) = pickcell(&[
        "plan",
        "--cell",
        cell,
        "--perception",
        // One part with no neighbours: it plans (in the full example every planned grasp of
        // the best part lifts it into its neighbour, so nothing plans there).
        "tests/data/perception/panda_auto_parts_readme.json",
        "--out",
        out.to_str().unwrap(),
        "--no-plots",
    ]);
    code
}

#[test]
fn check_refuses_a_urdf_cell_without_acceleration_limits_naming_every_joint() {
    let dir = Dir::new("accel");
    let cell = dir.write("cell.toml", &panda_cell(&urdf_robot("panda.urdf"), ""));
    // plan refuses it (it tracks every sample against the acceleration limits) ...
    assert_eq!(plan(&cell, &dir.0.join("out")), 2);
    // ... and so does check, with every joint named under the robot's key.
    let (code, v, err) = pickcell(&["check", &cell]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(v["valid"], false);
    let p = problems(&v);
    for i in 1..=7 {
        assert!(
            p.iter().any(|s| s.starts_with("robot.urdf:")
                && s.contains(&format!("'panda_joint{i}'"))
                && s.contains("acceleration")),
            "joint {i} not named: {p:?}"
        );
    }
}

#[test]
fn check_refuses_a_cell_with_mesh_collision_geometry() {
    let dir = Dir::new("mesh");
    let text = panda_cell(&urdf_robot("panda_mesh.urdf"), &joint_limits());
    let cell = dir.write("cell.toml", &text);
    assert_eq!(plan(&cell, &dir.0.join("out")), 2);
    let (code, v, err) = pickcell(&["check", &cell]);
    assert_eq!(code, 2, "{err}");
    let p = problems(&v);
    assert_eq!(p.len(), 1, "{p:?}");
    assert!(
        p[0].starts_with("robot.urdf:") && p[0].contains("panda_link3") && p[0].contains("mesh"),
        "{p:?}"
    );
}

#[test]
fn check_lists_every_problem_at_once() {
    // No acceleration limits and a mesh link: all eight problems in one run.
    let dir = Dir::new("all");
    let cell = dir.write("cell.toml", &panda_cell(&urdf_robot("panda_mesh.urdf"), ""));
    let (code, v, _) = pickcell(&["check", &cell]);
    assert_eq!(code, 2);
    let p = problems(&v);
    assert_eq!(
        p.iter().filter(|s| s.contains("acceleration")).count(),
        7,
        "{p:?}"
    );
    assert_eq!(p.iter().filter(|s| s.contains("mesh")).count(), 1, "{p:?}");
    assert!(p.iter().all(|s| s.starts_with("robot.urdf:")), "{p:?}");
}

#[test]
fn a_urdf_cell_with_joint_limits_in_its_config_checks_and_plans_like_the_built_in_robot() {
    let dir = Dir::new("limits");
    let cell = dir.write(
        "cell.toml",
        &panda_cell(&urdf_robot("panda.urdf"), &joint_limits()),
    );
    let (code, v, err) = pickcell(&["check", &cell]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(v["valid"], true);
    assert_eq!(
        v["robot"]["spec"]["joint_limits"]["panda_joint2"]["acceleration"],
        7.5
    );
    // The same plan as the built-in Panda's: the same limits, the same trajectory.
    let (a, b) = (dir.0.join("urdf"), dir.0.join("builtin"));
    assert_eq!(plan(&cell, &a), 0);
    assert_eq!(plan("panda_auto_parts", &b), 0);
    let read = |d: &Path| std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
    assert!(read(&a) == read(&b), "the URDF cell's trajectory differs");
}

#[test]
fn bad_joint_limits_are_refused_with_their_key_paths() {
    let dir = Dir::new("badlimits");
    let limits = "[robot.joint_limits.panda_joint1]\nacceleration = -1.0\njerk = 0.0\n\
                  [robot.joint_limits.panda_joint9]\nacceleration = 1.0\n\
                  [robot.joint_limits.panda_joint2]\njerk = 10.0\nspeed = 3.0\n";
    let cell = dir.write("cell.toml", &panda_cell(&urdf_robot("panda.urdf"), limits));
    let (code, v, _) = pickcell(&["check", &cell]);
    assert_eq!(code, 2);
    let p = problems(&v);
    for want in [
        "robot.joint_limits.panda_joint1.acceleration: must be a positive finite number",
        "robot.joint_limits.panda_joint1.jerk: must be a positive finite number",
        "robot.joint_limits.panda_joint2.acceleration: missing",
        "robot.joint_limits.panda_joint2.speed: unknown key",
    ] {
        assert!(p.iter().any(|s| s.starts_with(want)), "{want}: {p:?}");
    }
    // Joint names are checked against the chain once the values are good.
    let cell = dir.write(
        "cell2.toml",
        &panda_cell(
            &urdf_robot("panda.urdf"),
            &format!(
                "{}[robot.joint_limits.panda_joint9]\nacceleration = 1.0\n",
                joint_limits()
            ),
        ),
    );
    let (code, v, _) = pickcell(&["check", &cell]);
    assert_eq!(code, 2);
    assert!(
        problems(&v)
            .iter()
            .any(|s| s.starts_with("robot.joint_limits.panda_joint9: no joint")),
        "{v}"
    );
    // A built-in robot takes its limits from robots/limits.toml.
    let cell = dir.write(
        "cell3.toml",
        &panda_cell(
            "builtin = \"panda\"",
            "[robot.joint_limits.panda_joint1]\nacceleration = 1.0\n",
        ),
    );
    let (code, v, _) = pickcell(&["check", &cell]);
    assert_eq!(code, 2);
    assert!(
        problems(&v)
            .iter()
            .any(|s| s.starts_with("robot.joint_limits: only for robot.urdf")),
        "{v}"
    );
}
