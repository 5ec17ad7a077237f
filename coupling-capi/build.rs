//! Writes the C header `include/cfddem_coupling.h` from the crate's doc-commented items and the
//! protocol crate's record types (`coupling-protocol/src/messages.rs`), with cbindgen
//! (settings in `cbindgen.toml`). The header is committed, so that a C program can be built
//! against it without cargo; this script keeps it in step with the code, and writes it only
//! when its text changes.
//!
//! The sources are handed to cbindgen file by file (`with_src`), so that it runs no `cargo
//! metadata` inside the build.

use std::path::Path;

fn main() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let sources = [
        crate_dir.join("src/lib.rs"),
        crate_dir.join("../coupling-protocol/src/messages.rs"),
    ];
    let config_path = crate_dir.join("cbindgen.toml");
    for path in sources.iter().chain([&config_path]) {
        println!("cargo:rerun-if-changed={}", path.display());
    }
    let config = cbindgen::Config::from_file(&config_path)
        .unwrap_or_else(|e| panic!("{}: {e}", config_path.display()));
    let mut builder = cbindgen::Builder::new().with_config(config);
    for source in &sources {
        builder = builder.with_src(source);
    }
    let bindings = builder
        .generate()
        .unwrap_or_else(|e| panic!("cbindgen cannot generate the C header: {e}"));
    let mut text = Vec::new();
    bindings.write(&mut text);
    let header = crate_dir.join("include/cfddem_coupling.h");
    if std::fs::read(&header).ok().as_deref() != Some(&text[..]) {
        std::fs::write(&header, &text)
            .unwrap_or_else(|e| panic!("{}: cannot write the C header: {e}", header.display()));
    }
}
