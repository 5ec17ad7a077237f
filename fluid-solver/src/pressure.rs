//! The pressure equation M phi = r, with M = -D G the symmetric positive definite Laplacian of
//! the MAC grid weighted by open face areas (and by the face fluid fraction, for two-way
//! coupling). Solved by faer's sparse Cholesky with the symbolic/numeric split: the symbolic
//! analysis (AMD ordering, elimination tree, supernodes) is done once per grid; the numeric
//! factorisation is redone only when the coefficients change; solves reuse it.
//!
//! In two-way coupling the coefficients change whenever the fluid fraction in use is replaced.
//! A numeric factorisation costs about 17 solves with the factor on the paper's grid, so a
//! small change keeps the factor and solves the *current* matrix by conjugate gradients
//! preconditioned with it, to [`CG_TOLERANCE`]. The factor is renewed when the coefficients
//! moved by more than [`REFACTOR_CHANGE`] relative, or once the solves CG needed beyond a
//! direct one cost more than a factorisation ([`REFACTOR_SOLVES`]): never much worse than
//! refactorising every time, much cheaper when changes are rare or small. The choice depends on
//! solve counts only, so runs stay bitwise reproducible.
//!
//! `fluid.finite_volume.pressure_solver = "multigrid-cg"` solves instead by CG preconditioned
//! with a multigrid V-cycle ([`crate::multigrid`]) to the same [`CG_TOLERANCE`]; a change of
//! the coefficients rebuilds the hierarchy, with no factorisation.

use crate::grid::{FluidGrid, NodeKind};
use crate::multigrid::Multigrid;
use cfddem_scene::PressureSolverKind;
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
    #[error("the multigrid-preconditioned pressure CG did not converge: |r|/|b| = {relative_residual:.3e} after {iterations} iterations (tolerance {CG_TOLERANCE:e}); set fluid.finite_volume.pressure_solver = \"cholesky\"")]
    NoConvergence {
        iterations: u32,
        relative_residual: f64,
    },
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

/// Largest relative change of a face weight since the factorisation that is still solved with
/// the old factor as a CG preconditioner.
pub const REFACTOR_CHANGE: f64 = 0.2;
/// Solves with the factor beyond the one a direct solve needs, since the last factorisation,
/// above which the next update refactorises: a numeric factorisation costs about 17 solves on
/// the paper's grid (26 ms against 1.5 ms, `FLUID_BENCH_GRIDS=20 cargo bench -p fluid-solver
/// --bench fluid`). Paying for CG until it has cost one factorisation, then refactorising, is
/// never more than twice the cost of the best choice made in hindsight (the rent-or-buy rule).
pub const REFACTOR_SOLVES: u32 = 16;
/// CG stops at |r| <= CG_TOLERANCE |b| (round-off of the direct solve is ~1e-15).
pub const CG_TOLERANCE: f64 = 1e-13;
const CG_MAX_ITERATIONS: u32 = 500;

/// What a [`PressureSolver`] carries from one solve to the next, for checkpoints. The matrices
/// and the factor are rebuilt from the weights on restore: assembly and the numeric
/// factorisation are deterministic, so the rebuilt factor has the same bits.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub enum PressureCheckpoint {
    Cholesky(CholeskyCheckpoint),
    /// The matrix and its hierarchy are rebuilt from the weights on restore (deterministic).
    MultigridCg {
        weights: Vec<f64>,
        last_cg_iterations: u32,
        rebuilds: u64,
    },
}

/// The state of a [`CholeskyPressure`] (see [`PressureCheckpoint`]).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct CholeskyCheckpoint {
    weights: Vec<f64>,
    current_weights: Vec<f64>,
    /// Whether the current matrix differs from the factorised one (CG).
    has_current: bool,
    last_cg_iterations: u32,
    extra_solves_since_factor: u32,
    factorizations: u64,
}

/// The pressure solver of one grid, as `fluid.finite_volume.pressure_solver` chooses.
pub enum PressureSolver {
    Cholesky(Box<CholeskyPressure>),
    MultigridCg(Box<MultigridPressure>),
}

impl PressureSolver {
    /// Builds the solver of `kind` for the matrix of `weights` (see [`face_weights`]).
    pub fn new(
        grid: &FluidGrid,
        weights: &[Vec<f64>; 3],
        kind: PressureSolverKind,
    ) -> Result<Self, PressureError> {
        Ok(match kind {
            PressureSolverKind::Cholesky => {
                PressureSolver::Cholesky(Box::new(CholeskyPressure::new(grid, weights)?))
            }
            PressureSolverKind::MultigridCg => {
                PressureSolver::MultigridCg(Box::new(MultigridPressure::new(grid, weights)?))
            }
        })
    }

    /// Takes new coefficients. Returns whether a numeric factorisation ran (never with
    /// multigrid, which rebuilds its hierarchy instead).
    pub fn update(
        &mut self,
        grid: &FluidGrid,
        weights: &[Vec<f64>; 3],
    ) -> Result<bool, PressureError> {
        match self {
            PressureSolver::Cholesky(s) => s.update(grid, weights),
            PressureSolver::MultigridCg(s) => s.update(grid, weights).map(|_| false),
        }
    }

    /// Solves M phi = rhs in place (`rhs` indexed by pressure unknown).
    pub fn solve(&mut self, rhs: &mut [f64]) -> Result<(), PressureError> {
        match self {
            PressureSolver::Cholesky(s) => {
                s.solve(rhs);
                Ok(())
            }
            PressureSolver::MultigridCg(s) => s.solve(rhs),
        }
    }

    /// See [`CholeskyPressure::renew_if_slow`]; multigrid never renews.
    pub fn renew_if_slow(&mut self) -> Result<bool, PressureError> {
        match self {
            PressureSolver::Cholesky(s) => s.renew_if_slow(),
            PressureSolver::MultigridCg(_) => Ok(false),
        }
    }

    /// Rebuilds what a change of coefficients rebuilds, now (benchmarks): the numeric
    /// factorisation, or the multigrid hierarchy.
    pub fn refactorize(&mut self) -> Result<(), PressureError> {
        match self {
            PressureSolver::Cholesky(s) => s.refactorize(),
            PressureSolver::MultigridCg(s) => s.rebuild(),
        }
    }

    pub fn checkpoint(&self) -> PressureCheckpoint {
        match self {
            PressureSolver::Cholesky(s) => PressureCheckpoint::Cholesky(s.checkpoint()),
            PressureSolver::MultigridCg(s) => PressureCheckpoint::MultigridCg {
                weights: s.weights.clone(),
                last_cg_iterations: s.last_cg_iterations,
                rebuilds: s.rebuilds,
            },
        }
    }

    /// Takes the state of a checkpoint of a solver of the same grid and kind.
    pub fn restore(
        &mut self,
        grid: &FluidGrid,
        c: PressureCheckpoint,
    ) -> Result<(), PressureError> {
        match (self, c) {
            (PressureSolver::Cholesky(s), PressureCheckpoint::Cholesky(c)) => s.restore(grid, c),
            (
                PressureSolver::MultigridCg(s),
                PressureCheckpoint::MultigridCg {
                    weights,
                    last_cg_iterations,
                    rebuilds,
                },
            ) => {
                s.update(grid, &unflatten(grid, &weights)?)?;
                s.last_cg_iterations = last_cg_iterations;
                s.rebuilds = rebuilds;
                Ok(())
            }
            _ => Err(PressureError::Build(
                "the checkpoint was written with another fluid.finite_volume.pressure_solver"
                    .into(),
            )),
        }
    }

    /// CG iterations of the last solve (0: a direct solve with the factor).
    pub fn last_cg_iterations(&self) -> u32 {
        match self {
            PressureSolver::Cholesky(s) => s.last_cg_iterations,
            PressureSolver::MultigridCg(s) => s.last_cg_iterations,
        }
    }

    /// Numeric factorisations so far (multigrid: 0).
    pub fn factorizations(&self) -> u64 {
        match self {
            PressureSolver::Cholesky(s) => s.factorizations,
            PressureSolver::MultigridCg(_) => 0,
        }
    }

    pub fn unknowns(&self) -> usize {
        match self {
            PressureSolver::Cholesky(s) => s.unknowns(),
            PressureSolver::MultigridCg(s) => s.mg.unknowns(),
        }
    }

    /// Entries of the Cholesky factor (multigrid: of the matrices of all levels).
    pub fn factor_nonzeros(&self) -> usize {
        match self {
            PressureSolver::Cholesky(s) => s.factor_nonzeros(),
            PressureSolver::MultigridCg(s) => s.mg.entries(),
        }
    }
}

/// The `multigrid-cg` pressure solver: CG preconditioned with a V-cycle ([`Multigrid`]).
pub struct MultigridPressure {
    mg: Multigrid,
    /// Column pointers of the lower triangle, to check that new weights keep the pattern.
    col_ptr: Vec<u32>,
    /// The weights of the current matrix.
    weights: Vec<f64>,
    /// CG iterations of the last solve.
    pub last_cg_iterations: u32,
    /// Hierarchy rebuilds after the first build.
    pub rebuilds: u64,
}

impl MultigridPressure {
    pub fn new(grid: &FluidGrid, weights: &[Vec<f64>; 3]) -> Result<Self, PressureError> {
        let (matrix, flat, _) = assemble(grid, weights)?;
        let coords: Vec<[usize; 3]> = grid
            .cells
            .cell_of
            .iter()
            .map(|&c| grid.cells.layout.coords(c as usize).map(|x| x as usize))
            .collect();
        let mg = Multigrid::new(&matrix, &coords, grid.n).ok_or_else(not_spd)?;
        Ok(MultigridPressure {
            mg,
            col_ptr: matrix.symbolic().col_ptr().to_vec(),
            weights: flat,
            last_cg_iterations: 0,
            rebuilds: 0,
        })
    }

    /// Takes new coefficients (the same active faces) and rebuilds the hierarchy if they
    /// differ. Returns whether it did.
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
        if matrix.symbolic().col_ptr() != self.col_ptr.as_slice() {
            return Err(PressureError::Build(
                "new face weights open or close faces; the pressure pattern is fixed per grid"
                    .into(),
            ));
        }
        if !self.mg.set_values(matrix.val()) {
            return Err(not_spd());
        }
        self.weights = flat;
        self.rebuilds += 1;
        Ok(true)
    }

    /// The hierarchy (tests look at its V-cycle).
    pub fn multigrid(&mut self) -> &mut Multigrid {
        &mut self.mg
    }

    /// Rebuilds the hierarchy from the current matrix (benchmarks measure what it costs).
    pub fn rebuild(&mut self) -> Result<(), PressureError> {
        // The level matrices are rebuilt from the finest one's entries; the finest stays.
        if !self.mg.rebuild() {
            return Err(not_spd());
        }
        self.rebuilds += 1;
        Ok(())
    }

    pub fn solve(&mut self, rhs: &mut [f64]) -> Result<(), PressureError> {
        match self.mg.solve(rhs, CG_TOLERANCE, CG_MAX_ITERATIONS) {
            Ok(it) => {
                self.last_cg_iterations = it;
                Ok(())
            }
            Err(e) => Err(PressureError::NoConvergence {
                iterations: e.iterations,
                relative_residual: e.relative_residual,
            }),
        }
    }
}

fn not_spd() -> PressureError {
    PressureError::NotPositiveDefinite("coarsest multigrid level".into())
}

/// The per-component face weights of a flattened weight vector of `grid`.
fn unflatten(grid: &FluidGrid, flat: &[f64]) -> Result<[Vec<f64>; 3], PressureError> {
    let lens: [usize; 3] = core::array::from_fn(|k| grid.faces[k].layout.len);
    if flat.len() != lens.iter().sum::<usize>() {
        return Err(PressureError::Build(format!(
            "checkpoint has {} face weights, this grid {}",
            flat.len(),
            lens.iter().sum::<usize>()
        )));
    }
    let (a, rest) = flat.split_at(lens[0]);
    let (b, c) = rest.split_at(lens[1]);
    Ok([a.to_vec(), b.to_vec(), c.to_vec()])
}

/// The `cholesky` pressure solver of one grid.
pub struct CholeskyPressure {
    n: usize,
    /// Lower triangle of the factorised M.
    pattern: SparseColMat<u32, f64>,
    /// Lower triangle of the current M when it differs from the factorised one (CG).
    current: Option<SparseColMat<u32, f64>>,
    /// CG iterations of the last solve (0: direct).
    pub last_cg_iterations: u32,
    /// Solves with the factor beyond one per solve, since the last factorisation.
    extra_solves_since_factor: u32,
    cg: [Vec<f64>; 4],
    symbolic: SymbolicCholesky<u32>,
    factor: Vec<f64>,
    mem: MemBuffer,
    rhs: Mat<f64>,
    /// The weights of the current factorisation, to detect changes.
    weights: Vec<f64>,
    /// The weights of the current matrix.
    current_weights: Vec<f64>,
    /// The cell whose pressure is pinned when no Dirichlet condition fixes the level: the
    /// matrix is M + w e_p e_p^T, whose solution for a compatible right-hand side (zero sum)
    /// has phi_p = 0 and solves M phi = rhs.
    pub pinned: Option<usize>,
    /// How often the numeric factorisation has run.
    pub factorizations: u64,
}

impl CholeskyPressure {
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
        let mut s = CholeskyPressure {
            n,
            factor: vec![0.0; symbolic.len_val()],
            pattern: matrix,
            symbolic,
            mem,
            rhs: Mat::zeros(n, 1),
            current: None,
            last_cg_iterations: 0,
            extra_solves_since_factor: 0,
            cg: core::array::from_fn(|_| vec![0.0; n]),
            current_weights: flat.clone(),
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

    /// Updates the coefficients. A small change keeps the factorisation, which then
    /// preconditions CG on the new matrix; a large one (or a slow last CG) refactorises
    /// (numeric only). Returns whether a factorisation ran.
    pub fn update(
        &mut self,
        grid: &FluidGrid,
        weights: &[Vec<f64>; 3],
    ) -> Result<bool, PressureError> {
        let flat: Vec<f64> = weights.iter().flatten().copied().collect();
        if flat == self.current_weights {
            return Ok(false);
        }
        let (matrix, flat, _) = assemble(grid, weights)?;
        // Same grid, same active faces: the pattern is unchanged, only the values.
        assert_eq!(
            matrix.symbolic().col_ptr(),
            self.pattern.symbolic().col_ptr()
        );
        let change = flat
            .iter()
            .zip(&self.weights)
            .map(|(a, b)| {
                if *b != 0.0 {
                    (a - b).abs() / b
                } else {
                    (a != b) as u8 as f64
                }
            })
            .fold(0.0, f64::max);
        self.current_weights = flat;
        if change <= REFACTOR_CHANGE && self.extra_solves_since_factor <= REFACTOR_SOLVES {
            self.current = (change > 0.0).then_some(matrix);
            return Ok(false);
        }
        self.pattern = matrix;
        self.current = None;
        self.weights = self.current_weights.clone();
        self.factorize()?;
        self.extra_solves_since_factor = 0;
        Ok(true)
    }

    pub fn checkpoint(&self) -> CholeskyCheckpoint {
        CholeskyCheckpoint {
            weights: self.weights.clone(),
            current_weights: self.current_weights.clone(),
            has_current: self.current.is_some(),
            last_cg_iterations: self.last_cg_iterations,
            extra_solves_since_factor: self.extra_solves_since_factor,
            factorizations: self.factorizations,
        }
    }

    /// Takes the state of a checkpoint of a solver of the same grid: reassembles the factorised
    /// and the current matrix from their weights and refactorises (one numeric factorisation).
    pub fn restore(
        &mut self,
        grid: &FluidGrid,
        c: CholeskyCheckpoint,
    ) -> Result<(), PressureError> {
        let unflatten = |flat: &[f64]| unflatten(grid, flat);
        let (factored, weights, _) = assemble(grid, &unflatten(&c.weights)?)?;
        self.current = if c.has_current {
            Some(assemble(grid, &unflatten(&c.current_weights)?)?.0)
        } else {
            None
        };
        self.pattern = factored;
        self.weights = weights;
        self.current_weights = c.current_weights;
        self.factorize()?;
        self.last_cg_iterations = c.last_cg_iterations;
        self.extra_solves_since_factor = c.extra_solves_since_factor;
        self.factorizations = c.factorizations;
        Ok(())
    }

    /// Refactorises the current matrix now (benchmarks measure what a renewal costs).
    pub fn refactorize(&mut self) -> Result<(), PressureError> {
        if let Some(current) = self.current.take() {
            self.pattern = current;
            self.weights = self.current_weights.clone();
        }
        self.extra_solves_since_factor = 0;
        self.factorize()
    }

    /// Refactorises the current matrix once the CG iterations since the last factorisation
    /// cost more than a factorisation. Returns whether it did.
    pub fn renew_if_slow(&mut self) -> Result<bool, PressureError> {
        if self.extra_solves_since_factor <= REFACTOR_SOLVES {
            return Ok(false);
        }
        let Some(current) = self.current.take() else {
            return Ok(false);
        };
        self.pattern = current;
        self.weights = self.current_weights.clone();
        self.factorize()?;
        self.extra_solves_since_factor = 0;
        Ok(true)
    }

    /// Solves with the factor: `rhs` holds b in, x = L^-T L^-1 b out.
    fn factor_solve(&mut self, rhs: &mut [f64]) {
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

    pub fn unknowns(&self) -> usize {
        self.n
    }

    pub fn factor_nonzeros(&self) -> usize {
        self.factor.len()
    }

    /// Solves M phi = rhs in place (`rhs` indexed by pressure unknown): directly with the
    /// factor, or by CG preconditioned with it when M moved since the factorisation.
    pub fn solve(&mut self, rhs: &mut [f64]) {
        assert_eq!(rhs.len(), self.n);
        if self.current.is_none() {
            self.factor_solve(rhs);
            self.last_cg_iterations = 0;
            return;
        }
        let [mut x, mut r, mut z, mut q] = std::mem::take(&mut self.cg);
        let b_norm = rhs.iter().map(|v| v * v).sum::<f64>().sqrt();
        // x0 = P^-1 b: the old matrix's solution, already close.
        x.copy_from_slice(rhs);
        self.factor_solve(&mut x);
        let m = self.current.as_ref().expect("current matrix");
        sym_lower_mul(m, &x, &mut q);
        for i in 0..self.n {
            r[i] = rhs[i] - q[i];
        }
        z.copy_from_slice(&r);
        self.factor_solve(&mut z);
        let mut d = z.clone();
        let mut rz: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
        let mut iterations = 0;
        // Two solves with the factor so far (x0 and z0); each iteration adds one, except the
        // last: convergence is checked before its preconditioner solve.
        let mut solves = 2;
        let converged =
            |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>().sqrt() <= CG_TOLERANCE * b_norm;
        if !converged(&r) && rz != 0.0 {
            while iterations < CG_MAX_ITERATIONS {
                iterations += 1;
                let m = self.current.as_ref().expect("current matrix");
                sym_lower_mul(m, &d, &mut q);
                let alpha = rz / d.iter().zip(&q).map(|(a, b)| a * b).sum::<f64>();
                for i in 0..self.n {
                    x[i] += alpha * d[i];
                    r[i] -= alpha * q[i];
                }
                if converged(&r) {
                    break;
                }
                z.copy_from_slice(&r);
                self.factor_solve(&mut z);
                solves += 1;
                let rz_new: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
                if rz_new == 0.0 {
                    break;
                }
                let beta = rz_new / rz;
                rz = rz_new;
                for i in 0..self.n {
                    d[i] = z[i] + beta * d[i];
                }
            }
        }
        rhs.copy_from_slice(&x);
        self.last_cg_iterations = iterations;
        self.extra_solves_since_factor += solves - 1;
        self.cg = [x, r, z, q];
    }
}

/// y = M x for a symmetric M stored as its lower triangle (CSC).
fn sym_lower_mul(m: &SparseColMat<u32, f64>, x: &[f64], y: &mut [f64]) {
    y.fill(0.0);
    let col_ptr = m.symbolic().col_ptr();
    let row_idx = m.symbolic().row_idx();
    let val = m.val();
    for j in 0..x.len() {
        let (a, b) = (col_ptr[j] as usize, col_ptr[j + 1] as usize);
        for k in a..b {
            let i = row_idx[k] as usize;
            let v = val[k];
            y[i] += v * x[j];
            if i != j {
                y[j] += v * x[i];
            }
        }
    }
}

/// Lower triangle of M, the flattened weights, and the pinned cell if M alone is singular.
type Assembled = (SparseColMat<u32, f64>, Vec<f64>, Option<usize>);

fn assemble(grid: &FluidGrid, weights: &[Vec<f64>; 3]) -> Result<Assembled, PressureError> {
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
