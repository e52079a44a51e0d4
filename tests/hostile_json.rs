//! Hostile JSON text: a perception file whose string holds a backslash before a multi-byte
//! character panicked in the NaN pre-pass (it sliced the text mid-character); it must be
//! refused with exit 2.

use std::process::Command;

#[test]
fn a_backslash_before_a_multibyte_character_is_refused_not_a_panic() {
    let dir = std::env::temp_dir().join("pickcell_hostile_json");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("perception.json");
    let good = std::fs::read_to_string("tests/data/perception/panda_auto_parts.json").unwrap();
    // Put "\é" into the first string value of the file.
    let bad = good.replacen("\"class\": \"", "\"class\": \"\\é", 1);
    assert_ne!(bad, good);
    std::fs::write(&path, bad).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args(["grasps", "--cell", "panda_auto_parts", "--perception"])
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

fn fk_on(urdf: &str, name: &str) -> (Option<i32>, String) {
    let dir = std::env::temp_dir().join("pickcell_hostile_urdf");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, urdf).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args(["fk", "--robot"])
        .arg(&path)
        .args(["--base", "base_link", "--tip", "tool0", "--q", "0"])
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

/// 100 000 nested elements overflowed the XML parser's stack (SIGSEGV); an entity bomb would
/// expand without bound. Both are refused with exit 2, naming the problem.
#[test]
fn a_deeply_nested_or_entity_laden_urdf_is_refused_with_exit_2() {
    let n = 100_000;
    let deep = format!(
        "<robot name=\"r\">{}{}</robot>",
        "<a>".repeat(n),
        "</a>".repeat(n)
    );
    let (code, stderr) = fk_on(&deep, "deep.urdf");
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("nest deeper"), "{stderr}");
    let bomb = r#"<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;">]>
<robot name="&lol2;"><link name="base_link"/></robot>"#;
    let (code, stderr) = fk_on(bomb, "bomb.urdf");
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("document type declaration"), "{stderr}");
}

fn plan_into(out: &std::path::Path, perception: &str) -> (Option<i32>, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args([
            "plan",
            "--cell",
            "aubo_i3_bobbins",
            "--no-plots",
            "--perception",
            perception,
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

/// An earlier plan's trajectory.csv must not be left beside a new plan.json, and an --out that
/// cannot be a directory is refused before any work, naming --out.
#[test]
fn a_new_plan_replaces_every_file_of_an_older_one_and_a_bad_out_is_refused_first() {
    let out = std::env::temp_dir().join("pickcell_hostile_plan_out");
    let _ = std::fs::remove_dir_all(&out);
    let (code, e) = plan_into(&out, "tests/data/perception/aubo_i3_bobbins.json");
    assert_eq!(code, Some(0), "{e}");
    assert!(out.join("trajectory.csv").exists());
    // A perception file the planner refuses: nothing of the older plan may remain.
    let bad = out.join("bad.json");
    std::fs::write(&bad, "{\"camera\": 1}").unwrap();
    let (code, e) = plan_into(&out, bad.to_str().unwrap());
    assert_eq!(code, Some(2), "{e}");
    // Refused before the old files are touched: they still belong together.
    assert!(out.join("plan.json").exists() && out.join("trajectory.csv").exists());
    // A plan that plans nothing (every object's keypoints dropped) leaves no trajectory.
    let none = out.join("none.json");
    let text = std::fs::read_to_string("tests/data/perception/aubo_i3_bobbins.json").unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["objects"] = serde_json::json!([]);
    if let Some(d) = v.get_mut("depth") {
        d["path"] = serde_json::json!(std::fs::canonicalize(
            "tests/data/perception/aubo_i3_bobbins_depth.png"
        )
        .unwrap());
    }
    std::fs::write(&none, v.to_string()).unwrap();
    let (code, e) = plan_into(&out, none.to_str().unwrap());
    assert_eq!(code, Some(1), "{e}");
    assert!(out.join("plan.json").exists());
    assert!(
        !out.join("trajectory.csv").exists(),
        "a stale trajectory.csv was left"
    );
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp-")), "{names:?}");
    // --out through a regular file.
    let file = out.join("plan.json");
    let (code, e) = plan_into(
        &file.join("sub"),
        "tests/data/perception/aubo_i3_bobbins.json",
    );
    assert_eq!(code, Some(2), "{e}");
    assert!(e.contains("--out"), "{e}");
}
