//! What a DEM run fixes at start-up: read from the scene once, never changed by a step, not
//! part of a checkpoint (a restored run rebuilds it from the same scene).

use cfddem_scene::{DragUpdate, Scene};
use nalgebra::Vector3;

/// Neighbour-list skin as a fraction of the particle diameter (docs/DEM.md, "Neighbour search
/// and boundaries"; LIGGGHTS' usual 0.1 d).
pub const SKIN_FRACTION: f64 = 0.1;

/// Listed pairs from which a pool of more than one thread computes the contact pass in
/// parallel (pairs into a buffer and each particle's walls into its own, in one hand-off to
/// the pool a step, then summed in pair order and wall order); a shorter list is passed fused
/// on the calling thread, where a hand-off would cost more than the second thread saves. Both
/// give the same bits. On two idle cores the parallel pass is the faster one from case 1's 806
/// particles up (docs/BENCHMARKS.md, "Two threads for the DEM of one case"); below that it is
/// not measured, and a few particles early in a case stay on one thread.
pub const PARALLEL_CONTACTS_FROM_PAIRS: usize = 1024;

/// Where and how fast particles are inserted (`[dem.insertion]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsertionParams {
    /// x of the insertion plane, m.
    pub plane_x_m: f64,
    /// Particles per second, 1/s.
    pub rate_per_s: f64,
    /// Initial velocity of an inserted particle, m/s.
    pub velocity_m_s: Vector3<f64>,
    /// `dem.insertion.seed`: the placement's generator starts from it, and the diameter drawn
    /// for each particle follows from it and the particle's id.
    pub seed: u64,
}

/// The fixed parameters of a DEM run, the way rapier's `IntegrationParameters` holds a
/// pipeline's: one documented `Copy` value passed to every stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemParameters {
    /// DEM time step, s (`coupling.dt_dem_s`).
    pub dt_s: f64,
    /// Coupling interval, s: the scene's `coupling.dt_fluid_s`, so both engines stamp the same
    /// times.
    pub interval_s: f64,
    /// DEM steps per coupling interval (`coupling.substeps`).
    pub substeps: u64,
    /// How the fluid force is applied over the substeps (`coupling.drag_update`).
    pub drag_update: DragUpdate,
    /// Whether the fluid's -V grad p acts on the particles (`coupling.pressure_gradient_force`).
    pub pressure_gradient_force: bool,
    /// Gravity less buoyancy per unit mass, m/s^2: g (1 - rho_f / rho_p) with
    /// `coupling.buoyancy`, else g.
    pub reduced_gravity_m_s2: Vector3<f64>,
    /// The buoyancy factor 1 - rho_f / rho_p (1 without `coupling.buoyancy`), -.
    pub buoyancy_factor: f64,
    /// Largest pair overlap accepted, fraction of the smaller radius
    /// (`dem.max_overlap_fraction`).
    pub overlap_limit: f64,
    /// Neighbour-list skin, m ([`SKIN_FRACTION`] of the smallest diameter the run can hold:
    /// the skin is a distance moved between rebuilds, the same for every size, and the
    /// smallest particles' lists, the most numerous, stay as short as in a run of that size
    /// alone).
    pub skin_m: f64,
    /// Period along each axis, m (`None`: not periodic).
    pub periods: [Option<f64>; 3],
    /// Lower corner of the domain, m (0 without a domain): the periodic box starts there.
    pub origin_m: [f64; 3],
    /// The domain's corners, m, if the scene has one.
    pub domain_m: Option<([f64; 3], [f64; 3])>,
    /// Particles beyond this x leave through the outlet, m (`dem.outlet_x_m`).
    pub outlet_x_m: Option<f64>,
    /// Particles below this x leave back through the inlet, m (`dem.inlet_x_m`).
    pub inlet_x_m: Option<f64>,
    /// Recompute the Coulomb forces every this many steps (`dem.coulomb.refresh_every_steps`).
    pub coulomb_every_steps: u64,
    /// Charge of every particle, C (0 without `[dem.coulomb]`).
    pub charge_c: f64,
    /// Radius of the initial particles, and of the inserted ones without a
    /// `dem.insertion.size_distribution`, m (`particles.diameter_m` / 2).
    pub radius_m: f64,
    /// Particle density, kg/m^3.
    pub density_kg_m3: f64,
    /// Particle insertion, if the scene has it.
    pub insertion: Option<InsertionParams>,
    /// Listed pairs from which the contact pass runs on the pool
    /// ([`PARALLEL_CONTACTS_FROM_PAIRS`]; tests lower it to cover the parallel version).
    pub parallel_from_pairs: usize,
}

impl DemParameters {
    pub fn from_scene(scene: &Scene) -> Self {
        let p = &scene.particles;
        let radius_m = 0.5 * p.diameter_m;
        // A dry scene has no fluid to buoy the particles: gravity as given.
        let buoyancy_factor = scene
            .buoyancy_fluid_density_kg_m3()
            .map_or(1.0, |rho_f| 1.0 - rho_f / p.density_kg_m3);
        let g = scene.run.gravity_m_s2;
        let dem = &scene.dem;
        Self {
            dt_s: scene.coupling.dt_dem_s,
            interval_s: scene.coupling.dt_fluid_s,
            substeps: scene.coupling.substeps,
            drag_update: scene.coupling.drag_update,
            pressure_gradient_force: scene.coupling.pressure_gradient_force,
            reduced_gravity_m_s2: Vector3::new(
                g[0] * buoyancy_factor,
                g[1] * buoyancy_factor,
                g[2] * buoyancy_factor,
            ),
            buoyancy_factor,
            overlap_limit: dem.max_overlap_fraction,
            skin_m: SKIN_FRACTION * scene.diameter_range_m().0,
            periods: scene.domain.as_ref().map_or([None; 3], |d| d.periods()),
            origin_m: scene.domain.as_ref().map_or([0.0; 3], |d| d.min_m),
            domain_m: scene.domain.as_ref().map(|d| (d.min_m, d.max_m)),
            outlet_x_m: dem.outlet_x_m,
            inlet_x_m: dem.inlet_x_m,
            coulomb_every_steps: dem.coulomb.as_ref().map_or(1, |c| c.refresh_every_steps),
            charge_c: dem.coulomb.as_ref().map_or(0.0, |c| c.charge_c),
            radius_m,
            density_kg_m3: p.density_kg_m3,
            insertion: dem.insertion.as_ref().map(|i| InsertionParams {
                plane_x_m: i.plane_x_m,
                rate_per_s: i.rate_per_s,
                velocity_m_s: scene
                    .insertion_velocity_m_s()
                    .expect("validation: an insertion has a velocity, given or the inlet's")
                    .into(),
                seed: i.seed,
            }),
            parallel_from_pairs: PARALLEL_CONTACTS_FROM_PAIRS,
        }
    }
}
