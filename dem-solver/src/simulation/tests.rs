//! Unit tests of the DEM pipeline: integration, fluid impulse, boundaries, start-up forces.

use super::*;
use crate::physics::WallLaw;
use std::path::Path;

fn scene(drag_update: &str, extra: &str) -> Scene {
    let text = format!(
        r#"
[run]
name = "unit"
end_time_s = 1e-3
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
capacity = 2
positions_m = [[0.0, 0.0, 0.0]]
{extra}
"#
    );
    Scene::parse(&text, Path::new("unit.toml")).unwrap()
}

/// Without a fluid force the particle falls with g (1 - rho_f/rho_p): x = a t^2 / 2
/// exactly (velocity-Verlet integrates constant acceleration without error).
#[test]
fn free_fall_with_buoyancy_is_exact() {
    let s = scene("interval", "");
    let mut sim = DemSimulation::from_scene(&s).unwrap();
    for n in 0..10 {
        sim.advance_interval(n).unwrap();
    }
    let a = s.run.gravity_m_s2[2] * (1.0 - 998.2 / 2600.0);
    let t = 1e-4;
    let z = sim.state.particles.position[0][2];
    assert!(
        (z - 0.5 * a * t * t).abs() < 1e-12 * (0.5 * a * t * t).abs(),
        "{z}"
    );
}

/// The impulse reported to the fluid equals the momentum change not due to gravity, to
/// round-off (the momentum the fluid must lose).
#[test]
fn reported_impulse_matches_the_momentum_change() {
    for mode in ["interval", "substep"] {
        let s = scene(mode, "");
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        let k = 3.0 * core::f64::consts::PI * 1e-3 * 20e-6;
        sim.set_fluid(&[FluidSample {
            id: 0,
            fluid_velocity_m_s: [1e-3, 0.0, 0.0],
            drag_coefficient_n_s_m: k,
            drag_force_n: [k * 1e-3, 0.0, 0.0],
            ..Default::default()
        }]);
        let p0 = sim.state.particles.momentum();
        sim.advance_interval(0).unwrap();
        let p1 = sim.state.particles.momentum();
        let imp = sim.state.particles.momentum_from_fluid[0];
        assert!(
            ((p1[0] - p0[0]) - imp[0]).abs() <= 1e-12 * imp[0].abs(),
            "{mode}: {} vs {}",
            p1[0] - p0[0],
            imp[0]
        );
    }
}

#[test]
fn non_finite_state_names_the_particle() {
    let s = scene("interval", "");
    let mut sim = DemSimulation::from_scene(&s).unwrap();
    sim.set_fluid(&[FluidSample {
        drag_force_n: [f64::NAN, 0.0, 0.0],
        ..Default::default()
    }]);
    let err = sim.advance_interval(0).unwrap_err().to_string();
    assert!(
        err.contains("particle 0 has a non-finite position"),
        "{err}"
    );
    assert!(err.contains("coupling.dt_dem_s"), "{err}");
}

/// A particle past the outlet leaves as exited, one pushed back past the inlet face as
/// exited_inlet; both are kept for one more report to the fluid (their momentum). Without
/// dem.inlet_x_m the one upstream stops the run, naming the inlet side.
#[test]
fn particles_leave_through_the_outlet_and_back_through_an_open_inlet() {
    let text = |inlet: &str| {
        format!(
            r#"
[run]
name = "unit"
end_time_s = 1e-3
gravity_m_s2 = [0.0, 0.0, 0.0]
[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001
[domain]
min_m = [0.0, 0.0, 0.0]
max_m = [1e-3, 1e-3, 1e-3]
periodic = [false, true, true]
[dem]
outlet_x_m = 1e-3
{inlet}
[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 3
positions_m = [[5e-6, 5e-4, 5e-4], [5e-4, 5e-4, 5e-4], [0.995e-3, 5e-4, 5e-4]]
"#
        )
    };
    let moving = |sim: &mut DemSimulation| {
        sim.state.particles.velocity[0] = Vector3::new(-1.0, 0.0, 0.0); // 10 um upstream per interval
        sim.state.particles.velocity[2] = Vector3::new(1.0, 0.0, 0.0);
    };
    let s = Scene::parse(&text("inlet_x_m = 0.0"), Path::new("unit.toml")).unwrap();
    let mut sim = DemSimulation::from_scene(&s).unwrap();
    moving(&mut sim);
    sim.advance_interval(0).unwrap();
    assert_eq!(sim.state.particles.len(), 1);
    assert_eq!(sim.state.particles.id[0], 1);
    assert_eq!(
        (sim.state.counters.exited, sim.state.counters.exited_inlet),
        (1, 1)
    );
    let mut gone: Vec<u64> = sim.state.departed.iter().map(|d| d.id).collect();
    gone.sort();
    assert_eq!(gone, [0, 2]);
    let upstream = sim.state.departed.iter().find(|d| d.id == 0).unwrap();
    assert!(upstream.position[0] < 0.0 && upstream.velocity[0] == -1.0);

    let s = Scene::parse(&text(""), Path::new("unit.toml")).unwrap();
    let mut sim = DemSimulation::from_scene(&s).unwrap();
    moving(&mut sim);
    let err = sim.advance_interval(0).unwrap_err().to_string();
    assert!(
        err.contains("particle 0 left the domain through the inlet side"),
        "{err}"
    );
}

const MATERIAL: &str = "[dem.material]\nshear_modulus_pa = 1e7\npoisson_ratio = 0.25\nrestitution = 0.55\nfriction = 0.8\n";

#[test]
fn a_time_step_above_rayleigh_is_refused_unless_allowed() {
    let mut s = scene("interval", MATERIAL);
    assert!(DemSimulation::from_scene(&s).is_ok());
    s.coupling.dt_dem_s = 1e-6;
    let err = DemSimulation::from_scene(&s).err().unwrap().to_string();
    assert!(
        err.contains("181.1 % of the Rayleigh time step")
            && err.contains("reduce coupling.dt_dem_s"),
        "{err}"
    );
    s.dem.allow_dt_above_rayleigh = true;
    assert!(DemSimulation::from_scene(&s).is_ok());
}

/// Momentum of an isolated periodic box with contacts is conserved to round-off: every
/// contact force is applied as +f / -f.
#[test]
fn momentum_of_an_isolated_periodic_box_is_conserved() {
    let mut positions = String::from("positions_m = [");
    let mut state = 7u64;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    // A loose lattice with jitter, random velocities: many collisions in 1 ms.
    let mut n = 0;
    for i in 0..6 {
        for j in 0..6 {
            for k in 0..3 {
                let x = [
                    (i as f64 + 0.5) * 25e-6,
                    (j as f64 + 0.5) * 25e-6,
                    (k as f64 + 0.5) * 25e-6,
                ];
                positions += &format!(
                    "[{:e},{:e},{:e}],",
                    x[0] + 1e-6 * rnd(),
                    x[1] + 1e-6 * rnd(),
                    x[2] + 1e-6 * rnd()
                );
                n += 1;
            }
        }
    }
    positions += "]";
    let extra = format!("{MATERIAL}[domain]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [150e-6, 150e-6, 75e-6]\nperiodic = [true, true, true]\n");
    let s = Scene::parse(
        &format!(
            "[run]\nname = \"box\"\nend_time_s = 1e-3\ngravity_m_s2 = [0.0, 0.0, 0.0]\n[coupling]\ndt_fluid_s = 1e-5\ndt_dem_s = 1e-7\nsubsteps = 100\n[fluid]\ndensity_kg_m3 = 998.2\nviscosity_pa_s = 0.001\n[particles]\ndiameter_m = 20e-6\ndensity_kg_m3 = 2600\ncapacity = {n}\n{positions}\n{extra}"
        ),
        Path::new("box.toml"),
    )
    .unwrap();
    let mut sim = DemSimulation::from_scene(&s).unwrap();
    for v in sim.state.particles.velocity.iter_mut() {
        *v = Vector3::new(
            0.02 * (rnd() - 0.5),
            0.02 * (rnd() - 0.5),
            0.02 * (rnd() - 0.5),
        );
    }
    let p0 = sim.state.particles.momentum();
    let scale = sim.state.particles.mass[0] * 0.01 * n as f64;
    let mut touched = 0;
    for step in 0..50 {
        sim.advance_interval(step).unwrap();
        touched = touched.max(sim.contacts().len());
    }
    let p1 = sim.state.particles.momentum();
    assert!(touched > 0, "no collision happened");
    for k in 0..3 {
        assert!(
            (p1[k] - p0[k]).abs() < 1e-12 * scale,
            "axis {k}: {} vs {}",
            p1[k],
            p0[k]
        );
    }
}

/// A scene of one DEM step per coupling interval (`substeps = 1`), no gravity, so each
/// `advance_interval` is one velocity-Verlet step under the forces of `extra` alone.
fn one_step_scene(positions: &str, extra: &str) -> Scene {
    let text = format!(
        "[run]\nname = \"unit\"\nend_time_s = 1e-6\ngravity_m_s2 = [0.0, 0.0, 0.0]\n\
         [coupling]\ndt_fluid_s = 1e-7\ndt_dem_s = 1e-7\nsubsteps = 1\n\
         [fluid]\ndensity_kg_m3 = 998.2\nviscosity_pa_s = 0.001\n\
         [particles]\ndiameter_m = 20e-6\ndensity_kg_m3 = 2600\ncapacity = 4\n\
         positions_m = {positions}\n{extra}"
    );
    Scene::parse(&text, Path::new("unit.toml")).unwrap()
}

/// Paper charge (cases 3-8), C, and a cutoff far beyond the pairs of these tests, m.
const COULOMB: &str = "[dem.coulomb]\ncharge_c = 1e-14\ncutoff_m = 1e-3\n";

/// Shifted-force Coulomb of paper eq. 15 between two charges of 1e-14 C at centre distance
/// `d` m with the 1 mm cutoff of [`COULOMB`], N (module docs of `coulomb.rs`).
fn coulomb_force_n(d: f64) -> f64 {
    let (q, rc) = (1e-14, 1e-3);
    crate::coulomb::COULOMB_CONSTANT_N_M2_C2 * q * q * (1.0 / (d * d) - 1.0 / (rc * rc))
}

fn slot_of(sim: &DemSimulation, id: u64) -> usize {
    sim.state
        .particles
        .id
        .iter()
        .position(|&i| i == id)
        .unwrap()
}

/// Regression: forces started at zero and the first step opened with a half kick on them,
/// so a charged pair released at rest gained half the velocity of the second step in the
/// first one (and kept that offset, F dt / (2 m), ever after). With the forces of the
/// initial state in place, the first step's increment is F dt / m of paper eq. 15, equal to
/// the second's. Tolerance 1e-6 relative: the force changes by 3e-8 over a step (the pair
/// moves 0.5 pm of its 30 um).
#[test]
fn a_charged_pair_at_rest_gets_the_whole_first_kick() {
    let d0 = 30e-6;
    let s = one_step_scene(&format!("[[0.0, 0.0, 0.0], [{d0:e}, 0.0, 0.0]]"), COULOMB);
    let mut sim = DemSimulation::from_scene(&s).unwrap();
    let m = sim.state.particles.mass[1];
    let expect = coulomb_force_n(d0) * 1e-7 / m;
    sim.advance_interval(0).unwrap();
    let dv1 = sim.state.particles.velocity[1];
    sim.advance_interval(1).unwrap();
    let dv2 = sim.state.particles.velocity[1][0] - dv1[0];
    assert!(
        (dv1[0] - expect).abs() <= 1e-6 * expect,
        "first step {:e} m/s, F dt / m {expect:e} m/s (ratio {})",
        dv1[0],
        dv1[0] / expect
    );
    assert!(
        (dv2 - dv1[0]).abs() <= 1e-6 * expect,
        "{dv2:e} vs {:e}",
        dv1[0]
    );
    // Newton's third law from the first step on.
    assert_eq!(
        sim.state.particles.velocity[0][0],
        -sim.state.particles.velocity[1][0]
    );
    // The start-up forces leave the Coulomb refresh schedule alone (first refresh at the
    // first step, as without them).
    let mut fresh = DemSimulation::from_scene(&s).unwrap();
    assert_eq!(fresh.state.coulomb_age, u64::MAX);
    fresh.advance_interval(0).unwrap();
    assert_eq!(fresh.state.coulomb_age, 0);
}

/// Regression: a particle inserted at the end of an interval started the next one with no
/// force, and its partners without its reaction. Here one particle is inserted (at the end
/// of interval 1) beside a charged particle at rest: in its first step it and its partner
/// gain F dt / m of paper eq. 15 at their distance at insertion, each, equal to the
/// increments of the step after. Tolerance 1e-6 relative (as above).
#[test]
fn an_inserted_particle_carries_its_forces_into_its_first_step() {
    let insertion = "[domain]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [100e-6, 60e-6, 60e-6]\n\
         [dem.insertion]\nplane_x_m = 20e-6\nrate_per_s = 6e6\nvelocity_m_s = [0.0, 0.0, 0.0]\nseed = 5\n";
    let s = one_step_scene("[[50e-6, 30e-6, 30e-6]]", &format!("{COULOMB}{insertion}"));
    let mut sim = DemSimulation::from_scene(&s).unwrap();
    sim.advance_interval(0).unwrap();
    assert_eq!(sim.state.particles.len(), 1);
    sim.advance_interval(1).unwrap();
    assert_eq!(
        sim.state.particles.len(),
        2,
        "one particle inserted after interval 1"
    );
    let (a, b) = (slot_of(&sim, 0), slot_of(&sim, 1));
    let p = &sim.state.particles;
    assert_eq!(
        (p.velocity[a], p.velocity[b]),
        (Vector3::zeros(), Vector3::zeros())
    );
    let d: [f64; 3] = core::array::from_fn(|k| p.position[b][k] - p.position[a][k]);
    let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let scale = coulomb_force_n(dist) * 1e-7 / p.mass[b];
    let expect: [f64; 3] = core::array::from_fn(|k| scale * d[k] / dist);
    let mut steps = Vec::new();
    for n in 2..4 {
        let before: ([f64; 3], [f64; 3]) = (
            sim.state.particles.velocity[slot_of(&sim, 0)].into(),
            sim.state.particles.velocity[slot_of(&sim, 1)].into(),
        );
        sim.advance_interval(n).unwrap();
        let after: ([f64; 3], [f64; 3]) = (
            sim.state.particles.velocity[slot_of(&sim, 0)].into(),
            sim.state.particles.velocity[slot_of(&sim, 1)].into(),
        );
        let dv = |x: [f64; 3], y: [f64; 3]| -> [f64; 3] { core::array::from_fn(|k| y[k] - x[k]) };
        steps.push((dv(before.0, after.0), dv(before.1, after.1)));
    }
    let err = |v: [f64; 3], sign: f64| {
        (0..3)
            .map(|k| (v[k] - sign * expect[k]).abs())
            .fold(0.0, f64::max)
            / scale
    };
    for (n, (anchor, inserted)) in steps.iter().enumerate() {
        let (e_new, e_partner) = (err(*inserted, 1.0), err(*anchor, -1.0));
        assert!(
            e_new <= 1e-6 && e_partner <= 1e-6,
            "step {} after insertion: inserted {inserted:?}, partner {anchor:?}, F dt / m \
             {expect:?} (rel err {e_new:e}, {e_partner:e})",
            n + 1
        );
    }
}

/// Regression: a contact present at the start (a particle pressed 5 nm into a floor, no
/// normal velocity, moving along it at 0.1 mm/s, no damping) pushed with half its force in
/// the first step. The first step's
/// increment is now F dt / m with F the Hertz force 4/3 E* sqrt(r) delta^1.5, equal to the
/// second's; tolerance 1e-6 relative (the sphere is made heavy, so that over the two steps
/// the overlap changes by 1.5e-7 of itself, the force by 2.2e-7). The start-up force must not advance the tangential
/// spring: after one step it holds exactly dt v_t, not twice that.
#[test]
fn a_contact_present_at_the_start_acts_in_full_from_the_first_step() {
    let material = "[dem.material]\nshear_modulus_pa = 1e7\npoisson_ratio = 0.25\nrestitution = 1.0\nfriction = 0.8\n\
         [[dem.planes]]\npoint_m = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\n";
    let mut s = one_step_scene("[[0.0, 0.0, 9.995e-6]]", material);
    s.particles.initial_velocity_m_s = [1e-4, 0.0, 0.0];
    // A heavy sphere, so that the overlap barely changes over the two steps.
    s.particles.density_kg_m3 = 2.6e8;
    let mut sim = DemSimulation::from_scene(&s).unwrap();
    let (r, m) = (sim.state.particles.radius[0], sim.state.particles.mass[0]);
    let delta = r - sim.state.particles.position[0][2];
    let Ok(WallLaw::Hertz(law)) = WallLaw::from_material(s.dem.material.as_ref().unwrap()) else {
        panic!("a Hertz wall law");
    };
    let expect = law.elastic_normal_force_n(delta, r) * 1e-7 / m;
    sim.advance_interval(0).unwrap();
    let dv1 = sim.state.particles.velocity[0][2];
    let (_, state) = sim.state.wall_states[0][0];
    let h = state.tangential_overlap_m[0];
    assert!(
        (h - 1e-7 * 1e-4).abs() <= 1e-12 * 1e-11,
        "tangential spring after one step {h:e} m, dt v_t = 1e-11 m"
    );
    sim.advance_interval(1).unwrap();
    let dv2 = sim.state.particles.velocity[0][2] - dv1;
    assert!(
        (dv1 - expect).abs() <= 1e-6 * expect,
        "first step {dv1:e} m/s, F dt / m {expect:e} m/s (ratio {})",
        dv1 / expect
    );
    assert!((dv2 - dv1).abs() <= 1e-6 * expect, "{dv2:e} vs {dv1:e}");
}

/// The drag check's boundary is the particle's relaxation time: in Stokes drag K_D = 3 pi mu d
/// and m = rho pi d^3 / 6, so tau = m / K_D = rho d^2 / (18 mu). A particle whose tau is 10 %
/// above the step the drag is applied over runs; 10 % below, it is refused, naming tau (to
/// round-off) and the key; "interval" applies it over the coupling step, "substep" over a DEM
/// step.
#[test]
fn a_drag_stiffer_than_its_step_is_refused_at_the_relaxation_time() {
    let (mu, rho) = (1e-3f64, 2600.0f64);
    for (mode, step) in [("substep", 1e-7), ("interval", 1e-5)] {
        let d_at_step = (18.0 * mu * step / rho).sqrt();
        for (factor, refused) in [(1.1f64, false), (0.9, true)] {
            let d = d_at_step * factor.sqrt();
            let text = format!(
                "[run]\nname = \"unit\"\nend_time_s = 1e-3\n[coupling]\ndt_fluid_s = 1e-5\ndt_dem_s = 1e-7\nsubsteps = 100\ndrag_update = \"{mode}\"\n[fluid]\ndensity_kg_m3 = 998.2\nviscosity_pa_s = {mu:e}\n[particles]\ndiameter_m = {d:e}\ndensity_kg_m3 = {rho:e}\ncapacity = 1\npositions_m = [[0.0, 0.0, 0.0]]\n"
            );
            let s = Scene::parse(&text, Path::new("unit.toml")).unwrap();
            let mut sim = DemSimulation::from_scene(&s).unwrap();
            let k = 3.0 * core::f64::consts::PI * mu * d;
            sim.set_fluid(&[FluidSample {
                drag_coefficient_n_s_m: k,
                ..Default::default()
            }]);
            let tau = rho * d * d / (18.0 * mu);
            match sim.check_drag_step() {
                Ok(()) => assert!(!refused, "{mode}: tau {tau:e} s, step {step:e} s"),
                Err(NumericalError::StiffDrag {
                    relaxation_time_s,
                    step_s,
                    key,
                    ..
                }) => {
                    assert!(refused, "{mode}: tau {tau:e} s refused");
                    assert!((relaxation_time_s - tau).abs() < 1e-12 * tau);
                    assert_eq!(step_s, step);
                    let expected = if mode == "substep" {
                        "coupling.dt_dem_s"
                    } else {
                        "coupling.drag_update"
                    };
                    assert!(key.contains(expected), "{key}");
                }
                Err(e) => panic!("{e}"),
            }
        }
    }
}

/// `dem.max_overlap_fraction`: a head-on impact at 6 m/s relative of two paper particles
/// reaches a Hertz peak overlap of 0.21 r (d_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5)); the
/// default limit of 0.1 r stops it naming the key to raise, a limit of 0.3 r lets it rebound.
#[test]
fn the_overlap_limit_is_the_scenes() {
    let run = |limit: &str| {
        let s = one_step_scene(
            "[[0.0, 0.0, 0.0], [20.2e-6, 0.0, 0.0]]",
            &format!(
                "velocities_m_s = [[3.0, 0.0, 0.0], [-3.0, 0.0, 0.0]]\n[dem]\n{limit}\n\
                 [dem.material]\nshear_modulus_pa = 1e7\npoisson_ratio = 0.25\n\
                 restitution = 0.9\nfriction = 0.5\n"
            ),
        );
        let mut sim = DemSimulation::from_scene(&s).unwrap();
        for n in 0..100 {
            sim.advance_interval(n)?;
        }
        Ok::<_, NumericalError>(sim)
    };
    let err = run("").err().expect("the default limit stops the impact");
    let NumericalError::Overlap { percent, limit, .. } = &err else {
        panic!("{err}");
    };
    assert!(*percent > 10.0 && *limit == 10.0, "{err}");
    assert!(
        err.to_string().contains("raise dem.max_overlap_fraction"),
        "{err}"
    );
    let sim = run("max_overlap_fraction = 0.3").unwrap();
    let v = sim.state.particles.velocity[slot_of(&sim, 0)][0];
    assert!(v < 0.0, "rebounds: {v}");
}
