//! Velocity-Verlet with rotation (docs/DEM.md, "Integration"): the kicks and the drift.

use super::pair_pass::Sizes;
use super::params::DemParameters;
use super::state::DemState;
use nalgebra::Vector3;

/// `KICKS` half kicks of every particle, one after the other (1, or 2: the closing one of a
/// step and the opening one of the next), then with `DRIFT` the drift x += v dt and the wrap
/// into the periodic box, checking the neighbour list's displacement criterion on the way (one
/// pass over the positions fewer). Gravity less buoyancy is `params`' unless the particles'
/// materials differ (`S::PER_MATERIAL`): then `gravity[material]`.
pub(super) fn kick<const KICKS: usize, const DRIFT: bool, S: Sizes>(
    params: &DemParameters,
    gravity: &[Vector3<f64>],
    state: &mut DemState,
) {
    let (dt, periods) = (params.dt_s, params.periods);
    let half = 0.5 * dt;
    let g = params.reduced_gravity_m_s2;
    let lo = params.domain_m.map(|(lo, _)| lo);
    let (reference, limit2) = state
        .neighbors
        .as_ref()
        .map_or((&[][..], 0.0), |nl| nl.displacement_check());
    let mut moved_too_far = false;
    let p = &mut state.particles;
    let (force, torque, drag) = (&state.force, &state.torque, &state.drag);
    for i in 0..p.len() {
        let (inv_m, inv_i) = (p.inv_mass[i], p.inv_inertia[i]);
        let g = if S::PER_MATERIAL {
            gravity[p.material[i] as usize]
        } else {
            g
        };
        for _ in 0..KICKS {
            p.velocity[i] += (g + force[i] * inv_m) * half;
            p.omega[i] += torque[i] * inv_i * half;
            p.momentum_from_fluid[i] += drag[i] * half;
        }
        if DRIFT {
            let x = &mut p.position[i];
            *x += p.velocity[i] * dt;
            if let Some(lo) = lo {
                wrap_periodic(x, &lo, &periods);
            }
            if let Some(r) = reference.get(i) {
                moved_too_far |= (*x - r).norm_squared() > limit2;
            }
        }
    }
    if DRIFT {
        state.moved_too_far = moved_too_far;
    }
}

/// Wraps a position into the box [lo, lo + period) along the periodic axes.
#[inline(always)]
fn wrap_periodic(x: &mut Vector3<f64>, lo: &[f64; 3], periods: &[Option<f64>; 3]) {
    for k in 0..3 {
        if let Some(p) = periods[k] {
            if x[k] < lo[k] || x[k] >= lo[k] + p {
                x[k] -= p * ((x[k] - lo[k]) / p).floor();
            }
        }
    }
}
