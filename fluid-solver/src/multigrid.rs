//! Multigrid-preconditioned conjugate gradients for the pressure matrix M (docs/FLUID.md,
//! "Pressure solve"): the solver of `fluid.finite_volume.pressure_solver = "multigrid-cg"`.
//!
//! The hierarchy is geometric aggregation of the cell grid: the pressure unknowns of each 2 x 2
//! x 2 block of cells (2 x 2 once an axis has one cell left) form one coarse unknown, the
//! prolongation P is piecewise constant, and each coarse matrix is the Galerkin product
//! P^T A P, which for piecewise-constant P is the sum of the fine entries over pairs of
//! aggregates. The aggregates depend only on the grid, so when the face weights change the
//! hierarchy is rebuilt by one pass over the entries of every level (a precomputed map from each
//! fine entry to its coarse entry) and a dense Cholesky factorisation of the coarsest matrix
//! (at most [`COARSEST`] unknowns): no sparse factorisation.
//!
//! The V-cycle smooths with forward Gauss-Seidel before the coarse correction and backward
//! Gauss-Seidel after it, the same number of sweeps: the post-smoother is the adjoint of the
//! pre-smoother, so the cycle is a symmetric operator, as preconditioned CG requires. It is
//! positive definite for two levels with an exact coarse solve (Gauss-Seidel converges for an
//! SPD matrix, and the coarse correction, scaled by [`OVERCORRECTION`] < 2, is a contraction in
//! the energy norm); for the whole cycle a test checks it. Everything runs
//! sequentially in a fixed order, so the results do not depend on the machine's threads.

use faer::sparse::SparseColMat;

/// Largest coarsest level, solved by dense Cholesky (its factorisation, n^3 / 3 flops, stays
/// below a tenth of a millisecond).
pub const COARSEST: usize = 100;
/// Gauss-Seidel sweeps before and after each coarse correction: on the paper's 20 um grid 2
/// sweeps take 20 CG iterations, 1 sweep 31, for about the same time per solve (measured with
/// `benches/pressure.rs` while choosing it).
pub const SWEEPS: usize = 2;
/// Factor on the coarse correction. A piecewise-constant prolongation represents a smooth error
/// by a staircase whose energy is too large, so the plain correction falls short; scaling it
/// up (over-correction, docs/FLUID.md "Pressure solve") took the CG iterations on the 20 um pack
/// from 51 to 20 (1.5: 28). Below 2 a two-level cycle with an exact coarse solve stays positive
/// definite (the scaled correction is a contraction in the energy norm); for the recursive
/// cycle the test on the V-cycle checks positivity.
pub const OVERCORRECTION: f64 = 1.8;

/// A symmetric sparse matrix stored whole, row by row (columns sorted).
#[derive(Debug, Clone)]
struct Csr {
    ptr: Vec<u32>,
    col: Vec<u32>,
    val: Vec<f64>,
    /// Position of the diagonal entry of each row.
    diag: Vec<u32>,
}

impl Csr {
    fn n(&self) -> usize {
        self.ptr.len() - 1
    }

    /// Builds the pattern from (row, col, source) triples; returns the matrix with zero values
    /// and, for each triple in the given order, the position of its entry (duplicates merge).
    fn from_triples(n: usize, mut t: Vec<(u32, u32, u32)>) -> (Csr, Vec<u32>) {
        t.sort_unstable();
        let sources = t.iter().map(|e| e.2 as usize).max().map_or(0, |m| m + 1);
        let mut to = vec![0u32; sources];
        let mut ptr = vec![0u32; n + 1];
        let mut col = Vec::new();
        let mut last = None;
        for &(r, c, s) in &t {
            if last != Some((r, c)) {
                col.push(c);
                ptr[r as usize + 1] += 1;
                last = Some((r, c));
            }
            to[s as usize] = (col.len() - 1) as u32;
        }
        for i in 0..n {
            ptr[i + 1] += ptr[i];
        }
        let diag = (0..n)
            .map(|i| {
                let (a, b) = (ptr[i] as usize, ptr[i + 1] as usize);
                (a..b).find(|&k| col[k] as usize == i).unwrap_or(a) as u32
            })
            .collect();
        let val = vec![0.0; col.len()];
        (
            Csr {
                ptr,
                col,
                val,
                diag,
            },
            to,
        )
    }

    /// y = A x.
    fn mul(&self, x: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate() {
            let (a, b) = (self.ptr[i] as usize, self.ptr[i + 1] as usize);
            let mut s = 0.0;
            for k in a..b {
                s += self.val[k] * x[self.col[k] as usize];
            }
            *yi = s;
        }
    }

    /// One Gauss-Seidel sweep on A x = b, rows ascending (`forward`) or descending; `inv_diag`
    /// holds 1 / a_ii.
    fn gauss_seidel(&self, inv_diag: &[f64], b: &[f64], x: &mut [f64], forward: bool) {
        let n = self.n();
        let mut row = |i: usize| {
            let (a, e) = (self.ptr[i] as usize, self.ptr[i + 1] as usize);
            // Two partial sums: the row's products are not one serial chain.
            let (mut s0, mut s1) = (b[i], 0.0);
            let (val, col) = (&self.val[a..e], &self.col[a..e]);
            let mut k = 0;
            while k + 1 < val.len() {
                s0 -= val[k] * x[col[k] as usize];
                s1 -= val[k + 1] * x[col[k + 1] as usize];
                k += 2;
            }
            if k < val.len() {
                s0 -= val[k] * x[col[k] as usize];
            }
            x[i] += (s0 + s1) * inv_diag[i];
        };
        if forward {
            (0..n).for_each(&mut row);
        } else {
            (0..n).rev().for_each(&mut row);
        }
    }
}

/// One level below the finest: its matrix, and how it is made from the level above.
#[derive(Debug, Clone)]
struct Coarse {
    a: Csr,
    /// For each unknown of the level above, its aggregate here.
    agg: Vec<u32>,
    /// For each entry of the level above, its entry here.
    entry: Vec<u32>,
}

/// The multigrid hierarchy of one grid, and the preconditioned CG built on it.
#[derive(Debug, Clone)]
pub struct Multigrid {
    fine: Csr,
    /// For each entry of the lower-triangle CSC the pressure module assembles, its position in
    /// `fine` and that of its mirror (the same for a diagonal entry).
    from_lower: Vec<[u32; 2]>,
    coarse: Vec<Coarse>,
    /// Lower Cholesky factor of the coarsest matrix, dense, row-major.
    chol: Vec<f64>,
    /// 1 / diagonal of every level, finest first.
    inv_diag: Vec<Vec<f64>>,
    /// Scratch per level (finest first): solution, right-hand side, residual.
    work: Vec<[Vec<f64>; 3]>,
    cg: [Vec<f64>; 4],
}

/// CG on the multigrid preconditioner did not reach its tolerance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoConvergence {
    pub iterations: u32,
    /// |r| / |b| at the end.
    pub relative_residual: f64,
}

impl Multigrid {
    /// Builds the hierarchy of `m` (lower triangle, CSC, as `pressure::assemble` makes it) whose
    /// unknown u sits in cell `coords[u]` (real indices) of a grid of `dims` cells. Returns
    /// None when the coarsest matrix is not positive definite.
    pub fn new(
        m: &SparseColMat<u32, f64>,
        coords: &[[usize; 3]],
        dims: [usize; 3],
    ) -> Option<Multigrid> {
        let n = m.nrows();
        let col_ptr = m.symbolic().col_ptr();
        let row_idx = m.symbolic().row_idx();
        let mut t = Vec::with_capacity(2 * row_idx.len());
        for j in 0..n {
            for k in col_ptr[j] as usize..col_ptr[j + 1] as usize {
                let i = row_idx[k];
                t.push((i, j as u32, 2 * k as u32));
                if i as usize != j {
                    t.push((j as u32, i, 2 * k as u32 + 1));
                }
            }
        }
        let (fine, to) = Csr::from_triples(n, t);
        let from_lower = (0..row_idx.len())
            .map(|k| {
                let a = to[2 * k];
                let b = if row_idx[k] as usize == k_col(col_ptr, k) {
                    a
                } else {
                    to[2 * k + 1]
                };
                [a, b]
            })
            .collect();
        let mut coarse = Vec::new();
        let mut coords = coords.to_vec();
        let mut dims = dims;
        let mut level_n = n;
        while level_n > COARSEST {
            let level = coarse.last().map_or(&fine, |c: &Coarse| &c.a);
            let cdims = dims.map(|d| d.div_ceil(2));
            let block = |c: [usize; 3]| -> usize {
                let q: [usize; 3] = core::array::from_fn(|a| c[a] / 2);
                q[0] + cdims[0] * (q[1] + cdims[1] * q[2])
            };
            // Coarse unknowns numbered in the order of their blocks (x fastest).
            let mut id = vec![u32::MAX; cdims.iter().product()];
            for c in &coords {
                id[block(*c)] = 0;
            }
            let mut nc = 0u32;
            let mut ccoords = Vec::new();
            for (b, v) in id.iter_mut().enumerate() {
                if *v == 0 {
                    *v = nc;
                    nc += 1;
                    ccoords.push([
                        b % cdims[0],
                        (b / cdims[0]) % cdims[1],
                        b / (cdims[0] * cdims[1]),
                    ]);
                }
            }
            let agg: Vec<u32> = coords.iter().map(|c| id[block(*c)]).collect();
            if nc as usize * 10 > level_n * 9 {
                break; // no longer coarsening
            }
            let mut t = Vec::with_capacity(level.col.len());
            for i in 0..level_n {
                for k in level.ptr[i] as usize..level.ptr[i + 1] as usize {
                    t.push((agg[i], agg[level.col[k] as usize], k as u32));
                }
            }
            let (a, entry) = Csr::from_triples(nc as usize, t);
            coarse.push(Coarse { a, agg, entry });
            level_n = nc as usize;
            coords = ccoords;
            dims = cdims;
        }
        let mut work = vec![[vec![0.0; n], vec![0.0; n], vec![0.0; n]]];
        for c in &coarse {
            let k = c.a.n();
            work.push([vec![0.0; k], vec![0.0; k], vec![0.0; k]]);
        }
        let mut mg = Multigrid {
            fine,
            from_lower,
            coarse,
            chol: Vec::new(),
            inv_diag: Vec::new(),
            work,
            cg: core::array::from_fn(|_| vec![0.0; n]),
        };
        mg.set_values(m.val()).then_some(mg)
    }

    pub fn unknowns(&self) -> usize {
        self.fine.n()
    }

    /// Unknowns of every level, finest first.
    pub fn level_sizes(&self) -> Vec<usize> {
        std::iter::once(self.fine.n())
            .chain(self.coarse.iter().map(|c| c.a.n()))
            .collect()
    }

    /// Takes new values of the same pattern (the lower triangle's `val`) and rebuilds every
    /// level's matrix and the coarsest factor. Returns false when the coarsest matrix is not
    /// positive definite.
    pub fn set_values(&mut self, lower: &[f64]) -> bool {
        for (k, &v) in lower.iter().enumerate() {
            let [a, b] = self.from_lower[k];
            self.fine.val[a as usize] = v;
            self.fine.val[b as usize] = v;
        }
        self.rebuild()
    }

    /// Entries of the matrices of all levels.
    pub fn entries(&self) -> usize {
        self.fine.col.len() + self.coarse.iter().map(|c| c.a.col.len()).sum::<usize>()
    }

    /// Rebuilds the coarse matrices and the coarsest factor from the finest matrix. Returns
    /// false when the coarsest matrix is not positive definite.
    pub fn rebuild(&mut self) -> bool {
        for l in 0..self.coarse.len() {
            let (above, below) = self.coarse.split_at_mut(l);
            let fine = if l == 0 { &self.fine } else { &above[l - 1].a };
            let c = &mut below[0];
            c.a.val.fill(0.0);
            for (k, &v) in fine.val.iter().enumerate() {
                c.a.val[c.entry[k] as usize] += v;
            }
        }
        self.inv_diag = (0..=self.coarse.len())
            .map(|l| {
                let a = self.level(l);
                a.diag.iter().map(|&k| 1.0 / a.val[k as usize]).collect()
            })
            .collect();
        let last = self.coarse.last().map_or(&self.fine, |c| &c.a);
        let n = last.n();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for k in last.ptr[i] as usize..last.ptr[i + 1] as usize {
                a[i * n + last.col[k] as usize] = last.val[k];
            }
        }
        // Dense Cholesky, a = L L^T, L in the lower triangle.
        for j in 0..n {
            let mut d = a[j * n + j];
            for k in 0..j {
                d -= a[j * n + k] * a[j * n + k];
            }
            if d <= 0.0 || !d.is_finite() {
                return false;
            }
            let d = d.sqrt();
            a[j * n + j] = d;
            for i in j + 1..n {
                let mut s = a[i * n + j];
                for k in 0..j {
                    s -= a[i * n + k] * a[j * n + k];
                }
                a[i * n + j] = s / d;
            }
        }
        self.chol = a;
        true
    }

    /// x = B b, one V-cycle from x = 0 (B is the preconditioner, an approximation of A^-1).
    pub fn vcycle(&mut self, b: &[f64], x: &mut [f64]) {
        self.work[0][1].copy_from_slice(b);
        self.cycle(0);
        x.copy_from_slice(&self.work[0][0]);
    }

    fn level(&self, l: usize) -> &Csr {
        if l == 0 {
            &self.fine
        } else {
            &self.coarse[l - 1].a
        }
    }

    /// The V-cycle on level l: work[l][1] in, work[l][0] out.
    fn cycle(&mut self, l: usize) {
        if l == self.coarse.len() {
            let n = self.work[l][1].len();
            let [x, b, _] = &mut self.work[l];
            let a = &self.chol;
            for i in 0..n {
                let mut s = b[i];
                for k in 0..i {
                    s -= a[i * n + k] * x[k];
                }
                x[i] = s / a[i * n + i];
            }
            for i in (0..n).rev() {
                let mut s = x[i];
                for k in i + 1..n {
                    s -= a[k * n + i] * x[k];
                }
                x[i] = s / a[i * n + i];
            }
            return;
        }
        let mut w = std::mem::take(&mut self.work[l]);
        {
            let [x, b, r] = &mut w;
            x.fill(0.0);
            let a = self.level(l);
            for _ in 0..SWEEPS {
                a.gauss_seidel(&self.inv_diag[l], b, x, true);
            }
            a.mul(x, r);
            for (ri, bi) in r.iter_mut().zip(b.iter()) {
                *ri = bi - *ri;
            }
        }
        let agg = &self.coarse[l].agg;
        let bc = &mut self.work[l + 1][1];
        bc.fill(0.0);
        for (i, &g) in agg.iter().enumerate() {
            bc[g as usize] += w[2][i];
        }
        self.cycle(l + 1);
        {
            let xc = &self.work[l + 1][0];
            let agg = &self.coarse[l].agg;
            let [x, b, _] = &mut w;
            for (i, &g) in agg.iter().enumerate() {
                x[i] += OVERCORRECTION * xc[g as usize];
            }
            let a = self.level(l);
            for _ in 0..SWEEPS {
                a.gauss_seidel(&self.inv_diag[l], b, x, false);
            }
        }
        self.work[l] = w;
    }

    /// Solves A x = b by CG preconditioned with one V-cycle per iteration, from x = 0, until
    /// |r| <= tolerance |b| (the recurrence residual, as the factor-preconditioned CG of the
    /// pressure module). `rhs` holds b in and x out. Returns the iterations.
    pub fn solve(
        &mut self,
        rhs: &mut [f64],
        tolerance: f64,
        max_iterations: u32,
    ) -> Result<u32, NoConvergence> {
        let n = self.fine.n();
        let [mut x, mut r, mut z, mut q] = std::mem::take(&mut self.cg);
        let b_norm = norm(rhs);
        x.fill(0.0);
        r.copy_from_slice(rhs);
        let mut iterations = 0;
        let mut result = Ok(0);
        if b_norm > 0.0 {
            self.vcycle(&r, &mut z);
            let mut d = z.clone();
            let mut rz = dot(&r, &z);
            loop {
                if iterations == max_iterations {
                    result = Err(NoConvergence {
                        iterations,
                        relative_residual: norm(&r) / b_norm,
                    });
                    break;
                }
                iterations += 1;
                self.fine.mul(&d, &mut q);
                let alpha = rz / dot(&d, &q);
                for i in 0..n {
                    x[i] += alpha * d[i];
                    r[i] -= alpha * q[i];
                }
                if norm(&r) <= tolerance * b_norm {
                    result = Ok(iterations);
                    break;
                }
                self.vcycle(&r, &mut z);
                let rz_new = dot(&r, &z);
                let beta = rz_new / rz;
                rz = rz_new;
                for i in 0..n {
                    d[i] = z[i] + beta * d[i];
                }
            }
        }
        rhs.copy_from_slice(&x);
        self.cg = [x, r, z, q];
        result
    }
}

/// The column of entry k of a CSC pattern.
fn k_col(col_ptr: &[u32], k: usize) -> usize {
    col_ptr.partition_point(|&p| p as usize <= k) - 1
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}
