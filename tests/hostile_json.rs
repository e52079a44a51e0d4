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
