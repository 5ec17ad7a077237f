//! The particle state read back from LIGGGHTS after each interval, in protocol-id order.

use crate::ffi::Liggghts;
use cfddem_scene::CylinderWall;

/// The live particles in atom-id order; particle `i` has protocol id `id[i]` = LIGGGHTS atom
/// id `id[i] + 1` (atoms removed through an open side are parked, never deleted, so ids stay
/// 1..N: `crate::insertion`).
#[derive(Debug, Clone, Default)]
pub struct ParticleArrays {
    pub id: Vec<u64>,
    /// Centre position, m (wrapped into the periodic box, as dem-solver's).
    pub position: Vec<[f64; 3]>,
    /// Velocity, m/s.
    pub velocity: Vec<[f64; 3]>,
    /// Angular velocity, rad/s.
    pub omega: Vec<[f64; 3]>,
    /// Radius, m.
    pub radius: Vec<f64>,
    /// Mass, kg.
    pub mass: Vec<f64>,
    /// Momentum received from the fluid during the interval that just ended, N s.
    pub momentum_from_fluid: Vec<[f64; 3]>,
}

impl ParticleArrays {
    /// Reads every atom from LIGGGHTS (ordered by atom id) but those that `gone` marks
    /// (indexed by protocol id; shorter than the atom count: the rest are live), keeping
    /// `momentum_from_fluid` of the particles read before and zero for new ones.
    pub fn read(&mut self, lmp: &Liggghts, gone: &[bool]) {
        let n = lmp.natoms();
        if n == 0 {
            // Nothing to gather (LIGGGHTS refuses a gather of no atoms).
            *self = Self::default();
            return;
        }
        let x = lmp.gather("x", 3);
        let v = lmp.gather("v", 3);
        let w = lmp.gather("omega", 3);
        let radius = lmp.gather("radius", 1);
        let mass = lmp.gather("rmass", 1);
        let live: Vec<usize> = (0..n)
            .filter(|&i| !gone.get(i).copied().unwrap_or(false))
            .collect();
        let row = |a: &[f64], i: usize| [a[3 * i], a[3 * i + 1], a[3 * i + 2]];
        let before: std::collections::HashMap<u64, [f64; 3]> = self
            .id
            .iter()
            .copied()
            .zip(self.momentum_from_fluid.iter().copied())
            .collect();
        self.id = live.iter().map(|&i| i as u64).collect();
        self.position = live.iter().map(|&i| row(&x, i)).collect();
        self.velocity = live.iter().map(|&i| row(&v, i)).collect();
        self.omega = live.iter().map(|&i| row(&w, i)).collect();
        self.radius = live.iter().map(|&i| radius[i]).collect();
        self.mass = live.iter().map(|&i| mass[i]).collect();
        self.momentum_from_fluid = self
            .id
            .iter()
            .map(|id| before.get(id).copied().unwrap_or([0.0; 3]))
            .collect();
    }

    /// Removes particle `i` (not its atom), returning its protocol id.
    pub fn remove(&mut self, i: usize) -> u64 {
        self.position.remove(i);
        self.velocity.remove(i);
        self.omega.remove(i);
        self.radius.remove(i);
        self.mass.remove(i);
        self.momentum_from_fluid.remove(i);
        self.id.remove(i)
    }

    pub fn len(&self) -> usize {
        self.id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Total kinetic energy of translation, J (dem-solver's `kinetic_energy`).
    pub fn kinetic_energy(&self) -> f64 {
        self.mass
            .iter()
            .zip(&self.velocity)
            .map(|(m, v)| 0.5 * m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
            .sum()
    }

    /// Total linear momentum, kg m/s.
    pub fn momentum(&self) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (m, v) in self.mass.iter().zip(&self.velocity) {
            for k in 0..3 {
                p[k] += m * v[k];
            }
        }
        p
    }

    /// Overlapping pairs `(i, j)`, `i < j`, in order (nearest periodic image), for the outputs
    /// only. The particles are sorted into cells of the largest diameter, so that only pairs
    /// in neighbouring cells are measured (1e5 particles of the grain box, cases/scale/, in
    /// some tens of ms: all pairs would be 5e9).
    pub fn contacts(&self, periods: &[Option<f64>; 3]) -> Vec<(usize, usize)> {
        let n = self.len();
        let largest = self.radius.iter().copied().fold(0.0, f64::max);
        if n < 2 || largest <= 0.0 || !largest.is_finite() {
            return Vec::new();
        }
        let cell = 2.0 * largest;
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for x in &self.position {
            for k in 0..3 {
                lo[k] = lo[k].min(x[k]);
                hi[k] = hi[k].max(x[k]);
            }
        }
        // Cells per axis, and their width: a whole number of cells per period along a
        // periodic axis (none narrower than the largest diameter), so that the cells wrap.
        let mut count = [1i64; 3];
        let mut width = [cell; 3];
        for k in 0..3 {
            match periods[k] {
                Some(per) if per > 0.0 => {
                    count[k] = ((per / cell).floor() as i64).max(1);
                    width[k] = per / count[k] as f64;
                }
                _ => count[k] = ((hi[k] - lo[k]) / cell).floor() as i64 + 1,
            }
        }
        let index = |x: &[f64; 3]| -> [i64; 3] {
            core::array::from_fn(|k| {
                let i = ((x[k] - lo[k]) / width[k]).floor() as i64;
                if periods[k].is_some() {
                    i.rem_euclid(count[k])
                } else {
                    i.clamp(0, count[k] - 1)
                }
            })
        };
        let mut cells: std::collections::HashMap<[i64; 3], Vec<usize>> =
            std::collections::HashMap::new();
        for (i, x) in self.position.iter().enumerate() {
            cells.entry(index(x)).or_default().push(i);
        }
        // The neighbouring cells' index along axis k of cell c: each once (fewer than three
        // cells along a periodic axis are all neighbours).
        let around = |k: usize, c: i64| -> Vec<i64> {
            let mut v: Vec<i64> = (-1..=1)
                .map(|d| c + d)
                .filter_map(|j| {
                    if periods[k].is_some() {
                        Some(j.rem_euclid(count[k]))
                    } else {
                        (0..count[k]).contains(&j).then_some(j)
                    }
                })
                .collect();
            v.sort_unstable();
            v.dedup();
            v
        };
        let mut out = Vec::new();
        for i in 0..n {
            let c = index(&self.position[i]);
            for a in around(0, c[0]) {
                for b in around(1, c[1]) {
                    for z in around(2, c[2]) {
                        for &j in cells.get(&[a, b, z]).into_iter().flatten() {
                            if j > i && self.touching(i, j, periods) {
                                out.push((i, j));
                            }
                        }
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }

    /// Whether particles `i` and `j` overlap (nearest periodic image).
    fn touching(&self, i: usize, j: usize, periods: &[Option<f64>; 3]) -> bool {
        let mut d2 = 0.0;
        for k in 0..3 {
            let mut dk = self.position[i][k] - self.position[j][k];
            if let Some(per) = periods[k] {
                dk -= per * (dk / per).round();
            }
            d2 += dk * dk;
        }
        let reach = self.radius[i] + self.radius[j];
        d2 < reach * reach
    }

    /// Particles touching a soil-grain cylinder (nearest image of its axis), as dem-solver's
    /// `deposited`.
    pub fn deposited(&self, cylinders: &[CylinderWall], periods: &[Option<f64>; 3]) -> usize {
        (0..self.len())
            .filter(|&i| {
                cylinders.iter().any(|c| {
                    let mut d2 = 0.0;
                    for k in 0..2 {
                        let mut dk = self.position[i][k] - c.center_m[k];
                        if let Some(per) = periods[k] {
                            dk -= per * (dk / per).round();
                        }
                        d2 += dk * dk;
                    }
                    d2.sqrt() < c.radius_m + self.radius[i]
                })
            })
            .count()
    }

    /// The first particle with a non-finite position or velocity.
    pub fn first_non_finite(&self) -> Option<(u64, &'static str)> {
        (0..self.len()).find_map(|i| {
            if !self.position[i].iter().all(|v| v.is_finite()) {
                Some((self.id[i], "position"))
            } else if !self.velocity[i].iter().all(|v| v.is_finite()) {
                Some((self.id[i], "velocity"))
            } else {
                None
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contacts_use_the_nearest_periodic_image() {
        let p = ParticleArrays {
            id: vec![0, 1, 2],
            position: vec![[0.05, 0.0, 0.0], [0.95, 0.0, 0.0], [0.5, 0.0, 0.0]],
            velocity: vec![[0.0; 3]; 3],
            omega: vec![[0.0; 3]; 3],
            radius: vec![0.06; 3],
            mass: vec![1.0; 3],
            momentum_from_fluid: vec![[0.0; 3]; 3],
        };
        assert_eq!(p.contacts(&[Some(1.0), None, None]), vec![(0, 1)]);
        assert!(p.contacts(&[None; 3]).is_empty());
    }

    /// The cells find every pair that measuring all pairs finds, and no other: dense random
    /// particles of two sizes, periodic along some axes (one of them narrower than three
    /// cells), free along the others.
    #[test]
    fn the_cells_find_the_pairs_all_pairs_find() {
        // A fixed-seed SplitMix64 stream, in [0, 1).
        let mut state = 0x5eed_u64;
        let mut uniform = move || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            (z ^ (z >> 31)) as f64 / u64::MAX as f64
        };
        let box_m = [1.0, 0.25, 0.6];
        let n = 800;
        let position: Vec<[f64; 3]> = (0..n)
            .map(|_| core::array::from_fn(|k| box_m[k] * uniform()))
            .collect();
        let radius: Vec<f64> = (0..n)
            .map(|i| if i % 3 == 0 { 0.05 } else { 0.03 })
            .collect();
        let p = ParticleArrays {
            id: (0..n as u64).collect(),
            position,
            velocity: vec![[0.0; 3]; n],
            omega: vec![[0.0; 3]; n],
            radius,
            mass: vec![1.0; n],
            momentum_from_fluid: vec![[0.0; 3]; n],
        };
        for periods in [
            [Some(1.0), Some(0.25), None],
            [None, None, Some(0.6)],
            [None; 3],
            [Some(1.0), Some(0.25), Some(0.6)],
        ] {
            let mut all = Vec::new();
            for i in 0..n {
                for j in i + 1..n {
                    if p.touching(i, j, &periods) {
                        all.push((i, j));
                    }
                }
            }
            assert!(all.len() > 200, "{periods:?}: too few pairs to test");
            assert_eq!(p.contacts(&periods), all, "{periods:?}");
        }
    }
}
