//! Sampling the fields at arbitrary points (particle centres): trilinear interpolation on each
//! field's own staggered lattice. Periodic axes wrap; points outside a non-periodic side are
//! clamped to the last ghost layer.

use crate::flow::{FlowParams, FlowState};
use crate::grid::{FluidGrid, Layout, NodeKind};
use nalgebra::{Point3, Vector3};

/// The fluid at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointSample {
    /// m/s.
    pub velocity: Vector3<f64>,
    /// Pa/m, including the driving gradient (hydrostatic part excluded).
    pub pressure_gradient: Vector3<f64>,
    /// Fluid fraction left by the particles.
    pub fluid_fraction: f64,
}

/// Pressure gradients on the faces, refreshed after each step (sampling reads them).
#[derive(Debug, Clone)]
pub struct Sampler {
    /// dp/dx_c on the c-faces, Pa/m, and whether the face carries one (active face).
    grad: [Vec<f64>; 3],
    valid: [Vec<f64>; 3],
}

/// Lattice coordinates and weights of a point: for each axis, the lower padded node offset
/// (real index, may be -1) and the fraction toward the next.
fn locate(
    grid: &FluidGrid,
    layout: &Layout,
    staggered_axis: Option<usize>,
    x: &Point3<f64>,
) -> ([isize; 3], [f64; 3]) {
    let mut base = [0isize; 3];
    let mut frac = [0.0; 3];
    let from_origin = x - grid.origin;
    for a in 0..3 {
        let mut xa = from_origin[a];
        if grid.periodic[a] {
            xa = xa.rem_euclid(grid.length[a]);
        }
        let shift = if staggered_axis == Some(a) { 0.0 } else { 0.5 };
        let s = xa / grid.h[a] - shift;
        // Nodes -1..=dims are stored (ghosts included): keep i and i+1 inside that range.
        let top = layout.dims[a] as f64;
        let s = s.clamp(-1.0, top);
        let i = s.floor().clamp(-1.0, top - 1.0);
        base[a] = i as isize;
        frac[a] = (s - i).clamp(0.0, 1.0);
    }
    (base, frac)
}

/// The eight lattice nodes around a point and their trilinear weights: one location serves
/// every field stored on the same lattice (a face's velocity, pressure gradient and whether it
/// carries one).
struct Stencil {
    node: [usize; 8],
    weight: [f64; 8],
}

impl Stencil {
    fn new(layout: &Layout, base: [isize; 3], frac: [f64; 3]) -> Stencil {
        let p0 = layout.index(base);
        let s = layout.stride;
        let mut st = Stencil {
            node: [0; 8],
            weight: [0.0; 8],
        };
        let mut n = 0;
        for (dk, wk) in [(0, 1.0 - frac[2]), (1, frac[2])] {
            for (dj, wj) in [(0, 1.0 - frac[1]), (1, frac[1])] {
                for (di, wi) in [(0, 1.0 - frac[0]), (1, frac[0])] {
                    st.node[n] = p0 + di * s[0] + dj * s[1] + dk * s[2];
                    st.weight[n] = wi * wj * wk;
                    n += 1;
                }
            }
        }
        st
    }

    /// The interpolated value of `field`, summed in the nodes' order (k, then j, then i).
    fn of(&self, field: &[f64]) -> f64 {
        let mut v = 0.0;
        for (&p, &w) in self.node.iter().zip(&self.weight) {
            v += w * field[p];
        }
        v
    }
}

impl Sampler {
    pub fn new(grid: &FluidGrid, state: &FlowState, params: &FlowParams) -> Sampler {
        let valid = core::array::from_fn(|c| {
            let f = &grid.faces[c];
            let mut v: Vec<f64> = f
                .kind
                .iter()
                .map(|k| if *k == NodeKind::Active { 1.0 } else { 0.0 })
                .collect();
            f.ghosts.apply_copy(&mut v);
            v
        });
        let mut s = Sampler {
            grad: core::array::from_fn(|c| vec![0.0; grid.faces[c].layout.len]),
            valid,
        };
        s.refresh(grid, state, params);
        s
    }

    /// Recomputes the face pressure gradients from `state`.
    pub fn refresh(&mut self, grid: &FluidGrid, state: &FlowState, params: &FlowParams) {
        for c in 0..3 {
            let f = &grid.faces[c];
            let cs = grid.cells.layout.stride[c];
            let inv_h = 1.0 / grid.h[c];
            for &(a, b) in &f.spans {
                let (l0, _) = grid.face_cells(c, a as usize);
                for (n, g) in self.grad[c][a as usize..b as usize].iter_mut().enumerate() {
                    let l = l0 + n;
                    *g = (state.p[l + cs] - state.p[l]) * inv_h + params.driving_gradient[c];
                }
            }
            // Ghosts copy their source: across a periodic seam the other side, at a non-periodic
            // side the boundary value (zero-gradient extrapolation).
            f.ghosts.apply_copy(&mut self.grad[c]);
        }
    }

    /// The fluid at `x` (m). Velocity: zero inside solids (no-slip). Pressure gradient:
    /// interpolated over the faces that carry one (renormalised weights), else the driving
    /// gradient.
    pub fn sample(
        &self,
        grid: &FluidGrid,
        state: &FlowState,
        params: &FlowParams,
        x: &Point3<f64>,
    ) -> PointSample {
        let mut velocity = Vector3::zeros();
        let mut pressure_gradient = Vector3::zeros();
        for c in 0..3 {
            let l = &grid.faces[c].layout;
            let (base, frac) = locate(grid, l, Some(c), x);
            let at = Stencil::new(l, base, frac);
            velocity[c] = at.of(&state.u[c]);
            let w = at.of(&self.valid[c]);
            pressure_gradient[c] = if w > 1e-12 {
                at.of(&self.grad[c]) / w
            } else {
                params.driving_gradient[c]
            };
        }
        let cl = &grid.cells.layout;
        let (base, frac) = locate(grid, cl, None, x);
        let fluid_fraction = Stencil::new(cl, base, frac).of(&state.eps);
        PointSample {
            velocity,
            pressure_gradient,
            fluid_fraction,
        }
    }
}
