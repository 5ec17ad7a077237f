//! The pressure equation M phi = r, with M = -D G the symmetric positive definite Laplacian of
//! the MAC grid weighted by open face areas (and by the face fluid fraction, for two-way
//! coupling). Solved by faer's sparse Cholesky with the symbolic/numeric split: the symbolic
//! analysis (AMD ordering, elimination tree, supernodes) is done once per grid; the numeric
//! factorisation is redone only when the coefficients change; solves reuse it.

use crate::grid::{FluidGrid, NodeKind};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Par, Side};

#[derive(Debug, thiserror::Error)]
pub enum PressureError {
    #[error("pressure matrix: {0}")]
    Build(String),
    #[error("pressure matrix is not positive definite ({0}); is a fluid region enclosed with no outlet?")]
    NotPositiveDefinite(String),
}

/// Face weights of the pressure matrix, per component and padded face node (m): open area *
/// face fluid fraction / distance between the pressure nodes.
pub fn face_weights(grid: &FluidGrid, face_fraction: &[Vec<f64>; 3]) -> [Vec<f64>; 3] {
    core::array::from_fn(|c| {
        let f = &grid.faces[c];
        let mut w = vec![0.0; f.layout.len];
        for (p, wp) in w.iter_mut().enumerate() {
            if f.kind[p] != NodeKind::Active {
                continue;
            }
            let (l, r) = grid.face_cells(c, p);
            let lr = grid.cells.layout.coords(l);
            let rr = grid.cells.layout.coords(r);
            // A boundary face (outlet) is half a cell from its only pressure node.
            let boundary = !grid.periodic[c]
                && (!grid.cells.layout.is_real(lr) || !grid.cells.layout.is_real(rr));
            let dist = if boundary { 0.5 * grid.h[c] } else { grid.h[c] };
            *wp = f.open_area[p] * face_fraction[c][p] / dist;
        }
        w
    })
}

/// The pressure solver of one grid.
pub struct PressureSolver {
    n: usize,
    /// Lower triangle of M.
    pattern: SparseColMat<u32, f64>,
    symbolic: SymbolicCholesky<u32>,
    factor: Vec<f64>,
    mem: MemBuffer,
    rhs: Mat<f64>,
    /// The weights of the current factorisation, to detect changes.
    weights: Vec<f64>,
    /// The cell whose pressure is pinned when no Dirichlet condition fixes the level: the
    /// matrix is M + w e_p e_p^T, whose solution for a compatible right-hand side (zero sum)
    /// has phi_p = 0 and solves M phi = rhs.
    pub pinned: Option<usize>,
    /// How often the numeric factorisation has run.
    pub factorizations: u64,
}

impl PressureSolver {
    /// Analyses the pattern and factorises with `weights` (see [`face_weights`]).
    pub fn new(grid: &FluidGrid, weights: &[Vec<f64>; 3]) -> Result<Self, PressureError> {
        let (matrix, flat, pinned) = assemble(grid, weights)?;
        // NOTE: measured on the paper's 20 um grid (19k unknowns, 0.67M factor entries), the
        // simplicial factor with u32 indices solves in ~1.0 ms against ~1.6 ms for the
        // supernodal one with relaxed supernodes: its supernodes are too small to pay off.
        // On larger grids (10 um: 126k unknowns) the solves cost the same and the supernodal
        // numeric factorisation is 5x faster, so faer chooses there.
        let threshold = if matrix.nrows() < 50_000 {
            SupernodalThreshold::FORCE_SIMPLICIAL
        } else {
            SupernodalThreshold::AUTO
        };
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: threshold,
            ..Default::default()
        };
        let symbolic = factorize_symbolic_cholesky(
            matrix.symbolic(),
            Side::Lower,
            SymmetricOrdering::<u32>::Amd,
            params,
        )
        .map_err(|e| PressureError::Build(format!("{e:?}")))?;
        let n = matrix.nrows();
        let mem = MemBuffer::new(StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]));
        let mut s = PressureSolver {
            n,
            factor: vec![0.0; symbolic.len_val()],
            pattern: matrix,
            symbolic,
            mem,
            rhs: Mat::zeros(n, 1),
            weights: flat,
            pinned,
            factorizations: 0,
        };
        s.factorize()?;
        Ok(s)
    }

    fn factorize(&mut self) -> Result<(), PressureError> {
        self.symbolic
            .factorize_numeric_llt(
                &mut self.factor,
                self.pattern.as_ref(),
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .map_err(|e| PressureError::NotPositiveDefinite(format!("{e:?}")))?;
        self.factorizations += 1;
        Ok(())
    }

    /// Updates the coefficients; refactorises (numeric only) only if they changed.
    /// Returns whether a factorisation ran.
    pub fn update(
        &mut self,
        grid: &FluidGrid,
        weights: &[Vec<f64>; 3],
    ) -> Result<bool, PressureError> {
        let flat: Vec<f64> = weights.iter().flatten().copied().collect();
        if flat == self.weights {
            return Ok(false);
        }
        let (matrix, flat, _) = assemble(grid, weights)?;
        // Same grid, same active faces: the pattern is unchanged, only the values.
        assert_eq!(
            matrix.symbolic().col_ptr(),
            self.pattern.symbolic().col_ptr()
        );
        self.pattern = matrix;
        self.weights = flat;
        self.factorize()?;
        Ok(true)
    }

    pub fn unknowns(&self) -> usize {
        self.n
    }

    pub fn factor_nonzeros(&self) -> usize {
        self.factor.len()
    }

    /// Solves M phi = rhs in place (`rhs` indexed by pressure unknown).
    pub fn solve(&mut self, rhs: &mut [f64]) {
        assert_eq!(rhs.len(), self.n);
        let mut col = self.rhs.as_mut();
        for (i, v) in rhs.iter().enumerate() {
            col[(i, 0)] = *v;
        }
        LltRef::new(&self.symbolic, &self.factor).solve_in_place_with_conj(
            faer::Conj::No,
            self.rhs.as_mut(),
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
        for (i, v) in rhs.iter_mut().enumerate() {
            *v = self.rhs[(i, 0)];
        }
    }
}

/// Lower triangle of M, the flattened weights, and the pinned cell if M alone is singular.
fn assemble(
    grid: &FluidGrid,
    weights: &[Vec<f64>; 3],
) -> Result<(SparseColMat<u32, f64>, Vec<f64>, Option<usize>), PressureError> {
    let cells = &grid.cells;
    let n = cells.cell_of.len();
    let mut diag = vec![0.0; n];
    let mut t = Vec::new();
    let mut dirichlet = false;
    for (c, w) in weights.iter().enumerate() {
        for (p, &wp) in w.iter().enumerate() {
            if wp == 0.0 {
                continue;
            }
            let (l, r) = grid.face_cells(grid.faces[c].axis, p);
            let unknown_of = |q: usize| -> Option<usize> {
                let rq = cells.layout.coords(q);
                let q = if cells.layout.is_real(rq) {
                    q
                } else if grid.periodic[c] {
                    let mut w = rq;
                    w[c] = rq[c].rem_euclid(grid.n[c] as isize);
                    cells.layout.index(w)
                } else {
                    return None;
                };
                let u = cells.unknown[q];
                (u != crate::grid::NONE).then_some(u as usize)
            };
            match (unknown_of(l), unknown_of(r)) {
                (Some(a), Some(b)) if a != b => {
                    diag[a] += wp;
                    diag[b] += wp;
                    t.push(Triplet::new(a.max(b) as u32, a.min(b) as u32, -wp));
                }
                (Some(_), Some(_)) => {} // a periodic axis of one cell: no coupling
                (Some(a), None) | (None, Some(a)) => {
                    diag[a] += wp;
                    dirichlet = true;
                }
                (None, None) => {
                    return Err(PressureError::Build(format!(
                        "active face {p} of component {c} has no pressure node"
                    )))
                }
            }
        }
    }
    let pinned = (!dirichlet).then_some(0);
    if let Some(p) = pinned {
        let mean = diag.iter().sum::<f64>() / n as f64;
        diag[p] += mean;
    }
    let mut flat: Vec<f64> = weights.iter().flatten().copied().collect();
    flat.shrink_to_fit();
    for (i, d) in diag.into_iter().enumerate() {
        t.push(Triplet::new(i as u32, i as u32, d));
    }
    let m = SparseColMat::try_new_from_triplets(n, n, &t)
        .map_err(|e| PressureError::Build(format!("{e:?}")))?;
    Ok((m, flat, pinned))
}
