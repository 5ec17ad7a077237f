//! The paper's cohesion on LIGGGHTS' `cohesion sjkr`: the cohesion energy density k that gives
//! the pull-off force of the paper's JKR (eqs. 3-4), and the wall's k from paper eq. 14.
//!
//! # The laws
//!
//! LIGGGHTS 3.8's `cohesion sjkr` (its documentation, `gran_cohesion_sjkr`) adds, while two
//! spheres overlap, an attraction F = k A, with A the area of the circle in which the two
//! undeformed spheres intersect, A = pi a^2, a^2 = R delta - delta^2 / 4 for two spheres of
//! radius R at overlap delta; with R* = R / 2 (one diameter is mapped):
//!
//! ```text
//! F_sjkr(delta) = k pi (2 R* delta - delta^2 / 4)          delta > 0, else 0
//! ```
//!
//! on top of Hertz, (4/3) E* sqrt(R*) delta^{3/2}. The paper's JKR (eqs. 3-4, `dem-solver`'s
//! `HertzMindlinJkr`, dem-solver/src/contact/jkr.rs) is another law:
//!
//! - JKR's force follows the contact radius of eq. 4, not the overlap: it holds in tension
//!   into a gap, to the break-off overlap delta_c = -3 a_c^2 / R* < 0, and its largest tension
//!   3 pi gamma R* is reached at a negative overlap. SJKR acts only while the spheres overlap,
//!   so the contact breaks at delta = 0 and its largest tension is at a positive overlap
//!   delta_m (below); in a gap there is no force at all;
//! - the repulsive branch differs (JKR's zero-force overlap is not SJKR's), and so does the work
//!   needed to separate a pair (the area under the tension), hence the energy an agglomerate
//!   loses in a collision;
//! - JKR's tangential cap is mu times its Hertz term 4 E* a^3 / (3 R*); LIGGGHTS caps at mu
//!   times the whole normal force with the cohesion subtracted (`tangential_reduce off`, the
//!   default);
//! - both vanish with gamma, and both use the contact area of the scene's one material.
//!
//! # The mapping: the same pull-off force
//!
//! With s = sqrt(delta), the tension T(delta) = F_sjkr - (4/3) E* sqrt(R*) delta^{3/2} is
//! largest where dT/d delta = k pi (2 R* - delta / 2) - 2 E* sqrt(R*) s = 0, the positive root
//! of (k pi / 2) s^2 + 2 E* sqrt(R*) s - 2 k pi R* = 0. Its maximum grows monotonically with
//! k (about (2/3) pi^3 k^3 R*^2 / E*^2, the delta^2 term left out), so k is found by bisection
//! so that max T = 3 pi gamma R*, the pull-off force of eqs. 3-4 as printed
//! (`HertzMindlinJkr::pull_off_force_n`; EDEM's manual quotes 1.5 pi gamma R*, reading gamma as
//! the work of adhesion w = 2 gamma). For the paper's particles (R* = 5 um, E* = 1.33e7 Pa) and
//! gamma = 0.1 J/m^2: k = 1.19e6 J/m^3, delta_m = 0.376 um (1.9 % of a diameter). tests/cohesion.rs
//! measures the largest tension LIGGGHTS computes over a sweep of overlaps: 3 pi gamma R* to
//! 5.5e-8.
//!
//! # Walls: paper eq. 14
//!
//! For a sphere on a wall LIGGGHTS takes A = pi (r^2 - (r - delta)^2) = pi (2 r delta -
//! delta^2), the geometric intersection; `dem-solver`'s linear cohesion (paper eq. 14,
//! dem-solver/src/contact/wall_cohesion.rs) takes the Hertz contact patch, F = K pi r delta.
//! Hence k_wall = K / 2: F = K pi (r delta - delta^2 / 2), eq. 14 less a relative delta / (2 r)
//! (0.5 % at an overlap of 1 % of the radius).

/// E* of two particles of one material, Pa: E / (2 (1 - nu^2)) (LIGGGHTS' Yeff).
pub fn effective_modulus_pa(youngs_pa: f64, poisson: f64) -> f64 {
    youngs_pa / (2.0 * (1.0 - poisson * poisson))
}

/// Pull-off force of the paper's JKR (eqs. 3-4 as printed), N: 3 pi gamma R*.
pub fn jkr_pull_off_n(surface_energy_j_m2: f64, r_star_m: f64) -> f64 {
    3.0 * core::f64::consts::PI * surface_energy_j_m2 * r_star_m
}

/// The overlap of SJKR's largest tension, m, and that tension, N (module docs), for energy
/// density `k`, E* and R*.
pub fn sjkr_largest_tension(k: f64, e_star_pa: f64, r_star_m: f64) -> (f64, f64) {
    if k <= 0.0 {
        return (0.0, 0.0);
    }
    let pi = core::f64::consts::PI;
    let b = 2.0 * e_star_pa * r_star_m.sqrt();
    let a = 0.5 * k * pi;
    let c = 2.0 * k * pi * r_star_m;
    // Positive root of a s^2 + b s - c = 0, written without cancellation.
    let s = 2.0 * c / (b + (b * b + 4.0 * a * c).sqrt());
    let delta = s * s;
    let tension = k * pi * (2.0 * r_star_m * delta - 0.25 * delta * delta)
        - 4.0 / 3.0 * e_star_pa * r_star_m.sqrt() * delta * s;
    (delta, tension)
}

/// The SJKR energy density k, J/m^3, whose largest tension is the JKR pull-off force of
/// `surface_energy_j_m2` (module docs); 0 for no surface energy.
pub fn sjkr_energy_density(surface_energy_j_m2: f64, e_star_pa: f64, r_star_m: f64) -> f64 {
    if surface_energy_j_m2.is_nan() || surface_energy_j_m2 <= 0.0 {
        return 0.0;
    }
    let target = jkr_pull_off_n(surface_energy_j_m2, r_star_m);
    let pi = core::f64::consts::PI;
    // The cubic estimate without the delta^2 term, then bisection on a bracket around it.
    let k0 = (1.5 * target * e_star_pa * e_star_pa / (pi.powi(3) * r_star_m * r_star_m)).cbrt();
    let (mut lo, mut hi) = (0.25 * k0, 4.0 * k0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if sjkr_largest_tension(mid, e_star_pa, r_star_m).1 < target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-15 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The wall's SJKR energy density, J/m^3, for paper eq. 14's K (module docs): K / 2.
pub fn sjkr_wall_energy_density(wall_cohesion_j_m3: f64) -> f64 {
    0.5 * wall_cohesion_j_m3.max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's particles: E = 2 G (1 + nu) = 2.5e7 Pa, nu = 0.25, R* = 5 um.
    const E_STAR: f64 = 2.5e7 / (2.0 * (1.0 - 0.0625));
    const R_STAR: f64 = 5e-6;

    /// The largest tension of the SJKR + Hertz law, written out here and found by a dense scan
    /// of the overlap, is the JKR pull-off 3 pi gamma R* (4.71e-6 N for gamma = 0.1 J/m^2,
    /// dem-solver's `pull_off_force_n` test value) to 1e-9.
    #[test]
    fn the_mapped_energy_density_gives_the_jkr_pull_off() {
        for gamma in [1e-3, 1e-2, 0.1] {
            let k = sjkr_energy_density(gamma, E_STAR, R_STAR);
            let law = |d: f64| {
                k * core::f64::consts::PI * (2.0 * R_STAR * d - d * d / 4.0)
                    - 4.0 / 3.0 * E_STAR * R_STAR.sqrt() * d.powf(1.5)
            };
            let (delta_m, _) = sjkr_largest_tension(k, E_STAR, R_STAR);
            let scan = (1..=200_000)
                .map(|i| law(delta_m * 2.0 * i as f64 / 200_000.0))
                .fold(f64::NEG_INFINITY, f64::max);
            let target = 3.0 * core::f64::consts::PI * gamma * R_STAR;
            assert!(
                (scan - target).abs() <= 1e-9 * target,
                "{gamma}: {scan:e} vs {target:e}"
            );
            if gamma == 0.1 {
                assert!((target - 4.712_389e-6).abs() < 1e-12);
                eprintln!("gamma = 0.1: k = {k:e} J/m^3, delta_m = {delta_m:e} m");
            }
        }
        assert_eq!(sjkr_energy_density(0.0, E_STAR, R_STAR), 0.0);
    }
}
