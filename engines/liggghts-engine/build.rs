//! Links the LIGGGHTS shared library of Debian's `libliggghts-dev` (`libliggghts.so`) and
//! compiles the engine's MPI shim (`csrc/mpi_shim.c`) with the flags of OpenMPI's `mpicc`
//! (`mpicc --showme:compile`, `--showme:link`; Debian's `libopenmpi-dev`). The few C functions
//! used are declared by hand in `src/ffi.rs` and `src/mpi.rs` (no bindgen).
//!
//! Without the library or without `mpi.h` the crate still builds, with `cfg(liggghts_missing)`:
//! the engine then refuses to start, saying how to install them, and the tests skip with that
//! reason.

use std::path::Path;
use std::process::Command;

/// Where Debian puts the unversioned link name (`libliggghts-dev` 3.8.0+repack1).
const DEBIAN_LIB_DIRS: &[&str] = &[
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib",
];

const SHIM: &str = "csrc/mpi_shim.c";

/// The words `mpicc --showme:<what>` prints, or None without OpenMPI's wrapper.
fn showme(mpicc: &str, what: &str) -> Option<Vec<String>> {
    let out = Command::new(mpicc)
        .arg(format!("--showme:{what}"))
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    Some(
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .map(str::to_owned)
            .collect(),
    )
}

/// OpenMPI's compile and link words, if its `mpi.h` is installed.
fn mpi_flags() -> Option<(Vec<String>, Vec<String>)> {
    let mpicc = std::env::var("MPICC").unwrap_or_else(|_| "mpicc".to_owned());
    let compile = showme(&mpicc, "compile")?;
    let link = showme(&mpicc, "link")?;
    let has_header = compile
        .iter()
        .filter_map(|w| w.strip_prefix("-I"))
        .any(|d| Path::new(d).join("mpi.h").exists())
        || Path::new("/usr/include/mpi.h").exists();
    has_header.then_some((compile, link))
}

fn missing(what: &str) {
    for d in DEBIAN_LIB_DIRS {
        println!("cargo:rerun-if-changed={d}/libliggghts.so");
    }
    println!(
        "cargo:warning={what}: liggghts-engine is built without LIGGGHTS and will refuse to run \
         (install it with scripts/install-liggghts, or set LIGGGHTS_LIB_DIR)"
    );
    println!("cargo:rustc-cfg=liggghts_missing");
}

fn main() {
    println!("cargo:rerun-if-env-changed=LIGGGHTS_LIB_DIR");
    println!("cargo:rerun-if-env-changed=MPICC");
    println!("cargo:rerun-if-changed={SHIM}");
    println!("cargo::rustc-check-cfg=cfg(liggghts_missing)");
    // LIGGGHTS_LIB_DIR: look there only (a folder without the library builds the stub, which
    // is how the skip path is tried on a machine that has it).
    let candidates: Vec<String> = match std::env::var("LIGGGHTS_LIB_DIR") {
        Ok(d) => vec![d],
        Err(_) => DEBIAN_LIB_DIRS.iter().map(|d| d.to_string()).collect(),
    };
    let dir = candidates
        .into_iter()
        .find(|d| Path::new(d).join("libliggghts.so").exists());
    let Some(d) = dir else {
        return missing("libliggghts.so not found");
    };
    let Some((compile, link)) = mpi_flags() else {
        return missing("OpenMPI's mpi.h or mpicc not found (Debian's libopenmpi-dev)");
    };
    let mut shim = cc::Build::new();
    shim.file(SHIM).warnings(true);
    for w in &compile {
        match w.strip_prefix("-I") {
            Some(inc) => shim.include(inc),
            None => shim.flag(w),
        };
    }
    shim.compile("cfddem_mpi_shim");
    println!("cargo:rerun-if-changed={d}/libliggghts.so");
    println!("cargo:rustc-link-search=native={d}");
    println!("cargo:rustc-link-lib=dylib=liggghts");
    for w in &link {
        if let Some(dir) = w.strip_prefix("-L") {
            println!("cargo:rustc-link-search=native={dir}");
        } else if let Some(lib) = w.strip_prefix("-l") {
            println!("cargo:rustc-link-lib=dylib={lib}");
        } else {
            println!("cargo:rustc-link-arg={w}");
        }
    }
}
