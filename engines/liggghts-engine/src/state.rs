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

    /// Overlapping pairs (nearest periodic image), for the outputs only: all pairs are
    /// visited, which is instant for the few thousand particles this engine is used with.
    #[allow(clippy::needless_range_loop)] // k indexes three arrays at once
    pub fn contacts(&self, periods: &[Option<f64>; 3]) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for i in 0..self.len() {
            for j in i + 1..self.len() {
                let mut d2 = 0.0;
                for k in 0..3 {
                    let mut dk = self.position[i][k] - self.position[j][k];
                    if let Some(per) = periods[k] {
                        dk -= per * (dk / per).round();
                    }
                    d2 += dk * dk;
                }
                let reach = self.radius[i] + self.radius[j];
                if d2 < reach * reach {
                    out.push((i, j));
                }
            }
        }
        out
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
}
