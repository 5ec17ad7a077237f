//! The contact pass over the neighbour list's pairs (and, on one thread, each particle's walls
//! in the same loop). Generic over the particle law `N`, the wall law `W` and where the pair
//! sizes come from `S`, all picked before the interval starts: the per-pair code has no branch
//! for a model the scene does not use.

use super::cost::DemPhase;
use super::params::DemParameters;
use super::state::DemState;
use super::walls::{wall_contacts, WallModel, WallPass};
use super::{NumericalError, Scratch, World};
use crate::contact::{ContactForce, ContactModel, ContactState, PairGeometry};
use crate::particles::ParticleSet;
use crate::physics::LawTable;
use nalgebra::Vector3;
use rayon::prelude::*;

/// The outcome of one pair's contact this step.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PairOut {
    active: bool,
    /// Whether the law was evaluated (the pair touches, or is attached across a gap).
    evaluated: bool,
    /// Force on the first particle, N.
    force: Vector3<f64>,
    /// n x f, for the torques.
    n_cross_f: Vector3<f64>,
    /// Overlap / smaller radius.
    overlap_ratio: f64,
}

/// Minimum image of the separation of two particles along the periodic axes. Positions are
/// wrapped into the box every step, so |d| < period and at most one period is added or taken
/// away: a compare and a subtraction instead of `d -= p * (d / p).round()`, with the same
/// result for every pair within reach (they differ only at exactly half a period). `round` is a
/// libm call on the baseline x86-64 target: it was 10 % of the pair pass's instructions
/// (docs/BENCHMARKS.md).
#[derive(Debug, Clone, Copy)]
pub(super) struct MinimumImage {
    /// Period along each axis, m (0 on a non-periodic axis).
    period: [f64; 3],
    /// Half the period, m (infinite on a non-periodic axis: nothing is ever shifted).
    half: [f64; 3],
}

impl MinimumImage {
    pub fn new(periods: &[Option<f64>; 3]) -> Self {
        Self {
            period: periods.map(|p| p.unwrap_or(0.0)),
            half: periods.map(|p| p.map_or(f64::INFINITY, |p| 0.5 * p)),
        }
    }

    #[inline(always)]
    fn apply(&self, d: &mut Vector3<f64>) {
        for k in 0..3 {
            if d[k] > self.half[k] {
                d[k] -= self.period[k];
            } else if d[k] < -self.half[k] {
                d[k] += self.period[k];
            }
        }
    }
}

/// Radii and effective values of one pair, m and kg.
#[derive(Debug, Clone, Copy)]
pub(super) struct PairSizes {
    r_i: f64,
    r_j: f64,
    /// R* = r_i r_j / (r_i + r_j).
    r_star: f64,
    /// m* = m_i m_j / (m_i + m_j).
    m_star: f64,
    /// 1 / min(r_i, r_j), for the overlap ratio.
    inv_min_r: f64,
}

/// Where the pair pass gets its radii, masses and materials from (and the kick each particle's
/// gravity less buoyancy); picked once per interval, so the loops do not branch on it.
pub(super) trait Sizes: Sync {
    /// Whether the particles' materials differ: their laws, and gravity less buoyancy, are
    /// then read by material.
    const PER_MATERIAL: bool = false;

    fn pair(&self, p: &ParticleSet, i: usize, j: usize) -> PairSizes;

    /// The material of particle `i`: 0 (the default) unless the sizes say otherwise.
    #[inline(always)]
    fn material(&self, _: &ParticleSet, _: usize) -> usize {
        0
    }
}

/// Every particle has the same radius and mass (the scene has one diameter and one density,
/// and insertion adds the same particles) and the default material. R*, m* and 1/r are
/// computed once, by the same expressions as per pair, so the bits are those of
/// [`PerParticle`]; the pair loop saves three divisions and four loads.
#[derive(Debug, Clone, Copy)]
pub(super) struct Monodisperse(PairSizes);

impl Monodisperse {
    /// `None` unless every particle has the radius and the mass of the first, and the default
    /// material.
    pub fn of(p: &ParticleSet) -> Option<Self> {
        let (&r, &m) = (p.radius.first()?, p.mass.first()?);
        let same = p.radius.iter().all(|&x| x == r) && p.mass.iter().all(|&x| x == m);
        (same && one_material(p)).then(|| Self(PerParticle.pair(p, 0, 0)))
    }
}

/// Whether every particle is of the default material.
pub(super) fn one_material(p: &ParticleSet) -> bool {
    p.material.iter().all(|&m| m == 0)
}

impl Sizes for Monodisperse {
    #[inline(always)]
    fn pair(&self, _: &ParticleSet, _: usize, _: usize) -> PairSizes {
        self.0
    }
}

/// Radii and masses read per particle, every particle of the default material.
pub(super) struct PerParticle;

/// Radii, masses and materials read per particle.
pub(super) struct PerMaterial;

impl Sizes for PerMaterial {
    const PER_MATERIAL: bool = true;

    #[inline(always)]
    fn pair(&self, p: &ParticleSet, i: usize, j: usize) -> PairSizes {
        PerParticle.pair(p, i, j)
    }

    #[inline(always)]
    fn material(&self, p: &ParticleSet, i: usize) -> usize {
        p.material[i] as usize
    }
}

impl Sizes for PerParticle {
    #[inline(always)]
    fn pair(&self, p: &ParticleSet, i: usize, j: usize) -> PairSizes {
        let (r_i, r_j, m_i, m_j) = (p.radius[i], p.radius[j], p.mass[i], p.mass[j]);
        PairSizes {
            r_i,
            r_j,
            r_star: r_i * r_j / (r_i + r_j),
            m_star: m_i * m_j / (m_i + m_j),
            inv_min_r: 1.0 / r_i.min(r_j),
        }
    }
}

/// Position, velocity and spin of the first particle of a pair, loaded once for its whole
/// block of pairs in the one-thread pass.
#[derive(Debug, Clone, Copy)]
struct Body {
    x: Vector3<f64>,
    v: Vector3<f64>,
    w: Vector3<f64>,
}

impl Body {
    #[inline(always)]
    fn of(p: &ParticleSet, i: usize) -> Self {
        Self {
            x: p.position[i],
            v: p.velocity[i],
            w: p.omega[i],
        }
    }
}

/// Contact forces of every listed pair, then the walls'. Each pair's force is a pure function
/// of the state; the forces are summed onto the particles in pair order, so the result is
/// bitwise the same for any thread count. Ends its phases on the cost clock and counts the
/// contacts it evaluated (simulation/cost.rs).
#[allow(clippy::too_many_arguments)] // the pass's inputs, each borrowed apart
pub(super) fn contact_pass<N: ContactModel + Sync, W: WallModel, S: Sizes>(
    model: &LawTable<N>,
    wall_model: &LawTable<W>,
    world: &World,
    sizes: &S,
    params: &DemParameters,
    state: &mut DemState,
    scratch: &mut Scratch,
    time_s: f64,
) -> Result<(), NumericalError> {
    let Some(nl) = state.neighbors.as_mut() else {
        let walls = wall_contacts(wall_model, world, params, state, scratch);
        count_walls::<W>(scratch, walls);
        return Ok(());
    };
    // One thread (or a list too short to share), and a list of every particle (always so after
    // the refresh): the walls in the same loop, so each particle's position, force and torque
    // are read once.
    let one_thread =
        rayon::current_num_threads() == 1 || nl.pairs.len() < params.parallel_from_pairs;
    let p = &state.particles;
    let fused = one_thread && nl.start.len() == p.len() + 1;
    let (image, dt) = (MinimumImage::new(&params.periods), params.dt_s);
    let (force, torque) = (&mut state.force, &mut state.torque);
    let mut worst: Option<(f64, usize)> = None;
    let limit = params.overlap_limit;
    let (mut pairs_evaluated, mut walls_evaluated) = (0u64, 0u64);
    if fused {
        // One thread: compute and sum each pair in one go, without a hand-off to the pool or a
        // buffer. Particle i's sums stay in locals over its block of pairs (i, j > i). Every
        // pair (h, i) with h < i comes before that block, so each particle receives the same
        // additions in the same order as in the two-pass version below: the bits are the same.
        let wall_pass = WallPass::new(wall_model, world, params, scratch, p.len());
        for i in 0..nl.start.len() - 1 {
            let bi = Body::of(p, i);
            let mi = sizes.material(p, i);
            let (mut fi, mut ti) = (force[i], torque[i]);
            for k in nl.start[i]..nl.start[i + 1] {
                let j = nl.pairs[k].j as usize;
                let s = sizes.pair(p, i, j);
                let law = model.get(mi, sizes.material(p, j));
                let out = pair_contact(law, &bi, p, j, &s, &image, dt, &mut nl.states[k]);
                note_overlap(&mut worst, out.overlap_ratio, k, limit);
                pairs_evaluated += u64::from(out.evaluated);
                if !out.active {
                    continue;
                }
                fi += out.force;
                force[j] -= out.force;
                // Torques about each centre, from the force at the contact point: (-r_i n) x f
                // and (r_j n) x (-f), both -r (n x f).
                ti -= out.n_cross_f * s.r_i;
                torque[j] -= out.n_cross_f * s.r_j;
            }
            // The walls last, as in the separate wall pass: every pair force on i is in.
            if W::PRESENT {
                let states = &mut state.wall_states[i];
                walls_evaluated += wall_pass.add(p, i, &bi.x, states, &mut fi, &mut ti);
            }
            force[i] = fi;
            torque[i] = ti;
        }
    } else {
        // Each pair into `pair_out` and each particle's walls into `wall_out` in parallel (one
        // hand-off to the pool a step), then summed on one thread: the pairs in pair order, then
        // each particle's walls in wall order, as the fused loop and the wall pass add them.
        let pair_out = &mut scratch.pair_out;
        pair_out.resize(nl.pairs.len(), PairOut::default());
        let wall_out = &mut scratch.wall_out;
        wall_out.resize_with(p.len(), Vec::new);
        let near = (&scratch.wall_near_start[..], &scratch.wall_near[..]);
        let wall_pass = WallPass::with_near(wall_model, world, params, near, p.len());
        let wall_states = &mut state.wall_states;
        let pairs = || {
            nl.pairs
                .par_iter()
                .zip(nl.states.par_iter_mut())
                .zip(pair_out.par_iter_mut())
                .with_min_len(512)
                .for_each(|((pair, state), out)| {
                    let (i, j) = (pair.i as usize, pair.j as usize);
                    let s = sizes.pair(p, i, j);
                    let law = model.get(sizes.material(p, i), sizes.material(p, j));
                    *out = pair_contact(law, &Body::of(p, i), p, j, &s, &image, dt, state);
                })
        };
        let walls = || -> u64 {
            if !W::PRESENT {
                return 0;
            }
            wall_states
                .par_iter_mut()
                .zip(wall_out.par_iter_mut())
                .enumerate()
                .with_min_len(256)
                .map(|(i, (states, out))| {
                    out.clear();
                    wall_pass.each(p, i, &p.position[i], states, |f, t| out.push((f, t)))
                })
                .sum()
        };
        walls_evaluated = rayon::join(pairs, walls).1;
        for (k, (pair, out)) in nl.pairs.iter().zip(pair_out.iter()).enumerate() {
            note_overlap(&mut worst, out.overlap_ratio, k, limit);
            pairs_evaluated += u64::from(out.evaluated);
            if !out.active {
                continue;
            }
            let (i, j) = (pair.i as usize, pair.j as usize);
            let s = sizes.pair(p, i, j);
            force[i] += out.force;
            force[j] -= out.force;
            torque[i] -= out.n_cross_f * s.r_i;
            torque[j] -= out.n_cross_f * s.r_j;
        }
        if W::PRESENT {
            for (i, out) in scratch.wall_out.iter().enumerate() {
                for (f, t) in out {
                    force[i] += f;
                    torque[i] += t;
                }
            }
        }
    }
    let overlap = worst.map(|(ratio, k)| {
        let pair = nl.pairs[k];
        NumericalError::Overlap {
            a: p.id[pair.i as usize],
            b: p.id[pair.j as usize],
            percent: 100.0 * ratio,
            limit: 100.0 * limit,
            time_s,
        }
    });
    let counters = &mut scratch.cost.counters;
    counters.pair_contact_evaluations += pairs_evaluated;
    if N::COHESIVE {
        counters.cohesion_evaluations += pairs_evaluated;
    }
    if W::PRESENT {
        counters.wall_contact_evaluations += walls_evaluated;
        if W::COHESIVE {
            counters.cohesion_evaluations += walls_evaluated;
        }
    }
    scratch.cost.split(match W::PRESENT {
        true => DemPhase::ContactsAndWalls,
        false => DemPhase::Contacts,
    });
    overlap.map_or(Ok(()), Err)
}

/// Counts the wall contacts of a wall pass of their own and ends its phase.
fn count_walls<W: WallModel>(scratch: &mut Scratch, evaluated: u64) {
    if !W::PRESENT {
        return;
    }
    let counters = &mut scratch.cost.counters;
    counters.wall_contact_evaluations += evaluated;
    if W::COHESIVE {
        counters.cohesion_evaluations += evaluated;
    }
    scratch.cost.split(DemPhase::Walls);
}

/// The contact of particle `bi` with slot `j`: a pure function of the state and the pair's
/// history, which it updates. Pairs apart (and not attached) read only j's position and leave
/// the history alone unless there is one to drop.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the hot loop's values, nothing to build per pair
fn pair_contact<M: ContactModel>(
    model: &M,
    bi: &Body,
    p: &ParticleSet,
    j: usize,
    s: &PairSizes,
    image: &MinimumImage,
    dt: f64,
    state: &mut ContactState,
) -> PairOut {
    let mut d = bi.x - p.position[j];
    image.apply(&mut d);
    let dist = d.norm();
    let overlap = s.r_i + s.r_j - dist;
    if overlap < 0.0 && !state.attached {
        if *state != ContactState::default() {
            *state = ContactState::default();
        }
        return PairOut::default();
    }
    let nrm = d * (1.0 / dist);
    let (vj, wj) = (p.velocity[j], p.omega[j]);
    // Contact-point velocities: v + w x (-r n) for i, v + w x (r n) for j.
    let ci = bi.w.cross(&nrm);
    let cj = wj.cross(&nrm);
    let geometry = PairGeometry {
        overlap_m: overlap,
        normal: nrm,
        rel_velocity_m_s: bi.v - ci * s.r_i - vj - cj * s.r_j,
        r_star_m: s.r_star,
        m_star_kg: s.m_star,
    };
    let overlap_ratio = overlap * s.inv_min_r;
    match model.force(&geometry, state, dt) {
        Some(ContactForce { force_n: f, .. }) => PairOut {
            active: true,
            evaluated: true,
            force: f,
            n_cross_f: nrm.cross(&f),
            overlap_ratio,
        },
        None => {
            *state = ContactState::default();
            PairOut {
                evaluated: true,
                overlap_ratio,
                ..PairOut::default()
            }
        }
    }
}

/// Keeps the pair with the largest overlap ratio above the limit.
#[inline(always)]
fn note_overlap(worst: &mut Option<(f64, usize)>, ratio: f64, k: usize, limit: f64) {
    if ratio > limit && worst.is_none_or(|(w, _)| ratio > w) {
        *worst = Some((ratio, k));
    }
}
