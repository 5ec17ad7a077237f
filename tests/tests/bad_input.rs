//! Bad input gives one clear line naming what is wrong, and a non-zero exit.

use cfddem_tests::*;
use std::process::Command;

fn one_line_error(o: &std::process::Output) -> String {
    assert!(!o.status.success(), "accepted bad input");
    let err = stderr(o);
    assert_eq!(err.trim().lines().count(), 1, "not one line:\n{err}");
    err
}

fn bad_case(dir: &std::path::Path, from: &str, to: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(case("validation/settling-particles.toml")).unwrap();
    assert!(text.contains(from), "{from}");
    let path = dir.join("bad.toml");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    path
}

/// Durations that panicked the runner after both engines had started (`Duration` cannot hold
/// them), and a run id the engines refuse: refused by the runner before it starts anything.
#[test]
fn runner_options_out_of_range_are_refused_before_any_engine_starts() {
    let case = case("validation/settling-particles.toml");
    for (flag, value) in [
        ("--grace", "nan"),
        ("--grace", "1e308"),
        ("--log-progress-every", "-1"),
        ("--run-id", "a_b"),
    ] {
        let option = format!("{flag}={value}");
        let o = run_case(&[case.to_str().unwrap(), &option]);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(err.contains(flag), "{flag} {value}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// An unknown wait mode in the environment (coupling-protocol/src/pace.rs): refused by the
/// runner with the variable and its two values named, before any engine starts; and by an
/// engine started without the runner.
#[test]
fn an_unknown_wait_mode_is_refused_naming_the_variable() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let scene = case("validation/settling-particles.toml");
    let o = run_case_with_env(
        &[scene.to_str().unwrap(), "--out", out.to_str().unwrap()],
        &[("CFDDEM_WAIT", "spin")],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = one_line_error(&o);
    assert!(
        err.contains("invalid CFDDEM_WAIT value \"spin\": use paced (the default) or block"),
        "{err}"
    );
    assert!(!out.exists(), "the runner made its output folder");
    let o = Command::new(bin("fluid-solver"))
        .args([
            "--case",
            case("validation/settling-particles.toml").to_str().unwrap(),
        ])
        .args(["--run-id", "wait-mode-test", "--out", out.to_str().unwrap()])
        .env("CFDDEM_WAIT", "spin")
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("invalid CFDDEM_WAIT value"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn missing_case_file() {
    let o = run_case(&["/nonexistent/case.toml"]);
    let err = one_line_error(&o);
    assert!(
        err.contains("/nonexistent/case.toml: cannot read the case file"),
        "{err}"
    );
}

#[test]
fn malformed_case_names_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let path = bad_case(dir.path(), "substeps = 100", "substeps = = 100");
    let err = one_line_error(&run_case(&[path.to_str().unwrap()]));
    assert!(err.contains("bad.toml:14:"), "{err}");
}

#[test]
fn unknown_key_names_key_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let path = bad_case(
        dir.path(),
        "substeps = 100",
        "substeps = 100\nsubstep_count = 3",
    );
    let err = one_line_error(&run_case(&[path.to_str().unwrap()]));
    assert!(
        err.contains("bad.toml:15:") && err.contains("unknown field `substep_count`"),
        "{err}"
    );
}

/// The 1-based line of the first line of `text` that contains `part`.
fn line_of(text: &str, part: &str) -> usize {
    text.lines().position(|l| l.contains(part)).unwrap() + 1
}

/// An array of the wrong length was refused without its key ("invalid length 4, expected
/// fewer elements in array") or, in a scene of one file, accepted without its extra element.
#[test]
fn wrong_array_length_names_key_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let path = bad_case(
        dir.path(),
        "[0.0, 0.0, 1e-3], [1e-4, 0.0, 1e-3],",
        "[0.0, 0.0, 1e-3, 0.0], [1e-4, 0.0, 1e-3],",
    );
    let line = line_of(&std::fs::read_to_string(&path).unwrap(), "1e-3, 0.0]");
    let err = one_line_error(&run_case(&[path.to_str().unwrap()]));
    assert!(
        err.contains(&format!("bad.toml:{line}:3: `particles.positions_m[0]`: "))
            && err.contains("length 4"),
        "{err}"
    );
}

/// A scene on a base names the file that wrote the bad key, base or scene, and its line
/// there (it named both files and no line).
#[test]
fn a_scene_on_a_base_names_the_file_and_line_of_the_bad_key() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(case("validation/settling-particles.toml")).unwrap();
    let base = dir.path().join("base.toml");
    let scene = dir.path().join("scene.toml");
    let overlay =
        "base = \"base.toml\"\n\n[run]\nname = \"on-base\"\n\n[particles]\ncapacity = 9\n";

    std::fs::write(
        &base,
        text.replacen("substeps = 100", "substeps = [100]", 1),
    )
    .unwrap();
    std::fs::write(&scene, overlay).unwrap();
    let err = one_line_error(&run_case(&[scene.to_str().unwrap()]));
    let line = line_of(&text, "substeps = 100");
    assert!(
        err.contains(&format!("base.toml:{line}:1: `coupling.substeps`: ")),
        "{err}"
    );

    std::fs::write(&base, &text).unwrap();
    std::fs::write(&scene, overlay.replace("capacity = 9", "capacity = 9.5")).unwrap();
    let err = one_line_error(&run_case(&[scene.to_str().unwrap()]));
    assert!(
        err.contains("scene.toml:7:1: `particles.capacity`: ") && !err.contains("base.toml"),
        "{err}"
    );

    std::fs::write(&scene, overlay.replace("capacity = 9", "capacity = 0")).unwrap();
    let err = one_line_error(&run_case(&[scene.to_str().unwrap()]));
    assert!(
        err.contains("scene.toml:7:1: `particles.capacity` = 0: must be at least 1"),
        "{err}"
    );
}

#[test]
fn out_of_range_value_names_key_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let path = bad_case(
        dir.path(),
        "viscosity_pa_s = 0.001",
        "viscosity_pa_s = -0.001",
    );
    let err = one_line_error(&run_case(&[path.to_str().unwrap()]));
    assert!(
        err.contains("`fluid.viscosity_pa_s` = -0.001: must be a finite number > 0"),
        "{err}"
    );
}

#[test]
fn missing_engine_binary_is_named() {
    let o = run_case(&[
        case("validation/settling-particles.toml").to_str().unwrap(),
        "--dem",
        "/opt/no/such-dem",
    ]);
    let err = one_line_error(&o);
    assert!(
        err.contains("the dem engine binary '/opt/no/such-dem' was not found"),
        "{err}"
    );
}

#[test]
fn truncated_and_corrupted_recordings_name_the_offset() {
    let dir = tempfile::tempdir().unwrap();
    let golden = std::fs::read(root().join("tests/golden/settling-short.rec")).unwrap();
    let truncated = dir.path().join("truncated.rec");
    std::fs::write(&truncated, &golden[..golden.len() - 10]).unwrap();
    let corrupted = dir.path().join("corrupted.rec");
    let mut bytes = golden.clone();
    bytes[500] ^= 0x01;
    std::fs::write(&corrupted, &bytes).unwrap();

    let show = |p: &std::path::Path| {
        Command::new(bin("exchange"))
            .arg("show")
            .arg(p)
            .output()
            .unwrap()
    };
    let err = one_line_error(&show(&truncated));
    assert!(err.contains("truncated at byte offset"), "{err}");
    let err = one_line_error(&show(&corrupted));
    assert!(
        err.contains("checksum mismatch in frame 3 at byte offset 466"),
        "{err}"
    );

    // An engine asked to replay it refuses the same way.
    let o = replay("dem-solver", &corrupted, dir.path());
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("checksum mismatch in frame 3 at byte offset 466"),
        "{}",
        stderr(&o)
    );
}

/// A recording may hold an abort reason of any length (an engine records its own error
/// whole): one of 300 kB, with a newline and a terminal escape in it, is shown as one line cut
/// at 1000 characters, by `exchange show` and by an engine replaying against it.
#[test]
fn a_300_kb_abort_reason_is_shown_as_one_short_line() {
    use coupling_protocol::record::{ExchangeRecorder, Frame, Recording};
    use coupling_protocol::{ControlKind, Role};
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recording::read(&root().join("tests/golden/settling-short.rec")).unwrap();
    let last = rec.frames.len() - 1;
    let Frame::Control { step, .. } = rec.frames[last] else {
        panic!("the recording ends with the fluid's stop")
    };
    let reason = format!("gave up\n\u{1b}[2J{}", "x".repeat(300_000));
    rec.frames[last] = Frame::Control {
        from: Role::Fluid,
        kind: ControlKind::Abort,
        step,
        reason,
    };
    let path = dir.path().join("long-abort.rec");
    let mut w = ExchangeRecorder::create(&path).unwrap();
    rec.frames.iter().for_each(|f| w.write(f).unwrap());
    w.finish().unwrap();

    let short_lines = |text: &str| {
        assert!(!text.contains('\u{1b}'), "a terminal escape is printed");
        let longest = text.lines().map(str::len).max().unwrap_or(0);
        assert!(longest < 1200, "a line of {longest} bytes");
    };
    let o = Command::new(bin("exchange"))
        .arg("show")
        .arg(&path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    short_lines(&out);
    let line = out
        .lines()
        .find(|l| l.contains("Control Abort"))
        .expect("the abort is shown");
    assert!(line.contains("gave up\\n\\u{1b}[2J"), "{line}");
    // The 12 bytes before the x's show as 18 characters ("\\n", "\\u{1b}"): 982 x's follow.
    assert!(
        line.ends_with(&format!(
            "[2J{}... ({} more bytes)",
            "x".repeat(982),
            300_012 - 994
        )),
        "{}",
        &line[line.len() - 60..]
    );

    // The DEM expects the stop there: its error names the frame, as briefly.
    let o = replay("dem-solver", &path, dir.path());
    assert!(!o.status.success());
    let err = stderr(&o);
    short_lines(&err);
    assert!(err.contains("more bytes)"), "{err}");
}

/// Particles of 0.2 um relax towards the fluid in tau = rho d^2 / (18 mu) = 5.8e-9 s, far
/// below the DEM step of 1e-7 s: the explicit drag update would overshoot, so the DEM stops at
/// the first exchange naming the relaxation time and the key, and nothing is left behind.
#[test]
fn a_drag_too_stiff_for_its_step_stops_the_run_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = bad_case(dir.path(), "diameter_m = 20e-6", "diameter_m = 0.2e-6");
    let run_id = format!("stiffdrag{}", std::process::id());
    let out = dir.path().join("out");
    let o = run_case(&[
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--run-id",
        &run_id,
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("drag relaxation time m / K_D = 5.778e-9 s")
            && err.contains("reduce coupling.dt_dem_s"),
        "{err}"
    );
    assert!(!err.contains("overflowed"), "{err}");
    assert!(shm_leftovers(&run_id).is_empty());
}

/// The per-particle initial state and the overlap limit through the runner: a wrong length, a
/// non-finite entry and a limit out of range are each refused in one line naming the key and
/// its line in the file.
#[test]
fn per_particle_state_and_overlap_limit_are_refused_naming_key_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(case("validation/spin-impact.toml")).unwrap();
    for (from, to, expected) in [
        (
            "velocities_m_s = [[0.1, 0.0, -0.1], [0.05, 0.0, -0.1], [0.05, 0.0, -0.1]]",
            "velocities_m_s = [[0.1, 0.0, -0.1], [0.05, 0.0, -0.1]]",
            "`particles.velocities_m_s` = 2 entries: must have one entry per particles.positions_m (3)",
        ),
        (
            "[0.0, 3000.0, 0.0]",
            "[0.0, nan, 0.0]",
            "`particles.angular_velocities_rad_s[1]` = [0.0, NaN, 0.0]: every component must be finite",
        ),
        (
            "[[dem.planes]]",
            "[dem]\nmax_overlap_fraction = 2.0\n[[dem.planes]]",
            "`dem.max_overlap_fraction` = 2: must be at most 1e0",
        ),
    ] {
        assert!(text.contains(from), "{from}");
        let bad = text.replacen(from, to, 1);
        let key = expected.split('`').nth(1).unwrap();
        let written = key.rsplit('.').next().unwrap().split('[').next().unwrap();
        let line = line_of(&bad, &format!("{written} ="));
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, bad).unwrap();
        let err = one_line_error(&run_case(&[path.to_str().unwrap()]));
        assert!(
            err.contains(&format!("bad.toml:{line}:")) && err.contains(expected),
            "{to}: {err}"
        );
    }
}
