//! What the runner leaves in a run's folder beside the engines' files: the summary it prints
//! and puts into run.json, its figures, and the rule that a fresh run takes an empty folder
//! only (`--force` empties an earlier run's).

use cfddem_tests::*;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The value the runner printed on the summary line that starts with `name`.
fn printed(err: &str, name: &str) -> String {
    let prefix = format!("run-case:   {name} ");
    let line = err
        .lines()
        .find(|l| l.starts_with(&prefix))
        .unwrap_or_else(|| panic!("no summary line '{name}' in:\n{err}"));
    line[prefix.len()..].trim().to_owned()
}

/// `a` within a few ulps of `b`: serde_json reads floats to within an ulp or so (without its
/// float_roundtrip feature), so a number read back from run.json is compared this way.
fn close(a: Option<f64>, b: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() <= 1e-15 * b.abs())
}

fn column(header: &[String], rows: &[Vec<f64>], name: &str) -> Vec<f64> {
    let k = header.iter().position(|h| h == name).expect(name);
    rows.iter().map(|r| r[k]).collect::<Vec<f64>>()
}

/// Issue "a newcomer's first hour" item 9: 5 ms of the two-way scene (insertion, an outlet, a
/// cylinder), in which particles leave through the outlet. The printed and recorded numbers
/// are checked against what the engines wrote, counted another way where there is one: the
/// exits as the particles of particles.csv missing from particles_final.csv, the mass from
/// the final particles' radii, C/C0 from the cumulative exits.
#[test]
fn a_finished_run_prints_its_numbers_and_draws_mass_and_breakthrough() {
    let dir = tempfile::tempdir().unwrap();
    let scene = two_way_long_scene(dir.path());
    let out = dir.path().join("run");
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--duration",
        "5e-3",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let run = json(&out.join("run.json"));
    let s = &run["summary"];

    // Exits: every particle seen in particles.csv and gone at the end left through the outlet
    // (downstream of the cylinder) or the inlet face.
    let rows = read_particles(&out.join("particles.csv"));
    let (fheader, final_rows) = read_csv(&out.join("particles_final.csv"));
    let at_end: BTreeSet<u64> = column(&fheader, &final_rows, "id")
        .iter()
        .map(|&id| id as u64)
        .collect();
    let mut last_x = BTreeMap::new();
    for r in &rows {
        last_x.insert(r.id, r.position[0]);
    }
    let gone: Vec<f64> = last_x
        .iter()
        .filter(|(id, _)| !at_end.contains(id))
        .map(|(_, &x)| x)
        .collect();
    let through_outlet = gone.iter().filter(|&&x| x > 0.1e-3).count() as u64;
    assert!(through_outlet >= 2, "the test needs exits: {gone:?}");
    assert_eq!(s["exited_outlet"].as_u64(), Some(through_outlet), "{s}");
    assert_eq!(
        printed(&err, "exited through the outlet"),
        through_outlet.to_string()
    );
    assert_eq!(s["particles_in_domain"].as_u64(), Some(at_end.len() as u64));
    assert_eq!(
        printed(&err, "particles in the domain"),
        at_end.len().to_string()
    );

    // Mass in model: the final particles' masses, and the last row's, printed to the bit.
    let radius = column(&fheader, &final_rows, "radius_m");
    let mass: f64 = radius
        .iter()
        .map(|r| 2600.0 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
        .sum();
    let ts = out.join("dem_timeseries.csv");
    let last_mass = last_csv_value(&ts, "mass_in_model_kg");
    assert!(
        (last_mass - mass).abs() <= 1e-12 * mass,
        "{last_mass} vs {mass}"
    );
    assert!(close(s["mass_in_model_kg"].as_f64(), last_mass), "{s}");
    // Printed to 4 digits.
    let shown: f64 = printed(&err, "mass in model (kg)").parse().unwrap();
    assert!(
        (shown - last_mass).abs() <= 5e-4 * last_mass,
        "{shown} vs {last_mass}"
    );
    for (key, column) in [
        ("inserted", "inserted"),
        ("deposited_on_cylinders", "deposited"),
        ("agglomerates", "agglomerates"),
        ("largest_agglomerate", "largest_agglomerate"),
        ("simulated_s", "time_s"),
    ] {
        assert!(
            close(s[key].as_f64(), last_csv_value(&ts, column)),
            "{key}: {s}"
        );
    }
    assert!(close(s["simulated_s"].as_f64(), 5e-3), "{s}");
    // The scene has no inlet_x_m: no inlet count.
    assert!(s["exited_inlet"].is_null(), "{s}");

    // C/C0: the peak of the outflow per interval over the injection rate (2e4/s), and the
    // column dem-solver writes.
    let (header, ts_rows) = read_csv(&ts);
    let (t, exited) = (
        column(&header, &ts_rows, "time_s"),
        column(&header, &ts_rows, "exited"),
    );
    let peak = (1..t.len())
        .map(|k| (exited[k] - exited[k - 1]) / (t[k] - t[k - 1]) / 2e4)
        .fold(0.0, f64::max);
    let column_peak = column(&header, &ts_rows, "effluent_c_over_c0")
        .into_iter()
        .fold(0.0, f64::max);
    let recorded = s["breakthrough_peak_c_over_c0"].as_f64().unwrap();
    assert!(peak > 0.0);
    assert!(
        (recorded - peak).abs() <= 1e-12 * peak,
        "{recorded} vs {peak}"
    );
    assert!((column_peak - peak).abs() <= 1e-12 * peak);

    // The worst momentum balance is the largest of the fluid's rows.
    let (fluid_header, fluid_rows) = read_csv(&out.join("fluid_timeseries.csv"));
    let worst = column(&fluid_header, &fluid_rows, "momentum_imbalance")
        .into_iter()
        .fold(0.0, f64::max);
    assert!(close(s["worst_momentum_imbalance"].as_f64(), worst), "{s}");
    assert_eq!(s["wall_time_s"], run["wall_time_s"]);

    for name in ["mass_in_model.png", "breakthrough.png"] {
        let (w, h) = decoded_png_size(&out.join(name)).unwrap();
        assert!(w >= 600 && h >= 400, "{name}: {w} x {h}");
        assert!(err.contains(&out.join(name).display().to_string()), "{err}");
    }
    assert_eq!(
        run["figures"],
        serde_json::json!(["mass_in_model.png", "breakthrough.png"])
    );
}

/// A scene without insertion and outlet gets its summary, without their numbers, and no
/// figure.
#[test]
fn a_run_without_insertion_or_outlet_gets_no_empty_figure() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_case(&[
        case("validation/settling-particles.toml").to_str().unwrap(),
        "--duration",
        "2e-3",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let s = json(&dir.path().join("run.json"))["summary"].clone();
    assert_eq!(s["particles_in_domain"].as_u64(), Some(8), "{s}");
    for key in ["inserted", "exited_outlet", "breakthrough_peak_c_over_c0"] {
        assert!(s[key].is_null(), "{key}: {s}");
    }
    assert!(!err.contains("exited through the outlet"), "{err}");
    assert_eq!(printed(&err, "particles in the domain"), "8");
    for name in ["mass_in_model.png", "breakthrough.png"] {
        assert!(!dir.path().join(name).exists(), "{name}");
    }
}

/// Every file and folder under `dir` with its bytes (folders: none).
fn tree(dir: &Path) -> BTreeMap<PathBuf, Option<Vec<u8>>> {
    let mut found = BTreeMap::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            found.insert(path.clone(), None);
            found.extend(tree(&path));
        } else {
            found.insert(path.clone(), Some(std::fs::read(&path).unwrap()));
        }
    }
    found
}

fn settling_into(out: &Path, extra: &[&str]) -> std::process::Output {
    let case = case("validation/settling-particles.toml");
    let mut args = vec![
        case.to_str().unwrap(),
        "--duration",
        "2e-3",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    run_case(&args)
}

/// Issue "a newcomer's first hour" item 10: a rerun into a folder that holds something is
/// refused (exit 2, one line naming the folder and both ways out) and the folder is left as it
/// was; --force empties an earlier run's folder, its stale snapshot included, and only such a
/// folder.
#[test]
fn a_non_empty_output_folder_is_refused_unchanged_and_force_replaces_a_runs_folder() {
    let dir = tempfile::tempdir().unwrap();
    let notes = dir.path().join("notes");
    std::fs::create_dir(&notes).unwrap();
    std::fs::write(notes.join("todo.txt"), "keep me").unwrap();
    let before = tree(&notes);
    let o = settling_into(&notes, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with(&format!(
            "run-case: error: {}: the output folder is not empty",
            notes.display()
        )) && err.contains("--force")
            && err.contains("--out"),
        "{err}"
    );
    assert_eq!(tree(&notes), before);
    // Not a run's folder: --force does not empty it either.
    let o = settling_into(&notes, &["--force"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("only a folder a run wrote"),
        "{}",
        stderr(&o)
    );
    assert_eq!(tree(&notes), before);

    // An earlier run's folder, with a snapshot beyond this run's end left by a longer one.
    let out = dir.path().join("run");
    let o = settling_into(&out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stale = out.join("particles/particles_000099.vtp");
    std::fs::copy(out.join("particles/particles_000000.vtp"), &stale).unwrap();
    let before = tree(&out);
    let o = settling_into(&out, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("the output folder is not empty"));
    assert_eq!(tree(&out), before, "a refused run changed the folder");

    let o = settling_into(&out, &["--force"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("--force: removed the"), "{err}");
    assert!(!stale.exists(), "the stale snapshot is still there");
    assert!(out.join("particles/particles_000000.vtp").exists());
    let pvd = std::fs::read_to_string(out.join("particles.pvd")).unwrap();
    assert!(!pvd.contains("particles_000099"), "{pvd}");
    assert_eq!(json(&out.join("run.json"))["exit_status"], "finished");
}
