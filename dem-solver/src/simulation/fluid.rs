//! The fluid's intake: the samples of an interval turned into the force on each particle, held
//! for the interval, re-evaluated every substep, or solved exactly within each half kick
//! (`coupling.drag_update`).

use super::params::DemParameters;
use super::state::DemState;
use super::{FluidForce, NumericalError};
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

/// Refuses a drag too stiff for its explicit update (`"interval"`, `"substep"`; the
/// `"exponential"` update is stable for any step and passes). Over one application of the drag (a DEM
/// step when it is re-evaluated every substep, the whole coupling interval when it is held) the
/// slip u - v relaxes by the fraction K_D dt / m (explicit Euler of dv/dt = (u - v) / tau,
/// tau = m / K_D). Above 1 the particle's velocity passes the fluid's within one application
/// and the slip reverses sign; above 2 it grows without bound. Small particles (tau = rho d^2 /
/// 18 mu in Stokes drag: 5.8e-9 s for the paper's material at 0.2 um, against dt_dem = 1e-7 s)
/// and viscous fluids get there, so the run stops at the first such particle, naming the
/// relaxation time and the key that brings the step below it (docs/COUPLING.md, "A drag too
/// stiff for its step is refused").
pub(super) fn check_drag_step(
    params: &DemParameters,
    state: &DemState,
) -> Result<(), NumericalError> {
    let (step, key) = match params.drag_update {
        DragUpdate::Substep => (params.dt_s, "coupling.dt_dem_s"),
        DragUpdate::Interval => (
            params.interval_s,
            "coupling.dt_fluid_s (or, with coupling.drag_update = \"substep\", coupling.dt_dem_s)",
        ),
        // Solved exactly over each half kick: stable for any step (integrate.rs, `relax`).
        DragUpdate::Exponential => return Ok(()),
    };
    let p = &state.particles;
    for (i, f) in state.fluid.iter().enumerate() {
        let relaxation = f.drag_coefficient * p.inv_mass[i] * step;
        if relaxation > 1.0 {
            return Err(NumericalError::StiffDrag {
                id: p.id[i],
                relaxation_time_s: 1.0 / (f.drag_coefficient * p.inv_mass[i]),
                step_s: step,
                time_s: state.time_s,
                key,
            });
        }
    }
    Ok(())
}

/// The fluid force on a particle at velocity `v`.
pub(super) trait DragForce {
    fn force(&self, f: &FluidForce, v: &Vector3<f64>) -> Vector3<f64>;
}

impl DragForce for DragUpdate {
    /// Held: the force the fluid evaluated. Substep: K_D (u - v) at the current velocity.
    /// Exponential: the pressure-gradient force only, the drag being solved within each half
    /// kick (integrate.rs, `relax`).
    #[inline]
    fn force(&self, f: &FluidForce, v: &Vector3<f64>) -> Vector3<f64> {
        match self {
            DragUpdate::Interval => f.drag + f.pressure,
            DragUpdate::Substep => (f.velocity - v) * f.drag_coefficient + f.pressure,
            DragUpdate::Exponential => f.pressure,
        }
    }
}
