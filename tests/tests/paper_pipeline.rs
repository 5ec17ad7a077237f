//! The paper's eight cases end to end, on a very short duration: scripts/reproduce-paper runs
//! the cases through the runner and writes the report, and the report agrees with the time
//! series it was made from.

use cfddem_tests::*;
use std::path::Path;
use std::process::Command;

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Cases 1 and 8 for 2 ms (200 coupling steps each): summary.json is the last row of the time
/// series, the figures are PNGs, REPORT.md names every finding and says the run is short.
#[test]
fn reproduce_paper_writes_summaries_figures_and_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    bin("paper-report");
    let o = Command::new(root().join("scripts/reproduce-paper"))
        .args(["--duration", "0.002", "--cases", "1,8", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));

    for n in [1, 8] {
        let case = out.join(format!("case{n}"));
        let ts = case.join("dem_timeseries.csv");
        let s = json(&case.join("summary.json"));
        let run = json(&case.join("run.json"));
        assert_eq!(run["exit_status"], "finished", "case {n}");
        assert_eq!(s["case"], n);
        for (key, column) in [
            ("final_mass_in_model_kg", "mass_in_model_kg"),
            ("final_particles_in_domain", "particles_in_domain"),
            ("inserted", "inserted"),
            ("exited", "exited"),
            ("exited_inlet", "exited_inlet"),
            ("agglomerates", "agglomerates"),
            ("largest_agglomerate", "largest_agglomerate"),
            ("deposited_on_cylinders", "deposited"),
            ("simulated_duration_s", "time_s"),
            ("final_mass_in_pack_kg", "mass_in_pack_kg"),
            ("immobile", "immobile"),
        ] {
            assert_eq!(
                s[key].as_f64(),
                Some(last_csv_value(&ts, column)),
                "case {n}: summary {key} vs the last row's {column}"
            );
        }
        // The throat measure of particles_final.csv is the last row's.
        let throats = &s["clogging"]["throats"];
        assert_eq!(throats["throats"], 26, "case {n}");
        assert_eq!(
            throats["blocked"].as_f64(),
            Some(last_csv_value(&ts, "throats_blocked"))
        );
        assert_eq!(
            throats["largest_occupancy"].as_f64(),
            Some(last_csv_value(&ts, "throat_occupancy_max"))
        );
        // Nothing reaches the outlet within 2 ms: C/C0 0 in every row and in the summary.
        assert_eq!(last_csv_value(&ts, "effluent_c_over_c0"), 0.0);
        assert_eq!(s["effluent_c_over_c0"].as_f64(), Some(0.0));
        assert_eq!(s["simulated_duration_s"].as_f64(), Some(0.002));
        assert!(
            s["final_mass_in_model_kg"].as_f64().unwrap() > 0.0,
            "case {n}: particles were inserted"
        );
        assert_eq!(s["wall_time_s"], run["wall_time_s"]);
        // Gravity along the periodic z: the particles sink, no faster than the Stokes velocity
        // (10 %; at 2 ms one of the two was inserted at the last step and has not started),
        // through fluid whose entry-zone mean stays below 1 % of it.
        let vt = stokes_terminal_velocity(20e-6, 2600.0, 998.2, 1e-3, 9.80665);
        let vz = s["particles_mean_vz_final_m_s"].as_f64().unwrap();
        assert!(
            vz < -0.25 * vt && -vz < 1.1 * vt,
            "case {n}: mean v_z {vz:e} vs {vt:e}"
        );
        let along = s["fluid_along_g_entry_mean_m_s"].as_f64().unwrap();
        assert!(along < 0.01 * vt, "case {n}: fluid along g {along:e}");
        // 2 ms cannot show an equilibrium, and the hold-up cannot exceed what was inserted.
        assert_eq!(s["equilibrium_reached"], false);
        assert_eq!(s["clogged"], false);
        for key in ["equilibrium_criterion", "clogging_criterion"] {
            assert!(
                s[key].as_str().is_some_and(|c| !c.is_empty()),
                "case {n}: {key}"
            );
        }
        // The final particles file has one row per particle in the domain.
        let (_, rows) = read_csv(&case.join("particles_final.csv"));
        assert_eq!(
            rows.len() as f64,
            last_csv_value(&ts, "particles_in_domain")
        );
        assert!(case.join("particles.pvd").exists() && case.join("fluid_timeseries.csv").exists());
        let (w, h) = png_size(&case.join("distribution.png")).unwrap();
        // The picture keeps the domain's 3.74 x 1.2 mm aspect (plus axes and title).
        assert!(w > 2 * h && h > 300, "case {n}: {w} x {h}");
    }
    for figure in ["mass_charge.png", "mass_sed.png"] {
        png_size(&out.join(figure)).unwrap();
    }
    assert!(
        !out.join("mass_velocity.png").exists(),
        "no case of the velocity series ran"
    );

    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    for finding in [
        "Case 1: clogging at the entrance; most mass retained",
        "Case 2: no clog, agglomerates; equilibrium after ~0.6 s",
        "Case 3: fewer, smaller agglomerates than case 2; least mass of cases 1-3",
        "Case 5: earlier equilibrium, lower mass than case 4",
        "Case 6: earliest equilibrium, lowest mass of cases 4-6; a few agglomerates",
        "Case 8: more mass in the model than case 7, more uniform, fewer agglomerates",
    ] {
        assert!(
            report.contains(&format!("### {finding}")),
            "REPORT.md lacks '{finding}'"
        );
    }
    assert!(report.contains("shorter than the paper's 1 s"), "{report}");
    assert!(report.contains("30-168 h"), "{report}");
    assert!(report.contains("case 2, 3 not run"), "{report}");

    // --resume keeps the cases that finished with the same duration, untouched, and runs the
    // one that is missing; --replicates adds the seed replicates of cases 1 and 6 (seeds 4,
    // 2 and 3 of case 1; seeds 2 and 3 of case 6, whose pair is case 7), which the report
    // names and takes their spreads from.
    let run_json = std::fs::read(out.join("case1/run.json")).unwrap();
    let o = Command::new(root().join("scripts/reproduce-paper"))
        .args([
            "--duration",
            "0.002",
            "--cases",
            "1,6",
            "--resume",
            "--replicates",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("case1 already finished"),
        "{}",
        stderr(&o)
    );
    assert!(
        !stderr(&o).contains("case6 already finished"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(out.join("case1/run.json")).unwrap(), run_json);
    assert_eq!(json(&out.join("case6/run.json"))["exit_status"], "finished");
    let replicate = out.join("case1-seed4");
    assert_eq!(json(&replicate.join("run.json"))["exit_status"], "finished");
    assert_eq!(json(&replicate.join("summary.json"))["case"], 401);
    for other in ["case1-seed2", "case1-seed3", "case6-seed2", "case6-seed3"] {
        assert_eq!(
            json(&out.join(other).join("run.json"))["exit_status"],
            "finished"
        );
    }
    assert!(!out.join("case6-seed4").exists());
    // Another seed, other insertion points.
    let positions = |dir: &Path| read_csv(&dir.join("particles_final.csv")).1;
    assert_ne!(positions(&replicate), positions(&out.join("case1")));
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    assert!(report.contains("| 1 (seed 4) |"), "{report}");
    assert!(report.contains("| case 1, seeds 1/4/2/3 |"), "{report}");
    assert!(report.contains("| 6 (seed 3) |"), "{report}");
}

/// Off a terminal the runner logs its progress as plain lines (CI logs), the last at the end
/// of the run, and leaves run.json.
#[test]
fn the_runner_logs_progress_lines_off_a_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_case(&[
        case("validation/settling-particles.toml").to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
        "--duration",
        "0.02",
        "--log-progress-every",
        "0.2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let line = err
        .lines()
        .rfind(|l| l.starts_with("run-case: settling-particles: t = "))
        .unwrap_or_else(|| panic!("no progress line in:\n{err}"));
    // The last one is the run's end, logged whatever the interval.
    assert!(
        line.contains("t = 0.0200 of 0.02 s (100.0 %)")
            && line.contains("coupling steps/s")
            && line.contains("left")
            && line.contains("8 particles in domain"),
        "{line}"
    );
    assert!(!err.contains('\r'), "no terminal redraws in a log");
    let run = json(&dir.path().join("run.json"));
    assert_eq!(run["exit_status"], "finished");
    assert_eq!(run["exit_code"], 0);
    assert_eq!(run["duration_s"].as_f64(), Some(0.02));
    assert!(run["wall_time_s"].as_f64().unwrap() > 0.0);
    // Both engines' step loops: every coupling step counted (0.02 s of 1e-5 s steps), their
    // own work and their waits adding up to the loop, and the overhead within the loop.
    let timing = &run["timing"];
    for side in ["fluid", "dem"] {
        let t = &timing[side];
        assert_eq!(t["steps"].as_u64(), Some(2000), "{side}: {timing}");
        let (busy, waiting, whole) = (
            t["busy_s"].as_f64().unwrap(),
            t["waiting_s"].as_f64().unwrap(),
            t["loop_s"].as_f64().unwrap(),
        );
        assert!(busy > 0.0 && waiting > 0.0, "{side}: {timing}");
        assert!(
            (busy + waiting - whole).abs() <= 1e-6 * whole,
            "{side}: {timing}"
        );
    }
    let overhead = timing["coupling_overhead_fraction"].as_f64().unwrap();
    assert!((0.0..1.0).contains(&overhead), "{timing}");
    assert!(err.contains("coupling overhead"), "{err}");
}

/// A case stopped after its first checkpoint continues from it under `--resume`: case 6 for
/// 0.051 s (the paper cases checkpoint every 0.05 s), its run.json taken away as if the run had
/// been killed, then resumed; the time series ends the same as an uninterrupted run's.
#[test]
fn reproduce_paper_resume_continues_a_case_from_its_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, cut) = (dir.path().join("whole"), dir.path().join("cut"));
    let reproduce = |out: &Path, resume: bool| {
        let mut c = Command::new(root().join("scripts/reproduce-paper"));
        c.args(["--duration", "0.051", "--cases", "6", "--out"])
            .arg(out);
        if resume {
            c.arg("--resume");
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    reproduce(&whole, false);
    reproduce(&cut, false);
    let case = cut.join("case6");
    assert!(case.join("checkpoint/dem.0000005000.ckpt").exists());
    std::fs::remove_file(case.join("run.json")).unwrap();
    let err = reproduce(&cut, true);
    assert!(err.contains("case6 continues from its checkpoint"), "{err}");
    let run = json(&case.join("run.json"));
    assert_eq!(run["exit_status"], "finished", "{run}");
    assert_eq!(run["resumed_from_step"], 5000, "{run}");
    for name in [
        "dem_timeseries.csv",
        "fluid_timeseries.csv",
        "particles_final.csv",
    ] {
        assert!(
            std::fs::read(whole.join("case6").join(name)).unwrap()
                == std::fs::read(case.join(name)).unwrap(),
            "{name} differs after the resume"
        );
    }
}

/// The runner's help names the command users type, `scripts/run-case`, not the binary behind it.
#[test]
fn the_runner_help_names_the_script_users_call() {
    let o = run_case(&["--help"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(
        help.contains("Usage: scripts/run-case [OPTIONS] <CASE>"),
        "{help}"
    );
    assert!(!help.contains("Usage: cfddem-run"), "{help}");
}
