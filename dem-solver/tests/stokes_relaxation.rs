//! A single particle under Stokes drag against the analytic exponential approach
//! v(t) = u (1 - exp(-t / tau)), tau = m / (3 pi mu d) (Stokes 1851), without gravity.

use cfddem_scene::Scene;
use coupling_protocol::FluidSample;
use dem_solver::DemSimulation;
use std::path::Path;

fn scene(drag_update: &str) -> Scene {
    let text = format!(
        r#"
[run]
name = "stokes"
end_time_s = 1e-3
gravity_m_s2 = [0.0, 0.0, 0.0]
[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
drag_update = "{drag_update}"
[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001
[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 1
positions_m = [[0.0, 0.0, 0.0]]
"#
    );
    Scene::parse(&text, Path::new("stokes.toml")).unwrap()
}

/// Largest relative error of v_x against the analytic curve over 5 tau, sampled every
/// coupling interval.
fn worst_error(drag_update: &str) -> f64 {
    let (d, mu, rho_p, u) = (20e-6, 1e-3, 2600.0, 1e-3);
    let k = 3.0 * std::f64::consts::PI * mu * d;
    let m = rho_p * std::f64::consts::PI * d * d * d / 6.0;
    let tau = m / k;
    let mut sim = DemSimulation::from_scene(&scene(drag_update)).unwrap();
    let mut worst: f64 = 0.0;
    for n in 0..((5.0 * tau / 1e-5) as u64) {
        // What a fluid engine sends: the sample at the particle and the drag for its velocity.
        let v = sim.state.particles.velocity[0];
        sim.set_fluid(&[FluidSample {
            id: 0,
            fluid_velocity_m_s: [u, 0.0, 0.0],
            fluid_fraction: 1.0,
            drag_coefficient_n_s_m: k,
            drag_force_n: [k * (u - v[0]), -k * v[1], -k * v[2]],
            ..Default::default()
        }]);
        sim.advance_interval(n).unwrap();
        let exact = u * (1.0 - (-sim.state.time_s / tau).exp());
        worst = worst.max((sim.state.particles.velocity[0][0] - exact).abs() / u);
    }
    worst
}

/// Drag re-evaluated every DEM substep (1e-7 s = tau / 580). Velocity-Verlet evaluates
/// velocity-dependent forces at the half-step velocity (as LIGGGHTS does), which makes the
/// drag first order in dt/tau = 1.7e-3; measured 3.2e-4 of u. Bound: dt / (2 tau).
#[test]
fn substep_drag_follows_the_analytic_exponential() {
    let e = worst_error("substep");
    assert!(e < 0.5 * 1e-7 / 5.78e-5, "largest error {e:e} of u");
}

/// Drag held for the coupling interval (1e-5 s = tau / 5.8) is explicit Euler on the
/// relaxation: per interval the velocity deficit shrinks by 1 - dt/tau = 0.828 instead of
/// exp(-dt/tau) = 0.842, so the particle runs ahead of the curve; measured 3.4 % of u at
/// worst, and the terminal velocity is still exact (the fixed point is the same). This is the
/// speed-for-accuracy trade of holding drag, measured rather than hidden.
#[test]
fn interval_drag_lags_the_exponential_by_the_euler_error() {
    let e = worst_error("interval");
    assert!(e > 0.01 && e < 0.05, "largest error {e:e} of u");
}
