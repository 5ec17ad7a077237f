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
            &format!("drag_law = \"morsi-alexander\"\nscheme = \"{scheme}\"\npressure_gradient_force = true"),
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
