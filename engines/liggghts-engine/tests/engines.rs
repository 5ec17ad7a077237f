//! liggghts-engine end to end: side by side with dem-solver on cases/engines/settling-bed.toml
//! (contacts, held drag), cases/engines/cylinder-graze.toml (cylinders, periodic images) and
//! cases/validation/settling-particles.toml (substep drag) under the same prescribed-flow fluid, the conformance kit, and the refusal of a scene it cannot run. Every test skips, printing why, when this build has no libliggghts.so.

mod common;

use common::{engine, main_binaries, root, scratch, skip};
use liggghts_engine::compare::{compare, RowAgreement, Table};
use std::io::Write;
use std::path::Path;
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The engines run one at a time: the checks have time limits, and the machine has 2 cores.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Simulated time of the side-by-side run, s: the bottom layer has landed (1.4 ms) and the
/// middle one is rolling into the hollows.
const COMPARE_DURATION_S: f64 = 4e-3;
/// Largest distance allowed between the two engines' positions of one particle, m: 0.5 % of
/// the 20 um diameter. Seen: 3.1e-10 m at 4 ms, 6.3e-8 m at 10 ms (docs/ENGINES.md).
const POSITION_TOLERANCE_M: f64 = 1e-7;
/// Largest relative difference of the kinetic energy allowed, while the bed moves (seen:
/// 0.1 % up to 4 ms; the engines differ in how friction is capped, docs/ENGINES.md).
const KINETIC_ENERGY_TOLERANCE: f64 = 0.01;

/// Runs the scene through the runner with the given DEM command; returns the wall time, s.
fn run_case(bin: &Path, case: &Path, out: &Path, dem: Option<&Path>) -> f64 {
    let mut cmd = Command::new(bin.join("cfddem-run"));
    cmd.arg(case)
        .arg("--out")
        .arg(out)
        .arg("--duration")
        .arg(COMPARE_DURATION_S.to_string());
    if let Some(dem) = dem {
        cmd.arg("--dem").arg(dem);
    }
    let started = Instant::now();
    let output = cmd.output().expect("the runner starts");
    let wall = started.elapsed().as_secs_f64();
    assert!(
        output.status.success(),
        "run with --dem {dem:?} failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    wall
}

#[test]
fn liggghts_engine_agrees_with_dem_solver_on_the_settling_bed() {
    if skip() {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let bin = main_binaries();
    let case = root().join("cases/engines/settling-bed.toml");
    // A space in the folder: LIGGGHTS reads the particles from a file in it.
    let dir = scratch("settling bed");
    let wall_dem = run_case(&bin, &case, &dir.join("dem-solver"), None);
    let wall_lig = run_case(&bin, &case, &dir.join("liggghts"), Some(&engine()));
    let scene = cfddem_scene::Scene::load(&case).unwrap();
    let periods = scene.domain.as_ref().unwrap().periods();
    let rows = compare(&dir.join("dem-solver"), &dir.join("liggghts"), periods).unwrap();
    assert_eq!(rows.len(), 41, "one row per 1e-4 s over 4 ms, and t = 0");
    let _ = writeln!(
        std::io::stderr(),
        "settling bed, {COMPARE_DURATION_S} s: wall time dem-solver {wall_dem:.2} s, liggghts-engine {wall_lig:.2} s"
    );
    eprintln!("t_s, max |dx| m, max |dv| m/s, KE dem-solver J, KE liggghts J, contacts");
    let ke_max = rows
        .iter()
        .map(|r| r.kinetic_energy_j[0])
        .fold(0.0, f64::max);
    let mut worst: Option<RowAgreement> = None;
    for r in &rows {
        eprintln!(
            "{:.1e}, {:.2e}, {:.2e}, {:.4e}, {:.4e}, {} / {}",
            r.time_s,
            r.max_position_diff_m,
            r.max_velocity_diff_m_s,
            r.kinetic_energy_j[0],
            r.kinetic_energy_j[1],
            r.contacts[0],
            r.contacts[1]
        );
        assert!(
            r.max_position_diff_m <= POSITION_TOLERANCE_M,
            "t = {:e} s: a particle is {:e} m apart in the two engines (tolerance {POSITION_TOLERANCE_M:e} m)",
            r.time_s,
            r.max_position_diff_m
        );
        let [a, b] = r.kinetic_energy_j;
        if a > 1e-3 * ke_max {
            assert!(
                (a - b).abs() <= KINETIC_ENERGY_TOLERANCE * a,
                "t = {:e} s: kinetic energy {a:e} J (dem-solver) vs {b:e} J (liggghts-engine)",
                r.time_s
            );
        }
        if worst.is_none_or(|w| r.max_position_diff_m > w.max_position_diff_m) {
            worst = Some(*r);
        }
    }
    // The bed really settled onto the floor in both: contacts formed, and the same number.
    let last = rows.last().unwrap();
    assert!(last.contacts[0] > 20.0, "{last:?}");
    assert!(
        (last.contacts[0] - last.contacts[1]).abs() <= 3.0,
        "{last:?}"
    );
    let _ = writeln!(
        std::io::stderr(),
        "settling bed: largest position difference {worst:?}"
    );
}

/// Two particles carried onto a soil-grain cylinder whose axis lies on a periodic side: each
/// slides round a different image of it (cases/engines/cylinder-graze.toml).
#[test]
fn cylinders_and_their_periodic_images_match_dem_solver() {
    if skip() {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let bin = main_binaries();
    let case = root().join("cases/engines/cylinder-graze.toml");
    let dir = scratch("cylinder-graze");
    run_case(&bin, &case, &dir.join("dem-solver"), None);
    run_case(&bin, &case, &dir.join("liggghts"), Some(&engine()));
    let scene = cfddem_scene::Scene::load(&case).unwrap();
    let periods = scene.domain.as_ref().unwrap().periods();
    let rows = compare(&dir.join("dem-solver"), &dir.join("liggghts"), periods).unwrap();
    // Seen: 9.1e-9 m after 2.9 ms of sliding (the friction caps differ, docs/ENGINES.md).
    for r in &rows {
        assert!(r.max_position_diff_m < 5e-8, "{r:?}");
    }
    let deposited = |run: &str| {
        Table::read(&dir.join(run).join("dem_timeseries.csv"))
            .unwrap()
            .column("deposited")
            .unwrap()
    };
    assert_eq!(deposited("dem-solver"), deposited("liggghts"));
    assert_eq!(deposited("liggghts").last(), Some(&2.0));
}

#[test]
fn liggghts_engine_passes_the_conformance_kit() {
    if skip() {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let bin = main_binaries();
    let dir = scratch("conformance");
    let output = Command::new(bin.join("conformance"))
        .arg("--dem")
        .arg(engine())
        .current_dir(&dir)
        .output()
        .expect("the kit starts");
    let text = String::from_utf8_lossy(&output.stdout);
    eprintln!("{text}{}", String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success(), "conformance kit failed:\n{text}");
    assert!(!text.contains("FAIL"), "{text}");
}

/// Free particles with drag re-evaluated every DEM step (cases/validation/settling-particles.toml):
/// the same velocity-Verlet steps under the same forces, so the two engines agree to
/// round-off, and so does the momentum each particle took from the fluid.
#[test]
fn substep_drag_matches_dem_solver_on_the_settling_particles() {
    if skip() {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let bin = main_binaries();
    let case = root().join("cases/validation/settling-particles.toml");
    let dir = scratch("settling-particles");
    for (name, dem) in [("dem-solver", None), ("liggghts", Some(engine()))] {
        let mut cmd = Command::new(bin.join("cfddem-run"));
        cmd.arg(&case).arg("--out").arg(dir.join(name));
        if let Some(dem) = dem {
            cmd.arg("--dem").arg(dem);
        }
        let output = cmd.output().unwrap();
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    let rows = compare(&dir.join("dem-solver"), &dir.join("liggghts"), [None; 3]).unwrap();
    // Stokes terminal velocity of the scene, m/s (its header comment).
    let v_t = 3.49e-4;
    for r in &rows {
        assert!(r.max_position_diff_m < 1e-12, "{r:?}");
        assert!(r.max_velocity_diff_m_s < 1e-5 * v_t, "{r:?}");
    }
    let column = |name: &str, run: &str| {
        Table::read(&dir.join(run).join("dem_timeseries.csv"))
            .unwrap()
            .column(name)
            .unwrap()
    };
    let (a, b) = (
        column("momentum_from_fluid_z_n_s", "dem-solver"),
        column("momentum_from_fluid_z_n_s", "liggghts"),
    );
    for (x, y) in a.iter().zip(&b).skip(1) {
        assert!(
            (x - y).abs() <= 1e-4 * x.abs(),
            "momentum from the fluid {x:e} vs {y:e} N s"
        );
    }
}

#[test]
fn refuses_exponential_drag_naming_the_key() {
    if skip() {
        return;
    }
    let dir = scratch("refusal");
    let bed = std::fs::read_to_string(root().join("cases/engines/settling-bed.toml")).unwrap();
    let case = dir.join("exponential.toml");
    std::fs::write(
        &case,
        bed.replace(
            "drag_update = \"interval\"",
            "drag_update = \"exponential\"",
        ),
    )
    .unwrap();
    let output = Command::new(engine())
        .arg("--case")
        .arg(&case)
        .args(["--run-id", "refusal-test", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&output.stderr);
    // Exit 2, as for any scene an engine cannot run (issue 19 item 11).
    assert_eq!(output.status.code(), Some(2), "{err}");
    let line = err.lines().last().unwrap_or_default();
    assert!(
        line.starts_with("liggghts-engine: error: ")
            && line.contains("`coupling.drag_update` = \"exponential\": "),
        "{err}"
    );
    // Through the runner: the refusal is the run's (exit 2, as for any bad scene), and the
    // fluid is stopped at once instead of after the grace period.
    let started = Instant::now();
    let output = Command::new(main_binaries().join("cfddem-run"))
        .arg(&case)
        .arg("--out")
        .arg(dir.join("run"))
        .arg("--dem")
        .arg(engine())
        .arg("--grace=60")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{err}");
    assert!(err.contains("coupling.drag_update"), "{err}");
    assert!(
        started.elapsed() < Duration::from_secs(30),
        "{:?}: the runner waited out the grace period",
        started.elapsed()
    );
}
