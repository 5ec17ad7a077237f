//! Wall time of the finite-volume solver on the paper's pack (cases/paper-hexagonal/fluid-pack.toml):
//! one transient fluid step (dt = 1e-5 s, the coupling step, sub-cycled if stability needs it)
//! and one steady solve from rest, at 20, 10 and 5 um cells. Medians; docs/FLUID.md has
//! the numbers.
//!
//!   cargo bench -p fluid-solver --bench fluid
//!   FLUID_BENCH_GRIDS=20,10 cargo bench -p fluid-solver --bench fluid   # a subset (um)
//!
//! The 5 um grid needs about 8 GB of memory and two minutes.

use cfddem_scene::{FluidBoundary, InitialFlow, Scene};
use fluid_solver::flow::FlowState;
use fluid_solver::fv::FiniteVolumeFlow;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn fmt(s: f64) -> String {
    if s < 1.0 {
        format!("{:.3} ms", s * 1e3)
    } else {
        format!("{s:.2} s")
    }
}

fn main() {
    let grids: Vec<u32> = std::env::var("FLUID_BENCH_GRIDS")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![20, 10, 5]);
    let inlet = 0.02; // the paper's fastest case: the most steady iterations
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../cases/paper-hexagonal/fluid-pack.toml");
    println!("paper pack, inlet {inlet} m/s, cut-cell walls, dt_fluid = 1e-5 s, single thread");
    let mut rows = Vec::new();
    let mut slow = false;
    for um in grids {
        let mut scene = Scene::load(&path).unwrap();
        let fv = scene
            .fluid
            .as_mut()
            .unwrap()
            .finite_volume
            .as_mut()
            .unwrap();
        fv.cell_size_m = um as f64 * 1e-6;
        fv.initial = InitialFlow::Rest;
        fv.boundaries.x_min = FluidBoundary::VelocityInlet {
            velocity_m_s: [inlet, 0.0, 0.0],
        };
        let t0 = Instant::now();
        let mut flow = FiniteVolumeFlow::from_scene(&scene).unwrap();
        let setup = t0.elapsed().as_secs_f64();
        let (steady_reps, step_reps) = match um {
            0..=6 => (1, 3),
            7..=12 => (3, 15),
            _ => (5, 300),
        };
        let mut steady = Vec::new();
        let mut iterations = 0;
        for _ in 0..steady_reps {
            flow.state = FlowState::at_rest(&flow.grid);
            let t0 = Instant::now();
            iterations = flow.solve_steady(1e-9, 60).unwrap().iterations;
            steady.push(t0.elapsed().as_secs_f64());
        }
        let dp = flow.balance().pressure_drop_pa();
        let mut steps = Vec::new();
        let mut substeps = 0;
        for _ in 0..step_reps + 2 {
            let t0 = Instant::now();
            substeps = flow.step(1e-5).unwrap().substeps;
            steps.push(t0.elapsed().as_secs_f64());
        }
        let step = median(steps[2..].to_vec());
        // What two-way coupling adds when the fluid fraction changes: a numeric factorisation,
        // against one solve with the factor.
        let mut factor = Vec::new();
        let mut solve = Vec::new();
        let mut rhs = vec![1e-3; flow.transient.pressure.unknowns()];
        for _ in 0..5 {
            let t0 = Instant::now();
            flow.transient.pressure.refactorize().unwrap();
            factor.push(t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            flow.transient.pressure.solve(&mut rhs).unwrap();
            solve.push(t0.elapsed().as_secs_f64());
        }
        println!(
            "{um} um: numeric factorisation {} median, solve {} median (5 each)",
            fmt(median(factor)),
            fmt(median(solve))
        );
        if um == 20 && step > 2e-3 {
            slow = true;
        }
        rows.push(format!(
            "| {um} | {:?} | {} | {} | {} | {substeps} | {} ({step_reps}) | {} ({steady_reps}, {iterations} it.) | {dp:.3} | {} |",
            flow.grid.n,
            flow.grid.cell_count(),
            flow.grid.fluid_cell_count(),
            flow.transient.pressure.factor_nonzeros(),
            fmt(step),
            fmt(median(steady)),
            fmt(setup)
        ));
        println!("{}", rows.last().unwrap());
    }
    println!("\n| cell (um) | cells | grid cells | pressure unknowns | Cholesky factor entries | substeps | transient step, median (reps) | steady solve, median (reps) | dp (Pa) | setup |");
    println!("|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in rows {
        println!("{r}");
    }
    if slow {
        println!("EXPECTATION NOT MET: one transient step on the 20 um grid took more than 2 ms (is the machine busy?)");
    }
}
