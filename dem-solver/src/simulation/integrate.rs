//! Velocity-Verlet with rotation (docs/DEM.md, "Integration"): the kicks and the drift.

use super::pair_pass::Sizes;
use super::params::DemParameters;
use super::state::DemState;
use super::FluidForce;
use cfddem_scene::DragUpdate;
use nalgebra::Vector3;

/// `KICKS` half kicks of every particle, one after the other (1, or 2: the closing one of a
/// step and the opening one of the next), then with `DRIFT` the drift x += v dt and the wrap
/// into the periodic box, checking the neighbour list's displacement criterion on the way (one
/// pass over the positions fewer). Gravity less buoyancy is `params`' unless the particles'
/// materials differ (`S::PER_MATERIAL`): then `gravity[material]`. With
/// `coupling.drag_update = "exponential"` each half kick solves the drag exactly ([`relax`]);
/// the other updates' kicks are as before, bit for bit.
pub(super) fn kick<const KICKS: usize, const DRIFT: bool, S: Sizes>(
    params: &DemParameters,
    gravity: &[Vector3<f64>],
    state: &mut DemState,
) {
    if params.drag_update == DragUpdate::Exponential {
        kick_with::<KICKS, DRIFT, S, true>(params, gravity, state)
    } else {
        kick_with::<KICKS, DRIFT, S, false>(params, gravity, state)
    }
}

/// [`kick`], with `EXPONENTIAL` the drag solved exactly over each half kick.
fn kick_with<const KICKS: usize, const DRIFT: bool, S: Sizes, const EXPONENTIAL: bool>(
    params: &DemParameters,
    gravity: &[Vector3<f64>],
    state: &mut DemState,
) {
    let (dt, periods) = (params.dt_s, params.periods);
    let half = 0.5 * dt;
    let g = params.reduced_gravity_m_s2;
    let lo = params.domain_m.map(|(lo, _)| lo);
    let check = state.neighbors.as_ref().map(|nl| nl.displacement_check());
    let mut moved_too_far = false;
    let p = &mut state.particles;
    let (force, torque, drag) = (&state.force, &state.torque, &state.drag);
    let fluid = &state.fluid;
    for i in 0..p.len() {
        let (inv_m, inv_i) = (p.inv_mass[i], p.inv_inertia[i]);
        let g = if S::PER_MATERIAL {
            gravity[p.material[i] as usize]
        } else {
            g
        };
        for _ in 0..KICKS {
            if EXPONENTIAL {
                // `drag` holds the pressure-gradient force only: the drag is in `relax`.
                let a = g + force[i] * inv_m;
                let j = relax(&mut p.velocity[i], &a, &fluid[i], inv_m, p.mass[i], half);
                p.momentum_from_fluid[i] += drag[i] * half + j;
            } else {
                p.velocity[i] += (g + force[i] * inv_m) * half;
                p.momentum_from_fluid[i] += drag[i] * half;
            }
            p.omega[i] += torque[i] * inv_i * half;
        }
        if DRIFT {
            let x = &mut p.position[i];
            *x += p.velocity[i] * dt;
            if let Some(lo) = lo {
                wrap_periodic(x, &lo, &periods);
            }
            if let Some(check) = &check {
                moved_too_far |= check.moved_too_far(i, x);
            }
        }
    }
    if DRIFT {
        state.moved_too_far = moved_too_far;
    }
}

/// One half kick of length `h` with the drag solved exactly (docs/COUPLING.md, "The exponential
/// drag update"): dv/dt = lambda (u - v) + a, lambda = K_D / m, with the fluid velocity u, K_D
/// and the acceleration `a` of every other force (gravity less buoyancy, contacts, Coulomb,
/// pressure gradient) held over the half step, has the solution
/// v(h) = v + (lambda (u - v) + a) phi, phi = (1 - exp(-lambda h)) / lambda (h without drag).
/// Returns the drag's impulse, the particle's change of momentum less the other forces'
/// impulse m a h: what the fluid gives up.
#[inline(always)]
fn relax(
    v: &mut Vector3<f64>,
    a: &Vector3<f64>,
    f: &FluidForce,
    inv_m: f64,
    m: f64,
    h: f64,
) -> Vector3<f64> {
    let lambda = f.drag_coefficient * inv_m;
    let phi = if lambda > 0.0 {
        // -expm1 keeps 1 - exp(-x) exact to round-off for small x = lambda h.
        -(-lambda * h).exp_m1() / lambda
    } else {
        h
    };
    let dv = ((f.velocity - *v) * lambda + a) * phi;
    *v += dv;
    (dv - a * h) * m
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
