//! One DEM coupling interval: `substeps` velocity-Verlet steps (with rotation) under contacts,
//! walls, Coulomb repulsion, gravity, buoyancy and the fluid force received for the interval.

use crate::contact::{ContactForce, ContactModel, ContactParamError, ContactState, PairGeometry};
use crate::coulomb::{CoulombCells, CoulombRepulsion, Periodicity};
use crate::neighbors::{NeighborError, NeighborList};
use crate::particles::ParticleSet;
use crate::physics::{rayleigh_time_step_s, ParticleLaw, WallLaw};
use crate::walls::Wall;
use cfddem_scene::{DragUpdate, InsertionSection, Scene};
use coupling_protocol::FluidSample;
use rayon::prelude::*;

/// Checkpoints: the state of a [`DemSimulation`] between two coupling steps.
pub mod state;

/// Immobile (attached) particles: how long each has been in contact and slow.
pub mod attachment;

/// The fluid force on one particle for the current interval, as received.
#[derive(Debug, Clone, Copy, Default, serde::Serialize, serde::Deserialize)]
pub struct FluidForce {
    /// Fluid velocity at the particle, m/s.
    pub velocity: [f64; 3],
    /// Linear drag coefficient K_D, N s/m.
    pub drag_coefficient: f64,
    /// Drag force evaluated by the fluid at the start of the interval, N.
    pub drag: [f64; 3],
    /// Pressure-gradient force -V grad p (`coupling.pressure_gradient_force`), else 0, N.
    pub pressure: [f64; 3],
}

/// A particle that left through the outlet during the last interval: still reported to the
/// fluid once (radius 0, so without volume), with the momentum it took from the fluid.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Departed {
    pub id: u64,
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub momentum_from_fluid: [f64; 3],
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
    #[error("particles {a} and {b} overlap by {percent:.1} % of a radius at t = {time_s:e} s (limit {limit:.0} %); reduce coupling.dt_dem_s or the impact speed")]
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
    #[error("coupling.dt_dem_s = {dt:e} s is {percent:.1} % of the Rayleigh time step {rayleigh:e} s: contacts would be unstable; reduce coupling.dt_dem_s (and raise coupling.substeps), or set dem.allow_dt_above_rayleigh = true")]
    AboveRayleigh {
        dt: f64,
        rayleigh: f64,
        percent: f64,
    },
    #[error("dem.material: {0}")]
    Material(#[from] ContactParamError),
    #[error("neighbour search: {0}")]
    Neighbors(#[from] NeighborError),
    #[error("dem.coulomb: {0}")]
    Coulomb(String),
}

/// Largest overlap accepted, as a fraction of the smaller radius.
const OVERLAP_LIMIT: f64 = 0.1;
/// Neighbour-list skin as a fraction of the particle diameter.
const SKIN_FRACTION: f64 = 0.1;

/// Running totals of the particle population.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Counters {
    pub inserted: u64,
    /// Left through the outlet (x > dem.outlet_x_m).
    pub exited: u64,
    /// Left upstream through the inlet face (x < dem.inlet_x_m).
    pub exited_inlet: u64,
}

/// Particle placement on the insertion plane.
struct Insertion {
    spec: InsertionSection,
    due: f64,
    rng: SplitMix64,
    next_id: u64,
}

/// SplitMix64 (Steele, Lea & Flood 2014): a tiny, well-studied generator; reproducible runs
/// need nothing more.
struct SplitMix64(u64);

impl SplitMix64 {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

pub struct DemSimulation {
    pub particles: ParticleSet,
    /// Forces received for the current interval, by slot.
    pub fluid: Vec<FluidForce>,
    /// Non-gravity force on each particle at the current state, N.
    force: Vec<[f64; 3]>,
    torque: Vec<[f64; 3]>,
    /// The drag part of `force`, N.
    drag: Vec<[f64; 3]>,
    /// Gravity less buoyancy per unit mass, m/s^2: g (1 - rho_f / rho_p).
    reduced_gravity: [f64; 3],
    dt_s: f64,
    /// Coupling interval, s: the scene's dt_fluid_s, so both engines stamp the same times.
    interval_s: f64,
    substeps: u64,
    drag_update: DragUpdate,
    particle_law: Option<ParticleLaw>,
    wall_law: Option<WallLaw>,
    walls: Vec<Wall>,
    /// Contact history of each particle with each wall, by slot.
    wall_states: Vec<Vec<(u16, ContactState)>>,
    /// The walls each particle can touch before the neighbour list is rebuilt (those within
    /// the wall law's reach plus the skin when it was built), CSR by slot: particle i's are
    /// `wall_near[wall_near_start[i]..wall_near_start[i + 1]]`, in wall order. Built with the
    /// neighbour list; empty (every wall is tested) without one.
    wall_near_start: Vec<u32>,
    wall_near: Vec<u16>,
    neighbors: Option<NeighborList>,
    /// Per-pair results of the parallel contact pass (reused).
    pair_out: Vec<PairOut>,
    /// The pair pass's minimum image along the periodic axes.
    image: MinimumImage,
    /// One radius and mass for every particle, as of the last neighbour-list rebuild.
    monodisperse: Option<Monodisperse>,
    /// The last drift took a particle more than half the skin from where the neighbour list
    /// was built.
    moved_too_far: bool,
    /// The Coulomb pass, its cell list and every particle's charge (C, by slot).
    coulomb: Option<(CoulombRepulsion, CoulombCells, f64)>,
    charges: Vec<f64>,
    /// Coulomb force on each particle as last computed, N (held between refreshes).
    coulomb_force: Vec<[f64; 3]>,
    /// Recompute Coulomb every this many steps; steps since the last refresh.
    coulomb_every: u64,
    coulomb_age: u64,
    domain: Option<([f64; 3], [f64; 3])>,
    periods: [Option<f64>; 3],
    outlet_x_m: Option<f64>,
    inlet_x_m: Option<f64>,
    /// Particles removed at the outlet or the inlet since the last message to the fluid.
    pub departed: Vec<Departed>,
    /// Coupling steps each particle has been in contact and slow (immobile particles).
    attachment: attachment::AttachmentClock,
    pressure_gradient_force: bool,
    insertion: Option<Insertion>,
    density: f64,
    radius: f64,
    pub counters: Counters,
    pub time_s: f64,
}

impl DemSimulation {
    pub fn from_scene(scene: &Scene) -> Result<Self, NumericalError> {
        let p = &scene.particles;
        let radius = 0.5 * p.diameter_m;
        let mut particles = ParticleSet::default();
        for (i, x) in p.positions_m.iter().enumerate() {
            particles.push(
                i as u64,
                *x,
                p.initial_velocity_m_s,
                radius,
                p.density_kg_m3,
            );
        }
        let buoyancy = if scene.coupling.buoyancy {
            1.0 - scene.fluid.density_kg_m3 / p.density_kg_m3
        } else {
            1.0
        };
        let g = scene.run.gravity_m_s2;
        let dem = &scene.dem;
        let periods = scene.domain.as_ref().map_or([None; 3], |d| d.periods());
        let origin = scene.domain.as_ref().map_or([0.0; 3], |d| d.min_m);
        let (particle_law, wall_law) = match &dem.material {
            Some(m) => {
                let rayleigh = rayleigh_time_step_s(
                    radius,
                    p.density_kg_m3,
                    m.shear_modulus_pa,
                    m.poisson_ratio,
                );
                let dt = scene.coupling.dt_dem_s;
                tracing::info!(
                    "dt_dem = {dt:e} s is {:.1} % of the Rayleigh time step {rayleigh:.4e} s",
                    100.0 * dt / rayleigh
                );
                if dt > rayleigh && !dem.allow_dt_above_rayleigh {
                    return Err(NumericalError::AboveRayleigh {
                        dt,
                        rayleigh,
                        percent: 100.0 * dt / rayleigh,
                    });
                }
                (
                    Some(ParticleLaw::from_material(m)?),
                    Some(WallLaw::from_material(m)?),
                )
            }
            None => (None, None),
        };
        let neighbors = match &particle_law {
            Some(law) => {
                let range = 2.0 * radius + law.reach_m(0.5 * radius);
                Some(NeighborList::new(
                    range,
                    SKIN_FRACTION * 2.0 * radius,
                    periods,
                    origin,
                )?)
            }
            None => None,
        };
        let coulomb = match &dem.coulomb {
            Some(c) if c.charge_c > 0.0 => {
                let model = CoulombRepulsion::from_section(
                    c,
                    Periodicity::new(periods),
                    2.0 * radius,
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
                Some((model, CoulombCells::new(), c.charge_c))
            }
            _ => None,
        };
        let walls: Vec<Wall> = dem
            .planes
            .iter()
            .map(Wall::plane)
            .chain(dem.cylinders.iter().map(Wall::cylinder))
            .collect();
        let n = particles.len();
        let mut sim = Self {
            fluid: vec![FluidForce::default(); n],
            force: vec![[0.0; 3]; n],
            torque: vec![[0.0; 3]; n],
            drag: vec![[0.0; 3]; n],
            wall_states: vec![Vec::new(); n],
            wall_near_start: Vec::new(),
            wall_near: Vec::new(),
            particles,
            reduced_gravity: [g[0] * buoyancy, g[1] * buoyancy, g[2] * buoyancy],
            dt_s: scene.coupling.dt_dem_s,
            interval_s: scene.coupling.dt_fluid_s,
            substeps: scene.coupling.substeps,
            drag_update: scene.coupling.drag_update,
            particle_law,
            wall_law: if walls.is_empty() { None } else { wall_law },
            walls,
            neighbors,
            pair_out: Vec::new(),
            image: MinimumImage::new(&periods),
            monodisperse: None,
            moved_too_far: false,
            charges: vec![dem.coulomb.as_ref().map_or(0.0, |c| c.charge_c); n],
            coulomb_force: vec![[0.0; 3]; n],
            coulomb_every: dem.coulomb.as_ref().map_or(1, |c| c.refresh_every_steps),
            coulomb_age: u64::MAX,
            coulomb,
            domain: scene.domain.as_ref().map(|d| (d.min_m, d.max_m)),
            periods,
            outlet_x_m: dem.outlet_x_m,
            inlet_x_m: dem.inlet_x_m,
            departed: Vec::new(),
            attachment: Default::default(),
            pressure_gradient_force: scene.coupling.pressure_gradient_force,
            insertion: dem.insertion.clone().map(|spec| Insertion {
                rng: SplitMix64(spec.seed),
                spec,
                due: 0.0,
                next_id: n as u64,
            }),
            density: p.density_kg_m3,
            radius,
            counters: Counters {
                inserted: n as u64,
                exited: 0,
                exited_inlet: 0,
            },
            time_s: 0.0,
        };
        // The first half kick pushes with the forces of the initial state (contacts, walls,
        // cohesion, Coulomb); the drag follows in `set_fluid`.
        sim.add_forces_of_new(0);
        Ok(sim)
    }

    /// Takes the fluid samples of the interval (same particle order as sent).
    pub fn set_fluid(&mut self, samples: &[FluidSample]) {
        self.fluid.clear();
        let volume = |r: f64| 4.0 / 3.0 * core::f64::consts::PI * r * r * r;
        let with_pressure = self.pressure_gradient_force;
        self.fluid
            .extend(samples.iter().zip(&self.particles.radius).map(|(s, &r)| {
                let g = s.pressure_gradient_pa_m;
                let v = if with_pressure { -volume(r) } else { 0.0 };
                FluidForce {
                    velocity: s.fluid_velocity_m_s,
                    drag_coefficient: s.drag_coefficient_n_s_m,
                    drag: s.drag_force_n,
                    pressure: [v * g[0], v * g[1], v * g[2]],
                }
            }));
        // The stored force carries the previous interval's drag: swap in the new one, so the
        // first half kick of the interval already uses it.
        for i in 0..self.particles.len() {
            let new = self
                .drag_update
                .force(&self.fluid[i], &self.particles.velocity[i]);
            for k in 0..3 {
                self.force[i][k] += new[k] - self.drag[i][k];
            }
            self.drag[i] = new;
        }
    }

    /// Advances one coupling interval, accumulating the momentum each particle receives from
    /// the fluid (exactly the impulse applied, so the fluid can remove the same amount).
    pub fn advance_interval(&mut self, interval_index: u64) -> Result<(), NumericalError> {
        let half = 0.5 * self.dt_s;
        let g = self.reduced_gravity;
        for j in self.particles.momentum_from_fluid.iter_mut() {
            *j = [0.0; 3];
        }
        // Velocity-Verlet: half kick, drift, forces at the new state, half kick. The closing
        // half kick of a step and the opening half kick and drift of the next are one pass
        // over the particles: the same operations in the same order, one memory pass fewer
        // (the passes over the particles were a third of the bed's cache misses).
        if self.substeps > 0 {
            self.kick::<1, true>(half, g);
        }
        for s in 0..self.substeps {
            let t = self.time_s + (s + 1) as f64 * self.dt_s;
            self.compute_forces(t)?;
            if s + 1 < self.substeps {
                self.kick::<2, true>(half, g);
            } else {
                self.kick::<1, false>(half, g);
            }
        }
        self.time_s = (interval_index + 1) as f64 * self.interval_s;
        self.check_finite()?;
        self.note_attachment();
        self.remove_leaving();
        self.check_inside()?;
        self.insert();
        Ok(())
    }

    /// `KICKS` half kicks of every particle, one after the other (1, or 2: the closing one of
    /// a step and the opening one of the next), then with `DRIFT` the drift x += v dt and the
    /// wrap into the periodic box, checking the neighbour list's displacement criterion on the
    /// way (one pass over the positions fewer).
    fn kick<const KICKS: usize, const DRIFT: bool>(&mut self, half: f64, g: [f64; 3]) {
        let (dt, periods) = (self.dt_s, self.periods);
        let lo = self.domain.map(|(lo, _)| lo);
        let (reference, limit2) = self
            .neighbors
            .as_ref()
            .map_or((&[][..], 0.0), |nl| nl.displacement_check());
        let mut moved_too_far = false;
        let p = &mut self.particles;
        for i in 0..p.len() {
            let (inv_m, inv_i) = (p.inv_mass[i], p.inv_inertia[i]);
            for _ in 0..KICKS {
                for k in 0..3 {
                    p.velocity[i][k] += (g[k] + self.force[i][k] * inv_m) * half;
                    p.omega[i][k] += self.torque[i][k] * inv_i * half;
                    p.momentum_from_fluid[i][k] += self.drag[i][k] * half;
                }
            }
            if DRIFT {
                let x = &mut p.position[i];
                for k in 0..3 {
                    x[k] += p.velocity[i][k] * dt;
                }
                if let Some(lo) = lo {
                    wrap_periodic(x, &lo, &periods);
                }
                if let Some(r) = reference.get(i) {
                    let d = [x[0] - r[0], x[1] - r[1], x[2] - r[2]];
                    moved_too_far |= d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > limit2;
                }
            }
        }
        if DRIFT {
            self.moved_too_far = moved_too_far;
        }
    }

    /// Every force except gravity at the current positions (velocities at the half step).
    fn compute_forces(&mut self, time_s: f64) -> Result<(), NumericalError> {
        let n = self.particles.len();
        for i in 0..n {
            self.drag[i] = self
                .drag_update
                .force(&self.fluid[i], &self.particles.velocity[i]);
            self.force[i] = self.drag[i];
            self.torque[i] = [0.0; 3];
        }
        self.refresh_neighbors();
        match self.particle_law {
            Some(ParticleLaw::Hertz(m)) => self.contacts_with_walls(&m, time_s)?,
            Some(ParticleLaw::Jkr(m)) => self.contacts_with_walls(&m, time_s)?,
            None => match self.wall_law {
                Some(WallLaw::Hertz(w)) => self.wall_contacts(&w),
                Some(WallLaw::Cohesive(w)) => self.wall_contacts(&w),
                None => {}
            },
        }
        if let Some((model, cells, _)) = self.coulomb.as_mut() {
            if self.coulomb_age >= self.coulomb_every - 1 || self.coulomb_force.len() != n {
                self.coulomb_force.clear();
                self.coulomb_force.resize(n, [0.0; 3]);
                model.add_forces(
                    &self.particles.position,
                    &self.charges,
                    &mut self.coulomb_force,
                    cells,
                );
                self.coulomb_age = 0;
            } else {
                self.coulomb_age += 1;
            }
            for (f, c) in self.force.iter_mut().zip(&self.coulomb_force) {
                for k in 0..3 {
                    f[k] += c[k];
                }
            }
        }
        Ok(())
    }

    /// Contact forces of every listed pair. Each pair's force is a pure function of the state;
    /// the forces are summed onto the particles in pair order, so the result is bitwise the
    /// same for any thread count.
    fn contacts_with_walls<M: ContactModel + Sync>(
        &mut self,
        model: &M,
        time_s: f64,
    ) -> Result<(), NumericalError> {
        match self.wall_law {
            Some(WallLaw::Hertz(w)) => self.particle_contacts(model, Some(&w), time_s),
            Some(WallLaw::Cohesive(w)) => self.particle_contacts(model, Some(&w), time_s),
            None => self.particle_contacts::<M, crate::contact::HertzMindlin>(model, None, time_s),
        }
    }

    /// Particle contacts, then the walls' (`wall_model`), particle by particle.
    fn particle_contacts<M: ContactModel + Sync, W: ContactModel + Sync>(
        &mut self,
        model: &M,
        wall_model: Option<&W>,
        time_s: f64,
    ) -> Result<(), NumericalError> {
        match self.monodisperse {
            Some(sizes) => self.pair_pass(model, wall_model, &sizes, time_s),
            None => self.pair_pass(model, wall_model, &PerParticle, time_s),
        }
    }

    fn pair_pass<M: ContactModel + Sync, W: ContactModel + Sync, S: Sizes>(
        &mut self,
        model: &M,
        wall_model: Option<&W>,
        sizes: &S,
        time_s: f64,
    ) -> Result<(), NumericalError> {
        let Some(nl) = self.neighbors.as_mut() else {
            if let Some(w) = wall_model {
                self.wall_contacts(w);
            }
            return Ok(());
        };
        // One thread, and a list of every particle (always so after `refresh_neighbors`): the
        // walls in the same loop, so each particle's position, force and torque are read once.
        let one_thread = rayon::current_num_threads() == 1;
        let fused = one_thread && nl.start.len() == self.particles.len() + 1;
        let near = (self.wall_near_start.len() == self.particles.len() + 1)
            .then_some((&self.wall_near_start[..], &self.wall_near[..]));
        let walls = wall_model.map(|model| WallPass {
            model,
            walls: &self.walls,
            periods: self.periods,
            dt: self.dt_s,
            near,
        });
        let p = &self.particles;
        let (image, dt) = (self.image, self.dt_s);
        let mut worst: Option<(f64, usize)> = None;
        if fused {
            // One thread: compute and sum each pair in one go, without a hand-off to the pool
            // or a buffer. Particle i's sums stay in locals over its block of pairs (i, j > i).
            // Every pair (h, i) with h < i comes before that block, so each particle receives
            // the same additions in the same order as in the two-pass version below: the bits
            // are the same.
            for i in 0..nl.start.len() - 1 {
                let bi = Body::of(p, i);
                let (mut fi, mut ti) = (self.force[i], self.torque[i]);
                for k in nl.start[i]..nl.start[i + 1] {
                    let j = nl.pairs[k].j as usize;
                    let s = sizes.pair(p, i, j);
                    let out = pair_contact(model, &bi, p, j, &s, &image, dt, &mut nl.states[k]);
                    note_overlap(&mut worst, out.overlap_ratio, k);
                    if !out.active {
                        continue;
                    }
                    let (fj, tj) = (&mut self.force[j], &mut self.torque[j]);
                    for c in 0..3 {
                        fi[c] += out.force[c];
                        fj[c] -= out.force[c];
                        // Torques about each centre, from the force at the contact point:
                        // (-r_i n) x f and (r_j n) x (-f), both -r (n x f).
                        ti[c] -= s.r_i * out.n_cross_f[c];
                        tj[c] -= s.r_j * out.n_cross_f[c];
                    }
                }
                // The walls last, as in the separate wall pass: every pair force on i is in.
                if let Some(walls) = &walls {
                    walls.add(p, i, &bi.x, &mut self.wall_states[i], &mut fi, &mut ti);
                }
                self.force[i] = fi;
                self.torque[i] = ti;
            }
        } else {
            // Each pair into `pair_out` in parallel, then summed in pair order on one thread.
            self.pair_out.resize(nl.pairs.len(), PairOut::default());
            nl.pairs
                .par_iter()
                .zip(nl.states.par_iter_mut())
                .zip(self.pair_out.par_iter_mut())
                .with_min_len(512)
                .for_each(|((pair, state), out)| {
                    let (i, j) = (pair.i as usize, pair.j as usize);
                    let s = sizes.pair(p, i, j);
                    *out = pair_contact(model, &Body::of(p, i), p, j, &s, &image, dt, state);
                });
            for (k, (pair, out)) in nl.pairs.iter().zip(&self.pair_out).enumerate() {
                note_overlap(&mut worst, out.overlap_ratio, k);
                if !out.active {
                    continue;
                }
                let (i, j) = (pair.i as usize, pair.j as usize);
                let s = sizes.pair(p, i, j);
                for c in 0..3 {
                    self.force[i][c] += out.force[c];
                    self.force[j][c] -= out.force[c];
                    self.torque[i][c] -= s.r_i * out.n_cross_f[c];
                    self.torque[j][c] -= s.r_j * out.n_cross_f[c];
                }
            }
        }
        let overlap = worst.map(|(ratio, k)| {
            let pair = nl.pairs[k];
            NumericalError::Overlap {
                a: p.id[pair.i as usize],
                b: p.id[pair.j as usize],
                percent: 100.0 * ratio,
                limit: 100.0 * OVERLAP_LIMIT,
                time_s,
            }
        });
        if !fused {
            if let Some(w) = wall_model {
                self.wall_contacts(w);
            }
        }
        overlap.map_or(Ok(()), Err)
    }

    /// Wall contacts, particle by particle (each particle's walls in wall order, so the sums do
    /// not depend on the thread count), in parallel unless the pool has one thread. (With one
    /// thread and particle contacts, `pair_pass` does this particle by particle instead.)
    fn wall_contacts<M: ContactModel + Sync>(&mut self, model: &M) {
        let p = &self.particles;
        let near = (self.wall_near_start.len() == p.len() + 1)
            .then_some((&self.wall_near_start[..], &self.wall_near[..]));
        let walls = WallPass {
            model,
            walls: &self.walls,
            periods: self.periods,
            dt: self.dt_s,
            near,
        };
        type Slot<'a> = (
            usize,
            (
                (&'a mut Vec<(u16, ContactState)>, &'a mut [f64; 3]),
                &'a mut [f64; 3],
            ),
        );
        let particle = |(i, ((states, force), torque)): Slot| {
            walls.add(p, i, &p.position[i], states, force, torque);
        };
        if rayon::current_num_threads() == 1 {
            // No hand-off to the pool's one worker and back, once per step.
            self.wall_states
                .iter_mut()
                .zip(self.force.iter_mut())
                .zip(self.torque.iter_mut())
                .enumerate()
                .for_each(particle);
        } else {
            self.wall_states
                .par_iter_mut()
                .zip(self.force.par_iter_mut())
                .zip(self.torque.par_iter_mut())
                .enumerate()
                .with_min_len(256)
                .for_each(particle);
        }
    }

    /// When the neighbour list is about to be rebuilt, store the particles in cell order
    /// first, as LIGGGHTS' atom sorting does: the pair pass then walks memory nearly in order.
    fn refresh_neighbors(&mut self) {
        let Some(nl) = &self.neighbors else { return };
        // Every force pass follows a drift, which checked the displacements.
        if !nl.needs_rebuild_after(self.particles.len(), self.moved_too_far) {
            return;
        }
        let order = nl.spatial_order(&self.particles.position);
        if !order.iter().enumerate().all(|(k, &i)| k as u32 == i) {
            use crate::particles::permute;
            self.particles.permute(&order);
            permute(&mut self.fluid, &order);
            permute(&mut self.force, &order);
            permute(&mut self.torque, &order);
            permute(&mut self.drag, &order);
            permute(&mut self.wall_states, &order);
            permute(&mut self.charges, &order);
            permute(&mut self.coulomb_force, &order);
        }
        if let Some(nl) = self.neighbors.as_mut() {
            nl.rebuild(&self.particles.position, &self.particles.id);
        }
        self.find_near_walls();
        // Insertion and removal invalidate the list, so a changed set passes here.
        self.monodisperse = Monodisperse::of(&self.particles);
    }

    /// The walls within reach of each particle until the next neighbour-list rebuild: a
    /// particle moves less than half the skin before that, so every wall it can touch, or
    /// still holds a contact with, is within the wall law's reach plus the whole skin now.
    /// Testing only those gives the same sums in the same order as testing every wall (a wall
    /// out of reach without a contact adds nothing).
    fn find_near_walls(&mut self) {
        self.wall_near_start.clear();
        self.wall_near.clear();
        let (Some(nl), Some(law)) = (&self.neighbors, self.wall_law) else {
            return;
        };
        let skin = nl.skin_m();
        let p = &self.particles;
        self.wall_near_start.push(0);
        for i in 0..p.len() {
            let r = p.radius[i];
            let margin = law.reach_m(r) + skin;
            for (w, wall) in self.walls.iter().enumerate() {
                if wall.contact(&p.position[i], r, &self.periods).overlap_m > -margin {
                    self.wall_near.push(w as u16);
                }
            }
            self.wall_near_start.push(self.wall_near.len() as u32);
        }
    }

    fn remove_slot(&mut self, i: usize) {
        self.particles.swap_remove(i);
        self.fluid.swap_remove(i);
        self.force.swap_remove(i);
        self.torque.swap_remove(i);
        self.drag.swap_remove(i);
        self.wall_states.swap_remove(i);
        self.charges.swap_remove(i);
        self.coulomb_force.clear();
        // Slots moved: the near walls are found again with the rebuilt list.
        self.wall_near_start.clear();
        if let Some(nl) = self.neighbors.as_mut() {
            nl.invalidate();
        }
    }

    /// Removes the particles past the outlet (x > outlet_x_m) or back upstream of the inlet
    /// (x < inlet_x_m), keeping each for one more report to the fluid.
    fn remove_leaving(&mut self) {
        if self.outlet_x_m.is_none() && self.inlet_x_m.is_none() {
            return;
        }
        let outlet = self.outlet_x_m.unwrap_or(f64::INFINITY);
        let inlet = self.inlet_x_m.unwrap_or(f64::NEG_INFINITY);
        let mut i = 0;
        while i < self.particles.len() {
            let x = self.particles.position[i][0];
            if x > outlet || x < inlet {
                let p = &self.particles;
                self.departed.push(Departed {
                    id: p.id[i],
                    position: p.position[i],
                    velocity: p.velocity[i],
                    momentum_from_fluid: p.momentum_from_fluid[i],
                });
                self.remove_slot(i);
                if x > outlet {
                    self.counters.exited += 1;
                } else {
                    self.counters.exited_inlet += 1;
                }
            } else {
                i += 1;
            }
        }
    }

    fn check_inside(&self) -> Result<(), NumericalError> {
        let Some((lo, hi)) = self.domain else {
            return Ok(());
        };
        let p = &self.particles;
        for i in 0..p.len() {
            let x = p.position[i];
            for k in 0..3 {
                if self.periods[k].is_none() && (x[k] < lo[k] || x[k] > hi[k]) {
                    let side = match (k, x[k] < lo[k]) {
                        (0, true) => "the inlet side (x < min)",
                        (0, false) => "the outlet side (x > max)",
                        (1, _) => "a y boundary",
                        _ => "a z boundary",
                    };
                    return Err(NumericalError::LeftDomain {
                        id: p.id[i],
                        side,
                        position: x,
                        time_s: self.time_s,
                    });
                }
            }
        }
        Ok(())
    }

    /// Inserts the particles due this interval at random, non-overlapping places on the
    /// insertion plane; a particle that finds no free place in 100 tries waits for the next
    /// interval. The new particles start the next interval with their forces, and their
    /// partners with the reactions.
    fn insert(&mut self) {
        let Some(ins) = self.insertion.as_mut() else {
            return;
        };
        let Some((lo, hi)) = self.domain else { return };
        let first_new = self.particles.len();
        ins.due += ins.spec.rate_per_s * self.interval_s;
        let r = self.radius;
        while ins.due >= 1.0 {
            let mut placed = None;
            for _ in 0..100 {
                let y = lo[1] + r + (hi[1] - lo[1] - 2.0 * r) * ins.rng.unit();
                let z = lo[2] + r + (hi[2] - lo[2] - 2.0 * r) * ins.rng.unit();
                let x = [ins.spec.plane_x_m, y, z];
                let free = self.particles.position.iter().all(|q| {
                    let mut d2 = 0.0;
                    for k in 0..3 {
                        let mut dk = x[k] - q[k];
                        if let Some(p) = self.periods[k] {
                            dk -= p * (dk / p).round();
                        }
                        d2 += dk * dk;
                    }
                    d2 >= (2.0 * r) * (2.0 * r)
                }) && self
                    .walls
                    .iter()
                    .all(|w| w.contact(&x, r, &self.periods).overlap_m < 0.0);
                if free {
                    placed = Some(x);
                    break;
                }
            }
            let Some(x) = placed else { break };
            ins.due -= 1.0;
            self.particles
                .push(ins.next_id, x, ins.spec.velocity_m_s, r, self.density);
            ins.next_id += 1;
            self.counters.inserted += 1;
            self.fluid.push(FluidForce::default());
            self.force.push([0.0; 3]);
            self.torque.push([0.0; 3]);
            self.drag.push([0.0; 3]);
            self.wall_states.push(Vec::new());
            self.charges
                .push(self.coulomb.as_ref().map_or(0.0, |c| c.2));
            self.coulomb_force.clear();
            if let Some(nl) = self.neighbors.as_mut() {
                nl.invalidate();
            }
        }
        if self.particles.len() > first_new {
            self.add_forces_of_new(first_new);
        }
    }

    /// Adds to `force` and `torque` what the particles in slots `first..` feel at the current
    /// state (wall contacts with their cohesion, Coulomb), and the reactions on every other
    /// particle: the forces of the initial state at start-up (`first` = 0), those of the
    /// particles just inserted at the end of an interval. Without them the opening half kick
    /// of the next step would miss them, leaving each particle F dt / (2 m) short ever after.
    /// Those of the other particles are already in: the last step computed them at this state.
    ///
    /// NOTE: no history is read or advanced here, so the first step advances each one once, as
    /// any step does. A new particle has no contact history; its wall contacts are evaluated
    /// with dt = 0 (the tangential spring at its zero displacement) on a fresh history that is
    /// dropped, so `wall_states` stays as without this pass. The Coulomb forces are added
    /// directly; the ones held between refreshes (`coulomb_force`) and the refresh schedule
    /// (`coulomb_age`) are left alone. Particle pairs need nothing: none is in contact, since
    /// the scene refuses overlapping initial particles (`Scene::validate_dem`), touching ones
    /// form no contact (Hertz and JKR need an overlap, JKR acts across a gap only once
    /// attached) and `insert` places a particle apart from every other. The neighbour list
    /// (pairs, history, particle order, rebuild schedule) is not touched either.
    fn add_forces_of_new(&mut self, first: usize) {
        match self.wall_law {
            Some(WallLaw::Hertz(w)) => self.add_new_wall_contacts(&w, first),
            Some(WallLaw::Cohesive(w)) => self.add_new_wall_contacts(&w, first),
            None => {}
        }
        if let Some((model, cells, _)) = self.coulomb.as_mut() {
            let (x, q) = (&self.particles.position, &self.charges);
            if first == 0 {
                // Every pair: the cell-list pass, into a buffer of its own.
                let mut f = vec![[0.0; 3]; x.len()];
                model.add_forces(x, q, &mut f, cells);
                for (total, c) in self.force.iter_mut().zip(&f) {
                    for k in 0..3 {
                        total[k] += c[k];
                    }
                }
            } else {
                // A few new particles: each with every other particle, directly.
                for j in first..x.len() {
                    for i in 0..j {
                        let d = [x[i][0] - x[j][0], x[i][1] - x[j][1], x[i][2] - x[j][2]];
                        let f = model.pair_force(d, q[i], q[j]);
                        for (k, fk) in f.into_iter().enumerate() {
                            self.force[i][k] += fk;
                            self.force[j][k] -= fk;
                        }
                    }
                }
            }
        }
    }

    /// The wall contacts of the particles in slots `first..`, for
    /// [`Self::add_forces_of_new`]: every wall, each particle on a fresh, dropped history.
    fn add_new_wall_contacts<M: ContactModel>(&mut self, model: &M, first: usize) {
        let walls = WallPass {
            model,
            walls: &self.walls,
            periods: self.periods,
            dt: 0.0,
            near: None,
        };
        let p = &self.particles;
        let mut fresh = Vec::new();
        for i in first..p.len() {
            fresh.clear();
            walls.add(
                p,
                i,
                &p.position[i],
                &mut fresh,
                &mut self.force[i],
                &mut self.torque[i],
            );
        }
    }

    fn check_finite(&self) -> Result<(), NumericalError> {
        let p = &self.particles;
        for slot in 0..p.len() {
            let bad = |v: &[f64; 3]| !v.iter().all(|c| c.is_finite());
            let what = if bad(&p.position[slot]) {
                "position"
            } else if bad(&p.velocity[slot]) {
                "velocity"
            } else {
                continue;
            };
            return Err(NumericalError::NonFinite {
                id: p.id[slot],
                what,
                time_s: self.time_s,
            });
        }
        Ok(())
    }

    /// Pairs currently in contact (or attached), as slot pairs.
    pub fn contacts(&self) -> Vec<(usize, usize)> {
        let Some(nl) = &self.neighbors else {
            return Vec::new();
        };
        let mut out = Vec::new();
        let n = self.particles.len();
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
        let p = &self.particles;
        let mut d2 = 0.0;
        for k in 0..3 {
            let mut dk = p.position[i][k] - p.position[j][k];
            if let Some(per) = self.periods[k] {
                dk -= per * (dk / per).round();
            }
            d2 += dk * dk;
        }
        d2 < (p.radius[i] + p.radius[j]).powi(2)
    }

    /// Particles touching a cylinder (deposited on the soil grains).
    pub fn deposited(&self) -> usize {
        self.wall_states
            .iter()
            .filter(|s| s.iter().any(|(w, _)| self.walls[*w as usize].is_cylinder()))
            .count()
    }

    /// Force magnitude on each particle (non-gravity), N.
    pub fn force_magnitudes(&self) -> Vec<f64> {
        self.force
            .iter()
            .map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt())
            .collect()
    }
}

/// The outcome of one pair's contact this step.
#[derive(Debug, Clone, Copy, Default)]
struct PairOut {
    active: bool,
    /// Force on the first particle, N.
    force: [f64; 3],
    /// n x f, for the torques.
    n_cross_f: [f64; 3],
    /// Overlap / smaller radius.
    overlap_ratio: f64,
}

/// Minimum image of the separation of two particles along the periodic axes. Positions are
/// wrapped into the box every step, so |d| < period and at most one period is added or taken
/// away: a compare and a subtraction instead of `d -= p * (d / p).round()`, with the same
/// result for every pair within reach (they differ only at exactly half a period). `round` is a
/// libm call on the baseline x86-64 target: it was 10 % of the pair pass's instructions
/// (docs/BENCHMARKS.md).
#[derive(Debug, Clone, Copy)]
struct MinimumImage {
    /// Period along each axis, m (0 on a non-periodic axis).
    period: [f64; 3],
    /// Half the period, m (infinite on a non-periodic axis: nothing is ever shifted).
    half: [f64; 3],
}

impl MinimumImage {
    fn new(periods: &[Option<f64>; 3]) -> Self {
        Self {
            period: periods.map(|p| p.unwrap_or(0.0)),
            half: periods.map(|p| p.map_or(f64::INFINITY, |p| 0.5 * p)),
        }
    }

    #[inline(always)]
    fn apply(&self, d: &mut [f64; 3]) {
        for k in 0..3 {
            if d[k] > self.half[k] {
                d[k] -= self.period[k];
            } else if d[k] < -self.half[k] {
                d[k] += self.period[k];
            }
        }
    }
}

/// Radii and effective values of one pair, m and kg.
#[derive(Debug, Clone, Copy)]
struct PairSizes {
    r_i: f64,
    r_j: f64,
    /// R* = r_i r_j / (r_i + r_j).
    r_star: f64,
    /// m* = m_i m_j / (m_i + m_j).
    m_star: f64,
    /// 1 / min(r_i, r_j), for the overlap ratio.
    inv_min_r: f64,
}

/// Where the pair pass gets its radii and masses from; picked once per pass, so the pair loop
/// does not branch on it.
trait Sizes: Sync {
    fn pair(&self, p: &ParticleSet, i: usize, j: usize) -> PairSizes;
}

/// Every particle has the same radius and mass (the scene has one diameter and one density,
/// and insertion adds the same particles). R*, m* and 1/r are computed once, by the same
/// expressions as per pair, so the bits are those of [`PerParticle`]; the pair loop saves three
/// divisions and four loads.
#[derive(Debug, Clone, Copy)]
struct Monodisperse(PairSizes);

impl Monodisperse {
    /// `None` unless every particle has the radius and the mass of the first.
    fn of(p: &ParticleSet) -> Option<Self> {
        let (&r, &m) = (p.radius.first()?, p.mass.first()?);
        let same = p.radius.iter().all(|&x| x == r) && p.mass.iter().all(|&x| x == m);
        same.then(|| Self(PerParticle.pair(p, 0, 0)))
    }
}

impl Sizes for Monodisperse {
    #[inline(always)]
    fn pair(&self, _: &ParticleSet, _: usize, _: usize) -> PairSizes {
        self.0
    }
}

/// Radii and masses read per particle.
struct PerParticle;

impl Sizes for PerParticle {
    #[inline(always)]
    fn pair(&self, p: &ParticleSet, i: usize, j: usize) -> PairSizes {
        let (r_i, r_j, m_i, m_j) = (p.radius[i], p.radius[j], p.mass[i], p.mass[j]);
        PairSizes {
            r_i,
            r_j,
            r_star: r_i * r_j / (r_i + r_j),
            m_star: m_i * m_j / (m_i + m_j),
            inv_min_r: 1.0 / r_i.min(r_j),
        }
    }
}

/// Position, velocity and spin of the first particle of a pair, loaded once for its whole
/// block of pairs in the one-thread pass.
#[derive(Debug, Clone, Copy)]
struct Body {
    x: [f64; 3],
    v: [f64; 3],
    w: [f64; 3],
}

impl Body {
    #[inline(always)]
    fn of(p: &ParticleSet, i: usize) -> Self {
        Self {
            x: p.position[i],
            v: p.velocity[i],
            w: p.omega[i],
        }
    }
}

/// The contact of particle `bi` with slot `j`: a pure function of the state and the pair's
/// history, which it updates. Pairs apart (and not attached) read only j's position and leave
/// the history alone unless there is one to drop.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the hot loop's values, nothing to build per pair
fn pair_contact<M: ContactModel>(
    model: &M,
    bi: &Body,
    p: &ParticleSet,
    j: usize,
    s: &PairSizes,
    image: &MinimumImage,
    dt: f64,
    state: &mut ContactState,
) -> PairOut {
    let xj = p.position[j];
    let mut d = [bi.x[0] - xj[0], bi.x[1] - xj[1], bi.x[2] - xj[2]];
    image.apply(&mut d);
    let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let overlap = s.r_i + s.r_j - dist;
    if overlap < 0.0 && !state.attached {
        if *state != ContactState::default() {
            *state = ContactState::default();
        }
        return PairOut::default();
    }
    let inv_dist = 1.0 / dist;
    let nrm = [d[0] * inv_dist, d[1] * inv_dist, d[2] * inv_dist];
    let (vj, wj) = (p.velocity[j], p.omega[j]);
    // Contact-point velocities: v + w x (-r n) for i, v + w x (r n) for j.
    let ci = cross(&bi.w, &nrm);
    let cj = cross(&wj, &nrm);
    let rel = [
        bi.v[0] - s.r_i * ci[0] - vj[0] - s.r_j * cj[0],
        bi.v[1] - s.r_i * ci[1] - vj[1] - s.r_j * cj[1],
        bi.v[2] - s.r_i * ci[2] - vj[2] - s.r_j * cj[2],
    ];
    let geometry = PairGeometry {
        overlap_m: overlap,
        normal: nrm,
        rel_velocity_m_s: rel,
        r_star_m: s.r_star,
        m_star_kg: s.m_star,
    };
    let overlap_ratio = overlap * s.inv_min_r;
    match model.force(&geometry, state, dt) {
        Some(ContactForce { force_n: f, .. }) => PairOut {
            active: true,
            force: f,
            n_cross_f: cross(&nrm, &f),
            overlap_ratio,
        },
        None => {
            *state = ContactState::default();
            PairOut {
                overlap_ratio,
                ..PairOut::default()
            }
        }
    }
}

/// Keeps the pair with the largest overlap ratio above the limit.
#[inline(always)]
fn note_overlap(worst: &mut Option<(f64, usize)>, ratio: f64, k: usize) {
    if ratio > OVERLAP_LIMIT && worst.is_none_or(|(w, _)| ratio > w) {
        *worst = Some((ratio, k));
    }
}

/// The walls' contacts with one particle, in wall order.
struct WallPass<'a, M> {
    model: &'a M,
    walls: &'a [Wall],
    periods: [Option<f64>; 3],
    dt: f64,
    /// `wall_near_start` and `wall_near` of the simulation when they cover every particle.
    near: Option<(&'a [u32], &'a [u16])>,
}

impl<M: ContactModel> WallPass<'_, M> {
    /// Adds the walls' forces and torques on particle `i` (at `x`) to `force` and `torque`,
    /// updating its wall contacts `states`.
    #[inline(always)]
    fn add(
        &self,
        p: &ParticleSet,
        i: usize,
        x: &[f64; 3],
        states: &mut Vec<(u16, ContactState)>,
        force: &mut [f64; 3],
        torque: &mut [f64; 3],
    ) {
        let r = p.radius[i];
        let reach = self.model.reach_m(r);
        let all = 0..self.walls.len() as u16;
        let near = self
            .near
            .map(|(start, near)| &near[start[i] as usize..start[i + 1] as usize]);
        let mut candidates = near.map(|n| n.iter().copied());
        let mut every = all.clone();
        let next = move || match candidates.as_mut() {
            Some(it) => it.next(),
            None => every.next(),
        };
        for w in std::iter::from_fn(next) {
            let (w, wall) = (w as usize, &self.walls[w as usize]);
            let c = wall.contact(x, r, &self.periods);
            let slot = states.iter().position(|(k, _)| *k as usize == w);
            if c.overlap_m < -reach || (c.overlap_m < 0.0 && slot.is_none()) {
                if let Some(s) = slot {
                    states.swap_remove(s);
                }
                continue;
            }
            let nrm = c.normal;
            let cw = cross(&p.omega[i], &nrm);
            let v = p.velocity[i];
            let rel = [v[0] - r * cw[0], v[1] - r * cw[1], v[2] - r * cw[2]];
            let geometry = PairGeometry {
                overlap_m: c.overlap_m,
                normal: nrm,
                rel_velocity_m_s: rel,
                r_star_m: r,
                m_star_kg: p.mass[i],
            };
            let s = slot.unwrap_or_else(|| {
                states.push((w as u16, ContactState::default()));
                states.len() - 1
            });
            match self.model.force(&geometry, &mut states[s].1, self.dt) {
                Some(ContactForce { force_n: f, .. }) => {
                    let t = cross(&[-r * nrm[0], -r * nrm[1], -r * nrm[2]], &f);
                    for k in 0..3 {
                        force[k] += f[k];
                        torque[k] += t[k];
                    }
                }
                None => {
                    states.swap_remove(s);
                }
            }
        }
    }
}

/// Wraps a position into the box [lo, lo + period) along the periodic axes.
#[inline(always)]
fn wrap_periodic(x: &mut [f64; 3], lo: &[f64; 3], periods: &[Option<f64>; 3]) {
    for k in 0..3 {
        if let Some(p) = periods[k] {
            if x[k] < lo[k] || x[k] >= lo[k] + p {
                x[k] -= p * ((x[k] - lo[k]) / p).floor();
            }
        }
    }
}

#[inline(always)]
fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

trait DragForce {
    fn force(&self, f: &FluidForce, v: &[f64; 3]) -> [f64; 3];
}

impl DragForce for DragUpdate {
    /// Held: the force the fluid evaluated. Substep: K_D (u - v) at the current velocity.
    #[inline]
    fn force(&self, f: &FluidForce, v: &[f64; 3]) -> [f64; 3] {
        let p = f.pressure;
        match self {
            DragUpdate::Interval => [f.drag[0] + p[0], f.drag[1] + p[1], f.drag[2] + p[2]],
            DragUpdate::Substep => {
                let k = f.drag_coefficient;
                [
                    k * (f.velocity[0] - v[0]) + p[0],
                    k * (f.velocity[1] - v[1]) + p[1],
                    k * (f.velocity[2] - v[2]) + p[2],
                ]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn scene(drag_update: &str, extra: &str) -> Scene {
        let text = format!(
            r#"
[run]
name = "unit"
end_time_s = 1e-3
[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
drag_update = "{drag_update}"
[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001
[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 2
positions_m = [[0.0, 0.0, 0.0]]
{extra}
"#
        );
        Scene::parse(&text, Path::new("unit.toml")).unwrap()
    }

    /// Without a fluid force the particle falls with g (1 - rho_f/rho_p): x = a t^2 / 2
    /// exactly (velocity-Verlet integrates constant acceleration without error).
    #[test]
    fn free_fall_with_buoyancy_is_exact() {
        let s = scene("interval", "");
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        for n in 0..10 {
            sim.advance_interval(n).unwrap();
        }
        let a = s.run.gravity_m_s2[2] * (1.0 - 998.2 / 2600.0);
        let t = 1e-4;
        let z = sim.particles.position[0][2];
        assert!(
            (z - 0.5 * a * t * t).abs() < 1e-12 * (0.5 * a * t * t).abs(),
            "{z}"
        );
    }

    /// The impulse reported to the fluid equals the momentum change not due to gravity, to
    /// round-off (the momentum the fluid must lose).
    #[test]
    fn reported_impulse_matches_the_momentum_change() {
        for mode in ["interval", "substep"] {
            let s = scene(mode, "");
            let mut sim = DemSimulation::from_scene(&s).unwrap();
            let k = 3.0 * core::f64::consts::PI * 1e-3 * 20e-6;
            sim.set_fluid(&[FluidSample {
                id: 0,
                fluid_velocity_m_s: [1e-3, 0.0, 0.0],
                drag_coefficient_n_s_m: k,
                drag_force_n: [k * 1e-3, 0.0, 0.0],
                ..Default::default()
            }]);
            let p0 = sim.particles.momentum();
            sim.advance_interval(0).unwrap();
            let p1 = sim.particles.momentum();
            let imp = sim.particles.momentum_from_fluid[0];
            assert!(
                ((p1[0] - p0[0]) - imp[0]).abs() <= 1e-12 * imp[0].abs(),
                "{mode}: {} vs {}",
                p1[0] - p0[0],
                imp[0]
            );
        }
    }

    #[test]
    fn non_finite_state_names_the_particle() {
        let s = scene("interval", "");
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        sim.set_fluid(&[FluidSample {
            drag_force_n: [f64::NAN, 0.0, 0.0],
            ..Default::default()
        }]);
        let err = sim.advance_interval(0).unwrap_err().to_string();
        assert!(
            err.contains("particle 0 has a non-finite position"),
            "{err}"
        );
        assert!(err.contains("coupling.dt_dem_s"), "{err}");
    }

    /// A particle past the outlet leaves as exited, one pushed back past the inlet face as
    /// exited_inlet; both are kept for one more report to the fluid (their momentum). Without
    /// dem.inlet_x_m the one upstream stops the run, naming the inlet side.
    #[test]
    fn particles_leave_through_the_outlet_and_back_through_an_open_inlet() {
        let text = |inlet: &str| {
            format!(
                r#"
[run]
name = "unit"
end_time_s = 1e-3
gravity_m_s2 = [0.0, 0.0, 0.0]
[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001
[domain]
min_m = [0.0, 0.0, 0.0]
max_m = [1e-3, 1e-3, 1e-3]
periodic = [false, true, true]
[dem]
outlet_x_m = 1e-3
{inlet}
[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 3
positions_m = [[5e-6, 5e-4, 5e-4], [5e-4, 5e-4, 5e-4], [0.995e-3, 5e-4, 5e-4]]
"#
            )
        };
        let moving = |sim: &mut DemSimulation| {
            sim.particles.velocity[0] = [-1.0, 0.0, 0.0]; // 10 um upstream per interval
            sim.particles.velocity[2] = [1.0, 0.0, 0.0];
        };
        let s = Scene::parse(&text("inlet_x_m = 0.0"), Path::new("unit.toml")).unwrap();
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        moving(&mut sim);
        sim.advance_interval(0).unwrap();
        assert_eq!(sim.particles.len(), 1);
        assert_eq!(sim.particles.id[0], 1);
        assert_eq!((sim.counters.exited, sim.counters.exited_inlet), (1, 1));
        let mut gone: Vec<u64> = sim.departed.iter().map(|d| d.id).collect();
        gone.sort();
        assert_eq!(gone, [0, 2]);
        let upstream = sim.departed.iter().find(|d| d.id == 0).unwrap();
        assert!(upstream.position[0] < 0.0 && upstream.velocity[0] == -1.0);

        let s = Scene::parse(&text(""), Path::new("unit.toml")).unwrap();
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        moving(&mut sim);
        let err = sim.advance_interval(0).unwrap_err().to_string();
        assert!(
            err.contains("particle 0 left the domain through the inlet side"),
            "{err}"
        );
    }

    const MATERIAL: &str = "[dem.material]\nshear_modulus_pa = 1e7\npoisson_ratio = 0.25\nrestitution = 0.55\nfriction = 0.8\n";

    #[test]
    fn a_time_step_above_rayleigh_is_refused_unless_allowed() {
        let mut s = scene("interval", MATERIAL);
        assert!(DemSimulation::from_scene(&s).is_ok());
        s.coupling.dt_dem_s = 1e-6;
        let err = DemSimulation::from_scene(&s).err().unwrap().to_string();
        assert!(
            err.contains("181.1 % of the Rayleigh time step")
                && err.contains("reduce coupling.dt_dem_s"),
            "{err}"
        );
        s.dem.allow_dt_above_rayleigh = true;
        assert!(DemSimulation::from_scene(&s).is_ok());
    }

    /// Momentum of an isolated periodic box with contacts is conserved to round-off: every
    /// contact force is applied as +f / -f.
    #[test]
    fn momentum_of_an_isolated_periodic_box_is_conserved() {
        let mut positions = String::from("positions_m = [");
        let mut state = 7u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        // A loose lattice with jitter, random velocities: many collisions in 1 ms.
        let mut n = 0;
        for i in 0..6 {
            for j in 0..6 {
                for k in 0..3 {
                    let x = [
                        (i as f64 + 0.5) * 25e-6,
                        (j as f64 + 0.5) * 25e-6,
                        (k as f64 + 0.5) * 25e-6,
                    ];
                    positions += &format!(
                        "[{:e},{:e},{:e}],",
                        x[0] + 1e-6 * rnd(),
                        x[1] + 1e-6 * rnd(),
                        x[2] + 1e-6 * rnd()
                    );
                    n += 1;
                }
            }
        }
        positions += "]";
        let extra = format!("{MATERIAL}[domain]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [150e-6, 150e-6, 75e-6]\nperiodic = [true, true, true]\n");
        let s = Scene::parse(
            &format!(
                "[run]\nname = \"box\"\nend_time_s = 1e-3\ngravity_m_s2 = [0.0, 0.0, 0.0]\n[coupling]\ndt_fluid_s = 1e-5\ndt_dem_s = 1e-7\nsubsteps = 100\n[fluid]\ndensity_kg_m3 = 998.2\nviscosity_pa_s = 0.001\n[particles]\ndiameter_m = 20e-6\ndensity_kg_m3 = 2600\ncapacity = {n}\n{positions}\n{extra}"
            ),
            Path::new("box.toml"),
        )
        .unwrap();
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        for v in sim.particles.velocity.iter_mut() {
            *v = [
                0.02 * (rnd() - 0.5),
                0.02 * (rnd() - 0.5),
                0.02 * (rnd() - 0.5),
            ];
        }
        let p0 = sim.particles.momentum();
        let scale = sim.particles.mass[0] * 0.01 * n as f64;
        let mut touched = 0;
        for step in 0..50 {
            sim.advance_interval(step).unwrap();
            touched = touched.max(sim.contacts().len());
        }
        let p1 = sim.particles.momentum();
        assert!(touched > 0, "no collision happened");
        for k in 0..3 {
            assert!(
                (p1[k] - p0[k]).abs() < 1e-12 * scale,
                "axis {k}: {} vs {}",
                p1[k],
                p0[k]
            );
        }
    }

    /// A scene of one DEM step per coupling interval (`substeps = 1`), no gravity, so each
    /// `advance_interval` is one velocity-Verlet step under the forces of `extra` alone.
    fn one_step_scene(positions: &str, extra: &str) -> Scene {
        let text = format!(
            "[run]\nname = \"unit\"\nend_time_s = 1e-6\ngravity_m_s2 = [0.0, 0.0, 0.0]\n\
             [coupling]\ndt_fluid_s = 1e-7\ndt_dem_s = 1e-7\nsubsteps = 1\n\
             [fluid]\ndensity_kg_m3 = 998.2\nviscosity_pa_s = 0.001\n\
             [particles]\ndiameter_m = 20e-6\ndensity_kg_m3 = 2600\ncapacity = 4\n\
             positions_m = {positions}\n{extra}"
        );
        Scene::parse(&text, Path::new("unit.toml")).unwrap()
    }

    /// Paper charge (cases 3-8), C, and a cutoff far beyond the pairs of these tests, m.
    const COULOMB: &str = "[dem.coulomb]\ncharge_c = 1e-14\ncutoff_m = 1e-3\n";

    /// Shifted-force Coulomb of paper eq. 15 between two charges of 1e-14 C at centre distance
    /// `d` m with the 1 mm cutoff of [`COULOMB`], N (module docs of `coulomb.rs`).
    fn coulomb_force_n(d: f64) -> f64 {
        let (q, rc) = (1e-14, 1e-3);
        crate::coulomb::COULOMB_CONSTANT_N_M2_C2 * q * q * (1.0 / (d * d) - 1.0 / (rc * rc))
    }

    fn slot_of(sim: &DemSimulation, id: u64) -> usize {
        sim.particles.id.iter().position(|&i| i == id).unwrap()
    }

    /// Regression: forces started at zero and the first step opened with a half kick on them,
    /// so a charged pair released at rest gained half the velocity of the second step in the
    /// first one (and kept that offset, F dt / (2 m), ever after). With the forces of the
    /// initial state in place, the first step's increment is F dt / m of paper eq. 15, equal to
    /// the second's. Tolerance 1e-6 relative: the force changes by 3e-8 over a step (the pair
    /// moves 0.5 pm of its 30 um).
    #[test]
    fn a_charged_pair_at_rest_gets_the_whole_first_kick() {
        let d0 = 30e-6;
        let s = one_step_scene(&format!("[[0.0, 0.0, 0.0], [{d0:e}, 0.0, 0.0]]"), COULOMB);
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        let m = sim.particles.mass[1];
        let expect = coulomb_force_n(d0) * 1e-7 / m;
        sim.advance_interval(0).unwrap();
        let dv1 = sim.particles.velocity[1];
        sim.advance_interval(1).unwrap();
        let dv2 = sim.particles.velocity[1][0] - dv1[0];
        assert!(
            (dv1[0] - expect).abs() <= 1e-6 * expect,
            "first step {:e} m/s, F dt / m {expect:e} m/s (ratio {})",
            dv1[0],
            dv1[0] / expect
        );
        assert!(
            (dv2 - dv1[0]).abs() <= 1e-6 * expect,
            "{dv2:e} vs {:e}",
            dv1[0]
        );
        // Newton's third law from the first step on.
        assert_eq!(sim.particles.velocity[0][0], -sim.particles.velocity[1][0]);
        // The start-up forces leave the Coulomb refresh schedule alone (first refresh at the
        // first step, as without them).
        let mut fresh = DemSimulation::from_scene(&s).unwrap();
        assert_eq!(fresh.coulomb_age, u64::MAX);
        fresh.advance_interval(0).unwrap();
        assert_eq!(fresh.coulomb_age, 0);
    }

    /// Regression: a particle inserted at the end of an interval started the next one with no
    /// force, and its partners without its reaction. Here one particle is inserted (at the end
    /// of interval 1) beside a charged particle at rest: in its first step it and its partner
    /// gain F dt / m of paper eq. 15 at their distance at insertion, each, equal to the
    /// increments of the step after. Tolerance 1e-6 relative (as above).
    #[test]
    fn an_inserted_particle_carries_its_forces_into_its_first_step() {
        let insertion = "[domain]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [100e-6, 60e-6, 60e-6]\n\
             [dem.insertion]\nplane_x_m = 20e-6\nrate_per_s = 6e6\nvelocity_m_s = [0.0, 0.0, 0.0]\nseed = 5\n";
        let s = one_step_scene("[[50e-6, 30e-6, 30e-6]]", &format!("{COULOMB}{insertion}"));
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        sim.advance_interval(0).unwrap();
        assert_eq!(sim.particles.len(), 1);
        sim.advance_interval(1).unwrap();
        assert_eq!(
            sim.particles.len(),
            2,
            "one particle inserted after interval 1"
        );
        let (a, b) = (slot_of(&sim, 0), slot_of(&sim, 1));
        let p = &sim.particles;
        assert_eq!((p.velocity[a], p.velocity[b]), ([0.0; 3], [0.0; 3]));
        let d: [f64; 3] = core::array::from_fn(|k| p.position[b][k] - p.position[a][k]);
        let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let scale = coulomb_force_n(dist) * 1e-7 / p.mass[b];
        let expect: [f64; 3] = core::array::from_fn(|k| scale * d[k] / dist);
        let mut steps = Vec::new();
        for n in 2..4 {
            let before = (
                sim.particles.velocity[slot_of(&sim, 0)],
                sim.particles.velocity[slot_of(&sim, 1)],
            );
            sim.advance_interval(n).unwrap();
            let after = (
                sim.particles.velocity[slot_of(&sim, 0)],
                sim.particles.velocity[slot_of(&sim, 1)],
            );
            let dv =
                |x: [f64; 3], y: [f64; 3]| -> [f64; 3] { core::array::from_fn(|k| y[k] - x[k]) };
            steps.push((dv(before.0, after.0), dv(before.1, after.1)));
        }
        let err = |v: [f64; 3], sign: f64| {
            (0..3)
                .map(|k| (v[k] - sign * expect[k]).abs())
                .fold(0.0, f64::max)
                / scale
        };
        for (n, (anchor, inserted)) in steps.iter().enumerate() {
            let (e_new, e_partner) = (err(*inserted, 1.0), err(*anchor, -1.0));
            assert!(
                e_new <= 1e-6 && e_partner <= 1e-6,
                "step {} after insertion: inserted {inserted:?}, partner {anchor:?}, F dt / m \
                 {expect:?} (rel err {e_new:e}, {e_partner:e})",
                n + 1
            );
        }
    }

    /// Regression: a contact present at the start (a particle pressed 5 nm into a floor, no
    /// normal velocity, moving along it at 0.1 mm/s, no damping) pushed with half its force in
    /// the first step. The first step's
    /// increment is now F dt / m with F the Hertz force 4/3 E* sqrt(r) delta^1.5, equal to the
    /// second's; tolerance 1e-6 relative (the sphere is made heavy, so that over the two steps
    /// the overlap changes by 1.5e-7 of itself, the force by 2.2e-7). The start-up force must not advance the tangential
    /// spring: after one step it holds exactly dt v_t, not twice that.
    #[test]
    fn a_contact_present_at_the_start_acts_in_full_from_the_first_step() {
        let material = "[dem.material]\nshear_modulus_pa = 1e7\npoisson_ratio = 0.25\nrestitution = 1.0\nfriction = 0.8\n\
             [[dem.planes]]\npoint_m = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\n";
        let mut s = one_step_scene("[[0.0, 0.0, 9.995e-6]]", material);
        s.particles.initial_velocity_m_s = [1e-4, 0.0, 0.0];
        // A heavy sphere, so that the overlap barely changes over the two steps.
        s.particles.density_kg_m3 = 2.6e8;
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        let (r, m) = (sim.particles.radius[0], sim.particles.mass[0]);
        let delta = r - sim.particles.position[0][2];
        let Ok(WallLaw::Hertz(law)) = WallLaw::from_material(s.dem.material.as_ref().unwrap())
        else {
            panic!("a Hertz wall law");
        };
        let expect = law.elastic_normal_force_n(delta, r) * 1e-7 / m;
        sim.advance_interval(0).unwrap();
        let dv1 = sim.particles.velocity[0][2];
        let (_, state) = sim.wall_states[0][0];
        let h = state.tangential_overlap_m[0];
        assert!(
            (h - 1e-7 * 1e-4).abs() <= 1e-12 * 1e-11,
            "tangential spring after one step {h:e} m, dt v_t = 1e-11 m"
        );
        sim.advance_interval(1).unwrap();
        let dv2 = sim.particles.velocity[0][2] - dv1;
        assert!(
            (dv1 - expect).abs() <= 1e-6 * expect,
            "first step {dv1:e} m/s, F dt / m {expect:e} m/s (ratio {})",
            dv1 / expect
        );
        assert!((dv2 - dv1).abs() <= 1e-6 * expect, "{dv2:e} vs {dv1:e}");
    }
}
