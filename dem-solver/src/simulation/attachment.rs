//! Immobile (attached) particles (thresholds in `crate::observables`): in contact with another
//! particle, a wall or a cylinder, and slower than IMMOBILE_SPEED_FRACTION of the fluid speed
//! sampled at the particle, at the end of every coupling step for more than IMMOBILE_HOLD_S
//! in a row.
//!
//! The count of steps each particle has been held is kept by particle id, not by slot: slots
//! move when the particles are sorted, removed or inserted, ids do not, so nothing of the
//! simulation's bookkeeping has to carry it along. It is part of the checkpointed state: a
//! resumed run counts on where the stopped one was.

use super::DemSimulation;
use crate::contact::ContactState;
use crate::observables::{IMMOBILE_HOLD_S, IMMOBILE_SPEED_FRACTION};
use serde::{Deserialize, Serialize};

/// Consecutive coupling steps at whose end each held particle was in contact and slow.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AttachmentClock {
    /// (particle id, steps held), sorted by id; particles not held have no entry.
    held: Vec<(u64, u64)>,
}

impl AttachmentClock {
    /// One step's end: `held_now[slot]` for the particles with `ids[slot]`. A held particle's
    /// count goes up by one, any other's is dropped (the streak is broken).
    pub fn update(&mut self, ids: &[u64], held_now: &[bool]) {
        let mut next: Vec<(u64, u64)> = ids
            .iter()
            .zip(held_now)
            .filter(|(_, &h)| h)
            .map(|(&id, _)| (id, self.steps(id) + 1))
            .collect();
        next.sort_unstable_by_key(|&(id, _)| id);
        self.held = next;
    }

    /// Steps particle `id` has been held, 0 if it is not.
    pub fn steps(&self, id: u64) -> u64 {
        self.held
            .binary_search_by_key(&id, |&(i, _)| i)
            .map_or(0, |k| self.held[k].1)
    }

    /// The particles of `ids` held for more than `min_steps` steps.
    pub fn count_beyond(&self, ids: &[u64], min_steps: u64) -> usize {
        ids.iter().filter(|&&id| self.steps(id) > min_steps).count()
    }
}

impl DemSimulation {
    /// Whether each particle is in contact and slow at the current state. Called at the end of
    /// the substeps, before any particle leaves or enters, so the neighbour list's slots are
    /// the particles' own.
    fn held_now(&self) -> Vec<bool> {
        let p = &self.state.particles;
        let n = p.len();
        let mut touching: Vec<bool> = self
            .state
            .wall_states
            .iter()
            .map(|w| !w.is_empty())
            .collect();
        touching.resize(n, false);
        if let Some(nl) = &self.state.neighbors {
            for (pair, state) in nl.pairs.iter().zip(&nl.states) {
                let (i, j) = (pair.i as usize, pair.j as usize);
                if i < n && j < n && (*state != ContactState::default() || self.overlapping(i, j)) {
                    touching[i] = true;
                    touching[j] = true;
                }
            }
        }
        let f2 = IMMOBILE_SPEED_FRACTION * IMMOBILE_SPEED_FRACTION;
        (0..n)
            .map(|i| {
                let v = p.velocity[i];
                let u = self
                    .state
                    .fluid
                    .get(i)
                    .map_or(nalgebra::Vector3::zeros(), |f| f.velocity);
                let (v2, u2) = (
                    v[0] * v[0] + v[1] * v[1] + v[2] * v[2],
                    u[0] * u[0] + u[1] * u[1] + u[2] * u[2],
                );
                touching[i] && v2 < f2 * u2
            })
            .collect()
    }

    /// Counts this coupling step into the attachment clock.
    pub(super) fn note_attachment(&mut self) {
        let held = self.held_now();
        self.state
            .attachment
            .update(&self.state.particles.id, &held);
    }

    /// Immobile (attached) particles now: held for more than IMMOBILE_HOLD_S.
    pub fn immobile(&self) -> usize {
        // Steps of IMMOBILE_HOLD_S: "more than 10 ms" is more than this many whole steps
        // (the ratio taken to the integer it is within round-off of).
        let steps = (IMMOBILE_HOLD_S / self.params.interval_s * (1.0 + 1e-9)).floor() as u64;
        self.state
            .attachment
            .count_beyond(&self.state.particles.id, steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cfddem_scene::Scene;
    use coupling_protocol::FluidSample;
    use std::path::Path;

    #[test]
    fn a_broken_streak_starts_again() {
        let mut c = AttachmentClock::default();
        c.update(&[5, 2, 9], &[true, true, false]);
        c.update(&[9, 5, 2], &[true, true, true]);
        assert_eq!((c.steps(5), c.steps(2), c.steps(9)), (2, 2, 1));
        c.update(&[2, 5, 9], &[false, true, true]);
        assert_eq!((c.steps(5), c.steps(2), c.steps(9)), (3, 0, 2));
        // A particle gone (left through the outlet) is forgotten.
        c.update(&[9], &[true]);
        assert_eq!((c.steps(5), c.steps(9)), (0, 3));
        assert_eq!(c.count_beyond(&[9, 5], 2), 1);
        assert_eq!(c.count_beyond(&[9, 5], 3), 0);
    }

    /// Three particles on the floor z = 0 under gravity, in a fluid sampled at 1 mm/s along
    /// x. Particle 0 has no drag and rests on the floor: in contact and still, immobile once
    /// it has been so for 10 ms, not before. Particle 1 is dragged along x and rolls with the
    /// flow: in contact, but not slow. Particle 2 is held still by nothing but starts high
    /// above the floor: slow at first, but falling and without contact, then rolling only
    /// after it lands; it never counts within the run.
    fn floor_scene() -> Scene {
        let text = r#"
[run]
name = "attached"
end_time_s = 0.02
gravity_m_s2 = [0.0, 0.0, -9.81]
[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
drag_update = "substep"
[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001
[domain]
min_m = [0.0, 0.0, 0.0]
max_m = [1e-3, 1e-3, 1e-3]
periodic = [true, true, false]
[dem]
planes = [{ point_m = [0.0, 0.0, 0.0], normal = [0.0, 0.0, 1.0] }]
[dem.material]
shear_modulus_pa = 1e7
poisson_ratio = 0.25
restitution = 0.55
friction = 0.8
[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 3
positions_m = [[2e-4, 5e-4, 1e-5], [5e-4, 5e-4, 1e-5], [8e-4, 5e-4, 9e-4]]
"#;
        Scene::parse(text, Path::new("attached.toml")).unwrap()
    }

    fn step(sim: &mut DemSimulation, n: u64) {
        let u = [1e-3, 0.0, 0.0];
        let k = 3.0 * core::f64::consts::PI * 1e-3 * 20e-6;
        let samples: Vec<FluidSample> = (0..sim.state.particles.len())
            .map(|i| {
                // Drag on particle 1 only; the others see the flow but feel none.
                let kd = if sim.state.particles.id[i] == 1 {
                    k
                } else {
                    0.0
                };
                let v = sim.state.particles.velocity[i];
                FluidSample {
                    id: sim.state.particles.id[i],
                    fluid_velocity_m_s: u,
                    fluid_fraction: 1.0,
                    pressure_gradient_pa_m: [0.0; 3],
                    drag_coefficient_n_s_m: kd,
                    drag_force_n: core::array::from_fn(|c| kd * (u[c] - v[c])),
                }
            })
            .collect();
        sim.set_fluid(&samples);
        sim.advance_interval(n).unwrap();
    }

    fn immobile_ids(sim: &DemSimulation) -> Vec<u64> {
        let steps = 1000; // 10 ms of 1e-5 s steps
        let mut ids: Vec<u64> = sim
            .state
            .particles
            .id
            .iter()
            .copied()
            .filter(|&id| sim.state.attachment.steps(id) > steps)
            .collect();
        ids.sort();
        ids
    }

    #[test]
    fn a_particle_resting_in_contact_is_immobile_after_10_ms_and_a_rolling_one_is_not() {
        let mut sim = DemSimulation::from_scene(&floor_scene()).unwrap();
        // 9 ms: particle 0 has settled within the first 1 ms (contact time ~ 1 us), but has
        // not been still for 10 ms yet.
        for n in 0..900 {
            step(&mut sim, n);
        }
        assert_eq!(sim.immobile(), 0);
        for n in 900..1200 {
            step(&mut sim, n);
        }
        assert_eq!(sim.immobile(), 1);
        assert_eq!(immobile_ids(&sim), [0]);
        let p = &sim.state.particles;
        let slot = |id: u64| p.id.iter().position(|&i| i == id).unwrap();
        // Particle 1 rolls along the floor with the flow, in contact all along.
        let v1 = p.velocity[slot(1)][0];
        assert!(v1 > 0.1 * 1e-3, "rolling at {v1} m/s");
        assert!(!sim.state.wall_states[slot(1)].is_empty());
        // Particle 2 is still falling, far from the floor.
        assert!(p.position[slot(2)][2] > 1e-4);
    }

    /// The clock is part of the checkpoint: a simulation restored at 8 ms counts particle 0
    /// immobile at 12 ms, as the one that ran through does; a clock that restarted at 8 ms
    /// would not reach 10 ms by then.
    #[test]
    fn a_restored_simulation_keeps_the_attachment_clock() {
        let scene = floor_scene();
        let mut sim = DemSimulation::from_scene(&scene).unwrap();
        for n in 0..800 {
            step(&mut sim, n);
        }
        let held = sim.state.attachment.steps(0);
        assert!(held > 700, "{held}");
        let mut restored = DemSimulation::from_scene(&scene).unwrap();
        restored.restore(sim.checkpoint().clone()).unwrap();
        assert_eq!(restored.state.attachment, sim.state.attachment);
        for n in 800..1200 {
            step(&mut sim, n);
            step(&mut restored, n);
        }
        assert_eq!(restored.immobile(), 1);
        assert_eq!(restored.state.attachment, sim.state.attachment);
    }
}
