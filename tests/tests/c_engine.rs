//! The C interface to the protocol (`coupling-capi`, coupling-protocol/PROTOCOL.md "The C
//! interface") through the engine that proves it: `coupling-capi/examples/c/uniform_fluid.c`,
//! plain C99 compiled here with the system `cc` against the built `libcfddem_coupling.so`. It
//! must pass the conformance kit, reach the Stokes terminal velocity on the settling
//! validation with dem-solver, and send the Fluid messages of the Rust fluid-solver bit for
//! bit (PROTOCOL.md section 11: the library builds every sample with the same
//! `FluidSample::for_particle`).

use cfddem_tests::*;
use std::path::PathBuf;

/// The compiled C engine, or `None` after a skip (no `cc`; a failure under
/// `CFDDEM_REQUIRE_ENGINES`, which CI sets).
fn c_engine(test: &str) -> Option<PathBuf> {
    if let Some(reason) = c_compiler_unavailable() {
        print_skip(test, &reason);
        return None;
    }
    Some(c_fluid_engine().unwrap_or_else(|e| panic!("{e}")))
}

#[test]
fn the_c_fluid_engine_passes_the_conformance_kit() {
    let Some(engine) = c_engine("the_c_fluid_engine_passes_the_conformance_kit") else {
        return;
    };
    let passed = assert_passes_the_kit("--fluid", engine.to_str().unwrap());
    assert_eq!(passed, cfddem_tools::conformance::CHECKS.len());
}

/// The paper's settling validation with the C engine and dem-solver through the runner: every
/// particle at the Stokes terminal velocity within 0.5 % (the tolerance of the Python
/// engine's test, `python_fluid_engine_and_dem_solver_reach_the_stokes_terminal_velocity`), a
/// complete recording, and fluid-solver's replay of it finding no divergence (bitwise).
#[test]
fn the_c_fluid_engine_and_dem_solver_reach_the_stokes_terminal_velocity() {
    let Some(engine) =
        c_engine("the_c_fluid_engine_and_dem_solver_reach_the_stokes_terminal_velocity")
    else {
        return;
    };
    let dir = assert_settling_through(engine.to_str().unwrap(), "settle-c", "C");
    assert_one_fluid_row_per_message(dir.path());
}

/// What every engine refuses (PROTOCOL.md section 1.3): an unknown flag, a scene that is not
/// valid (the library's scene error, naming the key), and a scene this engine cannot run (a
/// finite-volume fluid), each with exit status 2 and one `error` line naming it.
#[test]
fn the_c_fluid_engine_refuses_what_it_cannot_run() {
    let Some(engine) = c_engine("the_c_fluid_engine_refuses_what_it_cannot_run") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| run_engine(&engine, args);
    assert_refuses_unknown_flag(&engine);

    let bad = dir.path().join("bad.toml");
    let text = std::fs::read_to_string(case("validation/settling-particles.toml")).unwrap();
    std::fs::write(
        &bad,
        text.replace("viscosity_pa_s = 0.001", "viscosity_pa_s = -1"),
    )
    .unwrap();
    let (code, err) = run(&["--case", bad.to_str().unwrap(), "--run-id", "c-bad"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("error: ") && err.contains("`fluid.viscosity_pa_s` = -1"),
        "{err}"
    );

    let fv = root().join("tests/golden/two-way-short.toml");
    let (code, err) = run(&["--case", fv.to_str().unwrap(), "--run-id", "c-fv"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("error: ") && err.contains("`fluid.solver`"),
        "{err}"
    );
    for id in ["c-bad", "c-fv"] {
        assert!(shm_leftovers(id).is_empty(), "{id}");
    }
}
