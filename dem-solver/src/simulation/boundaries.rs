//! The end of an interval at the domain's boundaries: particles leaving through the outlet or
//! back through the inlet, and the checks that stop a run whose particles left the domain or
//! whose state is no longer finite.

use super::params::DemParameters;
use super::state::DemState;
use super::{Departed, NumericalError, Scratch};

/// Removes the particles past the outlet (x > outlet_x_m) or back upstream of the inlet
/// (x < inlet_x_m), keeping each for one more report to the fluid.
pub(super) fn remove_leaving(params: &DemParameters, state: &mut DemState, scratch: &mut Scratch) {
    if params.outlet_x_m.is_none() && params.inlet_x_m.is_none() {
        return;
    }
    let outlet = params.outlet_x_m.unwrap_or(f64::INFINITY);
    let inlet = params.inlet_x_m.unwrap_or(f64::NEG_INFINITY);
    let mut i = 0;
    while i < state.particles.len() {
        let x = state.particles.position[i][0];
        if x > outlet || x < inlet {
            let p = &state.particles;
            state.departed.push(Departed {
                id: p.id[i],
                position: p.position[i],
                velocity: p.velocity[i],
                momentum_from_fluid: p.momentum_from_fluid[i],
            });
            remove_slot(state, scratch, i);
            if x > outlet {
                state.counters.exited += 1;
            } else {
                state.counters.exited_inlet += 1;
            }
        } else {
            i += 1;
        }
    }
}

/// Removes slot `i`; the last particle takes its slot.
fn remove_slot(state: &mut DemState, scratch: &mut Scratch, i: usize) {
    state.swap_remove_particle(i);
    // Slots moved: the near walls are found again with the rebuilt list.
    scratch.forget_near_walls();
    if let Some(nl) = state.neighbors.as_mut() {
        nl.invalidate();
    }
}

/// Stops the run when a particle is outside the domain along a non-periodic axis.
pub(super) fn check_inside(params: &DemParameters, state: &DemState) -> Result<(), NumericalError> {
    let Some((lo, hi)) = params.domain_m else {
        return Ok(());
    };
    let p = &state.particles;
    for i in 0..p.len() {
        let x = p.position[i];
        for k in 0..3 {
            if params.periods[k].is_none() && (x[k] < lo[k] || x[k] > hi[k]) {
                let side = match (k, x[k] < lo[k]) {
                    (0, true) => "the inlet side (x < min)",
                    (0, false) => "the outlet side (x > max)",
                    (1, _) => "a y boundary",
                    _ => "a z boundary",
                };
                return Err(NumericalError::LeftDomain {
                    id: p.id[i],
                    side,
                    position: x.into(),
                    time_s: state.time_s,
                });
            }
        }
    }
    Ok(())
}

/// Stops the run at the first particle whose position or velocity is not finite.
pub(super) fn check_finite(state: &DemState) -> Result<(), NumericalError> {
    let p = &state.particles;
    for slot in 0..p.len() {
        let bad = |v: &nalgebra::Vector3<f64>| !v.iter().all(|c| c.is_finite());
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
            time_s: state.time_s,
        });
    }
    Ok(())
}
