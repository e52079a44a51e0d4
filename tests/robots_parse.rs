//! Every file shipped in `robots/` parses, and the built-in robots carry what the controller
//! needs: the right DoF, velocity and acceleration limits on every joint (jerk on the Panda),
//! and collision primitives (no meshes) on every chain link.
//!
//! Cell configurations (`cell_configs/*.toml`) are tested with the config parser's own code.

use pickcell::model::{LimitsFile, RobotModel, ShapeGeometry, BUILTIN_ROBOTS};
use std::path::{Path, PathBuf};

fn robots_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("robots")
}

fn files_with_extension(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some(ext))
        .collect();
    v.sort();
    v
}

#[test]
fn every_urdf_in_robots_loads_with_its_builtin_chain() {
    let files = files_with_extension(&robots_dir(), "urdf");
    assert!(!files.is_empty(), "no URDF in robots/");
    for path in &files {
        let stem = path.file_stem().unwrap().to_str().unwrap();
        let b = BUILTIN_ROBOTS.iter().find(|b| b.name == stem).unwrap_or_else(|| {
            panic!(
                "{}: no BUILTIN_ROBOTS entry named '{stem}'; add one (or teach this test the chain)",
                path.display()
            )
        });
        let m = RobotModel::from_urdf_file(path, b.base, b.flange)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(m.base, b.base);
        assert_eq!(m.tip, b.flange);
        // The file on disk is the text compiled into the binary.
        let text = std::fs::read_to_string(path).unwrap();
        assert!(
            text == b.urdf,
            "{}: differs from the built-in text (rebuild?)",
            path.display()
        );
    }
    // And every built-in robot has its file.
    for b in &BUILTIN_ROBOTS {
        assert!(
            files.iter().any(|p| p.file_stem().unwrap() == b.name),
            "built-in '{}' has no robots/{}.urdf",
            b.name,
            b.name
        );
    }
}

#[test]
fn limits_toml_parses_and_names_only_real_joints() {
    let path = robots_dir().join("limits.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let limits = LimitsFile::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    for (robot, extra) in &limits.0 {
        let b = BUILTIN_ROBOTS
            .iter()
            .find(|b| b.name == robot)
            .unwrap_or_else(|| panic!("limits.toml: [{robot}] is not a built-in robot"));
        assert!(
            !extra.source.trim().is_empty(),
            "limits.toml: [{robot}] has no source"
        );
        // Loading filters the side file to the joints on the chain, so a misspelt joint name
        // would be dropped silently: check the names against the URDF here.
        let m = RobotModel::from_urdf_str(b.urdf, b.base, b.flange).unwrap();
        for joint in extra.joints.keys() {
            assert!(
                m.joint_names.contains(joint),
                "limits.toml: [{robot}.joints.{joint}] is not a joint of the chain ({})",
                m.joint_names.join(", ")
            );
        }
    }
}

#[test]
fn builtin_robots_have_dof_and_limits() {
    for (name, dof) in [("panda", 7), ("aubo_i3", 6), ("vs6556", 6)] {
        let m = RobotModel::builtin(name).unwrap();
        assert_eq!(m.dof(), dof, "{name}");
        assert_eq!(m.name, name);
        for (j, l) in m.joint_names.iter().zip(&m.limits) {
            assert!(
                l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper,
                "{name}.{j}: position limits [{}, {}]",
                l.lower,
                l.upper
            );
            let v = l
                .velocity
                .unwrap_or_else(|| panic!("{name}.{j}: no velocity limit"));
            assert!(v.is_finite() && v > 0.0, "{name}.{j}: velocity {v}");
            let a = l
                .acceleration
                .unwrap_or_else(|| panic!("{name}.{j}: no acceleration limit"));
            assert!(a.is_finite() && a > 0.0, "{name}.{j}: acceleration {a}");
            if name == "panda" {
                let jerk = l
                    .jerk
                    .unwrap_or_else(|| panic!("{name}.{j}: no jerk limit"));
                assert!(jerk.is_finite() && jerk > 0.0, "{name}.{j}: jerk {jerk}");
            }
        }
    }
}

#[test]
fn builtin_chain_links_have_collision_primitives_and_no_meshes() {
    for b in &BUILTIN_ROBOTS {
        let m = RobotModel::builtin(b.name).unwrap();
        assert_eq!(m.links.first().map(|l| l.name.as_str()), Some(b.base));
        assert_eq!(m.links.last().map(|l| l.name.as_str()), Some(b.flange));
        for l in &m.links {
            assert!(
                !l.shapes.is_empty(),
                "{}: link '{}' has no collision primitive",
                b.name,
                l.name
            );
            for s in &l.shapes {
                let ok = match &s.geometry {
                    ShapeGeometry::Mesh { filename } => {
                        panic!(
                            "{}: link '{}' has a mesh collision ({filename})",
                            b.name, l.name
                        )
                    }
                    ShapeGeometry::Box { size } => size.iter().all(|v| v.is_finite() && *v > 0.0),
                    ShapeGeometry::Cylinder { radius, length } => *radius > 0.0 && *length > 0.0,
                    // A capsule's cylinder part may be 0 (a sphere).
                    ShapeGeometry::Capsule { radius, length } => *radius > 0.0 && *length >= 0.0,
                    ShapeGeometry::Sphere { radius } => *radius > 0.0,
                };
                assert!(
                    ok,
                    "{}: link '{}' has a degenerate shape {:?}",
                    b.name, l.name, s.geometry
                );
                assert!(
                    s.link_T_shape
                        .t
                        .iter()
                        .chain(s.link_T_shape.r.iter())
                        .all(|v| v.is_finite()),
                    "{}: link '{}': shape pose not finite",
                    b.name,
                    l.name
                );
            }
        }
    }
}

#[test]
fn builtin_models_load_without_warnings() {
    // Warnings are for user URDFs with missing data; the shipped robots have everything.
    for b in &BUILTIN_ROBOTS {
        let m = RobotModel::builtin(b.name).unwrap();
        assert!(m.warnings.is_empty(), "{}: {:?}", b.name, m.warnings);
    }
}
