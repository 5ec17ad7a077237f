//! A polydisperse window of paper case 1 (`cases/paper/case1-polydisperse.toml`: a truncated
//! log-normal of diameters, 10-22 um), run two-way through the runner: particles are conserved
//! exactly, the momentum balance holds, each particle carries the mass of its own size, and the
//! diameters in the model follow the scene's distribution; the runner writes `sizes.csv` and
//! `size_distribution.png`.

use cfddem_tests::*;
use std::path::Path;

fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// erfc(x) for x >= 0 by Abramowitz & Stegun 7.1.26 (|error| < 1.5e-7), and erfc(-x) = 2 -
/// erfc(x): independent of the code under test.
fn erfc(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let e = poly * (-x * x).exp();
    if x >= 0.0 {
        e
    } else {
        2.0 - e
    }
}

/// The truncated log-normal CDF of the case: median 18 um, geometric std 1.2, 10-22 um.
fn log_normal_cdf(d: f64) -> f64 {
    let (median, sigma, lo, hi) = (18e-6, 1.2f64, 10e-6, 22e-6);
    let f = |d: f64| 0.5 * erfc(-(d / median).ln() / sigma.ln() / std::f64::consts::SQRT_2);
    ((f(d.clamp(lo, hi)) - f(lo)) / (f(hi) - f(lo))).clamp(0.0, 1.0)
}

/// The case at 100 times the paper's injection rate, so that over a hundred particles are in
/// the pores after 3 ms (113 here: the plane takes what fits), output every 0.1 ms, and a
/// longer handshake wait (the paper grid's steady start takes 15-20 s on a loaded 2-core
/// machine).
fn window_scene(dir: &Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(case("paper/case1-polydisperse.toml")).unwrap();
    let base = case("paper/nzvi-base.toml");
    let text =
        text.replace(
            "base = \"nzvi-base.toml\"",
            &format!("base = \"{}\"", base.display()),
        )
        .replace(
            "size_distribution = ",
            "rate_per_s = 1e5\nsize_distribution = ",
        ) + "\n[coupling]\nconnect_timeout_s = 120\n[output]\ninterval_s = 1e-4\n";
    assert!(text.contains("rate_per_s = 1e5\nsize_distribution = { kind = \"log-normal\""));
    let path = dir.join("case1-polydisperse-window.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Conservation laws and the drawn sizes:
/// - particles: inserted = in the model + out through the outlet + out through the inlet,
///   exactly, at every row, and `particles_final.csv` holds the particles in the model;
/// - momentum: the fluid's balance of what the particles took, 1e-10 relative at every row (the
///   fluid stops a run above it every step); the mapped volume is the particles' volume
///   (1e-12), so the kernels of every size conserve it;
/// - mass: the mass in the model is the sum of rho pi d^3 / 6 over the particles' own
///   diameters (1e-12), so no particle has the mass of another size;
/// - sizes: the diameters in the model against the analytic truncated log-normal CDF,
///   Kolmogorov-Smirnov at the 1 % significance level (D < 1.628 / sqrt(n), Massey 1951), and
///   within the bounds; `sizes.csv` counts every particle once and expects as many.
#[test]
fn a_polydisperse_paper_window_conserves_particles_and_momentum_and_follows_its_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = run_case(&[
        window_scene(dir.path()).to_str().unwrap(),
        "--duration",
        "0.003",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));

    let (dh, drows) = read_csv(&out.join("dem_timeseries.csv"));
    let (ins, ex, exi, n_in, mass) = (
        column(&dh, "inserted"),
        column(&dh, "exited"),
        column(&dh, "exited_inlet"),
        column(&dh, "particles_in_domain"),
        column(&dh, "mass_in_model_kg"),
    );
    for r in &drows {
        assert_eq!(r[ins], r[n_in] + r[ex] + r[exi], "t = {}: {r:?}", r[0]);
    }
    let last = drows.last().unwrap();

    let (fh, frows) = read_csv(&out.join("fluid_timeseries.csv"));
    let (imb, vol, mapped) = (
        column(&fh, "momentum_imbalance"),
        column(&fh, "particle_volume_m3"),
        column(&fh, "mapped_volume_m3"),
    );
    let worst = frows.iter().map(|r| r[imb]).fold(0.0, f64::max);
    assert!(worst <= 1e-10, "momentum imbalance {worst:e}");
    for r in &frows {
        assert!((r[mapped] - r[vol]).abs() <= 1e-12 * r[vol], "{r:?}");
    }

    let (ph, prows) = read_csv(&out.join("particles_final.csv"));
    let radius = column(&ph, "radius_m");
    let diameters: Vec<f64> = prows.iter().map(|r| 2.0 * r[radius]).collect();
    let n = diameters.len();
    assert_eq!(n as f64, last[n_in]);
    assert!(n >= 100, "{n} particles in the model");
    let rho = 2600.0;
    let own_mass: f64 = diameters
        .iter()
        .map(|d| rho * std::f64::consts::PI * d.powi(3) / 6.0)
        .sum();
    assert!(
        (own_mass - last[mass]).abs() <= 1e-12 * own_mass,
        "{own_mass} vs {}",
        last[mass]
    );

    assert!(diameters.iter().all(|d| (10e-6..=22e-6).contains(d)));
    let mut sorted = diameters.clone();
    sorted.sort_by(f64::total_cmp);
    let ks = sorted
        .iter()
        .enumerate()
        .map(|(k, &d)| {
            let f = log_normal_cdf(d);
            (f - k as f64 / n as f64).max((k + 1) as f64 / n as f64 - f)
        })
        .fold(0.0, f64::max);
    let critical = 1.628 / (n as f64).sqrt();
    assert!(
        ks < critical,
        "Kolmogorov-Smirnov D = {ks} >= {critical} (n = {n})"
    );
    let distinct = {
        let mut d = sorted.clone();
        d.dedup();
        d.len()
    };
    assert!(distinct > n / 2, "{distinct} distinct diameters of {n}");

    let (sh, srows) = read_csv(&out.join("sizes.csv"));
    let (count, expected) = (column(&sh, "count"), column(&sh, "expected_count"));
    assert_eq!(srows.iter().map(|r| r[count]).sum::<f64>(), n as f64);
    let expected_total: f64 = srows.iter().map(|r| r[expected]).sum();
    assert!((expected_total - n as f64).abs() < 1e-9 * n as f64);
    for r in &srows {
        let (lo, hi) = (
            r[column(&sh, "diameter_low_m")],
            r[column(&sh, "diameter_high_m")],
        );
        let e = n as f64 * (log_normal_cdf(hi) - log_normal_cdf(lo));
        assert!((r[expected] - e).abs() < 1e-5 * n as f64, "{r:?}: {e}");
    }
    let (w, h) = decoded_png_size(&out.join("size_distribution.png")).unwrap();
    assert!(w > 100 && h > 100);
    println!(
        "{n} particles in the model ({} inserted), D = {ks:.4} < {critical:.4}, worst imbalance {worst:e}",
        last[ins]
    );
}
