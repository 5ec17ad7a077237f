//! `dem.insertion` and the open boundaries (`dem.outlet_x_m`, `dem.inlet_x_m`) on LIGGGHTS.
//!
//! # Insertion: the places `dem-solver` draws
//!
//! The particles are created from Rust (`create_atoms 1 single`) at the places `dem-solver`'s
//! insertion draws (dem-solver/src/simulation/insertion.rs; the generator and the draw are
//! both engines' `cfddem_scene::insertion_draw`): at the end of each interval
//! `rate_per_s * dt_fluid_s` more particles fall due, and each due particle takes the first of
//! up to 100 random places on the plane x = `plane_x_m` (y and z uniform over the domain, a
//! radius from its sides, from a SplitMix64 stream started at `dem.insertion.seed`) that
//! overlaps no particle (nearest image) and no wall; one that finds none waits for the next
//! interval. The same seed therefore gives the same stream of places, and while the particles
//! around the plane are where `dem-solver` has them (they are until the two engines' contacts
//! differ), the same particles. LIGGGHTS' own `fix insert/rate/region` and `fix insert/stream`
//! draw from their own generator (a seed, but not this stream) and insert during the run, so
//! their particles would differ from the first one on: hence the insertion from Rust.
//!
//! # Removal: parked atoms
//!
//! A particle past the outlet (x > `outlet_x_m`) or back upstream of the open inlet
//! (x < `inlet_x_m`) at the end of an interval is removed from the model as `dem-solver` removes
//! it: sent once more as a departure record (PROTOCOL.md 3.2), never again. LIGGGHTS'
//! `delete_atoms` would renumber the atoms (or leave gaps that `lammps_gather_atoms` refuses),
//! so the atom is parked instead: added to group `gone`, which is frozen (`fix freeze`, with
//! its velocity set to zero) and excluded from every pair (`neigh_modify exclude group gone
//! all`). Atom ids thus stay 1..N in creation order, protocol id = atom id - 1 for the initial
//! and the inserted particles alike, and an id is never reused. The LIGGGHTS box is widened
//! along x beyond the domain (`OPEN_SIDE_MARGIN_DIAMETERS`), so that a particle crossing the
//! outlet plane during an interval is still an atom at its end.

use cfddem_scene::insertion_draw::{insertion_candidate, SplitMix64, INSERTION_TRIES};
use cfddem_scene::{CylinderWall, PlaneWall, Scene};

/// Group of the parked atoms (removed from the model).
pub const GONE_GROUP: &str = "gone";
/// How far the LIGGGHTS box reaches beyond an open x side of the domain, in particle
/// diameters: a particle moves far less than this in one interval (0.02 m/s for 1e-5 s is
/// 1e-2 of a 20 um diameter).
pub const OPEN_SIDE_MARGIN_DIAMETERS: f64 = 10.0;
/// The insertion of a scene with `[dem.insertion]` and a `[domain]`.
#[derive(Debug, Clone)]
pub struct Insertion {
    plane_x_m: f64,
    rate_per_s: f64,
    /// Velocity of an inserted particle, m/s.
    pub velocity_m_s: [f64; 3],
    radius_m: f64,
    lo: [f64; 3],
    hi: [f64; 3],
    periods: [Option<f64>; 3],
    planes: Vec<PlaneWall>,
    cylinders: Vec<CylinderWall>,
    /// Particles due and not yet placed (fractional).
    due: f64,
    rng: SplitMix64,
}

impl Insertion {
    /// `None` without `[dem.insertion]` or without `[domain]` (where `dem-solver` inserts
    /// nothing either).
    pub fn from_scene(scene: &Scene) -> Option<Self> {
        let ins = scene.dem.insertion.as_ref()?;
        let dom = scene.domain.as_ref()?;
        Some(Self {
            plane_x_m: ins.plane_x_m,
            rate_per_s: ins.rate_per_s,
            velocity_m_s: scene.insertion_velocity_m_s().unwrap_or([0.0; 3]),
            radius_m: 0.5 * scene.particles.diameter_m,
            lo: dom.min_m,
            hi: dom.max_m,
            periods: dom.periods(),
            planes: scene.dem.planes.clone(),
            cylinders: scene.dem.cylinders.clone(),
            due: 0.0,
            rng: SplitMix64(ins.seed),
        })
    }

    /// The places of the particles due at the end of an interval of `interval_s`, in insertion
    /// order, given the live particles' `positions` (all of one radius); as `dem-solver`'s
    /// `insert`, each place also keeps clear of the ones placed before it.
    pub fn places(&mut self, interval_s: f64, positions: &[[f64; 3]]) -> Vec<[f64; 3]> {
        self.due += self.rate_per_s * interval_s;
        let r = self.radius_m;
        let (lo, hi) = (self.lo, self.hi);
        let mut placed: Vec<[f64; 3]> = Vec::new();
        while self.due >= 1.0 {
            let mut found = None;
            for _ in 0..INSERTION_TRIES {
                let x = insertion_candidate(&mut self.rng, self.plane_x_m, lo, hi, r);
                let free = positions
                    .iter()
                    .chain(&placed)
                    .all(|q| self.distance2(&x, q) >= (2.0 * r) * (2.0 * r))
                    && self.clear_of_walls(&x);
                if free {
                    found = Some(x);
                    break;
                }
            }
            let Some(x) = found else { break };
            self.due -= 1.0;
            placed.push(x);
        }
        placed
    }

    /// Squared distance by nearest image, m^2.
    fn distance2(&self, a: &[f64; 3], b: &[f64; 3]) -> f64 {
        let mut d2 = 0.0;
        for k in 0..3 {
            let mut dk = a[k] - b[k];
            if let Some(p) = self.periods[k] {
                dk -= p * (dk / p).round();
            }
            d2 += dk * dk;
        }
        d2
    }

    /// No overlap with a plane (signed distance from it at least r) or a z cylinder (nearest
    /// image of its axis), as `dem-solver`'s wall contact.
    fn clear_of_walls(&self, x: &[f64; 3]) -> bool {
        let r = self.radius_m;
        let planes = self.planes.iter().all(|w| {
            let n = w.normal;
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            let dist: f64 = (0..3).map(|k| n[k] / len * (x[k] - w.point_m[k])).sum();
            r - dist < 0.0
        });
        planes
            && self.cylinders.iter().all(|c| {
                let mut d = [x[0] - c.center_m[0], x[1] - c.center_m[1]];
                for k in 0..2 {
                    if let Some(p) = self.periods[k] {
                        d[k] -= p * (d[k] / p).round();
                    }
                }
                r + c.radius_m - (d[0] * d[0] + d[1] * d[1]).sqrt() < 0.0
            })
    }
}

/// Whether a particle at `x` (m) leaves the model at the end of an interval: past the outlet
/// (`dem.outlet_x_m`) or back upstream of the open inlet (`dem.inlet_x_m`), as `dem-solver`.
/// `Some(true)`: through the outlet.
pub fn leaves(x: &[f64; 3], outlet_x_m: Option<f64>, inlet_x_m: Option<f64>) -> Option<bool> {
    if outlet_x_m.is_some_and(|o| x[0] > o) {
        Some(true)
    } else if inlet_x_m.is_some_and(|i| x[0] < i) {
        Some(false)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_open_sides_take_what_crossed_them() {
        assert_eq!(
            leaves(&[3.8e-3, 0.0, 0.0], Some(3.74e-3), Some(0.0)),
            Some(true)
        );
        assert_eq!(
            leaves(&[-1e-6, 0.0, 0.0], Some(3.74e-3), Some(0.0)),
            Some(false)
        );
        assert_eq!(leaves(&[1e-3, 0.0, 0.0], Some(3.74e-3), Some(0.0)), None);
        assert_eq!(leaves(&[-1.0, 0.0, 0.0], Some(3.74e-3), None), None);
    }
}
