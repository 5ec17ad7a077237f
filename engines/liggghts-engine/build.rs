//! Links the LIGGGHTS shared library of Debian's `libliggghts-dev` (`libliggghts.so`).
//! The few C functions used are declared by hand in `src/ffi.rs` (no bindgen).
//!
//! Without the library the crate still builds, with `cfg(liggghts_missing)`: the engine then
//! refuses to start, saying how to install it, and the tests skip with that reason.

use std::path::Path;

/// Where Debian puts the unversioned link name (`libliggghts-dev` 3.8.0+repack1).
const DEBIAN_LIB_DIRS: &[&str] = &[
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib",
];

fn main() {
    println!("cargo:rerun-if-env-changed=LIGGGHTS_LIB_DIR");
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
    match dir {
        Some(d) => {
            println!("cargo:rerun-if-changed={d}/libliggghts.so");
            println!("cargo:rustc-link-search=native={d}");
            println!("cargo:rustc-link-lib=dylib=liggghts");
        }
        None => {
            for d in DEBIAN_LIB_DIRS {
                println!("cargo:rerun-if-changed={d}/libliggghts.so");
            }
            println!(
                "cargo:warning=libliggghts.so not found: liggghts-engine is built without LIGGGHTS and will refuse to run \
                 (install it with scripts/install-liggghts, or set LIGGGHTS_LIB_DIR)"
            );
            println!("cargo:rustc-cfg=liggghts_missing");
        }
    }
}
