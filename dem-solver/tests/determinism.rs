//! The same scene gives bitwise identical results with 1 and 2 threads: every parallel pass
//! computes per-pair or per-particle values and sums them in a fixed order.

use cfddem_scene::Scene;
use dem_solver::DemSimulation;
use std::path::Path;

/// The paper's physics in a small slab: JKR, Coulomb with periodic images, a cylinder, a
/// floor, insertion at a high rate so that particles meet.
const SCENE: &str = r#"
[run]
name = "determinism"
end_time_s = 1e-3
gravity_m_s2 = [0.0, -9.81, 0.0]
[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001
[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 5000
[domain]
min_m = [0.0, 0.0, 0.0]
max_m = [0.6e-3, 0.3e-3, 0.05e-3]
periodic = [false, false, true]
[dem]
outlet_x_m = 0.6e-3
[[dem.planes]]
point_m = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
[[dem.cylinders]]
center_m = [0.52e-3, 0.15e-3]
radius_m = 0.05e-3
[dem.material]
shear_modulus_pa = 1e7
poisson_ratio = 0.25
restitution = 0.55
friction = 0.8
surface_energy_j_m2 = 0.1
wall_cohesion_j_m3 = 1e3
[dem.coulomb]
charge_c = 1e-15
cutoff_m = 1e-4
refresh_every_steps = 5
[dem.insertion]
plane_x_m = 0.05e-3
rate_per_s = 2e6
velocity_m_s = [0.05, -0.02, 0.0]
seed = 3
"#;

/// A block of 432 particles 1 um apart, so that the pair list (over 1500 pairs) is split
/// between threads.
fn block() -> String {
    let mut s = String::from("positions_m = [");
    for i in 0..12 {
        for j in 0..12 {
            for k in 0..2 {
                s += &format!(
                    "[{:e}, {:e}, {:e}],",
                    0.2e-3 + i as f64 * 21e-6,
                    20e-6 + j as f64 * 21e-6,
                    12e-6 + k as f64 * 25e-6
                );
            }
        }
    }
    s + "]\n"
}

fn run(
    threads: usize,
) -> (
    Vec<nalgebra::Vector3<f64>>,
    Vec<nalgebra::Vector3<f64>>,
    usize,
) {
    let text = SCENE.replace(
        "capacity = 5000\n",
        &format!("capacity = 5000\n{}", block()),
    );
    let scene = Scene::parse(&text, Path::new("determinism.toml")).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut sim = DemSimulation::from_scene(&scene).unwrap();
        // The parallel contact pass, not only the fused one a list this short gets by default.
        sim.params.parallel_from_pairs = 0;
        let mut contacts = 0;
        for n in 0..150 {
            sim.advance_interval(n).unwrap();
            contacts = contacts.max(sim.contacts().len());
        }
        (
            sim.state.particles.position.clone(),
            sim.state.particles.velocity.clone(),
            contacts,
        )
    })
}

#[test]
fn one_and_two_threads_give_identical_bits() {
    let (x1, v1, c1) = run(1);
    let (x2, v2, c2) = run(2);
    assert!(
        x1.len() > 300 && c1 > 50,
        "the scene must exercise contacts: {} particles, {c1} contacts",
        x1.len()
    );
    assert_eq!(c1, c2);
    let bits = |v: &[nalgebra::Vector3<f64>]| {
        v.iter()
            .flat_map(|a| a.iter().map(|x| x.to_bits()))
            .collect::<Vec<_>>()
    };
    assert!(bits(&x1) == bits(&x2), "positions differ");
    assert!(bits(&v1) == bits(&v2), "velocities differ");
}
