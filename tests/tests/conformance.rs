//! The protocol conformance kit (`cfddem_tools::conformance`, bin `conformance`) against
//! every engine we ship, and the second-language engine on the settling validation: a fluid
//! engine written in Python from PROTOCOL.md alone, coupled to dem-solver.

use cfddem_tests::*;

#[test]
fn fluid_solver_passes_the_conformance_kit() {
    assert_passes_the_kit("--fluid", bin("fluid-solver").to_str().unwrap());
}

#[test]
fn dem_solver_passes_the_conformance_kit() {
    assert_passes_the_kit("--dem", bin("dem-solver").to_str().unwrap());
}

#[test]
fn python_prescribed_flow_engine_passes_the_conformance_kit() {
    if let Some(reason) = python_engine_unavailable() {
        return print_skip(
            "python_prescribed_flow_engine_passes_the_conformance_kit",
            &reason,
        );
    }
    assert_passes_the_kit("--fluid", python_engine().to_str().unwrap());
}

/// The kit fails an engine that does not speak the protocol, naming it: a kit that passes
/// everything would prove nothing.
#[test]
fn the_kit_fails_an_engine_that_is_not_one() {
    // The kit's scene with a 2 s connect timeout, so that the kit gives up quickly.
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("quick.toml");
    let text = cfddem_tools::conformance::KIT_SCENE
        .replace("connect_timeout_s = 10", "connect_timeout_s = 2");
    std::fs::write(&scene, text).unwrap();
    let o = conformance_kit(&["--fluid", "/bin/true", "--case", scene.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("FAIL handshake [/bin/true]: the kit's handshake failed: peer fluid did not shake hands"), "{out}");
    // Without a handshake the other checks are not run, and say so.
    assert!(
        out.contains("FAIL clean-shutdown [/bin/true]: not run"),
        "{out}"
    );
}

/// The paper's settling validation with the Python fluid engine and dem-solver through the
/// runner: every particle at the Stokes terminal velocity within 0.5 % (as
/// `settling_particles_reach_the_stokes_terminal_velocity_through_the_runner`), a recording the
/// Rust tools read, and Fluid messages bit for bit those of the Rust fluid-solver (its replay
/// of the Python engine's recording finds no divergence).
#[test]
fn python_fluid_engine_and_dem_solver_reach_the_stokes_terminal_velocity() {
    if let Some(reason) = python_engine_unavailable() {
        return print_skip(
            "python_fluid_engine_and_dem_solver_reach_the_stokes_terminal_velocity",
            &reason,
        );
    }
    assert_settling_through(python_engine().to_str().unwrap(), "settle-python", "Python");
}
