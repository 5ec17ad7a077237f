//! `contact-history`: the bonds and agglomerates of runs, read back from their particle frames
//! under one rule for every engine (logic in `cfddem_tools::contacts`).

use cfddem_scene::Scene;
use cfddem_tools::bench::median;
use cfddem_tools::contacts::{self, in_closing_window, BondRule};
use cfddem_tools::paper::{RunRecord, Table};
use clap::Parser;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Read each run folder's `particles.csv` (the frames every `output.interval_s`) and follow its
/// particle pairs under two rules for when a bond ends: `overlap` (while the spheres overlap,
/// LIGGGHTS' `cohesion sjkr`) and `jkr-reach` (from the first overlap until the gap exceeds the
/// scene's JKR break-off |delta_c|, paper eqs. 3-4 as `dem-solver` keeps it). Prints, per
/// run, the engine's own agglomerate count and both rules' counts over the last --window-s,
/// the bonds formed and ended and how long the ended ones were seen, and writes the per-frame
/// counts to RUN/contact_history.csv.
///
/// The scene is the one `run.json` names (--scene to give it). Contacts that begin and end
/// between two frames (a bounce) are not seen. Exits 2 for unreadable folders or a scene whose
/// particles differ in size.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Run folders (what scripts/run-case writes).
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// The scene of every run, instead of the one each run.json names.
    #[arg(long, value_name = "FILE.toml")]
    scene: Option<PathBuf>,
    /// The closing window the agglomerates are averaged over, s of simulated time.
    #[arg(long, value_name = "S", default_value_t = 0.1)]
    window_s: f64,
    /// Do not write RUN/contact_history.csv.
    #[arg(long)]
    no_csv: bool,
}

fn ms(v: Option<f64>) -> String {
    v.map_or("-".into(), |s| format!("{:.0}", s * 1e3))
}

fn one(run: &Path, args: &Args) -> Result<String, String> {
    if !run.is_dir() {
        return Err(format!("{}: no such run folder", run.display()));
    }
    let scene_path = match &args.scene {
        Some(p) => p.clone(),
        None if !run.join("run.json").is_file() => {
            return Err(format!(
                "{}: no run.json to name the scene; give --scene FILE.toml",
                run.display()
            ))
        }
        None => RunRecord::read(run).and_then(|r| r.scene).ok_or_else(|| {
            format!(
                "{}: names no scene; give --scene FILE.toml",
                run.join("run.json").display()
            )
        })?,
    };
    let scene = Scene::load(&scene_path).map_err(|e| e.to_string())?;
    let (geometry, jkr) =
        contacts::scene_rules(&scene).map_err(|e| format!("{}: {e}", scene_path.display()))?;
    let frames = contacts::read_frames(&run.join("particles.csv")).map_err(|e| e.to_string())?;
    let rules = [BondRule::Overlap, jkr];
    let h = contacts::history(&frames, &geometry, &rules);
    if !args.no_csv {
        let path = run.join("contact_history.csv");
        std::fs::write(&path, h.csv())
            .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    }
    let own = Table::read(&run.join("dem_timeseries.csv"))
        .ok()
        .and_then(|t| {
            contacts::closing_mean(
                t.column("time_s")?,
                t.column("agglomerates")?,
                args.window_s,
            )
        });
    let times: Vec<f64> = h.rows.iter().map(|r| r.time_s).collect();
    let end = times.last().copied().unwrap_or(0.0);
    let mut row = format!(
        "| {} | {} | {} |",
        run.display(),
        frames.len(),
        own.map_or("-".into(), |v| format!("{v:.1}"))
    );
    for (k, t) in h.trackers.iter().enumerate() {
        let short = t.lifetimes_s.iter().filter(|&&l| l <= 0.0105).count();
        let agglomerates: Vec<f64> = h
            .rows
            .iter()
            .map(|r| r.counts[k].agglomerates as f64)
            .collect();
        let gaps: Vec<f64> = h
            .rows
            .iter()
            .filter(|r| in_closing_window(r.time_s, end, args.window_s) && r.counts[k].bonds > 0)
            .map(|r| r.counts[k].median_gap_m)
            .collect();
        row += &format!(
            " {} | {} | {} | {} ({} within 10 ms) | {} ms | {} |",
            contacts::closing_mean(&times, &agglomerates, args.window_s)
                .map_or("-".into(), |v| format!("{v:.1}")),
            median(&gaps).map_or("-".into(), |g| format!("{:.3}", -g * 1e6)),
            t.formed_total,
            t.lifetimes_s.len(),
            short,
            ms(median(&t.lifetimes_s)),
            t.open_bonds(),
        );
    }
    Ok(row)
}

fn main() -> ExitCode {
    let args = Args::parse();
    if !(args.window_s > 0.0) {
        eprintln!(
            "contact-history: --window-s {}: must be above 0",
            args.window_s
        );
        return ExitCode::from(2);
    }
    // Every run first: a bad folder prints one error and no half table.
    let mut rows = Vec::new();
    for run in &args.runs {
        match one(run, &args) {
            Ok(row) => rows.push(row),
            Err(e) => {
                eprintln!("contact-history: {e}");
                return ExitCode::from(2);
            }
        }
    }
    println!(
        "| run | frames | engine's agglomerates | overlap: agglomerates | overlap (um) | bonds formed | ended | median life | open at end | jkr-reach: agglomerates | overlap (um) | bonds formed | ended | median life | open at end |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for row in &rows {
        println!("{row}");
    }
    ExitCode::SUCCESS
}
