//! One DEM coupling interval: `substeps` velocity-Verlet steps (with rotation) under contacts,
//! walls, Coulomb repulsion, gravity, buoyancy and the fluid force received for the interval.
//!
//! Split as rapier splits a physics step: the fixed parameters ([`DemParameters`], `Copy`),
//! what the scene builds once (the walls, the Coulomb model, the force pass of its named
//! contact models), the state that changes ([`DemState`], which a checkpoint serialises) and
//! the stages that advance it, one file each:
//!
//! | stage | file |
//! |---|---|
//! | fluid intake (`set_fluid`, drag per substep) | `simulation/fluid.rs` |
//! | substeps, neighbour refresh, Coulomb refresh | `simulation/forces.rs` |
//! | kicks and drift | `simulation/integrate.rs` |
//! | particle pairs (and walls on one thread) | `simulation/pair_pass.rs` |
//! | particle-wall contacts | `simulation/walls.rs` |
//! | outlet, inlet, domain and finiteness checks | `simulation/boundaries.rs` |
//! | insertion | `simulation/insertion.rs` |
//! | immobile particles | `simulation/attachment.rs` |
//!
//! Every stage ends its phase on the run's cost clock and counts the models it evaluated
//! (`simulation/cost.rs`): the DEM's part of the cost breakdown of `run.json`.

use crate::contact::{ContactParamError, ContactState};
use crate::coulomb::{CoulombCells, CoulombRepulsion, Periodicity};
use crate::neighbors::{NeighborError, NeighborList};
use crate::particles::ParticleSet;
use crate::physics::{rayleigh_time_step_s, ParticleLaws, WallLaws};
use crate::walls::Wall;
use cfddem_scene::{Scene, SizeDistribution};
use cost::DemPhase;
use coupling_protocol::FluidSample;
use forces::ForcePass;
use insertion::InsertionState;
use nalgebra::Vector3;
use pair_pass::PairOut;

pub use cost::{DemCost, DemCounters};
pub use insertion::{drawn_diameter_m, SplitMix64};
pub use params::{DemParameters, InsertionParams, SKIN_FRACTION};
pub use state::DemState;

/// Immobile (attached) particles: how long each has been in contact and slow.
pub mod attachment;
mod boundaries;
mod cost;
mod fluid;
mod forces;
mod insertion;
mod integrate;
mod pair_pass;
/// The fixed parameters of a run.
pub mod params;
/// The state of a [`DemSimulation`] between two coupling steps, and checkpoints.
pub mod state;
mod walls;

/// The fluid force on one particle for the current interval, as received.
#[derive(Debug, Clone, Copy, Default, serde::Serialize, serde::Deserialize)]
pub struct FluidForce {
    /// Fluid velocity at the particle, m/s.
    pub velocity: Vector3<f64>,
    /// Linear drag coefficient K_D, N s/m.
    pub drag_coefficient: f64,
    /// Drag force evaluated by the fluid at the start of the interval, N.
    pub drag: Vector3<f64>,
    /// Pressure-gradient force -V grad p (`coupling.pressure_gradient_force`), else 0, N.
    pub pressure: Vector3<f64>,
}

/// A particle that left through the outlet during the last interval: still reported to the
/// fluid once (radius 0, so without volume), with the momentum it took from the fluid.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Departed {
    pub id: u64,
    /// m.
    pub position: Vector3<f64>,
    /// m/s.
    pub velocity: Vector3<f64>,
    /// N s.
    pub momentum_from_fluid: Vector3<f64>,
}

/// Numerical trouble or a scene the DEM cannot run; each says what, where, and what to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NumericalError {
    #[error("particle {id} has a non-finite {what} at t = {time_s:e} s; reduce coupling.dt_dem_s or check the fluid forces")]
    NonFinite {
        id: u64,
        what: &'static str,
        time_s: f64,
    },
    #[error("particles {a} and {b} overlap by {percent:.1} % of a radius at t = {time_s:e} s (limit {limit} %, dem.max_overlap_fraction); reduce coupling.dt_dem_s or the impact speed, or raise dem.max_overlap_fraction if such overlaps are meant")]
    Overlap {
        a: u64,
        b: u64,
        percent: f64,
        limit: f64,
        time_s: f64,
    },
    #[error("particle {id} left the domain through {side} at t = {time_s:e} s (position {position:?}); check the walls, or reduce coupling.dt_dem_s")]
    LeftDomain {
        id: u64,
        side: &'static str,
        position: [f64; 3],
        time_s: f64,
    },
    #[error("coupling.dt_dem_s = {dt:e} s is {percent:.1} % of the Rayleigh time step {rayleigh:e} s{of}: contacts would be unstable; reduce coupling.dt_dem_s (and raise coupling.substeps), or set dem.allow_dt_above_rayleigh = true")]
    AboveRayleigh {
        dt: f64,
        rayleigh: f64,
        percent: f64,
        /// Which particle sets it, when the scene has more than one size or material.
        of: String,
    },
    #[error("dem.material: {0}")]
    Material(#[from] ContactParamError),
    #[error("neighbour search: {0}")]
    Neighbors(#[from] NeighborError),
    #[error("dem.coulomb: {0}")]
    Coulomb(String),
    #[error("particle {id} at t = {time_s:e} s: its drag relaxation time m / K_D = {relaxation_time_s:.3e} s is shorter than the {step_s:e} s over which the drag is applied, so the explicit drag update would overshoot the fluid velocity; set coupling.drag_update = \"exponential\" (stable for any step), or reduce {key} below {relaxation_time_s:.3e} s (larger particles or a less viscous fluid relax more slowly)")]
    StiffDrag {
        id: u64,
        relaxation_time_s: f64,
        step_s: f64,
        time_s: f64,
        key: &'static str,
    },
}

/// Running totals of the particle population.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Counters {
    pub inserted: u64,
    /// Left through the outlet (x > dem.outlet_x_m).
    pub exited: u64,
    /// Left upstream through the inlet face (x < dem.inlet_x_m).
    pub exited_inlet: u64,
}

/// What the scene builds once besides the parameters: fixed for the run, not `Copy`.
pub(crate) struct World {
    /// Planes and cylinders, in scene order (planes first).
    pub walls: Vec<Wall>,
    /// The material of each wall (`dem.planes[].material`, `dem.cylinders[].material`).
    pub wall_material: Vec<u16>,
    /// Gravity less buoyancy of a particle of each material, m/s^2 (the default material's is
    /// `DemParameters::reduced_gravity_m_s2`).
    pub gravity: Vec<Vector3<f64>>,
    /// The Coulomb pass, if the particles are charged.
    pub coulomb: Option<CoulombRepulsion>,
    /// The diameters insertion draws from (`dem.insertion.size_distribution`); `None`: every
    /// inserted particle has `particles.diameter_m`.
    pub insertion_sizes: Option<SizeDistribution>,
}

/// Buffers every pass overwrites; not part of the state.
#[derive(Default)]
pub(crate) struct Scratch {
    /// Per-pair results of the parallel contact pass.
    pub pair_out: Vec<PairOut>,
    /// Each particle's wall contacts of the parallel contact pass: (force, torque) in wall
    /// order, added after its pair forces.
    pub wall_out: Vec<Vec<(Vector3<f64>, Vector3<f64>)>>,
    /// The Coulomb pass's cell list.
    pub coulomb_cells: CoulombCells,
    /// The walls each particle can touch before the neighbour list is rebuilt (those within
    /// the wall law's reach plus the skin when it was built), CSR by slot: particle i's are
    /// `wall_near[wall_near_start[i]..wall_near_start[i + 1]]`, in wall order. Built with the
    /// neighbour list; empty (every wall is tested) without one.
    pub wall_near_start: Vec<u32>,
    pub wall_near: Vec<u16>,
    /// The phase clock and the counters of the cost breakdown (not state either: a resumed
    /// run counts its own segment).
    pub cost: DemCost,
}

impl Scratch {
    /// Slots moved or a state was restored: every wall is tested until the next rebuild.
    pub fn forget_near_walls(&mut self) {
        self.wall_near_start.clear();
    }
}

/// A DEM run: its parameters, its state, and the force pass built from the scene.
pub struct DemSimulation {
    /// Fixed at start-up.
    pub params: DemParameters,
    /// Everything that changes; a checkpoint is this, serialised.
    pub state: DemState,
    world: World,
    forces: Box<dyn ForcePass>,
    scratch: Scratch,
}

/// Refuses a DEM step above the Rayleigh time step of the particle that sets the shortest one
/// (the smallest and softest: T_R ~ R sqrt(rho / G)), over the initial particles and, when the
/// scene inserts particles or has none, the default particle (`particles.diameter_m` of the
/// default material).
fn check_rayleigh(
    scene: &Scene,
    table: &cfddem_scene::MaterialTable,
    particles: &ParticleSet,
    dt: f64,
) -> Result<(), NumericalError> {
    let of = |radius: f64, m: usize| {
        let s = table.solid(m);
        rayleigh_time_step_s(radius, s.density_kg_m3, s.shear_modulus_pa, s.poisson_ratio)
    };
    // Inserted particles are of the default material, at the smallest size insertion can
    // draw (a size distribution's lower bound, docs/DEM.md "Size distributions").
    let smallest_inserted_m = match &scene.dem.insertion {
        Some(i) => i
            .size_distribution
            .as_ref()
            .map_or(scene.particles.diameter_m, |s| s.diameter_range_m().0),
        None => scene.particles.diameter_m,
    };
    let default = (scene.dem.insertion.is_some() || particles.is_empty())
        .then(|| (of(0.5 * smallest_inserted_m, 0), None));
    let initial = (0..particles.len()).map(|i| {
        let m = particles.material[i] as usize;
        (of(particles.radius[i], m), Some(i))
    });
    let Some((rayleigh, which)) = default
        .into_iter()
        .chain(initial)
        .min_by(|a, b| a.0.total_cmp(&b.0))
    else {
        return Ok(());
    };
    tracing::info!(
        "dt_dem = {dt:e} s is {:.1} % of the Rayleigh time step {rayleigh:.4e} s",
        100.0 * dt / rayleigh
    );
    if dt > rayleigh && !scene.dem.allow_dt_above_rayleigh {
        let of = match (scene.beyond_one_particle_type(), which) {
            (None, _) => String::new(),
            (Some(_), Some(i)) => format!(
                " of particles.positions_m[{i}] (diameter {:e} m, material {:?})",
                2.0 * particles.radius[i],
                table.name(particles.material[i] as usize)
            ),
            (Some(_), None) => format!(
                " of an inserted particle (diameter {smallest_inserted_m:e} m, material \"default\")"
            ),
        };
        return Err(NumericalError::AboveRayleigh {
            dt,
            rayleigh,
            percent: 100.0 * dt / rayleigh,
            of,
        });
    }
    Ok(())
}

impl DemSimulation {
    pub fn from_scene(scene: &Scene) -> Result<Self, NumericalError> {
        let params = DemParameters::from_scene(scene);
        let p = &scene.particles;
        let table = scene.material_table();
        let density = |m: usize| {
            table
                .as_ref()
                .map_or(p.density_kg_m3, |t| t.solid(m).density_kg_m3)
        };
        let materials = scene.particle_materials();
        let mut particles = ParticleSet::default();
        for (i, x) in p.positions_m.iter().enumerate() {
            particles.push(
                i as u64,
                (*x).into(),
                p.initial_velocity_of(i).into(),
                0.5 * p.diameter_of(i),
                density(materials[i]),
            );
            particles.omega[i] = p.initial_angular_velocity_of(i).into();
            particles.material[i] = materials[i] as u16;
        }
        let dem = &scene.dem;
        // The largest particle the run can hold, initial or inserted (a size distribution's
        // bound included, docs/DEM.md "Size distributions"): the contact range.
        let r_max = particles
            .radius
            .iter()
            .copied()
            .fold(0.5 * scene.diameter_range_m().1, f64::max);
        let (particle_law, wall_law) = match &table {
            Some(t) => {
                check_rayleigh(scene, t, &particles, params.dt_s)?;
                (
                    Some(ParticleLaws::from_table(t)?),
                    Some(WallLaws::from_table(t)?),
                )
            }
            None => (None, None),
        };
        let neighbors = match &particle_law {
            Some(law) => {
                // The largest pair reaches farthest (its R* is r_max / 2).
                let range = 2.0 * r_max + law.max_reach_m(0.5 * r_max);
                Some(NeighborList::new(
                    r_max,
                    range,
                    params.skin_m,
                    params.periods,
                    params.origin_m,
                )?)
            }
            None => None,
        };
        let coulomb = match &dem.coulomb {
            Some(c) if c.charge_c > 0.0 => {
                let model = crate::coulomb::from_section(
                    c,
                    Periodicity::new(params.periods),
                    2.0 * r_max,
                    dem.allow_short_coulomb_cutoff,
                )
                .map_err(|e| NumericalError::Coulomb(e.to_string()))?;
                if let Some((axis, period)) = model.ambiguous_nearest_image() {
                    tracing::warn!(
                        "dem.coulomb.images = \"nearest\" with dem.coulomb.cutoff_m = {:e} m, \
                         more than half the period along {axis} ({period:e} m): a partner can \
                         have two images within the cutoff, and its force jumps where the \
                         nearest one changes (docs/DEM.md)",
                        c.cutoff_m
                    );
                }
                Some(model)
            }
            _ => None,
        };
        let walls: Vec<Wall> = dem
            .planes
            .iter()
            .map(Wall::plane)
            .chain(dem.cylinders.iter().map(Wall::cylinder))
            .collect();
        let wall_law = if walls.is_empty() { None } else { wall_law };
        let wall_material = scene
            .wall_materials()
            .into_iter()
            .map(|m| m as u16)
            .collect();
        // Gravity less buoyancy of each material (`DemParameters::reduced_gravity_m_s2`, which
        // is the default material's, with each material's density).
        let g = scene.run.gravity_m_s2;
        let gravity = (0..table.as_ref().map_or(1, |t| t.len()))
            .map(|m| match m {
                0 => params.reduced_gravity_m_s2,
                m => {
                    // A dry scene has no fluid to buoy the particles: gravity as given.
                    let f = scene
                        .buoyancy_fluid_density_kg_m3()
                        .map_or(1.0, |rho_f| 1.0 - rho_f / density(m));
                    Vector3::new(g[0] * f, g[1] * f, g[2] * f)
                }
            })
            .collect();
        let n = particles.len();
        let state = DemState {
            fluid: vec![FluidForce::default(); n],
            force: vec![Vector3::zeros(); n],
            torque: vec![Vector3::zeros(); n],
            drag: vec![Vector3::zeros(); n],
            wall_states: vec![Vec::new(); n],
            particles,
            neighbors,
            moved_too_far: false,
            charges: vec![params.charge_c; n],
            coulomb_force: vec![Vector3::zeros(); n],
            coulomb_age: u64::MAX,
            departed: Vec::new(),
            attachment: Default::default(),
            insertion: dem
                .insertion
                .as_ref()
                .map(|spec| InsertionState::new(spec.seed, n as u64)),
            counters: Counters {
                inserted: n as u64,
                exited: 0,
                exited_inlet: 0,
            },
            time_s: 0.0,
        };
        let mut sim = Self {
            params,
            state,
            world: World {
                walls,
                wall_material,
                gravity,
                coulomb,
                insertion_sizes: dem
                    .insertion
                    .as_ref()
                    .and_then(|i| i.size_distribution.clone()),
            },
            forces: forces::force_pass(particle_law, wall_law),
            scratch: Scratch::default(),
        };
        // The first half kick pushes with the forces of the initial state (contacts, walls,
        // cohesion, Coulomb); the drag follows in `set_fluid`.
        sim.forces
            .add_forces_of_new(&sim.params, &sim.world, &mut sim.state, &mut sim.scratch, 0);
        Ok(sim)
    }

    /// Takes the fluid samples of the interval (same particle order as sent).
    pub fn set_fluid(&mut self, samples: &[FluidSample]) {
        fluid::set_fluid(&self.params, &mut self.state, samples);
    }

    /// Refuses fluid samples whose drag is too stiff for the explicit drag update
    /// (`simulation/fluid.rs`, `check_drag_step`).
    pub fn check_drag_step(&self) -> Result<(), NumericalError> {
        fluid::check_drag_step(&self.params, &self.state)
    }

    /// Advances one coupling interval, accumulating the momentum each particle receives from
    /// the fluid (exactly the impulse applied, so the fluid can remove the same amount).
    pub fn advance_interval(&mut self, interval_index: u64) -> Result<(), NumericalError> {
        self.scratch.cost.restart();
        let (params, state) = (&self.params, &mut self.state);
        self.forces
            .advance(params, &self.world, state, &mut self.scratch)?;
        state.time_s = (interval_index + 1) as f64 * params.interval_s;
        boundaries::check_finite(state)?;
        self.note_attachment();
        boundaries::remove_leaving(&self.params, &mut self.state, &mut self.scratch);
        boundaries::check_inside(&self.params, &self.state)?;
        if let Some(first) = insertion::insert(&self.params, &self.world, &mut self.state) {
            self.forces.add_forces_of_new(
                &self.params,
                &self.world,
                &mut self.state,
                &mut self.scratch,
                first,
            );
        }
        self.scratch.cost.split(DemPhase::Boundaries);
        Ok(())
    }

    /// The run's cost so far: the phase times of its intervals and how often each model was
    /// evaluated (from the start-up on).
    pub fn cost(&self) -> &DemCost {
        &self.scratch.cost
    }

    /// Adds the time of writing the outputs to the cost breakdown.
    pub fn add_output_time(&mut self, d: std::time::Duration) {
        self.scratch.cost.add(DemPhase::Output, d);
    }

    /// Pairs currently in contact (or attached), as slot pairs.
    pub fn contacts(&self) -> Vec<(usize, usize)> {
        let Some(nl) = &self.state.neighbors else {
            return Vec::new();
        };
        let mut out = Vec::new();
        let n = self.state.particles.len();
        for (p, state) in nl.pairs.iter().zip(&nl.states) {
            let (i, j) = (p.i as usize, p.j as usize);
            // Slots past the end are of particles removed since the last rebuild.
            if j < n && (*state != ContactState::default() || self.overlapping(i, j)) {
                out.push((i, j));
            }
        }
        out
    }

    fn overlapping(&self, i: usize, j: usize) -> bool {
        let p = &self.state.particles;
        let mut d2 = 0.0;
        for k in 0..3 {
            let mut dk = p.position[i][k] - p.position[j][k];
            if let Some(per) = self.params.periods[k] {
                dk -= per * (dk / per).round();
            }
            d2 += dk * dk;
        }
        d2 < (p.radius[i] + p.radius[j]).powi(2)
    }

    /// Particles touching a cylinder (deposited on the soil grains).
    pub fn deposited(&self) -> usize {
        let walls = &self.world.walls;
        self.state
            .wall_states
            .iter()
            .filter(|s| s.iter().any(|(w, _)| walls[*w as usize].is_cylinder()))
            .count()
    }

    /// Force magnitude on each particle (non-gravity), N.
    pub fn force_magnitudes(&self) -> Vec<f64> {
        self.state.force.iter().map(|f| f.norm()).collect()
    }
}

#[cfg(test)]
mod material_tests;
#[cfg(test)]
mod tests;

#[cfg(test)]
mod exponential_tests;
