//! What the paper's words about the soil pack need measured, from the scene's geometry and the
//! particles: the mass in the pack, the occupancy of the pore throats, and the effluent and
//! inlet-loss rates. The thresholds are below; the criteria built on them are in the paper report (`tools/src/paper.rs`); this module
//! only measures. (Immobile particles need a per-particle history: `simulation::attachment`.)
//!
//! The pack is the stretch of x covered by the grain columns, from min(cx - r) to max(cx + r)
//! over `dem.cylinders`. A throat is the gap between two neighbouring grains of the lattice:
//! two cylinders (or a cylinder and a periodic image of another, or of itself) whose centre
//! distance is below [`THROAT_NEIGHBOUR_FACTOR`] times the smallest centre
//! distance. Its region is the gap segment on the line between the two centres, from one
//! surface to the other, widened to one particle diameter across (half a diameter on each
//! side of the line), over the slab's whole thickness in z.

use crate::particles::sphere_volume;
use cfddem_scene::{CylinderWall, Scene};

/// Throats: two grains are neighbours when their centre distance is below this factor times
/// the smallest centre distance of the lattice. In the hexagonal reading of the paper's
/// lattice every neighbour is at 0.6 mm and the next ones at 1.04 mm (sqrt(3) x 0.6 mm); in the
/// staggered one (cases/paper) they are at 0.6 and 0.671 mm and the next at 1.2 mm; 1.5 x 0.6
/// = 0.9 mm lies between in both.
pub const THROAT_NEIGHBOUR_FACTOR: f64 = 1.5;
/// A throat is blocked when the particle volume in its region exceeds this fraction of the
/// region's open volume. The region is one particle diameter wide, so one layer of particles
/// that covers the throat's whole cross-section (square packing of spheres in the slab of the
/// region) fills pi/6 = 0.52 of it: 0.3 means more than half of the throat's flow area is
/// covered by particles (0.3 / 0.52 = 57 %). In the 0.1 mm throats of the hexagonal lattice in
/// the 0.05 mm slab that is 8 particles of 20 um or more (7 give 0.29), in the staggered
/// lattice's 61 um ones 5 (4 give 0.27).
pub const THROAT_BLOCKED_OCCUPANCY: f64 = 0.3;
/// Immobile: slower than this fraction of the fluid speed sampled at the particle.
pub const IMMOBILE_SPEED_FRACTION: f64 = 0.01;
/// Immobile: in contact and slow for more than this long without a break, s.
pub const IMMOBILE_HOLD_S: f64 = 0.01;

/// The stretch of x the grain columns cover, m: (min(cx - r), max(cx + r)); `None` without
/// cylinders.
pub fn pack_x_range(cylinders: &[CylinderWall]) -> Option<(f64, f64)> {
    let lo = cylinders.iter().map(|c| c.center_m[0] - c.radius_m);
    let hi = cylinders.iter().map(|c| c.center_m[0] + c.radius_m);
    (!cylinders.is_empty()).then(|| {
        (
            lo.fold(f64::INFINITY, f64::min),
            hi.fold(f64::NEG_INFINITY, f64::max),
        )
    })
}

/// Mass of the particles whose centre lies in the pack (`range`, ends included), kg; 0 without
/// a pack.
pub fn mass_in_pack(
    range: Option<(f64, f64)>,
    x_m: impl Iterator<Item = f64>,
    mass_kg: &[f64],
) -> f64 {
    let Some((lo, hi)) = range else { return 0.0 };
    x_m.zip(mass_kg)
        .filter(|(x, _)| (lo..=hi).contains(x))
        .map(|(_, m)| m)
        .sum()
}

/// One pore throat: the gap between two grains (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Throat {
    /// The two cylinders, as indices into `dem.cylinders` (equal for a cylinder and its own
    /// periodic image).
    pub cylinders: (usize, usize),
    /// The periodic shift of the second cylinder's image (x, y), m.
    pub image_shift_m: [f64; 2],
    /// Midpoint of the gap segment (x, y), m.
    pub mid_m: [f64; 2],
    /// Unit vector along the gap, from the first centre towards the second's image.
    pub axis: [f64; 2],
    /// Width of the gap, surface to surface, m.
    pub gap_m: f64,
    /// Half the region's width across the gap, m: one particle radius.
    pub half_width_m: f64,
    /// Open volume of the region, m^3: gap x particle diameter x slab thickness. The region
    /// starts and ends at the two surfaces on the centre line and the cylinders curve away
    /// from it on either side, so no part of it is solid.
    pub open_volume_m3: f64,
}

/// The throats of a grain lattice: every pair of cylinders, periodic images along x and y
/// included, whose centre distance is below THROAT_NEIGHBOUR_FACTOR x the smallest one, and
/// whose surfaces do not touch. `thickness_m` is the slab's extent in z, `particle_diameter_m`
/// the region's width.
pub fn find_throats(
    cylinders: &[CylinderWall],
    periods_xy: [Option<f64>; 2],
    thickness_m: f64,
    particle_diameter_m: f64,
) -> Vec<Throat> {
    let shifts = |p: Option<f64>| -> Vec<f64> {
        match p {
            Some(p) => vec![-p, 0.0, p],
            None => vec![0.0],
        }
    };
    let (sx, sy) = (shifts(periods_xy[0]), shifts(periods_xy[1]));
    // (a, b, shift, centre distance) of every candidate pair, each throat once: b >= a, and a
    // cylinder with its own image only for the shifts pointing up (+x, or +y at no x shift).
    let mut candidates = Vec::new();
    for (a, ca) in cylinders.iter().enumerate() {
        for (b, cb) in cylinders.iter().enumerate().skip(a) {
            for &dx in &sx {
                for &dy in &sy {
                    if a == b && !(dx > 0.0 || (dx == 0.0 && dy > 0.0)) {
                        continue;
                    }
                    let d = [
                        cb.center_m[0] + dx - ca.center_m[0],
                        cb.center_m[1] + dy - ca.center_m[1],
                    ];
                    let dist = d[0].hypot(d[1]);
                    if dist > 0.0 {
                        candidates.push((a, b, [dx, dy], dist));
                    }
                }
            }
        }
    }
    let Some(nearest) = candidates.iter().map(|c| c.3).reduce(f64::min) else {
        return Vec::new();
    };
    candidates
        .into_iter()
        .filter(|&(a, b, _, dist)| {
            dist < THROAT_NEIGHBOUR_FACTOR * nearest
                && dist > cylinders[a].radius_m + cylinders[b].radius_m
        })
        .map(|(a, b, shift, dist)| {
            let (ca, cb) = (&cylinders[a], &cylinders[b]);
            let axis = [
                (cb.center_m[0] + shift[0] - ca.center_m[0]) / dist,
                (cb.center_m[1] + shift[1] - ca.center_m[1]) / dist,
            ];
            let gap = dist - ca.radius_m - cb.radius_m;
            // The gap runs from r_a to dist - r_b along the axis.
            let along_mid = ca.radius_m + 0.5 * gap;
            Throat {
                cylinders: (a, b),
                image_shift_m: shift,
                mid_m: [
                    ca.center_m[0] + along_mid * axis[0],
                    ca.center_m[1] + along_mid * axis[1],
                ],
                axis,
                gap_m: gap,
                half_width_m: 0.5 * particle_diameter_m,
                open_volume_m3: gap * particle_diameter_m * thickness_m,
            }
        })
        .collect()
}

impl Throat {
    /// Whether a particle centre at (x, y) lies in the throat's region, by the nearest image
    /// along the periodic axes.
    pub fn contains(&self, xy_m: [f64; 2], periods_xy: [Option<f64>; 2]) -> bool {
        let mut d = [xy_m[0] - self.mid_m[0], xy_m[1] - self.mid_m[1]];
        for k in 0..2 {
            if let Some(p) = periods_xy[k] {
                d[k] -= p * (d[k] / p).round();
            }
        }
        let along = d[0] * self.axis[0] + d[1] * self.axis[1];
        let across = -d[0] * self.axis[1] + d[1] * self.axis[0];
        along.abs() <= 0.5 * self.gap_m && across.abs() <= self.half_width_m
    }
}

/// Occupancy of each throat: the volume of the particles whose centre lies in its region over
/// the region's open volume. Counting a particle whole by its centre is an unbiased estimate
/// of the particle volume inside the region (averaged over positions, a sphere's volume inside
/// a region equals its volume times the chance that its centre is inside), without the
/// sphere-box intersections.
pub fn throat_occupancy(
    throats: &[Throat],
    periods_xy: [Option<f64>; 2],
    xy_m: &[[f64; 2]],
    radius_m: &[f64],
) -> Vec<f64> {
    throats
        .iter()
        .map(|t| {
            let solid: f64 = xy_m
                .iter()
                .zip(radius_m)
                .filter(|(x, _)| t.contains(**x, periods_xy))
                .map(|(_, r)| sphere_volume(*r))
                .sum();
            solid / t.open_volume_m3
        })
        .collect()
}

/// The throat measure of one state: how many throats, how many blocked (occupancy above
/// THROAT_BLOCKED_OCCUPANCY), and the largest occupancy.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ThroatMeasure {
    pub throats: u64,
    pub blocked: u64,
    /// Largest occupancy over the throats; 0 without throats.
    pub largest_occupancy: f64,
}

impl ThroatMeasure {
    pub fn of(occupancy: &[f64]) -> Self {
        Self {
            throats: occupancy.len() as u64,
            blocked: occupancy
                .iter()
                .filter(|&&o| o > THROAT_BLOCKED_OCCUPANCY)
                .count() as u64,
            largest_occupancy: occupancy.iter().copied().fold(0.0, f64::max),
        }
    }
}

/// What the scene fixes for the measurements: the pack, the throats, the injection rate.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObservables {
    pub pack_x_m: Option<(f64, f64)>,
    pub throats: Vec<Throat>,
    /// Periods along x and y, m.
    pub periods_xy: [Option<f64>; 2],
    /// Particles inserted per second (`dem.insertion.rate_per_s`); 0 without insertion.
    pub injection_rate_per_s: f64,
}

impl SceneObservables {
    /// Throats need the slab's thickness: none without a domain.
    pub fn from_scene(scene: &Scene) -> Self {
        let periods = scene.domain.as_ref().map_or([None; 3], |d| d.periods());
        let periods_xy = [periods[0], periods[1]];
        let throats = match &scene.domain {
            Some(d) => find_throats(
                &scene.dem.cylinders,
                periods_xy,
                d.max_m[2] - d.min_m[2],
                scene.particles.diameter_m,
            ),
            None => Vec::new(),
        };
        Self {
            pack_x_m: pack_x_range(&scene.dem.cylinders),
            throats,
            periods_xy,
            injection_rate_per_s: scene.dem.insertion.as_ref().map_or(0.0, |i| i.rate_per_s),
        }
    }

    /// The throat measure of particles at `position_m` (x, y read) with `radius_m`.
    pub fn throat_measure(&self, position_m: &[[f64; 3]], radius_m: &[f64]) -> ThroatMeasure {
        let xy: Vec<[f64; 2]> = position_m.iter().map(|x| [x[0], x[1]]).collect();
        ThroatMeasure::of(&throat_occupancy(
            &self.throats,
            self.periods_xy,
            &xy,
            radius_m,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// Case 3 in the hexagonal reading of the grains (cases/paper-hexagonal), whose round
    /// numbers the tests below use.
    fn paper_scene() -> Scene {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../cases/paper-hexagonal/case3.toml"
        );
        Scene::load(Path::new(path)).unwrap()
    }

    /// The staggered reading (cases/paper): columns 0.6 mm apart, grains 0.6 mm apart along each
    /// column, alternate columns shifted by 0.3 mm, grains of 0.539 mm. The smallest centre
    /// distance is 0.6 mm along a column, so neighbours are within 0.9 mm: the two along each
    /// column (61 um gaps, one across the periodic boundary) and the diagonals to the next
    /// column at sqrt(0.6^2 + 0.3^2) = 0.6708 mm (131.8 um gaps), four per pair of columns:
    /// 5 x 2 + 4 x 4 = 26 again.
    #[test]
    fn the_staggered_lattice_has_10_throats_of_61_um_and_16_of_132_um() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/paper/case3.toml");
        let o = SceneObservables::from_scene(&Scene::load(Path::new(path)).unwrap());
        assert_eq!(o.throats.len(), 26);
        let d = 0.539e-3;
        let diagonal = (0.6e-3f64).hypot(0.3e-3) - d;
        let along = o.throats.iter().filter(|t| t.axis[0].abs() < 1e-12);
        assert!(along
            .clone()
            .all(|t| (t.gap_m - (0.6e-3 - d)).abs() < 1e-12));
        assert_eq!(along.count(), 10);
        let across = o.throats.iter().filter(|t| t.axis[0].abs() >= 1e-12);
        assert!(
            across.clone().all(|t| (t.gap_m - diagonal).abs() < 1e-12),
            "{diagonal}"
        );
        assert_eq!(across.count(), 16);
        let (lo, hi) = o.pack_x_m.unwrap();
        assert!((lo - (0.67e-3 - d / 2.0)).abs() < 1e-15);
        assert!((hi - (3.07e-3 + d / 2.0)).abs() < 1e-15);
    }

    /// The paper's lattice (section 2.2): centre distance 0.6 mm, grains of 0.5 mm, so every
    /// throat is 0.1 mm wide. Five columns of two grains in the 1.2 mm period: two throats
    /// within each column (one across the periodic boundary) and four between neighbouring
    /// columns, 5 x 2 + 4 x 4 = 26; columns two apart (1.04 mm) are not neighbours. The open
    /// volume is 0.1 mm x 20 um x 0.05 mm.
    #[test]
    fn the_paper_lattice_has_26_throats_of_0_1_mm() {
        let o = SceneObservables::from_scene(&paper_scene());
        assert_eq!(o.throats.len(), 26);
        for t in &o.throats {
            assert!((t.gap_m - 1e-4).abs() < 1e-12, "{t:?}");
            assert!((t.open_volume_m3 - 1e-4 * 20e-6 * 0.05e-3).abs() < 1e-25);
            assert!((t.axis[0].hypot(t.axis[1]) - 1.0).abs() < 1e-12);
        }
        let within_columns = o.throats.iter().filter(|t| t.axis[0].abs() < 1e-12).count();
        assert_eq!(within_columns, 10);
        let (lo, hi) = o.pack_x_m.unwrap();
        assert!((lo - (0.8307695154586737e-3 - 0.25e-3)).abs() < 1e-15);
        assert!((hi - (2.909230484541326e-3 + 0.25e-3)).abs() < 1e-15);
        assert_eq!(o.injection_rate_per_s, 1000.0);
    }

    /// Eight 20 um particles in one throat: 8 x pi/6 (20 um)^3 / (0.1 mm x 20 um x 0.05 mm) =
    /// 0.335 > 0.3, blocked. Two in another: 0.084, open. A particle beside the region (its
    /// centre 11 um off the line, more than a radius) and one in the grain-free channel count
    /// in neither.
    #[test]
    fn a_blocked_throat_is_detected_and_an_open_one_is_not() {
        let o = SceneObservables::from_scene(&paper_scene());
        let periods = o.periods_xy;
        // The throat across the periodic boundary: column 1's grains at y = 0.3 mm and at
        // -0.3 mm (the image of 0.9 mm), gap centred on y = 0 (= 1.2 mm).
        let k = o
            .throats
            .iter()
            .position(|t| {
                t.axis[0].abs() < 1e-12
                    && (t.mid_m[0] - 0.8307695154586737e-3).abs() < 1e-12
                    && t.mid_m[1].abs() < 1e-12
            })
            .unwrap();
        let t = o.throats[k];
        let mut xy: Vec<[f64; 2]> = Vec::new();
        // Eight along the gap, on both sides of y = 0 (wrapped into the box).
        for i in 0..8 {
            let y = -40e-6 + i as f64 * 11e-6;
            let y = if y < 0.0 { y + 1.2e-3 } else { y };
            xy.push([t.mid_m[0] + if i % 2 == 0 { 4e-6 } else { -4e-6 }, y]);
        }
        // Two in the throat between column 1 at y = 0.3 mm and column 2 at y = 0.
        let other = o
            .throats
            .iter()
            .position(|t| t.axis[0] > 0.0 && t.cylinders == (0, 2) && t.image_shift_m == [0.0, 0.0])
            .unwrap();
        let m = o.throats[other].mid_m;
        xy.push(m);
        xy.push([
            m[0] + 20e-6 * o.throats[other].axis[0],
            m[1] + 20e-6 * o.throats[other].axis[1],
        ]);
        // Beside the first throat, 11 um across the line; and one upstream of the pack.
        xy.push([t.mid_m[0] + 11e-6, 0.01e-3]);
        xy.push([0.4e-3, 0.6e-3]);
        let r = vec![10e-6; xy.len()];
        let occupancy = throat_occupancy(&o.throats, periods, &xy, &r);
        let v = core::f64::consts::PI / 6.0 * (20e-6f64).powi(3);
        let open = 1e-4 * 20e-6 * 0.05e-3;
        assert!(
            (occupancy[k] - 8.0 * v / open).abs() < 1e-12,
            "{}",
            occupancy[k]
        );
        assert!((occupancy[other] - 2.0 * v / open).abs() < 1e-12);
        let total: f64 = occupancy.iter().sum();
        assert!((total - 10.0 * v / open).abs() < 1e-12, "{occupancy:?}");
        let measure = ThroatMeasure::of(&occupancy);
        assert_eq!(measure.throats, 26);
        assert_eq!(measure.blocked, 1);
        assert!((measure.largest_occupancy - 8.0 * v / open).abs() < 1e-12);
        // Seven are not enough: 0.293.
        let seven = throat_occupancy(&o.throats, periods, &xy[1..8], &r[1..8]);
        assert_eq!(ThroatMeasure::of(&seven).blocked, 0);
    }

    /// Only the particles between the first column's leading edge (0.58 mm) and the last one's
    /// trailing edge (3.16 mm) count: the ones at 0.3 mm, 0.57 mm and 3.2 mm do not.
    #[test]
    fn the_pack_mass_counts_only_particles_between_the_columns() {
        let o = SceneObservables::from_scene(&paper_scene());
        let x = [0.3e-3, 0.57e-3, 0.59e-3, 1.6e-3, 3.15e-3, 3.2e-3];
        let m = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0];
        assert_eq!(mass_in_pack(o.pack_x_m, x.iter().copied(), &m), 28.0);
        assert_eq!(mass_in_pack(None, x.iter().copied(), &m), 0.0);
    }

    /// A single cylinder in a periodic box has throats with its own images only: one along y
    /// (period 0.1 mm, gap 0.06 mm) and none along x without a period there.
    #[test]
    fn a_lone_cylinder_meets_its_own_image() {
        let c = [CylinderWall {
            center_m: [0.1e-3, 0.05e-3],
            radius_m: 0.02e-3,
            material: None,
        }];
        let t = find_throats(&c, [None, Some(0.1e-3)], 0.06e-3, 20e-6);
        assert_eq!(t.len(), 1);
        assert!((t[0].gap_m - 0.06e-3).abs() < 1e-15);
        assert_eq!(t[0].cylinders, (0, 0));
        assert!(find_throats(&c, [None, None], 0.06e-3, 20e-6).is_empty());
    }
}
