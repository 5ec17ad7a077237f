//! The force pass: built once at start-up from the scene's named models
//! (`dem.material.normal_model`, `dem.material.wall_cohesion_model`), behind one dynamic call
//! per coupling interval. Inside, the substeps, the contact pass and each pair are generic over
//! the concrete particle law `N`, wall law `W` and pair sizes `S`.

use super::cost::DemPhase;
use super::integrate::kick;
use super::pair_pass::{contact_pass, one_material, Monodisperse, PerMaterial, PerParticle, Sizes};
use super::params::DemParameters;
use super::state::DemState;
use super::walls::{add_new_wall_contacts, find_near_walls, NoWalls, WallModel};
use super::{fluid::DragForce, NumericalError, Scratch, World};
use crate::contact::{ContactForce, ContactModel, ContactState, PairGeometry};
use crate::physics::{LawTable, ParticleLaws, WallLaws};
use nalgebra::Vector3;

/// What a scene's force models do over an interval, whatever they are.
pub(crate) trait ForcePass: Send + Sync {
    /// The `substeps` velocity-Verlet steps of one coupling interval.
    fn advance(
        &self,
        params: &DemParameters,
        world: &World,
        state: &mut DemState,
        scratch: &mut Scratch,
    ) -> Result<(), NumericalError>;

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
    /// attached) and insertion places a particle apart from every other. The neighbour list
    /// (pairs, history, particle order, rebuild schedule) is not touched either.
    fn add_forces_of_new(
        &self,
        params: &DemParameters,
        world: &World,
        state: &mut DemState,
        scratch: &mut Scratch,
        first: usize,
    );
}

/// No contact law between particles (no `[dem.material]`): there is no neighbour list, so it
/// is never called.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NoContact;

impl ContactModel for NoContact {
    fn force(&self, _: &PairGeometry, _: &mut ContactState, _: f64) -> Option<ContactForce> {
        None
    }

    fn reach_m(&self, _: f64) -> f64 {
        0.0
    }
}

/// The force pass of one combination of particle law and wall law, each a table by material
/// pair.
#[derive(Debug, Clone)]
pub(crate) struct ContactPass<N, W> {
    particle: LawTable<N>,
    wall: LawTable<W>,
}

/// The pass for the scene's laws: the one place where the combination is picked.
pub(crate) fn force_pass(
    particle: Option<ParticleLaws>,
    wall: Option<WallLaws>,
) -> Box<dyn ForcePass> {
    fn with<N: ContactModel + Send + Sync + 'static>(
        particle: LawTable<N>,
        wall: Option<WallLaws>,
    ) -> Box<dyn ForcePass> {
        match wall {
            None => Box::new(ContactPass {
                particle,
                wall: LawTable::one(NoWalls),
            }),
            Some(WallLaws::Hertz(wall)) => Box::new(ContactPass { particle, wall }),
            Some(WallLaws::Cohesive(wall)) => Box::new(ContactPass { particle, wall }),
        }
    }
    match particle {
        None => with(LawTable::one(NoContact), wall),
        Some(ParticleLaws::Hertz(m)) => with(m, wall),
        Some(ParticleLaws::Jkr(m)) => with(m, wall),
    }
}

impl<N, W> ForcePass for ContactPass<N, W>
where
    N: ContactModel + Send + Sync,
    W: WallModel + Send,
{
    fn advance(
        &self,
        params: &DemParameters,
        world: &World,
        state: &mut DemState,
        scratch: &mut Scratch,
    ) -> Result<(), NumericalError> {
        // The particle set changes only between intervals, so one look per interval decides.
        match Monodisperse::of(&state.particles) {
            Some(sizes) => self.substeps(&sizes, params, world, state, scratch),
            None if one_material(&state.particles) => {
                self.substeps(&PerParticle, params, world, state, scratch)
            }
            None => self.substeps(&PerMaterial, params, world, state, scratch),
        }
    }

    fn add_forces_of_new(
        &self,
        params: &DemParameters,
        world: &World,
        state: &mut DemState,
        scratch: &mut Scratch,
        first: usize,
    ) {
        let walls = add_new_wall_contacts(&self.wall, world, params, state, first);
        let counters = &mut scratch.cost.counters;
        counters.wall_contact_evaluations += walls;
        if W::COHESIVE {
            counters.cohesion_evaluations += walls;
        }
        let Some(model) = &world.coulomb else { return };
        let (x, q) = (&state.particles.position, &state.charges);
        let counters = &mut scratch.cost.counters;
        if first == 0 {
            // Every pair: the cell-list pass, into a buffer of its own.
            let mut f = vec![Vector3::zeros(); x.len()];
            let stats = model.add_forces_parallel(x, q, &mut f, &mut scratch.coulomb_cells);
            counters.coulomb_list_builds += 1;
            counters.coulomb_pair_evaluations += stats.candidate_pairs;
            for (total, c) in state.force.iter_mut().zip(&f) {
                *total += c;
            }
        } else {
            // A few new particles: each with every other particle, directly.
            let n = x.len() as u64;
            let new = n - first as u64;
            counters.coulomb_pair_evaluations +=
                new * new.saturating_sub(1) / 2 + new * first as u64;
            for j in first..x.len() {
                for i in 0..j {
                    let f = Vector3::from(model.pair_force((x[i] - x[j]).into(), q[i], q[j]));
                    state.force[i] += f;
                    state.force[j] -= f;
                }
            }
        }
    }
}

impl<N: ContactModel + Sync, W: WallModel> ContactPass<N, W> {
    /// Velocity-Verlet: half kick, drift, forces at the new state, half kick. The closing half
    /// kick of a step and the opening half kick and drift of the next are one pass over the
    /// particles: the same operations in the same order, one memory pass fewer (the passes
    /// over the particles were a third of the bed's cache misses).
    fn substeps<S: Sizes>(
        &self,
        sizes: &S,
        params: &DemParameters,
        world: &World,
        state: &mut DemState,
        scratch: &mut Scratch,
    ) -> Result<(), NumericalError> {
        for j in state.particles.momentum_from_fluid.iter_mut() {
            *j = Vector3::zeros();
        }
        let n = params.substeps;
        let g = &world.gravity;
        if n > 0 {
            kick::<1, true, S>(params, g, state);
        }
        scratch.cost.counters.steps += n;
        for s in 0..n {
            let t = state.time_s + (s + 1) as f64 * params.dt_s;
            self.forces(sizes, params, world, state, scratch, t)?;
            if s + 1 < n {
                kick::<2, true, S>(params, g, state);
            } else {
                kick::<1, false, S>(params, g, state);
            }
        }
        scratch.cost.split(DemPhase::Integration);
        Ok(())
    }

    /// Every force except gravity at the current positions (velocities at the half step).
    fn forces<S: Sizes>(
        &self,
        sizes: &S,
        params: &DemParameters,
        world: &World,
        state: &mut DemState,
        scratch: &mut Scratch,
        time_s: f64,
    ) -> Result<(), NumericalError> {
        for i in 0..state.particles.len() {
            let drag = params
                .drag_update
                .force(&state.fluid[i], &state.particles.velocity[i]);
            state.drag[i] = drag;
            state.force[i] = drag;
            state.torque[i] = Vector3::zeros();
        }
        scratch.cost.split(DemPhase::Integration);
        self.refresh_neighbors(params, world, state, scratch);
        contact_pass(
            &self.particle,
            &self.wall,
            world,
            sizes,
            params,
            state,
            scratch,
            time_s,
        )?;
        coulomb_forces(params, world, state, scratch);
        Ok(())
    }

    /// When the neighbour list is about to be rebuilt, store the particles in cell order
    /// first, as LIGGGHTS' atom sorting does: the pair pass then walks memory nearly in order.
    fn refresh_neighbors(
        &self,
        params: &DemParameters,
        world: &World,
        state: &mut DemState,
        scratch: &mut Scratch,
    ) {
        let Some(nl) = &state.neighbors else { return };
        // Every force pass follows a drift, which checked the displacements.
        if !nl.needs_rebuild_after(state.particles.len(), state.moved_too_far) {
            return;
        }
        let order = nl.spatial_order(&state.particles.position);
        if !order.iter().enumerate().all(|(k, &i)| k as u32 == i) {
            state.permute_particles(&order);
        }
        if let Some(nl) = state.neighbors.as_mut() {
            let p = &state.particles;
            nl.rebuild(&p.position, &p.radius, &p.id);
        }
        find_near_walls(&self.wall, &world.walls, params, state, scratch);
        scratch.cost.counters.neighbour_list_builds += 1;
        scratch.cost.split(DemPhase::NeighbourLists);
    }
}

/// The Coulomb force (paper eq. 15), recomputed every `coulomb_every_steps` steps and held in
/// between, added to every particle's force.
fn coulomb_forces(
    params: &DemParameters,
    world: &World,
    state: &mut DemState,
    scratch: &mut Scratch,
) {
    let Some(model) = &world.coulomb else { return };
    let n = state.particles.len();
    if state.coulomb_age >= params.coulomb_every_steps - 1 || state.coulomb_force.len() != n {
        state.coulomb_force.clear();
        state.coulomb_force.resize(n, Vector3::zeros());
        // On the pool when it has threads to spare; the same bits either way.
        let stats = model.add_forces_parallel(
            &state.particles.position,
            &state.charges,
            &mut state.coulomb_force,
            &mut scratch.coulomb_cells,
        );
        let counters = &mut scratch.cost.counters;
        counters.coulomb_list_builds += 1;
        counters.coulomb_pair_evaluations += stats.candidate_pairs;
        state.coulomb_age = 0;
    } else {
        state.coulomb_age += 1;
    }
    for (f, c) in state.force.iter_mut().zip(&state.coulomb_force) {
        *f += c;
    }
    scratch.cost.split(DemPhase::Coulomb);
}
