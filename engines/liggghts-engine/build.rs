//! Links the LIGGGHTS shared library of Debian's `libliggghts-dev` (`libliggghts.so`).
//! The few C functions used are declared by hand in `src/ffi.rs` (no bindgen).

use std::path::Path;

/// Where Debian puts the unversioned link name (`libliggghts-dev` 3.8.0+repack1).
const DEBIAN_LIB_DIRS: &[&str] = &["/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib"];

fn main() {
    println!("cargo:rerun-if-env-changed=LIGGGHTS_LIB_DIR");
    let dir = std::env::var("LIGGGHTS_LIB_DIR").ok().or_else(|| {
        DEBIAN_LIB_DIRS
            .iter()
            .find(|d| Path::new(d).join("libliggghts.so").exists())
            .map(|d| d.to_string())
    });
    match dir {
        Some(d) => {
            println!("cargo:rustc-link-search=native={d}");
            println!("cargo:rustc-link-lib=dylib=liggghts");
        }
        None => panic!(
            "liggghts-engine: libliggghts.so not found: install Debian's LIGGGHTS library \
             (scripts/install-liggghts, or apt-get install -y --no-install-recommends liggghts libliggghts-dev), \
             or set LIGGGHTS_LIB_DIR"
        ),
    }
}
