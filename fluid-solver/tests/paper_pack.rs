//! The paper's geometry: mass balance like the paper's Table 2, pressure drop and apparent
//! permeability of the pack, grid convergence, cut-cell against staircase walls. Both readings of
//! the grains: the staggered lattice of cases/paper/fluid-pack.toml and the hexagonal one of
//! cases/paper-hexagonal/fluid-pack.toml, where docs/FLUID.md's tables were measured.
//!
//! The default run checks the 20 um grid (the paper's). The full study of the hexagonal pack
//! (40, 20, 10 um; 0.002, 0.008, 0.02 m/s; both wall treatments; a few minutes) is ignored by
//! default:
//!   cargo test --release -p fluid-solver --test paper_pack -- --ignored --nocapture
//! It prints the tables of docs/FLUID.md.

mod common;

use cfddem_scene::WallTreatment;
use common::*;
use fluid_solver::fv::FiniteVolumeFlow;

struct PackResult {
    cells: usize,
    fluid_cells: usize,
    inlet: f64,
    outlet: f64,
    mass_error: f64,
    dp: f64,
    residual: f64,
}

fn solve_pack(cell_m: f64, inlet: f64, treatment: WallTreatment) -> (FiniteVolumeFlow, PackResult) {
    solve(&hexagonal_scene(cell_m, inlet, treatment))
}

fn solve(scene: &cfddem_scene::Scene) -> (FiniteVolumeFlow, PackResult) {
    let flow = FiniteVolumeFlow::from_scene(scene).unwrap();
    let b = flow.balance();
    let r = PackResult {
        cells: flow.grid.cell_count(),
        fluid_cells: flow.grid.fluid_cell_count(),
        inlet: b.inlet_mean_velocity_m_s,
        outlet: b.outlet_mean_velocity_m_s,
        mass_error: b.mass_error(),
        dp: b.pressure_drop_pa(),
        residual: flow.steady_report.as_ref().unwrap().final_residual(),
    };
    (flow, r)
}

/// [`darcy_permeability`] of the hexagonal pack.
fn permeability(inlet: f64, dp: f64) -> f64 {
    darcy_permeability(PACK_LENGTH_M, inlet, dp)
}

/// Darcy permeability of a pack from its pressure drop: k = mu U L / dp, m^2, with U the
/// superficial (inlet) velocity and L the pack's `length` (five lattice columns).
fn darcy_permeability(length: f64, inlet: f64, dp: f64) -> f64 {
    MU * inlet * length / dp
}

/// Porosity of the lattice: 1 - (10 discs, the two at y = 0 counted whole: each is two halves)
/// over the area of `length` by the domain's width.
fn lattice_porosity(scene: &cfddem_scene::Scene, length: f64) -> f64 {
    let d = scene.domain.as_ref().unwrap();
    let solid: f64 = scene
        .dem
        .cylinders
        .iter()
        .map(|c| std::f64::consts::PI * c.radius_m * c.radius_m)
        .sum();
    1.0 - solid / (length * (d.max_m[1] - d.min_m[1]))
}

#[test]
fn hexagonal_geometry_is_eight_full_and_four_half_cylinders_of_porosity_0_370() {
    let scene = hexagonal_scene(20e-6, 0.002, WallTreatment::CutCell);
    assert_eq!(
        scene.dem.cylinders.len(),
        10,
        "8 full + 2 cut by y = 0 (= 4 halves)"
    );
    assert!(scene.dem.cylinders.iter().all(|c| c.radius_m == 0.25e-3));
    let porosity = lattice_porosity(&scene, PACK_LENGTH_M);
    assert!((porosity - 0.370).abs() < 5e-4, "{porosity}");
    let spec = fluid_solver::fv::grid_spec(&scene).unwrap();
    assert_eq!(spec.cells, [187, 60, 3]);
}

/// The paper: "the distance between the centers of the cylinders is 0.6 mm, which corresponds to
/// a porosity of 0.366". The staggered reading (cases/paper) has both.
#[test]
fn staggered_geometry_is_eight_full_and_four_half_cylinders_of_porosity_0_366() {
    let scene = paper_scene(20e-6, 0.002, WallTreatment::CutCell);
    let c = &scene.dem.cylinders;
    assert_eq!(c.len(), 10, "8 full + 2 cut by y = 0 (= 4 halves)");
    let porosity = lattice_porosity(&scene, STAGGERED_PACK_LENGTH_M);
    assert!((porosity - 0.366).abs() < 5e-4, "{porosity}");
    // Centres 0.6 mm apart along a column and across the columns.
    let along = (c[1].center_m[1] - c[0].center_m[1]).abs();
    let across = c[4].center_m[0] - c[0].center_m[0];
    assert!((along - 0.6e-3).abs() < 1e-12 && (across - 1.2e-3).abs() < 1e-12);
    let spec = fluid_solver::fv::grid_spec(&scene).unwrap();
    assert_eq!(spec.cells, [187, 60, 3]);
}

/// The staggered pack on the paper's grid: mass balanced, its 61 um throats more resistant than
/// the hexagonal pack's 100 um ones, and its pressure drop that of lubrication through the
/// throats within 25 %.
#[test]
fn staggered_pack_on_the_20_um_grid() {
    let scene = paper_scene(20e-6, 0.002, WallTreatment::CutCell);
    let (_, r) = solve(&scene);
    let (_, hex) = solve_pack(20e-6, 0.002, WallTreatment::CutCell);
    let k = darcy_permeability(STAGGERED_PACK_LENGTH_M, 0.002, r.dp);
    let k_hex = permeability(0.002, hex.dp);
    println!(
        "staggered 20 um: {} fluid cells, dp {:.4} Pa, k {k:.3e} m^2 (hexagonal {} cells, dp {:.4} Pa, k {k_hex:.3e} m^2)",
        r.fluid_cells, r.dp, hex.fluid_cells, hex.dp
    );
    assert!(r.mass_error.abs() < 0.005 * 1e-6, "{}", r.mass_error);
    // Fluid cells: at least the fluid area over the cell's (3 layers of 2.206 mm2 / 400 um2 =
    // 16 547), at most that plus every cell the grains' perimeter (16.93 mm) crosses.
    assert!(
        (16_547..19_087).contains(&r.fluid_cells),
        "{}",
        r.fluid_cells
    );
    assert!(k < k_hex, "{k:e} against {k_hex:e}");
    // Each column is a wall of grains with two throats of h = 61 um in the 1.2 mm period, which
    // the flow crosses in series, five times. Lubrication between two cylinders of radius R
    // (plane Poiseuille in the gap h + x^2 / R, the flow uniform across the periodic slab):
    // dp = 12 mu q int dx / (h + x^2/R)^3 = (9 pi / 2) mu q sqrt(R) / h^(5/2) per column, with
    // q = U x 0.6 mm per throat and unit depth. It leaves out the rest of the path, so it is a
    // lower bound: 47.9 Pa at 0.002 m/s.
    let radius = scene.dem.cylinders[0].radius_m;
    let h = 0.6e-3 - 2.0 * radius;
    let q = 0.002 * 0.6e-3;
    let lubrication = 5.0 * 4.5 * std::f64::consts::PI * MU * q * radius.sqrt() / h.powf(2.5);
    assert!(
        (1.0..1.25).contains(&(r.dp / lubrication)),
        "dp {} Pa against lubrication {lubrication} Pa",
        r.dp
    );
}

#[test]
fn mass_balance_and_pressure_drop_of_the_hexagonal_pack_on_the_papers_20_um_grid() {
    let (mut flow, r) = solve_pack(20e-6, 0.002, WallTreatment::CutCell);
    println!(
        "20 um: {} cells ({} with pressure), inlet {} m/s, outlet {} m/s, error {:.2e} %, dp {:.4} Pa, residual {:.1e}",
        r.cells,
        r.fluid_cells,
        r.inlet,
        r.outlet,
        100.0 * r.mass_error,
        r.dp,
        r.residual
    );
    // The paper's Table 2 reaches 0.365 % at 18 408 cells; a conservative scheme balances mass
    // to the solver tolerance.
    assert!(r.mass_error.abs() < 0.005 * 1e-6, "{}", r.mass_error);
    assert!(
        (18_000..22_000).contains(&r.fluid_cells),
        "{}",
        r.fluid_cells
    );
    // Gebart (1992), hexagonal array at solid fraction 0.63: k = 2.6e-10 m^2 (dp ~ 20 Pa).
    let k = permeability(0.002, r.dp);
    assert!((1.5e-10..4e-10).contains(&k), "k = {k:e}");
    // The steady field is a fixed point of the transient scheme (same discrete operator).
    let step = flow.step(1e-5).unwrap();
    let dp1 = flow.balance().pressure_drop_pa();
    assert!((dp1 - r.dp).abs() < 1e-9 * r.dp, "{dp1} vs {}", r.dp);
    assert_eq!(step.substeps, 1);
    assert!(flow.transient.relative_divergence(&flow.grid, &flow.state) < 1e-11);
    assert_eq!(
        flow.transient.pressure.factorizations(),
        1,
        "no refactorisation while coefficients stay fixed"
    );
}

#[test]
#[ignore = "the full grid study, a few minutes: cargo test --release -p fluid-solver --test paper_pack -- --ignored --nocapture"]
fn paper_pack_grid_study() {
    let grids = [40e-6, 20e-6, 10e-6];
    let speeds = [0.002, 0.008, 0.02];
    println!("\nTable 2 (mass balance), cut-cell walls, inlet 0.002 m/s:");
    println!("| cell (um) | grid cells | fluid cells | inlet (m/s) | mean outlet (m/s) | error (%) | steady residual |");
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    let mut dp = std::collections::BTreeMap::new();
    for treatment in [WallTreatment::CutCell, WallTreatment::Staircase] {
        for &h in &grids {
            for &u in &speeds {
                let (_, r) = solve_pack(h, u, treatment);
                if treatment == WallTreatment::CutCell && u == 0.002 {
                    println!(
                        "| {:.0} | {} | {} | {:.4} | {:.10} | {:.1e} | {:.1e} |",
                        h * 1e6,
                        r.cells,
                        r.fluid_cells,
                        r.inlet,
                        r.outlet,
                        100.0 * r.mass_error,
                        r.residual
                    );
                    assert!(r.mass_error.abs() < 1e-10);
                }
                dp.insert(
                    (format!("{treatment:?}"), (h * 1e7) as u64, (u * 1e4) as u64),
                    r.dp,
                );
            }
        }
    }
    for treatment in ["CutCell", "Staircase"] {
        println!(
            "\nPressure drop and apparent permeability k = mu U L / dp (L = {:.4} mm, five lattice columns), {treatment} walls:",
            PACK_LENGTH_M * 1e3
        );
        println!("| inlet (m/s) | dp 40 um (Pa) | dp 20 um (Pa) | dp 10 um (Pa) | change 40 -> 20 | change 20 -> 10 | k 40 um (m^2) | k 20 um (m^2) | k 10 um (m^2) |");
        println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        for &u in &speeds {
            let d: Vec<f64> = grids
                .iter()
                .map(|&h| dp[&(treatment.to_string(), (h * 1e7) as u64, (u * 1e4) as u64)])
                .collect();
            println!(
                "| {u} | {:.3} | {:.3} | {:.3} | {:+.2} % | {:+.2} % | {:.3e} | {:.3e} | {:.3e} |",
                d[0],
                d[1],
                d[2],
                100.0 * (d[1] - d[0]) / d[0],
                100.0 * (d[2] - d[1]) / d[1],
                permeability(u, d[0]),
                permeability(u, d[1]),
                permeability(u, d[2])
            );
            if treatment == "CutCell" {
                // The cut-cell pressure drop settles to ~1 % between 20 and 10 um.
                assert!(((d[2] - d[1]) / d[1]).abs() < 0.03);
            }
        }
    }
}
