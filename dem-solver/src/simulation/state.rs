//! The state of a [`DemSimulation`] between two coupling steps: everything a step changes and
//! the next steps read, so that a run restored from it continues bit for bit (`--resume`). A
//! checkpoint is this state serialised ([`crate::checkpoint::DemCheckpoint`]). What follows
//! from the scene (the parameters, laws, walls, the Coulomb model) is rebuilt from it instead;
//! scratch buffers that every pass overwrites (the pair results, the Coulomb cell list, the
//! walls near each particle) are not kept.
//!
//! The neighbour list is kept whole, not rebuilt: its pair order, its reference positions (the
//! skin criterion) and the particle order it sorted decide the order of the force sums.

use super::attachment::AttachmentClock;
use super::insertion::InsertionState;
use super::{Counters, DemSimulation, Departed, FluidForce};
use crate::contact::ContactState;
use crate::neighbors::NeighborList;
use crate::particles::ParticleSet;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Everything of a DEM run that changes, by particle slot where per particle.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DemState {
    pub particles: ParticleSet,
    /// Forces received for the current interval, by slot.
    pub fluid: Vec<FluidForce>,
    /// Non-gravity force on each particle at the current state, N.
    pub force: Vec<Vector3<f64>>,
    /// Torque on each particle at the current state, N m.
    pub torque: Vec<Vector3<f64>>,
    /// The drag part of `force`, N.
    pub drag: Vec<Vector3<f64>>,
    /// Contact history of each particle with each wall (wall index, history), by slot.
    pub wall_states: Vec<Vec<(u16, ContactState)>>,
    /// Verlet list and the particle pairs' contact history; `None` without a contact law.
    pub neighbors: Option<NeighborList>,
    /// The last drift took a particle more than half the skin from where the neighbour list
    /// was built.
    pub moved_too_far: bool,
    /// Charge of each particle, C.
    pub charges: Vec<f64>,
    /// Coulomb force on each particle as last computed, N (held between refreshes).
    pub coulomb_force: Vec<Vector3<f64>>,
    /// DEM steps since the last Coulomb refresh (`u64::MAX`: none yet).
    pub coulomb_age: u64,
    /// Particles removed at the outlet or the inlet since the last message to the fluid.
    pub departed: Vec<Departed>,
    /// Coupling steps each particle has been in contact and slow (immobile particles).
    pub attachment: AttachmentClock,
    /// Insertion: particles due, generator, next id; `None` without `[dem.insertion]`.
    pub insertion: Option<InsertionState>,
    pub counters: Counters,
    /// Simulated time, s.
    pub time_s: f64,
}

/// The per-particle arrays change together, here only, so that a new one cannot be forgotten
/// by one of the three operations.
impl DemState {
    /// Appends a particle (see [`ParticleSet::push`]) with no force yet and no wall history.
    pub(super) fn push_particle(
        &mut self,
        id: u64,
        position: Vector3<f64>,
        velocity: Vector3<f64>,
        radius_m: f64,
        density_kg_m3: f64,
        charge_c: f64,
    ) {
        self.particles
            .push(id, position, velocity, radius_m, density_kg_m3);
        self.fluid.push(FluidForce::default());
        self.force.push(Vector3::zeros());
        self.torque.push(Vector3::zeros());
        self.drag.push(Vector3::zeros());
        self.wall_states.push(Vec::new());
        self.charges.push(charge_c);
        // The held Coulomb forces no longer cover every particle: recomputed next step.
        self.coulomb_force.clear();
    }

    /// Removes slot `i`; the last particle takes its slot.
    pub(super) fn swap_remove_particle(&mut self, i: usize) {
        self.particles.swap_remove(i);
        self.fluid.swap_remove(i);
        self.force.swap_remove(i);
        self.torque.swap_remove(i);
        self.drag.swap_remove(i);
        self.wall_states.swap_remove(i);
        self.charges.swap_remove(i);
        self.coulomb_force.clear();
    }

    /// Reorders the particles: slot k takes the particle of slot `order[k]`.
    pub(super) fn permute_particles(&mut self, order: &[u32]) {
        use crate::particles::permute;
        self.particles.permute(order);
        permute(&mut self.fluid, order);
        permute(&mut self.force, order);
        permute(&mut self.torque, order);
        permute(&mut self.drag, order);
        permute(&mut self.wall_states, order);
        permute(&mut self.charges, order);
        permute(&mut self.coulomb_force, order);
    }
}

impl DemSimulation {
    /// The state to checkpoint: everything that changes ([`DemState`]).
    pub fn checkpoint(&self) -> &DemState {
        &self.state
    }

    /// Takes a state of a simulation built from the same scene. Refuses one whose shape does
    /// not fit (another scene's), naming what differs.
    pub fn restore(&mut self, s: DemState) -> Result<(), String> {
        let n = s.particles.len();
        let slots = [
            s.fluid.len(),
            s.force.len(),
            s.torque.len(),
            s.drag.len(),
            s.wall_states.len(),
            s.charges.len(),
        ];
        if slots.iter().any(|&l| l != n) {
            return Err(format!(
                "per-particle arrays of {slots:?} slots for {n} particles"
            ));
        }
        if s.neighbors.is_some() != self.state.neighbors.is_some() {
            return Err(
                "a neighbour list where this scene has none, or none where it has one".into(),
            );
        }
        if s.insertion.is_some() != self.state.insertion.is_some() {
            return Err("insertion state that does not match this scene's dem.insertion".into());
        }
        self.state = s;
        // The walls near each particle are found again with the next rebuild; until then every
        // wall is tested, which gives the same sums.
        self.scratch.forget_near_walls();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cfddem_scene::Scene;
    use coupling_protocol::FluidSample;

    /// A Stokes drag towards 0.01 m/s along x, so the particles move, collide and leave.
    fn fluid(sim: &DemSimulation) -> Vec<FluidSample> {
        let p = &sim.state.particles;
        let k = 3.0 * core::f64::consts::PI * 1e-3 * 20e-6;
        (0..p.len())
            .map(|i| {
                let u = [0.01, 0.0, 0.0];
                let v = p.velocity[i];
                FluidSample {
                    id: p.id[i],
                    fluid_velocity_m_s: u,
                    fluid_fraction: 1.0,
                    pressure_gradient_pa_m: [0.0; 3],
                    drag_coefficient_n_s_m: k,
                    drag_force_n: core::array::from_fn(|c| k * (u[c] - v[c])),
                }
            })
            .collect()
    }

    fn interval(sim: &mut DemSimulation, n: u64) {
        let samples = fluid(sim);
        sim.state.departed.clear();
        sim.set_fluid(&samples);
        sim.advance_interval(n).unwrap();
    }

    /// Contacts, a cylinder, insertion and an outlet: every kind of history a checkpoint must
    /// carry. The restored simulation, given the same fluid, stays bitwise on the original's
    /// track, and so does the state it checkpoints in turn.
    #[test]
    fn a_restored_simulation_continues_bit_for_bit() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/golden/two-way-short.toml"
        );
        let scene = Scene::load(std::path::Path::new(path)).unwrap();
        continues_bit_for_bit(&scene);
    }

    /// The same with charged particles, the Coulomb force held between refreshes and the
    /// inserted particles' forces carried across the checkpoint into their first step.
    #[test]
    fn a_restored_charged_simulation_continues_bit_for_bit() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/golden/two-way-short.toml"
        );
        let text = std::fs::read_to_string(path).unwrap()
            + "\n[dem.coulomb]\ncharge_c = 1e-14\ncutoff_m = 5e-5\nrefresh_every_steps = 7\n";
        let scene = Scene::parse(&text, std::path::Path::new("charged.toml")).unwrap();
        continues_bit_for_bit(&scene);
    }

    /// The same with a velocity and a spin given per particle (`particles.velocities_m_s`,
    /// `particles.angular_velocities_rad_s`): the spins are state like the velocities.
    #[test]
    fn a_restored_simulation_with_per_particle_spins_continues_bit_for_bit() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/golden/two-way-short.toml"
        );
        let per_particle: String = (0..8)
            .map(|i| format!("[0.01, {:e}, 0.0], ", 1e-3 * (i as f64 - 3.5)))
            .collect();
        let spins: String = (0..8)
            .map(|i| format!("[{:e}, 0.0, {:e}], ", 300.0 * i as f64, -150.0 * i as f64))
            .collect();
        let text = std::fs::read_to_string(path).unwrap().replace(
            "initial_velocity_m_s = [0.01, 0.0, 0.0]",
            &format!("velocities_m_s = [{per_particle}]\nangular_velocities_rad_s = [{spins}]"),
        );
        let scene = Scene::parse(&text, std::path::Path::new("spins.toml")).unwrap();
        let sim = DemSimulation::from_scene(&scene).unwrap();
        let p = &sim.state.particles;
        assert_eq!(p.velocity[7], Vector3::new(0.01, 3.5e-3, 0.0));
        assert_eq!(p.omega[7], Vector3::new(2100.0, 0.0, -1050.0));
        continues_bit_for_bit(&scene);
    }

    fn continues_bit_for_bit(scene: &Scene) {
        let mut sim = DemSimulation::from_scene(scene).unwrap();
        for n in 0..20 {
            interval(&mut sim, n);
        }
        let bytes =
            |s: &DemState| bincode::serde::encode_to_vec(s, bincode::config::standard()).unwrap();
        let saved = bytes(&sim.state);
        let (state, _): (DemState, _) =
            bincode::serde::decode_from_slice(&saved, bincode::config::standard()).unwrap();
        let mut restored = DemSimulation::from_scene(scene).unwrap();
        restored.restore(state).unwrap();
        assert_eq!(bytes(&restored.state), saved);
        for n in 20..30 {
            interval(&mut sim, n);
            interval(&mut restored, n);
        }
        assert!(sim.state.counters.inserted > 8 && sim.state.counters.exited > 0);
        assert_eq!(bytes(&restored.state), bytes(&sim.state));
    }
}
