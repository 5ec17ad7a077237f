//! `paper-report` (called by `scripts/reproduce-paper`): reads the case folders of a
//! reproduction of the paper's eight cases and writes `caseN/summary.json`,
//! `caseN/distribution.png`, the mass-in-model figures and `REPORT.md`
//! (logic in `dem_solver::paper`).

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// Report on the paper's eight cases: summary.json and a particle picture per case, the
/// mass-in-model figures of the charge, velocity and SED series, and REPORT.md with a verdict
/// on each of the paper's findings.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Folder holding case1/ ... case8/ and any seed replicates caseN-seedS/ (as written by
    /// scripts/reproduce-paper).
    #[arg(long, value_name = "DIR", default_value = "results/paper")]
    dir: PathBuf,
    /// Cases to report on, e.g. 1,2,3 (those without output are left out).
    #[arg(
        long,
        value_name = "LIST",
        value_delimiter = ',',
        default_value = "1,2,3,4,5,6,7,8"
    )]
    cases: Vec<u32>,
    /// Where caseN.toml is for a folder without run.json naming its scene.
    #[arg(long, value_name = "DIR", default_value = "cases/paper")]
    scenes: PathBuf,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match cfddem_tools::paper::write_report(&args.dir, &args.cases, &args.scenes) {
        Ok(summaries) if summaries.is_empty() => {
            eprintln!(
                "paper-report: error: no case output (caseN/dem_timeseries.csv) in {}",
                args.dir.display()
            );
            ExitCode::FAILURE
        }
        Ok(summaries) => {
            eprintln!(
                "paper-report: {} cases; report in {}",
                summaries.len(),
                args.dir.join("REPORT.md").display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("paper-report: error: {e}");
            ExitCode::FAILURE
        }
    }
}
