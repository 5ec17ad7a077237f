//! The fluid-force options of `[coupling]` on a free particle, against Newton's second law:
//! buoyancy -V rho_f g (on by default) and the pressure-gradient force -V grad p (off by
//! default), each applied exactly, with drag held or re-evaluated per substep.

use cfddem_scene::Scene;
use coupling_protocol::FluidSample;
use dem_solver::DemSimulation;
use std::path::Path;

const D: f64 = 20e-6;
const RHO_P: f64 = 2600.0;
const RHO_F: f64 = 998.2;
const G: f64 = 9.80665;

fn scene(options: &str) -> Scene {
    let text = format!(
        r#"
[run]
name = "forces"
end_time_s = 1e-3
[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
{options}
[fluid]
density_kg_m3 = {RHO_F}
viscosity_pa_s = 0.001
[particles]
diameter_m = {D}
density_kg_m3 = {RHO_P}
capacity = 1
positions_m = [[0.0, 0.0, 0.0]]
"#
    );
    Scene::parse(&text, Path::new("forces.toml")).unwrap()
}

/// Velocity after `intervals` coupling intervals under a fluid at rest with pressure gradient
/// `grad_p` and no drag.
fn velocity_after(options: &str, grad_p: [f64; 3], intervals: u64) -> [f64; 3] {
    let mut sim = DemSimulation::from_scene(&scene(options)).unwrap();
    for n in 0..intervals {
        sim.set_fluid(&[FluidSample {
            id: 0,
            fluid_fraction: 1.0,
            pressure_gradient_pa_m: grad_p,
            ..Default::default()
        }]);
        sim.advance_interval(n).unwrap();
    }
    sim.state.particles.velocity[0].into()
}

fn assert_close(got: f64, expected: f64, what: &str) {
    assert!(
        (got - expected).abs() <= 1e-12 * expected.abs(),
        "{what}: {got:e} against {expected:e}"
    );
}

#[test]
fn buoyancy_is_on_by_default_and_can_be_switched_off() {
    let t = 10.0 * 1e-5;
    let v = velocity_after("", [0.0; 3], 10);
    assert_close(v[2], -G * (1.0 - RHO_F / RHO_P) * t, "with buoyancy");
    let v = velocity_after("buoyancy = false", [0.0; 3], 10);
    assert_close(v[2], -G * t, "without buoyancy");
}

#[test]
fn the_pressure_gradient_force_is_minus_volume_times_gradient() {
    let volume = std::f64::consts::PI * D * D * D / 6.0;
    let m = RHO_P * volume;
    let grad = [-7400.0, 300.0, 0.0];
    let t = 10.0 * 1e-5;
    for drag in ["interval", "substep"] {
        let options =
            format!("pressure_gradient_force = true\nbuoyancy = false\ndrag_update = \"{drag}\"");
        let v = velocity_after(&options, grad, 10);
        assert_close(v[0], -volume * grad[0] / m * t, drag);
        assert_close(v[1], -volume * grad[1] / m * t, drag);
        // Off by default: the gradient is ignored.
        let v = velocity_after(&format!("drag_update = \"{drag}\""), grad, 10);
        assert_eq!((v[0], v[1]), (0.0, 0.0), "{drag}");
    }
}
