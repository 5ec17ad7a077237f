//! The scene file: the single source of truth for a run. Both engines read the same TOML file;
//! the handshake compares a hash of what each of them parsed.
//!
//! Loading validates every value and names the file, line and key of what is wrong.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub run: RunSection,
    pub coupling: CouplingSection,
    pub fluid: FluidSection,
    pub particles: ParticlesSection,
    #[serde(default)]
    pub output: OutputSection,
    /// The simulation box. Absent: unbounded, nothing periodic.
    #[serde(default)]
    pub domain: Option<DomainSection>,
    /// DEM physics beyond free particles: contacts, walls, cohesion, charge, insertion.
    #[serde(default)]
    pub dem: DemSection,
    /// xxh3-64 of the scene file's bytes, set on parsing (see [`Scene::hash`]).
    #[serde(skip)]
    source_hash: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSection {
    /// Lower corner, m.
    pub min_m: [f64; 3],
    /// Upper corner, m.
    pub max_m: [f64; 3],
    /// Periodic axes (x, y, z). The paper: y and z.
    #[serde(default)]
    pub periodic: [bool; 3],
}

impl DomainSection {
    /// Period length of each periodic axis, m.
    pub fn periods(&self) -> [Option<f64>; 3] {
        core::array::from_fn(|k| self.periodic[k].then(|| self.max_m[k] - self.min_m[k]))
    }
}

/// Contact material of the particles (the paper's Table 3) and of the walls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSection {
    /// Particle shear modulus G, Pa. The paper: 1e7.
    pub shear_modulus_pa: f64,
    /// Particle Poisson ratio. The paper: 0.25.
    pub poisson_ratio: f64,
    /// Coefficient of restitution, in (0, 1]. The paper: 0.55.
    pub restitution: f64,
    /// Coulomb friction coefficient. The paper: 0.8.
    pub friction: f64,
    /// Surface energy density gamma (the paper's SED), J/m^2, for JKR between particles
    /// (paper eqs. 3-4). 0 = plain Hertz-Mindlin. The paper: 0.001-0.1.
    #[serde(default)]
    pub surface_energy_j_m2: f64,
    /// Linear cohesion energy density K between particles and walls (paper eq. 14), J/m^3.
    /// 0 = none. The paper gives no value; our assumption must be stated by the scene.
    #[serde(default)]
    pub wall_cohesion_j_m3: f64,
    /// The normal law between particles by name (`"hertz"` or `"jkr"`). Absent: `"jkr"` when
    /// `surface_energy_j_m2` > 0, else `"hertz"`; read it through [`Self::normal_model`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal_model: Option<NormalModel>,
    /// The cohesion of the particle-wall contact by name (`"none"` or `"linear"`). Absent:
    /// `"linear"` when `wall_cohesion_j_m3` > 0, else `"none"`; read it through
    /// [`Self::wall_cohesion_model`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_cohesion_model: Option<WallCohesionModel>,
}

impl MaterialSection {
    /// The particle-particle normal law: the named one, or the one the values imply.
    pub fn normal_model(&self) -> NormalModel {
        self.normal_model
            .unwrap_or(if self.surface_energy_j_m2 > 0.0 {
                NormalModel::Jkr
            } else {
                NormalModel::Hertz
            })
    }

    /// The particle-wall cohesion: the named one, or the one the values imply.
    pub fn wall_cohesion_model(&self) -> WallCohesionModel {
        self.wall_cohesion_model
            .unwrap_or(if self.wall_cohesion_j_m3 > 0.0 {
                WallCohesionModel::Linear
            } else {
                WallCohesionModel::None
            })
    }
}

/// `dem.material.normal_model`: the normal law between two particles (docs/DEM.md, "Force
/// models"). Read through [`NormalModel::try_from`], so that a misspelt name is refused naming
/// the key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", try_from = "String")]
pub enum NormalModel {
    /// `"hertz"`: Hertz-Mindlin without adhesion (paper eqs. 6-13).
    Hertz,
    /// `"jkr"`: Hertz-Mindlin with the JKR normal law of paper eqs. 3-4; needs
    /// `surface_energy_j_m2` > 0.
    Jkr,
}

impl TryFrom<String> for NormalModel {
    type Error = String;

    fn try_from(value: String) -> Result<Self, String> {
        match value.as_str() {
            "hertz" => Ok(Self::Hertz),
            "jkr" => Ok(Self::Jkr),
            _ => Err(format!(
                "`dem.material.normal_model` = {value:?}: must be \"hertz\" or \"jkr\""
            )),
        }
    }
}

/// `dem.material.wall_cohesion_model`: the cohesion added to the Hertz-Mindlin particle-wall
/// contact (docs/DEM.md, "Force models").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", try_from = "String")]
pub enum WallCohesionModel {
    /// `"none"`: plain Hertz-Mindlin against the walls.
    None,
    /// `"linear"`: F = K A of paper eq. 14 on top; needs `wall_cohesion_j_m3` > 0.
    Linear,
}

impl TryFrom<String> for WallCohesionModel {
    type Error = String;

    fn try_from(value: String) -> Result<Self, String> {
        match value.as_str() {
            "none" => Ok(Self::None),
            "linear" => Ok(Self::Linear),
            _ => Err(format!(
                "`dem.material.wall_cohesion_model` = {value:?}: must be \"none\" or \"linear\""
            )),
        }
    }
}

/// A plane wall: particles stay on the side the normal points to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneWall {
    pub point_m: [f64; 3],
    pub normal: [f64; 3],
}

/// A solid cylinder along z (a soil grain of the paper's slab), centre (x, y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderWall {
    pub center_m: [f64; 2],
    pub radius_m: f64,
}

/// Coulomb repulsion between charged particles (paper eq. 15).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoulombSection {
    /// Charge of every particle, C. The paper: 1e-15 to 1e-14.
    pub charge_c: f64,
    /// Interaction cutoff, m. Must exceed the contact range (a particle diameter).
    pub cutoff_m: f64,
    /// Debye screening length, m (groundwater electrolyte). Absent: unscreened, as the paper.
    #[serde(default)]
    pub debye_length_m: Option<f64>,
    /// Recompute the Coulomb forces every this many DEM steps and hold them in between
    /// (multi-rate: the long-range force changes on the time particles take to move a fraction
    /// of their spacing, far longer than a contact). Default 1: every step.
    #[serde(default = "one")]
    pub refresh_every_steps: u64,
    /// Which periodic copies of a partner act (the paper's eq. 15 gives no range). Default
    /// `"sum"`: every image within the cutoff.
    #[serde(default)]
    pub images: CoulombImages,
    /// Relative permittivity eps_r of the medium between the particles, -: the force and the
    /// energy are divided by it. Default 1: vacuum, the paper's k_e = 8.988e9 N m^2 C^-2 as
    /// printed; water is about 78.5 at 25 C.
    #[serde(default = "unit_permittivity")]
    pub relative_permittivity: f64,
}

/// The periodic images a Coulomb pair sums (`dem.coulomb.images`); docs/DEM.md has what each
/// means physically and costs. Read through [`CoulombImages::try_from`], so that a misspelt
/// value is refused naming the key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case", try_from = "String")]
pub enum CoulombImages {
    /// `"sum"`: every periodic image of the partner within the cutoff (a periodic lattice of
    /// copies of the domain).
    #[default]
    Sum,
    /// `"nearest"`: the minimum image only, one per pair, if within the cutoff.
    Nearest,
    /// `"none"`: the direct separation of the two particles, no image at all (an isolated
    /// domain; particles still wrap through the periodic sides).
    #[serde(rename = "none")]
    FreeSpace,
}

impl TryFrom<String> for CoulombImages {
    type Error = String;

    fn try_from(value: String) -> Result<Self, String> {
        match value.as_str() {
            "sum" => Ok(Self::Sum),
            "nearest" => Ok(Self::Nearest),
            "none" => Ok(Self::FreeSpace),
            _ => Err(format!(
                "`dem.coulomb.images` = {value:?}: must be \"sum\", \"nearest\" or \"none\""
            )),
        }
    }
}

fn one() -> u64 {
    1
}

fn unit_permittivity() -> f64 {
    1.0
}

/// Particles entering through a plane x = const.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InsertionSection {
    /// x of the insertion plane, m. The paper: 0.3e-3 (0.3 mm from the inlet).
    pub plane_x_m: f64,
    /// Particles per second. The paper gives none; our assumption: 1000.
    pub rate_per_s: f64,
    /// Initial velocity of inserted particles, m/s. The paper: the inlet velocity.
    pub velocity_m_s: [f64; 3],
    /// Seed of the placement's random numbers (runs are reproducible).
    #[serde(default)]
    pub seed: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct DemSection {
    /// Contact material. Absent: particles do not touch (free particles).
    #[serde(default)]
    pub material: Option<MaterialSection>,
    #[serde(default)]
    pub planes: Vec<PlaneWall>,
    #[serde(default)]
    pub cylinders: Vec<CylinderWall>,
    #[serde(default)]
    pub coulomb: Option<CoulombSection>,
    #[serde(default)]
    pub insertion: Option<InsertionSection>,
    /// Particles whose centre passes x > outlet_x_m leave the model (counted as exited).
    #[serde(default)]
    pub outlet_x_m: Option<f64>,
    /// Particles whose centre passes x < inlet_x_m leave the model upstream, through the inlet
    /// face (counted as exited_inlet), as EDEM deletes particles leaving its domain. Absent: a
    /// particle there is outside the domain and stops the run.
    #[serde(default)]
    pub inlet_x_m: Option<f64>,
    /// Allow coupling.dt_dem_s above the Rayleigh time step (unstable contacts: tests only).
    #[serde(default)]
    pub allow_dt_above_rayleigh: bool,
    /// Allow a Coulomb cutoff shorter than the contact range (cuts the force inside contacts).
    #[serde(default)]
    pub allow_short_coulomb_cutoff: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// Short name of the scene, used for output folders.
    pub name: String,
    /// Simulated end time, seconds. Must be a whole number of fluid steps.
    pub end_time_s: f64,
    /// Gravitational acceleration, m/s^2. Default: standard gravity along -z.
    #[serde(default = "default_gravity")]
    pub gravity_m_s2: [f64; 3],
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -STANDARD_GRAVITY_M_S2]
}

/// How the drag force is applied during the DEM substeps of one coupling interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DragUpdate {
    /// The drag force received from the fluid is held constant for the whole interval.
    #[default]
    Interval,
    /// Drag is re-evaluated every DEM substep from the received fluid sample,
    /// F = K_D (u - v(t)) (FLUENT-EDEM style).
    Substep,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSection {
    /// Fluid (coupling) time step, seconds. The paper: 1e-5 s.
    pub dt_fluid_s: f64,
    /// DEM time step, seconds. The paper: 1e-7 s.
    pub dt_dem_s: f64,
    /// DEM steps per fluid step; must satisfy dt_fluid_s = substeps * dt_dem_s.
    pub substeps: u64,
    #[serde(default)]
    pub drag_update: DragUpdate,
    /// Drag law used by the fluid engine (see `drag::DragLaw`).
    #[serde(default)]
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
    /// the grid, m. Default: twice the particle diameter (seed grid: 2 cells). One cell size
    /// is cloud-in-cell.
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum CouplingScheme {
    /// The fluid advances with Particles(n), then samples the new flow for the DEM: the DEM
    /// waits for the fluid and the fluid for the DEM (docs/ARCHITECTURE.md, "One coupling step through the code").
    #[default]
    Sequential,
    /// Jacobi: the fluid samples its current flow for Particles(n) and answers at once, then
    /// both advance at the same time from the same exchanged state (the DEM sees the flow
    /// one fluid step older).
    Parallel,
}

/// What balances the particles' weight along a periodic axis (`coupling.periodic_weight`).
///
/// NOTE: the drag reaction hands the particles' weight to the fluid. In a closed container the
/// fluid's pressure rises towards the bottom and carries it (the hydrostatic load of the
/// suspension); along a periodic axis the pressure is periodic, has no mean gradient, and
/// nothing but the grains' no-slip walls holds the fluid back: it is driven along gravity
/// without bound, as fast as the inlet flow within hundredths of a second in the paper's slab.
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FiniteVolumeSection {
    /// Target cell edge, m: axis k gets max(1, round(L_k / cell_size_m)) cells. The paper: 20e-6.
    pub cell_size_m: f64,
    /// Cells along x, y, z; overrides `cell_size_m` when given.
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
    #[serde(default)]
    pub vtk_every_steps: u64,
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum FluidObstacle {
    /// Infinite cylinder along z, centre (x, y), m.
    Cylinder { center_m: [f64; 2], radius_m: f64 },
    /// Axis-aligned box, corners in m.
    Box { min_m: [f64; 3], max_m: [f64; 3] },
}

/// Treatment of a solid's no-slip wall on the Cartesian grid.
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FluidMode {
    #[default]
    Transient,
    Steady,
}

/// Initial field of a transient run.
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticlesSection {
    /// Particle diameter, metres. The paper: 20e-6.
    pub diameter_m: f64,
    /// Particle density, kg/m^3. The paper: 2600.
    pub density_kg_m3: f64,
    /// Most particles the run may ever hold; sizes the shared-memory segments.
    pub capacity: u64,
    /// Initial particle centres, metres.
    #[serde(default)]
    pub positions_m: Vec<[f64; 3]>,
    /// Initial velocity of every particle, m/s.
    #[serde(default)]
    pub initial_velocity_m_s: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Interval between output rows and snapshots, seconds. 0 writes every coupling step.
    #[serde(default)]
    pub interval_s: f64,
    /// Record every exchanged message to `exchange.rec` in the output folder.
    #[serde(default)]
    pub record_exchange: bool,
    /// Interval between VTK particle snapshots, seconds. Default: `interval_s`.
    #[serde(default)]
    pub snapshot_interval_s: Option<f64>,
    /// Draw `settling.png`: the first particle's velocity and displacement against seed
    /// eq. 23 integrated for the scene's drag law (the paper's Figure 2b).
    #[serde(default)]
    pub settling_figure: bool,
    /// Interval between checkpoints of both engines (`OUT/checkpoint/`, for `--resume`),
    /// seconds: a whole number of coupling steps. 0 or absent: no checkpoints (our default: a
    /// short run is cheaper to repeat than to checkpoint).
    #[serde(default)]
    pub checkpoint_interval_s: f64,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self {
            interval_s: 0.0,
            record_exchange: false,
            snapshot_interval_s: None,
            settling_figure: false,
            checkpoint_interval_s: 0.0,
        }
    }
}

/// What went wrong loading a scene. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: cannot read the case file: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    /// A case laid over its base does not fit the schema (no line: the two files are merged).
    #[error("{path}: {message}")]
    Schema { path: PathBuf, message: String },
    #[error("{path}: `{key}` = {value}: {reason}")]
    Invalid {
        path: PathBuf,
        key: String,
        value: String,
        reason: String,
    },
}

impl Scene {
    /// Reads, parses and validates a scene file.
    ///
    /// A scene may start from another: `base = "base.toml"` (a path relative to the scene's
    /// folder) loads that file first and lays this one over it, table by table, so that a
    /// parameter shared by several cases lives in one place. The case hash then covers both
    /// files.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let read = |p: &Path| {
            read_scene_text(p).map_err(|source| SceneError::Io {
                path: p.to_owned(),
                source,
            })
        };
        let text = read(path)?;
        let table = parse_table(&text, path)?;
        let Some(base) = table.get("base") else {
            return Self::parse(&text, path);
        };
        let Some(base) = base.as_str() else {
            return Err(SceneError::Invalid {
                path: path.to_owned(),
                key: "base".into(),
                value: base.to_string(),
                reason: "must be a path string".into(),
            });
        };
        let base_path = path.parent().unwrap_or(Path::new(".")).join(base);
        let base_text = read(&base_path)?;
        let mut merged = parse_table(&base_text, &base_path)?;
        if merged.contains_key("base") {
            return Err(SceneError::Invalid {
                path: base_path,
                key: "base".into(),
                value: base.to_owned(),
                reason: "a base scene cannot have a base of its own".into(),
            });
        }
        let mut overlay = table;
        overlay.remove("base");
        merge_tables(&mut merged, overlay);
        let label = PathBuf::from(format!("{} (on {})", path.display(), base_path.display()));
        let mut scene: Scene =
            toml::Value::Table(merged)
                .try_into()
                .map_err(|e: toml::de::Error| SceneError::Schema {
                    path: label.clone(),
                    message: e.message().trim().to_owned(),
                })?;
        scene.validate(&label)?;
        let mut both = base_text.into_bytes();
        both.push(0);
        both.extend_from_slice(text.as_bytes());
        scene.source_hash = xxhash_rust::xxh3::xxh3_64(&both);
        Ok(scene)
    }

    /// Parses and validates scene text; `path` is only used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Scene, SceneError> {
        let mut scene: Scene = toml::from_str(text).map_err(|e| parse_error(text, path, &e))?;
        scene.validate(path)?;
        scene.source_hash = xxhash_rust::xxh3::xxh3_64(text.as_bytes());
        Ok(scene)
    }

    /// Replaces the end time (the runner's `--duration`), re-validating it.
    pub fn with_end_time(mut self, end_time_s: f64, path: &Path) -> Result<Scene, SceneError> {
        self.run.end_time_s = end_time_s;
        self.validate(path)?;
        Ok(self)
    }

    /// Whether the fluid can feel the particles: a transient finite-volume flow.
    fn fluid_can_take_feedback(&self) -> bool {
        self.fluid.solver == FluidSolverKind::FiniteVolume
            && self
                .fluid
                .finite_volume
                .as_ref()
                .is_some_and(|f| f.mode == FluidMode::Transient)
    }

    /// `coupling.mode`, or its default: two-way where the fluid can feel the particles.
    pub fn coupling_mode(&self) -> CouplingMode {
        self.coupling
            .mode
            .unwrap_or(if self.fluid_can_take_feedback() {
                CouplingMode::TwoWay
            } else {
                CouplingMode::OneWay
            })
    }

    /// The axes along which the fluid's mean pressure gradient balances the particles' weight
    /// (`coupling.periodic_weight`): the periodic axes of the domain with a gravity component,
    /// in two-way coupling.
    pub fn periodic_weight_axes(&self) -> [bool; 3] {
        let on = self.coupling.periodic_weight != PeriodicWeight::None
            && self.coupling_mode() == CouplingMode::TwoWay;
        let periodic = self.domain.as_ref().map_or([false; 3], |d| d.periodic);
        core::array::from_fn(|k| on && periodic[k] && self.run.gravity_m_s2[k] != 0.0)
    }

    /// `coupling.mapping_half_width_m`, or its default: twice the particle diameter.
    pub fn mapping_half_width_m(&self) -> f64 {
        self.coupling
            .mapping_half_width_m
            .unwrap_or(2.0 * self.particles.diameter_m)
    }

    /// Number of coupling steps from t = 0 to the end time.
    pub fn coupling_steps(&self) -> u64 {
        (self.run.end_time_s / self.coupling.dt_fluid_s).round() as u64
    }

    /// Number of coupling steps between output rows (at least 1).
    pub fn output_every_steps(&self) -> u64 {
        ((self.output.interval_s / self.coupling.dt_fluid_s).round() as u64).max(1)
    }

    /// Number of coupling steps between VTK snapshots (at least 1).
    pub fn snapshot_every_steps(&self) -> u64 {
        match self.output.snapshot_interval_s {
            Some(s) => ((s / self.coupling.dt_fluid_s).round() as u64).max(1),
            None => self.output_every_steps(),
        }
    }

    /// Number of coupling steps between checkpoints; `None`: no checkpoints.
    pub fn checkpoint_every_steps(&self) -> Option<u64> {
        let s = self.output.checkpoint_interval_s;
        (s > 0.0).then(|| ((s / self.coupling.dt_fluid_s).round() as u64).max(1))
    }

    /// The case hash of the handshake: xxh3-64 of the scene file's bytes with the effective end
    /// time's IEEE-754 bits as the seed. Language-neutral (any xxh3 implementation with a seed
    /// computes it) and independent of how this crate's types evolve; two engines agree exactly
    /// when they read the same file with the same `--end-time`.
    pub fn hash(&self) -> u64 {
        xxhash_rust::xxh3::xxh3_64_with_seed(
            &self.source_hash.to_le_bytes(),
            self.run.end_time_s.to_bits(),
        )
    }

    /// The fluid's density and viscosity and the drag law, as every fluid engine needs them
    /// to build its samples.
    pub fn medium(&self) -> coupling_protocol::Medium {
        coupling_protocol::Medium {
            density_kg_m3: self.fluid.density_kg_m3,
            viscosity_pa_s: self.fluid.viscosity_pa_s,
            drag_law: self.coupling.drag_law,
        }
    }

    /// What the handshake compares: this scene's hash, steps, end time and capacity.
    pub fn case_terms(&self) -> coupling_protocol::CaseTerms {
        coupling_protocol::CaseTerms {
            case_hash: self.hash(),
            dt_fluid_s: self.coupling.dt_fluid_s,
            dt_dem_s: self.coupling.dt_dem_s,
            substeps: self.coupling.substeps,
            end_time_s: self.run.end_time_s,
            particle_capacity: self.particles.capacity,
        }
    }

    fn validate(&self, path: &Path) -> Result<(), SceneError> {
        let check = Check { path };
        let c = &self.coupling;
        let name = &self.run.name;
        let name_ok = name.len() <= 64
            && name
                .bytes()
                .next()
                .is_some_and(|b| b.is_ascii_alphanumeric())
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"-_.".contains(&b));
        if !name_ok {
            return Err(check.invalid(
                "run.name",
                format!("{name:?}"),
                "must be 1-64 characters from A-Z a-z 0-9 - _ . starting with a letter or digit (it names the output folder results/<run.name> and the run id)",
            ));
        }
        check.positive("run.end_time_s", self.run.end_time_s)?;
        check.finite3("run.gravity_m_s2", &self.run.gravity_m_s2)?;
        let g = self.run.gravity_m_s2;
        check.at_most(
            "run.gravity_m_s2",
            (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt(),
            MAX_GRAVITY_M_S2,
            "1000 g, beyond any centrifuge test",
        )?;
        check.positive("coupling.dt_fluid_s", c.dt_fluid_s)?;
        check.positive("coupling.dt_dem_s", c.dt_dem_s)?;
        if c.substeps == 0 {
            return Err(check.invalid("coupling.substeps", 0, "must be at least 1"));
        }
        if c.substeps > MAX_SUBSTEPS {
            return Err(check.invalid(
                "coupling.substeps",
                c.substeps,
                &format!("must be at most {MAX_SUBSTEPS:e} DEM steps per coupling step"),
            ));
        }
        let implied = c.substeps as f64 * c.dt_dem_s;
        if (implied - c.dt_fluid_s).abs() > 1e-9 * c.dt_fluid_s {
            return Err(check.invalid(
                "coupling.dt_fluid_s",
                c.dt_fluid_s,
                &format!(
                    "must equal coupling.substeps * coupling.dt_dem_s = {} * {} = {}",
                    c.substeps,
                    c.dt_dem_s,
                    coupling_protocol::handshake::short(implied)
                ),
            ));
        }
        let steps = self.run.end_time_s / c.dt_fluid_s;
        if steps > MAX_COUPLING_STEPS {
            return Err(check.invalid(
                "run.end_time_s",
                self.run.end_time_s,
                &format!(
                    "is {steps:.3e} coupling steps of coupling.dt_fluid_s = {}; a run may have at most {MAX_COUPLING_STEPS:e} (shorten the run or raise the step)",
                    coupling_protocol::handshake::short(c.dt_fluid_s)
                ),
            ));
        }
        if (steps - steps.round()).abs() > 1e-6 || steps.round() < 1.0 {
            return Err(check.invalid(
                "run.end_time_s",
                self.run.end_time_s,
                &format!(
                    "must be a whole number (>= 1) of fluid steps of {} s",
                    c.dt_fluid_s
                ),
            ));
        }
        if c.mode == Some(CouplingMode::TwoWay) && !self.fluid_can_take_feedback() {
            return Err(check.invalid(
                "coupling.mode",
                "\"two-way\"",
                "needs fluid.solver = \"finite-volume\" with fluid.finite_volume.mode = \"transient\" (a prescribed or frozen flow cannot feel the particles); set coupling.mode = \"one-way\"",
            ));
        }
        if let Some(w) = c.mapping_half_width_m {
            check.positive("coupling.mapping_half_width_m", w)?;
        }
        if !(c.min_fluid_fraction > 0.0 && c.min_fluid_fraction < 1.0) {
            return Err(check.invalid(
                "coupling.min_fluid_fraction",
                c.min_fluid_fraction,
                "must lie in (0, 1)",
            ));
        }
        check.non_negative(
            "coupling.fluid_fraction_tolerance",
            c.fluid_fraction_tolerance,
        )?;
        check.positive("coupling.timeout_s", c.timeout_s)?;
        check.at_most("coupling.timeout_s", c.timeout_s, MAX_WAIT_S, "one day")?;
        check.positive("coupling.connect_timeout_s", c.connect_timeout_s)?;
        check.at_most(
            "coupling.connect_timeout_s",
            c.connect_timeout_s,
            MAX_WAIT_S,
            "one day",
        )?;
        check.positive("fluid.density_kg_m3", self.fluid.density_kg_m3)?;
        check.at_most(
            "fluid.density_kg_m3",
            self.fluid.density_kg_m3,
            MAX_FLUID_DENSITY_KG_M3,
            "denser than any liquid",
        )?;
        check.positive("fluid.viscosity_pa_s", self.fluid.viscosity_pa_s)?;
        match &self.fluid.flow {
            PrescribedFlow::Uniform { velocity_m_s } => {
                check.finite3("fluid.flow.velocity_m_s", velocity_m_s)?
            }
            PrescribedFlow::Shear { rate_1_s, z0_m } => {
                check.finite("fluid.flow.rate_1_s", *rate_1_s)?;
                check.finite("fluid.flow.z0_m", *z0_m)?;
            }
        }
        let p = &self.particles;
        check.positive("particles.diameter_m", p.diameter_m)?;
        check.positive("particles.density_kg_m3", p.density_kg_m3)?;
        if p.capacity == 0 {
            return Err(check.invalid("particles.capacity", 0, "must be at least 1"));
        }
        if p.positions_m.len() as u64 > p.capacity {
            return Err(check.invalid(
                "particles.capacity",
                p.capacity,
                &format!(
                    "is smaller than the {} initial positions",
                    p.positions_m.len()
                ),
            ));
        }
        for (i, x) in p.positions_m.iter().enumerate() {
            check.finite3(&format!("particles.positions_m[{i}]"), x)?;
        }
        check.finite3("particles.initial_velocity_m_s", &p.initial_velocity_m_s)?;
        self.validate_dem(&check)?;
        self.validate_fluid(&check)?;
        if let Some(v) = self.output.snapshot_interval_s {
            check.positive("output.snapshot_interval_s", v)?;
        }
        if !(self.output.interval_s >= 0.0 && self.output.interval_s.is_finite()) {
            return Err(check.invalid("output.interval_s", self.output.interval_s, "must be >= 0"));
        }
        let every = self.output.checkpoint_interval_s;
        check.non_negative("output.checkpoint_interval_s", every)?;
        let steps = every / c.dt_fluid_s;
        if every > 0.0 && ((steps - steps.round()).abs() > 1e-6 || steps.round() < 1.0) {
            return Err(check.invalid(
                "output.checkpoint_interval_s",
                every,
                &format!(
                    "must be a whole number (>= 1) of coupling steps of {} s (0: no checkpoints)",
                    c.dt_fluid_s
                ),
            ));
        }
        Ok(())
    }
}

impl Scene {
    fn validate_dem(&self, check: &Check) -> Result<(), SceneError> {
        let radius = 0.5 * self.particles.diameter_m;
        if let Some(d) = &self.domain {
            check.finite3("domain.min_m", &d.min_m)?;
            check.finite3("domain.max_m", &d.max_m)?;
            for k in 0..3 {
                if d.max_m[k] <= d.min_m[k] {
                    return Err(check.invalid(
                        "domain.max_m",
                        format!("{:?}", d.max_m),
                        "must exceed domain.min_m on every axis",
                    ));
                }
            }
        }
        let dem = &self.dem;
        if let Some(m) = &dem.material {
            check.positive("dem.material.shear_modulus_pa", m.shear_modulus_pa)?;
            if !(m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5) {
                return Err(check.invalid(
                    "dem.material.poisson_ratio",
                    m.poisson_ratio,
                    "must lie in (-1, 0.5)",
                ));
            }
            if !(m.restitution > 0.0 && m.restitution <= 1.0) {
                return Err(check.invalid(
                    "dem.material.restitution",
                    m.restitution,
                    "must lie in (0, 1]",
                ));
            }
            check.non_negative("dem.material.friction", m.friction)?;
            check.non_negative("dem.material.surface_energy_j_m2", m.surface_energy_j_m2)?;
            check.non_negative("dem.material.wall_cohesion_j_m3", m.wall_cohesion_j_m3)?;
            // A named model must agree with the values it reads: a law named but switched off
            // by its value (or a value the named law would ignore) is a scene mistake.
            match (m.normal_model, m.surface_energy_j_m2 > 0.0) {
                (Some(NormalModel::Jkr), false) => {
                    return Err(check.invalid(
                        "dem.material.surface_energy_j_m2",
                        m.surface_energy_j_m2,
                        "must be > 0 with dem.material.normal_model = \"jkr\" (or name \"hertz\")",
                    ))
                }
                (Some(NormalModel::Hertz), true) => {
                    return Err(check.invalid(
                        "dem.material.surface_energy_j_m2",
                        m.surface_energy_j_m2,
                        "is ignored by dem.material.normal_model = \"hertz\": set it to 0, or name \"jkr\"",
                    ))
                }
                _ => {}
            }
            match (m.wall_cohesion_model, m.wall_cohesion_j_m3 > 0.0) {
                (Some(WallCohesionModel::Linear), false) => {
                    return Err(check.invalid(
                        "dem.material.wall_cohesion_j_m3",
                        m.wall_cohesion_j_m3,
                        "must be > 0 with dem.material.wall_cohesion_model = \"linear\" (or name \"none\")",
                    ))
                }
                (Some(WallCohesionModel::None), true) => {
                    return Err(check.invalid(
                        "dem.material.wall_cohesion_j_m3",
                        m.wall_cohesion_j_m3,
                        "is ignored by dem.material.wall_cohesion_model = \"none\": set it to 0, or name \"linear\"",
                    ))
                }
                _ => {}
            }
        }
        for (i, w) in dem.planes.iter().enumerate() {
            check.finite3(&format!("dem.planes[{i}].point_m"), &w.point_m)?;
            let n = w.normal;
            if !((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() > 0.0) {
                return Err(check.invalid(
                    &format!("dem.planes[{i}].normal"),
                    format!("{n:?}"),
                    "must be a non-zero vector",
                ));
            }
        }
        for (i, c) in dem.cylinders.iter().enumerate() {
            check.positive(&format!("dem.cylinders[{i}].radius_m"), c.radius_m)?;
            if let Some(d) = &self.domain {
                for k in 0..2 {
                    let inside = c.center_m[k] >= d.min_m[k] && c.center_m[k] <= d.max_m[k];
                    if !inside {
                        return Err(check.invalid(
                            &format!("dem.cylinders[{i}].center_m"),
                            format!("{:?}", c.center_m),
                            "lies outside the domain",
                        ));
                    }
                }
            }
        }
        if let (Some(inlet), Some(outlet)) = (dem.inlet_x_m, dem.outlet_x_m) {
            if !(inlet < outlet) {
                return Err(check.invalid(
                    "dem.inlet_x_m",
                    inlet,
                    &format!("must be upstream of dem.outlet_x_m = {outlet}"),
                ));
            }
        }
        if let (Some(inlet), Some(ins)) = (dem.inlet_x_m, &dem.insertion) {
            if !(ins.plane_x_m > inlet) {
                return Err(check.invalid(
                    "dem.inlet_x_m",
                    inlet,
                    &format!(
                        "must be upstream of the insertion plane dem.insertion.plane_x_m = {}",
                        ins.plane_x_m
                    ),
                ));
            }
        }
        if let Some(c) = &dem.coulomb {
            check.non_negative("dem.coulomb.charge_c", c.charge_c)?;
            check.positive("dem.coulomb.cutoff_m", c.cutoff_m)?;
            if c.refresh_every_steps == 0 {
                return Err(check.invalid(
                    "dem.coulomb.refresh_every_steps",
                    0,
                    "must be at least 1",
                ));
            }
            if let Some(l) = c.debye_length_m {
                check.positive("dem.coulomb.debye_length_m", l)?;
            }
            check.positive("dem.coulomb.relative_permittivity", c.relative_permittivity)?;
            if c.cutoff_m <= 2.0 * radius && !dem.allow_short_coulomb_cutoff {
                return Err(check.invalid(
                    "dem.coulomb.cutoff_m",
                    c.cutoff_m,
                    &format!("is not beyond the contact range (a particle diameter, {} m): raise it, or set dem.allow_short_coulomb_cutoff = true", 2.0 * radius),
                ));
            }
        }
        if let Some(ins) = &dem.insertion {
            check.finite("dem.insertion.plane_x_m", ins.plane_x_m)?;
            check.positive("dem.insertion.rate_per_s", ins.rate_per_s)?;
            check.finite3("dem.insertion.velocity_m_s", &ins.velocity_m_s)?;
            if self.domain.is_none() {
                return Err(check.invalid(
                    "dem.insertion.plane_x_m",
                    ins.plane_x_m,
                    "needs a [domain] to place particles in",
                ));
            }
        }
        // Initial particles must not overlap, also across a periodic side (sorted sweep along
        // x with the nearest image along the periodic axes: O(N log N); along a periodic x,
        // the particles within a diameter of the two ends are compared across the seam).
        let p = &self.particles.positions_m;
        let periods: [Option<f64>; 3] = core::array::from_fn(|k| {
            self.domain
                .as_ref()
                .filter(|dm| dm.periodic[k])
                .map(|dm| dm.max_m[k] - dm.min_m[k])
        });
        let distance = |a: usize, b: usize| -> f64 {
            (0..3)
                .map(|c| {
                    let mut dx = p[a][c] - p[b][c];
                    if let Some(l) = periods[c] {
                        dx -= l * (dx / l).round();
                    }
                    dx * dx
                })
                .sum::<f64>()
                .sqrt()
        };
        let mut order: Vec<usize> = (0..p.len()).collect();
        order.sort_by(|&a, &b| p[a][0].total_cmp(&p[b][0]));
        let d = 2.0 * radius;
        let overlap = |a: usize, b: usize| -> Result<(), SceneError> {
            let dist = distance(a, b);
            if dist < d {
                return Err(check.invalid(
                    &format!("particles.positions_m[{}]", a.max(b)),
                    format!("{:?}", p[a.max(b)]),
                    &format!("overlaps particles.positions_m[{}] (centres {dist:e} m apart, diameter {d:e} m)", a.min(b)),
                ));
            }
            Ok(())
        };
        for (k, &a) in order.iter().enumerate() {
            for &b in &order[k + 1..] {
                if p[b][0] - p[a][0] >= d {
                    break;
                }
                overlap(a, b)?;
            }
        }
        if let (Some(_), Some(dm)) = (periods[0], &self.domain) {
            let low = order.iter().take_while(|&&a| p[a][0] < dm.min_m[0] + d);
            for &a in low {
                let high = order
                    .iter()
                    .rev()
                    .take_while(|&&b| p[b][0] > dm.max_m[0] - d);
                for &b in high.filter(|&&b| b != a) {
                    overlap(a, b)?;
                }
            }
        }
        Ok(())
    }
}

impl Scene {
    /// The `finite-volume` fluid: grid, boundaries (periodic pairs consistent with each other
    /// and with `domain.periodic`), obstacles inside the domain, solver limits.
    fn validate_fluid(&self, check: &Check) -> Result<(), SceneError> {
        let Some(fv) = &self.fluid.finite_volume else {
            if self.fluid.solver == FluidSolverKind::FiniteVolume {
                return Err(check.invalid(
                    "fluid.solver",
                    "\"finite-volume\"",
                    "needs a [fluid.finite_volume] section",
                ));
            }
            return Ok(());
        };
        let key = |k: &str| format!("fluid.finite_volume.{k}");
        let Some(domain) = &self.domain else {
            return Err(check.invalid(
                &key("cell_size_m"),
                fv.cell_size_m,
                "needs a [domain] box to put the grid in",
            ));
        };
        check.positive(&key("cell_size_m"), fv.cell_size_m)?;
        let cells: [f64; 3] = match fv.cells {
            Some(n) => {
                if n.contains(&0) {
                    return Err(check.invalid(
                        &key("cells"),
                        format!("{n:?}"),
                        "every axis needs at least 1 cell",
                    ));
                }
                n.map(|c| c as f64)
            }
            None => core::array::from_fn(|k| {
                ((domain.max_m[k] - domain.min_m[k]) / fv.cell_size_m)
                    .round()
                    .max(1.0)
            }),
        };
        let total = cells[0] * cells[1] * cells[2];
        if total > 2e8 {
            return Err(check.invalid(
                &key("cell_size_m"),
                fv.cell_size_m,
                &format!("gives {total:e} cells, more than the 2e8 this solver allows"),
            ));
        }
        const AXES: [char; 3] = ['x', 'y', 'z'];
        for (k, axis) in AXES.iter().enumerate() {
            let (lo, hi) = fv.boundaries.axis(k);
            let (lo_key, hi_key) = (
                key(&format!("boundaries.{axis}_min")),
                key(&format!("boundaries.{axis}_max")),
            );
            let (lo_p, hi_p) = (
                *lo == FluidBoundary::Periodic,
                *hi == FluidBoundary::Periodic,
            );
            if lo_p != hi_p {
                let (bad, other) = if lo_p {
                    (&hi_key, &lo_key)
                } else {
                    (&lo_key, &hi_key)
                };
                return Err(check.invalid(
                    bad,
                    "not periodic",
                    &format!(
                        "must be periodic too, because {other} is: periodic sides come in pairs"
                    ),
                ));
            }
            if lo_p != domain.periodic[k] {
                return Err(check.invalid(
                    &format!("domain.periodic[{k}]"),
                    domain.periodic[k],
                    &format!("disagrees with {lo_key} / {hi_key} (periodic: {lo_p}): the fluid and the DEM must see the same periodic pairs"),
                ));
            }
            for (side, b) in [(&lo_key, lo), (&hi_key, hi)] {
                match b {
                    FluidBoundary::VelocityInlet { velocity_m_s } => {
                        check.finite3(&format!("{side}.velocity_m_s"), velocity_m_s)?
                    }
                    FluidBoundary::PressureOutlet { pressure_pa } => {
                        check.finite(&format!("{side}.pressure_pa"), *pressure_pa)?
                    }
                    FluidBoundary::Periodic | FluidBoundary::Wall => {}
                }
            }
        }
        let inside = |k: usize, x: f64| x >= domain.min_m[k] && x <= domain.max_m[k];
        for (i, o) in fv.obstacles.iter().enumerate() {
            let at = key(&format!("obstacles[{i}]"));
            match o {
                FluidObstacle::Cylinder { center_m, radius_m } => {
                    check.positive(&format!("{at}.radius_m"), *radius_m)?;
                    if !(center_m.iter().all(|x| x.is_finite())
                        && inside(0, center_m[0])
                        && inside(1, center_m[1]))
                    {
                        return Err(check.invalid(
                            &format!("{at}.center_m"),
                            format!("{center_m:?}"),
                            "lies outside the domain",
                        ));
                    }
                }
                FluidObstacle::Box { min_m, max_m } => {
                    check.finite3(&format!("{at}.min_m"), min_m)?;
                    check.finite3(&format!("{at}.max_m"), max_m)?;
                    if (0..3).any(|k| max_m[k] <= min_m[k]) {
                        return Err(check.invalid(
                            &format!("{at}.max_m"),
                            format!("{max_m:?}"),
                            "must exceed min_m on every axis",
                        ));
                    }
                    if (0..3).any(|k| max_m[k] <= domain.min_m[k] || min_m[k] >= domain.max_m[k]) {
                        return Err(check.invalid(
                            &format!("{at}.min_m"),
                            format!("{min_m:?}"),
                            "the box lies outside the domain",
                        ));
                    }
                }
            }
        }
        check.finite3(
            &key("driving_pressure_gradient_pa_m"),
            &fv.driving_pressure_gradient_pa_m,
        )?;
        if !(fv.max_cfl > 0.0 && fv.max_cfl <= 1.0) {
            return Err(check.invalid(&key("max_cfl"), fv.max_cfl, "must lie in (0, 1]"));
        }
        if !(fv.max_viscous_number > 0.0 && fv.max_viscous_number <= 0.5) {
            return Err(check.invalid(
                &key("max_viscous_number"),
                fv.max_viscous_number,
                "must lie in (0, 0.5] (explicit diffusion)",
            ));
        }
        check.positive(&key("steady_tolerance"), fv.steady_tolerance)?;
        if fv.steady_max_iterations == 0 {
            return Err(check.invalid(&key("steady_max_iterations"), 0, "must be at least 1"));
        }
        Ok(())
    }
}

struct Check<'a> {
    path: &'a Path,
}

impl Check<'_> {
    fn invalid(&self, key: &str, value: impl std::fmt::Display, reason: &str) -> SceneError {
        SceneError::Invalid {
            path: self.path.to_owned(),
            key: key.to_owned(),
            value: value.to_string(),
            reason: reason.to_owned(),
        }
    }

    fn positive(&self, key: &str, value: f64) -> Result<(), SceneError> {
        if value > 0.0 && value.is_finite() {
            Ok(())
        } else {
            Err(self.invalid(key, value, "must be a finite number > 0"))
        }
    }

    fn non_negative(&self, key: &str, value: f64) -> Result<(), SceneError> {
        if value >= 0.0 && value.is_finite() {
            Ok(())
        } else {
            Err(self.invalid(key, value, "must be a finite number >= 0"))
        }
    }

    fn at_most(&self, key: &str, value: f64, limit: f64, what: &str) -> Result<(), SceneError> {
        if value <= limit {
            Ok(())
        } else {
            Err(self.invalid(key, value, &format!("must be at most {limit:e} ({what})")))
        }
    }

    fn finite(&self, key: &str, value: f64) -> Result<(), SceneError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(self.invalid(key, value, "must be finite"))
        }
    }

    fn finite3(&self, key: &str, v: &[f64; 3]) -> Result<(), SceneError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.invalid(key, format!("{v:?}"), "every component must be finite"))
        }
    }
}

fn parse_table(text: &str, path: &Path) -> Result<toml::Table, SceneError> {
    text.parse::<toml::Table>()
        .map_err(|e| parse_error(text, path, &e))
}

/// A TOML error with the file, line and column it points at.
fn parse_error(text: &str, path: &Path, e: &toml::de::Error) -> SceneError {
    let (line, column) = e
        .span()
        .map(|s| line_column(text, s.start))
        .unwrap_or((1, 1));
    SceneError::Parse {
        path: path.to_owned(),
        line,
        column,
        message: e.message().trim().to_owned(),
    }
}

/// Largest scene file read, bytes: far above any scene (a thousand listed particles take
/// about 50 kB), far below what a mistaken path (`base = "/dev/urandom"`) would stream.
pub const MAX_SCENE_BYTES: u64 = 16 << 20;

/// A scene file's text: a regular file of at most [`MAX_SCENE_BYTES`], read no further.
fn read_scene_text(path: &Path) -> std::io::Result<String> {
    use std::io::Read;
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(std::io::Error::other(
            "not a regular file (a scene is a TOML text file)",
        ));
    }
    let mut text = String::new();
    file.take(MAX_SCENE_BYTES + 1).read_to_string(&mut text)?;
    if text.len() as u64 > MAX_SCENE_BYTES {
        return Err(std::io::Error::other(format!(
            "larger than {} MiB, the most a scene file may hold",
            MAX_SCENE_BYTES >> 20
        )));
    }
    Ok(text)
}

/// Lays `top` over `base`: tables merge key by key, anything else (values, arrays) replaces.
fn merge_tables(base: &mut toml::Table, top: toml::Table) {
    for (key, value) in top {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(t)) => merge_tables(b, t),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// 1-based line and column of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
[run]
name = "t"
end_time_s = 1e-4

[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100

[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001

[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 4
positions_m = [[0.0, 0.0, 0.0]]
"#;

    fn parse(text: &str) -> Result<Scene, SceneError> {
        Scene::parse(text, Path::new("case.toml"))
    }

    #[test]
    fn minimal_scene_loads_with_defaults() {
        let s = parse(MINIMAL).unwrap();
        assert_eq!(s.coupling_steps(), 10);
        assert_eq!(s.run.gravity_m_s2[2], -STANDARD_GRAVITY_M_S2);
        assert_eq!(s.output_every_steps(), 1);
    }

    #[test]
    fn coupling_mode_defaults_to_what_the_fluid_can_do_and_refuses_two_way_otherwise() {
        let s = parse(MINIMAL).unwrap();
        // The minimal scene has a prescribed flow: one-way by default, no mapping.
        assert_eq!(s.coupling_mode(), CouplingMode::OneWay);
        assert_eq!(s.coupling.scheme, CouplingScheme::Sequential);
        assert_eq!(s.mapping_half_width_m(), 40e-6);
        let text = MINIMAL.replace("substeps = 100", "substeps = 100\nmode = \"two-way\"");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(
            msg.contains("coupling.mode") && msg.contains("one-way"),
            "{msg}"
        );
        for (key, value) in [
            ("min_fluid_fraction", "1.0"),
            ("mapping_half_width_m", "0.0"),
            ("fluid_fraction_tolerance", "-1e-3"),
        ] {
            let text = MINIMAL.replace(
                "substeps = 100",
                &format!("substeps = 100\n{key} = {value}"),
            );
            let msg = parse(&text).unwrap_err().to_string();
            assert!(msg.contains(&format!("coupling.{key}")), "{msg}");
        }
    }

    #[test]
    fn checkpoint_interval_is_a_whole_number_of_coupling_steps() {
        assert_eq!(parse(MINIMAL).unwrap().checkpoint_every_steps(), None);
        let with = |v: &str| format!("{MINIMAL}\n[output]\ncheckpoint_interval_s = {v}\n");
        assert_eq!(
            parse(&with("3e-5")).unwrap().checkpoint_every_steps(),
            Some(3)
        );
        assert_eq!(parse(&with("0")).unwrap().checkpoint_every_steps(), None);
        for bad in ["1.5e-5", "-1e-5"] {
            let msg = parse(&with(bad)).unwrap_err().to_string();
            assert!(msg.contains("output.checkpoint_interval_s"), "{msg}");
        }
    }

    /// Values that once passed validation and then panicked (a wait too long for a Duration)
    /// or ran "forever" (2^64 - 1 steps), or finished with infinite energies.
    #[test]
    fn values_beyond_what_a_run_can_hold_are_refused_naming_the_key() {
        for (from, to, key) in [
            (
                "substeps = 100",
                "substeps = 100\ntimeout_s = 1e20",
                "coupling.timeout_s",
            ),
            (
                "substeps = 100",
                "substeps = 100\nconnect_timeout_s = 1e308",
                "coupling.connect_timeout_s",
            ),
            ("end_time_s = 1e-4", "end_time_s = 1e308", "run.end_time_s"),
            (
                "end_time_s = 1e-4",
                "end_time_s = 1e-4\ngravity_m_s2 = [0.0, 0.0, -1e308]",
                "run.gravity_m_s2",
            ),
            (
                "density_kg_m3 = 998.2",
                "density_kg_m3 = 1e308",
                "fluid.density_kg_m3",
            ),
        ] {
            let text = MINIMAL.replacen(from, to, 1);
            assert_ne!(text, MINIMAL);
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.contains(key) && e.contains("at most"), "{key}: {e}");
        }
    }

    /// `run.name` names the default output folder and the run id: it may not escape
    /// `results/`, be absolute, or start the run id with "-".
    #[test]
    fn a_run_name_that_is_not_a_plain_folder_name_is_refused() {
        for bad in ["../../x", "/tmp/x", "", "-x", ".hidden", "caf\u{e9}", "a b"] {
            let text = MINIMAL.replacen("name = \"t\"", &format!("name = {bad:?}"), 1);
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.contains("run.name"), "{bad:?}: {e}");
        }
        for good in ["case1", "two-way_short.v2"] {
            let text = MINIMAL.replacen("name = \"t\"", &format!("name = {good:?}"), 1);
            parse(&text).unwrap();
        }
    }

    /// `base = "/dev/urandom"` was read without limit (3.7 GB after 20 s); a device or a
    /// file beyond the size limit is refused, naming it (an unbounded read would hang here).
    #[test]
    fn a_base_that_is_not_a_scene_sized_file_is_refused_without_reading_it() {
        let dir = std::env::temp_dir().join(format!("cfddem-scene-big-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let case = dir.join("case.toml");
        std::fs::write(&case, "base = \"/dev/urandom\"\n").unwrap();
        let e = Scene::load(&case).unwrap_err().to_string();
        assert!(
            e.contains("/dev/urandom") && e.contains("not a regular file"),
            "{e}"
        );
        let big = dir.join("big.toml");
        let f = std::fs::File::create(&big).unwrap();
        f.set_len(MAX_SCENE_BYTES + 1).unwrap();
        std::fs::write(&case, "base = \"big.toml\"\n").unwrap();
        let e = Scene::load(&case).unwrap_err().to_string();
        assert!(
            e.contains("big.toml") && e.contains("larger than 16 MiB"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let text = MINIMAL.replace("capacity = 4", "capacity = 4\ncolour = \"red\"");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.starts_with("case.toml:19:"), "{msg}");
        assert!(msg.contains("unknown field `colour`"), "{msg}");
    }

    #[test]
    fn malformed_toml_names_the_line() {
        let text = MINIMAL.replace("substeps = 100", "substeps = = 100");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.starts_with("case.toml:9:"), "{msg}");
    }

    #[test]
    fn missing_key_is_named() {
        let text = MINIMAL.replace("viscosity_pa_s = 0.001", "");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.contains("viscosity_pa_s"), "{msg}");
    }

    #[test]
    fn out_of_range_values_name_key_and_value() {
        let cases = [
            (
                "diameter_m = 20e-6",
                "diameter_m = -1.0",
                "particles.diameter_m` = -1",
            ),
            (
                "dt_dem_s = 1e-7",
                "dt_dem_s = 2e-7",
                "coupling.dt_fluid_s` = 0.00001",
            ),
            ("end_time_s = 1e-4", "end_time_s = 1.5e-5", "run.end_time_s"),
            ("capacity = 4", "capacity = 0", "particles.capacity` = 0"),
        ];
        for (from, to, expected) in cases {
            let msg = parse(&MINIMAL.replace(from, to)).unwrap_err().to_string();
            assert!(msg.contains(expected), "{to}: {msg}");
        }
    }

    const MATERIAL: &str = "\n[dem.material]\nshear_modulus_pa = 1e7\npoisson_ratio = 0.25\nrestitution = 0.55\nfriction = 0.8\n";

    /// Scenes without the model keys keep their meaning: the law follows from the values, as
    /// before the keys existed; a named law that agrees with its values is taken as named.
    #[test]
    fn material_models_default_to_what_the_values_imply() {
        let material = |extra: &str| {
            let s = parse(&format!("{MINIMAL}{MATERIAL}{extra}")).unwrap();
            let m = s.dem.material.unwrap();
            (m.normal_model(), m.wall_cohesion_model())
        };
        use NormalModel::*;
        use WallCohesionModel::Linear;
        assert_eq!(material(""), (Hertz, WallCohesionModel::None));
        assert_eq!(
            material("surface_energy_j_m2 = 0.1\nwall_cohesion_j_m3 = 1e3\n"),
            (Jkr, Linear)
        );
        assert_eq!(
            material("normal_model = \"jkr\"\nsurface_energy_j_m2 = 0.1\nwall_cohesion_model = \"linear\"\nwall_cohesion_j_m3 = 1e3\n"),
            (Jkr, Linear)
        );
        assert_eq!(
            material("normal_model = \"hertz\"\nwall_cohesion_model = \"none\"\n"),
            (Hertz, WallCohesionModel::None)
        );
    }

    #[test]
    fn bad_dem_scenes_are_refused_naming_the_key() {
        let with = |extra: &str| parse(&format!("{MINIMAL}{extra}"));
        assert!(with(MATERIAL).is_ok());
        let cases = [
            (
                MATERIAL.replace("0.55", "0.0"),
                "dem.material.restitution` = 0: must lie in (0, 1]",
            ),
            (
                MATERIAL.replace("0.55", "1.2"),
                "dem.material.restitution` = 1.2",
            ),
            (
                MATERIAL.replace("1e7", "-5"),
                "dem.material.shear_modulus_pa` = -5",
            ),
            (
                MATERIAL.replace("1e7", "0"),
                "dem.material.shear_modulus_pa` = 0",
            ),
            (
                format!("{MATERIAL}[dem.coulomb]\ncharge_c = 1e-14\ncutoff_m = 1e-5\n"),
                "dem.coulomb.cutoff_m` = 0.00001: is not beyond the contact range",
            ),
            (
                format!("{MATERIAL}normal_model = \"jkr\"\n"),
                "dem.material.surface_energy_j_m2` = 0: must be > 0 with dem.material.normal_model = \"jkr\"",
            ),
            (
                format!("{MATERIAL}normal_model = \"hertz\"\nsurface_energy_j_m2 = 0.1\n"),
                "dem.material.surface_energy_j_m2` = 0.1: is ignored by dem.material.normal_model = \"hertz\"",
            ),
            (
                format!("{MATERIAL}wall_cohesion_model = \"linear\"\n"),
                "dem.material.wall_cohesion_j_m3` = 0: must be > 0 with dem.material.wall_cohesion_model = \"linear\"",
            ),
            (
                format!("{MATERIAL}wall_cohesion_model = \"none\"\nwall_cohesion_j_m3 = 1e3\n"),
                "dem.material.wall_cohesion_j_m3` = 1000: is ignored by dem.material.wall_cohesion_model = \"none\"",
            ),
            (
                format!("{MATERIAL}normal_model = \"dmt\"\n"),
                "`dem.material.normal_model` = \"dmt\": must be \"hertz\" or \"jkr\"",
            ),
            (
                format!("{MATERIAL}wall_cohesion_model = \"sjkr\"\n"),
                "`dem.material.wall_cohesion_model` = \"sjkr\": must be \"none\" or \"linear\"",
            ),
        ];
        for (extra, expected) in cases {
            let msg = with(&extra).unwrap_err().to_string();
            assert!(msg.contains(expected), "{extra}: {msg}");
        }
        // An open inlet must lie upstream of the outlet and of the insertion plane.
        let open = |inlet: &str, plane: &str| {
            format!("\n[domain]\nmin_m = [-1e-3, -1e-3, -1e-3]\nmax_m = [1e-3, 1e-3, 1e-3]\n[dem]\noutlet_x_m = 1e-3\ninlet_x_m = {inlet}\n[dem.insertion]\nplane_x_m = {plane}\nrate_per_s = 10\nvelocity_m_s = [0.0, 0.0, 0.0]\n")
        };
        assert!(
            with(&open("0.0", "0.3e-3")).is_ok(),
            "{:?}",
            with(&open("0.0", "0.3e-3"))
        );
        let msg = with(&open("2e-3", "0.3e-3")).unwrap_err().to_string();
        assert!(
            msg.contains("dem.inlet_x_m` = 0.002: must be upstream of dem.outlet_x_m"),
            "{msg}"
        );
        let msg = with(&open("0.5e-3", "0.3e-3")).unwrap_err().to_string();
        assert!(
            msg.contains("must be upstream of the insertion plane"),
            "{msg}"
        );
        // Coulomb's options: the images by name, the permittivity positive and finite.
        let coulomb = |options: &str| {
            with(&format!(
                "{MATERIAL}[dem.coulomb]\ncharge_c = 1e-14\ncutoff_m = 2e-4\n{options}"
            ))
        };
        let c = coulomb("").unwrap().dem.coulomb.unwrap();
        assert_eq!(
            (c.images, c.relative_permittivity),
            (CoulombImages::Sum, 1.0)
        );
        for (text, images) in [
            ("sum", CoulombImages::Sum),
            ("nearest", CoulombImages::Nearest),
            ("none", CoulombImages::FreeSpace),
        ] {
            let c = coulomb(&format!(
                "images = \"{text}\"\nrelative_permittivity = 78.5\n"
            ));
            let c = c.unwrap().dem.coulomb.unwrap();
            assert_eq!((c.images, c.relative_permittivity), (images, 78.5));
        }
        let msg = coulomb("images = \"all\"\n").unwrap_err().to_string();
        assert!(
            msg.contains(
                "`dem.coulomb.images` = \"all\": must be \"sum\", \"nearest\" or \"none\""
            ),
            "{msg}"
        );
        for bad in ["0.0", "-78.5", "nan", "inf"] {
            let msg = coulomb(&format!("relative_permittivity = {bad}\n"))
                .unwrap_err()
                .to_string();
            assert!(
                msg.contains("dem.coulomb.relative_permittivity")
                    && msg.contains("must be a finite number > 0"),
                "{bad}: {msg}"
            );
        }
        // The explicit override lets a short cutoff through.
        let short_ok = format!("\n[dem]\nallow_short_coulomb_cutoff = true\n{MATERIAL}[dem.coulomb]\ncharge_c = 1e-14\ncutoff_m = 1e-5\n");
        assert!(with(&short_ok).is_ok(), "{:?}", with(&short_ok));
        for (key, text) in [
            (
                "particles.density_kg_m3",
                MINIMAL.replace("density_kg_m3 = 2600", "density_kg_m3 = -1"),
            ),
            (
                "particles.diameter_m",
                MINIMAL.replace("diameter_m = 20e-6", "diameter_m = 0"),
            ),
        ] {
            let msg = parse(&text).unwrap_err().to_string();
            assert!(msg.contains(key), "{msg}");
        }
    }

    #[test]
    fn overlapping_initial_particles_are_refused() {
        let text = MINIMAL.replace(
            "positions_m = [[0.0, 0.0, 0.0]]",
            "positions_m = [[0.0, 0.0, 0.0], [5e-5, 0, 0], [1.5e-5, 0.0, 0.0]]",
        );
        let msg = parse(&text).unwrap_err().to_string();
        assert!(
            msg.contains("particles.positions_m[2]")
                && msg.contains("overlaps particles.positions_m[0]"),
            "{msg}"
        );
        let apart = MINIMAL.replace(
            "positions_m = [[0.0, 0.0, 0.0]]",
            "positions_m = [[0.0, 0.0, 0.0], [2e-5, 0.0, 0.0]]",
        );
        assert!(parse(&apart).is_ok(), "touching is not overlapping");
        // Across a periodic side: 1 um and 999 um in a 1 mm periodic box are 2 um apart.
        for axis in 0..3 {
            let mut a = [5e-4; 3];
            let mut b = [5e-4; 3];
            a[axis] = 1e-6;
            b[axis] = 999e-6;
            let text = MINIMAL.replace(
                "positions_m = [[0.0, 0.0, 0.0]]",
                &format!(
                    "positions_m = [{a:?}, {b:?}]\n[domain]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [1e-3, 1e-3, 1e-3]\nperiodic = [true, true, true]"
                ),
            );
            let msg = parse(&text).unwrap_err().to_string();
            assert!(
                msg.contains("overlaps particles.positions_m[0]"),
                "axis {axis}: {msg}"
            );
        }
    }

    #[test]
    fn a_case_on_a_base_overrides_only_what_it_names() {
        let dir = std::env::temp_dir().join(format!("cfddem-scene-base-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("base.toml"), MINIMAL).unwrap();
        std::fs::write(
            dir.join("case.toml"),
            "base = \"base.toml\"\n[particles]\ncapacity = 7\n",
        )
        .unwrap();
        let s = Scene::load(&dir.join("case.toml")).unwrap();
        assert_eq!(s.particles.capacity, 7);
        assert_eq!(s.particles.diameter_m, 20e-6, "kept from the base");
        let base = Scene::load(&dir.join("base.toml")).unwrap();
        assert_ne!(s.hash(), base.hash());
        std::fs::write(
            dir.join("bad.toml"),
            "base = \"base.toml\"\n[particles]\ncolour = 1\n",
        )
        .unwrap();
        let msg = Scene::load(&dir.join("bad.toml")).unwrap_err().to_string();
        assert!(
            msg.contains("bad.toml (on ") && msg.contains("unknown field `colour`"),
            "{msg}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn hash_covers_the_file_bytes_and_the_end_time() {
        let a = parse(MINIMAL).unwrap();
        assert_eq!(a.hash(), parse(MINIMAL).unwrap().hash());
        assert_ne!(
            a.hash(),
            parse(&MINIMAL.replace("capacity = 4", "capacity = 5"))
                .unwrap()
                .hash()
        );
        assert_ne!(
            a.hash(),
            parse(&MINIMAL.replace("capacity = 4", "capacity = 4 # note"))
                .unwrap()
                .hash()
        );
        let longer = a
            .clone()
            .with_end_time(2e-4, Path::new("case.toml"))
            .unwrap();
        assert_ne!(a.hash(), longer.hash());
        // The definition in PROTOCOL.md section 5, computed independently of Scene::hash.
        let file = xxhash_rust::xxh3::xxh3_64(MINIMAL.as_bytes());
        assert_eq!(
            a.hash(),
            xxhash_rust::xxh3::xxh3_64_with_seed(&file.to_le_bytes(), 1e-4f64.to_bits())
        );
    }
}
