//! Verlet neighbour list with a skin, built from a cell list, rebuilt when a particle has moved
//! more than half the skin (or the particle set changed). Periodic axes use the minimum image:
//! the contact range must be below half of every period (checked at build).
//!
//! Each pair appears once (slot i < slot j). Its contact history is kept apart, in `states`
//! (same index), so that a pass over pairs out of contact reads only the slots; the history
//! survives rebuilds. The force pass takes the minimum image itself, so a particle may wrap around a
//! periodic boundary between rebuilds.

use crate::contact::ContactState;
use nalgebra::Vector3;
use std::collections::HashMap;

#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct NeighborPair {
    /// Slot of the first particle.
    pub i: u32,
    /// Slot of the second particle (> the first's).
    pub j: u32,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct NeighborList {
    /// Pairs of slot i are `pairs[start[i]..start[i + 1]]`.
    pub start: Vec<usize>,
    pub pairs: Vec<NeighborPair>,
    /// Contact history of `pairs[k]`, by the same index.
    pub states: Vec<ContactState>,
    /// Largest centre distance at which two particles can interact, m.
    range_m: f64,
    skin_m: f64,
    periods: [Option<f64>; 3],
    origin: [f64; 3],
    reference: Vec<Vector3<f64>>,
    /// Particle ids by slot at the last build.
    old_ids: Vec<u64>,
    dirty: bool,
    pub rebuilds: u64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NeighborError {
    #[error("the contact range plus skin ({reach:e} m) exceeds half the period along {axis} ({half:e} m); the domain is too thin for this particle size")]
    PeriodTooShort { axis: char, reach: f64, half: f64 },
}

impl NeighborList {
    /// `range_m`: largest interaction distance between centres (2 r_max + adhesive reach);
    /// `origin`: lower corner of the periodic box (only periodic axes use it).
    pub fn new(
        range_m: f64,
        skin_m: f64,
        periods: [Option<f64>; 3],
        origin: [f64; 3],
    ) -> Result<Self, NeighborError> {
        for (k, p) in periods.iter().enumerate() {
            if let Some(p) = p {
                if range_m + skin_m > 0.5 * p {
                    return Err(NeighborError::PeriodTooShort {
                        axis: ['x', 'y', 'z'][k],
                        reach: range_m + skin_m,
                        half: 0.5 * p,
                    });
                }
            }
        }
        Ok(Self {
            start: vec![0],
            pairs: Vec::new(),
            states: Vec::new(),
            range_m,
            skin_m,
            periods,
            origin,
            reference: Vec::new(),
            old_ids: Vec::new(),
            dirty: true,
            rebuilds: 0,
        })
    }

    /// The particle set changed (insertion, removal): rebuild before the next use.
    pub fn invalidate(&mut self) {
        self.dirty = true;
    }

    /// Rebuilds if needed; `ids` identify particles across rebuilds, so contact history follows
    /// the pair even when slots change.
    pub fn update(&mut self, positions: &[Vector3<f64>], ids: &[u64]) {
        if self.needs_rebuild(positions) {
            self.rebuild(positions, ids);
        }
    }

    /// Will the next `update` rebuild the list?
    pub fn needs_rebuild(&self, positions: &[Vector3<f64>]) -> bool {
        self.dirty || self.reference.len() != positions.len() || self.moved_too_far(positions)
    }

    /// The skin, m: a particle moves less than half of it between rebuilds.
    pub fn skin_m(&self) -> f64 {
        self.skin_m
    }

    /// Slots ordered by the cell of width range + skin they fall in (x-major, then y, z; ties
    /// by slot): storing particles in this order keeps neighbours close in memory.
    pub fn spatial_order(&self, positions: &[Vector3<f64>]) -> Vec<u32> {
        let cut = self.range_m + self.skin_m;
        let mut lo = [f64::INFINITY; 3];
        for x in positions {
            for k in 0..3 {
                lo[k] = lo[k].min(x[k]);
            }
        }
        let key = |x: &Vector3<f64>| -> [i64; 3] {
            core::array::from_fn(|k| ((x[k] - lo[k]) / cut).floor() as i64)
        };
        let mut order: Vec<u32> = (0..positions.len() as u32).collect();
        order.sort_by_key(|&i| (key(&positions[i as usize]), i));
        order
    }

    /// Will the list have to be rebuilt, for `n` particles of which some moved more than half
    /// the skin (`moved_too_far`, checked by the caller against `displacement_check`)?
    pub fn needs_rebuild_after(&self, n: usize, moved_too_far: bool) -> bool {
        self.dirty || self.reference.len() != n || moved_too_far
    }

    /// The positions at the last build, and the square of half the skin, m^2: a particle
    /// farther than that from its reference may have a neighbour the list misses. For a caller
    /// that checks each particle as it moves it, in the same pass.
    pub fn displacement_check(&self) -> (&[Vector3<f64>], f64) {
        (&self.reference, 0.25 * self.skin_m * self.skin_m)
    }

    fn moved_too_far(&self, positions: &[Vector3<f64>]) -> bool {
        let (_, limit2) = self.displacement_check();
        positions
            .iter()
            .zip(&self.reference)
            .any(|(x, r)| (x - r).norm_squared() > limit2)
    }

    /// Minimum-image shift to add to x_j so that it is the image nearest to x_i.
    #[inline]
    pub fn image_shift(&self, xi: &Vector3<f64>, xj: &Vector3<f64>) -> [f64; 3] {
        let mut s = [0.0; 3];
        for k in 0..3 {
            if let Some(p) = self.periods[k] {
                s[k] = -p * ((xj[k] - xi[k]) / p).round();
            }
        }
        s
    }

    /// Rebuilds the list now; `ids` carry the contact history across the rebuild.
    pub fn rebuild(&mut self, positions: &[Vector3<f64>], ids: &[u64]) {
        // Keep the history of every pair that has one, keyed by particle ids.
        let mut history: HashMap<(u64, u64), ContactState> = HashMap::new();
        let old_ids: Vec<u64> = self.old_ids.drain(..).collect();
        for (p, state) in self.pairs.iter().zip(&self.states) {
            if *state != ContactState::default() {
                let (a, b) = (old_ids[p.i as usize], old_ids[p.j as usize]);
                history.insert((a.min(b), a.max(b)), *state);
            }
        }
        let n = positions.len();
        let cut = self.range_m + self.skin_m;
        // Cell grid over the particles' bounding box (periodic axes: the whole period, with a
        // whole number of cells so that wrapping is exact).
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for x in positions {
            for k in 0..3 {
                lo[k] = lo[k].min(x[k]);
                hi[k] = hi[k].max(x[k]);
            }
        }
        let mut dims = [1usize; 3];
        let mut size = [cut; 3];
        for k in 0..3 {
            if let Some(p) = self.periods[k] {
                lo[k] = self.origin[k];
                dims[k] = ((p / cut).floor() as usize).max(1);
                size[k] = p / dims[k] as f64;
            } else if n > 0 {
                dims[k] = (((hi[k] - lo[k]) / cut).floor() as usize + 1).min(1 << 10);
                size[k] = ((hi[k] - lo[k]) / dims[k] as f64).max(cut);
            }
        }
        let cell_of = |x: &Vector3<f64>| -> [usize; 3] {
            core::array::from_fn(|k| {
                let c = ((x[k] - lo[k]) / size[k]).floor() as isize;
                if self.periods[k].is_some() {
                    c.rem_euclid(dims[k] as isize) as usize
                } else {
                    (c.max(0) as usize).min(dims[k] - 1)
                }
            })
        };
        let flat = |c: [usize; 3]| (c[0] * dims[1] + c[1]) * dims[2] + c[2];
        let ncells = dims[0] * dims[1] * dims[2];
        // Counting sort of slots by cell: deterministic order.
        let cells: Vec<usize> = positions.iter().map(|x| flat(cell_of(x))).collect();
        let mut cell_start = vec![0usize; ncells + 1];
        for &c in &cells {
            cell_start[c + 1] += 1;
        }
        for c in 0..ncells {
            cell_start[c + 1] += cell_start[c];
        }
        let mut fill = cell_start.clone();
        let mut sorted = vec![0u32; n];
        for (i, &c) in cells.iter().enumerate() {
            sorted[fill[c]] = i as u32;
            fill[c] += 1;
        }

        self.start.clear();
        self.pairs.clear();
        self.states.clear();
        self.start.push(0);
        let cut2 = cut * cut;
        let mut candidates: Vec<u32> = Vec::new();
        for i in 0..n {
            let xi = positions[i];
            let ci = cell_of(&xi);
            candidates.clear();
            for dx in -1isize..=1 {
                for dy in -1isize..=1 {
                    for dz in -1isize..=1 {
                        let mut c = [0usize; 3];
                        let mut valid = true;
                        for (k, d) in [dx, dy, dz].into_iter().enumerate() {
                            let v = ci[k] as isize + d;
                            if self.periods[k].is_some() {
                                c[k] = v.rem_euclid(dims[k] as isize) as usize;
                            } else if v < 0 || v >= dims[k] as isize {
                                valid = false;
                            } else {
                                c[k] = v as usize;
                            }
                        }
                        if valid {
                            let f = flat(c);
                            candidates.extend(
                                sorted[cell_start[f]..cell_start[f + 1]]
                                    .iter()
                                    .filter(|&&j| j as usize > i),
                            );
                        }
                    }
                }
            }
            // Few cells along a periodic axis visit a cell twice; each pair once, in slot order.
            candidates.sort_unstable();
            candidates.dedup();
            for &j in &candidates {
                let xj = positions[j as usize];
                let shift = self.image_shift(&xi, &xj);
                let d = [
                    xi[0] - xj[0] - shift[0],
                    xi[1] - xj[1] - shift[1],
                    xi[2] - xj[2] - shift[2],
                ];
                if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= cut2 {
                    let (a, b) = (ids[i], ids[j as usize]);
                    let state = history
                        .get(&(a.min(b), a.max(b)))
                        .copied()
                        .unwrap_or_default();
                    self.pairs.push(NeighborPair { i: i as u32, j });
                    self.states.push(state);
                }
            }
            self.start.push(self.pairs.len());
        }
        self.reference.clear();
        self.reference.extend_from_slice(positions);
        self.old_ids.extend_from_slice(ids);
        self.dirty = false;
        self.rebuilds += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over all pairs and images: the list must hold exactly the pairs within
    /// range + skin, each once.
    #[test]
    fn list_matches_brute_force_with_periodic_images() {
        let periods = [None, Some(1.2e-3), Some(0.05e-3)];
        let mut nl = NeighborList::new(21e-6, 2e-6, periods, [0.0; 3]).unwrap();
        let mut state = 12345u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let n = 400;
        let pos: Vec<Vector3<f64>> = (0..n)
            .map(|_| Vector3::new(rnd() * 3.7e-4, rnd() * 1.2e-3, rnd() * 0.05e-3))
            .collect();
        let ids: Vec<u64> = (0..n as u64).collect();
        nl.update(&pos, &ids);
        let mut listed = std::collections::BTreeSet::new();
        for i in 0..n {
            for p in &nl.pairs[nl.start[i]..nl.start[i + 1]] {
                assert!(listed.insert((i, p.j as usize)), "pair listed twice");
            }
        }
        let mut expected = std::collections::BTreeSet::new();
        for i in 0..n {
            for j in i + 1..n {
                let s = nl.image_shift(&pos[i], &pos[j]);
                let d2: f64 = (0..3).map(|k| (pos[i][k] - pos[j][k] - s[k]).powi(2)).sum();
                if d2 <= (23e-6f64).powi(2) {
                    expected.insert((i, j));
                }
            }
        }
        assert_eq!(listed, expected);
        assert!(!expected.is_empty());
    }

    #[test]
    fn history_follows_the_pair_across_a_rebuild_with_new_slots() {
        let mut nl = NeighborList::new(21e-6, 2e-6, [None; 3], [0.0; 3]).unwrap();
        let pos = vec![
            Vector3::zeros(),
            Vector3::new(19e-6, 0.0, 0.0),
            Vector3::new(1e-3, 0.0, 0.0),
        ];
        nl.update(&pos, &[10, 11, 12]);
        nl.states[0].attached = true;
        // Reorder slots (as removal and insertion do) and force a rebuild.
        nl.invalidate();
        nl.update(&[pos[2], pos[1], pos[0]], &[12, 11, 10]);
        let (p, _) = nl
            .pairs
            .iter()
            .zip(&nl.states)
            .find(|(_, s)| s.attached)
            .expect("history kept");
        assert_eq!(p.j, 2);
    }

    #[test]
    fn too_thin_a_period_is_refused() {
        let e = NeighborList::new(21e-6, 5e-6, [None, None, Some(40e-6)], [0.0; 3]).unwrap_err();
        assert!(e.to_string().contains("along z"), "{e}");
    }
}
