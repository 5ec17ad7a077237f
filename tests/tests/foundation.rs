//! The foundation end to end: both engines as separate processes, through the runner or
//! started by hand, against the checks a user relies on.

use cfddem_tests::*;
use coupling_protocol::record::{ExchangeRecorder, Frame, Recording};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const G: f64 = cfddem_scene::STANDARD_GRAVITY_M_S2;

/// The validation scene through the runner: two processes, a recording, and every particle at
/// the Stokes terminal velocity within 0.5 % (issue requirement; the scheme holds drag per
/// interval, so the fixed point is exact and 17 relaxation times leave e^-17 of the start).
#[test]
fn settling_particles_reach_the_stokes_terminal_velocity_through_the_runner() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = run_case(&[
        case("validation/settling-particles.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--run-id",
        "settle-runner",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_settled_at_stokes_velocity(&out);
    let rec = Recording::read(&out.join("exchange.rec")).unwrap();
    // 2 handshakes, Particles(0..=100), Fluid(1..=100), Stop.
    assert_eq!(rec.frames.len(), 2 + 101 + 100 + 1);
    assert!(shm_leftovers("settle-runner").is_empty());
}

/// The golden recording is checked physics, not just bytes: with drag held per interval, each
/// interval is uniform acceleration a = g (1 - rho_f/rho_p) + K (u - v_n) / m with Stokes'
/// K = 3 pi mu d, so v_{n+1} = v_n + a dt and x_{n+1} = x_n + v_n dt + a dt^2 / 2 exactly.
#[test]
fn golden_recording_obeys_the_discrete_stokes_recurrence() {
    let rec = Recording::read(&root().join("tests/golden/settling-short.rec")).unwrap();
    let (d, rho_p, rho_f, mu, dt) = (20e-6, 2600.0, 998.2, 1e-3, 1e-5);
    let m = rho_p * std::f64::consts::PI * d * d * d / 6.0;
    let k = 3.0 * std::f64::consts::PI * mu * d;
    let g = [0.0, 0.0, -G * (1.0 - rho_f / rho_p)];
    let u = [1e-3, 0.0, 0.0];
    let particles: Vec<_> = rec
        .frames
        .iter()
        .filter_map(|f| match f {
            Frame::Particles { records, .. } => Some(records.clone()),
            _ => None,
        })
        .collect();
    let fluid: Vec<_> = rec
        .frames
        .iter()
        .filter_map(|f| match f {
            Frame::Fluid { records, .. } => Some(records.clone()),
            _ => None,
        })
        .collect();
    assert_eq!((particles.len(), fluid.len()), (21, 20));
    for n in 0..20 {
        for (i, (p0, p1)) in particles[n].iter().zip(&particles[n + 1]).enumerate() {
            assert!((fluid[n][i].drag_coefficient_n_s_m - k).abs() < 1e-15 * k);
            for c in 0..3 {
                let a = g[c] + k * (u[c] - p0.velocity_m_s[c]) / m;
                let v = p0.velocity_m_s[c] + a * dt;
                let x = p0.position_m[c] + p0.velocity_m_s[c] * dt + 0.5 * a * dt * dt;
                let scale_v = 1e-3;
                assert!(
                    (p1.velocity_m_s[c] - v).abs() < 1e-9 * scale_v,
                    "step {n} particle {i} v[{c}]: {} vs {v}",
                    p1.velocity_m_s[c]
                );
                assert!(
                    (p1.position_m[c] - x).abs() < 1e-13,
                    "step {n} particle {i} x[{c}]"
                );
                // The impulse reported to the fluid is the drag part of the momentum change.
                let j = k * (u[c] - p0.velocity_m_s[c]) * dt;
                assert!(
                    (p1.momentum_from_fluid_n_s[c] - j).abs() <= 1e-9 * (m * scale_v),
                    "step {n} impulse"
                );
            }
        }
    }
}

#[test]
fn both_engines_reproduce_the_golden_recording_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let golden = root().join("tests/golden/settling-short.rec");
    for engine in ["fluid-solver", "dem-solver"] {
        let o = replay(engine, &golden, dir.path());
        assert!(o.status.success(), "{engine}: {}", stderr(&o));
    }
}

/// A recording whose fluid forces were altered makes the DEM's next message differ: the replay
/// stops at the first divergence and names step, message, particle id and field.
#[test]
fn replay_names_the_first_divergence() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recording::read(&root().join("tests/golden/settling-short.rec")).unwrap();
    // Frames: 0-1 handshakes, then Particles(0), Fluid(1), Particles(1), ...: frame 7 is Fluid(3).
    let Frame::Fluid { records, .. } = &mut rec.frames[7] else {
        panic!("frame 7 is Fluid(3)")
    };
    assert_eq!(records[1].id, 1);
    records[1].drag_force_n[2] *= 1.5;
    let tampered = dir.path().join("tampered.rec");
    let mut w = ExchangeRecorder::create(&tampered).unwrap();
    rec.frames.iter().for_each(|f| w.write(f).unwrap());
    w.finish().unwrap();
    let o = replay("dem-solver", &tampered, dir.path());
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("frame 8: Particles step 3 particle id 1 field position_m[2]"),
        "{err}"
    );
    // Replaying the fluid side against it, its own Fluid(3) no longer matches the altered one.
    let o = replay("fluid-solver", &tampered, dir.path());
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("frame 7: Fluid step 3 particle id 1 field drag_force_n[2]"),
        "{}",
        stderr(&o)
    );
}

fn engine(
    name: &str,
    case: &Path,
    run_id: &str,
    out: &Path,
    extra: &[&str],
) -> std::process::Child {
    Command::new(bin(name))
        .args([
            "--case",
            case.to_str().unwrap(),
            "--run-id",
            run_id,
            "--out",
            out.to_str().unwrap(),
        ])
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Two engines given different scenes refuse each other, both naming both case hashes.
#[test]
fn engines_with_different_scenes_refuse_the_handshake() {
    let dir = tempfile::tempdir().unwrap();
    let other = dir.path().join("other.toml");
    let text = std::fs::read_to_string(case("validation/settling-particles.toml")).unwrap();
    std::fs::write(&other, text.replace("capacity = 8", "capacity = 9")).unwrap();
    let f = engine(
        "fluid-solver",
        &case("validation/settling-particles.toml"),
        "refuse",
        dir.path(),
        &[],
    );
    let d = engine("dem-solver", &other, "refuse", dir.path(), &[]);
    for (child, role) in [(f, "fluid"), (d, "dem")] {
        let o = child.wait_with_output().unwrap();
        assert!(!o.status.success(), "{role} accepted a different scene");
        let err = stderr(&o);
        assert!(
            err.contains("handshake refused: case hash: "),
            "{role}: {err}"
        );
        assert!(err.contains("particle capacity: "), "{role}: {err}");
        assert!(
            err.contains("has 8") && err.contains("has 9"),
            "{role}: {err}"
        );
    }
    assert!(shm_leftovers("refuse").is_empty());
}

/// kill -9 of either side mid-run: the other exits non-zero within 5 s naming its peer, and
/// the run leaves no shared-memory file.
#[test]
fn a_killed_peer_is_detected_within_five_seconds_and_nothing_is_left() {
    for victim in ["dem-solver", "fluid-solver"] {
        let dir = tempfile::tempdir().unwrap();
        let run_id = format!("kill-{victim}");
        let c = long_run_scene(dir.path());
        let long = ["--end-time", "20"];
        let mut f = engine("fluid-solver", &c, &run_id, dir.path(), &long);
        let mut d = engine("dem-solver", &c, &run_id, dir.path(), &long);
        // Mid-run: wait until the DEM has written output past t = 0.
        let csv = dir.path().join("dem_timeseries.csv");
        let start = Instant::now();
        while std::fs::read_to_string(&csv).map_or(0, |t| t.lines().count()) < 3 {
            assert!(
                start.elapsed() < Duration::from_secs(300),
                "the run did not start"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        let (killed, survivor, peer) = if victim == "dem-solver" {
            (&mut d, f, "dem-solver")
        } else {
            (&mut f, d, "fluid-solver")
        };
        killed.kill().unwrap(); // SIGKILL
        killed.wait().unwrap();
        let t = Instant::now();
        let o = survivor.wait_with_output().unwrap();
        let waited = t.elapsed();
        let err = stderr(&o);
        assert!(!o.status.success(), "survivor of {victim} exited 0");
        assert!(waited < Duration::from_secs(5), "survivor took {waited:?}");
        assert!(
            err.contains(&format!("peer {peer}")) && err.contains("died"),
            "{err}"
        );
        let left = shm_leftovers(&run_id);
        assert!(left.is_empty(), "after killing {victim}: {left:?}");
    }
}

/// Two runs at once: each gets its own answer. The second settles in an upward stream, so its
/// particles end at u_z - v_t instead of -v_t; any cross-talk would mix the two.
#[test]
fn two_runs_at_once_do_not_interfere() {
    let dir = tempfile::tempdir().unwrap();
    let up = dir.path().join("upstream.toml");
    let text = std::fs::read_to_string(case("validation/settling-particles.toml")).unwrap();
    std::fs::write(
        &up,
        text.replace(
            "velocity_m_s = [0.0, 0.0, 0.0]",
            "velocity_m_s = [0.0, 0.0, 1e-3]",
        ),
    )
    .unwrap();
    let runner = |case: &Path, out: &Path| {
        Command::new(root().join("scripts/run-case"))
            .args([
                case.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--duration",
                "2e-3",
            ])
            .output()
    };
    bin("cfddem-run");
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let still = case("validation/settling-particles.toml");
    let ta = std::thread::spawn({
        let a = a.clone();
        move || runner(&still, &a).unwrap()
    });
    let ob = runner(&up, &b).unwrap();
    let oa = ta.join().unwrap();
    assert!(
        oa.status.success() && ob.status.success(),
        "{}\n{}",
        stderr(&oa),
        stderr(&ob)
    );
    let vt = stokes_terminal_velocity(20e-6, 2600.0, 998.2, 1e-3, G);
    for (out, expected) in [(&a, -vt), (&b, 1e-3 - vt)] {
        for r in last_rows(&read_particles(&out.join("particles.csv"))) {
            assert!(
                (r.velocity[2] - expected).abs() < 0.005 * vt,
                "{}: {} vs {expected}",
                out.display(),
                r.velocity[2]
            );
        }
    }
}

/// One side failing: the runner stops the other and names the failing side.
#[test]
fn the_runner_names_the_side_that_failed() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_case(&[
        case("validation/settling-particles.toml").to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
        "--dem",
        "/bin/false",
        "--grace",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("run-case: the dem side (/bin/false) failed with exit code 1"),
        "{err}"
    );
}

/// Ctrl-C on the runner reaches both engines; the run ends at once with 130 and leaves nothing.
#[test]
fn ctrl_c_stops_both_engines_and_cleans_up() {
    let dir = tempfile::tempdir().unwrap();
    // Its own folder: the scene file in dir would make dir a non-empty output folder.
    let out = dir.path().join("run");
    bin("cfddem-run");
    let mut runner = Command::new(root().join("scripts/run-case"))
        .args([
            long_run_scene(dir.path()).to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--duration",
            "50",
            "--run-id",
            "ctrl-c",
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let csv = out.join("dem_timeseries.csv");
    let start = Instant::now();
    while std::fs::read_to_string(&csv).map_or(0, |t| t.lines().count()) < 3 {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // SAFETY: signalling our own child.
    unsafe { libc::kill(runner.id() as libc::pid_t, libc::SIGINT) };
    let t = Instant::now();
    let status = runner.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
    assert!(shm_leftovers("ctrl-c").is_empty());
}
