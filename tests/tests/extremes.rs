//! The extremes suite: every scene of `cases/extremes/` is run briefly through the runner and
//! must end as its `[expect]` table declares (docs/RELIABILITY.md, "Stability at the
//! extremes"; each scene's comment says why its outcome is the right one):
//! - `runs`: exit 0, the run reached its end time, no value in any output that is not finite,
//!   no particle faster than `expect.max_speed_m_s` at any output time (so the kinetic energy
//!   is bounded by half the mass in the model times its square), the particles counted exactly
//!   in every row (inserted = in the model + exited through the outlet + exited upstream),
//!   the fluid's momentum balance within 1e-10 in every coupling step, and the momentum the
//!   fluid balanced equal to what the DEM wrote it took;
//! - `refused`: exit 2 (the runner refuses the scene before any engine starts), the declared
//!   message on stderr, no engine output and nothing left in shared memory;
//! - `stops`: a non-zero exit, the declared message on stderr, nothing left in shared memory.
//!
//! Two scenes run at a time (one per core: a coupled run's engines mostly wait for each other).

use cfddem_scene::{ExpectSection, Outcome, Scene};
use cfddem_tests::*;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Largest relative momentum imbalance the fluid may report in a step (docs/COUPLING.md,
/// "The momentum balance").
const MOMENTUM_BALANCE: f64 = 1e-10;

fn column(header: &[String], name: &str, file: &str) -> Result<usize, String> {
    header
        .iter()
        .position(|h| h == name)
        .ok_or_else(|| format!("{file}: no column {name}"))
}

/// Every value of every CSV file of `out` parses and is finite, and every JSON file is JSON.
/// (The VTK snapshots are compressed binary copies of the same states the CSV files hold.)
fn all_outputs_finite(out: &Path) -> Result<usize, String> {
    let mut values = 0;
    let mut stack = vec![out.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))? {
            let path = entry.map_err(|e| e.to_string())?.path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            let name = path.display().to_string();
            let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
            match ext {
                "csv" => {
                    let text =
                        std::fs::read_to_string(&path).map_err(|e| format!("{name}: {e}"))?;
                    for (n, line) in text.lines().enumerate().skip(1) {
                        for v in line.split(',') {
                            match v.trim().parse::<f64>() {
                                Ok(x) if x.is_finite() => values += 1,
                                _ => return Err(format!("{name}:{}: value {v:?}", n + 1)),
                            }
                        }
                    }
                }
                "json" => {
                    // serde_json writes no NaN or infinity: a value that is not finite would be
                    // `null` where the schema has a number, or fail to write at all.
                    let bytes = std::fs::read(&path).map_err(|e| format!("{name}: {e}"))?;
                    let value: serde_json::Value = serde_json::from_slice(&bytes)
                        .map_err(|e| format!("{name}: not JSON: {e}"))?;
                    values += count_numbers(&value);
                }
                _ => {}
            }
        }
    }
    Ok(values)
}

fn count_numbers(v: &serde_json::Value) -> usize {
    match v {
        serde_json::Value::Number(_) => 1,
        serde_json::Value::Array(a) => a.iter().map(count_numbers).sum(),
        serde_json::Value::Object(o) => o.values().map(count_numbers).sum(),
        _ => 0,
    }
}

/// The invariants of a scene that runs, read back from its outputs.
fn check_run(expect: &ExpectSection, out: &Path, end_time_s: f64) -> Result<String, String> {
    let max_speed = expect
        .max_speed_m_s
        .expect("validation: runs has max_speed_m_s");
    let values = all_outputs_finite(out)?;
    let file = "dem_timeseries.csv";
    let (h, rows) = read_csv(&out.join(file));
    let [t, n, mass, inserted, exited, exited_inlet, ke] = [
        "time_s",
        "particles_in_domain",
        "mass_in_model_kg",
        "inserted",
        "exited",
        "exited_inlet",
        "kinetic_energy_j",
    ]
    .map(|c| column(&h, c, file));
    let (t, n, mass, inserted, exited, exited_inlet, ke) =
        (t?, n?, mass?, inserted?, exited?, exited_inlet?, ke?);
    let last = rows.last().ok_or(format!("{file}: no rows"))?;
    if (last[t] - end_time_s).abs() > 1e-9 * end_time_s {
        return Err(format!(
            "{file}: ends at t = {} s, not {end_time_s} s",
            last[t]
        ));
    }
    let mut worst_ke = 0.0f64;
    for r in &rows {
        if r[inserted] != r[n] + r[exited] + r[exited_inlet] {
            return Err(format!(
                "{file}: t = {}: inserted {} != in the model {} + exited {} + exited upstream {}",
                r[t], r[inserted], r[n], r[exited], r[exited_inlet]
            ));
        }
        let bound = 0.5 * r[mass] * max_speed * max_speed;
        if r[ke] > bound {
            return Err(format!(
                "{file}: t = {}: kinetic energy {:e} J above {bound:e} J (expect.max_speed_m_s = {max_speed})",
                r[t], r[ke]
            ));
        }
        if bound > 0.0 {
            worst_ke = worst_ke.max(r[ke] / bound);
        }
    }
    let mut fastest = 0.0f64;
    for name in ["particles.csv", "particles_final.csv"] {
        let path = out.join(name);
        if !path.exists() {
            continue;
        }
        for r in read_particles(&path) {
            let speed = r.velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
            fastest = fastest.max(speed);
            if speed > max_speed {
                return Err(format!(
                    "{name}: t = {}: particle {} at {speed:e} m/s, above expect.max_speed_m_s = {max_speed}",
                    r.time_s, r.id
                ));
            }
        }
    }
    let mut worst = 0.0f64;
    let fluid = out.join("fluid_timeseries.csv");
    if fluid.exists() {
        let file = "fluid_timeseries.csv";
        let (fh, frows) = read_csv(&fluid);
        let imbalance = column(&fh, "momentum_imbalance", file)?;
        for r in &frows {
            worst = worst.max(r[imbalance]);
            if r[imbalance] > MOMENTUM_BALANCE {
                return Err(format!(
                    "{file}: t = {}: momentum imbalance {:e} above {MOMENTUM_BALANCE:e}",
                    r[0], r[imbalance]
                ));
            }
        }
        // The DEM's record of the momentum it took is what the fluid balanced (every output
        // row of the DEM is a coupling step of the fluid's series).
        let dz = column(&h, "momentum_from_fluid_z_n_s", "dem_timeseries.csv")?;
        let fz = column(&fh, "momentum_to_particles_z_n_s", file)?;
        for d in rows.iter().skip(1) {
            let Some(f) = frows.iter().find(|f| f[0] == d[t]) else {
                continue;
            };
            if (f[fz] - d[dz]).abs() > 1e-12 * d[dz].abs() {
                return Err(format!(
                    "t = {}: the fluid balanced {:e} N s along z, the DEM took {:e}",
                    d[t], f[fz], d[dz]
                ));
            }
        }
    }
    Ok(format!(
        "{} particles at the end ({} inserted, {} out, {} out upstream), fastest {fastest:.3e} m/s, kinetic energy at most {:.1e} of its bound, worst momentum imbalance {worst:.1e}, {values} finite values",
        last[n], last[inserted], last[exited], last[exited_inlet], worst_ke
    ))
}

/// Runs one scene and checks its declared outcome; `Ok` holds a line of what was measured.
fn check_scene(path: &Path, k: usize, tmp: &Path) -> Result<String, String> {
    // A scene expected to be refused does not load: its `[expect]` is read from its own file.
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let table: toml::Table = text.parse().map_err(|e| format!("not TOML: {e}"))?;
    let expect: ExpectSection = table
        .get("expect")
        .ok_or("has no [expect] table (every scene of cases/extremes/ declares its outcome)")?
        .clone()
        .try_into()
        .map_err(|e| format!("[expect]: {e}"))?;
    let end_time_s = match (Scene::load(path), expect.outcome) {
        (Ok(scene), Outcome::Refused) => {
            return Err(format!(
                "expected to be refused, but the scene loads (run.end_time_s = {})",
                scene.run.end_time_s
            ))
        }
        (Ok(scene), _) => {
            if scene.expect.as_ref() != Some(&expect) {
                return Err("its [expect] is not the loaded scene's".into());
            }
            expect.end_time_s.unwrap_or(scene.run.end_time_s)
        }
        (Err(_), Outcome::Refused) => expect.end_time_s.unwrap_or(1e-3),
        (Err(e), _) => return Err(format!("does not load: {e}")),
    };
    let run_id = format!("extremes{k}-{}", std::process::id());
    let out = tmp.join(format!("run{k}"));
    let duration = end_time_s.to_string();
    let started = std::time::Instant::now();
    let o = run_case(&[
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--run-id",
        &run_id,
        "--duration",
        &duration,
        "--log-progress-every",
        "0",
        // An engine that stops at its start leaves its peer waiting for the handshake: stop
        // it after 2 s rather than the default 10 (the suite checks what is left behind).
        "--grace",
        "2",
    ]);
    let wall = started.elapsed().as_secs_f64();
    let err = stderr(&o);
    let leftovers = shm_leftovers(&run_id);
    if !leftovers.is_empty() {
        return Err(format!("left in shared memory: {leftovers:?}"));
    }
    let last_line = |e: &str| e.trim().lines().last().unwrap_or("").to_owned();
    let measured = match expect.outcome {
        Outcome::Runs => {
            if !o.status.success() {
                return Err(format!(
                    "expected to run, exited {:?}: {}",
                    o.status.code(),
                    last_line(&err)
                ));
            }
            check_run(&expect, &out, end_time_s)?
        }
        Outcome::Refused | Outcome::Stops => {
            let message = expect.message.as_deref().expect("validation");
            let refused = expect.outcome == Outcome::Refused;
            if o.status.success() {
                return Err(format!("expected to end with {message:?}, but it ran"));
            }
            if refused != (o.status.code() == Some(2)) {
                return Err(format!(
                    "expected to be {}, exited {:?}: {}",
                    if refused {
                        "refused (exit 2)"
                    } else {
                        "stopped by an engine (exit 1)"
                    },
                    o.status.code(),
                    last_line(&err)
                ));
            }
            if !err.contains(message) {
                return Err(format!("expected the message {message:?}, got: {err}"));
            }
            if refused && out.join("dem_timeseries.csv").exists() {
                return Err("refused, but an engine wrote its outputs".into());
            }
            format!("exit {:?}: {}", o.status.code(), last_line(&err))
        }
    };
    Ok(format!("{measured} ({wall:.1} s)"))
}

/// The scene files of `cases/extremes/`, in name order.
fn extreme_scenes() -> Vec<PathBuf> {
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(case("extremes"))
        .expect("cases/extremes/")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    scenes.sort();
    scenes
}

/// Every scene of `cases/extremes/` ends as it declares (the module comment says what is
/// checked). All scenes are run, and every one that does not is named in the failure.
#[test]
fn every_extreme_scene_ends_as_it_declares() {
    let scenes = extreme_scenes();
    assert!(
        scenes.len() >= 14,
        "{} scenes in cases/extremes/",
        scenes.len()
    );
    bin("cfddem-run");
    let tmp = tempfile::tempdir().unwrap();
    let next = Mutex::new(0usize);
    let results = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| loop {
                let k = {
                    let mut n = next.lock().unwrap();
                    *n += 1;
                    *n - 1
                };
                let Some(path) = scenes.get(k) else { break };
                let result = check_scene(path, k, tmp.path());
                let name = path.file_name().unwrap().to_string_lossy().into_owned();
                results.lock().unwrap().push((name, result));
            });
        }
    });
    let mut results = results.into_inner().unwrap();
    results.sort();
    let mut failed = Vec::new();
    for (name, result) in &results {
        match result {
            Ok(line) => println!("{name}: {line}"),
            Err(e) => {
                println!("{name}: FAILED: {e}");
                failed.push(format!("{name}: {e}"));
            }
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}
