//! The two pressure solvers (`fluid.finite_volume.pressure_solver`): the multigrid-
//! preconditioned CG against the direct Cholesky solve on the paper's pack, both on a
//! manufactured problem with a known solution, and the symmetry of the V-cycle that CG needs.

mod common;

use cfddem_scene::{PressureSolverKind, WallTreatment};
use fluid_solver::fv::grid_spec;
use fluid_solver::grid::{FluidGrid, GridSpec, NodeKind, Side};
use fluid_solver::pressure::{face_weights, PressureError, PressureSolver, CG_TOLERANCE};
use nalgebra::Point3;
use std::f64::consts::PI;

/// A reproducible uniform number in [0, 1) (64-bit LCG, Knuth's MMIX constants).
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

fn pack_grid(cell_um: f64) -> FluidGrid {
    let scene = common::paper_scene(cell_um * 1e-6, 0.002, WallTreatment::CutCell);
    FluidGrid::build(&grid_spec(&scene).unwrap()).unwrap()
}

/// Face fluid fractions drawn in [0.4, 1), as particles could leave them.
fn random_fractions(grid: &FluidGrid, seed: u64) -> [Vec<f64>; 3] {
    let mut rng = Lcg(seed);
    core::array::from_fn(|c| {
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
    })
}

fn norm(a: &[f64]) -> f64 {
    a.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// The paper's pack at 40 um, random fluid fractions on every face, a random right-hand side:
/// MG-PCG converges to CG_TOLERANCE and agrees with the direct solve. Two solutions whose
/// residuals are below tol |b| differ by at most cond(M) tol relative; 1e-9 allows cond(M) up to
/// 1e4 (measured differences: 2e-14 to 3e-13). Then new weights rebuild the hierarchy and the
/// agreement holds again.
#[test]
fn multigrid_cg_matches_the_direct_solve_on_the_pack_with_random_fluid_fractions() {
    let grid = pack_grid(40.0);
    for seed in [1, 2] {
        let weights = face_weights(&grid, &random_fractions(&grid, seed));
        let mut direct =
            PressureSolver::new(&grid, &weights, PressureSolverKind::Cholesky).unwrap();
        let mut mg = PressureSolver::new(&grid, &weights, PressureSolverKind::MultigridCg).unwrap();
        let mut rng = Lcg(seed + 10);
        let b: Vec<f64> = (0..direct.unknowns()).map(|_| rng.next() - 0.5).collect();
        let mut x_direct = b.clone();
        direct.solve(&mut x_direct).unwrap();
        assert_eq!(direct.last_cg_iterations(), 0);
        let mut x_mg = b.clone();
        mg.solve(&mut x_mg).unwrap();
        let it = mg.last_cg_iterations();
        let diff: Vec<f64> = x_mg.iter().zip(&x_direct).map(|(a, b)| a - b).collect();
        let rel = norm(&diff) / norm(&x_direct);
        println!("seed {seed}: {} unknowns, MG-PCG {it} iterations, |x_mg - x_direct| / |x_direct| = {rel:.2e}", b.len());
        assert!(it > 0 && it <= 30, "{it} iterations");
        assert!(rel < 1e-9, "relative difference {rel:e}");

        // New weights: Cholesky refactorises or runs CG on its old factor, MG rebuilds.
        let weights = face_weights(&grid, &random_fractions(&grid, seed + 100));
        direct.update(&grid, &weights).unwrap();
        direct.refactorize().unwrap();
        mg.update(&grid, &weights).unwrap();
        let mut x_direct = b.clone();
        direct.solve(&mut x_direct).unwrap();
        let mut x_mg = b.clone();
        mg.solve(&mut x_mg).unwrap();
        let diff: Vec<f64> = x_mg.iter().zip(&x_direct).map(|(a, b)| a - b).collect();
        let rel = norm(&diff) / norm(&x_direct);
        println!(
            "  after new weights: {} iterations, difference {rel:.2e}",
            mg.last_cg_iterations()
        );
        assert!(rel < 1e-9, "relative difference {rel:e}");
    }
}

/// The V-cycle B is symmetric: x^T B y = y^T B x to round-off (1e-12 of |x| |B y|), so CG
/// with it converges as CG with an SPD preconditioner. Also B is positive on random vectors.
#[test]
fn the_v_cycle_is_a_symmetric_positive_preconditioner() {
    let grid = pack_grid(40.0);
    let weights = face_weights(&grid, &random_fractions(&grid, 7));
    let PressureSolver::MultigridCg(mut mg) =
        PressureSolver::new(&grid, &weights, PressureSolverKind::MultigridCg).unwrap()
    else {
        unreachable!()
    };
    let mg = mg.multigrid();
    assert!(mg.level_sizes().len() >= 3, "levels {:?}", mg.level_sizes());
    let n = mg.unknowns();
    let mut rng = Lcg(3);
    for _ in 0..3 {
        let x: Vec<f64> = (0..n).map(|_| rng.next() - 0.5).collect();
        let y: Vec<f64> = (0..n).map(|_| rng.next() - 0.5).collect();
        let (mut bx, mut by) = (vec![0.0; n], vec![0.0; n]);
        mg.vcycle(&x, &mut bx);
        mg.vcycle(&y, &mut by);
        let xby: f64 = x.iter().zip(&by).map(|(a, b)| a * b).sum();
        let ybx: f64 = y.iter().zip(&bx).map(|(a, b)| a * b).sum();
        let scale = norm(&x) * norm(&by);
        println!(
            "x^T B y = {xby:.16e}, y^T B x = {ybx:.16e}, relative {:.1e}",
            (xby - ybx).abs() / scale
        );
        assert!((xby - ybx).abs() <= 1e-12 * scale);
        let xbx: f64 = x.iter().zip(&bx).map(|(a, b)| a * b).sum();
        assert!(xbx > 0.0);
    }
}

/// A manufactured pressure problem: outlets (p = 0) at x = 0 and x = L, periodic y and z, no
/// solids, phi = sin(pi x / L) (1 + cos(2 pi y / W) / 2), for which -lap phi is known. The
/// pressure matrix is -lap integrated over a cell (face weights area / distance), so the right-
/// hand side is -lap phi at the cell centre times the cell volume. The discretisation is second
/// order (docs/FLUID.md: the scheme is second order); both solvers must show an observed order
/// within 0.15 of 2 and agree with each other to 1e-9 relative.
#[test]
fn a_manufactured_pressure_problem_converges_at_second_order_with_both_solvers() {
    let (l, w) = (1e-3, 0.5e-3);
    let exact = |x: f64, y: f64| (PI * x / l).sin() * (1.0 + 0.5 * (2.0 * PI * y / w).cos());
    let minus_lap = |x: f64, y: f64| {
        (PI / l).powi(2) * exact(x, y)
            + (PI * x / l).sin() * 0.5 * (2.0 * PI * y / w).cos() * (2.0 * PI / w).powi(2)
    };
    let mut hs = Vec::new();
    let mut errors = [Vec::new(), Vec::new()];
    for n in [16usize, 32, 64] {
        let spec = GridSpec {
            origin_m: Point3::origin(),
            length_m: [l, w, 0.1e-3],
            cells: [n, n / 2, 2],
            sides: [
                [Side::Outlet(0.0), Side::Outlet(0.0)],
                [Side::Periodic, Side::Periodic],
                [Side::Periodic, Side::Periodic],
            ],
            solids: Vec::new(),
            treatment: WallTreatment::CutCell,
        };
        let grid = FluidGrid::build(&spec).unwrap();
        let ones: [Vec<f64>; 3] = core::array::from_fn(|c| vec![1.0; grid.faces[c].layout.len]);
        let weights = face_weights(&grid, &ones);
        let volume = grid.h.iter().product::<f64>();
        let centres: Vec<[f64; 2]> = grid
            .cells
            .cell_of
            .iter()
            .map(|&c| {
                let r = grid.cells.layout.coords(c as usize);
                [
                    (r[0] as f64 + 0.5) * grid.h[0],
                    (r[1] as f64 + 0.5) * grid.h[1],
                ]
            })
            .collect();
        let b: Vec<f64> = centres
            .iter()
            .map(|c| minus_lap(c[0], c[1]) * volume)
            .collect();
        let mut solutions = Vec::new();
        for (s, kind) in [
            PressureSolverKind::Cholesky,
            PressureSolverKind::MultigridCg,
        ]
        .into_iter()
        .enumerate()
        {
            let mut solver = PressureSolver::new(&grid, &weights, kind).unwrap();
            let mut x = b.clone();
            solver.solve(&mut x).unwrap();
            let e = x
                .iter()
                .zip(&centres)
                .map(|(v, c)| (v - exact(c[0], c[1])).abs())
                .fold(0.0, f64::max)
                / 1.5;
            errors[s].push(e);
            solutions.push(x);
        }
        let diff: Vec<f64> = solutions[0]
            .iter()
            .zip(&solutions[1])
            .map(|(a, b)| a - b)
            .collect();
        assert!(norm(&diff) <= 1e-9 * norm(&solutions[0]));
        hs.push(grid.h[0]);
    }
    for (name, e) in ["cholesky", "multigrid-cg"].iter().zip(&errors) {
        let order = common::observed_order(&hs, e);
        println!(
            "{name}: max errors {}, observed order {order:.3}",
            common::sci(e)
        );
        assert!((order - 2.0).abs() < 0.15, "{name}: order {order}");
    }
}

/// A CG stopped before it converges is an error that says so and names the key to change.
#[test]
fn a_multigrid_cg_that_does_not_converge_is_an_error_naming_the_key() {
    let grid = pack_grid(40.0);
    let weights = face_weights(&grid, &random_fractions(&grid, 4));
    let PressureSolver::MultigridCg(mut mg) =
        PressureSolver::new(&grid, &weights, PressureSolverKind::MultigridCg).unwrap()
    else {
        unreachable!()
    };
    let mut rng = Lcg(9);
    let mut b: Vec<f64> = (0..mg.multigrid().unknowns())
        .map(|_| rng.next() - 0.5)
        .collect();
    let e = mg.multigrid().solve(&mut b, CG_TOLERANCE, 3).unwrap_err();
    assert_eq!(e.iterations, 3);
    assert!(e.relative_residual > CG_TOLERANCE);
    let message = PressureError::NoConvergence {
        iterations: e.iterations,
        relative_residual: e.relative_residual,
    }
    .to_string();
    assert!(
        message.contains("fluid.finite_volume.pressure_solver"),
        "{message}"
    );
}
