//! Steady solve: the discrete steady problem of the transient scheme (same stencils, same
//! boundary rules, same cut-cell links), solved as one coupled velocity-pressure system
//!
//!   [ -nu L + a . grad    G / rho ] [u]   [f]
//!   [ D                   0       ] [p] = [g]
//!
//! by faer's sparse LU (partial pivoting; the zero pressure block needs it). The advection is
//! linearised about the current iterate (Oseen / Picard: a = u_k). The LU is analysed once
//! (the pattern never changes) and refactorised only when the convergence rate of the defect
//! correction x += J^{-1} (b - A(x) x) degrades; otherwise the old factors are reused.
//!
//! Rows and columns are scaled to O(1) entries: momentum rows by h^2 / nu, continuity rows by
//! 1 / h^2, pressure unknowns by mu / h (h the smallest cell edge).

use crate::flow::{FlowParams, FlowState};
use crate::grid::{FluidGrid, GridSpec, NodeKind, Side, NONE};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{SparseColMat, Triplet};
use faer::Mat;

/// Convergence record of a steady solve.
#[derive(Debug, Clone, PartialEq)]
pub struct SteadyReport {
    /// Outer (linearisation) iterations.
    pub iterations: u32,
    /// Numeric LU factorisations (the symbolic analysis runs once).
    pub factorizations: u32,
    /// Scaled residual max|b - A(x) x| / max|b| after each iteration (first: initial guess).
    pub residuals: Vec<f64>,
    pub converged: bool,
    /// Number of unknowns of the coupled system.
    pub unknowns: usize,
    /// Solved on one z-layer and copied across (z-invariant scene, see [`solve_steady`]).
    pub one_layer: bool,
}

impl SteadyReport {
    pub fn final_residual(&self) -> f64 {
        *self.residuals.last().unwrap_or(&f64::NAN)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SteadyError {
    #[error("steady solve: matrix assembly: {0}")]
    Build(String),
    #[error("steady solve: the LU factorisation failed: {0}")]
    Factorization(String),
    #[error("steady solve did not converge: residual {residual:.3e} after {iterations} iterations (tolerance {tolerance:.1e})")]
    NoConvergence {
        residual: f64,
        iterations: u32,
        tolerance: f64,
    },
}

/// Resolution of a field node into (unknown column, coefficient) plus a constant.
#[derive(Clone, Copy)]
struct Term {
    col: Option<(usize, f64)>,
    constant: f64,
}

/// Numbering and scaling of the coupled system of one grid.
struct System<'g> {
    grid: &'g FluidGrid,
    offset: [usize; 3],
    p_offset: usize,
    n: usize,
    row_m: f64,
    row_c: f64,
    p_scale: f64,
}

impl<'g> System<'g> {
    fn new(grid: &'g FluidGrid, params: &FlowParams) -> Self {
        let mut offset = [0; 3];
        let mut n = 0;
        for c in 0..3 {
            offset[c] = n;
            n += grid.faces[c].n_unknown;
        }
        let p_offset = n;
        n += grid.fluid_cell_count();
        let h = grid.h.iter().copied().fold(f64::INFINITY, f64::min);
        let nu = params.nu();
        System {
            grid,
            offset,
            p_offset,
            n,
            row_m: h * h / nu,
            row_c: 1.0 / (h * h),
            p_scale: params.viscosity / h,
        }
    }

    fn velocity(&self, c: usize, p: usize) -> Term {
        let f = &self.grid.faces[c];
        match f.kind[p] {
            NodeKind::Active => Term {
                col: Some((self.offset[c] + f.unknown[p] as usize, 1.0)),
                constant: 0.0,
            },
            NodeKind::Fixed => Term {
                col: None,
                constant: f.fixed_value[p],
            },
            NodeKind::Ghost => {
                let Some((src, a, b)) = f.ghosts.source(p) else {
                    return Term {
                        col: None,
                        constant: 0.0,
                    };
                };
                let src = self.velocity(c, src);
                Term {
                    col: src.col.map(|(j, x)| (j, a * x)),
                    constant: a * src.constant + b,
                }
            }
        }
    }

    /// Pressure term, with the column already in scaled units (p = p_scale * p_hat).
    fn pressure(&self, p: usize) -> Term {
        let cells = &self.grid.cells;
        let u = cells.unknown[p];
        if u != NONE {
            return Term {
                col: Some((self.p_offset + u as usize, self.p_scale)),
                constant: 0.0,
            };
        }
        if cells.layout.is_real(cells.layout.coords(p)) {
            // A solid cell: never read by an active face.
            return Term {
                col: None,
                constant: 0.0,
            };
        }
        let Some((src, a, b)) = cells.pressure_ghosts.source(p) else {
            return Term {
                col: None,
                constant: 0.0,
            };
        };
        let src = self.pressure(src);
        Term {
            col: src.col.map(|(j, x)| (j, a * x)),
            constant: a * src.constant + b,
        }
    }

    fn value(&self, x: &[f64], t: Term) -> f64 {
        t.constant + t.col.map_or(0.0, |(j, a)| a * x[j])
    }

    /// Triplets of A(x_lin) and the right-hand side b (scaled).
    fn assemble(
        &self,
        params: &FlowParams,
        state: &FlowState,
        x_lin: &[f64],
    ) -> (Vec<Triplet<usize, usize, f64>>, Vec<f64>) {
        let grid = self.grid;
        let nu = params.nu();
        let rho = params.density;
        let mut t = Vec::with_capacity(self.n * 16);
        let mut b = vec![0.0; self.n];
        let push = |t: &mut Vec<Triplet<usize, usize, f64>>,
                    b: &mut Vec<f64>,
                    row: usize,
                    coef: f64,
                    term: Term,
                    scale: f64| {
            if let Some((j, a)) = term.col {
                t.push(Triplet::new(row, j, scale * coef * a));
            }
            b[row] -= scale * coef * term.constant;
        };
        for c in 0..3 {
            let f = &grid.faces[c];
            let s = f.layout.stride;
            let mut links = vec![[0.0f64; 6]; 0];
            let mut link_of = vec![NONE; f.layout.len];
            for wn in &f.wall_nodes {
                link_of[wn.node as usize] = links.len() as u32;
                links.push(wn.links);
            }
            let (d1, d2) = ((c + 1) % 3, (c + 2) % 3);
            let cs = grid.cells.layout.stride[c];
            for &(a0, b0) in &f.spans {
                for p in a0 as usize..b0 as usize {
                    let row = self.offset[c] + f.unknown[p] as usize;
                    let sm = self.row_m;
                    let wall = (link_of[p] != NONE).then(|| links[link_of[p] as usize]);
                    // Viscous: nu sum k (u_P - u_Q), the wall links toward u = 0 at theta h.
                    let mut diag = 0.0;
                    for d in 0..3 {
                        for (side, q) in [(0usize, p - s[d]), (1, p + s[d])] {
                            let k_wall = wall.map_or(0.0, |l| l[2 * d + side]);
                            if k_wall > 0.0 {
                                diag += nu * k_wall;
                            } else {
                                let k = 1.0 / (grid.h[d] * grid.h[d]);
                                diag += nu * k;
                                push(&mut t, &mut b, row, -nu * k, self.velocity(c, q), sm);
                            }
                        }
                    }
                    t.push(Triplet::new(row, row, sm * diag));
                    // Advection a . grad u, central, a from the linearisation state.
                    let r = f.layout.coords(p);
                    let mut q = r;
                    q[c] -= 1;
                    let mut vel = [0.0; 3];
                    vel[c] = self.value(x_lin, self.velocity(c, p));
                    for d in [d1, d2] {
                        let l = &grid.faces[d].layout;
                        let j = l.index(q);
                        let (ac, ad) = (l.stride[c], l.stride[d]);
                        vel[d] = 0.25
                            * [j, j + ac, j + ad, j + ac + ad]
                                .iter()
                                .map(|&jj| self.value(x_lin, self.velocity(d, jj)))
                                .sum::<f64>();
                    }
                    for d in 0..3 {
                        let coef = vel[d] * 0.5 / grid.h[d];
                        push(&mut t, &mut b, row, coef, self.velocity(c, p + s[d]), sm);
                        push(&mut t, &mut b, row, -coef, self.velocity(c, p - s[d]), sm);
                    }
                    // Pressure gradient.
                    let (l, rr) = grid.face_cells(c, p);
                    let k = 1.0 / (rho * grid.h[c]);
                    push(&mut t, &mut b, row, k, self.pressure(rr), sm);
                    push(&mut t, &mut b, row, -k, self.pressure(l), sm);
                    debug_assert_eq!(rr, l + cs);
                    // Driving gradient and particle source.
                    let eps_f = 0.5 * (state.eps[l] + state.eps[rr]);
                    b[row] += sm
                        * (-params.driving_gradient[c] / rho + state.source[c][p] / (rho * eps_f));
                }
            }
        }
        // Continuity: sum of weight * u over the faces of each cell.
        let ff = state.face_fraction(grid);
        let cl = &grid.cells.layout;
        let mut dirichlet = false;
        for c in 0..3 {
            let f = &grid.faces[c];
            for (p, k) in f.kind.iter().enumerate() {
                if *k == NodeKind::Active {
                    let (l, r) = grid.face_cells(c, p);
                    if !grid.periodic[c] && (!cl.is_real(cl.coords(l)) || !cl.is_real(cl.coords(r)))
                    {
                        dirichlet = true;
                    }
                }
            }
        }
        for (i, &cell) in grid.cells.cell_of.iter().enumerate() {
            let row = self.p_offset + i;
            let r = cl.coords(cell as usize);
            for c in 0..3 {
                let fl = &grid.faces[c].layout;
                let lo = fl.index(r);
                let hi = lo + fl.stride[c];
                let w = |p: usize| grid.faces[c].open_area[p] * ff[c][p];
                push(&mut t, &mut b, row, w(hi), self.velocity(c, hi), self.row_c);
                push(
                    &mut t,
                    &mut b,
                    row,
                    -w(lo),
                    self.velocity(c, lo),
                    self.row_c,
                );
            }
            t.push(Triplet::new(
                row,
                row,
                if !dirichlet && i == 0 { -1.0 } else { 0.0 },
            ));
        }
        (t, b)
    }

    fn gather(&self, state: &FlowState) -> Vec<f64> {
        let mut x = vec![0.0; self.n];
        for c in 0..3 {
            let f = &self.grid.faces[c];
            for (p, &u) in f.unknown.iter().enumerate() {
                if u != NONE {
                    x[self.offset[c] + u as usize] = state.u[c][p];
                }
            }
        }
        for (i, &cell) in self.grid.cells.cell_of.iter().enumerate() {
            x[self.p_offset + i] = state.p[cell as usize] / self.p_scale;
        }
        x
    }

    fn scatter(&self, x: &[f64], state: &mut FlowState) {
        for c in 0..3 {
            let f = &self.grid.faces[c];
            for (p, &u) in f.unknown.iter().enumerate() {
                if u != NONE {
                    state.u[c][p] = x[self.offset[c] + u as usize];
                }
            }
        }
        for (i, &cell) in self.grid.cells.cell_of.iter().enumerate() {
            state.p[cell as usize] = x[self.p_offset + i] * self.p_scale;
        }
        state.fill_ghosts(self.grid);
    }
}

fn residual(m: &SparseColMat<usize, f64>, x: &[f64], b: &[f64]) -> Vec<f64> {
    let mut r = b.to_vec();
    let m = m.as_ref();
    for j in 0..m.ncols() {
        let xj = x[j];
        for (i, v) in m.row_idx_of_col(j).zip(m.val_of_col(j)) {
            r[i] -= v * xj;
        }
    }
    r
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// Solves the steady problem from `state` (the initial guess), writing the converged fields
/// back. `tolerance` bounds the scaled residual; `max_iterations` the outer iterations.
///
/// NOTE: a scene that does not vary along z (z periodic, solids only cylinders along z, no
/// inflow or driving along z, particle fields uniform in z) has a z-invariant steady
/// solution with w = 0. The discrete problem restricted to z-invariant fields is exactly the
/// problem of a one-layer grid (the z-stencils vanish, open areas scale with h_z), so it is
/// solved there and copied to every layer: the same discrete solution, with the cost of a 2D
/// factorisation instead of a 3D one (10 um paper grid: seconds and < 1 GB instead of minutes
/// and 16 GB).
pub fn solve_steady(
    grid: &FluidGrid,
    params: &FlowParams,
    state: &mut FlowState,
    tolerance: f64,
    max_iterations: u32,
) -> Result<SteadyReport, SteadyError> {
    if grid.n[2] > 1 && z_invariant(grid, params, state) {
        let spec = GridSpec {
            origin_m: grid.origin,
            length_m: [grid.length[0], grid.length[1], grid.h[2]],
            cells: [grid.n[0], grid.n[1], 1],
            sides: grid.sides,
            solids: grid.solids.solids.clone(),
            treatment: grid.treatment,
        };
        let layer = FluidGrid::build(&spec).map_err(|e| SteadyError::Build(e.to_string()))?;
        let mut st = FlowState::at_rest(&layer);
        copy_layer(grid, state, &layer, &mut st, false);
        let mut report = solve_coupled(&layer, params, &mut st, tolerance, max_iterations);
        copy_layer(grid, state, &layer, &mut st, true);
        if let Ok(r) = report.as_mut() {
            r.one_layer = true;
        }
        return report;
    }
    solve_coupled(grid, params, state, tolerance, max_iterations)
}

fn z_invariant(grid: &FluidGrid, params: &FlowParams, state: &FlowState) -> bool {
    let inflow_z = grid
        .sides
        .iter()
        .flatten()
        .any(|s| matches!(s, Side::Inlet(v) if v[2] != 0.0));
    if !grid.periodic[2]
        || !grid.solids.is_z_invariant()
        || inflow_z
        || params.driving_gradient[2] != 0.0
    {
        return false;
    }
    let cl = &grid.cells.layout;
    let mut uniform = true;
    cl.for_each_real(|r| {
        let p0 = cl.index([r[0], r[1], 0]);
        uniform &= state.eps[cl.index(r)] == state.eps[p0];
    });
    for c in 0..3 {
        let l = &grid.faces[c].layout;
        l.for_each_real(|r| {
            uniform &= state.source[c][l.index(r)] == state.source[c][l.index([r[0], r[1], 0])]
                && (c < 2 || state.source[c][l.index(r)] == 0.0)
        });
    }
    uniform
}

/// Copies layer z = 0 of `full` into the one-layer `layer` state (`back = false`), or the
/// one-layer solution into every layer of `full` (`back = true`, w = 0).
fn copy_layer(
    grid: &FluidGrid,
    full: &mut FlowState,
    layer: &FluidGrid,
    one: &mut FlowState,
    back: bool,
) {
    for c in 0..3 {
        let (fl, ll) = (&grid.faces[c].layout, &layer.faces[c].layout);
        fl.for_each_real(|r| {
            let (p, q) = (fl.index(r), ll.index([r[0], r[1], 0]));
            if back {
                if grid.faces[c].kind[p] == NodeKind::Active {
                    full.u[c][p] = if c == 2 { 0.0 } else { one.u[c][q] };
                }
            } else if r[2] == 0 {
                one.u[c][q] = full.u[c][p];
            }
        });
    }
    let (fl, ll) = (&grid.cells.layout, &layer.cells.layout);
    fl.for_each_real(|r| {
        let (p, q) = (fl.index(r), ll.index([r[0], r[1], 0]));
        if back {
            full.p[p] = one.p[q];
        } else if r[2] == 0 {
            one.p[q] = full.p[p];
            one.eps[q] = full.eps[p];
        }
    });
    if back {
        full.fill_ghosts(grid);
    } else {
        for c in 0..3 {
            let (fl, ll) = (&grid.faces[c].layout, &layer.faces[c].layout);
            fl.for_each_real(|r| {
                if r[2] == 0 {
                    one.source[c][ll.index([r[0], r[1], 0])] = full.source[c][fl.index(r)];
                }
            });
        }
        one.fill_ghosts(layer);
    }
}

/// The coupled solve on `grid` itself.
fn solve_coupled(
    grid: &FluidGrid,
    params: &FlowParams,
    state: &mut FlowState,
    tolerance: f64,
    max_iterations: u32,
) -> Result<SteadyReport, SteadyError> {
    state.fill_ghosts(grid);
    let sys = System::new(grid, params);
    let mut x = sys.gather(state);
    let mut report = SteadyReport {
        iterations: 0,
        factorizations: 0,
        residuals: Vec::new(),
        converged: false,
        unknowns: sys.n,
        one_layer: false,
    };
    let mut symbolic: Option<SymbolicLu<usize>> = None;
    let mut lu: Option<Lu<usize, f64>> = None;
    let mut last = f64::INFINITY;
    let mut refactor = true;
    loop {
        let (t, b) = sys.assemble(params, state, &x);
        let m = SparseColMat::try_new_from_triplets(sys.n, sys.n, &t)
            .map_err(|e| SteadyError::Build(format!("{e:?}")))?;
        let r = residual(&m, &x, &b);
        let bmax = max_abs(&b);
        let res = max_abs(&r) / if bmax > 0.0 { bmax } else { 1.0 };
        report.residuals.push(res);
        tracing::debug!(
            iteration = report.iterations,
            residual = res,
            "steady solve"
        );
        if res < tolerance {
            report.converged = true;
            break;
        }
        if report.iterations >= max_iterations {
            break;
        }
        // Defect correction reuses the factors while it contracts fast enough.
        if res > 0.25 * last {
            refactor = true;
        }
        if refactor || lu.is_none() {
            let sym = match &symbolic {
                Some(s) => s.clone(),
                None => {
                    let s = SymbolicLu::try_new(m.symbolic())
                        .map_err(|e| SteadyError::Factorization(format!("{e:?}")))?;
                    symbolic = Some(s.clone());
                    s
                }
            };
            lu = Some(
                Lu::try_new_with_symbolic(sym, m.as_ref())
                    .map_err(|e| SteadyError::Factorization(format!("{e:?}")))?,
            );
            report.factorizations += 1;
            refactor = false;
        }
        let mut dx = Mat::from_fn(sys.n, 1, |i, _| r[i]);
        lu.as_ref().unwrap().solve_in_place(dx.as_mut());
        for (i, xi) in x.iter_mut().enumerate() {
            *xi += dx[(i, 0)];
        }
        sys.scatter(&x, state);
        report.iterations += 1;
        last = res;
    }
    sys.scatter(&x, state);
    if !report.converged {
        return Err(SteadyError::NoConvergence {
            residual: report.final_residual(),
            iterations: report.iterations,
            tolerance,
        });
    }
    Ok(report)
}

/// The transient scheme's explicit right-hand side, through the steady assembly: b - A(u) x
/// per velocity unknown, unscaled (m/s^2). For consistency tests.
pub fn momentum_residual(
    grid: &FluidGrid,
    params: &FlowParams,
    state: &FlowState,
) -> [Vec<f64>; 3] {
    let mut st = state.clone();
    st.fill_ghosts(grid);
    let sys = System::new(grid, params);
    let x = sys.gather(&st);
    let (t, b) = sys.assemble(params, &st, &x);
    let m = SparseColMat::try_new_from_triplets(sys.n, sys.n, &t).expect("assembly");
    let r = residual(&m, &x, &b);
    core::array::from_fn(|c| {
        let f = &grid.faces[c];
        let mut out = vec![0.0; f.layout.len];
        for (p, &u) in f.unknown.iter().enumerate() {
            if u != NONE {
                out[p] = r[sys.offset[c] + u as usize] / sys.row_m;
            }
        }
        out
    })
}
