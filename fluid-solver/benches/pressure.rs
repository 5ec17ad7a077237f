//! The pressure solvers side by side on the paper's pack (cases/paper-hexagonal/fluid-pack.toml), 40, 20
//! and 10 um cells: per solve and per change of the face weights, medians of
//! - `cholesky`: the direct solve with the factor, the numeric refactorisation, and CG on
//!   changed weights preconditioned with the old factor (iterations and time);
//! - `multigrid-cg`: the CG iterations and time of a solve, and the hierarchy rebuild;
//!
//! then the whole transient fluid step on one grid (20 um by default) with the fluid fraction
//! changed before every step, with each solver. docs/BENCHMARKS.md has the numbers.
//!
//!   cargo bench -p fluid-solver --bench pressure
//!   PRESSURE_BENCH_GRIDS=40,20 PRESSURE_BENCH_STEP_GRID=20 cargo bench -p fluid-solver --bench pressure
//!
//! The weights are open area * face fluid fraction / distance with face fractions drawn in
//! [0.4, 1) (state A); the changed weights (state B) move every face's fraction by up to 5 %
//! relative. The right-hand side is random in [-0.5, 0.5) per unknown. Single thread.

use cfddem_scene::{FluidBoundary, InitialFlow, PressureSolverKind, Scene};
use fluid_solver::fv::{grid_spec, FiniteVolumeFlow};
use fluid_solver::grid::{FluidGrid, NodeKind};
use fluid_solver::pressure::{face_weights, PressureSolver};
use std::time::Instant;

struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn ms(s: f64) -> String {
    format!("{:.3} ms", s * 1e3)
}

fn scene(um: u32, kind: PressureSolverKind) -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../cases/paper-hexagonal/fluid-pack.toml");
    let mut scene = Scene::load(&path).unwrap();
    let fv = scene
        .fluid
        .as_mut()
        .unwrap()
        .finite_volume
        .as_mut()
        .unwrap();
    fv.cell_size_m = um as f64 * 1e-6;
    fv.pressure_solver = kind;
    fv.initial = InitialFlow::Steady;
    fv.boundaries.x_min = FluidBoundary::VelocityInlet {
        velocity_m_s: [0.02, 0.0, 0.0],
    };
    scene
}

fn grids(var: &str, default: &[u32]) -> Vec<u32> {
    std::env::var(var)
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| default.to_vec())
}

/// Times `f` `reps` times, returns the median, s.
fn time(reps: usize, mut f: impl FnMut()) -> f64 {
    median(
        (0..reps)
            .map(|_| {
                let t0 = Instant::now();
                f();
                t0.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn main() {
    println!("paper pack, cut-cell walls, single thread; medians (repetitions in brackets)");
    let mut rows = Vec::new();
    for um in grids("PRESSURE_BENCH_GRIDS", &[40, 20, 10]) {
        let grid = FluidGrid::build(&grid_spec(&scene(um, PressureSolverKind::Cholesky)).unwrap())
            .unwrap();
        let mut rng = Lcg(1);
        let frac_a: [Vec<f64>; 3] = core::array::from_fn(|c| {
            let f = &grid.faces[c];
            (0..f.layout.len)
                .map(|p| {
                    if f.kind[p] == NodeKind::Active {
                        0.4 + 0.6 * rng.next()
                    } else {
                        1.0
                    }
                })
                .collect()
        });
        let frac_b: [Vec<f64>; 3] = core::array::from_fn(|c| {
            frac_a[c]
                .iter()
                .map(|v| v * (1.0 - 0.05 * rng.next()))
                .collect()
        });
        let (wa, wb) = (face_weights(&grid, &frac_a), face_weights(&grid, &frac_b));
        let reps = match um {
            0..=12 => 7,
            13..=25 => 31,
            _ => 101,
        };
        let t0 = Instant::now();
        let mut chol = PressureSolver::new(&grid, &wa, PressureSolverKind::Cholesky).unwrap();
        let chol_setup = t0.elapsed().as_secs_f64();
        let n = chol.unknowns();
        let b: Vec<f64> = (0..n).map(|_| rng.next() - 0.5).collect();
        let mut x = b.clone();
        let direct = time(reps, || {
            x.copy_from_slice(&b);
            chol.solve(&mut x).unwrap();
        });
        let refactor = time(reps, || chol.refactorize().unwrap());
        // CG on B with the factor of A: refactorise A, then take B (a change below
        // REFACTOR_CHANGE right after another one keeps the factor: the matrix it replaces
        // served no solve). The first change only ends the direct solves' long-served matrix.
        let mut cg_times = Vec::new();
        let mut cg_it = 0;
        chol.update(&grid, &wb).unwrap();
        for _ in 0..reps {
            chol.update(&grid, &wa).unwrap();
            chol.refactorize().unwrap();
            assert!(!chol.update(&grid, &wb).unwrap());
            x.copy_from_slice(&b);
            let t0 = Instant::now();
            chol.solve(&mut x).unwrap();
            cg_times.push(t0.elapsed().as_secs_f64());
            cg_it = chol.last_cg_iterations();
        }
        let cg_old = median(cg_times);

        let t0 = Instant::now();
        let mut mg = PressureSolver::new(&grid, &wa, PressureSolverKind::MultigridCg).unwrap();
        let mg_setup = t0.elapsed().as_secs_f64();
        let mg_solve = time(reps, || {
            x.copy_from_slice(&b);
            mg.solve(&mut x).unwrap();
        });
        let mg_it = mg.last_cg_iterations();
        let rebuild = time(reps, || mg.refactorize().unwrap());
        // A whole update (assembly from the weights + rebuild), alternating A and B.
        let mut flip = false;
        let mg_update = time(reps, || {
            flip = !flip;
            mg.update(&grid, if flip { &wb } else { &wa }).unwrap();
        });
        let levels = match &mut mg {
            PressureSolver::MultigridCg(m) => m.multigrid().level_sizes(),
            _ => unreachable!(),
        };
        let row = format!(
            "| {um} | {n} | {} | {} | {} | {cg_it} it., {} | {} | {mg_it} it., {} | {} | {} | {:?} | {:.2} s / {:.2} s |",
            chol.factor_nonzeros(),
            ms(direct),
            ms(refactor),
            ms(cg_old),
            reps,
            ms(mg_solve),
            ms(rebuild),
            ms(mg_update),
            levels,
            chol_setup,
            mg_setup
        );
        println!("{row}");
        rows.push(row);
    }
    println!("\n| cell (um) | unknowns | factor entries | direct solve | refactorisation | CG on old factor | reps | MG-PCG solve | MG rebuild | MG update (assembly + rebuild) | MG levels | setup chol / MG |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|");
    for r in &rows {
        println!("{r}");
    }

    // The whole transient step with the fluid fraction replaced before every step: 5 % of the
    // cells (fixed, drawn once) get eps in [0.9, 1), redrawn every step.
    for um in grids("PRESSURE_BENCH_STEP_GRID", &[20]) {
        let steps = 200;
        for kind in [
            PressureSolverKind::Cholesky,
            PressureSolverKind::MultigridCg,
        ] {
            let mut flow = FiniteVolumeFlow::from_scene(&scene(um, kind)).unwrap();
            let mut rng = Lcg(5);
            let cells: Vec<usize> = flow
                .grid
                .cells
                .cell_of
                .iter()
                .filter(|_| rng.next() < 0.05)
                .map(|&c| c as usize)
                .collect();
            let mut times = Vec::new();
            let (mut refactorizations, mut iterations) = (0, 0);
            for _ in 0..steps {
                let t0 = Instant::now();
                for &c in &cells {
                    flow.state.eps[c] = 0.9 + 0.1 * rng.next();
                }
                flow.grid
                    .cells
                    .scalar_ghosts
                    .apply(&mut flow.state.eps, 1.0);
                flow.state.coupling_revision += 1;
                let r = flow.step(1e-5).unwrap();
                times.push(t0.elapsed().as_secs_f64());
                refactorizations += u32::from(r.refactorized);
                iterations += r.pressure_iterations;
            }
            let dp = flow.balance().pressure_drop_pa();
            println!(
                "{um} um transient step, eps changed every step, {kind:?}: median {} (mean {}), {steps} steps, {refactorizations} refactorisations, {iterations} CG iterations, dp {dp:.6} Pa",
                ms(median(times.clone())),
                ms(times.iter().sum::<f64>() / steps as f64)
            );
        }
    }
}
