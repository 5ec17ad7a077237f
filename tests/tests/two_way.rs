//! Two-way coupling end to end: the fluid feels the particles, and the momentum balance holds
//! every step in both coupling schemes; a recorded finite-volume coupled run replays bit for bit
//! from either side.

use cfddem_tests::*;
use coupling_protocol::drag::DragLaw;
use coupling_protocol::record::{Frame, Recording};
use coupling_protocol::{FluidSample, ParticleState};
use std::path::Path;
use std::process::Command;

const GOLDEN_SCENE: &str = "tests/golden/two-way-short.toml";
const GOLDEN: &str = "tests/golden/two-way-short.rec";

fn frames(rec: &Recording) -> (Vec<Vec<ParticleState>>, Vec<Vec<FluidSample>>) {
    let mut particles = Vec::new();
    let mut fluid = Vec::new();
    for f in &rec.frames {
        match f {
            Frame::Particles { records, .. } => particles.push(records.clone()),
            Frame::Fluid { records, .. } => fluid.push(records.clone()),
            _ => {}
        }
    }
    (particles, fluid)
}

/// The golden recording is checked against laws the engines must obey, not just its bytes:
/// - every drag force the fluid sent is the scene's Morsi-Alexander drag K(Re, eps) (u - v) at
///   the sampled fluid velocity and fraction and the particle's velocity (1e-12);
/// - with drag held per interval, the momentum each particle reports next is exactly that
///   force times dt_fluid (1e-12: 200 half kicks of dt_dem / 2);
/// - the particle released at the outlet is reported once with radius 0 and its impulse, then
///   never again; the inserted particles appear with no impulse.
#[test]
fn two_way_golden_recording_obeys_the_drag_law_and_held_impulses() {
    let rec = Recording::read(&root().join(GOLDEN)).unwrap();
    let (particles, fluid) = frames(&rec);
    assert_eq!((particles.len(), fluid.len()), (31, 30));
    let (d, rho, mu, dt) = (20e-6, 998.2, 1e-3, 1e-5);
    let mut departed = Vec::new();
    let mut checked = 0;
    for n in 0..30 {
        let (sent, answer, next) = (&particles[n], &fluid[n], &particles[n + 1]);
        assert_eq!(sent.len(), answer.len());
        for (p, s) in sent.iter().zip(answer) {
            assert_eq!(p.id, s.id);
            let slip: [f64; 3] =
                core::array::from_fn(|k| s.fluid_velocity_m_s[k] - p.velocity_m_s[k]);
            let speed = slip.iter().map(|v| v * v).sum::<f64>().sqrt();
            let diameter = if p.radius_m == 0.0 { 0.0 } else { d };
            let k =
                DragLaw::MorsiAlexander.coefficient_in(diameter, speed, rho, mu, s.fluid_fraction);
            for c in 0..3 {
                let expected = k * slip[c];
                assert!(
                    (s.drag_force_n[c] - expected).abs() <= 1e-12 * (k * speed).max(1e-30),
                    "step {n} id {} component {c}: {} vs {expected}",
                    p.id,
                    s.drag_force_n[c]
                );
            }
            if p.radius_m == 0.0 {
                continue;
            }
            let Some(q) = next.iter().find(|q| q.id == p.id) else {
                panic!("particle {} vanished without a departure record", p.id)
            };
            for c in 0..3 {
                let expected = s.drag_force_n[c] * dt;
                let scale = s.drag_force_n.iter().map(|f| f.abs()).fold(0.0, f64::max) * dt;
                assert!(
                    (q.momentum_from_fluid_n_s[c] - expected).abs() <= 1e-12 * scale,
                    "step {n} id {}: impulse {} vs F dt {expected}",
                    p.id,
                    q.momentum_from_fluid_n_s[c]
                );
            }
            checked += 1;
        }
        for q in next {
            if q.radius_m == 0.0 {
                departed.push((n + 1, q.id));
                assert!(q.momentum_from_fluid_n_s.iter().any(|j| *j != 0.0));
            } else if !sent.iter().any(|p| p.id == q.id) {
                assert_eq!(
                    q.momentum_from_fluid_n_s, [0.0; 3],
                    "inserted particle {}",
                    q.id
                );
            }
        }
    }
    assert!(checked > 200, "{checked}");
    assert_eq!(departed.len(), 1, "{departed:?}");
    let (step, id) = departed[0];
    assert_eq!(id, 7, "the particle released at the outlet");
    assert!(particles[step + 1..]
        .iter()
        .all(|f| f.iter().all(|p| p.id != id)));
}

fn replay(engine: &str, out: &Path) -> std::process::Output {
    Command::new(bin(engine))
        .args(["--case", root().join(GOLDEN_SCENE).to_str().unwrap()])
        .args(["--replay", root().join(GOLDEN).to_str().unwrap()])
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap()
}

/// Regression on a recorded exchange: the fluid side (mapping, sources, refactorisations,
/// sampling) replayed against the recorded DEM messages, and the DEM side against the recorded
/// fluid messages, each reproduces what it sent, bit for bit.
#[test]
fn both_engines_replay_the_two_way_golden_recording_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    for engine in ["fluid-solver", "dem-solver"] {
        let o = replay(engine, &dir.path().join(engine));
        assert!(o.status.success(), "{engine}: {}", stderr(&o));
    }
}

fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// The paper's scene (case 3's base) with 100x the injection rate, so that over a hundred
/// particles are in the pores after 3 ms (148 here; the plane takes what fits), and output
/// every step.
fn busy_paper_scene(dir: &Path, scheme: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(case("paper/nzvi-base.toml")).unwrap();
    let text = text
        .replace(
            "drag_law = \"morsi-alexander\"",
            // The paper grid's steady start takes 15-20 s on a loaded 2-core machine: a
            // longer handshake wait, so that the test does not fail for the load.
            &format!("drag_law = \"morsi-alexander\"\nscheme = \"{scheme}\"\npressure_gradient_force = true\nconnect_timeout_s = 120"),
        )
        .replace("rate_per_s = 1000", "rate_per_s = 1e5")
        .replace("interval_s = 1e-3", "interval_s = 1e-5");
    assert!(text.contains("rate_per_s = 1e5") && text.contains("interval_s = 1e-5\n"));
    let path = dir.join(format!("busy-{scheme}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Momentum balance holds to 1e-10 relative every step of a coupled paper-scene run, in both
/// schemes (the fluid stops the run above that; here we also read it back), the mapped volume
/// equals the particles' volume, and the fluid saw the same momentum the DEM wrote.
#[test]
fn momentum_balance_holds_every_step_in_both_schemes() {
    let dir = tempfile::tempdir().unwrap();
    for scheme in ["sequential", "parallel"] {
        let out = dir.path().join(scheme);
        let o = run_case(&[
            busy_paper_scene(dir.path(), scheme).to_str().unwrap(),
            "--duration",
            "0.003",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{scheme}: {}", stderr(&o));
        let (h, rows) = read_csv(&out.join("fluid_timeseries.csv"));
        let (imb, given, vol, mapped) = (
            column(&h, "momentum_imbalance"),
            column(&h, "momentum_to_particles_z_n_s"),
            column(&h, "particle_volume_m3"),
            column(&h, "mapped_volume_m3"),
        );
        assert_eq!(rows.len(), 301);
        let worst = rows.iter().map(|r| r[imb]).fold(0.0, f64::max);
        assert!(worst <= 1e-10, "{scheme}: imbalance {worst:e}");
        // The balance had something to check: particles took momentum in most steps.
        let active = rows.iter().filter(|r| r[given] != 0.0).count();
        assert!(active > 250, "{scheme}: {active} steps with momentum");
        let last = &rows[rows.len() - 2];
        assert!(last[1] > 100.0, "{scheme}: {} particles", last[1]);
        assert!(
            (last[mapped] - last[vol]).abs() <= 1e-12 * last[vol],
            "{scheme}: {last:?}"
        );
        // The DEM's own record of the momentum it received is what the fluid balanced.
        let (dh, drows) = read_csv(&out.join("dem_timeseries.csv"));
        let dz = column(&dh, "momentum_from_fluid_z_n_s");
        for (f, d) in rows.iter().zip(&drows).skip(1) {
            assert_eq!(f[0], d[0]);
            assert!(
                (f[given] - d[dz]).abs() <= 1e-12 * d[dz].abs(),
                "{scheme}: t = {}",
                f[0]
            );
        }
        println!(
            "{scheme}: worst imbalance {worst:e} over {} steps, {} particles",
            rows.len(),
            last[1]
        );
    }
}

/// The options for dilute scenes: one-way coupling leaves the fluid fraction at 1 and takes
/// no momentum from the fluid; frozen flow (the steady field solved once) does not step the
/// fluid at all. Both are read back from the run's own outputs and recording.
#[test]
fn one_way_and_frozen_flow_leave_the_fluid_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(busy_paper_scene(dir.path(), "sequential")).unwrap();
    for (name, extra, frozen) in [
        ("one-way", "mode = \"one-way\"", false),
        ("frozen", "mode = \"one-way\"", true),
    ] {
        let mut text = base.replace(
            "scheme = \"sequential\"",
            &format!("scheme = \"sequential\"\n{extra}"),
        );
        if frozen {
            text = text.replace("mode = \"transient\"", "mode = \"steady\"");
            assert!(text.contains("mode = \"steady\""));
        }
        let case = dir.path().join(format!("{name}.toml"));
        std::fs::write(&case, text).unwrap();
        let out = dir.path().join(name);
        let o = run_case(&[
            case.to_str().unwrap(),
            "--duration",
            "0.001",
            "--record",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let rec = Recording::read(&out.join("exchange.rec")).unwrap();
        let (particles, fluid) = frames(&rec);
        assert!(particles.last().unwrap().len() > 20, "{name}");
        assert!(
            // 1 up to the round-off of the trilinear weights.
            fluid
                .iter()
                .flatten()
                .all(|s| (s.fluid_fraction - 1.0).abs() < 1e-14),
            "{name}"
        );
        let (h, rows) = read_csv(&out.join("fluid_timeseries.csv"));
        let taken = column(&h, "momentum_from_fluid_z_n_s");
        let given = column(&h, "momentum_to_particles_z_n_s");
        assert!(rows.iter().all(|r| r[taken] == 0.0), "{name}");
        assert!(rows.iter().any(|r| r[given] != 0.0), "{name}");
        let (fh, flux) = read_csv(&out.join("fluid_flux.csv"));
        let substeps = column(&fh, "substeps");
        let stepped = flux.iter().skip(1).filter(|r| r[substeps] > 0.0).count();
        assert_eq!(
            stepped == 0,
            frozen,
            "{name}: {stepped} fluid steps computed"
        );
    }
}

/// A fully periodic box of still water (160 x 120 x 80 um, 20 um cells) with four of the
/// paper's particles settling under gravity along -z, two-way coupled. `periodic_weight`
/// chooses what carries their weight.
fn settling_box(dir: &Path, periodic_weight: &str) -> std::path::PathBuf {
    let text = format!(
        r#"[run]
name = "settling-box"
end_time_s = 2e-3

[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
drag_law = "stokes"
mode = "two-way"
periodic_weight = "{periodic_weight}"
fluid_fraction_tolerance = 0.0

[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001
solver = "finite-volume"

[fluid.finite_volume]
cell_size_m = 20e-6
mode = "transient"
initial = "rest"

[fluid.finite_volume.boundaries]
x_min = {{ kind = "periodic" }}
x_max = {{ kind = "periodic" }}
y_min = {{ kind = "periodic" }}
y_max = {{ kind = "periodic" }}
z_min = {{ kind = "periodic" }}
z_max = {{ kind = "periodic" }}

[domain]
min_m = [0.0, 0.0, 0.0]
max_m = [160e-6, 120e-6, 80e-6]
periodic = [true, true, true]

[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 4
positions_m = [[40e-6, 30e-6, 40e-6], [120e-6, 30e-6, 20e-6], [40e-6, 90e-6, 60e-6], [120e-6, 90e-6, 40e-6]]

[output]
interval_s = 1e-5
snapshot_interval_s = 1e-3
"#
    );
    let path = dir.join(format!("settling-box-{periodic_weight}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Gravity along a periodic axis: the drag reaction hands the particles' weight to the fluid,
/// and with nothing to carry it (periodic_weight = "none") the fluid of a periodic box takes up
/// the momentum the particles report: its mean velocity along g after 2 ms is sum J_z / (rho
/// V_fluid) to 5 % (momentum conservation; the rest is the -eps grad p exchange of the
/// volume-averaged equations, which the DEM does not feel with the pressure-gradient force
/// off), as large as the Stokes settling velocity itself, and the particles keep speeding up
/// with it. With a balancing gradient (the default, per column, or one over the whole domain)
/// the bookkeeping balances to round-off every step, the fluid's mean velocity along g stays below 2 % of the unbalanced one (measured
/// 0.8 %: the momentum the particles take sits where eps < 1), and the particles settle at a
/// steady speed.
#[test]
fn gravity_along_a_periodic_axis_does_not_accelerate_the_fluid() {
    let dir = tempfile::tempdir().unwrap();
    let g = cfddem_scene::STANDARD_GRAVITY_M_S2;
    let vt = stokes_terminal_velocity(20e-6, 2600.0, 998.2, 1e-3, g);
    for weight in ["none", "mean-pressure-gradient", "column"] {
        let out = dir.path().join(weight);
        let o = run_case(&[
            settling_box(dir.path(), weight).to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{weight}: {}", stderr(&o));
        let (fh, flux) = read_csv(&out.join("fluid_flux.csv"));
        let last = flux.last().unwrap();
        let along = last[column(&fh, "fluid_along_g_mean_upstream_m_s")];
        // The momentum the particles took from the fluid over the run, N s.
        let (bh, balance) = read_csv(&out.join("fluid_timeseries.csv"));
        // (The last row's report reaches no fluid step: the run ends.)
        let jz: f64 = balance[..balance.len() - 1]
            .iter()
            .map(|r| r[column(&bh, "momentum_to_particles_z_n_s")])
            .sum();
        let worst = balance
            .iter()
            .map(|r| r[column(&bh, "periodic_imbalance")])
            .fold(0.0, f64::max);
        let particle_volume = 4.0 * std::f64::consts::PI / 6.0 * 20e-6f64.powi(3);
        let fluid_mass = 998.2 * (160e-6 * 120e-6 * 80e-6 - 4.0 * particle_volume);
        println!("{weight}: fluid along g {along:e} m/s, J_z {jz:e} N s, J_z / (rho V) {:e} m/s, Stokes {vt:e} m/s, periodic imbalance {worst:e}", jz / fluid_mass);
        assert!(
            jz > 0.0 && jz / fluid_mass > 0.5 * vt,
            "{weight}: J_z {jz:e}"
        );
        // The particles' mean settling speed at 1 ms (17 relaxation times) and at 2 ms.
        let rows = read_particles(&out.join("particles.csv"));
        let mean_vz = |t: f64| {
            let at: Vec<_> = rows
                .iter()
                .filter(|r| (r.time_s - t).abs() < 1e-9)
                .collect();
            assert_eq!(at.len(), 4, "{weight}: particles at t = {t}");
            at.iter().map(|r| -r.velocity[2]).sum::<f64>() / 4.0
        };
        let (v1, v2) = (mean_vz(1e-3), mean_vz(2e-3));
        println!("{weight}: particles settle at {v1:e} m/s at 1 ms, {v2:e} m/s at 2 ms");
        if weight == "none" {
            assert!(
                (along - jz / fluid_mass).abs() < 0.05 * jz / fluid_mass,
                "the unbalanced fluid moves at {along:e} m/s along g, not J_z / (rho V) = {:e}",
                jz / fluid_mass
            );
            // Carried by the fluid, the particles keep speeding up.
            assert!(v2 - v1 > 0.3 * vt, "{weight}: {v1:e} -> {v2:e}");
        } else {
            assert!(
                along.abs() < 0.02 * jz / fluid_mass,
                "balanced fluid moves at {along:e} m/s along g"
            );
            assert!(worst <= 1e-10, "periodic imbalance {worst:e}");
            // A steady settling speed: within 1 % of v_t from 1 ms to 2 ms. (It is above v_t by
            // the particles' own wake on the 20 um grid, the two-way coupling's self-induced
            // velocity: the fluid each particle drags with it is sampled at its centre.)
            assert!((v2 - v1).abs() < 0.01 * vt, "{weight}: {v1:e} -> {v2:e}");
            assert!(
                v2 > vt && v2 < 1.2 * vt,
                "{weight}: {v2:e} vs Stokes {vt:e}"
            );
        }
    }
}
