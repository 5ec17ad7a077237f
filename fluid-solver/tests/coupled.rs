//! The finite-volume engine through the real coupling: `fluid_solver::run` in one thread, a
//! minimal DEM peer (a `DemEndpoint` sending fixed particles) in another, over iceoryx2.

mod common;

use cfddem_scene::Scene;
use common::*;
use coupling_protocol::drag::DragLaw;
use coupling_protocol::handshake::{Handshake, Role};
use coupling_protocol::{DemEndpoint, EndpointConfig, ParticleState};
use engine_kit::cli::EngineArgs;
use std::time::Duration;

#[test]
fn finite_volume_engine_answers_the_dem_each_coupling_step() {
    let dir = std::env::temp_dir().join(format!("fluid-coupled-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The paper's pack on 40 um cells, 3 coupling steps, a snapshot every step.
    let text = std::fs::read_to_string(root().join("cases/paper/fluid-pack.toml"))
        .unwrap()
        .replace("cell_size_m = 20e-6 ", "cell_size_m = 40e-6 ")
        .replace("end_time_s = 1e-4", "end_time_s = 3e-5")
        .replace("vtk_every_steps = 0", "vtk_every_steps = 1");
    let case = dir.join("case.toml");
    std::fs::write(&case, &text).unwrap();
    let scene = Scene::load(&case).unwrap();
    let run_id = format!("fvcoupled{}", std::process::id());
    let out = dir.join("out");
    let args = EngineArgs {
        case: case.clone(),
        run_id: Some(run_id.clone()),
        out: out.clone(),
        record: None,
        replay: None,
        replay_tolerance: None,
        end_time: None,
        resume: None,
    };
    let fluid = std::thread::spawn(move || fluid_solver::run(&args).map_err(|e| e.to_string()));

    let config = EndpointConfig {
        run_id,
        handshake: Handshake::new(Role::Dem, &scene.case_terms(), "test-dem", "0"),
        timeout: Duration::from_secs(60),
        connect_timeout: Duration::from_secs(60),
        slow_setup_advice: "raise coupling.connect_timeout_s".to_owned(),
        record: None,
        replay: None,
    };
    let mut dem = DemEndpoint::initialize(config).unwrap();
    let particles: Vec<ParticleState> = scene
        .particles
        .positions_m
        .iter()
        .enumerate()
        .map(|(i, x)| ParticleState {
            id: 10 + i as u64,
            position_m: *x,
            velocity_m_s: [0.0, 1e-4, 0.0],
            radius_m: 10e-6,
            momentum_from_fluid_n_s: [0.0; 3],
        })
        .collect();
    let steps = scene.coupling_steps();
    for n in 0..steps {
        dem.send(n as f64 * 1e-5, particles.len(), |i| particles[i])
            .unwrap();
        dem.receive(|header, samples| {
            assert_eq!(header.step, n + 1);
            assert_eq!(samples.len(), particles.len());
            for (s, p) in samples.iter().zip(&particles) {
                assert_eq!(s.id, p.id);
                let slip: Vec<f64> = (0..3)
                    .map(|k| s.fluid_velocity_m_s[k] - p.velocity_m_s[k])
                    .collect();
                let speed = slip.iter().map(|v| v * v).sum::<f64>().sqrt();
                let k = DragLaw::SchillerNaumann.coefficient(20e-6, speed, RHO, MU);
                assert!((s.drag_coefficient_n_s_m - k).abs() < 1e-12 * k);
                for c in 0..3 {
                    assert!((s.drag_force_n[c] - k * slip[c]).abs() <= 1e-12 * k * speed);
                }
                // Two-way (the default for a transient finite-volume fluid): the particle's own
                // volume (5 % of a 40 um cell here) is in the fraction, spread over the cells
                // within 40 um.
                assert!(
                    (0.95..1.0).contains(&s.fluid_fraction),
                    "{}",
                    s.fluid_fraction
                );
            }
            // At x = 0.5 mm, y = 0.6 mm the flow heads for the 0.1 mm throat between the first
            // column's cylinders (y = 0.3 and 0.9 mm), where the mean speed is 6 x 2 mm/s: it is
            // faster than the inlet's 2 mm/s and, on this symmetry line, along x; the pressure
            // falls along x.
            let u0 = samples[0].fluid_velocity_m_s;
            assert!(
                (0.002..0.012).contains(&u0[0]) && u0[1].abs() < 1e-9,
                "{u0:?}"
            );
            assert!(
                samples[0].pressure_gradient_pa_m[0] < 0.0,
                "{:?}",
                samples[0].pressure_gradient_pa_m
            );
        })
        .unwrap();
        dem.advance();
    }
    dem.send(steps as f64 * 1e-5, particles.len(), |i| particles[i])
        .unwrap();
    dem.finalize().unwrap();
    fluid.join().unwrap().unwrap();
    let flux = std::fs::read_to_string(out.join("fluid_flux.csv")).unwrap();
    assert_eq!(flux.lines().count(), 1 + 1 + steps as usize, "{flux}");
    let pvd = std::fs::read_to_string(out.join("fluid/fluid.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 1 + steps as usize);
    let vti = std::fs::read(out.join("fluid/fluid_0000001.vti")).unwrap();
    let vti = String::from_utf8_lossy(&vti);
    for name in [
        "velocity",
        "pressure",
        "fluid_fraction",
        "solid_mask",
        "open_volume_fraction",
    ] {
        assert!(vti.contains(&format!("Name=\"{name}\"")), "{name}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
