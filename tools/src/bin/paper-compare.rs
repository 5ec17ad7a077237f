//! `paper-compare`: two reproductions of the paper's cases side by side, e.g. the fast profile
//! against the paper's settings (logic and the rule in `cfddem_tools::compare`).

use cfddem_tools::compare::{self, CaseSet};
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// Compare a reproduction of the paper's cases (CANDIDATE, e.g. one run with `--profile fast`)
/// with another (REFERENCE, the paper's settings): every finding's verdict, and each case's mass
/// in model, particles deposited and agglomerates at the end against where one more run of the
/// reference with another insertion seed would lie 95 times in 100 (the prediction interval of
/// its replicates: cases 3/4 and 6/7, and each case with its seed replicates, caseN-seedS/),
/// plus the cost of both.
///
/// Each folder is what scripts/reproduce-paper writes (caseN/summary.json, run.json,
/// dem_timeseries.csv), or a copy made with --keep. Writes the markdown comparison (--out, or
/// stdout) and the mass-in-model figure (--figure). Exits 0 when every verdict is unchanged
/// and no more headline numbers are outside their tolerance than chance gives one time in
/// twenty or more (3 of 24), 1 when not (the comparison is still written), 2 for bad
/// arguments or unreadable folders.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// The reproduction compared against (e.g. results/paper-paper).
    reference: PathBuf,
    /// The reproduction compared (e.g. results/paper-fast).
    candidate: PathBuf,
    /// Write the comparison here instead of stdout.
    #[arg(long, value_name = "FILE.md")]
    out: Option<PathBuf>,
    /// Draw the mass in model of both, one panel per case, into this PNG.
    #[arg(long, value_name = "FILE.png")]
    figure: Option<PathBuf>,
    /// Also write a small copy of both reproductions into DIR/<folder name>/ (summaries,
    /// run times, time series downsampled to --every-s) that this command can be rerun on.
    #[arg(long, value_name = "DIR")]
    keep: Option<PathBuf>,
    /// Sampling interval of the kept time series, s of simulated time.
    #[arg(long, value_name = "S", default_value_t = 0.01)]
    every_s: f64,
}

fn run(args: &Args) -> Result<bool, String> {
    if !(args.every_s > 0.0) {
        return Err(format!("--every-s {}: must be above 0", args.every_s));
    }
    let reference = CaseSet::read(&args.reference).map_err(|e| e.to_string())?;
    let candidate = CaseSet::read(&args.candidate).map_err(|e| e.to_string())?;
    if reference.name() == candidate.name() && args.keep.is_some() {
        return Err(format!(
            "--keep: both folders are named '{}'; their copies would overwrite each other",
            reference.name()
        ));
    }
    let comparison = compare::compare(&reference, &candidate);
    let text = compare::markdown(&comparison);
    match &args.out {
        Some(path) => std::fs::write(path, &text)
            .map_err(|e| format!("{}: cannot write: {e}", path.display()))?,
        None => print!("{text}"),
    }
    if let Some(path) = &args.figure {
        compare::write_figure(path, &reference, &candidate).map_err(|e| e.to_string())?;
    }
    if let Some(dir) = &args.keep {
        for set in [&reference, &candidate] {
            compare::keep(set, &dir.join(set.name()), args.every_s).map_err(|e| e.to_string())?;
        }
    }
    let [wall, cpu] = comparison.speedups();
    eprintln!(
        "paper-compare: {} cases; verdicts unchanged: {}; headline numbers outside: {} of {} (within chance: {}); {} / {} = {} in wall time, {} in CPU time",
        comparison.costs.len(),
        comparison.verdicts_unchanged(),
        comparison.outside(),
        comparison.checks.len(),
        comparison.headline_within_chance(),
        reference.name(),
        candidate.name(),
        wall.map_or("-".to_owned(), |x| format!("{x:.2}x")),
        cpu.map_or("-".to_owned(), |x| format!("{x:.2}x")),
    );
    Ok(comparison.verdicts_unchanged() && comparison.headline_within_chance())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("paper-compare: error: {e}");
            ExitCode::from(2)
        }
    }
}
