//! The random places of `[dem.insertion]`: one generator and one draw for every DEM engine,
//! so that the same seed gives the same particles in `dem-solver` and in the LIGGGHTS engine.
//! Whether a drawn place is free (no particle, no wall) each engine checks on its own data.

use serde::{Deserialize, Serialize};

/// SplitMix64 (Steele, Lea & Flood 2014): a tiny, well-studied generator; reproducible runs
/// need nothing more.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitMix64(pub u64);

/// SplitMix64's increment (the golden ratio's fraction, 2^64 / phi).
pub const SPLITMIX64_GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

impl SplitMix64 {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(SPLITMIX64_GAMMA);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// The next number, uniform in [0, 1) (53 bits).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Tries for a free place per inserted particle; one that finds none waits for the next
/// interval.
pub const INSERTION_TRIES: usize = 100;

/// The next candidate place of a particle of radius `r` (m) on the insertion plane
/// x = `plane_x_m`: y, then z, uniform over the domain `lo`..`hi` a radius from its sides.
pub fn insertion_candidate(
    rng: &mut SplitMix64,
    plane_x_m: f64,
    lo: [f64; 3],
    hi: [f64; 3],
    r: f64,
) -> [f64; 3] {
    let y = lo[1] + r + (hi[1] - lo[1] - 2.0 * r) * rng.unit();
    let z = lo[2] + r + (hi[2] - lo[2] - 2.0 * r) * rng.unit();
    [plane_x_m, y, z]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64 of state 0: its published first outputs (the reference implementation by
    /// Vigna, splitmix64.c), so the stream is the algorithm's and not ours.
    #[test]
    fn splitmix64_gives_the_published_stream() {
        let mut g = SplitMix64(0);
        assert_eq!(g.next_u64(), 0xe220_a839_7b1d_cdaf);
        assert_eq!(g.next_u64(), 0x6e78_9e6a_a1b9_65f4);
        assert_eq!(g.next_u64(), 0x06c4_5d18_8009_454f);
    }
}
