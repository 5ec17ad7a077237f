//! Helpers shared by the fluid validation tests.
#![allow(dead_code)]

use cfddem_scene::{FluidBoundary, InitialFlow, Scene, WallTreatment};
use fluid_solver::flow::{FlowParams, FlowState};
use fluid_solver::grid::{FluidGrid, GridSpec};
use fluid_solver::steady::solve_steady;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

pub const RHO: f64 = 998.2;
pub const MU: f64 = 1e-3;

pub fn params(drive_x: f64) -> FlowParams {
    FlowParams {
        density: RHO,
        viscosity: MU,
        driving_gradient: Vector3::new(drive_x, 0.0, 0.0),
        max_cfl: 0.5,
        max_viscous_number: 0.4,
        pressure_solver: Default::default(),
        fluid_fraction_lag_steps: 0,
    }
}

/// Builds the grid and solves the steady flow from rest.
pub fn steady(spec: &GridSpec, params: &FlowParams) -> (FluidGrid, FlowState) {
    let grid = FluidGrid::build(spec).unwrap();
    let mut st = FlowState::at_rest(&grid);
    let rep = solve_steady(&grid, params, &mut st, 1e-11, 40).unwrap();
    assert!(rep.converged);
    (grid, st)
}

/// Observed order from errors on grids of spacing h: least-squares slope of log e vs log h.
pub fn observed_order(h: &[f64], e: &[f64]) -> f64 {
    let n = h.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = (
        h.iter().map(|x| x.ln()).collect(),
        e.iter().map(|x| x.ln()).collect(),
    );
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The paper's pack (cases/paper/fluid-pack.toml, the one place its geometry is written: the
/// staggered lattice) with the grid, inlet velocity and wall treatment replaced.
pub fn paper_scene(cell_m: f64, inlet_m_s: f64, treatment: WallTreatment) -> Scene {
    pack_scene("cases/paper/fluid-pack.toml", cell_m, inlet_m_s, treatment)
}

/// The hexagonal reading of the pack (cases/paper-hexagonal/fluid-pack.toml), where the tables
/// of docs/FLUID.md and docs/BENCHMARKS.md were measured, as [`paper_scene`].
pub fn hexagonal_scene(cell_m: f64, inlet_m_s: f64, treatment: WallTreatment) -> Scene {
    pack_scene(
        "cases/paper-hexagonal/fluid-pack.toml",
        cell_m,
        inlet_m_s,
        treatment,
    )
}

fn pack_scene(file: &str, cell_m: f64, inlet_m_s: f64, treatment: WallTreatment) -> Scene {
    let mut scene = Scene::load(&root().join(file)).unwrap();
    let fv = scene
        .fluid
        .as_mut()
        .unwrap()
        .finite_volume
        .as_mut()
        .unwrap();
    fv.cell_size_m = cell_m;
    fv.wall_treatment = treatment;
    fv.initial = InitialFlow::Steady;
    fv.steady_tolerance = 1e-10;
    fv.boundaries.x_min = FluidBoundary::VelocityInlet {
        velocity_m_s: [inlet_m_s, 0.0, 0.0],
    };
    scene
}

/// Length of the hexagonal pack along the flow: five lattice columns of 0.6 sqrt(3)/2 mm.
pub const PACK_LENGTH_M: f64 = 5.0 * 0.6e-3 * 0.866_025_403_784_438_6;

/// Length of the staggered pack (cases/paper) along the flow: five columns of 0.6 mm.
pub const STAGGERED_PACK_LENGTH_M: f64 = 5.0 * 0.6e-3;

/// "1.234e-3, 5.678e-4, ..."
pub fn sci(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.3e}"))
        .collect::<Vec<_>>()
        .join(", ")
}
