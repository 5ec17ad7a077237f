//! Walls a particle can touch: planes, and solid cylinders along z (the soil grains), which may
//! be cut by a periodic boundary (a cylinder centred on y = 0 of a y-periodic box is also the
//! one at y = L_y: the nearest image of its axis is used).

use cfddem_scene::{CylinderWall, PlaneWall};
use nalgebra::Vector3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Wall {
    /// Unit normal pointing into the region particles occupy; `offset` = n . point.
    Plane { normal: Vector3<f64>, offset: f64 },
    /// Axis along z through (x, y).
    CylinderZ { center: [f64; 2], radius: f64 },
}

/// Where a particle touches a wall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallContact {
    /// Overlap delta = r - distance to the surface, m (negative: gap).
    pub overlap_m: f64,
    /// Unit normal from the wall to the particle centre.
    pub normal: Vector3<f64>,
}

impl Wall {
    pub fn plane(w: &PlaneWall) -> Self {
        let n = Vector3::from(w.normal);
        let normal = n / n.norm();
        Wall::Plane {
            normal,
            offset: normal.dot(&Vector3::from(w.point_m)),
        }
    }

    pub fn cylinder(c: &CylinderWall) -> Self {
        Wall::CylinderZ {
            center: c.center_m,
            radius: c.radius_m,
        }
    }

    /// Contact geometry of a sphere (centre `x`, radius `r`), using the nearest periodic image
    /// of a cylinder's axis along x and y (`periods`).
    #[inline]
    pub fn contact(&self, x: &Vector3<f64>, r: f64, periods: &[Option<f64>; 3]) -> WallContact {
        match *self {
            Wall::Plane { normal, offset } => {
                let dist = normal.dot(x) - offset;
                WallContact {
                    overlap_m: r - dist,
                    normal,
                }
            }
            Wall::CylinderZ { center, radius } => {
                let mut d = [x[0] - center[0], x[1] - center[1]];
                for k in 0..2 {
                    if let Some(p) = periods[k] {
                        d[k] -= p * (d[k] / p).round();
                    }
                }
                let rho = (d[0] * d[0] + d[1] * d[1]).sqrt();
                let normal = if rho > 0.0 {
                    Vector3::new(d[0] / rho, d[1] / rho, 0.0)
                } else {
                    Vector3::x()
                };
                WallContact {
                    overlap_m: r + radius - rho,
                    normal,
                }
            }
        }
    }

    /// Is this a soil grain (deposition is counted on cylinders only)?
    pub fn is_cylinder(&self) -> bool {
        matches!(self, Wall::CylinderZ { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cylinder_cut_by_the_periodic_boundary_is_found_from_both_sides() {
        let w = Wall::cylinder(&CylinderWall {
            center_m: [1e-3, 0.0],
            radius_m: 0.25e-3,
            material: None,
        });
        let periods = [None, Some(1.2e-3), None];
        // Just inside y = L_y, 0.26 mm from the axis image at y = 1.2 mm.
        let c = w.contact(&Vector3::new(1e-3, 1.2e-3 - 0.26e-3, 0.0), 10e-6, &periods);
        assert!((c.overlap_m - (10e-6 + 0.25e-3 - 0.26e-3)).abs() < 1e-15);
        assert!(
            (c.normal[1] + 1.0).abs() < 1e-12,
            "normal points from the image axis at y = L_y: {:?}",
            c.normal
        );
        // Without periodicity the same point is far from the axis at y = 0.
        assert!(
            w.contact(
                &Vector3::new(1e-3, 1.2e-3 - 0.26e-3, 0.0),
                10e-6,
                &[None; 3]
            )
            .overlap_m
                < -0.5e-3
        );
    }

    #[test]
    fn plane_overlap_and_normal() {
        let w = Wall::plane(&PlaneWall {
            point_m: [0.0, 0.0, 1.0],
            normal: [0.0, 0.0, 2.0],
            material: None,
        });
        let c = w.contact(&Vector3::new(0.3, 0.1, 1.0 + 8e-6), 10e-6, &[None; 3]);
        assert!((c.overlap_m - 2e-6).abs() < 1e-15);
        assert_eq!(c.normal, Vector3::z());
    }
}
