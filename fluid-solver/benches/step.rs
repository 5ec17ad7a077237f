//! One whole fluid step of a coupled run on paper case 1's fluid (cases/paper-hexagonal/case1.toml:
//! 20 um cells, dt_fluid = 1e-5 s, inlet 0.002 m/s, steady start), two-way, with the fluid
//! fraction replaced every step: a field of particles moved with the flow every step and
//! `coupling.fluid_fraction_tolerance = 0`, so every step maps a new fluid fraction and
//! changes the pressure matrix. Per phase, medians over the timed steps, in the order of the
//! engine's step (fluid-solver/src/run.rs):
//! - mapping: `FiniteVolumeFlow::map_particles` (volume and momentum onto the grid);
//! - coupling update: face fractions, weights, the pressure matrix (and any refactorisation);
//! - predictor, pressure (divergence and solve), correction: `TransientSolver::advance`;
//! - rest of step: the stability bound and the sampler's gradient refresh;
//! - diagnostics: what `fluid_flux.csv` gets every step (divergence, balance, along gravity);
//! - sampling: the samples of all particles, as `send_samples` builds them.
//!
//! ```text
//! cargo bench -p fluid-solver --bench step
//! STEP_BENCH_GRIDS=40,20,10 STEP_BENCH_PARTICLES=300 STEP_BENCH_STEPS=200 \
//!   STEP_BENCH_SOLVER=cholesky cargo bench -p fluid-solver --bench step
//! ```
//!
//! The particles (d = 20 um) start at random places in the fluid of the pack's first two
//! columns and move with 0.9 times the fluid velocity sampled at them (the slip gives the drag
//! whose impulse over the step they report as `momentum_from_fluid_n_s`, as a DEM would).
//! Single thread. docs/BENCHMARKS.md has the numbers.

use cfddem_scene::{PressureSolverKind, Scene};
use coupling_protocol::ParticleState;
use fluid_solver::fv::FiniteVolumeFlow;
use nalgebra::Point3;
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

/// CPU time of this thread, s.
fn cpu_s() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into `t`, which lives on this stack frame.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn env_list(var: &str, default: &[u32]) -> Vec<u32> {
    std::env::var(var)
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| default.to_vec())
}

const PHASES: [&str; 9] = [
    "mapping",
    "coupling update",
    "predictor",
    "pressure",
    "correction",
    "rest of step",
    "diagnostics",
    "sampling",
    "whole step",
];

fn main() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../cases/paper-hexagonal/case1.toml");
    let particles = env_list("STEP_BENCH_PARTICLES", &[300])[0] as usize;
    let steps = env_list("STEP_BENCH_STEPS", &[200])[0] as usize;
    let warm = 5;
    let solver = match std::env::var("STEP_BENCH_SOLVER").as_deref() {
        Ok("multigrid-cg") => PressureSolverKind::MultigridCg,
        _ => PressureSolverKind::Cholesky,
    };
    println!(
        "paper case 1 fluid, two-way, fluid fraction replaced every step; {particles} particles, \
         {steps} timed steps after {warm}; pressure solver {solver:?}; single thread"
    );
    for um in env_list("STEP_BENCH_GRIDS", &[20]) {
        let mut scene = Scene::load(&path).unwrap();
        scene.coupling.fluid_fraction_tolerance = 0.0;
        let fv = scene
            .fluid
            .as_mut()
            .and_then(|f| f.finite_volume.as_mut())
            .unwrap();
        fv.cell_size_m = um as f64 * 1e-6;
        fv.pressure_solver = solver;
        let dt = scene.coupling.dt_fluid_s;
        let radius = 0.5 * scene.particles.diameter_m;
        let t0 = Instant::now();
        let mut flow = FiniteVolumeFlow::from_scene(&scene).unwrap();
        let setup = t0.elapsed().as_secs_f64();
        // Random places in the fluid between x = 0.5 and 1.6 mm (the first two columns),
        // at least a radius from every solid.
        let mut rng = Lcg(7);
        let len = flow.grid.length;
        let mut ps = Vec::new();
        while ps.len() < particles {
            let x = Point3::new(
                0.5e-3 + 1.1e-3 * rng.next(),
                len[1] * rng.next(),
                len[2] * rng.next(),
            );
            let clear = (0..6).all(|k| {
                let mut y = x;
                y[k / 2] += if k % 2 == 0 { radius } else { -radius };
                !flow.grid.solids.is_solid(&y)
            });
            if clear {
                ps.push(ParticleState {
                    id: ps.len() as u64,
                    position_m: x.into(),
                    velocity_m_s: [0.0; 3],
                    radius_m: radius,
                    momentum_from_fluid_n_s: [0.0; 3],
                });
            }
        }
        let mut times: Vec<[f64; 9]> = Vec::new();
        // CPU time of mapping, the whole fluid step, diagnostics, sampling and all of it.
        let mut cpu: Vec<[f64; 5]> = Vec::new();
        let (mut refactorizations, mut iterations) = (0u64, 0u64);
        let f0 = flow.transient.pressure.factorizations();
        for step in 0..warm + steps {
            let mut t = [0.0; 9];
            let mut c = [0.0; 5];
            let c0 = cpu_s();
            let start = Instant::now();
            let r = flow.map_particles(&ps, dt).unwrap().unwrap();
            assert!(r.fluid_fraction_updated || step == 0 || particles == 0);
            t[0] = start.elapsed().as_secs_f64();
            let c1 = cpu_s();
            let t1 = Instant::now();
            let report = flow.step(dt).unwrap();
            let whole = t1.elapsed().as_secs_f64();
            let c2 = cpu_s();
            let pt = flow.transient.times;
            t[1] = pt.coupling_update_s;
            t[2] = pt.predictor_s;
            t[3] = pt.pressure_s;
            t[4] = pt.correction_s;
            t[5] = whole - (t[1] + t[2] + t[3] + t[4]);
            let t2 = Instant::now();
            let div = flow.transient.relative_divergence(&flow.grid, &flow.state);
            let balance = flow.balance();
            let along = flow.along_gravity();
            std::hint::black_box((div, balance, along));
            t[6] = t2.elapsed().as_secs_f64();
            let c3 = cpu_s();
            let t3 = Instant::now();
            flow.begin_samples();
            for p in ps.iter_mut() {
                let s = flow.sample_for_interval(p, dt);
                // The DEM's interval: the particle follows the fluid with a slip, and reports
                // the drag's impulse.
                for k in 0..3 {
                    p.velocity_m_s[k] = 0.9 * s.fluid_velocity_m_s[k];
                    p.position_m[k] += p.velocity_m_s[k] * dt;
                    p.momentum_from_fluid_n_s[k] = s.drag_force_n[k] * dt;
                }
            }
            t[7] = t3.elapsed().as_secs_f64();
            t[8] = start.elapsed().as_secs_f64();
            let c4 = cpu_s();
            c[0] = c1 - c0;
            c[1] = c2 - c1;
            c[2] = c3 - c2;
            c[3] = c4 - c3;
            c[4] = c4 - c0;
            if step >= warm {
                times.push(t);
                cpu.push(c);
                refactorizations += u64::from(report.refactorized);
                iterations += u64::from(report.pressure_iterations);
            } else if step + 1 == warm {
                refactorizations = 0;
            }
        }
        let factorizations = flow.transient.pressure.factorizations() - f0;
        println!(
            "\n{um} um: grid {:?}, {} pressure unknowns, set-up {setup:.2} s; over {steps} steps: \
             {refactorizations} steps refactorised ({factorizations} factorisations in all), \
             {iterations} CG iterations; pressure drop at the end {:.9} Pa",
            flow.grid.n,
            flow.grid.fluid_cell_count(),
            flow.balance().pressure_drop_pa()
        );
        println!(
            "| phase | wall, median (ms) | wall, mean (ms) | CPU, median (ms) | CPU, mean (ms) |"
        );
        println!("|---|---:|---:|---:|---:|");
        // The CPU clock covers the phases outside the engine's fluid step, and the step whole.
        let cpu_of = |k: usize| match k {
            0 => Some(0),
            6 => Some(2),
            7 => Some(3),
            8 => Some(4),
            _ => None,
        };
        for (k, name) in PHASES.iter().enumerate() {
            let v: Vec<f64> = times.iter().map(|t| t[k]).collect();
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let (cm, ca) = match cpu_of(k) {
                Some(j) => {
                    let c: Vec<f64> = cpu.iter().map(|c| c[j]).collect();
                    let a = c.iter().sum::<f64>() / c.len() as f64;
                    (
                        format!("{:.3}", median(&c) * 1e3),
                        format!("{:.3}", a * 1e3),
                    )
                }
                None => ("".into(), "".into()),
            };
            println!(
                "| {name} | {:.3} | {:.3} | {cm} | {ca} |",
                median(&v) * 1e3,
                mean * 1e3
            );
            if k == 5 {
                let c: Vec<f64> = cpu.iter().map(|c| c[1]).collect();
                let a = c.iter().sum::<f64>() / c.len() as f64;
                println!(
                    "| (the engine's fluid step, phases above and rest) | | | {:.3} | {:.3} |",
                    median(&c) * 1e3,
                    a * 1e3
                );
            }
        }
    }
}
