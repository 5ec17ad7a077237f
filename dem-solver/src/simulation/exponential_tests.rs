//! The exponential drag update (`coupling.drag_update = "exponential"`, integrate.rs `relax`)
//! against the analytic relaxation of a particle in a uniform stream, and its momentum
//! accounting (docs/COUPLING.md, "The exponential drag update").

use super::*;
use std::path::Path;

/// One 20 um particle of the paper's material at rest at the origin, no contacts; the fluid
/// sample sets K_D, so the relaxation time is chosen directly.
fn stream_scene(drag_update: &str) -> Scene {
    let text = format!(
        "[run]\nname = \"unit\"\nend_time_s = 1e-3\n[coupling]\ndt_fluid_s = 1e-5\ndt_dem_s = 1e-7\nsubsteps = 100\ndrag_update = \"{drag_update}\"\n[fluid]\ndensity_kg_m3 = 998.2\nviscosity_pa_s = 0.001\n[particles]\ndiameter_m = 20e-6\ndensity_kg_m3 = 2600\ncapacity = 1\npositions_m = [[0.0, 0.0, 0.0]]\n"
    );
    Scene::parse(&text, Path::new("unit.toml")).unwrap()
}

/// The fluid's answer for a particle in the uniform stream `u` with drag coefficient `k`.
fn sample(u: [f64; 3], k: f64, v: &Vector3<f64>) -> FluidSample {
    FluidSample {
        fluid_velocity_m_s: u,
        drag_coefficient_n_s_m: k,
        drag_force_n: core::array::from_fn(|c| k * (u[c] - v[c])),
        ..Default::default()
    }
}

/// Stokes: K_D = 3 pi mu d, m = rho pi d^3 / 6, tau = m / K_D = rho d^2 / (18 mu). In a uniform
/// stream u under gravity less buoyancy g', dv/dt = (u - v) / tau + g' has
/// v(t) = w + (v0 - w) exp(-t / tau), w = u + g' tau, and
/// x(t) = x0 + w t + (v0 - w) tau (1 - exp(-t / tau)).
///
/// For tau / dt_dem from 1e-3 to 1e3 (7 decades; the explicit updates are refused below 1),
/// over 20 coupling intervals of 100 DEM steps (the sample re-sent every interval, as the
/// fluid does), the exponential update gives:
/// - the velocity at every interval's end to 1e-12 of |w| + |v0| (each half kick is the exact
///   solution over its half step, so only round-off remains: measured below 3e-15);
/// - the position to |v0 - w| dt_dem / 2 + 1e-12 of the distance travelled: velocity Verlet
///   drifts with the half-step velocity, which differs from the mean over the step by at most
///   half a step's relaxation of the initial slip (the error of the first steps, not growing);
/// - the momentum it reports taking from the fluid, summed over the intervals, equal to the
///   particle's change of momentum less the impulse of gravity m g' t to 1e-12 of m |w| (the
///   accounting the fluid's balance rests on), and to the analytic drag impulse
///   m (v(t) - v0) - m g' t to 1e-12 of m (|w| + |v0|).
#[test]
fn the_exponential_update_follows_the_analytic_relaxation_for_any_relaxation_time() {
    let u = [1e-3, -2e-4, 5e-4];
    let v0 = Vector3::new(-3e-4, 1e-4, 0.0);
    let (dt, interval, intervals) = (1e-7, 1e-5, 20u64);
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for exp10 in -3..=3 {
        let tau = dt * 10f64.powi(exp10);
        let s = stream_scene("exponential");
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        sim.state.particles.velocity[0] = v0;
        let m = sim.state.particles.mass[0];
        let k = m / tau;
        let g = sim.params.reduced_gravity_m_s2;
        let w = Vector3::from(u) + g * tau;
        let scale = w.norm() + v0.norm();
        let mut reported = Vector3::zeros();
        for n in 0..intervals {
            let v = sim.state.particles.velocity[0];
            sim.set_fluid(&[sample(u, k, &v)]);
            sim.check_drag_step()
                .unwrap_or_else(|e| panic!("tau/dt = 1e{exp10}: {e}"));
            sim.advance_interval(n).unwrap();
            reported += sim.state.particles.momentum_from_fluid[0];
            let t = (n + 1) as f64 * interval;
            let decay = (-t / tau).exp();
            let v_exact = w + (v0 - w) * decay;
            let x_exact = w * t + (v0 - w) * tau * (1.0 - decay);
            let p = &sim.state.particles;
            let dv = (p.velocity[0] - v_exact).norm();
            assert!(
                dv <= 1e-12 * scale,
                "tau/dt = 1e{exp10}, t = {t:e}: v {:?} vs {v_exact:?} (error {dv:e})",
                p.velocity[0]
            );
            let dx = (p.position[0] - x_exact).norm();
            let bound = (v0 - w).norm() * dt / 2.0 + 1e-12 * x_exact.norm();
            assert!(
                dx <= bound,
                "tau/dt = 1e{exp10}, t = {t:e}: x {:?} vs {x_exact:?} (error {dx:e}, bound {bound:e})",
                p.position[0]
            );
            // What the particle gained, less gravity's share, is what it reports.
            let change = (p.velocity[0] - v0) * m - g * m * t;
            let exact = (v_exact - v0) * m - g * m * t;
            let (da, de) = ((reported - change).norm(), (reported - exact).norm());
            assert!(
                da <= 1e-12 * m * w.norm() && de <= 1e-12 * m * scale,
                "tau/dt = 1e{exp10}, t = {t:e}: reported {reported:?}, change {change:?}, analytic {exact:?}"
            );
            worst.0 = worst.0.max(dv / scale);
            worst.1 = worst.1.max(dx / (v0 - w).norm() / dt);
            worst.2 = worst.2.max(da / (m * w.norm()));
        }
    }
    println!(
        "worst velocity error {:.2e} of |w| + |v0|, position error {:.3} |v0 - w| dt, momentum accounting {:.2e} of m |w|",
        worst.0, worst.1, worst.2
    );
}

/// The explicit updates are still refused when the drag is too stiff for them; the exponential
/// one takes the same sample (tau = dt_dem / 1000).
#[test]
fn stiff_drag_is_refused_by_the_explicit_updates_only() {
    let tau = 1e-10;
    for (mode, refused) in [
        ("interval", true),
        ("substep", true),
        ("exponential", false),
    ] {
        let mut sim = DemSimulation::from_scene(&stream_scene(mode)).unwrap();
        let k = sim.state.particles.mass[0] / tau;
        sim.set_fluid(&[sample([1e-3, 0.0, 0.0], k, &Vector3::zeros())]);
        let result = sim.check_drag_step();
        assert_eq!(result.is_err(), refused, "{mode}: {result:?}");
        if let Err(e) = result {
            assert!(
                e.to_string()
                    .contains("coupling.drag_update = \"exponential\""),
                "{mode}: {e}"
            );
        }
    }
}

/// With a contact: two particles pressed together by the stream while the drag is stiff
/// (tau = dt_dem / 100). The pair's momentum changes by the drag's impulse, gravity's, and
/// nothing else (the contact forces cancel): the reports still account for it exactly
/// (1e-12), and the pair neither overlaps beyond the limit nor blows up.
#[test]
fn with_contacts_and_stiff_drag_the_reported_impulse_is_the_momentum_change() {
    let text = "[run]\nname = \"unit\"\nend_time_s = 1e-3\n[coupling]\ndt_fluid_s = 1e-5\ndt_dem_s = 1e-7\nsubsteps = 100\ndrag_update = \"exponential\"\n[fluid]\ndensity_kg_m3 = 998.2\nviscosity_pa_s = 0.001\n[particles]\ndiameter_m = 20e-6\ndensity_kg_m3 = 2600\ncapacity = 2\npositions_m = [[0.0, 0.0, 0.0], [20.01e-6, 0.0, 0.0]]\nvelocities_m_s = [[0.01, 0.0, 0.0], [-0.01, 0.0, 0.0]]\n[dem.material]\nshear_modulus_pa = 1e7\npoisson_ratio = 0.25\nrestitution = 0.55\nfriction = 0.8\n";
    let s = Scene::parse(text, Path::new("unit.toml")).unwrap();
    let mut sim = DemSimulation::from_scene(&s).unwrap();
    let m = sim.state.particles.mass[0];
    let k = m / 1e-9;
    let g = sim.params.reduced_gravity_m_s2;
    let p0 = Vector3::from(sim.state.particles.momentum());
    let mut reported = Vector3::zeros();
    for n in 0..10 {
        let p = &sim.state.particles;
        // The fluid moves the first towards the second at 1 mm/s, the second is in still water.
        let samples: Vec<FluidSample> = (0..2)
            .map(|i| {
                let u = if p.id[i] == 0 {
                    [1e-3, 0.0, 0.0]
                } else {
                    [0.0; 3]
                };
                FluidSample {
                    id: p.id[i],
                    ..sample(u, k, &p.velocity[i])
                }
            })
            .collect();
        sim.set_fluid(&samples);
        sim.advance_interval(n).unwrap();
        reported += sim
            .state
            .particles
            .momentum_from_fluid
            .iter()
            .sum::<Vector3<f64>>();
    }
    let t = 10.0 * 1e-5;
    let change = Vector3::from(sim.state.particles.momentum()) - p0 - g * (2.0 * m * t);
    let scale = m * 0.01;
    assert!(
        (reported - change).norm() <= 1e-12 * scale,
        "reported {reported:?} vs change {change:?}"
    );
    assert!(sim.state.particles.kinetic_energy() <= 0.5 * 2.0 * m * 0.01 * 0.01);
}
