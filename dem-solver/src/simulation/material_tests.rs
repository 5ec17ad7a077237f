//! Unit tests of particle and wall materials (docs/DEM.md, "Materials"): each pair's contact
//! law from the pair's effective values, checked against Hertz's impact and the input
//! restitution; gravity less buoyancy by material; the Rayleigh check on the smallest,
//! softest particle.

use super::*;
use crate::physics::{ParticleLaw, WallLaw};
use std::path::Path;

/// The scene of these tests: gravity `gravity`, one DEM step per coupling interval of `dt` s
/// (10^4 of them), the paper's material as the default (restitution 0.9), `extra` (the
/// particles' keys, then tables of materials, pairs and walls) in between.
fn scene(dt: f64, gravity: &str, extra: &str) -> Scene {
    let end = 1e4 * dt;
    let text = format!(
        "[run]\nname = \"unit\"\nend_time_s = {end:e}\ngravity_m_s2 = {gravity}\n\
         [coupling]\ndt_fluid_s = {dt:e}\ndt_dem_s = {dt:e}\nsubsteps = 1\n\
         [fluid]\ndensity_kg_m3 = 998.2\nviscosity_pa_s = 0.001\n\
         [particles]\ndiameter_m = 20e-6\ndensity_kg_m3 = 2600\ncapacity = 4\n{extra}\n\
         [dem.material]\nshear_modulus_pa = 1e7\npoisson_ratio = 0.25\nrestitution = 0.9\nfriction = 0.5\n"
    );
    Scene::parse(&text, Path::new("unit.toml")).unwrap()
}

const HARD: &str = "[[dem.materials]]\nname = \"hard\"\nshear_modulus_pa = 4e7\npoisson_ratio = 0.3\ndensity_kg_m3 = 7800\nrestitution = 0.3\n";

fn youngs(g: f64, nu: f64) -> f64 {
    2.0 * g * (1.0 + nu)
}

fn volume(r: f64) -> f64 {
    4.0 / 3.0 * core::f64::consts::PI * r * r * r
}

/// Runs until the particles have touched and parted (or `steps` run out): the number of
/// steps with a contact.
fn steps_in_contact(sim: &mut DemSimulation, steps: u64, wall: bool) -> u64 {
    let mut n = 0;
    for s in 0..steps {
        sim.advance_interval(s).unwrap();
        let touching = if wall {
            !sim.state.wall_states[0].is_empty()
        } else {
            !sim.contacts().is_empty()
        };
        if touching {
            n += 1;
        } else if n > 0 {
            break;
        }
    }
    n
}

/// Two spheres of different sizes and materials head-on at 0.2 m/s relative speed: the
/// contact lasts Hertz's t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5) with R* = r0 r1 / (r0 + r1)
/// (paper eq. 6), m* = m0 m1 / (m0 + m1) and 1/E* = (1 - nu0^2)/E0 + (1 - nu1^2)/E1 (paper
/// eq. 5 as corrected) within 0.5 % (a step is 0.06 % of it), for the pair's restitution 1,
/// neither material's own (0.9, 0.3); with the pair's 0.55 the relative speed after is 0.55 of
/// the one before within 1 %, and the momentum is kept to 1e-12. The same with the particles
/// listed the other way round: the pair's law is symmetric.
#[test]
fn two_materials_head_on_follow_hertz_with_the_pair_values() {
    let (r0, r1, v) = (10e-6, 20e-6, 0.2);
    let (m0, m1) = (2600.0 * volume(r0), 7800.0 * volume(r1));
    let e_star = 1.0 / ((1.0 - 0.0625) / youngs(1e7, 0.25) + (1.0 - 0.09) / youngs(4e7, 0.3));
    let (r_star, m_star) = (r0 * r1 / (r0 + r1), m0 * m1 / (m0 + m1));
    let t_c = 2.868 * (m_star * m_star / (r_star * e_star * e_star * v)).powf(0.2);
    for swapped in [false, true] {
        for e in [1.0, 0.55] {
            let (order, sign) = if swapped {
                ("\"hard\", \"default\"", -1.0)
            } else {
                ("\"default\", \"hard\"", 1.0)
            };
            let (d, x1) = if swapped {
                ("[40e-6, 20e-6]", -30.01e-6)
            } else {
                ("[20e-6, 40e-6]", 30.01e-6)
            };
            let extra = format!(
                "positions_m = [[0.0, 0.0, 0.0], [{x1:e}, 0.0, 0.0]]\n\
                 velocities_m_s = [[{:e}, 0.0, 0.0], [{:e}, 0.0, 0.0]]\n\
                 diameters_m = {d}\nmaterials = [{order}]\n{HARD}\
                 [[dem.pairs]]\nmaterials = [{order}]\nrestitution = {e:?}\n",
                0.1 * sign,
                -0.1 * sign,
            );
            let s = scene(1e-9, "[0.0, 0.0, 0.0]", &extra);
            let mut sim = DemSimulation::from_scene(&s).unwrap();
            let p0 = sim.state.particles.momentum();
            let n = steps_in_contact(&mut sim, 10_000, false);
            let p = &sim.state.particles;
            let rel = (p.velocity[1][0] - p.velocity[0][0]) * sign;
            let momentum = (p.momentum() - p0).norm();
            assert!(
                momentum < 1e-12 * m0 * v,
                "swapped {swapped}, e {e}: momentum changed by {momentum:e}"
            );
            let t = n as f64 * 1e-9;
            eprintln!(
                "swapped {swapped}, e {e}: contact {t:.6e} s (Hertz {t_c:.6e} s), restitution {:.5}",
                rel / v
            );
            if e == 1.0 {
                assert!(
                    (t - t_c).abs() < 5e-3 * t_c,
                    "swapped {swapped}: contact {t:e} s vs Hertz {t_c:e} s"
                );
            }
            assert!(
                (rel / v - e).abs() < 0.01 * e,
                "swapped {swapped}: restitution {} vs the pair's {e}",
                rel / v
            );
        }
    }
}

/// A sphere of the default material (restitution 0.9) sent at 0.1 m/s onto a plane of
/// material "polymer" (G = 2e7 Pa, nu = 0.3, its own restitution 0.9 too): with the pair's
/// restitution 1 the contact lasts Hertz's t_c with R* = r, m* = m and the elastic wall's
/// 1/E* = (1 - nu^2)/E + (1 - nu_w^2)/E_w within 0.5 %; with the pair's 0.4 the rebound speed
/// is 0.4 of the impact speed within 1 %. On a rigid wall (no material) the contact would be
/// 14 % shorter, which the tolerance tells apart.
#[test]
fn a_particle_on_a_wall_of_another_material_takes_the_pairs_values() {
    let (r, v) = (10e-6, 0.1);
    let m = 2600.0 * volume(r);
    let (e_p, e_w) = (youngs(1e7, 0.25), youngs(2e7, 0.3));
    let e_star = 1.0 / ((1.0 - 0.0625) / e_p + (1.0 - 0.09) / e_w);
    let t_c = 2.868 * (m * m / (r * e_star * e_star * v)).powf(0.2);
    let rigid = 2.868 * (m * m / (r * (e_p / 0.9375).powi(2) * v)).powf(0.2);
    assert!((t_c - rigid) / t_c > 0.1, "{t_c:e} vs rigid {rigid:e}");
    for e in [1.0, 0.4] {
        let extra = format!(
            "positions_m = [[0.0, 0.0, 10.01e-6]]\nvelocities_m_s = [[0.0, 0.0, -0.1]]\n\
             [[dem.planes]]\npoint_m = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\nmaterial = \"polymer\"\n\
             [[dem.materials]]\nname = \"polymer\"\nshear_modulus_pa = 2e7\npoisson_ratio = 0.3\ndensity_kg_m3 = 1200\n\
             [[dem.pairs]]\nmaterials = [\"polymer\", \"default\"]\nrestitution = {e:?}\n"
        );
        let s = scene(1e-9, "[0.0, 0.0, 0.0]", &extra);
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        let n = steps_in_contact(&mut sim, 10_000, true);
        let rebound = sim.state.particles.velocity[0][2];
        eprintln!(
            "e {e}: contact {:.6e} s (Hertz {t_c:.6e} s, rigid wall {rigid:.6e} s), rebound/impact {:.5}",
            n as f64 * 1e-9,
            rebound / v
        );
        if e == 1.0 {
            let t = n as f64 * 1e-9;
            assert!(
                (t - t_c).abs() < 5e-3 * t_c,
                "contact {t:e} s vs Hertz {t_c:e} s (rigid {rigid:e} s)"
            );
        }
        assert!(
            (rebound / v - e).abs() < 0.01 * e,
            "rebound {} of the impact speed vs the pair's {e}",
            rebound / v
        );
    }
}

/// One material is one law: the table of a scene with only `[dem.material]` holds exactly the
/// law the single-material constructors build (the results of such scenes are unchanged), and
/// a table of two materials is symmetric.
#[test]
fn one_material_is_the_single_law_and_tables_are_symmetric() {
    let s = scene(1e-7, "[0.0, 0.0, 0.0]", "positions_m = [[0.0, 0.0, 0.0]]\n[[dem.planes]]\npoint_m = [0.0, 0.0, -1e-3]\nnormal = [0.0, 0.0, 1.0]\n");
    let t = s.material_table().unwrap();
    let m = s.dem.material.as_ref().unwrap();
    let (Ok(ParticleLaws::Hertz(table)), Ok(ParticleLaw::Hertz(one))) =
        (ParticleLaws::from_table(&t), ParticleLaw::from_material(m))
    else {
        panic!("Hertz");
    };
    assert_eq!(table.iter().count(), 1);
    assert_eq!(table.get(0, 0), &one);
    let (Ok(WallLaws::Hertz(table)), Ok(WallLaw::Hertz(one))) =
        (WallLaws::from_table(&t), WallLaw::from_material(m))
    else {
        panic!("Hertz walls");
    };
    assert_eq!(table.get(0, 0), &one);

    let extra = format!(
        "positions_m = [[0.0, 0.0, 0.0]]\n{HARD}[[dem.pairs]]\nmaterials = [\"hard\", \"default\"]\nrestitution = 0.5\nfriction = 0.2\n"
    );
    let t = scene(1e-7, "[0.0, 0.0, 0.0]", &extra)
        .material_table()
        .unwrap();
    let Ok(ParticleLaws::Hertz(table)) = ParticleLaws::from_table(&t) else {
        panic!("Hertz");
    };
    assert_eq!(table.get(0, 1), table.get(1, 0));
    assert_ne!(table.get(0, 1), table.get(1, 1));
    assert_eq!(table.get(0, 1).tangential().friction(), 0.2);
    assert_eq!(t.pair(1, 1).restitution, 0.3);
    assert_eq!(t.pair(0, 0).restitution, 0.9);
}

/// Each material falls with its own g (1 - rho_f / rho): velocity-Verlet integrates a constant
/// acceleration exactly, so z = a t^2 / 2 to round-off for both particles.
#[test]
fn each_material_falls_with_its_own_buoyancy() {
    let extra = format!(
        "positions_m = [[0.0, 0.0, 0.0], [1e-3, 0.0, 0.0]]\nmaterials = [\"default\", \"hard\"]\n{HARD}\
         [[dem.pairs]]\nmaterials = [\"hard\", \"default\"]\nrestitution = 0.5\n"
    );
    let s = scene(1e-7, "[0.0, 0.0, -9.80665]", &extra);
    let mut sim = DemSimulation::from_scene(&s).unwrap();
    for n in 0..100 {
        sim.advance_interval(n).unwrap();
    }
    let t = 1e-5;
    for (i, rho) in [(0, 2600.0), (1, 7800.0)] {
        let a = -9.80665 * (1.0 - 998.2 / rho);
        let z = sim.state.particles.position[i][2];
        assert!(
            (z - 0.5 * a * t * t).abs() < 1e-12 * (0.5 * a * t * t).abs(),
            "particle {i}: z {z:e} vs {:e}",
            0.5 * a * t * t
        );
    }
}

/// The Rayleigh check takes the particle with the shortest T_R = pi R sqrt(rho / G) /
/// (0.1631 nu + 0.8766): a small soft particle among large ones. A step between its T_R and
/// the others' is refused, naming it; below its T_R it runs.
#[test]
fn the_rayleigh_check_takes_the_smallest_softest_particle() {
    let soft = "[[dem.materials]]\nname = \"soft\"\nshear_modulus_pa = 1e6\npoisson_ratio = 0.25\ndensity_kg_m3 = 2600\nrestitution = 0.9\n";
    let t_r = |r: f64, g: f64| {
        core::f64::consts::PI * r * (2600.0f64 / g).sqrt() / (0.1631 * 0.25 + 0.8766)
    };
    // A 4 um soft particle: T_R = 3.5e-7 s (the 20 um default ones: 5.5e-7 s).
    let smallest = t_r(2e-6, 1e6);
    assert!(1.2 * smallest < t_r(10e-6, 1e7));
    let extra = format!(
        "positions_m = [[0.0, 0.0, 0.0], [1e-3, 0.0, 0.0]]\ndiameters_m = [20e-6, 4e-6]\nmaterials = [\"default\", \"soft\"]\n{soft}"
    );
    let s = scene(1.2 * smallest, "[0.0, 0.0, 0.0]", &extra);
    let Err(e) = DemSimulation::from_scene(&s) else {
        panic!("a step above the small particle's Rayleigh step runs");
    };
    let msg = e.to_string();
    assert!(
        msg.contains("particles.positions_m[1] (diameter 4e-6 m, material \"soft\")"),
        "{msg}"
    );
    let NumericalError::AboveRayleigh { rayleigh, .. } = e else {
        panic!("{msg}");
    };
    assert!(
        (rayleigh / smallest - 1.0).abs() < 1e-12,
        "{rayleigh:e} vs {smallest:e}"
    );
    DemSimulation::from_scene(&scene(0.8 * smallest, "[0.0, 0.0, 0.0]", &extra)).unwrap();
}
