//! What the runner leaves in a run's folder beside the engines' files: a fresh run takes an
//! empty folder only (`--force` empties an earlier run's).

use cfddem_tests::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every file and folder under `dir` with its bytes (folders: none).
fn tree(dir: &Path) -> BTreeMap<PathBuf, Option<Vec<u8>>> {
    let mut found = BTreeMap::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            found.insert(path.clone(), None);
            found.extend(tree(&path));
        } else {
            found.insert(path.clone(), Some(std::fs::read(&path).unwrap()));
        }
    }
    found
}

fn settling_into(out: &Path, extra: &[&str]) -> std::process::Output {
    let case = case("validation/settling-particles.toml");
    let mut args = vec![
        case.to_str().unwrap(),
        "--duration",
        "2e-3",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    run_case(&args)
}

/// Issue "a newcomer's first hour" item 10: a rerun into a folder that holds something is
/// refused (exit 2, one line naming the folder and both ways out) and the folder is left as it
/// was; --force empties an earlier run's folder, its stale snapshot included, and only such a
/// folder.
#[test]
fn a_non_empty_output_folder_is_refused_unchanged_and_force_replaces_a_runs_folder() {
    let dir = tempfile::tempdir().unwrap();
    let notes = dir.path().join("notes");
    std::fs::create_dir(&notes).unwrap();
    std::fs::write(notes.join("todo.txt"), "keep me").unwrap();
    let before = tree(&notes);
    let o = settling_into(&notes, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with(&format!(
            "run-case: error: {}: the output folder is not empty",
            notes.display()
        )) && err.contains("--force")
            && err.contains("--out"),
        "{err}"
    );
    assert_eq!(tree(&notes), before);
    // Not a run's folder: --force does not empty it either.
    let o = settling_into(&notes, &["--force"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("only a folder a run wrote"),
        "{}",
        stderr(&o)
    );
    assert_eq!(tree(&notes), before);

    // An earlier run's folder, with a snapshot beyond this run's end left by a longer one.
    let out = dir.path().join("run");
    let o = settling_into(&out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stale = out.join("particles/particles_000099.vtp");
    std::fs::copy(out.join("particles/particles_000000.vtp"), &stale).unwrap();
    let before = tree(&out);
    let o = settling_into(&out, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("the output folder is not empty"));
    assert_eq!(tree(&out), before, "a refused run changed the folder");

    let o = settling_into(&out, &["--force"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("--force: removed the"), "{err}");
    assert!(!stale.exists(), "the stale snapshot is still there");
    assert!(out.join("particles/particles_000000.vtp").exists());
    let pvd = std::fs::read_to_string(out.join("particles.pvd")).unwrap();
    assert!(!pvd.contains("particles_000099"), "{pvd}");
    assert_eq!(json(&out.join("run.json"))["exit_status"], "finished");
}
