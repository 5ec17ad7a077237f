//! The Coulomb repulsion of paper eq. 15 on liggghts-engine (computed on rank 0 with the shared
//! `particle-forces` law, src/coulomb.rs), against Coulomb's law itself: two equal charges
//! released at rest in free space, in a fluid too thin to matter. Skips, printing why, when
//! this build has no libliggghts.so.

mod common;

use common::{engine, main_binaries, scratch, skip};
use liggghts_engine::compare::Table;
use std::process::Command;

/// Coulomb constant k_e = 1 / (4 pi eps_0), N m^2 C^-2 (CODATA 2018), written out here rather
/// than taken from the code under test.
const K_E: f64 = 8.987_551_792_3e9;
/// The paper's charge (cases 3-8), C.
const Q_C: f64 = 1e-14;
/// The paper's particle: d = 20 um, rho = 2600 kg/m^3.
const DIAMETER_M: f64 = 20e-6;
const DENSITY_KG_M3: f64 = 2600.0;
/// Starting centre distance, m, and the cutoff, m.
const S0_M: f64 = 40e-6;
const CUTOFF_M: f64 = 1e-3;
/// Coupling interval and DEM step, s.
const DT_FLUID_S: f64 = 1e-5;
const DT_DEM_S: f64 = 1e-7;

fn scene(refresh_every_steps: u64, end_time_s: f64) -> String {
    let h = 0.5 * S0_M;
    format!(
        r#"[run]
name = "coulomb-pair"
end_time_s = {end_time_s:e}
gravity_m_s2 = [0.0, 0.0, 0.0]

[coupling]
dt_fluid_s = {DT_FLUID_S:e}
dt_dem_s = {DT_DEM_S:e}
substeps = 100
drag_law = "stokes"
drag_update = "interval"

# A fluid a million times thinner than water: Stokes drag 3 pi mu d v is below 1e-4 of the
# Coulomb force here.
[fluid]
density_kg_m3 = 1.0
viscosity_pa_s = 1e-9
solver = "prescribed-flow"
flow = {{ kind = "uniform", velocity_m_s = [0.0, 0.0, 0.0] }}

[particles]
diameter_m = {DIAMETER_M:e}
density_kg_m3 = {DENSITY_KG_M3}
capacity = 2
positions_m = [[{:e}, 0.0, 0.0], [{h:e}, 0.0, 0.0]]

[dem.coulomb]
charge_c = {Q_C:e}
cutoff_m = {CUTOFF_M:e}
refresh_every_steps = {refresh_every_steps}

[output]
interval_s = {DT_FLUID_S:e}
"#,
        -h
    )
}

fn mass_kg() -> f64 {
    DENSITY_KG_M3 * core::f64::consts::PI / 6.0 * DIAMETER_M.powi(3)
}

/// Shifted-force Coulomb (the cutoff's law, particle-forces/src/coulomb.rs module docs), N:
/// F(d) = k q^2 (1/d^2 - 1/r_c^2).
fn force_n(d: f64) -> f64 {
    K_E * Q_C * Q_C * (1.0 / (d * d) - 1.0 / (CUTOFF_M * CUTOFF_M))
}

/// Its potential, J: k q^2 (1 - d/r_c)^2 / d.
fn energy_j(d: f64) -> f64 {
    K_E * Q_C * Q_C * (1.0 - d / CUTOFF_M).powi(2) / d
}

/// Runs the scene on liggghts-engine; (time, x and vx of particle 0, of particle 1) per row.
fn run(name: &str, refresh: u64, end_time_s: f64) -> Vec<[f64; 5]> {
    let dir = scratch(name);
    let case = dir.join("coulomb-pair.toml");
    std::fs::write(&case, scene(refresh, end_time_s)).unwrap();
    let out = dir.join("out");
    let o = Command::new(main_binaries().join("cfddem-run"))
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .arg("--dem")
        .arg(engine())
        .output()
        .expect("the runner starts");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = Table::read(&out.join("particles.csv")).unwrap();
    let col = |c: &str| t.column(c).unwrap();
    let (time, id, x, vx) = (col("time_s"), col("id"), col("x_m"), col("vx_m_s"));
    let mut rows = Vec::new();
    for i in (0..time.len()).step_by(2) {
        assert_eq!((id[i], id[i + 1]), (0.0, 1.0), "row {i}");
        rows.push([time[i], x[i], vx[i], x[i + 1], vx[i + 1]]);
    }
    rows
}

/// Over the first coupling interval the force of the starting positions is held (refresh =
/// the interval): each speed is then F(s0) t / m with F Coulomb's law at s0 (minus the cutoff's
/// shift), to 1e-6 (the thin fluid's drag is 2e-7 of it); the two are equal and opposite
/// (Newton's third law) to round-off. Over the next intervals the pair has separated by
/// ds = s - s0 and the force dropped, by less than 2 ds / s0 of F(s0).
#[test]
fn a_charged_pair_accelerates_by_coulombs_law() {
    if skip() {
        return;
    }
    let rows = run("coulomb-start", 100, 5.0 * DT_FLUID_S);
    let m = mass_kg();
    for (k, r) in rows.iter().enumerate().skip(1) {
        let [t, x0, v0, x1, v1] = *r;
        let expected = force_n(S0_M) * t / m;
        let tolerance = if k == 1 {
            1e-6
        } else {
            2.0 * (x1 - x0 - S0_M) / S0_M
        };
        eprintln!(
            "t = {t:e} s: v = {v1:e} m/s, F t / m = {expected:e} m/s, relative {:.2e} (allowed {tolerance:.1e})",
            (v1 - expected) / expected
        );
        assert!(
            (v1 - expected).abs() <= tolerance * expected,
            "t = {t:e} s: speed {v1:e} m/s, Coulomb's law gives {expected:e} m/s"
        );
        assert!((v0 + v1).abs() <= 1e-12 * v1, "{v0:e} vs {v1:e}");
    }
}

/// Released at rest, the pair converts its Coulomb energy into motion: at every output each
/// particle's kinetic energy is half the energy released, m v^2 = E(s0) - E(s) at the measured
/// separation s (energy conservation, exact for the law; the force held for 10 DEM steps
/// between refreshes costs about ds/s per refresh, below 2e-3 here). Over 1 ms the separation
/// grows from 40 to about 70 um.
#[test]
fn a_charged_pair_conserves_energy_under_the_multirate_force() {
    if skip() {
        return;
    }
    let rows = run("coulomb-energy", 10, 1e-3);
    let m = mass_kg();
    let last = rows.last().unwrap();
    let s_end = last[3] - last[1];
    assert!(s_end > 1.5 * S0_M, "the pair barely moved: s = {s_end:e} m");
    let mut worst = 0.0f64;
    for r in &rows[1..] {
        let [_, x0, v0, x1, v1] = *r;
        let released = energy_j(S0_M) - energy_j(x1 - x0);
        let kinetic = 0.5 * m * (v0 * v0 + v1 * v1);
        worst = worst.max((kinetic - released).abs() / released);
        assert!(
            (kinetic - released).abs() <= 2e-3 * released,
            "s = {:e} m: kinetic {kinetic:e} J, released {released:e} J",
            x1 - x0
        );
    }
    eprintln!("separation {s_end:e} m after 1 ms; worst relative energy error {worst:.2e}");
}
