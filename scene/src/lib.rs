//! The scene file: the single source of truth for a run. Both engines read the same TOML file;
//! the handshake compares a hash of what each of them parsed.
//!
//! Loading validates every value and names the file, line and key of what is wrong.

// Where each part lives: one module per section of the scene file (its structs, enums and
// serde defaults), then reading, validating and the quantities derived from a loaded scene.
mod coupling; // [coupling]
mod dem; // [dem]: material, walls, Coulomb, insertion, inlet and outlet
mod domain; // [domain]
mod dry; // a scene without [fluid]: what its [coupling] may hold, and its loop step
mod expect; // [expect]: read by the extremes suite only
mod fluid; // [fluid], [fluid.flow], [fluid.finite_volume]
pub mod insertion_draw;
mod output; // [output]
mod particles; // [particles]
mod run; // [run] // the random places of [dem.insertion], shared by the DEM engines

// SceneError, and loading: reading a file, the `base` merge, TOML errors with line and column.
mod error;
mod load;

// The materials resolved into a table of their pairs; the particle file (`particles.file`).
mod materials;
mod particle_file;

// Validation of a parsed scene, and the Check helper; the ranges it holds numbers to.
mod ranges;
mod validate;

// What follows from a loaded scene: steps, intervals, coupling mode, hash, case terms.
mod derived;

#[cfg(test)]
mod testing; // the scenes the unit tests start from

#[cfg(test)]
mod reference; // docs/SCENE.md from the schema, and the test that keeps it in step

pub use coupling::{CouplingMode, CouplingScheme, CouplingSection, DragUpdate, PeriodicWeight};
pub use dem::{
    CoulombImages, CoulombSection, CylinderWall, DemSection, InsertionSection, MaterialPair,
    MaterialSection, NamedMaterial, NormalModel, PlaneWall, SizeDistribution, WallCohesionModel,
};
pub use domain::DomainSection;
pub use error::{Location, SceneError};
pub use expect::{ExpectSection, Outcome};
pub use fluid::{
    FiniteVolumeSection, FluidBoundaries, FluidBoundary, FluidMode, FluidObstacle, FluidSection,
    FluidSolverKind, InitialFlow, PrescribedFlow, PressureSolverKind, WallTreatment,
};
pub use load::MAX_SCENE_BYTES;
pub use materials::{MaterialTable, PairValues, Solid, DEFAULT_MATERIAL};
pub use output::OutputSection;
pub use particles::ParticlesSection;
pub use ranges::{value_range, Bound, Range, VALUE_RANGES};
pub use run::RunSection;

use serde::{Deserialize, Serialize};

/// Longest wait for a peer a scene may set (`coupling.timeout_s`, `connect_timeout_s`), s.
pub const MAX_WAIT_S: f64 = 86_400.0;
/// Most coupling steps in one run (`run.end_time_s / coupling.dt_fluid_s`): about 3 years of
/// wall time at 0.1 ms a step.
pub const MAX_COUPLING_STEPS: f64 = 1e12;
/// Most DEM steps per coupling step.
pub const MAX_SUBSTEPS: u64 = 1_000_000;
/// Largest |gravity| a scene may set, m/s^2 (1000 g).
pub const MAX_GRAVITY_M_S2: f64 = 9_806.65;
/// Densest fluid a scene may set, kg/m^3 (mercury is 13 534).
pub const MAX_FLUID_DENSITY_KG_M3: f64 = 1e5;

/// Standard gravity, m/s^2 (CGPM 1901 conventional value).
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The scene's name, end time and gravity.
    pub run: RunSection,
    /// The time steps, the drag, the scheme and mode, the mapping, the waits.
    pub coupling: CouplingSection,
    /// The medium, and the flow: prescribed or finite-volume. Absent: a dry scene, which the
    /// DEM engine runs alone, with no fluid engine, no drag and no buoyancy (docs/DEM.md, "A
    /// dry run"); its `[coupling]` holds the DEM step only (`dt_dem_s`, and optionally
    /// `substeps`, the DEM steps per loop step, default 1).
    #[serde(default)]
    pub fluid: Option<FluidSection>,
    /// Size, density, capacity and the initial particles.
    pub particles: ParticlesSection,
    /// Output intervals, recordings, figures, checkpoints.
    #[serde(default)]
    pub output: OutputSection,
    /// The simulation box. Absent: unbounded, nothing periodic.
    #[serde(default)]
    pub domain: Option<DomainSection>,
    /// DEM physics beyond free particles: contacts, walls, cohesion, charge, insertion.
    #[serde(default)]
    pub dem: DemSection,
    /// The outcome a scene of `cases/extremes/` declares: read only by the extremes suite's
    /// test (`tests/tests/extremes.rs`), ignored by the engines and the runner.
    #[serde(default)]
    pub expect: Option<ExpectSection>,
    /// xxh3-64 of the scene file's bytes, set on parsing (see [`Scene::hash`]).
    #[serde(skip)]
    source_hash: u64,
}
