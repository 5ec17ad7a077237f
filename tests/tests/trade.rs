//! The trade study (`trade-study`, tools/src/trade.rs) on the settling validation: every point
//! runs through the runner, and its errors are measured against the analytic answer the sweep
//! file gives (cases/trade/settling.toml derives it).

use cfddem_tests::{bin, case, decoded_png_size, stderr};
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

/// The rows of `trade.csv` as maps from column to text (quotes removed; the settling sweep's
/// labels hold no comma).
fn rows(path: &Path) -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            header
                .iter()
                .zip(l.split(','))
                .map(|(h, v)| (h.to_string(), v.trim_matches('"').to_owned()))
                .collect()
        })
        .collect()
}

fn num(row: &HashMap<String, String>, column: &str) -> f64 {
    row[column]
        .parse()
        .unwrap_or_else(|_| panic!("{column} = {:?} in {row:?}", row[column]))
}

fn study(sweep: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(bin("trade-study"))
        .arg(sweep)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("trade-study starts")
}

#[test]
fn the_settling_study_measures_each_knob_against_the_analytic_answer() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("settling");
    let o = study(&case("trade/settling.toml"), &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = rows(&out.join("trade.csv"));
    // 4 DEM steps, 3 coupling intervals, 3 drag updates.
    assert_eq!(rows.len(), 10, "{rows:?}");
    for r in &rows {
        assert_eq!(r["status"], "finished", "{r:?}");
        // After 17 relaxation times the velocity is v_t to 3e-8 whatever the step: the
        // velocity-Verlet scheme holds the terminal velocity exactly.
        assert!(num(r, "mean_vz_error") < 1e-6, "{r:?}");
        assert!(
            num(r, "wall_time_s") > 0.0 && num(r, "engine_cpu_s") > 0.0,
            "{r:?}"
        );
    }
    let of = |knob: &str| -> Vec<f64> {
        rows.iter()
            .filter(|r| r["knob"] == knob)
            .map(|r| num(r, "mean_dz_error"))
            .collect()
    };
    // The distance fallen is first-order in the DEM step (the velocity lags by about half a
    // step over the relaxation): from 2e-8 to 1e-5 s the error grows with the step, and the
    // paper's 1e-7 s (dt / tau = 1.7e-3) stays within 1e-4.
    let dem = of("DEM step");
    assert!(dem.windows(2).all(|w| w[0] < w[1]), "{dem:?}");
    assert!(dem[1] < 1e-4, "{dem:?}");
    // The exponential update solves the Stokes relaxation exactly over each half kick (only
    // round-off and the output's digits are left); a drag held over the 1e-5 s interval
    // (0.17 tau) lags the particle's acceleration: off by more than with the drag re-evaluated
    // every DEM step.
    let drag = of("drag update");
    assert!(drag[1] < 1e-2 * drag[0], "{drag:?}");
    assert!(drag[2] > 10.0 * drag[0], "{drag:?}");
    let md = std::fs::read_to_string(out.join("trade.md")).unwrap();
    assert_eq!(
        md.matches("Cheapest within every tolerance").count(),
        3,
        "{md}"
    );
    let (w, h) = decoded_png_size(&out.join("trade.png")).unwrap();
    assert!(w >= 800 && h >= 500, "{w}x{h}");

    // --resume keeps every finished point: nothing runs again.
    let logs = |out: &Path| -> Vec<std::time::SystemTime> {
        let mut t: Vec<_> = std::fs::read_dir(out.join("points"))
            .unwrap()
            .filter_map(|e| std::fs::metadata(e.ok()?.path().join("run.log")).ok())
            .map(|m| m.modified().unwrap())
            .collect();
        t.sort();
        t
    };
    let before = logs(&out);
    assert_eq!(before.len(), 8, "10 points, 8 distinct scenes");
    let o = study(&case("trade/settling.toml"), &out, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(logs(&out), before, "{}", stderr(&o));
}

#[test]
fn a_bad_sweep_is_refused_naming_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let scene = case("validation/settling-particles.toml");
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(
            &p,
            format!("scene = {:?}\n{text}", scene.display().to_string()),
        )
        .unwrap();
        p
    };
    let cases = [
        (
            "reference.toml",
            "observables = [\"positions\"]\n[[knob]]\nname = \"drag\"\nkey = \"coupling.drag_update\"\nvalues = [\"substep\", \"interval\"]\nreference = 2\n",
            "`reference` = 2 but it has 2 values",
        ),
        (
            "observable.toml",
            "observables = [\"speed\"]\n[[knob]]\nname = \"drag\"\nkey = \"coupling.drag_update\"\nvalues = [\"substep\"]\n",
            "unknown variant `speed`",
        ),
        (
            "key.toml",
            "observables = [\"positions\"]\n[[knob]]\nname = \"step\"\nkey = \"coupling.dt_dem_s\"\nvalues = [-1.0]\n",
            "coupling.dt_dem_s",
        ),
    ];
    for (name, text, fragment) in cases {
        let o = study(&write(name, text), &dir.path().join("out"), &[]);
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        assert!(stderr(&o).contains(fragment), "{name}: {}", stderr(&o));
    }
}

#[test]
fn every_sweep_under_cases_trade_names_points_that_load() {
    let dir = tempfile::tempdir().unwrap();
    let sweeps: Vec<_> = std::fs::read_dir(case("trade"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    assert!(sweeps.len() >= 2, "{sweeps:?}");
    for sweep in sweeps {
        let out = dir.path().join(sweep.file_stem().unwrap());
        // --report-only writes every point's scene and loads it, running nothing.
        let o = study(&sweep, &out, &["--report-only"]);
        assert!(o.status.success(), "{}: {}", sweep.display(), stderr(&o));
        assert!(out.join("trade.md").is_file(), "{}", sweep.display());
    }
}
