//! The paper's cohesion on liggghts-engine (LIGGGHTS' `cohesion sjkr`, src/cohesion.rs), measured
//! in LIGGGHTS itself: the scene's commands (`input::build`), a pair (and a particle on the
//! floor) set at a sweep of overlaps, and the force LIGGGHTS computes at each (`run 0`, at
//! rest: no damping). Against the analytic references: the JKR pull-off 3 pi gamma R* of paper
//! eqs. 3-4 as printed (dem-solver/src/contact/jkr.rs), paper eq. 14's wall attraction
//! K pi r delta, and the overlap where a pair rests, SJKR's analytic zero of the force. Skips, printing why, when this build has no libliggghts.so.

// Not every helper of the shared test module is used here.
#[allow(dead_code)]
mod common;

use common::{scratch, skip};
use liggghts_engine::ffi::Liggghts;
use liggghts_engine::mpi::World;
use liggghts_engine::{cohesion, input};
use std::f64::consts::PI;
use std::path::Path;

const DIAMETER_M: f64 = 20e-6;
const GAMMA_J_M2: f64 = 0.1;
/// Paper eq. 14's K, J/m^3 (the paper gives none; a value of the order the cases use).
const WALL_K_J_M3: f64 = 1e5;
/// Table 3: G = 1e7 Pa, nu = 0.25, so E = 2.5e7 Pa.
const YOUNGS_PA: f64 = 2.5e7;
const POISSON: f64 = 0.25;

const SCENE: &str = r#"
[run]
name = "cohesion-sweep"
end_time_s = 1e-5
gravity_m_s2 = [0.0, 0.0, 0.0]
[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-8
substeps = 1000
[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001
[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 3
positions_m = [[0.0, 0.0, 1e-4], [3e-5, 0.0, 1e-4], [0.0, 0.0, 2e-5]]
[domain]
min_m = [-2e-4, -2e-4, 0.0]
max_m = [2e-4, 2e-4, 4e-4]
periodic = [false, false, false]
[dem.material]
shear_modulus_pa = 1e7
poisson_ratio = 0.25
restitution = 0.55
friction = 0.8
surface_energy_j_m2 = 0.1
wall_cohesion_j_m3 = 1e5
[[dem.planes]]
point_m = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
"#;

#[test]
fn liggghts_cohesion_has_the_jkr_pull_off_and_eq_14s_wall_attraction() {
    if skip() {
        return;
    }
    let dir = scratch("cohesion-sweep");
    let scene = cfddem_scene::Scene::parse(SCENE, Path::new("sweep.toml")).unwrap();
    let built = input::build(&scene, Path::new("sweep.toml"), &dir.join("atoms.data")).unwrap();
    let world = World::init().unwrap();
    let mut lmp = Liggghts::open(&dir.join("log.liggghts"), world).unwrap();
    built.write_atoms().unwrap();
    for c in &built.commands {
        lmp.command(c);
    }
    let r = 0.5 * DIAMETER_M;
    // Atom 1 at x = 0, atom 2 at x = 2r - delta on the same line; atom 3 on the floor at
    // height r - delta. The force on atom 2 along +x (and on atom 3 along +z) at rest.
    let mut at = |delta: f64| -> (f64, f64) {
        lmp.command(&format!("set atom 2 x {:e}", DIAMETER_M - delta));
        lmp.command(&format!("set atom 3 z {:e}", r - delta));
        lmp.command("run 0 post no");
        let f = lmp.gather("f", 3);
        (f[3], f[8])
    };

    // The pair: the largest tension over a sweep of overlaps up to 5 % of a diameter.
    let r_star = 0.5 * r;
    let pull_off = 3.0 * PI * GAMMA_J_M2 * r_star;
    let steps = 2000;
    let (mut largest, mut at_overlap) = (0.0f64, 0.0);
    // Where the pair force turns from tension to repulsion: a bonded pair's resting overlap.
    let (mut before, mut resting) = ((0.0, f64::NAN), None);
    let mut wall_worst = 0.0f64;
    // Rigid wall, E_wall = 1e9 E: E* = 1 / ((1 - nu^2) / E (1 + 1e-9)), R* = r.
    let e_star_wall = YOUNGS_PA / ((1.0 - POISSON * POISSON) * (1.0 + 1e-9));
    for i in 1..=steps {
        let delta = 0.05 * DIAMETER_M * i as f64 / steps as f64;
        let (f_pair, f_wall) = at(delta);
        if -f_pair > largest {
            (largest, at_overlap) = (-f_pair, delta);
        }
        if resting.is_none() && before.1 < 0.0 && f_pair >= 0.0 {
            let (d0, f0) = before;
            resting = Some(d0 + (delta - d0) * -f0 / (f_pair - f0));
        }
        before = (delta, f_pair);
        // The wall: Hertz less eq. 14's K pi r delta; LIGGGHTS' geometric area makes it
        // K pi (r delta - delta^2 / 2) (src/cohesion.rs), a relative delta / (2 r) less.
        let hertz = 4.0 / 3.0 * e_star_wall * r.sqrt() * delta.powf(1.5);
        let attraction = hertz - f_wall;
        let eq14 = WALL_K_J_M3 * PI * r * delta;
        let rel = (attraction - eq14) / eq14;
        assert!(
            (rel + delta / (2.0 * r)).abs() <= 1e-6,
            "overlap {delta:e} m: wall attraction {attraction:e} N, eq. 14 {eq14:e} N"
        );
        wall_worst = wall_worst.max(rel.abs());
    }
    eprintln!(
        "largest pair tension {largest:e} N at overlap {at_overlap:e} m; JKR pull-off {pull_off:e} N; \
         wall attraction within {wall_worst:.2e} of eq. 14 up to 5 % overlap"
    );
    // The sweep's step is 5e-10 m around the maximum, where the tension is flat to second
    // order: the sampled maximum is within 1e-5 of the true one (seen: 5.5e-8).
    assert!(
        (largest - pull_off).abs() <= 1e-5 * pull_off,
        "largest tension {largest:e} N, JKR pull-off {pull_off:e} N"
    );
    // The zero of SJKR's k pi (2 R* delta - delta^2 / 4) against Hertz's (4/3) E* sqrt(R*)
    // delta^{3/2}, with s = sqrt(delta): (k pi / 4) s^2 + (4/3) E* sqrt(R*) s - 2 k pi R* = 0.
    // For the paper's particles 0.842 um, four times JKR's 0.203 um: where the bonded pairs of
    // case 2 rest in LIGGGHTS (docs/ENGINES.md, "Case 2 to 1 s").
    let e_star = cohesion::effective_modulus_pa(YOUNGS_PA, POISSON);
    let k = cohesion::sjkr_energy_density(GAMMA_J_M2, e_star, r_star);
    let (a, b, c) = (
        0.25 * k * PI,
        4.0 / 3.0 * e_star * r_star.sqrt(),
        2.0 * k * PI * r_star,
    );
    let s = 2.0 * c / (b + (b * b + 4.0 * a * c).sqrt());
    let resting = resting.expect("the pair force never turned repulsive up to 5 % overlap");
    eprintln!(
        "resting overlap {resting:e} m, SJKR's analytic zero {:e} m",
        s * s
    );
    // The crossing is interpolated between samples 5e-10 m apart on a smooth force.
    assert!(
        (resting / (s * s) - 1.0).abs() <= 1e-4,
        "resting overlap {resting:e} m, SJKR's analytic zero {:e} m",
        s * s
    );
    drop(lmp);
    world.stop();
}
