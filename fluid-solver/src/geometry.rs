//! Solids masked out of the fluid grid: cylinders along z (the paper's soil grains, possibly cut
//! by a periodic boundary) and axis-aligned boxes. Everything the grid needs from the geometry
//! goes through the signed distance [`SolidSet::distance`]: inside/outside tests, the wall
//! position along a grid line ([`SolidSet::wall_fraction`]) and open-area fractions of faces
//! ([`SolidSet::open_fraction`]).

use nalgebra::{Point2, Point3, Vector2, Vector3};

/// One solid.
#[derive(Debug, Clone, PartialEq)]
pub enum Solid {
    /// Infinite cylinder along z: centre (x, y), m; radius, m.
    Cylinder {
        center_m: Point2<f64>,
        radius_m: f64,
    },
    /// Axis-aligned box, corners in m.
    Box {
        min_m: Point3<f64>,
        max_m: Point3<f64>,
    },
}

/// The solids of a run, with the domain's periods (periodic images are solid too).
#[derive(Debug, Clone)]
pub struct SolidSet {
    pub solids: Vec<Solid>,
    /// Period length along x, y, z, m; `None` where the axis is not periodic.
    pub periods: [Option<f64>; 3],
}

/// Shortest periodic image of a displacement along one axis.
fn nearest_image(d: f64, period: Option<f64>) -> f64 {
    match period {
        Some(l) => d - l * (d / l).round(),
        None => d,
    }
}

/// Shortest periodic image of a displacement in the (x, y) plane.
fn nearest_image_xy(d: Vector2<f64>, periods: &[Option<f64>; 3]) -> Vector2<f64> {
    Vector2::new(
        nearest_image(d.x, periods[0]),
        nearest_image(d.y, periods[1]),
    )
}

impl Solid {
    /// Signed distance from `x` to this solid's surface (negative inside), nearest periodic
    /// image. For a box the images one period away on each periodic axis are searched.
    fn distance(&self, x: &Point3<f64>, periods: &[Option<f64>; 3]) -> f64 {
        match self {
            Solid::Cylinder { center_m, radius_m } => {
                nearest_image_xy(x.xy() - center_m, periods).norm() - radius_m
            }
            Solid::Box { min_m, max_m } => {
                let shifts = |k: usize| -> Vec<f64> {
                    match periods[k] {
                        Some(l) => vec![-l, 0.0, l],
                        None => vec![0.0],
                    }
                };
                let mut best = f64::INFINITY;
                for sx in shifts(0) {
                    for sy in shifts(1) {
                        for sz in shifts(2) {
                            let p = x - Vector3::new(sx, sy, sz);
                            best = best.min(box_distance(&p, min_m, max_m));
                        }
                    }
                }
                best
            }
        }
    }
}

/// Signed distance to an axis-aligned box (exact, negative inside).
fn box_distance(p: &Point3<f64>, lo: &Point3<f64>, hi: &Point3<f64>) -> f64 {
    let half = 0.5 * (hi - lo);
    // Per axis, how far `p` lies beyond the box's faces (negative between them).
    let q = (p - nalgebra::center(lo, hi)).abs() - half;
    // A fold with f64::max, which skips a NaN (nalgebra's `max` does not).
    let inside = q.fold(f64::NEG_INFINITY, f64::max);
    if inside > 0.0 {
        q.sup(&Vector3::zeros()).norm()
    } else {
        inside
    }
}

impl SolidSet {
    /// Signed distance to the nearest solid surface, m (negative inside a solid).
    pub fn distance(&self, x: &Point3<f64>) -> f64 {
        self.solids
            .iter()
            .map(|s| s.distance(x, &self.periods))
            .fold(f64::INFINITY, f64::min)
    }

    pub fn is_solid(&self, x: &Point3<f64>) -> bool {
        self.distance(x) < 0.0
    }

    /// Whether nothing varies along z: only cylinders along z.
    pub fn is_z_invariant(&self) -> bool {
        self.solids
            .iter()
            .all(|s| matches!(s, Solid::Cylinder { .. }))
    }

    /// The solids within `reach` of `x` (a shortlist for the many evaluations of one face).
    pub fn near(&self, x: &Point3<f64>, reach: f64) -> SolidSet {
        let solids = self
            .solids
            .iter()
            .filter(|s| s.distance(x, &self.periods) < reach)
            .cloned()
            .collect();
        SolidSet {
            solids,
            periods: self.periods,
        }
    }

    /// Where the wall crosses the segment from the fluid point `from` to the solid point `to`,
    /// as a fraction of the segment length in (0, 1] (bisection on the signed distance, to
    /// 1e-9 of the segment).
    pub fn wall_fraction(&self, from: &Point3<f64>, to: &Point3<f64>) -> f64 {
        // from + t (to - from), not `Point::lerp`: that is (1 - t) from + t to, which rounds
        // differently.
        let along = to - from;
        let at = |t: f64| from + along * t;
        let (mut lo, mut hi) = (0.0, 1.0);
        if !self.is_solid(&at(hi)) {
            return 1.0;
        }
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if self.is_solid(&at(mid)) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// Open (fluid) fraction of the axis-aligned rectangle or box centred at `center` with edge
    /// lengths `size` (0 along the normal of a face): midpoint rule on `m` samples per
    /// non-zero edge (one along z where only z-cylinders are near). Exact 0 or 1 when no wall
    /// passes within the half diagonal.
    pub fn open_fraction(&self, center: &Point3<f64>, size: &Vector3<f64>, m: usize) -> f64 {
        let half_diag = 0.5 * size.norm();
        let d = self.distance(center);
        if d >= half_diag {
            return 1.0;
        }
        if d <= -half_diag {
            return 0.0;
        }
        let near = self.near(center, 2.0 * half_diag);
        // Cylinders along z do not vary along z: one sample row in z is exact for them.
        let z_invariant = near
            .solids
            .iter()
            .all(|s| matches!(s, Solid::Cylinder { .. }));
        let counts: [usize; 3] = core::array::from_fn(|k| {
            if size[k] > 0.0 && !(k == 2 && z_invariant) {
                m
            } else {
                1
            }
        });
        let mut open = 0usize;
        for a in 0..counts[0] {
            for b in 0..counts[1] {
                for c in 0..counts[2] {
                    let idx = [a, b, c];
                    // The sample's offset from the centre in units of the edge lengths.
                    let offset =
                        Vector3::from_fn(|k, _| (idx[k] as f64 + 0.5) / counts[k] as f64 - 0.5);
                    let p = center + size.component_mul(&offset);
                    if !near.is_solid(&p) {
                        open += 1;
                    }
                }
            }
        }
        open as f64 / (counts[0] * counts[1] * counts[2]) as f64
    }

    /// Throats between cylinders narrower than `min_cells` cells of size `h_m`: (i, j, gap_m)
    /// for every pair of cylinders (nearest periodic image) whose gap is open but too narrow.
    pub fn narrow_throats(&self, h_m: f64, min_cells: f64) -> Vec<(usize, usize, f64)> {
        let mut out = Vec::new();
        for (i, a) in self.solids.iter().enumerate() {
            for (j, b) in self.solids.iter().enumerate().skip(i + 1) {
                if let (
                    Solid::Cylinder {
                        center_m: ca,
                        radius_m: ra,
                    },
                    Solid::Cylinder {
                        center_m: cb,
                        radius_m: rb,
                    },
                ) = (a, b)
                {
                    let gap = nearest_image_xy(ca - cb, &self.periods).norm() - ra - rb;
                    if gap > 0.0 && gap < min_cells * h_m {
                        out.push((i, j, gap));
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cylinder_cut_by_the_periodic_boundary_is_solid_on_both_sides() {
        let s = SolidSet {
            solids: vec![Solid::Cylinder {
                center_m: Point2::new(1.0, 0.0),
                radius_m: 0.2,
            }],
            periods: [None, Some(1.2), None],
        };
        assert!(s.is_solid(&Point3::new(1.0, 0.1, 0.0)));
        assert!(
            s.is_solid(&Point3::new(1.0, 1.1, 0.0)),
            "the image at y = 1.2"
        );
        assert!(!s.is_solid(&Point3::new(1.0, 0.6, 0.0)));
        assert!((s.distance(&Point3::new(1.0, 1.0, 0.0)) - 0.0).abs() < 1e-12);
    }

    #[test]
    fn wall_fraction_finds_the_circle() {
        let s = SolidSet {
            solids: vec![Solid::Cylinder {
                center_m: Point2::origin(),
                radius_m: 1.0,
            }],
            periods: [None; 3],
        };
        let t = s.wall_fraction(&Point3::new(1.5, 0.0, 0.0), &Point3::new(0.5, 0.0, 0.0));
        assert!((t - 0.5).abs() < 1e-8, "{t}");
    }

    #[test]
    fn open_fraction_of_a_face_cut_by_a_box() {
        let s = SolidSet {
            solids: vec![Solid::Box {
                min_m: Point3::new(-1.0, -1.0, -1.0),
                max_m: Point3::new(1.0, 0.3, 1.0),
            }],
            periods: [None; 3],
        };
        // A face normal to x, spanning y in [0, 1]: open above y = 0.3.
        let f = s.open_fraction(
            &Point3::new(0.0, 0.5, 0.0),
            &Vector3::new(0.0, 1.0, 1.0),
            100,
        );
        assert!((f - 0.7).abs() < 1e-9, "{f}");
    }
}
