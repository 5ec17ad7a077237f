//! What the engine's test files share: the skip without LIGGGHTS, the paths, the main
//! workspace's binaries.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

pub fn skip() -> bool {
    if liggghts_engine::ffi::LINKED {
        return false;
    }
    // CI sets CFDDEM_REQUIRE_ENGINES (tests/src/lib.rs): there a skip is a failure.
    assert!(
        std::env::var_os("CFDDEM_REQUIRE_ENGINES").is_none_or(|v| v == "0"),
        "liggghts-engine tests: this build has no libliggghts.so and CFDDEM_REQUIRE_ENGINES \
         forbids skipping; {}",
        liggghts_engine::ffi::INSTALL_HINT
    );
    // Straight to stderr, past the harness's capture, so that the reason is seen.
    let _ = writeln!(
        std::io::stderr(),
        "liggghts-engine tests: skipped: this build has no libliggghts.so; {}",
        liggghts_engine::ffi::INSTALL_HINT
    );
    true
}

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

pub fn engine() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_liggghts-engine"))
}

/// The main workspace's release binaries (runner, fluid-solver, dem-solver, conformance),
/// built as scripts/run-case builds them, into the main target folder.
pub fn main_binaries() -> PathBuf {
    let root = root();
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .env_remove("CARGO_TARGET_DIR")
        .args(["build", "--release", "--quiet", "--manifest-path"])
        .arg(root.join("Cargo.toml"))
        .args([
            "-p",
            "cfddem-tools",
            "-p",
            "fluid-solver",
            "-p",
            "dem-solver",
            "--bins",
        ])
        .status()
        .expect("cargo runs");
    assert!(
        status.success(),
        "building the main workspace's binaries failed"
    );
    root.join("target/release")
}

pub fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `mpirun` with the flags `scripts/run-case --dem-ranks N` gives it, then this build's engine.
#[allow(dead_code)] // not every test file runs on several ranks
pub fn mpirun(ranks: usize) -> String {
    let mut words = vec!["mpirun", "--bind-to", "none"];
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        words.push("--allow-run-as-root");
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if ranks > cores {
        words.push("--oversubscribe");
    }
    format!("{} -np {ranks} {}", words.join(" "), engine().display())
}

/// Runs `scene` through the main workspace's runner (`bin`) into `out` with the DEM command
/// `dem` and the runner's `extra` arguments; panics with the runner's log if the run fails.
#[allow(dead_code)] // not every test file runs the runner
pub fn run_with_dem(bin: &Path, scene: &Path, out: &Path, extra: &[&str], dem: &str) {
    let output = std::process::Command::new(bin.join("cfddem-run"))
        .arg(scene)
        .arg("--out")
        .arg(out)
        .args(extra)
        .arg("--dem")
        .arg(dem)
        .output()
        .expect("the runner starts");
    assert!(
        output.status.success(),
        "run with --dem {dem:?} failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
}
