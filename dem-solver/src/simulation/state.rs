//! The state of a [`DemSimulation`] between two coupling steps: everything the next steps
//! read, so that a run restored from it continues bit for bit (`--resume`). What follows from
//! the scene (laws, walls, time steps, the Coulomb model) is rebuilt from it instead; scratch
//! buffers that every pass overwrites (the pair results, the Coulomb cell list) are not kept.
//!
//! The neighbour list is kept whole, not rebuilt: its pair order, its reference positions (the
//! skin criterion) and the particle order it sorted decide the order of the force sums.

use super::attachment::AttachmentClock;
use super::{Counters, DemSimulation, Departed, FluidForce, Monodisperse, PairSizes, SplitMix64};
use crate::contact::ContactState;
use crate::neighbors::NeighborList;
use crate::particles::ParticleSet;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DemState {
    particles: ParticleSet,
    fluid: Vec<FluidForce>,
    force: Vec<[f64; 3]>,
    torque: Vec<[f64; 3]>,
    drag: Vec<[f64; 3]>,
    wall_states: Vec<Vec<(u16, ContactState)>>,
    neighbors: Option<NeighborList>,
    /// r_i, r_j, R*, m*, 1 / min r of the monodisperse pair sizes.
    monodisperse: Option<[f64; 5]>,
    moved_too_far: bool,
    charges: Vec<f64>,
    coulomb_force: Vec<[f64; 3]>,
    coulomb_age: u64,
    departed: Vec<Departed>,
    attachment: AttachmentClock,
    /// Insertion: particles due, generator state, next id.
    insertion: Option<(f64, u64, u64)>,
    counters: Counters,
    time_s: f64,
}

impl DemSimulation {
    pub fn checkpoint(&self) -> DemState {
        DemState {
            particles: self.particles.clone(),
            fluid: self.fluid.clone(),
            force: self.force.clone(),
            torque: self.torque.clone(),
            drag: self.drag.clone(),
            wall_states: self.wall_states.clone(),
            neighbors: self.neighbors.clone(),
            monodisperse: self
                .monodisperse
                .map(|Monodisperse(s)| [s.r_i, s.r_j, s.r_star, s.m_star, s.inv_min_r]),
            moved_too_far: self.moved_too_far,
            charges: self.charges.clone(),
            coulomb_force: self.coulomb_force.clone(),
            coulomb_age: self.coulomb_age,
            departed: self.departed.clone(),
            attachment: self.attachment.clone(),
            insertion: self.insertion.as_ref().map(|i| (i.due, i.rng.0, i.next_id)),
            counters: self.counters,
            time_s: self.time_s,
        }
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
        if s.neighbors.is_some() != self.neighbors.is_some() {
            return Err(
                "a neighbour list where this scene has none, or none where it has one".into(),
            );
        }
        if s.insertion.is_some() != self.insertion.is_some() {
            return Err("insertion state that does not match this scene's dem.insertion".into());
        }
        self.particles = s.particles;
        self.fluid = s.fluid;
        self.force = s.force;
        self.torque = s.torque;
        self.drag = s.drag;
        self.wall_states = s.wall_states;
        self.neighbors = s.neighbors;
        self.monodisperse = s.monodisperse.map(|[r_i, r_j, r_star, m_star, inv_min_r]| {
            Monodisperse(PairSizes {
                r_i,
                r_j,
                r_star,
                m_star,
                inv_min_r,
            })
        });
        self.moved_too_far = s.moved_too_far;
        self.charges = s.charges;
        self.coulomb_force = s.coulomb_force;
        self.coulomb_age = s.coulomb_age;
        self.departed = s.departed;
        self.attachment = s.attachment;
        if let (Some(ins), Some((due, rng, next_id))) = (self.insertion.as_mut(), s.insertion) {
            ins.due = due;
            ins.rng = SplitMix64(rng);
            ins.next_id = next_id;
        }
        self.counters = s.counters;
        self.time_s = s.time_s;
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
        let p = &sim.particles;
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
        sim.departed.clear();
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

    fn continues_bit_for_bit(scene: &Scene) {
        let mut sim = DemSimulation::from_scene(scene).unwrap();
        for n in 0..20 {
            interval(&mut sim, n);
        }
        let bytes =
            |s: &DemState| bincode::serde::encode_to_vec(s, bincode::config::standard()).unwrap();
        let saved = bytes(&sim.checkpoint());
        let (state, _): (DemState, _) =
            bincode::serde::decode_from_slice(&saved, bincode::config::standard()).unwrap();
        let mut restored = DemSimulation::from_scene(scene).unwrap();
        restored.restore(state).unwrap();
        assert_eq!(bytes(&restored.checkpoint()), saved);
        for n in 20..30 {
            interval(&mut sim, n);
            interval(&mut restored, n);
        }
        assert!(sim.counters.inserted > 8 && sim.counters.exited > 0);
        assert_eq!(bytes(&restored.checkpoint()), bytes(&sim.checkpoint()));
    }
}
