//! Particle insertion on the plane x = `dem.insertion.plane_x_m`, at the end of an interval.

use super::params::{DemParameters, InsertionParams};
use super::state::DemState;
use super::World;
use cfddem_scene::SizeDistribution;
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

pub use cfddem_scene::insertion_draw::SplitMix64;
use cfddem_scene::insertion_draw::{
    insertion_candidate, INSERTION_TRIES, SPLITMIX64_GAMMA as GAMMA,
};

/// Where the stream of the drawn diameters starts, from the seed: a stream apart from the
/// placement's (which starts at the seed itself), so that sizes and places are independent.
const SIZE_STREAM: u64 = 0xd1b5_4a32_d192_ed03;

/// The diameter of the particle of id `id` under `dem.insertion.size_distribution`, m: the
/// distribution's quantile of the id-th number of a SplitMix64 stream that the seed starts. A
/// pure function of (seed, id): the same on any thread count, after a restart from a
/// checkpoint, and for a particle that waits an interval for a free place.
pub fn drawn_diameter_m(sizes: &SizeDistribution, seed: u64, id: u64) -> f64 {
    let start = SplitMix64(seed ^ SIZE_STREAM).next_u64();
    let mut at = SplitMix64(start.wrapping_add(id.wrapping_mul(GAMMA)));
    sizes.quantile_m(at.unit())
}

/// Inserts the particles due this interval at random, non-overlapping places on the insertion
/// plane, each of its own diameter ([`drawn_diameter_m`], or `particles.diameter_m`); a particle that finds no free place in 100 tries waits for the next interval.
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
        seed,
    } = *spec;
    let first_new = state.particles.len();
    ins.due += rate_per_s * params.interval_s;
    let periods = params.periods;
    while ins.due >= 1.0 {
        // This particle's own size: its place keeps its own diameter clear of the others'.
        let r = match &world.insertion_sizes {
            Some(sizes) => 0.5 * drawn_diameter_m(sizes, seed, ins.next_id),
            None => params.radius_m,
        };
        let mut placed = None;
        for _ in 0..INSERTION_TRIES {
            let x = Vector3::from(insertion_candidate(&mut ins.rng, plane_x_m, lo, hi, r));
            let p = &state.particles;
            let free = p.position.iter().zip(&p.radius).all(|(q, rq)| {
                let mut d2 = 0.0;
                for k in 0..3 {
                    let mut dk = x[k] - q[k];
                    if let Some(p) = periods[k] {
                        dk -= p * (dk / p).round();
                    }
                    d2 += dk * dk;
                }
                d2 >= (r + rq) * (r + rq)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulation::DemSimulation;
    use cfddem_scene::Scene;
    use std::path::Path;

    const LOG_NORMAL: SizeDistribution = SizeDistribution::LogNormal {
        median_m: 20e-6,
        geometric_std: 1.4,
        min_m: 8e-6,
        max_m: 60e-6,
    };

    /// Kolmogorov-Smirnov: n = 20000 diameters drawn for ids 0..n against the truncated
    /// log-normal's analytic CDF. The statistic D = sup |F_n - F| must stay below the
    /// 1 % critical value 1.628 / sqrt(n) (Kolmogorov's limit distribution; Massey 1951,
    /// Table 1): a draw that followed another distribution fails it.
    #[test]
    fn drawn_diameters_follow_the_log_normal() {
        let n = 20_000;
        let ks = |seed: u64, sizes: &SizeDistribution, against: &SizeDistribution| -> f64 {
            let mut d: Vec<f64> = (0..n)
                .map(|id| drawn_diameter_m(sizes, seed, id as u64))
                .collect();
            d.sort_by(f64::total_cmp);
            d.iter()
                .enumerate()
                .map(|(k, &x)| {
                    let f = against.cdf(x);
                    (f - k as f64 / n as f64).max((k + 1) as f64 / n as f64 - f)
                })
                .fold(0.0, f64::max)
        };
        let critical = 1.628 / (n as f64).sqrt();
        for seed in [0, 7, 123_456_789] {
            let d = ks(seed, &LOG_NORMAL, &LOG_NORMAL);
            assert!(d < critical, "seed {seed}: D = {d} >= {critical}");
        }
        // The test can fail: a geometric std 10 % off is seen.
        let other = SizeDistribution::LogNormal {
            median_m: 20e-6,
            geometric_std: 1.54,
            min_m: 8e-6,
            max_m: 60e-6,
        };
        let d = ks(7, &other, &LOG_NORMAL);
        assert!(d > critical, "D = {d}");
    }

    /// Chi-square: n = 20000 draws of a discrete distribution over three sizes; the statistic
    /// sum (O - E)^2 / E has 2 degrees of freedom, whose 1 % critical value is 9.210.
    #[test]
    fn drawn_diameters_follow_the_discrete_fractions() {
        let sizes = SizeDistribution::Discrete {
            diameters_m: vec![5e-6, 20e-6, 50e-6],
            number_fractions: vec![0.2, 0.5, 0.3],
        };
        let n = 20_000u64;
        let mut counts = [0u64; 3];
        for id in 0..n {
            let d = drawn_diameter_m(&sizes, 42, id);
            let k = [5e-6, 20e-6, 50e-6].iter().position(|&x| x == d).unwrap();
            counts[k] += 1;
        }
        let chi2: f64 = counts
            .iter()
            .zip([0.2, 0.5, 0.3])
            .map(|(&o, f)| {
                let e = f * n as f64;
                (o as f64 - e).powi(2) / e
            })
            .sum();
        assert!(chi2 < 9.210, "{counts:?}: chi2 = {chi2}");
    }

    /// The seed decides the draw: the same seed gives the same diameters, another seed others,
    /// and the sizes are not the placement's numbers (another stream).
    #[test]
    fn the_seed_decides_the_draw() {
        let a: Vec<f64> = (0..50)
            .map(|id| drawn_diameter_m(&LOG_NORMAL, 3, id))
            .collect();
        let b: Vec<f64> = (0..50)
            .map(|id| drawn_diameter_m(&LOG_NORMAL, 3, id))
            .collect();
        let c: Vec<f64> = (0..50)
            .map(|id| drawn_diameter_m(&LOG_NORMAL, 4, id))
            .collect();
        assert_eq!(a, b);
        assert!(a.iter().zip(&c).all(|(x, y)| x != y));
        let mut placement = SplitMix64(3);
        let u: Vec<f64> = (0..50).map(|_| placement.unit()).collect();
        let q: Vec<f64> = u.iter().map(|&u| LOG_NORMAL.quantile_m(u)).collect();
        assert!(a.iter().zip(&q).all(|(x, y)| x != y));
    }

    fn scene(sizes: &str, dt_dem_s: f64) -> Scene {
        let text = format!(
            "[run]\nname = \"sizes\"\nend_time_s = 1e-3\ngravity_m_s2 = [0.0, 0.0, 0.0]\n\
             [coupling]\ndt_fluid_s = 1e-5\ndt_dem_s = {dt_dem_s:e}\nsubsteps = {}\n\
             [fluid]\ndensity_kg_m3 = 998.2\nviscosity_pa_s = 0.001\n\
             flow = {{ kind = \"uniform\", velocity_m_s = [0.0, 0.0, 0.0] }}\n\
             [particles]\ndiameter_m = 50e-6\ndensity_kg_m3 = 2600\ncapacity = 400\n\
             [domain]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [1e-3, 0.6e-3, 0.6e-3]\n\
             [dem.material]\nshear_modulus_pa = 1e7\npoisson_ratio = 0.25\nrestitution = 0.55\nfriction = 0.8\n\
             [dem.insertion]\nplane_x_m = 0.2e-3\nrate_per_s = 1e7\nvelocity_m_s = [0.0, 0.0, 0.0]\nseed = 9\n{sizes}",
            (1e-5 / dt_dem_s).round() as u64
        );
        Scene::parse(&text, Path::new("sizes.toml")).unwrap()
    }

    const TWO_SIZES: &str = "size_distribution = { kind = \"discrete\", diameters_m = [5e-6, 50e-6], number_fractions = [0.7, 0.3] }\n";

    /// Inserted particles take the drawn diameters (a factor 10 apart), each placed clear of
    /// the others by its own radius, with the mass of its own volume; the Rayleigh time step
    /// is the smallest particle's: dt = 1e-6 s is 72 % of the 50 um particle's (radius 25 um:
    /// 0.0552 s/m x r, from the 181.1 % at 10 um of simulation/tests.rs) but 724 % of the 5 um
    /// one's, and is refused.
    #[test]
    fn inserted_particles_have_their_own_sizes_and_the_smallest_sets_the_step() {
        let mono = scene("", 1e-6);
        assert!(DemSimulation::from_scene(&mono).is_ok());
        let err = DemSimulation::from_scene(&scene(TWO_SIZES, 1e-6))
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("724.") && err.contains("Rayleigh"), "{err}");

        let s = scene(TWO_SIZES, 1e-8);
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        sim.advance_interval(0).unwrap();
        let p = &sim.state.particles;
        assert!(p.len() > 80, "{} inserted", p.len());
        let sizes = s.dem.insertion.as_ref().unwrap().size_distribution.clone();
        for i in 0..p.len() {
            let d = drawn_diameter_m(sizes.as_ref().unwrap(), 9, p.id[i]);
            assert_eq!(2.0 * p.radius[i], d);
            let volume = crate::particles::sphere_volume(p.radius[i]);
            assert!((p.mass[i] / (2600.0 * volume) - 1.0).abs() < 1e-15);
            for j in 0..i {
                let gap = (p.position[i] - p.position[j]).norm() - p.radius[i] - p.radius[j];
                assert!(gap >= 0.0, "{i} {j}: {gap}");
            }
        }
        let small = p.radius.iter().filter(|&&r| r == 2.5e-6).count();
        assert!(small > 0 && small < p.len());
    }
}
