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
    /// Largest particle radius of the run, m.
    max_radius_m: f64,
    /// Largest centre distance at which two particles can interact, m: 2 `max_radius_m` plus
    /// the adhesive reach.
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
    /// `max_radius_m`: the largest particle radius the run can hold; `range_m`: largest
    /// interaction distance between centres (2 r_max + adhesive reach); `origin`: lower corner
    /// of the periodic box (only periodic axes use it).
    pub fn new(
        max_radius_m: f64,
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
            max_radius_m,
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
    pub fn update(&mut self, positions: &[Vector3<f64>], radii: &[f64], ids: &[u64]) {
        if self.needs_rebuild(positions) {
            self.rebuild(positions, radii, ids);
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

    /// The positions at the last build and half the skin: a particle farther than that from
    /// its reference may have a neighbour the list misses. For a caller that checks each
    /// particle as it moves it, in the same pass.
    pub fn displacement_check(&self) -> DisplacementCheck<'_> {
        DisplacementCheck {
            reference: &self.reference,
            limit2: 0.25 * self.skin_m * self.skin_m,
            periods: self.periods,
        }
    }

    fn moved_too_far(&self, positions: &[Vector3<f64>]) -> bool {
        let check = self.displacement_check();
        positions
            .iter()
            .enumerate()
            .any(|(i, x)| check.moved_too_far(i, x))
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
    ///
    /// Each pair is listed when its centres are within r_i + r_j + reach + skin (reach: the
    /// adhesive reach of the largest pair). With mixed sizes one cell list sized for the largest
    /// pair would make every small particle scan a cell neighbourhood holding (r_max /
    /// r_min)^3 small particles; instead the cells are sized for the smallest pair and the
    /// particles are sorted into size levels (radius within a factor 2 of each other, from the
    /// smallest). A particle searches its own level (partners of higher slot) and every lower
    /// level, each only as far as its largest radius reaches, so a pair is found once, from its
    /// larger particle, and the cost stays linear in the particle count for any size ratio
    /// (docs/DEM.md, "Size distributions"; docs/BENCHMARKS.md, "DEM"). One size is one level,
    /// searching the 27 cells around each particle, as a single cell list does.
    pub fn rebuild(&mut self, positions: &[Vector3<f64>], radii: &[f64], ids: &[u64]) {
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
        let r_min = radii.iter().copied().fold(f64::INFINITY, f64::min);
        // What every pair's distance has on top of its two radii, m.
        let extra = self.range_m - 2.0 * self.max_radius_m + self.skin_m;
        // Size levels: radius in [r_min 2^l, r_min 2^(l+1)).
        let level_of = |r: f64| -> usize { ((r / r_min).log2().floor().max(0.0) as usize).min(63) };
        let levels: Vec<u8> = radii.iter().map(|&r| level_of(r) as u8).collect();
        let n_levels = levels.iter().map(|&l| l as usize + 1).max().unwrap_or(1);
        let mut level_r_max = vec![0.0f64; n_levels];
        for (&l, &r) in levels.iter().zip(radii) {
            level_r_max[l as usize] = level_r_max[l as usize].max(r);
        }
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
        for k in 0..3 {
            if self.periods[k].is_some() {
                lo[k] = self.origin[k];
            }
        }
        // One grid per level, of cells as wide as the level's largest pair reaches (with one
        // size: the single cell list's 2 r + reach + skin).
        let grids: Vec<LevelGrid> = (0..n_levels)
            .map(|l| {
                let members = (0..n).filter(|&i| levels[i] as usize == l);
                let cut = 2.0 * level_r_max[l] + extra;
                LevelGrid::new(cut, &lo, &hi, &self.periods, positions, members)
            })
            .collect();

        // Every pair (a < b) within its reach, found from its larger particle.
        let mut found: Vec<(u32, u32)> = Vec::new();
        let mut candidates: Vec<u32> = Vec::new();
        let mut axis_cells: [Vec<usize>; 3] = Default::default();
        for i in 0..n {
            let (xi, ri, li) = (positions[i], radii[i], levels[i] as usize);
            candidates.clear();
            for (l, grid) in grids.iter().enumerate().take(li + 1) {
                if grid.sorted.is_empty() {
                    continue;
                }
                let ci = grid.cell_of(&xi, &lo, &self.periods);
                let reach = ri + level_r_max[l] + extra;
                for k in 0..3 {
                    let out = &mut axis_cells[k];
                    out.clear();
                    let m = (reach / grid.size[k]).ceil().max(1.0) as isize;
                    let d = grid.dims[k] as isize;
                    if self.periods[k].is_some() {
                        if 2 * m + 1 >= d {
                            out.extend(0..grid.dims[k]);
                        } else {
                            out.extend(
                                (-m..=m).map(|o| (ci[k] as isize + o).rem_euclid(d) as usize),
                            );
                        }
                    } else {
                        let a = (ci[k] as isize - m).max(0);
                        let b = (ci[k] as isize + m).min(d - 1);
                        out.extend((a..=b).map(|c| c as usize));
                    }
                }
                for &cx in &axis_cells[0] {
                    for &cy in &axis_cells[1] {
                        for &cz in &axis_cells[2] {
                            let in_cell = grid.cell([cx, cy, cz]);
                            if l == li {
                                candidates.extend(in_cell.iter().filter(|&&j| j as usize > i));
                            } else {
                                candidates.extend(in_cell);
                            }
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
                let cut_ij = ri + radii[j as usize] + extra;
                if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= cut_ij * cut_ij {
                    let i = i as u32;
                    found.push((i.min(j), i.max(j)));
                }
            }
        }
        // In slot order of the first particle, then of the second (one size: already so).
        if !found.is_sorted() {
            found.sort_unstable();
        }

        self.start.clear();
        self.pairs.clear();
        self.states.clear();
        self.start.push(0);
        let mut next = 0;
        for i in 0..n {
            while next < found.len() && found[next].0 as usize == i {
                let (a, b) = (ids[i], ids[found[next].1 as usize]);
                let state = history
                    .get(&(a.min(b), a.max(b)))
                    .copied()
                    .unwrap_or_default();
                self.pairs.push(NeighborPair {
                    i: i as u32,
                    j: found[next].1,
                });
                self.states.push(state);
                next += 1;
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

/// The cell list of one size level: its particles' slots sorted by cell (counting sort, in slot
/// order within a cell).
struct LevelGrid {
    dims: [usize; 3],
    /// Cell widths, m (at least the level's cut).
    size: [f64; 3],
    /// The slots of cell c are `sorted[cell_start[c]..cell_start[c + 1]]`.
    cell_start: Vec<usize>,
    sorted: Vec<u32>,
}

impl LevelGrid {
    fn new(
        cut: f64,
        lo: &[f64; 3],
        hi: &[f64; 3],
        periods: &[Option<f64>; 3],
        positions: &[Vector3<f64>],
        members: impl Iterator<Item = usize> + Clone,
    ) -> Self {
        let n = members.clone().count();
        let mut grid = Self {
            dims: [1; 3],
            size: [cut; 3],
            cell_start: Vec::new(),
            sorted: Vec::with_capacity(n),
        };
        if n == 0 {
            return grid;
        }
        // A dilute level in a large box: coarser cells, so that the grid stays within a few
        // cells per particle (memory, and the scan of empty cells; the pairs are the same).
        let count = |cut: f64| -> f64 {
            (0..3)
                .map(|k| match periods[k] {
                    Some(p) => (p / cut).floor().max(1.0),
                    None => ((hi[k] - lo[k]) / cut).floor().min(1023.0) + 1.0,
                })
                .product()
        };
        let mut cut = cut;
        let budget = (16 * n).max(1 << 12) as f64;
        while count(cut) > budget {
            cut *= 1.25;
        }
        for k in 0..3 {
            if let Some(p) = periods[k] {
                grid.dims[k] = ((p / cut).floor() as usize).max(1);
                grid.size[k] = p / grid.dims[k] as f64;
            } else {
                grid.dims[k] = (((hi[k] - lo[k]) / cut).floor() as usize + 1).min(1 << 10);
                grid.size[k] = ((hi[k] - lo[k]) / grid.dims[k] as f64).max(cut);
            }
        }
        let ncells = grid.dims.iter().product::<usize>();
        let cells: Vec<(usize, usize)> = members
            .map(|i| (i, grid.flat(grid.cell_of(&positions[i], lo, periods))))
            .collect();
        let mut cell_start = vec![0usize; ncells + 1];
        for &(_, c) in &cells {
            cell_start[c + 1] += 1;
        }
        for c in 0..ncells {
            cell_start[c + 1] += cell_start[c];
        }
        let mut fill = cell_start.clone();
        grid.sorted.resize(n, 0);
        for &(i, c) in &cells {
            grid.sorted[fill[c]] = i as u32;
            fill[c] += 1;
        }
        grid.cell_start = cell_start;
        grid
    }

    #[inline]
    fn cell_of(&self, x: &Vector3<f64>, lo: &[f64; 3], periods: &[Option<f64>; 3]) -> [usize; 3] {
        core::array::from_fn(|k| {
            let c = ((x[k] - lo[k]) / self.size[k]).floor() as isize;
            if periods[k].is_some() {
                c.rem_euclid(self.dims[k] as isize) as usize
            } else {
                (c.max(0) as usize).min(self.dims[k] - 1)
            }
        })
    }

    #[inline]
    fn flat(&self, c: [usize; 3]) -> usize {
        (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]
    }

    #[inline]
    fn cell(&self, c: [usize; 3]) -> &[u32] {
        let f = self.flat(c);
        &self.sorted[self.cell_start[f]..self.cell_start[f + 1]]
    }
}

/// What a drift checks each particle against ([`NeighborList::displacement_check`]).
pub struct DisplacementCheck<'a> {
    reference: &'a [Vector3<f64>],
    /// The square of half the skin, m^2.
    limit2: f64,
    periods: [Option<f64>; 3],
}

impl DisplacementCheck<'_> {
    /// Whether particle `i`, now at `x` (wrapped into the box), is farther than half the skin
    /// from where it was at the build. The distance is to the nearest image of that place: a
    /// particle that crossed a periodic side has not moved a box length (counting it so
    /// rebuilt the list at every crossing). A slot beyond the build's particles is not checked
    /// (the count of particles decides those rebuilds).
    #[inline(always)]
    pub fn moved_too_far(&self, i: usize, x: &Vector3<f64>) -> bool {
        let Some(r) = self.reference.get(i) else {
            return false;
        };
        let mut d = x - r;
        for k in 0..3 {
            if let Some(p) = self.periods[k] {
                if d[k] > 0.5 * p {
                    d[k] -= p;
                } else if d[k] < -0.5 * p {
                    d[k] += p;
                }
            }
        }
        d.norm_squared() > self.limit2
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
        let mut nl = NeighborList::new(10e-6, 21e-6, 2e-6, periods, [0.0; 3]).unwrap();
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
        nl.update(&pos, &[10e-6; 400], &ids);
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

    /// Sizes spanning a factor 12 (three size levels), with periodic axes: the list holds
    /// exactly the pairs within r_i + r_j + reach + skin, each once, in slot order, as a brute
    /// force over all pairs and images finds them.
    #[test]
    fn a_polydisperse_list_matches_brute_force() {
        let periods = [Some(0.3e-3), None, Some(0.1e-3)];
        let (r_max, reach, skin) = (12e-6, 0.5e-6, 1e-6);
        let mut nl =
            NeighborList::new(r_max, 2.0 * r_max + reach, skin, periods, [0.0; 3]).unwrap();
        let mut state = 977u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let n = 1500;
        let pos: Vec<Vector3<f64>> = (0..n)
            .map(|_| Vector3::new(rnd() * 0.3e-3, rnd() * 0.15e-3, rnd() * 0.1e-3))
            .collect();
        // Mostly small, some large: radius 1 um to 12 um, log-uniform.
        let radii: Vec<f64> = (0..n).map(|_| 1e-6 * 12f64.powf(rnd().powi(3))).collect();
        radii.iter().for_each(|r| assert!(*r <= r_max));
        let ids: Vec<u64> = (0..n as u64).collect();
        nl.update(&pos, &radii, &ids);
        let mut listed = Vec::new();
        for i in 0..n {
            for p in &nl.pairs[nl.start[i]..nl.start[i + 1]] {
                assert_eq!(p.i as usize, i);
                listed.push((i, p.j as usize));
            }
        }
        let mut expected = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let s = nl.image_shift(&pos[i], &pos[j]);
                let d2: f64 = (0..3).map(|k| (pos[i][k] - pos[j][k] - s[k]).powi(2)).sum();
                if d2 <= (radii[i] + radii[j] + reach + skin).powi(2) {
                    expected.push((i, j));
                }
            }
        }
        assert_eq!(listed, expected, "the same pairs in the same order");
        let big = (0..n).filter(|&i| radii[i] > 6e-6).count();
        assert!(big > 20 && expected.len() > 200, "{big} {}", expected.len());
    }

    #[test]
    fn crossing_a_periodic_side_is_a_small_move_not_a_box_length() {
        // Two particles, one just below the top of the periodic z (0.05 mm), that moves 0.5 um
        // up and is wrapped to just above the bottom: a quarter of the 2 um skin, no rebuild.
        // A move of 1.5 um (beyond half the skin) across the side still rebuilds.
        let (p, skin) = (0.05e-3, 2e-6);
        let periods = [None, None, Some(p)];
        let mut nl = NeighborList::new(10e-6, 21e-6, skin, periods, [0.0; 3]).unwrap();
        let top = p - 0.2e-6;
        let at = |z: f64| vec![Vector3::new(0.0, 0.0, z), Vector3::new(100e-6, 0.0, 20e-6)];
        let r = [10e-6; 2];
        nl.update(&at(top), &r, &[1, 2]);
        assert!(!nl.needs_rebuild(&at(top)));
        let wrapped = |dz: f64| (top + dz).rem_euclid(p);
        assert!(wrapped(0.5e-6) < 1e-6, "the move crosses the side");
        assert!(!nl.needs_rebuild(&at(wrapped(0.5e-6))));
        assert!(nl
            .displacement_check()
            .moved_too_far(0, &Vector3::new(0.0, 0.0, wrapped(1.5e-6))));
        // Downwards too: from just above the bottom to just below the top.
        let bottom = 0.2e-6;
        nl.invalidate();
        nl.update(&at(bottom), &r, &[1, 2]);
        assert!(!nl.needs_rebuild(&at((bottom - 0.5e-6).rem_euclid(p))));
        assert!(nl.needs_rebuild(&at((bottom - 1.5e-6).rem_euclid(p))));
    }

    #[test]
    fn history_follows_the_pair_across_a_rebuild_with_new_slots() {
        let mut nl = NeighborList::new(10e-6, 21e-6, 2e-6, [None; 3], [0.0; 3]).unwrap();
        let pos = vec![
            Vector3::zeros(),
            Vector3::new(19e-6, 0.0, 0.0),
            Vector3::new(1e-3, 0.0, 0.0),
        ];
        let r = [10e-6; 3];
        nl.update(&pos, &r, &[10, 11, 12]);
        nl.states[0].attached = true;
        // Reorder slots (as removal and insertion do) and force a rebuild.
        nl.invalidate();
        nl.update(&[pos[2], pos[1], pos[0]], &r, &[12, 11, 10]);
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
        let e =
            NeighborList::new(10e-6, 21e-6, 5e-6, [None, None, Some(40e-6)], [0.0; 3]).unwrap_err();
        assert!(e.to_string().contains("along z"), "{e}");
    }
}
