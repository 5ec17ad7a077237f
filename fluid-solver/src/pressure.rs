//! The pressure equation M phi = r, with M = -D G the symmetric positive definite Laplacian of
//! the MAC grid weighted by open face areas (and by the face fluid fraction, for two-way
//! coupling). Solved by faer's sparse Cholesky with the symbolic/numeric split: the symbolic
//! analysis (AMD ordering, elimination tree, supernodes) is done once per grid; the numeric
//! factorisation is redone only when the coefficients change; solves reuse it. From
//! [`SUPERNODAL_FROM`] unknowns the numeric factorisation runs in faer's supernodal layout and
//! is copied into the simplicial one, whose solves are faster on these grids.
//!
//! In two-way coupling the coefficients change whenever the fluid fraction in use is replaced.
//! A numeric factorisation costs about 17 solves with the factor on the paper's grid, so a
//! small change keeps the factor and solves the *current* matrix by conjugate gradients
//! preconditioned with it, to [`CG_TOLERANCE`]. The factor is renewed when the coefficients
//! moved by more than [`REFACTOR_CHANGE`] relative, or once the solves CG needed beyond a
//! direct one cost more than a factorisation ([`REFACTOR_SOLVES`]): never much worse than
//! refactorising every time, much cheaper when changes are rare or small. A change is also
//! factorised at once when the matrix it replaces served long enough that CG on the old factor
//! would, at the same pace, cost a factorisation before the next change: in a paper case the
//! fluid fraction is replaced every ten steps or so late in the run, and renting CG until the
//! rule above buys paid about 16 extra solves per change for nothing. The choice depends on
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
    SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Par, Side};
use std::sync::Arc;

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
    let mut w = Default::default();
    face_weights_into(grid, &face_distances(grid), face_fraction, &mut w);
    w
}

/// The distance between the pressure nodes of each active face (m; 0 elsewhere), which
/// [`face_weights`] divides by: fixed per grid.
pub fn face_distances(grid: &FluidGrid) -> [Vec<f64>; 3] {
    core::array::from_fn(|c| {
        let f = &grid.faces[c];
        let mut d = vec![0.0; f.layout.len];
        for (p, dp) in d.iter_mut().enumerate() {
            if f.kind[p] != NodeKind::Active {
                continue;
            }
            let (l, r) = grid.face_cells(c, p);
            let lr = grid.cells.layout.coords(l);
            let rr = grid.cells.layout.coords(r);
            // A boundary face (outlet) is half a cell from its only pressure node.
            let boundary = !grid.periodic[c]
                && (!grid.cells.layout.is_real(lr) || !grid.cells.layout.is_real(rr));
            *dp = if boundary { 0.5 * grid.h[c] } else { grid.h[c] };
        }
        d
    })
}

/// [`face_weights`] into `out` (resized to the faces and zeroed if it does not fit), with the
/// distances of [`face_distances`]: only the active faces are written.
pub fn face_weights_into(
    grid: &FluidGrid,
    distance: &[Vec<f64>; 3],
    face_fraction: &[Vec<f64>; 3],
    out: &mut [Vec<f64>; 3],
) {
    for c in 0..3 {
        let f = &grid.faces[c];
        let w = &mut out[c];
        if w.len() != f.layout.len {
            w.clear();
            w.resize(f.layout.len, 0.0);
        }
        for &(a, b) in &f.spans {
            let (a, b) = (a as usize, b as usize);
            let (w, area, ff, d) = (
                &mut w[a..b],
                &f.open_area[a..b],
                &face_fraction[c][a..b],
                &distance[c][a..b],
            );
            for i in 0..w.len() {
                w[i] = area[i] * ff[i] / d[i];
            }
        }
    }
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
/// Solves with the factor beyond one per solve that CG is assumed to need before any CG ran:
/// its start (x0 = P^-1 b) and first preconditioned residual, plus one iteration, is the least
/// it takes to [`CG_TOLERANCE`] after a change of one step.
const FIRST_CG_EXTRA: u32 = 2;
/// CG stops at |r| <= CG_TOLERANCE |b| (round-off of the direct solve is ~1e-15).
pub const CG_TOLERANCE: f64 = 1e-13;
const CG_MAX_ITERATIONS: u32 = 500;

/// What a [`PressureSolver`] carries from one solve to the next, for checkpoints. The matrices
/// and the factor are rebuilt from the weights on restore: assembly and the numeric
/// factorisation are deterministic, so the rebuilt factor has the same bits.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub enum PressureCheckpoint {
    /// As written before [`CholeskyPressure`] kept its change history: still read (the history
    /// starts empty), no longer written.
    Cholesky(CholeskyCheckpoint),
    /// The matrix and its hierarchy are rebuilt from the weights on restore (deterministic).
    MultigridCg {
        weights: Vec<f64>,
        last_cg_iterations: u32,
        rebuilds: u64,
    },
    /// A variant of its own, after the others, so that checkpoints written before it still
    /// decode as [`PressureCheckpoint::Cholesky`].
    CholeskyWithHistory(CholeskyCheckpoint, ChangeHistory),
    /// Taken while a new fluid fraction waited to be adopted
    /// (`fluid.finite_volume.fluid_fraction_lag_steps`): the solver's own state, the fields the
    /// transient solver adopts with it, and the weights being factorised (their factorisation
    /// is redone on restore, with the same bits).
    Deferred(
        Box<PressureCheckpoint>,
        Box<crate::flow::Adoption>,
        Vec<f64>,
    ),
}

/// How the last matrices of a [`CholeskyPressure`] were used: what its choice between CG and a
/// factorisation at the next change reads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ChangeHistory {
    /// Solves since the current matrix last changed.
    solves_since_change: u32,
    /// Solves with the factor beyond one of the last CG solve (0: none ran yet).
    last_cg_extra: u32,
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

    /// Starts the change to `weights` that [`Self::finish_deferred`] completes, while the
    /// current matrix keeps serving (`fluid.finite_volume.fluid_fraction_lag_steps`): the
    /// Cholesky factorisation runs on a thread of its own when `background`; multigrid rebuilds
    /// its hierarchy at the finish (a rebuild costs a fraction of a solve).
    pub fn begin_deferred(
        &mut self,
        weights: &[Vec<f64>; 3],
        background: bool,
    ) -> Result<(), PressureError> {
        let mut flat = Vec::new();
        copy_flat(weights, &mut flat);
        self.begin_deferred_flat(flat, background)
    }

    /// [`Self::begin_deferred`] with the weights flattened (as checkpoints hold them).
    pub(crate) fn begin_deferred_flat(
        &mut self,
        flat: Vec<f64>,
        background: bool,
    ) -> Result<(), PressureError> {
        match self {
            PressureSolver::Cholesky(s) => s.begin_deferred(flat, background),
            PressureSolver::MultigridCg(s) => {
                if s.deferred.is_some() {
                    return Err(PressureError::Build(
                        "a deferred rebuild is under way already".into(),
                    ));
                }
                s.deferred = Some(flat);
                Ok(())
            }
        }
    }

    /// Makes the change [`Self::begin_deferred`] started the current matrix. Returns whether
    /// one was under way.
    pub fn finish_deferred(&mut self, grid: &FluidGrid) -> Result<bool, PressureError> {
        match self {
            PressureSolver::Cholesky(s) => s.finish_deferred(),
            PressureSolver::MultigridCg(s) => match s.deferred.take() {
                Some(w) => {
                    s.update(grid, &unflatten(grid, &w)?)?;
                    Ok(true)
                }
                None => Ok(false),
            },
        }
    }

    /// The weights of the change under way (flattened), if any.
    pub fn deferred_weights(&self) -> Option<&[f64]> {
        match self {
            PressureSolver::Cholesky(s) => s.deferred.as_ref().map(|(_, w)| w.as_slice()),
            PressureSolver::MultigridCg(s) => s.deferred.as_deref(),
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
            PressureSolver::Cholesky(s) => {
                PressureCheckpoint::CholeskyWithHistory(s.checkpoint(), s.history)
            }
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
            (PressureSolver::Cholesky(s), PressureCheckpoint::Cholesky(c)) => {
                s.restore(grid, c)?;
                s.history = ChangeHistory::default();
                Ok(())
            }
            (PressureSolver::Cholesky(s), PressureCheckpoint::CholeskyWithHistory(c, h)) => {
                s.restore(grid, c)?;
                s.history = h;
                Ok(())
            }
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

    /// Solves with the factor since the solver was built (multigrid: 0).
    pub fn factor_solves(&self) -> u64 {
        match self {
            PressureSolver::Cholesky(s) => s.factor_solves,
            PressureSolver::MultigridCg(_) => 0,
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
    /// Where the weights go in the values of the lower triangle.
    scatter: Scatter,
    /// The values of the lower triangle of the current matrix (scratch of an update).
    lower: Vec<f64>,
    /// The weights of the current matrix.
    weights: Vec<f64>,
    /// CG iterations of the last solve.
    pub last_cg_iterations: u32,
    /// Hierarchy rebuilds after the first build.
    pub rebuilds: u64,
    /// The weights of a deferred change ([`PressureSolver::begin_deferred`]).
    deferred: Option<Vec<f64>>,
}

impl MultigridPressure {
    pub fn new(grid: &FluidGrid, weights: &[Vec<f64>; 3]) -> Result<Self, PressureError> {
        let (matrix, flat, pinned) = assemble(grid, weights)?;
        let coords: Vec<[usize; 3]> = grid
            .cells
            .cell_of
            .iter()
            .map(|&c| grid.cells.layout.coords(c as usize).map(|x| x as usize))
            .collect();
        let mg = Multigrid::new(&matrix, &coords, grid.n).ok_or_else(not_spd)?;
        Ok(MultigridPressure {
            mg,
            scatter: Scatter::new(grid, weights, &matrix, pinned),
            lower: matrix.val().to_vec(),
            weights: flat,
            last_cg_iterations: 0,
            rebuilds: 0,
            deferred: None,
        })
    }

    /// Takes new coefficients (the same active faces) and rebuilds the hierarchy if they
    /// differ. Returns whether it did.
    pub fn update(
        &mut self,
        _grid: &FluidGrid,
        weights: &[Vec<f64>; 3],
    ) -> Result<bool, PressureError> {
        if !copy_flat(weights, &mut self.weights) {
            return Ok(false);
        }
        self.scatter.fill(&self.weights, &mut self.lower)?;
        if !self.mg.set_values(&self.lower) {
            return Err(not_spd());
        }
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
    /// Lower triangle of the current M (same pattern), written in place by every update.
    current: SparseColMat<u32, f64>,
    /// Whether the current M differs from the factorised one (then solved by CG).
    has_current: bool,
    /// Where the weights go in the values of M.
    scatter: Scatter,
    /// CG iterations of the last solve (0: direct).
    pub last_cg_iterations: u32,
    /// Solves with the factor beyond one per solve, since the last factorisation.
    extra_solves_since_factor: u32,
    history: ChangeHistory,
    cg: [Vec<f64>; 5],
    symbolic: Arc<SymbolicCholesky<u32>>,
    factor: Vec<f64>,
    /// The supernodal factorisation whose values are copied into `factor` (None: `factor`
    /// is factorised in place, simplicial).
    supernodal: Option<SupernodalFactor>,
    mem: MemBuffer,
    /// What the scratch of a factorisation and a solve needs (the size of `mem`).
    scratch: StackReq,
    /// A factorisation of new weights under way while the current factor serves
    /// ([`CholeskyPressure::begin_deferred`]), and its weights.
    deferred: Option<(Deferred, Vec<f64>)>,
    /// The buffers of the next deferred factorisation (those of the last one, swapped out).
    spare: Option<Refactor>,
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
    /// Solves with the factor (pairs of triangular solves) since this solver was built: a
    /// direct solve is one, a CG solve one per preconditioning. Not checkpointed (a count of
    /// this process's work, for the cost breakdown).
    pub factor_solves: u64,
}

impl CholeskyPressure {
    /// Analyses the pattern and factorises with `weights` (see [`face_weights`]).
    pub fn new(grid: &FluidGrid, weights: &[Vec<f64>; 3]) -> Result<Self, PressureError> {
        let (matrix, flat, pinned) = assemble(grid, weights)?;
        let scatter = Scatter::new(grid, weights, &matrix, pinned);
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
        let symbolic = analyse(&matrix, threshold)?;
        let n = matrix.nrows();
        let supernodal = (threshold == SupernodalThreshold::FORCE_SIMPLICIAL
            && matrix.nrows() >= SUPERNODAL_FROM)
            .then(|| SupernodalFactor::new(&matrix, &symbolic))
            .transpose()?
            .flatten();
        let mut scratch = vec![
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ];
        if let Some(f) = &supernodal {
            scratch.push(
                f.symbolic
                    .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            );
        }
        let scratch = StackReq::any_of(&scratch);
        let mem = MemBuffer::new(scratch);
        let mut s = CholeskyPressure {
            n,
            factor: vec![0.0; symbolic.len_val()],
            supernodal,
            current: matrix.clone(),
            pattern: matrix,
            has_current: false,
            scatter,
            symbolic: Arc::new(symbolic),
            mem,
            scratch,
            deferred: None,
            spare: None,
            last_cg_iterations: 0,
            extra_solves_since_factor: 0,
            history: ChangeHistory::default(),
            cg: core::array::from_fn(|_| vec![0.0; n]),
            current_weights: flat.clone(),
            weights: flat,
            pinned,
            factorizations: 0,
            factor_solves: 0,
        };
        s.factorize()?;
        Ok(s)
    }

    fn factorize(&mut self) -> Result<(), PressureError> {
        numeric_factorization(
            &self.symbolic,
            self.supernodal.as_mut(),
            &self.pattern,
            &mut self.mem,
            &mut self.factor,
        )?;
        self.factorizations += 1;
        Ok(())
    }

    /// Starts the numeric factorisation of the matrix of the flattened `weights` while the
    /// current factor and matrix keep serving; [`Self::finish_deferred`] makes it the current
    /// one. On a thread of its own when `background`, else at once: the factor has the same
    /// bits either way (the same sequential arithmetic). Fails when one is under way already.
    pub fn begin_deferred(
        &mut self,
        weights: Vec<f64>,
        background: bool,
    ) -> Result<(), PressureError> {
        if self.deferred.is_some() {
            return Err(PressureError::Build(
                "a deferred factorisation is under way already".into(),
            ));
        }
        let mut job = match self.spare.take() {
            Some(job) => job,
            None => Refactor {
                matrix: self.pattern.clone(),
                factor: vec![0.0; self.factor.len()],
                supernodal: self.supernodal.clone(),
                mem: MemBuffer::new(self.scratch),
                symbolic: Arc::clone(&self.symbolic),
            },
        };
        self.scatter.fill(&weights, job.matrix.val_mut())?;
        let deferred = if background {
            let thread = std::thread::Builder::new()
                .name("pressure-factor".into())
                .spawn(move || job.run().map(|()| job))
                .map_err(|e| PressureError::Build(format!("cannot start a thread: {e}")))?;
            Deferred::Running(thread)
        } else {
            job.run()?;
            Deferred::Done(job)
        };
        self.deferred = Some((deferred, weights));
        Ok(())
    }

    /// Makes the factorisation [`Self::begin_deferred`] started the current matrix and factor,
    /// waiting for it if it still runs. Returns whether one was under way.
    pub fn finish_deferred(&mut self) -> Result<bool, PressureError> {
        let Some((deferred, weights)) = self.deferred.take() else {
            return Ok(false);
        };
        let mut job = match deferred {
            Deferred::Done(job) => job,
            Deferred::Running(thread) => thread.join().map_err(|_| {
                PressureError::Build("the pressure factorisation's thread panicked".into())
            })??,
        };
        std::mem::swap(&mut self.pattern, &mut job.matrix);
        std::mem::swap(&mut self.factor, &mut job.factor);
        self.current.val_mut().copy_from_slice(self.pattern.val());
        self.weights.copy_from_slice(&weights);
        self.current_weights.copy_from_slice(&weights);
        self.has_current = false;
        self.extra_solves_since_factor = 0;
        self.history = ChangeHistory::default();
        self.factorizations += 1;
        self.spare = Some(job);
        Ok(true)
    }

    /// Makes the current matrix the factorised one and factorises it.
    fn factorize_current(&mut self) -> Result<(), PressureError> {
        self.pattern.val_mut().copy_from_slice(self.current.val());
        self.weights.copy_from_slice(&self.current_weights);
        self.has_current = false;
        self.extra_solves_since_factor = 0;
        self.factorize()
    }

    /// Updates the coefficients. A small change keeps the factorisation, which then
    /// preconditions CG on the new matrix; a large one, a slow last CG, or a change after a
    /// matrix that served long (see the module's notes) refactorises (numeric only). Returns
    /// whether a factorisation ran.
    pub fn update(
        &mut self,
        _grid: &FluidGrid,
        weights: &[Vec<f64>; 3],
    ) -> Result<bool, PressureError> {
        if !copy_flat(weights, &mut self.current_weights) {
            return Ok(false);
        }
        // Same grid, same active faces: the pattern is unchanged, only the values.
        self.scatter
            .fill(&self.current_weights, self.current.val_mut())?;
        let mut change: f64 = 0.0;
        for (a, b) in self.current_weights.iter().zip(&self.weights) {
            let c = if *b != 0.0 {
                (a - b).abs() / b
            } else {
                (a != b) as u8 as f64
            };
            change = change.max(c);
        }
        // The matrix replaced served `served` solves; expect the new one to serve as many, each
        // costing CG's extra solves of the last time it ran.
        let served = std::mem::take(&mut self.history.solves_since_change);
        let per_solve = match self.history.last_cg_extra {
            0 => FIRST_CG_EXTRA,
            n => n,
        };
        let expected = self
            .extra_solves_since_factor
            .saturating_add(served.saturating_mul(per_solve));
        if change == 0.0 || (change <= REFACTOR_CHANGE && expected <= REFACTOR_SOLVES) {
            self.has_current = change > 0.0;
            return Ok(false);
        }
        self.factorize_current()?;
        Ok(true)
    }

    pub fn checkpoint(&self) -> CholeskyCheckpoint {
        CholeskyCheckpoint {
            weights: self.weights.clone(),
            current_weights: self.current_weights.clone(),
            has_current: self.has_current,
            last_cg_iterations: self.last_cg_iterations,
            extra_solves_since_factor: self.extra_solves_since_factor,
            factorizations: self.factorizations,
        }
    }

    /// Takes the state of a checkpoint of a solver of the same grid: rewrites the factorised
    /// and the current matrix from their weights and refactorises (one numeric factorisation).
    pub fn restore(
        &mut self,
        _grid: &FluidGrid,
        c: CholeskyCheckpoint,
    ) -> Result<(), PressureError> {
        if c.weights.len() != self.weights.len() || c.current_weights.len() != self.weights.len() {
            return Err(PressureError::Build(format!(
                "checkpoint has {} face weights, this grid {}",
                c.weights.len(),
                self.weights.len()
            )));
        }
        self.scatter.fill(&c.weights, self.pattern.val_mut())?;
        let current = if c.has_current {
            &c.current_weights
        } else {
            &c.weights
        };
        self.scatter.fill(current, self.current.val_mut())?;
        self.has_current = c.has_current;
        self.weights = c.weights;
        self.current_weights = c.current_weights;
        self.factorize()?;
        self.last_cg_iterations = c.last_cg_iterations;
        self.extra_solves_since_factor = c.extra_solves_since_factor;
        self.factorizations = c.factorizations;
        Ok(())
    }

    /// Refactorises the current matrix now (benchmarks measure what a renewal costs).
    pub fn refactorize(&mut self) -> Result<(), PressureError> {
        if self.has_current {
            self.pattern.val_mut().copy_from_slice(self.current.val());
            self.weights.copy_from_slice(&self.current_weights);
            self.has_current = false;
        }
        self.extra_solves_since_factor = 0;
        self.factorize()
    }

    /// Refactorises the current matrix once the CG iterations since the last factorisation
    /// cost more than a factorisation. Returns whether it did.
    pub fn renew_if_slow(&mut self) -> Result<bool, PressureError> {
        if self.extra_solves_since_factor <= REFACTOR_SOLVES || !self.has_current {
            return Ok(false);
        }
        self.factorize_current()?;
        Ok(true)
    }

    /// Solves with the factor: `rhs` holds b in, x = L^-T L^-1 b out.
    fn factor_solve(&mut self, rhs: &mut [f64]) {
        self.factor_solves += 1;
        let n = rhs.len();
        LltRef::new(&self.symbolic, &self.factor).solve_in_place_with_conj(
            faer::Conj::No,
            faer::MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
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
        self.history.solves_since_change = self.history.solves_since_change.saturating_add(1);
        if !self.has_current {
            self.factor_solve(rhs);
            self.last_cg_iterations = 0;
            return;
        }
        let [mut x, mut r, mut z, mut q, mut d] = std::mem::take(&mut self.cg);
        let b_norm = rhs.iter().map(|v| v * v).sum::<f64>().sqrt();
        // x0 = P^-1 b: the old matrix's solution, already close.
        x.copy_from_slice(rhs);
        self.factor_solve(&mut x);
        sym_lower_mul(&self.current, &x, &mut q);
        for i in 0..self.n {
            r[i] = rhs[i] - q[i];
        }
        z.copy_from_slice(&r);
        self.factor_solve(&mut z);
        d.copy_from_slice(&z);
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
                sym_lower_mul(&self.current, &d, &mut q);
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
        self.history.last_cg_extra = solves - 1;
        self.cg = [x, r, z, q, d];
    }
}

/// The symbolic Cholesky analysis of `matrix` (lower triangle) in AMD order, simplicial or
/// supernodal as `threshold` decides.
fn analyse(
    matrix: &SparseColMat<u32, f64>,
    threshold: SupernodalThreshold,
) -> Result<SymbolicCholesky<u32>, PressureError> {
    let params = CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: threshold,
        ..Default::default()
    };
    factorize_symbolic_cholesky(
        matrix.symbolic(),
        Side::Lower,
        SymmetricOrdering::<u32>::Amd,
        params,
    )
    .map_err(|e| PressureError::Build(format!("{e:?}")))
}

/// Unknowns from which the simplicial factor is computed supernodally ([`SupernodalFactor`]):
/// on the paper's pack it halves the factorisation at 20 um (20 052 unknowns) and makes it 2.6
/// times slower at 40 um (1 740), where the supernodes are too small to pay for their dense
/// blocks (docs/BENCHMARKS.md, "The supernodal factorisation read simplicially").
const SUPERNODAL_FROM: usize = 10_000;

/// The factor computed supernodally and read simplicially. On the paper's 20 um grid faer's
/// supernodal numeric factorisation is about twice as fast as the simplicial one, but its
/// solves are several times slower (its supernodes are small): so the factor is computed in
/// the supernodal layout and its entries copied into the simplicial one (the same ordering,
/// the same entries), which the solves read (docs/BENCHMARKS.md, "The supernodal factorisation
/// read simplicially").
#[derive(Clone)]
struct SupernodalFactor {
    symbolic: Arc<SymbolicCholesky<u32>>,
    values: Vec<f64>,
    /// For each entry of the simplicial factor, its place in `values`.
    gather: Arc<[u32]>,
}

impl SupernodalFactor {
    /// The supernodal analysis of `matrix` and the map from `simplicial`'s entries into it;
    /// `None` when the two do not share the ordering and every entry (then the simplicial
    /// factorisation is used, as before).
    fn new(
        matrix: &SparseColMat<u32, f64>,
        simplicial: &SymbolicCholesky<u32>,
    ) -> Result<Option<Self>, PressureError> {
        let symbolic = analyse(matrix, SupernodalThreshold::FORCE_SUPERNODAL)?;
        let same_order = match (symbolic.perm(), simplicial.perm()) {
            (Some(a), Some(b)) => a.arrays().0 == b.arrays().0,
            (None, None) => true,
            _ => false,
        };
        let (SymbolicCholeskyRaw::Supernodal(sup), SymbolicCholeskyRaw::Simplicial(simp)) =
            (symbolic.raw(), simplicial.raw())
        else {
            return Ok(None);
        };
        if !same_order {
            return Ok(None);
        }
        let n = simp.nrows();
        let (begin, end) = (sup.supernode_begin(), sup.supernode_end());
        let mut supernode_of = vec![0usize; n];
        for s in 0..sup.n_supernodes() {
            supernode_of[begin[s] as usize..end[s] as usize].fill(s);
        }
        let (col_ptr, row_idx) = (simp.col_ptr(), simp.row_idx());
        let mut gather = Vec::with_capacity(simp.len_val());
        for j in 0..n {
            let s = supernode_of[j];
            let (start, stop) = (begin[s] as usize, end[s] as usize);
            let pattern = sup.supernode(s).pattern();
            let rows = stop - start + pattern.len();
            let column = sup.col_ptr_for_val()[s] as usize + (j - start) * rows;
            for &i in &row_idx[col_ptr[j] as usize..col_ptr[j + 1] as usize] {
                let i = i as usize;
                let r = if (start..stop).contains(&i) {
                    i - start
                } else {
                    match pattern.binary_search(&(i as u32)) {
                        Ok(k) => stop - start + k,
                        Err(_) => return Ok(None),
                    }
                };
                gather.push((column + r) as u32);
            }
        }
        let values = vec![0.0; symbolic.len_val()];
        Ok(Some(Self {
            symbolic: Arc::new(symbolic),
            values,
            gather: gather.into(),
        }))
    }

    /// Factorises `matrix` (lower triangle) supernodally and writes the simplicial factor's
    /// values into `factor`.
    fn factorize(
        &mut self,
        matrix: &SparseColMat<u32, f64>,
        mem: &mut MemBuffer,
        factor: &mut [f64],
    ) -> Result<(), PressureError> {
        numeric_llt(&self.symbolic, &mut self.values, matrix, mem)?;
        for (l, &at) in factor.iter_mut().zip(self.gather.iter()) {
            *l = self.values[at as usize];
        }
        Ok(())
    }
}

/// The numeric factorisation of `matrix` (lower triangle) into the simplicial `factor` of
/// `symbolic`: through `supernodal` when it is set, else in place.
fn numeric_factorization(
    symbolic: &SymbolicCholesky<u32>,
    supernodal: Option<&mut SupernodalFactor>,
    matrix: &SparseColMat<u32, f64>,
    mem: &mut MemBuffer,
    factor: &mut [f64],
) -> Result<(), PressureError> {
    match supernodal {
        Some(f) => f.factorize(matrix, mem, factor),
        None => numeric_llt(symbolic, factor, matrix, mem),
    }
}

/// faer's sequential numeric LL^T of `matrix` (lower triangle) into `values`, laid out as
/// `symbolic` says.
fn numeric_llt(
    symbolic: &SymbolicCholesky<u32>,
    values: &mut [f64],
    matrix: &SparseColMat<u32, f64>,
    mem: &mut MemBuffer,
) -> Result<(), PressureError> {
    symbolic
        .factorize_numeric_llt(
            values,
            matrix.as_ref(),
            Side::Lower,
            LltRegularization::default(),
            Par::Seq,
            MemStack::new(mem),
            Default::default(),
        )
        .map_err(|e| PressureError::NotPositiveDefinite(format!("{e:?}")))?;
    Ok(())
}

/// What a deferred factorisation owns: the new matrix, the factor it becomes and the scratch,
/// so that it can run on a thread of its own while the solver keeps its current factor.
struct Refactor {
    matrix: SparseColMat<u32, f64>,
    factor: Vec<f64>,
    supernodal: Option<SupernodalFactor>,
    mem: MemBuffer,
    symbolic: Arc<SymbolicCholesky<u32>>,
}

impl Refactor {
    fn run(&mut self) -> Result<(), PressureError> {
        numeric_factorization(
            &self.symbolic,
            self.supernodal.as_mut(),
            &self.matrix,
            &mut self.mem,
            &mut self.factor,
        )
    }
}

/// A deferred factorisation: running on its thread, or done at once.
enum Deferred {
    Running(std::thread::JoinHandle<Result<Refactor, PressureError>>),
    Done(Refactor),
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

/// Where the face weights go in the lower triangle of M, fixed per grid: built once from the
/// pattern of the first weights, so that new weights are written into the values in place,
/// with the same additions in the same order as [`assemble`] (the values have the same bits).
struct Scatter {
    /// Per face (the components' padded faces concatenated): its entry in `targets`, or
    /// [`NONE`] when it has no weight in the pattern.
    slot: Vec<u32>,
    targets: Vec<Target>,
    /// Position of each unknown's diagonal entry in the values.
    diag_pos: Vec<u32>,
    pinned: Option<usize>,
    /// Scratch: the diagonal being summed.
    diag: Vec<f64>,
}

/// What the weight of one face adds to: the diagonal of unknowns `a` and `b` and the
/// off-diagonal entry at `off` ([`NONE`]: a boundary face has no `b` and no `off`; a face of a
/// one-cell periodic axis adds nothing).
#[derive(Debug, Clone, Copy)]
struct Target {
    a: u32,
    b: u32,
    off: u32,
}

const NONE: u32 = u32::MAX;

impl Scatter {
    /// The scatter of the pattern that `assemble(grid, weights)` produced as `m`.
    fn new(
        grid: &FluidGrid,
        weights: &[Vec<f64>; 3],
        m: &SparseColMat<u32, f64>,
        pinned: Option<usize>,
    ) -> Scatter {
        let col_ptr = m.symbolic().col_ptr();
        let row_idx = m.symbolic().row_idx();
        let position = |row: usize, col: usize| -> u32 {
            let (a, b) = (col_ptr[col] as usize, col_ptr[col + 1] as usize);
            let k = row_idx[a..b]
                .binary_search(&(row as u32))
                .expect("entry in the pattern");
            (a + k) as u32
        };
        let mut slot = Vec::new();
        let mut targets = Vec::new();
        for (c, w) in weights.iter().enumerate() {
            for (p, &wp) in w.iter().enumerate() {
                if wp == 0.0 {
                    slot.push(NONE);
                    continue;
                }
                let (l, r) = grid.face_cells(grid.faces[c].axis, p);
                let unknown_of = |q: usize| face_unknown(grid, c, q);
                let t = match (unknown_of(l), unknown_of(r)) {
                    (Some(a), Some(b)) if a != b => Target {
                        a: a as u32,
                        b: b as u32,
                        off: position(a.max(b), a.min(b)),
                    },
                    (Some(a), None) | (None, Some(a)) => Target {
                        a: a as u32,
                        b: NONE,
                        off: NONE,
                    },
                    _ => Target {
                        a: NONE,
                        b: NONE,
                        off: NONE,
                    },
                };
                slot.push(targets.len() as u32);
                targets.push(t);
            }
        }
        let n = m.nrows();
        Scatter {
            slot,
            targets,
            diag_pos: (0..n).map(|i| position(i, i)).collect(),
            pinned,
            diag: vec![0.0; n],
        }
    }

    /// Writes the lower triangle of M for the flattened `weights` into `val` (the values of
    /// the pattern). Fails when a weight is zero where the pattern has an entry or the other
    /// way round.
    fn fill(&mut self, weights: &[f64], val: &mut [f64]) -> Result<(), PressureError> {
        if weights.len() != self.slot.len() {
            return Err(pattern_changed());
        }
        let diag = &mut self.diag;
        diag.fill(0.0);
        val.fill(0.0);
        for (&s, &w) in self.slot.iter().zip(weights) {
            if s == NONE {
                if w != 0.0 {
                    return Err(pattern_changed());
                }
                continue;
            }
            if w == 0.0 {
                return Err(pattern_changed());
            }
            let t = self.targets[s as usize];
            if t.a == NONE {
                continue;
            }
            diag[t.a as usize] += w;
            if t.b != NONE {
                diag[t.b as usize] += w;
                val[t.off as usize] += -w;
            }
        }
        if let Some(p) = self.pinned {
            let mean = diag.iter().sum::<f64>() / diag.len() as f64;
            diag[p] += mean;
        }
        for (&k, &d) in self.diag_pos.iter().zip(diag.iter()) {
            val[k as usize] = d;
        }
        Ok(())
    }
}

fn pattern_changed() -> PressureError {
    PressureError::Build(
        "new face weights open or close faces; the pressure pattern is fixed per grid".into(),
    )
}

/// Copies the components of `weights` into `flat`; returns whether anything changed.
fn copy_flat(weights: &[Vec<f64>; 3], flat: &mut Vec<f64>) -> bool {
    let len: usize = weights.iter().map(Vec::len).sum();
    if flat.len() != len {
        flat.clear();
        flat.extend(weights.iter().flatten());
        return true;
    }
    let mut changed = false;
    let mut at = 0;
    for w in weights {
        let dst = &mut flat[at..at + w.len()];
        if !changed && dst != w.as_slice() {
            changed = true;
        }
        if changed {
            dst.copy_from_slice(w);
        }
        at += w.len();
    }
    changed
}

/// The unknown of cell `q` on one side of a face normal to axis `c`: a ghost cell across a
/// periodic side is its real image's, a cell without a pressure unknown (solid, or a boundary
/// ghost) has none. Shared by the assembly and the scatter, which must agree on every entry.
fn face_unknown(grid: &FluidGrid, c: usize, q: usize) -> Option<usize> {
    let cells = &grid.cells;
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
            let unknown_of = |q: usize| face_unknown(grid, c, q);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Solid;
    use crate::grid::{GridSpec, Side};
    use cfddem_scene::WallTreatment;
    use nalgebra::{Point2, Point3};

    fn grid(sides_x: [Side; 2]) -> FluidGrid {
        let h = 20e-6;
        FluidGrid::build(&GridSpec {
            origin_m: Point3::origin(),
            length_m: [8.0 * h, 6.0 * h, 3.0 * h],
            cells: [8, 6, 3],
            sides: [sides_x, [Side::Periodic; 2], [Side::Periodic; 2]],
            solids: vec![Solid::Cylinder {
                center_m: Point2::new(4.0 * h, 3.0 * h),
                radius_m: 1.3 * h,
            }],
            treatment: WallTreatment::CutCell,
        })
        .unwrap()
    }

    #[test]
    fn weights_written_in_place_give_the_assembled_matrix_bit_for_bit() {
        // With an outlet (Dirichlet) and fully periodic (a pinned cell): the in-place values
        // of new weights equal a fresh assembly's, bit for bit, over several changes.
        for sides in [
            [Side::Inlet([1e-3, 0.0, 0.0]), Side::Outlet(0.0)],
            [Side::Periodic; 2],
        ] {
            let g = grid(sides);
            let mut s = 0x9e37_79b9_7f4a_7c15u64;
            let mut next = || {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 11) as f64 / (1u64 << 53) as f64
            };
            let mut fractions = |g: &FluidGrid| -> [Vec<f64>; 3] {
                core::array::from_fn(|c| {
                    (0..g.faces[c].layout.len)
                        .map(|_| 0.4 + 0.6 * next())
                        .collect()
                })
            };
            let w0 = face_weights(&g, &fractions(&g));
            let (m0, _, pinned) = assemble(&g, &w0).unwrap();
            let mut scatter = Scatter::new(&g, &w0, &m0, pinned);
            let mut val = vec![f64::NAN; m0.val().len()];
            for _ in 0..4 {
                let w = face_weights(&g, &fractions(&g));
                let (m, flat, _) = assemble(&g, &w).unwrap();
                assert_eq!(m.symbolic().col_ptr(), m0.symbolic().col_ptr());
                scatter.fill(&flat, &mut val).unwrap();
                let same = val
                    .iter()
                    .zip(m.val())
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "{sides:?}");
            }
            // A weight that closes a face of the pattern is refused.
            let mut flat: Vec<f64> = w0.iter().flatten().copied().collect();
            let k = flat.iter().position(|&v| v != 0.0).unwrap();
            flat[k] = 0.0;
            assert!(scatter.fill(&flat, &mut val).is_err());
        }
    }

    #[test]
    fn a_change_after_a_long_served_matrix_is_factorised_at_once_and_frequent_ones_use_cg() {
        // Rent-or-buy alone would solve a change by CG on the old factor until CG had cost
        // REFACTOR_SOLVES extra solves, whatever came next. A matrix that served 20 solves
        // predicts that its successor serves about as many: CG at two extra solves each would
        // cost 40 > REFACTOR_SOLVES, so the change is factorised at once and its solves are
        // direct. Changes one solve apart rent CG, as before.
        let g = grid([Side::Inlet([1e-3, 0.0, 0.0]), Side::Outlet(0.0)]);
        let fractions = |scale: f64| -> [Vec<f64>; 3] {
            core::array::from_fn(|c| {
                (0..g.faces[c].layout.len)
                    .map(|k| 1.0 - scale * ((k % 7) as f64) / 7.0)
                    .collect()
            })
        };
        let mut s = CholeskyPressure::new(&g, &face_weights(&g, &fractions(0.0))).unwrap();
        let rhs: Vec<f64> = (0..s.unknowns()).map(|k| ((k % 5) as f64) - 2.0).collect();
        let solve = |s: &mut CholeskyPressure| {
            let mut x = rhs.clone();
            s.solve(&mut x);
            x
        };
        for _ in 0..20 {
            solve(&mut s);
        }
        assert_eq!(s.factorizations, 1);
        // 5 % at most: well inside REFACTOR_CHANGE, which alone would keep the factor.
        assert!(s.update(&g, &face_weights(&g, &fractions(0.05))).unwrap());
        assert_eq!(s.factorizations, 2);
        solve(&mut s);
        assert_eq!(s.last_cg_iterations, 0, "the new matrix is solved directly");
        // Now a change after every solve: CG on the factor, no factorisation...
        let mut renting = 0;
        for k in 1..=3 {
            let factorised = s
                .update(&g, &face_weights(&g, &fractions(0.05 + 0.01 * k as f64)))
                .unwrap();
            let x = solve(&mut s);
            if !factorised {
                renting += 1;
                assert!(s.last_cg_iterations > 0);
            }
            // ...with the solution of the current matrix either way (against a fresh factor).
            let mut fresh =
                CholeskyPressure::new(&g, &face_weights(&g, &fractions(0.05 + 0.01 * k as f64)))
                    .unwrap();
            let exact = solve(&mut fresh);
            let err = x
                .iter()
                .zip(&exact)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let size = exact.iter().map(|v| v.abs()).fold(0.0, f64::max);
            assert!(err <= 1e-10 * size, "change {k}: {err:e} of {size:e}");
        }
        assert!(renting >= 2, "frequent changes rent CG ({renting} of 3)");
    }

    #[test]
    fn the_supernodal_factor_read_simplicially_is_the_simplicial_factor() {
        // Both layouts hold the same L (same ordering, same entries) up to the round-off of
        // their different orders of operations; and every entry is mapped (no fallback).
        let g = grid([Side::Inlet([1e-3, 0.0, 0.0]), Side::Outlet(0.0)]);
        let fractions: [Vec<f64>; 3] = core::array::from_fn(|c| {
            (0..g.faces[c].layout.len)
                .map(|k| 0.5 + 0.5 * ((k * 7 % 11) as f64) / 11.0)
                .collect()
        });
        let s = CholeskyPressure::new(&g, &face_weights(&g, &fractions)).unwrap();
        assert!(
            s.supernodal.is_none(),
            "a grid this small factorises simplicially"
        );
        let mut f = SupernodalFactor::new(&s.pattern, &s.symbolic)
            .unwrap()
            .expect("the supernodal layout maps every entry");
        let mut gathered = vec![f64::NAN; s.symbolic.len_val()];
        let mut mem = MemBuffer::new(
            f.symbolic
                .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        );
        f.factorize(&s.pattern, &mut mem, &mut gathered).unwrap();
        let mut simplicial = vec![0.0; s.symbolic.len_val()];
        s.symbolic
            .factorize_numeric_llt(
                &mut simplicial,
                s.pattern.as_ref(),
                faer::Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut MemBuffer::new(
                    s.symbolic
                        .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
                )),
                Default::default(),
            )
            .unwrap();
        let size = simplicial.iter().map(|v| v.abs()).fold(0.0, f64::max);
        assert!(s.factor.iter().zip(&simplicial).all(|(a, b)| a == b));
        for (k, (a, b)) in gathered.iter().zip(&simplicial).enumerate() {
            assert!((a - b).abs() <= 1e-12 * size, "entry {k}: {a:e} vs {b:e}");
        }
    }
}
