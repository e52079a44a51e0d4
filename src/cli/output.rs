//! Output files of a run: the directory is checked for writability before any work, an older
//! run's files are removed before anything new is written, and each file is written whole to a
//! temporary name and renamed into place, so a failed or killed run leaves nothing that looks
//! complete.

use super::CliError;
use std::path::Path;

/// Creates `dir` if missing and proves it writable by writing and removing a probe file.
pub fn prepare_dir(dir: &Path, flag: &str) -> Result<(), CliError> {
    let bad = |what: String, e: std::io::Error| {
        CliError::BadInput(format!("{flag} {}: {what}: {e}", dir.display()))
    };
    std::fs::create_dir_all(dir).map_err(|e| bad("cannot create the directory".into(), e))?;
    let probe = dir.join(format!(".pickcell-probe-{}", std::process::id()));
    std::fs::write(&probe, b"probe").map_err(|e| bad("cannot write into it".into(), e))?;
    std::fs::remove_file(&probe).map_err(|e| bad("cannot remove a file in it".into(), e))
}

/// Removes the files `names` in `dir` left by an earlier run.
pub fn remove_old(dir: &Path, names: &[&str]) -> Result<(), CliError> {
    for name in names {
        let p = dir.join(name);
        match std::fs::remove_file(&p) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(write_error(&p, e)),
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CliError> {
    crate::files::write_atomic(path, bytes).map_err(|e| write_error(path, e))
}

fn write_error(path: &Path, e: std::io::Error) -> CliError {
    CliError::Output(format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_atomic_write_replaces_the_file_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("pickcell_output_{}", std::process::id()));
        prepare_dir(&dir, "--out").unwrap();
        let p = dir.join("a.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().collect();
        assert_eq!(left.len(), 1, "{left:?}");
        remove_old(&dir, &["a.json", "missing.json"]).unwrap();
        assert!(!p.exists());
        // A path through a regular file cannot be an output directory.
        let file = dir.join("f");
        std::fs::write(&file, b"x").unwrap();
        assert!(prepare_dir(&file.join("sub"), "--out").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
