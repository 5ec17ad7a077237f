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

/// The paper's particles and material, as the impact cases write them: radius m, density
/// kg/m^3, shear modulus Pa, Poisson ratio.
const R: f64 = 10e-6;
const RHO: f64 = 2600.0;
const G: f64 = 1e7;
const NU: f64 = 0.25;

fn sphere_mass() -> f64 {
    RHO * 4.0 / 3.0 * std::f64::consts::PI * R * R * R
}

/// `particles.csv` of a run as (time, id) -> row, with the header to look columns up.
struct ParticleTable {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl ParticleTable {
    fn read(dir: &std::path::Path) -> Self {
        let (header, rows) = read_csv(&dir.join("particles.csv"));
        Self { header, rows }
    }

    fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).expect(name)
    }

    /// The rows of particle `id`, in time order.
    fn of(&self, id: u64) -> Vec<&Vec<f64>> {
        let k = self.col("id");
        self.rows.iter().filter(|r| r[k] as u64 == id).collect()
    }
}

fn run_impact(scene: &std::path::Path, out: &std::path::Path) {
    let o = run_case(&[scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Where `series` (time, value) first crosses zero upwards (`rising`) or downwards after
/// `after`, linearly interpolated between rows, s.
fn zero_crossing(series: &[(f64, f64)], rising: bool, after: f64) -> f64 {
    for w in series.windows(2) {
        let ((t0, a), (t1, b)) = (w[0], w[1]);
        let crosses = if rising {
            a <= 0.0 && b > 0.0
        } else {
            a > 0.0 && b <= 0.0
        };
        if t0 >= after && crosses {
            return t0 + (t1 - t0) * a / (a - b);
        }
    }
    panic!("no crossing");
}

/// Two equal spheres sent at each other (cases/validation/head-on-impact.toml), Hertz without
/// damping: contact duration t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5), peak overlap
/// d_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5) and peak force 4/3 E* sqrt(R*) d_max^1.5
/// (Hertz's impact, docs/DEM.md "Validation through the runner"), each within 0.5 %; then with
/// restitution 0.55 the relative speed after the impact is 0.55 of the one before, within 1 %.
/// The contact spans 200 DEM steps and 200 output rows; the duration is read from the
/// overlap's zero crossings interpolated between rows, the peak force as m dv/dt by central
/// differences of the velocity (both errors of order (dt / t_c)^2 = 3e-5).
#[test]
fn head_on_impact_of_two_spheres_matches_hertz_and_the_restitution() {
    let dir = tempfile::tempdir().unwrap();
    let scene = case("validation/head-on-impact.toml");
    run_impact(&scene, &dir.path().join("elastic"));
    let t = ParticleTable::read(&dir.path().join("elastic"));
    let (a, b) = (t.of(0), t.of(1));
    let (time, x, vx) = (t.col("time_s"), t.col("x_m"), t.col("vx_m_s"));
    let contacts = t.col("contacts");
    let overlap: Vec<(f64, f64)> = a
        .iter()
        .zip(&b)
        .map(|(p, q)| {
            assert_eq!(p[time], q[time]);
            (p[time], 2.0 * R - (q[x] - p[x]))
        })
        .collect();

    let m = sphere_mass();
    let m_star = m / 2.0;
    let r_star = R / 2.0;
    let e_star = 2.0 * G * (1.0 + NU) / (2.0 * (1.0 - NU * NU));
    let v = 0.2;
    let t_c = 2.868 * (m_star * m_star / (r_star * e_star * e_star * v)).powf(0.2);
    let d_max = (15.0 * m_star * v * v / (16.0 * e_star * r_star.sqrt())).powf(0.4);
    let f_max = 4.0 / 3.0 * e_star * r_star.sqrt() * d_max.powf(1.5);

    let t_in = zero_crossing(&overlap, true, 0.0);
    let t_out = zero_crossing(&overlap, false, t_in);
    let duration = t_out - t_in;
    let peak_overlap = overlap.iter().map(|o| o.1).fold(f64::MIN, f64::max);
    let peak_force = a
        .windows(3)
        .map(|w| m * (w[2][vx] - w[0][vx]).abs() / (w[2][time] - w[0][time]))
        .fold(0.0, f64::max);
    eprintln!(
        "contact {duration:.6e} s vs Hertz {t_c:.6e} s; overlap {peak_overlap:.6e} vs {d_max:.6e} m; \
         peak force {peak_force:.6e} vs {f_max:.6e} N"
    );
    assert!(
        (duration - t_c).abs() < 5e-3 * t_c,
        "duration {duration:e} vs {t_c:e}"
    );
    assert!(
        (peak_overlap - d_max).abs() < 5e-3 * d_max,
        "{peak_overlap:e} vs {d_max:e}"
    );
    assert!(
        (peak_force - f_max).abs() < 5e-3 * f_max,
        "{peak_force:e} vs {f_max:e}"
    );
    // The contact count per particle follows the overlap; a head-on impact spins nothing.
    for (k, (_, o)) in overlap.iter().enumerate() {
        let expected = if *o > 0.0 { 1.0 } else { 0.0 };
        assert_eq!(
            (a[k][contacts], b[k][contacts]),
            (expected, expected),
            "row {k}"
        );
        for w in ["wx_rad_s", "wy_rad_s", "wz_rad_s"] {
            assert_eq!((a[k][t.col(w)], b[k][t.col(w)]), (0.0, 0.0), "row {k} {w}");
        }
    }

    // Restitution 0.55: rebound at 0.55 of the approach speed.
    let damped = std::fs::read_to_string(&scene)
        .unwrap()
        .replace("restitution = 1.0", "restitution = 0.55");
    let damped_scene = dir.path().join("damped.toml");
    std::fs::write(&damped_scene, damped).unwrap();
    run_impact(&damped_scene, &dir.path().join("damped"));
    let t = ParticleTable::read(&dir.path().join("damped"));
    let (a, b) = (t.of(0), t.of(1));
    let (first, last) = (0, a.len() - 1);
    assert_eq!(a[last][t.col("contacts")], 0.0, "apart at the end");
    let before = a[first][vx] - b[first][vx];
    let after = b[last][vx] - a[last][vx];
    let e = after / before;
    eprintln!("restitution {e:.5} vs 0.55");
    assert!((e - 0.55).abs() < 0.01 * 0.55, "restitution {e}");
}

/// Two spheres of different sizes and materials sent at each other
/// (cases/validation/head-on-two-materials.toml): Hertz's impact with the pair's effective
/// radius R* = r0 r1 / (r0 + r1) (paper eq. 6), mass m* = m0 m1 / (m0 + m1) and modulus
/// 1/E* = (1 - nu0^2)/E0 + (1 - nu1^2)/E1 (paper eq. 5 as corrected in docs/ARCHITECTURE.md):
/// duration t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5), peak overlap (15 m* v^2 / (16 E*
/// sqrt(R*)))^(2/5) and peak force 4/3 E* sqrt(R*) d_max^1.5, each within 0.5 %, total
/// momentum kept to 1e-9; then with the pair's restitution 0.55 (neither material's own, 0.9
/// and 0.3) each sphere leaves with the velocity of momentum conservation and that
/// restitution, v0' = v_cm - e m1 (v0 - v1) / (m0 + m1) (and v1' likewise), within 1 % of the
/// relative speed.
#[test]
fn head_on_impact_of_two_materials_matches_hertz_with_the_pair_values() {
    let dir = tempfile::tempdir().unwrap();
    let scene = case("validation/head-on-two-materials.toml");
    run_impact(&scene, &dir.path().join("elastic"));
    let t = ParticleTable::read(&dir.path().join("elastic"));
    let (a, b) = (t.of(0), t.of(1));
    let (time, x, vx) = (t.col("time_s"), t.col("x_m"), t.col("vx_m_s"));
    let (r0, r1) = (10e-6, 20e-6);
    let volume = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let (m0, m1) = (2600.0 * volume(r0), 7800.0 * volume(r1));
    let youngs = |g: f64, nu: f64| 2.0 * g * (1.0 + nu);
    let e_star = 1.0 / ((1.0 - NU * NU) / youngs(G, NU) + (1.0 - 0.09) / youngs(4e7, 0.3));
    let (r_star, m_star) = (r0 * r1 / (r0 + r1), m0 * m1 / (m0 + m1));
    let v = 0.2;
    let t_c = 2.868 * (m_star * m_star / (r_star * e_star * e_star * v)).powf(0.2);
    let d_max = (15.0 * m_star * v * v / (16.0 * e_star * r_star.sqrt())).powf(0.4);
    let f_max = 4.0 / 3.0 * e_star * r_star.sqrt() * d_max.powf(1.5);
    let overlap: Vec<(f64, f64)> = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (p[time], r0 + r1 - (q[x] - p[x])))
        .collect();
    let t_in = zero_crossing(&overlap, true, 0.0);
    let duration = zero_crossing(&overlap, false, t_in) - t_in;
    let peak_overlap = overlap.iter().map(|o| o.1).fold(f64::MIN, f64::max);
    let peak_force = a
        .windows(3)
        .map(|w| m0 * (w[2][vx] - w[0][vx]).abs() / (w[2][time] - w[0][time]))
        .fold(0.0, f64::max);
    eprintln!(
        "contact {duration:.6e} s vs Hertz {t_c:.6e} s; overlap {peak_overlap:.6e} vs {d_max:.6e} m; \
         peak force {peak_force:.6e} vs {f_max:.6e} N"
    );
    assert!(
        (duration - t_c).abs() < 5e-3 * t_c,
        "{duration:e} vs {t_c:e}"
    );
    assert!(
        (peak_overlap - d_max).abs() < 5e-3 * d_max,
        "{peak_overlap:e} vs {d_max:e}"
    );
    assert!(
        (peak_force - f_max).abs() < 5e-3 * f_max,
        "{peak_force:e} vs {f_max:e}"
    );
    let momentum = |k: usize| m0 * a[k][vx] + m1 * b[k][vx];
    let p0 = momentum(0);
    for k in 0..a.len() {
        assert!(
            (momentum(k) - p0).abs() < 1e-9 * m0 * v,
            "row {k}: momentum {:e} vs {p0:e}",
            momentum(k)
        );
    }

    let damped = std::fs::read_to_string(&scene)
        .unwrap()
        .replace("restitution = 1.0", "restitution = 0.55");
    let damped_scene = dir.path().join("damped.toml");
    std::fs::write(&damped_scene, damped).unwrap();
    run_impact(&damped_scene, &dir.path().join("damped"));
    let t = ParticleTable::read(&dir.path().join("damped"));
    let (a, b) = (t.of(0), t.of(1));
    let last = a.len() - 1;
    assert_eq!(a[last][t.col("contacts")], 0.0, "apart at the end");
    let (v0, v1) = (a[0][vx], b[0][vx]);
    let v_cm = (m0 * v0 + m1 * v1) / (m0 + m1);
    let e = 0.55;
    let v0_after = v_cm - e * m1 * (v0 - v1) / (m0 + m1);
    let v1_after = v_cm + e * m0 * (v0 - v1) / (m0 + m1);
    let (u0, u1) = (a[last][vx], b[last][vx]);
    eprintln!("rebound {u0:.6e}, {u1:.6e} m/s vs {v0_after:.6e}, {v1_after:.6e} m/s");
    assert!((u0 - v0_after).abs() < 0.01 * v, "v0' {u0} vs {v0_after}");
    assert!((u1 - v1_after).abs() < 0.01 * v, "v1' {u1} vs {v1_after}");
}

/// Spheres spinning onto a plane wall (cases/validation/spin-impact.toml; docs/DEM.md, "A
/// sphere spinning onto a wall"). For any tangential law the contact force acts at the
/// contact point, so the angular momentum about it, I w_y + m R v_x, is conserved (to 1e-9:
/// round-off and the 1e-10 drag). Particle 0 slides throughout: v_x' = v_x - mu (1 + e) v_n,
/// w_y' = w_y + (5/2) mu (1 + e) v_n / R (rigid-body impulse with Coulomb friction), within
/// 1 % of the change. Particles 1 and 2 arrive slipping slower than that limit (1 never slides,
/// 2 slides through part of the contact): their contact points' slip after the impact matches
/// a reduced integration of the same law written here (Hertz normal force, Mindlin spring
/// S_t = 8 G* sqrt(R d) capped at mu F_n with the spring reset to the cap, on a sphere's
/// effective tangential mass 2/7 m), within 1 % of the slip before.
#[test]
fn a_sphere_spinning_onto_a_wall_follows_the_impulse_relations() {
    let dir = tempfile::tempdir().unwrap();
    let scene = case("validation/spin-impact.toml");
    run_impact(&scene, dir.path());
    let t = ParticleTable::read(dir.path());
    let (vx, vz, wy) = (t.col("vx_m_s"), t.col("vz_m_s"), t.col("wy_rad_s"));
    let m = sphere_mass();
    let inertia = 0.4 * m * R * R;
    let (mu, e, v_n) = (0.3, 1.0, 0.1);
    // Rigid wall: E* = E / (1 - nu^2), G* = G / (2 - nu) (docs/DEM.md, equivalent moduli).
    let e_star = 2.0 * G * (1.0 + NU) / (1.0 - NU * NU);
    let g_star = G / (2.0 - NU);
    let inputs = [(0.1, -40000.0), (0.05, 3000.0), (0.05, 0.0)];
    let mut last = Vec::new();
    for (id, (vx0, wy0)) in inputs.iter().enumerate() {
        let rows = t.of(id as u64);
        let end = rows.last().unwrap();
        assert!(end[vz] > 0.0, "particle {id} rebounds");
        assert_eq!(end[t.col("contacts")], 0.0);
        let l0 = inertia * wy0 + m * R * vx0;
        let l1 = inertia * end[wy] + m * R * end[vx];
        let scale = inertia * wy0.abs() + m * R * vx0.abs();
        assert!(
            (l1 - l0).abs() < 1e-9 * scale,
            "particle {id}: L {l1:e} vs {l0:e}"
        );
        last.push((end[vx], end[wy], end[vz]));
    }

    // Sliding: the tangential impulse is mu times the normal one, m (1 + e) v_n.
    let dv = mu * (1.0 + e) * v_n;
    let (vx1, wy1, vz1) = last[0];
    let (vx_ref, wy_ref) = (inputs[0].0 - dv, inputs[0].1 + 2.5 * dv / R);
    eprintln!("sliding: v_x {vx1:.6e} vs {vx_ref:.6e} m/s, w_y {wy1:.6e} vs {wy_ref:.6e} rad/s, v_z {vz1:.6e}");
    assert!((vx1 - vx_ref).abs() < 0.01 * dv, "v_x {vx1} vs {vx_ref}");
    assert!(
        (wy1 - wy_ref).abs() < 0.01 * 2.5 * dv / R,
        "w_y {wy1} vs {wy_ref}"
    );
    assert!((vz1 - e * v_n).abs() < 0.01 * v_n, "v_z {vz1}");

    // Slips below the rigid-body sliding limit: the reduced integration, semi-implicit Euler
    // at 1e-11 s (2e5 steps a contact; at 1e-10 s the slip after changes by 1e-8 of itself).
    let reduced = |vx0: f64, wy0: f64| {
        let (mut z, mut w_z, mut v_x, mut w_y, mut h) = (R, -v_n, vx0, wy0, 0.0);
        let dt = 1e-11;
        let mut touched = false;
        while !(touched && z >= R && w_z > 0.0) {
            let d = R - z;
            let (mut f_n, mut f_t) = (0.0, 0.0);
            if d > 0.0 {
                touched = true;
                f_n = 4.0 / 3.0 * e_star * R.sqrt() * d.powf(1.5);
                let s_t = 8.0 * g_star * (R * d).sqrt();
                h += (v_x - R * w_y) * dt;
                f_t = -s_t * h;
                if f_t.abs() > mu * f_n {
                    f_t = mu * f_n * f_t.signum();
                    h = -f_t / s_t;
                }
            } else {
                h = 0.0;
            }
            w_z += f_n / m * dt;
            v_x += f_t / m * dt;
            w_y += -R * f_t / inertia * dt;
            z += w_z * dt;
        }
        v_x - R * w_y
    };
    for id in [1, 2] {
        let (vx0, wy0) = inputs[id];
        let slip0 = vx0 - R * wy0;
        let slip_ref = reduced(vx0, wy0);
        let (vx2, wy2, _) = last[id];
        let slip = vx2 - R * wy2;
        let rolling = (5.0 * vx0 + 2.0 * R * wy0) / 7.0;
        eprintln!(
            "particle {id}: slip {slip0:.4e} -> {slip:.6e} m/s, reduced law {slip_ref:.6e} \
             (tangential restitution {:.4}); v_x {vx2:.6e} vs rolling without slip {rolling:.6e} m/s",
            -slip / slip0
        );
        assert!(
            (slip - slip_ref).abs() < 0.01 * slip0.abs(),
            "particle {id}: slip {slip} vs {slip_ref}"
        );
    }
}
