//! Validation of the Coulomb pass (paper eq. 15) against energy conservation and analytic
//! terminal speeds: two equal charges on the paper's particles released at rest, in free space
//! and with the slab's thin z period, integrated with velocity-Verlet through the whole pass
//! (`add_forces`, `total_energy`), for each image rule (`dem.coulomb.images`) and in water
//! (`dem.coulomb.relative_permittivity`). Each test states its reference and tolerance.
//!
//! Run `cargo test --release -p dem-solver coulomb -- --nocapture` to see the
//! measured drifts and errors; the timing test is `--ignored`.

use dem_solver::coulomb::{
    CoulombCells, CoulombImages, CoulombParams, CoulombRepulsion, Periodicity,
    COULOMB_CONSTANT_N_M2_C2,
};
use std::time::Instant;

/// Paper charge, C (cases 3-8).
const Q_C: f64 = 1e-14;
/// Paper particle: d = 20 um, rho = 2600 kg/m^3.
const DIAMETER_M: f64 = 20e-6;
const DENSITY_KG_M3: f64 = 2600.0;
/// Release distance, m.
const D0_M: f64 = 30e-6;
/// The DEM step of the paper's cases, s.
const DT_S: f64 = 1e-7;

fn particle_mass_kg() -> f64 {
    DENSITY_KG_M3 * std::f64::consts::PI / 6.0 * DIAMETER_M * DIAMETER_M * DIAMETER_M
}

/// Every image rule of `dem.coulomb.images`.
const RULES: [CoulombImages; 3] = [
    CoulombImages::Sum,
    CoulombImages::Nearest,
    CoulombImages::FreeSpace,
];

/// Water at 25 C, the relative permittivity docs/DEM.md quotes.
const WATER: f64 = 78.5;

fn coulomb(
    cutoff_m: f64,
    debye_length_m: Option<f64>,
    periods_m: [Option<f64>; 3],
) -> CoulombRepulsion {
    coulomb_with(cutoff_m, debye_length_m, periods_m, CoulombImages::Sum, 1.0)
}

fn coulomb_with(
    cutoff_m: f64,
    debye_length_m: Option<f64>,
    periods_m: [Option<f64>; 3],
    images: CoulombImages,
    relative_permittivity: f64,
) -> CoulombRepulsion {
    let params = CoulombParams {
        cutoff_m,
        debye_length_m,
        periodicity: Periodicity::new(periods_m),
        images,
        relative_permittivity,
    };
    CoulombRepulsion::new(params, DIAMETER_M).expect("valid Coulomb parameters")
}

struct Flight {
    /// Largest |E(t) - E(0)| / E(0) over the flight.
    max_energy_drift: f64,
    /// Speed of each particle at the end, m/s (checked equal for both).
    final_speed_m_s: f64,
    /// Initial (all potential) energy, J.
    initial_energy_j: f64,
    final_separation_m: [f64; 3],
    steps: usize,
}

/// Velocity-Verlet for two equal particles until `done(separation)` holds.
fn fly(
    c: &CoulombRepulsion,
    delta0_m: [f64; 3],
    done: impl Fn([f64; 3]) -> bool,
    max_steps: usize,
) -> Flight {
    let m = particle_mass_kg();
    let q = [Q_C, Q_C];
    let mut x = [[0.0; 3], delta0_m];
    // Particle 1 sits at delta0 from particle 0; both at rest.
    let mut v = [[0.0; 3]; 2];
    let mut cells = CoulombCells::new();
    let forces = |x: &[[f64; 3]; 2], cells: &mut CoulombCells| {
        let mut f = [[0.0; 3]; 2];
        c.add_forces(x, &q, &mut f, cells);
        f
    };
    let energy = |x: &[[f64; 3]; 2], v: &[[f64; 3]; 2], cells: &mut CoulombCells| {
        let ke: f64 = v
            .iter()
            .map(|u| 0.5 * m * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]))
            .sum();
        ke + c.total_energy(x, &q, cells)
    };
    let e0 = energy(&x, &v, &mut cells);
    let mut f = forces(&x, &mut cells);
    let mut drift: f64 = 0.0;
    let mut steps = 0;
    let sep = |x: &[[f64; 3]; 2]| [x[1][0] - x[0][0], x[1][1] - x[0][1], x[1][2] - x[0][2]];
    while !done(sep(&x)) {
        assert!(
            steps < max_steps,
            "flight did not finish in {max_steps} steps"
        );
        for i in 0..2 {
            for k in 0..3 {
                v[i][k] += 0.5 * DT_S * f[i][k] / m;
                x[i][k] += DT_S * v[i][k];
            }
        }
        f = forces(&x, &mut cells);
        for i in 0..2 {
            for k in 0..3 {
                v[i][k] += 0.5 * DT_S * f[i][k] / m;
            }
        }
        steps += 1;
        drift = drift.max((energy(&x, &v, &mut cells) - e0).abs() / e0);
    }
    let speed = |u: [f64; 3]| (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    let (s0, s1) = (speed(v[0]), speed(v[1]));
    assert!(
        (s0 - s1).abs() <= 1e-12 * s0,
        "equal masses move with equal speeds: {s0} vs {s1}"
    );
    Flight {
        max_energy_drift: drift,
        final_speed_m_s: s0,
        initial_energy_j: e0,
        final_separation_m: sep(&x),
        steps,
    }
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Free space, cutoff 3 mm = 100 d0, flown until the pair is beyond the cutoff, where the
/// shifted force is zero and the speed final; with every image rule (without periods they are
/// one law) and, free space, in water. References: energy conserved to 1e-6 relative; final
/// speed = sqrt(E_sf(d0) / m) (energy conservation, each particle carries half) to 1e-6
/// relative, and that is the bare-Coulomb v_inf = sqrt(k Q^2 / (eps_r m d0)) times
/// (1 - d0/r_c) exactly (module docs), checked to 1e-6 relative.
#[test]
fn coulomb_free_pair_final_speed_matches_analytic_v_inf() {
    let cases = RULES.map(|r| (r, 1.0)).into_iter();
    for (images, eps_r) in cases.chain([(CoulombImages::FreeSpace, WATER)]) {
        free_pair_final_speed(images, eps_r);
    }
}

fn free_pair_final_speed(images: CoulombImages, eps_r: f64) {
    let rc = 3e-3;
    let c = coulomb_with(rc, None, [None; 3], images, eps_r);
    let m = particle_mass_kg();
    let flight = fly(&c, [D0_M, 0.0, 0.0], |s| norm(s) > rc * 1.001, 10_000_000);
    let v_shifted = (flight.initial_energy_j / m).sqrt();
    let v_inf_bare = (COULOMB_CONSTANT_N_M2_C2 * Q_C * Q_C / (eps_r * m * D0_M)).sqrt();
    let err = (flight.final_speed_m_s - v_shifted).abs() / v_shifted;
    let err_bare = (flight.final_speed_m_s - v_inf_bare * (1.0 - D0_M / rc)).abs() / v_inf_bare;
    println!(
        "free pair, {images:?}, eps_r {eps_r}, r_c = {rc:e} m: {} steps, energy drift {:.3e}, final speed {:.9e} m/s, \
         shifted v_inf {v_shifted:.9e} (rel err {err:.3e}), bare v_inf {v_inf_bare:.9e} x (1 - d0/r_c) (rel err {err_bare:.3e})",
        flight.steps, flight.max_energy_drift, flight.final_speed_m_s
    );
    assert!(
        flight.max_energy_drift < 1e-6,
        "energy drift {:e}",
        flight.max_energy_drift
    );
    assert!(err < 1e-6, "final speed rel err {err:e}");
    assert!(
        err_bare < 1e-6,
        "bare v_inf (1 - d0/rc) rel err {err_bare:e}"
    );
}

/// Free space with a cutoff much longer than the flight (10 m): after flying to 100 d0 the
/// speed matches bare Coulomb, v(r) = v_inf sqrt(1 - d0/r), to the shift's bias (the shift
/// changes the energy released by k Q^2 (r - d0) / r_c^2, a relative d0 r / r_c^2 ~ 1e-9) and
/// the Verlet error: tolerance 1e-6 relative. Energy conserved to 1e-6 relative.
#[test]
fn coulomb_free_pair_with_far_cutoff_follows_bare_coulomb() {
    let c = coulomb(10.0, None, [None; 3]);
    let m = particle_mass_kg();
    let flight = fly(&c, [D0_M, 0.0, 0.0], |s| norm(s) > 100.0 * D0_M, 10_000_000);
    let r = norm(flight.final_separation_m);
    let v_inf = (COULOMB_CONSTANT_N_M2_C2 * Q_C * Q_C / (m * D0_M)).sqrt();
    let v_expect = v_inf * (1.0 - D0_M / r).sqrt();
    let err = (flight.final_speed_m_s - v_expect).abs() / v_expect;
    println!(
        "free pair, r_c = 10 m: {} steps to r = {r:.4e} m, energy drift {:.3e}, speed {:.9e} m/s, \
         bare Coulomb {v_expect:.9e} (rel err {err:.3e}), v_inf {v_inf:.6e}",
        flight.steps, flight.max_energy_drift, flight.final_speed_m_s
    );
    assert!(
        flight.max_energy_drift < 1e-6,
        "energy drift {:e}",
        flight.max_energy_drift
    );
    assert!(err < 1e-6, "speed vs bare Coulomb rel err {err:e}");
}

/// Periodic images along z (period 50 um, the slab) with r_c = 0.2 mm: up to 9 images of the
/// partner interact, appearing and vanishing at r_c as the pair separates. Released at
/// (30, 0, 10) um so the images also push along z. Flown until the in-plane separation is
/// beyond r_c (no image left). References: energy (kinetic + image-summed shifted energy)
/// conserved to 1e-6 relative; final speed sqrt(E(0) / m) to 1e-6 relative.
///
/// The same flight with `images = "none"`: the z period is ignored and the pair flies as in
/// free space (this integrator never wraps positions), with the same references.
#[test]
fn coulomb_pair_in_thin_z_period_conserves_energy_through_image_crossings() {
    let rules = [CoulombImages::Sum, CoulombImages::FreeSpace];
    for (images, debye) in rules
        .into_iter()
        .flat_map(|r| [(r, None), (r, Some(50e-6))])
    {
        let rc = 0.2e-3;
        let c = coulomb_with(rc, debye, [None, None, Some(50e-6)], images, 1.0);
        let m = particle_mass_kg();
        let in_plane = |s: [f64; 3]| (s[0] * s[0] + s[1] * s[1]).sqrt();
        let flight = fly(
            &c,
            [D0_M, 0.0, 10e-6],
            |s| in_plane(s) > rc * 1.001,
            20_000_000,
        );
        let v_expect = (flight.initial_energy_j / m).sqrt();
        let err = (flight.final_speed_m_s - v_expect).abs() / v_expect;
        println!(
            "z-periodic pair, {images:?}, r_c = {rc:e} m, debye {debye:?}: {} steps, energy drift {:.3e}, \
             final speed {:.9e} m/s, from energy {v_expect:.9e} (rel err {err:.3e})",
            flight.steps, flight.max_energy_drift, flight.final_speed_m_s
        );
        assert!(
            flight.max_energy_drift < 1e-6,
            "energy drift {:e}",
            flight.max_energy_drift
        );
        assert!(err < 1e-6, "final speed rel err {err:e}");
    }
}

/// `images = "nearest"` where it is a consistent law (every period at least 2 r_c): a pair
/// released 30 um apart across the seam of a 0.5 mm y period (raw separation 0.47 mm) flies
/// apart through its minimum image until that is beyond r_c. References: energy conserved to
/// 1e-6 relative, final speed sqrt(E(0) / m) to 1e-6 relative; and the image sum, which has
/// the same single image within reach here, gives the same final speed to 1e-12.
#[test]
fn coulomb_nearest_image_pair_across_a_seam_conserves_energy() {
    let (rc, period) = (0.2e-3, 0.5e-3);
    let periods = [None, Some(period), None];
    let m = particle_mass_kg();
    let nearest = |s: [f64; 3]| {
        let dy = s[1] - period * (s[1] / period).round();
        (s[0] * s[0] + dy * dy + s[2] * s[2]).sqrt()
    };
    let mut speeds = Vec::new();
    for images in [CoulombImages::Nearest, CoulombImages::Sum] {
        let c = coulomb_with(rc, None, periods, images, 1.0);
        let flight = fly(
            &c,
            [0.0, D0_M - period, 0.0],
            |s| nearest(s) > rc * 1.001,
            10_000_000,
        );
        let v_expect = (flight.initial_energy_j / m).sqrt();
        let err = (flight.final_speed_m_s - v_expect).abs() / v_expect;
        println!(
            "pair across a 0.5 mm seam, {images:?}: {} steps, energy drift {:.3e}, final speed \
             {:.9e} m/s, from energy {v_expect:.9e} (rel err {err:.3e})",
            flight.steps, flight.max_energy_drift, flight.final_speed_m_s
        );
        assert!(
            flight.max_energy_drift < 1e-6,
            "energy drift {:e}",
            flight.max_energy_drift
        );
        assert!(err < 1e-6, "final speed rel err {err:e}");
        speeds.push(flight.final_speed_m_s);
    }
    assert!(
        (speeds[0] - speeds[1]).abs() <= 1e-12 * speeds[1],
        "{speeds:?}"
    );
}

/// The force between two of the paper's particles side by side in the slab's plane at
/// contact (centres 20 um apart, r_c = 0.2 mm, the paper's cases' cutoff), for the paper's
/// charges, each image rule and vacuum or water: the table of docs/DEM.md (run with
/// `--nocapture`). References: "none" and "nearest" (the nearest image is the direct one) the
/// shifted law k q^2 / eps_r (1/d^2 - 1/r_c^2); "sum" that plus the partner's z images at
/// n 50 um, r_n = sqrt(d^2 + (n L)^2) < r_c, each pushing along x with
/// k q^2 / eps_r (1/r_n^2 - 1/r_c^2) d / r_n; relative 1e-13.
#[test]
fn coulomb_force_at_the_paper_contact_distance() {
    let (d, rc, lz) = (DIAMETER_M, 0.2e-3, 0.05e-3);
    let slab = [None, Some(1.2e-3), Some(lz)];
    let shifted = |r: f64| 1.0 / (r * r) - 1.0 / (rc * rc);
    let mut images = 0.0;
    for n in 1..=(rc / lz) as i32 {
        let r = (d * d + (n as f64 * lz).powi(2)).sqrt();
        if r < rc {
            images += 2.0 * shifted(r) * d / r;
        }
    }
    for q in [1e-15, 5e-15, 1e-14] {
        let bare = COULOMB_CONSTANT_N_M2_C2 * q * q / (d * d);
        let mut row = format!("Q = {q:e} C: bare {bare:.3e} N");
        for eps_r in [1.0, WATER] {
            let k = COULOMB_CONSTANT_N_M2_C2 * q * q / eps_r;
            for rule in RULES {
                let f = coulomb_with(rc, None, slab, rule, eps_r).pair_force([d, 0.0, 0.0], q, q);
                let expect = match rule {
                    CoulombImages::Sum => k * (shifted(d) + images),
                    CoulombImages::Nearest | CoulombImages::FreeSpace => k * shifted(d),
                };
                assert!(
                    (f[0] - expect).abs() <= 1e-13 * expect
                        && f[1] == 0.0
                        && f[2].abs() <= 1e-13 * expect,
                    "{q:e} C, {rule:?}, eps_r {eps_r}: {f:?} vs {expect:e}"
                );
                row += &format!(", {rule:?} eps_r {eps_r}: {:.3e} N", f[0]);
            }
        }
        println!("{row}");
    }
}

/// Cost of the whole-set pass on the paper's slab (3.74 x 1.2 x 0.05 mm, y and z periodic),
/// r_c = 0.2 mm, random positions, for each image rule. Not a validation: prints ms per pass
/// and ns per candidate pair.
#[test]
#[ignore]
fn coulomb_timing_whole_set_pass_in_the_paper_slab() {
    let size = [3.74e-3, 1.2e-3, 0.05e-3];
    let mut state = 12345u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let cases = RULES
        .into_iter()
        .flat_map(|r| [(r, None), (r, Some(50e-6))]);
    for (rule, debye) in cases {
        let c = coulomb_with(
            0.2e-3,
            debye,
            [None, Some(1.2e-3), Some(0.05e-3)],
            rule,
            1.0,
        );
        for n in [1_000usize, 10_000] {
            let pos: Vec<[f64; 3]> = (0..n)
                .map(|_| [next() * size[0], next() * size[1], next() * size[2]])
                .collect();
            let q = vec![Q_C; n];
            let mut f = vec![[0.0; 3]; n];
            let mut cells = CoulombCells::new();
            c.add_forces(&pos, &q, &mut f, &mut cells);
            let reps = if n <= 1000 { 50 } else { 3 };
            let t = Instant::now();
            let mut stats = Default::default();
            for _ in 0..reps {
                stats = c.add_forces(&pos, &q, &mut f, &mut cells);
            }
            let s = t.elapsed().as_secs_f64() / reps as f64;
            // Images within r_c per candidate pair, counted directly on a sample.
            let mut images = 0usize;
            let mut interacting = 0usize;
            for i in 0..200.min(n) {
                for j in 0..n {
                    if i == j {
                        continue;
                    }
                    let d = [
                        pos[i][0] - pos[j][0],
                        pos[i][1] - pos[j][1],
                        pos[i][2] - pos[j][2],
                    ];
                    let mut k = 0;
                    for nz in -10..=10 {
                        let mut dy = d[1] - 1.2e-3 * (d[1] / 1.2e-3).round();
                        dy = dy.abs();
                        let dz = d[2] + nz as f64 * 0.05e-3;
                        if d[0] * d[0] + dy * dy + dz * dz < 0.2e-3 * 0.2e-3 {
                            k += 1;
                        }
                    }
                    if k > 0 {
                        interacting += 1;
                        images += k;
                    }
                }
            }
            println!(
                "{rule:?}, debye {debye:?}, N = {n}: {:.3} ms per pass, {} candidate pairs, {:.1} ns per candidate pair, \
                 {:.2} images per interacting pair, cells {:?}",
                s * 1e3,
                stats.candidate_pairs,
                s * 1e9 / stats.candidate_pairs as f64,
                images as f64 / interacting.max(1) as f64,
                cells.dims()
            );
        }
    }
}
