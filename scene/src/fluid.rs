//! `[fluid]`: the medium, the prescribed flow, and the finite-volume solver's grid,
//! boundaries, obstacles and limits.

use serde::{Deserialize, Serialize};

#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSection {
    /// Water at 20 C by default: 998.2 kg/m^3 (the paper's Table 3).
    pub density_kg_m3: f64,
    /// Dynamic viscosity, Pa s. Water: 0.001 (the paper's Table 3).
    pub viscosity_pa_s: f64,
    /// The prescribed flow field used by the `prescribed-flow` engine.
    #[serde(default)]
    pub flow: PrescribedFlow,
    /// The flow model the fluid engine runs. Default: `prescribed-flow` (the field above).
    #[serde(default)]
    pub solver: FluidSolverKind,
    /// Settings of the `finite-volume` solver; required when `solver = "finite-volume"`.
    #[serde(default)]
    pub finite_volume: Option<FiniteVolumeSection>,
}

/// Flow model of the fluid engine (`fluid.solver`).
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FluidSolverKind {
    /// The analytic field `fluid.flow`, unaffected by the particles.
    #[default]
    PrescribedFlow,
    /// Incompressible, volume-averaged Navier-Stokes by finite volumes (`[fluid.finite_volume]`).
    FiniteVolume,
}

/// The finite-volume fluid solver (`[fluid.finite_volume]`): a staggered Cartesian grid over
/// `[domain]`, with `dem.cylinders` and `obstacles` masked out as solids.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FiniteVolumeSection {
    /// Target cell edge, m: axis k gets max(1, round(L_k / cell_size_m)) cells. The paper: 20e-6.
    pub cell_size_m: f64,
    /// Cells along x, y, z, at least 1 each; overrides `cell_size_m` when given. Either way
    /// the grid may have at most 2e8 cells.
    #[serde(default)]
    pub cells: Option<[u64; 3]>,
    /// Boundary condition on each side of the domain box.
    pub boundaries: FluidBoundaries,
    /// Solids seen by the fluid only, in addition to `dem.cylinders` (always solid).
    #[serde(default)]
    pub obstacles: Vec<FluidObstacle>,
    /// How the no-slip wall of a curved solid enters the grid. Default: `cut-cell`.
    #[serde(default)]
    pub wall_treatment: WallTreatment,
    /// `transient`: one fluid step per coupling step. `steady`: solve once, then keep the
    /// field frozen (one-way coupling). Default: `transient`.
    #[serde(default)]
    pub mode: FluidMode,
    /// Field a transient run starts from. Default: `steady` (the converged flow).
    #[serde(default)]
    pub initial: InitialFlow,
    /// Uniform driving pressure gradient G, Pa/m, for pressure-driven periodic flows: the
    /// pressure is p = p_periodic + G . x. Default: zero.
    #[serde(default)]
    pub driving_pressure_gradient_pa_m: [f64; 3],
    /// Largest CFL number |u| dt / h of a (sub)step. Default 0.5 (explicit advection, margin).
    #[serde(default = "default_max_cfl")]
    pub max_cfl: f64,
    /// Largest viscous number nu dt sum_k 1/h_k^2 of a (sub)step. Default 0.4 (explicit
    /// diffusion is stable up to 0.5).
    #[serde(default = "default_max_viscous_number")]
    pub max_viscous_number: f64,
    /// Steady solve: stop when the scaled residual falls below this. Default 1e-9.
    #[serde(default = "default_steady_tolerance")]
    pub steady_tolerance: f64,
    /// Steady solve: most outer (linearisation) iterations. Default 60.
    #[serde(default = "default_steady_max_iterations")]
    pub steady_max_iterations: u64,
    /// Write a VTK snapshot every this many coupling steps; 0 = the initial field only.
    /// Default: with the particle snapshots (`output.snapshot_interval_s`), so that a series of
    /// both opens side by side in ParaView.
    #[serde(default)]
    pub vtk_every_steps: Option<u64>,
    /// How the transient's pressure equation is solved. Default: `cholesky`.
    #[serde(default)]
    pub pressure_solver: PressureSolverKind,
    /// Two-way coupling: coupling steps from a replacement of the fluid fraction in use
    /// (`coupling.fluid_fraction_tolerance`) to the first fluid step that uses it. Meanwhile
    /// the pressure matrix of the new fraction is factorised on a thread of its own, off the
    /// fluid step's path, and the steps keep the old fraction and factor. The fraction is
    /// mapped from where each particle's velocity takes it in that many steps. Default 0:
    /// used at once, factorised in the step (docs/FLUID.md, "Pressure solve").
    #[serde(default)]
    pub fluid_fraction_lag_steps: u32,
}

/// Solver of the pressure equation of the transient (`fluid.finite_volume.pressure_solver`;
/// docs/FLUID.md, "Pressure solve").
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PressureSolverKind {
    /// Sparse Cholesky factor, reused; a changed matrix is solved by CG preconditioned with the
    /// old factor, or refactorised.
    #[default]
    Cholesky,
    /// Conjugate gradients preconditioned with one multigrid V-cycle; a changed matrix
    /// rebuilds the hierarchy (no factorisation).
    MultigridCg,
}

fn default_max_cfl() -> f64 {
    0.5
}

fn default_max_viscous_number() -> f64 {
    0.4
}

fn default_steady_tolerance() -> f64 {
    1e-9
}

fn default_steady_max_iterations() -> u64 {
    60
}

/// Boundary conditions of the six sides of the domain box.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidBoundaries {
    pub x_min: FluidBoundary,
    pub x_max: FluidBoundary,
    pub y_min: FluidBoundary,
    pub y_max: FluidBoundary,
    pub z_min: FluidBoundary,
    pub z_max: FluidBoundary,
}

impl FluidBoundaries {
    /// The (low, high) sides of axis k.
    pub fn axis(&self, k: usize) -> (&FluidBoundary, &FluidBoundary) {
        match k {
            0 => (&self.x_min, &self.x_max),
            1 => (&self.y_min, &self.y_max),
            _ => (&self.z_min, &self.z_max),
        }
    }
}

/// One side of the domain box.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum FluidBoundary {
    /// Paired with the opposite side (both must say so, and `domain.periodic` must agree).
    Periodic,
    /// Uniform velocity (m/s) entering through the side.
    VelocityInlet { velocity_m_s: [f64; 3] },
    /// Fixed pressure (Pa), zero-gradient velocity. The paper: 0 at x = 3.74 mm.
    PressureOutlet {
        #[serde(default)]
        pressure_pa: f64,
    },
    /// No-slip wall at rest.
    Wall,
}

/// A solid seen by the fluid only.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum FluidObstacle {
    /// Infinite cylinder along z, centre (x, y), m.
    Cylinder { center_m: [f64; 2], radius_m: f64 },
    /// Axis-aligned box, corners in m.
    Box { min_m: [f64; 3], max_m: [f64; 3] },
}

/// Treatment of a solid's no-slip wall on the Cartesian grid.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum WallTreatment {
    /// Faces open by their true open-area fraction; viscous stress from the true wall
    /// distance along each grid line (see docs/FLUID.md).
    #[default]
    CutCell,
    /// A cell is solid when its centre is; walls sit on cell faces (for comparison).
    Staircase,
}

/// Transient or steady (frozen) fluid.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FluidMode {
    #[default]
    Transient,
    Steady,
}

/// Initial field of a transient run.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum InitialFlow {
    /// The converged steady flow.
    #[default]
    Steady,
    /// Fluid at rest (boundary values only).
    Rest,
}

/// An analytic flow field, for one-way coupling without CFD.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum PrescribedFlow {
    /// The same velocity everywhere.
    Uniform { velocity_m_s: [f64; 3] },
    /// Simple shear: u_x = rate * (z - z0).
    Shear { rate_1_s: f64, z0_m: f64 },
}

impl PrescribedFlow {
    /// The flow's velocity at `x`, m/s.
    pub fn velocity_at(&self, x: &[f64; 3]) -> [f64; 3] {
        match *self {
            PrescribedFlow::Uniform { velocity_m_s } => velocity_m_s,
            PrescribedFlow::Shear { rate_1_s, z0_m } => [rate_1_s * (x[2] - z0_m), 0.0, 0.0],
        }
    }
}

impl Default for PrescribedFlow {
    fn default() -> Self {
        PrescribedFlow::Uniform {
            velocity_m_s: [0.0; 3],
        }
    }
}
