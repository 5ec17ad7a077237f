//! The fluid's intake: the samples of an interval turned into the force on each particle, held
//! for the interval or re-evaluated every substep (`coupling.drag_update`).

use super::params::DemParameters;
use super::state::DemState;
use super::FluidForce;
use cfddem_scene::DragUpdate;
use coupling_protocol::FluidSample;
use nalgebra::Vector3;

/// Takes the fluid samples of the interval (same particle order as sent): the wire records'
/// plain arrays become vectors here.
pub(super) fn set_fluid(params: &DemParameters, state: &mut DemState, samples: &[FluidSample]) {
    state.fluid.clear();
    let volume = |r: f64| 4.0 / 3.0 * core::f64::consts::PI * r * r * r;
    let with_pressure = params.pressure_gradient_force;
    state
        .fluid
        .extend(samples.iter().zip(&state.particles.radius).map(|(s, &r)| {
            let g = Vector3::from(s.pressure_gradient_pa_m);
            let v = if with_pressure { -volume(r) } else { 0.0 };
            FluidForce {
                velocity: s.fluid_velocity_m_s.into(),
                drag_coefficient: s.drag_coefficient_n_s_m,
                drag: s.drag_force_n.into(),
                pressure: g * v,
            }
        }));
    // The stored force carries the previous interval's drag: swap in the new one, so the
    // first half kick of the interval already uses it.
    for i in 0..state.particles.len() {
        let new = params
            .drag_update
            .force(&state.fluid[i], &state.particles.velocity[i]);
        state.force[i] += new - state.drag[i];
        state.drag[i] = new;
    }
}

/// The fluid force on a particle at velocity `v`.
pub(super) trait DragForce {
    fn force(&self, f: &FluidForce, v: &Vector3<f64>) -> Vector3<f64>;
}

impl DragForce for DragUpdate {
    /// Held: the force the fluid evaluated. Substep: K_D (u - v) at the current velocity.
    #[inline]
    fn force(&self, f: &FluidForce, v: &Vector3<f64>) -> Vector3<f64> {
        match self {
            DragUpdate::Interval => f.drag + f.pressure,
            DragUpdate::Substep => (f.velocity - v) * f.drag_coefficient + f.pressure,
        }
    }
}
