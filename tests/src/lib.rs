//! Helpers for the workspace-level tests: where the release binaries are, how to run the
//! runner and the engines as a user would, and how to read their outputs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// Path of a release binary of the workspace, built once per test process so that the tests
/// never run stale engines.
pub fn bin(name: &str) -> PathBuf {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        cargo_build(
            &[
                "-p",
                "cfddem-tools",
                "-p",
                "fluid-solver",
                "-p",
                "dem-solver",
                "--bins",
            ],
            "the release binaries",
        )
    });
    target_dir().join("release").join(name)
}

/// `cargo build --release --quiet ARGS` in the workspace; panics naming `what` if it fails.
fn cargo_build(args: &[&str], what: &str) {
    let status = Command::new(env!("CARGO"))
        .args(["build", "--release", "--quiet"])
        .args(args)
        .current_dir(root())
        .status()
        .expect("cargo runs");
    assert!(status.success(), "building {what} failed");
}

/// Where cargo builds: `CARGO_TARGET_DIR` (relative to the workspace root) or `target/`.
pub fn target_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(dir) if !dir.is_empty() => root().join(dir),
        _ => root().join("target"),
    }
}

/// A case file of the repository.
pub fn case(relative: &str) -> PathBuf {
    root().join("cases").join(relative)
}

/// The settling scene with sparse output, written into `dir`: a run of 50 s simulated lasts as
/// long as a test needs it to (a test stops it).
pub fn long_run_scene(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(case("validation/settling-particles.toml")).unwrap();
    let text = text
        .replace("interval_s = 1e-5\n", "interval_s = 1e-4\n")
        .replace("snapshot_interval_s = 1e-4", "snapshot_interval_s = 1e-2");
    assert!(text.contains("snapshot_interval_s = 1e-2"));
    let path = dir.join("long.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The two-way golden scene (finite-volume fluid, contacts, a cylinder, insertion, an outlet)
/// for longer runs, written into `dir`: room for the inserted particles, a row every 5 coupling
/// steps and a checkpoint every 100.
pub fn two_way_long_scene(dir: &Path) -> PathBuf {
    let path = dir.join("two-way-long.toml");
    let base = root().join("tests/golden/two-way-short.toml");
    std::fs::write(
        &path,
        format!(
            "base = {:?}\n[particles]\ncapacity = 400\n[output]\ninterval_s = 5e-5\ncheckpoint_interval_s = 1e-3\n",
            base.display().to_string()
        ),
    )
    .unwrap();
    path
}

/// Runs `scripts/run-case` with `args`.
pub fn run_case(args: &[&str]) -> Output {
    run_case_with_env(args, &[])
}

/// [`run_case`] with these variables set in its environment.
pub fn run_case_with_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    bin("cfddem-run");
    Command::new(root().join("scripts/run-case"))
        .args(args)
        .envs(env.iter().copied())
        .output()
        .expect("run-case starts")
}

/// Runs `engine` against `recording` (`--replay`) on the golden short settling scene,
/// writing into `out`.
pub fn replay(engine: &str, recording: &Path, out: &Path) -> Output {
    Command::new(bin(engine))
        .args([
            "--case",
            root()
                .join("tests/golden/settling-short.toml")
                .to_str()
                .unwrap(),
        ])
        .args([
            "--replay",
            recording.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Files of a run that iceoryx2 or the engines left in shared memory or its bookkeeping dir.
pub fn shm_leftovers(run_id: &str) -> Vec<PathBuf> {
    coupling_protocol::ports::resource_files(run_id)
}

/// One row of `particles.csv`.
#[derive(Debug, Clone, Copy)]
pub struct ParticleRow {
    pub time_s: f64,
    pub id: u64,
    pub position: [f64; 3],
    pub velocity: [f64; 3],
}

pub fn read_particles(path: &Path) -> Vec<ParticleRow> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|line| {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            ParticleRow {
                time_s: v[0],
                id: v[1] as u64,
                position: [v[2], v[3], v[4]],
                velocity: [v[5], v[6], v[7]],
            }
        })
        .collect()
}

/// Rows of the last output time.
pub fn last_rows(rows: &[ParticleRow]) -> Vec<ParticleRow> {
    let t = rows.last().expect("rows").time_s;
    rows.iter().copied().filter(|r| r.time_s == t).collect()
}

/// Stokes terminal settling velocity (Stokes 1851), m/s, positive downwards:
/// v_t = (rho_p - rho_f) g d^2 / (18 mu).
pub fn stokes_terminal_velocity(d: f64, rho_p: f64, rho_f: f64, mu: f64, g: f64) -> f64 {
    (rho_p - rho_f) * g * d * d / (18.0 * mu)
}

/// The Python prescribed-flow fluid engine's launcher (`engines/python-prescribed-flow`).
pub fn python_engine() -> PathBuf {
    root().join("engines/python-prescribed-flow/prescribed-flow")
}

/// Why the Python engine cannot run here (its packages are missing), or `None` when
/// `python3 -c 'import iceoryx2, numpy, xxhash'` succeeds.
pub fn python_engine_unavailable() -> Option<String> {
    let probe = Command::new("python3")
        .args(["-c", "import iceoryx2, numpy, xxhash"])
        .output();
    match probe {
        Err(e) => Some(format!("python3 cannot be started: {e}")),
        Ok(o) if o.status.success() => None,
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            let last = err
                .lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("no message");
            Some(format!("python3 -c 'import iceoryx2, numpy, xxhash' failed ({last}); scripts/install-python-engine installs them"))
        }
    }
}

/// Where `cargo build -p coupling-capi` puts `libcfddem_coupling.so` and `.a`, built once per
/// test process (as [`bin`] builds the binaries), so that a C engine links the current library.
pub fn capi_library_dir() -> PathBuf {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| cargo_build(&["-p", "coupling-capi", "--lib"], "libcfddem_coupling"));
    target_dir().join("release")
}

/// Why the system C compiler `cc` cannot run here, or `None` when `cc --version` succeeds.
pub fn c_compiler_unavailable() -> Option<String> {
    match Command::new("cc").arg("--version").output() {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(format!("cc --version failed: {}", stderr(&o).trim())),
        Err(e) => Some(format!(
            "cc cannot be started ({e}); scripts/install-deps installs gcc"
        )),
    }
}

/// The C example fluid engine (`coupling-capi/examples/c/uniform_fluid.c`), compiled once per
/// test process with `cc` as C99 (warnings are errors) against the current
/// `libcfddem_coupling.so`, into the target folder; `Err` with the compiler's output when it
/// does not compile.
pub fn c_fluid_engine() -> Result<PathBuf, String> {
    static BUILT: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    BUILT
        .get_or_init(|| {
            let lib = capi_library_dir();
            let dir = target_dir().join("c-engines");
            std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            let exe = dir.join("uniform-fluid");
            let capi = root().join("coupling-capi");
            let o = Command::new("cc")
                .args([
                    "-std=c99",
                    "-Wall",
                    "-Wextra",
                    "-pedantic",
                    "-Werror",
                    "-O2",
                ])
                .arg("-I")
                .arg(capi.join("include"))
                .arg(capi.join("examples/c/uniform_fluid.c"))
                .arg("-L")
                .arg(&lib)
                .arg("-lcfddem_coupling")
                .arg(format!("-Wl,-rpath,{}", lib.display()))
                .arg("-lm")
                .arg("-o")
                .arg(&exe)
                .output()
                .map_err(|e| format!("cc: {e}"))?;
            if o.status.success() {
                Ok(exe)
            } else {
                Err(format!("cc failed on uniform_fluid.c:\n{}", stderr(&o)))
            }
        })
        .clone()
}

/// Runs the conformance kit against `engine` in the role `role_flag` (`--fluid`, `--dem`) and
/// requires every check to pass, showing the kit's lines when one does not. Returns the
/// number of checks passed.
pub fn assert_passes_the_kit(role_flag: &str, engine: &str) -> usize {
    let o = conformance_kit(&[role_flag, engine]);
    let out = String::from_utf8_lossy(&o.stdout);
    let checks = cfddem_tools::conformance::CHECKS.len();
    let passed = out.lines().filter(|l| l.starts_with("PASS ")).count();
    assert!(
        o.status.success() && passed == checks,
        "{engine}: {passed} of {checks} checks passed\n{out}{}",
        stderr(&o)
    );
    passed
}

/// Set (to anything but "0") by `.ci/run`: a test that would skip for a missing engine
/// dependency fails instead, so that CI always exercises every engine.
pub const REQUIRE_ENGINES_ENV: &str = "CFDDEM_REQUIRE_ENGINES";

/// Whether [`REQUIRE_ENGINES_ENV`] asks for every engine test to run.
pub fn engines_required() -> bool {
    std::env::var_os(REQUIRE_ENGINES_ENV).is_some_and(|v| v != "0")
}

/// Prints a test's skip reason where `cargo test` shows it: straight to the process's stderr,
/// past the test harness's output capture. Panics instead when [`engines_required`].
pub fn print_skip(test: &str, reason: &str) {
    use std::io::Write;
    assert!(
        !engines_required(),
        "{test}: cannot run ({reason}) and {REQUIRE_ENGINES_ENV} forbids skipping it"
    );
    let _ = writeln!(std::io::stderr(), "{test}: skipped: {reason}");
}

/// Runs the conformance kit (`target/release/conformance`) with `args`, e.g.
/// `["--fluid", ENGINE]` (the kit plays the DEM) or `["--dem", ENGINE]`.
pub fn conformance_kit(args: &[&str]) -> Output {
    Command::new(bin("conformance"))
        .args(args)
        .output()
        .expect("conformance starts")
}

/// Time at which `series` (t, value) first reaches `level`, linearly interpolated.
pub fn crossing_time(series: &[(f64, f64)], level: f64) -> Option<f64> {
    series.windows(2).find_map(|w| {
        let ((t0, v0), (t1, v1)) = (w[0], w[1]);
        ((v0 - level) * (v1 - level) <= 0.0 && v1 != v0)
            .then(|| t0 + (level - v0) * (t1 - t0) / (v1 - v0))
    })
}

/// The settling-particles validation: all eight particles at the Stokes terminal velocity
/// within 0.5 % at the last output time of `out/particles.csv`.
pub fn assert_settled_at_stokes_velocity(out: &Path) {
    let g = cfddem_scene::STANDARD_GRAVITY_M_S2;
    let vt = stokes_terminal_velocity(20e-6, 2600.0, 998.2, 1e-3, g);
    let last = last_rows(&read_particles(&out.join("particles.csv")));
    assert_eq!(last.len(), 8);
    for r in &last {
        let rel = (-r.velocity[2] - vt).abs() / vt;
        assert!(
            rel < 0.005,
            "particle {}: v_z = {} vs Stokes {vt} ({:.3} %)",
            r.id,
            r.velocity[2],
            rel * 100.0
        );
    }
}

/// The settling-particles validation through the runner with `fluid` as the fluid engine (a
/// path, or the runner's name for one), run id `run_id`: the particles settle at the Stokes
/// terminal velocity, fluid-solver replays the recorded exchange bit for bit as the `who`
/// engine answered it, and nothing is left in shared memory. Returns the scratch folder; the
/// run's outputs are in its `run/`.
pub fn assert_settling_through(fluid: &str, run_id: &str, who: &str) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let scene = case("validation/settling-particles.toml");
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--run-id",
        run_id,
        "--fluid",
        fluid,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_settled_at_stokes_velocity(&out);
    assert_fluid_solver_replays(&scene, &out, &dir.path().join("replay"), who);
    assert!(shm_leftovers(run_id).is_empty());
    dir
}

/// The fluid's `fluid_timeseries.csv` of a settling run of [`assert_settling_through`] has one
/// row per received Particles message, t = 0 .. 1 ms.
pub fn assert_one_fluid_row_per_message(dir: &Path) {
    let (_, rows) = read_csv(&dir.join("run").join("fluid_timeseries.csv"));
    assert_eq!(rows.len(), 101);
}

/// Runs an engine binary with `args`: its exit code and stderr.
pub fn run_engine(engine: &Path, args: &[&str]) -> (Option<i32>, String) {
    let o = Command::new(engine).args(args).output().unwrap();
    (o.status.code(), stderr(&o))
}

/// What every engine refuses first (PROTOCOL.md section 1.3): an unknown flag, exit status 2
/// and one `error` line naming it.
pub fn assert_refuses_unknown_flag(engine: &Path) {
    let (code, err) = run_engine(
        engine,
        &["--case", "x.toml", "--run-id", "r", "--colour", "red"],
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("error: unknown flag '--colour'"), "{err}");
}

/// A CSV file of numbers with a header row: (column names, rows).
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap_or_else(|| panic!("{}: empty", path.display()))
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

/// The last value of column `name` of a CSV file.
pub fn last_csv_value(path: &Path, name: &str) -> f64 {
    let (header, rows) = read_csv(path);
    let k = header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("{}: no column {name}", path.display()));
    rows.last().expect("rows")[k]
}

/// Width and height of a PNG file that decodes whole (every chunk's checksum, the image
/// data), or why it does not.
pub fn decoded_png_size(path: &Path) -> Result<(u32, u32), String> {
    let fail = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let file = std::fs::File::open(path).map_err(|e| fail(&e))?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .map_err(|e| fail(&e))?;
    let mut pixels = vec![0; reader.output_buffer_size()];
    let frame = reader.next_frame(&mut pixels).map_err(|e| fail(&e))?;
    Ok((frame.width, frame.height))
}

/// Width and height of a PNG file: its signature and IHDR chunk must be there.
pub fn png_size(path: &Path) -> Result<(u32, u32), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if bytes.len() < 33 || &bytes[..8] != b"\x89PNG\r\n\x1a\n" || &bytes[12..16] != b"IHDR" {
        return Err(format!("{}: not a PNG file", path.display()));
    }
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    Ok((be(16), be(20)))
}

/// The settling run in `out` (1 ms, 100 coupling steps, recorded) holds the whole exchange,
/// and fluid-solver replaying it answers every message bit for bit as the `who` engine did.
pub fn assert_fluid_solver_replays(scene: &Path, out: &Path, replay_out: &Path, who: &str) {
    let recording = out.join("exchange.rec");
    let rec = coupling_protocol::record::Recording::read(&recording).unwrap();
    assert_eq!(
        rec.frames.len(),
        2 + 101 + 100 + 1,
        "2 handshakes, Particles(0..=100), Fluid(1..=100), Stop"
    );
    let replay = Command::new(bin("fluid-solver"))
        .arg("--case")
        .arg(scene)
        .arg("--replay")
        .arg(&recording)
        .arg("--out")
        .arg(replay_out)
        .output()
        .unwrap();
    assert!(
        replay.status.success(),
        "fluid-solver's replay of the {who} engine's recording: {}",
        stderr(&replay)
    );
}
