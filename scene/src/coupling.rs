//! `[coupling]`: the time steps, the drag, the scheme and mode, the mapping, the waits.

use serde::{Deserialize, Serialize};

/// How the drag force is applied during the DEM substeps of one coupling interval.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DragUpdate {
    /// The drag force received from the fluid is held constant for the whole interval.
    #[default]
    Interval,
    /// Drag is re-evaluated every DEM substep from the received fluid sample,
    /// F = K_D (u - v(t)) (FLUENT-EDEM style).
    Substep,
    /// Every half kick solves dv/dt = K_D (u - v) / m + a exactly (a: gravity and the other
    /// forces, held over the half step), so the velocity relaxes towards u + a m / K_D however
    /// short the relaxation time m / K_D: stable for any step, and the momentum reported to the
    /// fluid is the particle's change of momentum less the other forces' impulse
    /// (docs/COUPLING.md, "The exponential drag update").
    Exponential,
}

#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSection {
    /// Fluid (coupling) time step, seconds. The paper: 1e-5 s. A dry scene (no `[fluid]`) may
    /// leave it out: its loop step is then `substeps * dt_dem_s`.
    pub dt_fluid_s: f64,
    /// DEM time step, seconds. The paper: 1e-7 s.
    pub dt_dem_s: f64,
    /// DEM steps per fluid step; must satisfy dt_fluid_s = substeps * dt_dem_s. A dry scene
    /// may leave it out: 1 (or dt_fluid_s / dt_dem_s when that is given).
    pub substeps: u64,
    #[serde(default)]
    pub drag_update: DragUpdate,
    /// Drag law used by the fluid engine (coupling-protocol/src/drag.rs, `DragLaw`).
    #[serde(default)]
    #[cfg_attr(test, schemars(schema_with = "crate::reference::drag_law_schema"))]
    pub drag_law: coupling_protocol::drag::DragLaw,
    /// Order of the two solvers within a coupling step. Default: sequential.
    #[serde(default)]
    pub scheme: CouplingScheme,
    /// Whether the particles act back on the fluid. Default: two-way for a transient
    /// finite-volume fluid, one-way for a prescribed or frozen (steady) one, which cannot.
    #[serde(default)]
    pub mode: Option<CouplingMode>,
    /// Buoyancy -V rho_f g on every particle (default on).
    #[serde(default = "default_true")]
    pub buoyancy: bool,
    /// Pressure-gradient force -V grad p on every particle (p without the hydrostatic part),
    /// from the received fluid sample (default off: the paper's eqs. 19-21 have drag only).
    #[serde(default)]
    pub pressure_gradient_force: bool,
    /// What carries the particles' weight along a periodic axis that gravity has a component
    /// on (two-way coupling). Default: each column of cells along that axis carries its own
    /// load (docs/COUPLING.md, "Gravity along a periodic axis").
    #[serde(default)]
    pub periodic_weight: PeriodicWeight,
    /// Half-width of the tent kernel that spreads each particle's volume and momentum over
    /// the grid, m, the same for every particle. Default: twice each particle's own diameter
    /// (seed grid: 2 cells; a particle that just left, reported without volume, takes twice
    /// `particles.diameter_m`), so that mixed sizes each spread over their own kernel. One
    /// cell size is cloud-in-cell.
    #[serde(default)]
    pub mapping_half_width_m: Option<f64>,
    /// Smallest fluid fraction the fluid equations use; mapped values below it are clamped
    /// (and counted in the fluid time series). Default 0.05.
    #[serde(default = "default_min_fluid_fraction")]
    pub min_fluid_fraction: f64,
    /// The fluid fraction in use is replaced by the mapped one only when they differ by more
    /// than this (max over cells); 0 = every step. Default 1e-3: on the paper's grid the
    /// particles move it by ~3e-5 per fluid step, so it is replaced every ~30 steps. A
    /// replacement rebuilds the pressure matrix (see fluid-solver's pressure.rs).
    #[serde(default = "default_fluid_fraction_tolerance")]
    pub fluid_fraction_tolerance: f64,
    /// Longest wait for the peer's next message, seconds. Default 60.
    #[serde(default = "default_timeout")]
    pub timeout_s: f64,
    /// Longest wait for the peer to start and shake hands, seconds. Default 30.
    #[serde(default = "default_connect_timeout")]
    pub connect_timeout_s: f64,
}

fn default_true() -> bool {
    true
}

fn default_min_fluid_fraction() -> f64 {
    0.05
}

fn default_fluid_fraction_tolerance() -> f64 {
    1e-3
}

/// Order of the solvers within a coupling step (`coupling.scheme`).
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum CouplingScheme {
    /// The fluid advances with Particles(n), then samples the new flow for the DEM: the DEM
    /// waits for the fluid and the fluid for the DEM (docs/ARCHITECTURE.md, "One coupling step through the code").
    #[default]
    Sequential,
    /// Jacobi: the fluid samples its current flow for Particles(n) and answers at once, then
    /// both advance at the same time from the same exchanged state (the DEM sees the flow,
    /// and the fluid fraction, one fluid step older).
    Parallel,
}

/// What balances the particles' weight along a periodic axis (`coupling.periodic_weight`).
///
/// NOTE: the drag reaction hands the particles' weight to the fluid. In a closed container the
/// fluid's pressure rises towards the bottom and carries it (the hydrostatic load of the
/// suspension); along a periodic axis the pressure is periodic, has no mean gradient, and
/// nothing but the grains' no-slip walls holds the fluid back: it is driven along gravity
/// without bound, as fast as the inlet flow within hundredths of a second in the paper's slab.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PeriodicWeight {
    /// Each column of cells along the axis (the line of faces at one transverse position)
    /// gets back, every fluid step, exactly the momentum the particles took from it along that
    /// axis, spread over the column: a hydrostatic pressure gradient per column, as the walls
    /// of a thin slab would set up. The right reading for a slab a few particles thick, where
    /// the suspension is not uniform across it (the paper's entry zone).
    #[default]
    Column,
    /// One uniform mean pressure gradient over the whole domain, set every fluid step so that
    /// it gives the fluid back what the particles took along the axis: the mean weight is
    /// carried as by a container's floor, as periodic CFD-DEM codes do for a homogeneous
    /// suspension. Where the suspension is not uniform, its heavier parts still sink and the
    /// lighter rise (a convection that the grains' walls damp unevenly).
    MeanPressureGradient,
    /// Nothing: the particles' weight accelerates the fluid along the periodic axis (kept to
    /// measure what the balance changes).
    None,
}

/// Whether the particles act back on the fluid (`coupling.mode`).
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CouplingMode {
    /// Particle volume (fluid fraction) and momentum sources enter the flow.
    TwoWay,
    /// The flow carries the particles but does not feel them.
    OneWay,
}

fn default_timeout() -> f64 {
    60.0
}

fn default_connect_timeout() -> f64 {
    30.0
}
