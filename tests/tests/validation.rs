//! The paper's own validation (paper section 3.1) through the runner, against eq. 23 with the
//! eq. 24 drag correlation integrated here, independently of the engines' code.

use cfddem_tests::*;

/// Paper eq. 24: C_d = 24/Re (1 + 0.15 Re^0.681) + 0.407 / (1 + 8710/Re).
fn cd_eq24(re: f64) -> f64 {
    24.0 / re * (1.0 + 0.15 * re.powf(0.681)) + 0.407 / (1.0 + 8710.0 / re)
}

/// du/dt of paper eq. 23 divided by the particle mass (u > 0 downwards).
fn eq23(u: f64) -> f64 {
    let (d, rho_p, rho, mu, g) = (
        0.1,
        2650.0,
        998.2,
        1e-3,
        cfddem_scene::STANDARD_GRAVITY_M_S2,
    );
    if u <= 0.0 {
        return (1.0 - rho / rho_p) * g;
    }
    let re = rho * d * u / mu;
    (1.0 - rho / rho_p) * g - 0.75 * rho * cd_eq24(re) * u * u / (rho_p * d)
}

#[test]
fn settling_sphere_matches_eq_23_and_draws_figure_2b() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = run_case(&[
        case("validation/settling-sphere.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));

    // Terminal velocity: eq. 23 with du/dt = 0, by bisection.
    let (mut lo, mut hi) = (0.1, 10.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if eq23(mid) > 0.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    let terminal = 0.5 * (lo + hi);
    // Displacement after 2 s: RK4 on (x, u) with dt = 1e-5 s.
    let (mut x, mut u, dt) = (0.0, 0.0, 1e-5);
    for _ in 0..200_000 {
        let (k1, k2) = (eq23(u), eq23(u + 0.5 * dt * eq23(u)));
        let k3 = eq23(u + 0.5 * dt * k2);
        let k4 = eq23(u + dt * k3);
        x += dt * (u + dt / 6.0 * (k1 + k2 + k3));
        u += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    let rows = read_particles(&out.join("particles.csv"));
    let (first, last) = (rows[0], *rows.last().unwrap());
    assert!((last.time_s - 2.0).abs() < 1e-9);
    let v_sim = -last.velocity[2];
    let x_sim = first.position[2] - last.position[2];
    // Issue targets: terminal velocity within 1 %, displacement at the end within 2 %.
    assert!(
        (v_sim - terminal).abs() < 0.01 * terminal,
        "terminal {v_sim} vs eq. 23 {terminal}"
    );
    assert!(
        (x_sim - x).abs() < 0.02 * x,
        "displacement {x_sim} vs eq. 23 {x}"
    );
    // The curve, not only its end: velocity within 1 % of the RK4 solution at t = 0.2 s.
    let at = rows.iter().find(|r| (r.time_s - 0.2).abs() < 1e-9).unwrap();
    let (mut u2, mut t) = (0.0, 0.0);
    while t < 0.2 - 1e-12 {
        let (k1, k2) = (eq23(u2), eq23(u2 + 0.5 * dt * eq23(u2)));
        let k3 = eq23(u2 + 0.5 * dt * k2);
        u2 += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + eq23(u2 + dt * k3));
        t += dt;
    }
    assert!(
        (-at.velocity[2] - u2).abs() < 0.01 * u2,
        "v(0.2 s) {} vs eq. 23 {u2}",
        -at.velocity[2]
    );
    // The figure exists and is a PNG.
    let png = std::fs::read(out.join("settling.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    eprintln!("terminal {v_sim:.5} vs {terminal:.5} m/s; displacement {x_sim:.5} vs {x:.5} m; v(0.2 s) {:.5} vs {u2:.5}", -at.velocity[2]);
}

/// Stokes relaxation time tau = rho_p d^2 / (18 mu) of the paper's particles, s.
const TAU: f64 = 2600.0 * 20e-6 * 20e-6 / (18.0 * 1e-3);

/// A 20 um particle released in a uniform stream: along x it reaches u (1 - 1/e) at t = tau
/// and the stream velocity at the end; along z the Stokes terminal velocity. All within 1 %.
#[test]
fn particle_in_a_stream_relaxes_with_the_stokes_time_and_settles_at_the_stokes_velocity() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_case(&[
        case("validation/particle-in-stream.toml").to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = read_particles(&dir.path().join("particles.csv"));
    let u = 1e-3;
    let vx: Vec<(f64, f64)> = rows.iter().map(|r| (r.time_s, r.velocity[0])).collect();
    let t = crossing_time(&vx, u * (1.0 - (-1.0f64).exp())).expect("reaches u (1 - 1/e)");
    assert!(
        (t - TAU).abs() < 0.01 * TAU,
        "relaxation time {t:e} vs Stokes {TAU:e}"
    );
    let last = rows.last().unwrap();
    assert!(
        (last.velocity[0] - u).abs() < 0.01 * u,
        "v_x {} vs u {u}",
        last.velocity[0]
    );
    let vt = stokes_terminal_velocity(
        20e-6,
        2600.0,
        998.2,
        1e-3,
        cfddem_scene::STANDARD_GRAVITY_M_S2,
    );
    assert!(
        (-last.velocity[2] - vt).abs() < 0.01 * vt,
        "v_z {} vs Stokes {vt}",
        last.velocity[2]
    );
    eprintln!(
        "relaxation time {t:.5e} vs {TAU:.5e} s; v_x {:.6e}; v_z {:.6e} vs {vt:.6e}",
        last.velocity[0], -last.velocity[2]
    );
}

/// A 20 um particle settling from rest in still water: v_t (1 - 1/e) at t = tau, v_t at the
/// end, within 1 % (the terminal velocity within 0.5 % is checked in foundation.rs).
#[test]
fn settling_particles_relax_with_the_stokes_time() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_case(&[
        case("validation/settling-particles.toml").to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let vt = stokes_terminal_velocity(
        20e-6,
        2600.0,
        998.2,
        1e-3,
        cfddem_scene::STANDARD_GRAVITY_M_S2,
    );
    let rows = read_particles(&dir.path().join("particles.csv"));
    for id in 0..8 {
        let vz: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.id == id)
            .map(|r| (r.time_s, -r.velocity[2]))
            .collect();
        let t = crossing_time(&vz, vt * (1.0 - (-1.0f64).exp())).expect("reaches v_t (1 - 1/e)");
        assert!(
            (t - TAU).abs() < 0.01 * TAU,
            "particle {id}: relaxation time {t:e} vs Stokes {TAU:e}"
        );
    }
}
