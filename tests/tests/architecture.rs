//! The crate layout of docs/ARCHITECTURE.md, checked: every crate of the repository depends
//! only on the crates it may depend on. A new path dependency that breaks a rule (the fluid on
//! the DEM, the wire on the scene, an engine on the tools) fails here, naming the edge.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// Crate -> the repository's crates it may depend on (normal and build dependencies).
/// The integration-test crate may use anything and is not listed.
const ALLOWED: &[(&str, &[&str])] = &[
    ("coupling-protocol", &[]),
    // The force laws both DEM engines share (the Coulomb law of paper eq. 15): nothing of ours.
    ("particle-forces", &[]),
    ("cfddem-scene", &["coupling-protocol"]),
    // The C interface: the endpoint, and the scene it loads for the C side.
    ("coupling-capi", &["coupling-protocol", "cfddem-scene"]),
    ("engine-kit", &["coupling-protocol", "cfddem-scene"]),
    (
        "fluid-solver",
        &["coupling-protocol", "cfddem-scene", "engine-kit"],
    ),
    (
        "dem-solver",
        &[
            "coupling-protocol",
            "cfddem-scene",
            "engine-kit",
            "particle-forces",
        ],
    ),
    // The paper report measures pore throats with the DEM's observables; no other engine.
    (
        "cfddem-tools",
        &[
            "coupling-protocol",
            "cfddem-scene",
            "engine-kit",
            "dem-solver",
        ],
    ),
    // GPL engine, its own workspace: the wire, the scene, the kit and the shared force laws
    // only (never dem-solver).
    (
        "liggghts-engine",
        &[
            "coupling-protocol",
            "cfddem-scene",
            "engine-kit",
            "particle-forces",
        ],
    ),
];

/// Every package of the workspace at `manifest` and the repository-local crates it depends on
/// (path dependencies), with the dependency kind ("normal", "dev", "build").
fn local_dependencies(manifest: &Path) -> BTreeMap<String, Vec<(String, String)>> {
    let out = Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .arg("--manifest-path")
        .arg(manifest)
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "cargo metadata {}: {}",
        manifest.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata JSON");
    let mut deps = BTreeMap::new();
    for package in meta["packages"].as_array().expect("packages") {
        let name = package["name"].as_str().expect("name").to_owned();
        let local = package["dependencies"]
            .as_array()
            .expect("dependencies")
            .iter()
            .filter(|d| d["path"].is_string())
            .map(|d| {
                (
                    d["name"].as_str().expect("dep name").to_owned(),
                    d["kind"].as_str().unwrap_or("normal").to_owned(),
                )
            })
            .collect();
        deps.insert(name, local);
    }
    deps
}

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn check(deps: &BTreeMap<String, Vec<(String, String)>>) -> Vec<String> {
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    let mut broken = Vec::new();
    for (package, local) in deps {
        if package == "cfddem-tests" {
            continue;
        }
        let Some(may) = allowed.get(package.as_str()) else {
            broken.push(format!(
                "{package}: not in docs/ARCHITECTURE.md's table (add it there and here)"
            ));
            continue;
        };
        for (dep, kind) in local {
            // A test may build on a crate it must not depend on (e.g. the DEM's tests on a
            // scene); the rules are for what ships.
            if kind != "dev" && !may.contains(&dep.as_str()) {
                broken.push(format!("{package} depends on {dep}, which it must not"));
            }
        }
    }
    broken
}

#[test]
fn every_crate_depends_only_on_what_the_architecture_allows() {
    let mut deps = local_dependencies(&root().join("Cargo.toml"));
    deps.extend(local_dependencies(
        &root().join("engines/liggghts-engine/Cargo.toml"),
    ));
    for expected in ALLOWED.iter().map(|(name, _)| name) {
        assert!(
            deps.contains_key(*expected),
            "{expected} is not a package of the repository any more: update the table"
        );
    }
    let broken = check(&deps);
    assert!(broken.is_empty(), "{}", broken.join("\n"));
}

#[test]
fn the_check_refuses_a_forbidden_edge() {
    let mut deps = BTreeMap::new();
    deps.insert(
        "fluid-solver".to_owned(),
        vec![("dem-solver".to_owned(), "normal".to_owned())],
    );
    deps.insert(
        "coupling-protocol".to_owned(),
        vec![("cfddem-scene".to_owned(), "normal".to_owned())],
    );
    let broken = check(&deps);
    assert_eq!(broken.len(), 2, "{broken:?}");
    assert!(broken[0].contains("coupling-protocol depends on cfddem-scene"));
    assert!(broken[1].contains("fluid-solver depends on dem-solver"));
}
