//! One DEM coupling interval: `substeps` velocity-Verlet steps with gravity, buoyancy and the
//! fluid force received for the interval.

use crate::particles::ParticleSet;
use coupling_protocol::scene::{DragUpdate, Scene};
use coupling_protocol::FluidSample;

/// The fluid force on one particle for the current interval, as received.
#[derive(Debug, Clone, Copy, Default)]
pub struct FluidForce {
    /// Fluid velocity at the particle, m/s.
    pub velocity: [f64; 3],
    /// Linear drag coefficient K_D, N s/m.
    pub drag_coefficient: f64,
    /// Drag force evaluated by the fluid at the start of the interval, N.
    pub drag: [f64; 3],
}

/// Numerical trouble that stops the run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NumericalError {
    #[error("particle {id} has a non-finite {what} at t = {time_s:e} s; reduce coupling.dt_dem_s or check the fluid forces")]
    NonFinite { id: u64, what: &'static str, time_s: f64 },
}

pub struct DemSimulation {
    pub particles: ParticleSet,
    /// Forces received for the current interval, by slot.
    pub fluid: Vec<FluidForce>,
    /// Gravity less buoyancy per unit mass, m/s^2: g (1 - rho_f / rho_p), the same for every
    /// particle of one density.
    reduced_gravity: [f64; 3],
    dt_s: f64,
    /// Coupling interval, s: the scene's dt_fluid_s, so both engines stamp the same times.
    interval_s: f64,
    substeps: u64,
    drag_update: DragUpdate,
    pub time_s: f64,
}

impl DemSimulation {
    pub fn from_scene(scene: &Scene) -> Self {
        let p = &scene.particles;
        let mut particles = ParticleSet::default();
        for (i, x) in p.positions_m.iter().enumerate() {
            particles.push(i as u64, *x, p.initial_velocity_m_s, 0.5 * p.diameter_m, p.density_kg_m3);
        }
        let buoyancy = 1.0 - scene.fluid.density_kg_m3 / p.density_kg_m3;
        let g = scene.run.gravity_m_s2;
        Self {
            fluid: vec![FluidForce::default(); particles.len()],
            particles,
            reduced_gravity: [g[0] * buoyancy, g[1] * buoyancy, g[2] * buoyancy],
            dt_s: scene.coupling.dt_dem_s,
            interval_s: scene.coupling.dt_fluid_s,
            substeps: scene.coupling.substeps,
            drag_update: scene.coupling.drag_update,
            time_s: 0.0,
        }
    }

    /// Takes the fluid samples of the interval (same particle order as sent).
    pub fn set_fluid(&mut self, samples: &[FluidSample]) {
        self.fluid.clear();
        self.fluid.extend(samples.iter().map(|s| FluidForce {
            velocity: s.fluid_velocity_m_s,
            drag_coefficient: s.drag_coefficient_n_s_m,
            drag: s.drag_force_n,
        }));
    }

    /// Advances one coupling interval, accumulating the momentum each particle receives from
    /// the fluid (exactly the impulse applied, so the fluid can remove the same amount).
    pub fn advance_interval(&mut self, interval_index: u64) -> Result<(), NumericalError> {
        let dt = self.dt_s;
        let half = 0.5 * dt;
        let g = self.reduced_gravity;
        let p = &mut self.particles;
        for slot in 0..p.len() {
            let m = p.mass[slot];
            let f = self.fluid[slot];
            let (mut x, mut v) = (p.position[slot], p.velocity[slot]);
            let mut impulse = [0.0; 3];
            for _ in 0..self.substeps {
                // Velocity-Verlet: half kick, drift, half kick with the force at the new state.
                let f0 = self.drag_update.force(&f, &v);
                for k in 0..3 {
                    v[k] += (g[k] + f0[k] / m) * half;
                    x[k] += v[k] * dt;
                }
                let f1 = self.drag_update.force(&f, &v);
                for k in 0..3 {
                    v[k] += (g[k] + f1[k] / m) * half;
                    impulse[k] += (f0[k] + f1[k]) * half;
                }
            }
            p.position[slot] = x;
            p.velocity[slot] = v;
            p.momentum_from_fluid[slot] = impulse;
        }
        self.time_s = (interval_index + 1) as f64 * self.interval_s;
        self.check_finite()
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
            return Err(NumericalError::NonFinite { id: p.id[slot], what, time_s: self.time_s });
        }
        Ok(())
    }
}

trait DragForce {
    fn force(&self, f: &FluidForce, v: &[f64; 3]) -> [f64; 3];
}

impl DragForce for DragUpdate {
    /// Held: the force the fluid evaluated. Substep: K_D (u - v) at the current velocity.
    #[inline]
    fn force(&self, f: &FluidForce, v: &[f64; 3]) -> [f64; 3] {
        match self {
            DragUpdate::Interval => f.drag,
            DragUpdate::Substep => {
                let k = f.drag_coefficient;
                [k * (f.velocity[0] - v[0]), k * (f.velocity[1] - v[1]), k * (f.velocity[2] - v[2])]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn scene(drag_update: &str) -> Scene {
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
capacity = 1
positions_m = [[0.0, 0.0, 0.0]]
"#
        );
        Scene::parse(&text, Path::new("unit.toml")).unwrap()
    }

    /// Without a fluid force the particle falls with g (1 - rho_f/rho_p): x = a t^2 / 2
    /// exactly (velocity-Verlet integrates constant acceleration without error).
    #[test]
    fn free_fall_with_buoyancy_is_exact() {
        let s = scene("interval");
        let mut sim = DemSimulation::from_scene(&s);
        for n in 0..10 {
            sim.advance_interval(n).unwrap();
        }
        let a = s.run.gravity_m_s2[2] * (1.0 - 998.2 / 2600.0);
        let t = 1e-4;
        let z = sim.particles.position[0][2];
        assert!((z - 0.5 * a * t * t).abs() < 1e-12 * (0.5 * a * t * t).abs(), "{z}");
    }

    /// The impulse reported to the fluid equals the momentum change not due to gravity, to
    /// round-off (the momentum the fluid must lose).
    #[test]
    fn reported_impulse_matches_the_momentum_change() {
        for mode in ["interval", "substep"] {
            let s = scene(mode);
            let mut sim = DemSimulation::from_scene(&s);
            let k = 3.0 * core::f64::consts::PI * 1e-3 * 20e-6;
            sim.fluid[0] = FluidForce { velocity: [1e-3, 0.0, 0.0], drag_coefficient: k, drag: [k * 1e-3, 0.0, 0.0] };
            let p0 = sim.particles.momentum();
            sim.advance_interval(0).unwrap();
            let p1 = sim.particles.momentum();
            let imp = sim.particles.momentum_from_fluid[0];
            assert!(((p1[0] - p0[0]) - imp[0]).abs() <= 1e-12 * imp[0].abs(), "{mode}: {} vs {}", p1[0] - p0[0], imp[0]);
        }
    }

    #[test]
    fn non_finite_state_names_the_particle() {
        let s = scene("interval");
        let mut sim = DemSimulation::from_scene(&s);
        sim.fluid[0].drag = [f64::NAN, 0.0, 0.0];
        let err = sim.advance_interval(0).unwrap_err().to_string();
        assert!(err.contains("particle 0 has a non-finite position"), "{err}");
        assert!(err.contains("coupling.dt_dem_s"), "{err}");
    }
}
