//! Particle insertion on the plane x = `dem.insertion.plane_x_m`, at the end of an interval.

use super::params::{DemParameters, InsertionParams};
use super::state::DemState;
use super::World;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Where the insertion stands: what changes as particles are placed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InsertionState {
    /// Particles due and not yet placed (fractional), -.
    pub due: f64,
    /// The placement's random numbers.
    pub rng: SplitMix64,
    /// Id of the next inserted particle.
    pub next_id: u64,
}

impl InsertionState {
    /// The state at the start of a run of `n` initial particles (ids 0..n).
    pub fn new(seed: u64, n: u64) -> Self {
        Self {
            due: 0.0,
            rng: SplitMix64(seed),
            next_id: n,
        }
    }
}

/// SplitMix64 (Steele, Lea & Flood 2014): a tiny, well-studied generator; reproducible runs
/// need nothing more.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next number, uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Inserts the particles due this interval at random, non-overlapping places on the insertion
/// plane; a particle that finds no free place in 100 tries waits for the next interval.
/// Returns the first new slot (the particle count before) if any particle was placed: the new
/// particles start the next interval with their forces, and their partners with the reactions
/// (the caller adds them).
pub(super) fn insert(params: &DemParameters, world: &World, state: &mut DemState) -> Option<usize> {
    let (Some(spec), Some((lo, hi))) = (&params.insertion, params.domain_m) else {
        return None;
    };
    // Out of the state while particles are added to it; put back below (no early return).
    let mut ins = state.insertion.take()?;
    let InsertionParams {
        plane_x_m,
        rate_per_s,
        velocity_m_s,
    } = *spec;
    let first_new = state.particles.len();
    ins.due += rate_per_s * params.interval_s;
    let r = params.radius_m;
    let periods = params.periods;
    while ins.due >= 1.0 {
        let mut placed = None;
        for _ in 0..100 {
            let y = lo[1] + r + (hi[1] - lo[1] - 2.0 * r) * ins.rng.unit();
            let z = lo[2] + r + (hi[2] - lo[2] - 2.0 * r) * ins.rng.unit();
            let x = Vector3::new(plane_x_m, y, z);
            let free = state.particles.position.iter().all(|q| {
                let mut d2 = 0.0;
                for k in 0..3 {
                    let mut dk = x[k] - q[k];
                    if let Some(p) = periods[k] {
                        dk -= p * (dk / p).round();
                    }
                    d2 += dk * dk;
                }
                d2 >= (2.0 * r) * (2.0 * r)
            }) && world
                .walls
                .iter()
                .all(|w| w.contact(&x, r, &periods).overlap_m < 0.0);
            if free {
                placed = Some(x);
                break;
            }
        }
        let Some(x) = placed else { break };
        ins.due -= 1.0;
        state.push_particle(
            ins.next_id,
            x,
            velocity_m_s,
            r,
            params.density_kg_m3,
            params.charge_c,
        );
        ins.next_id += 1;
        state.counters.inserted += 1;
        if let Some(nl) = state.neighbors.as_mut() {
            nl.invalidate();
        }
    }
    state.insertion = Some(ins);
    (state.particles.len() > first_new).then_some(first_new)
}
