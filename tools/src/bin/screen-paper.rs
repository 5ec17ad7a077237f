//! `screen-paper` (called by `scripts/screen-paper`): the screening of the paper's unknowns
//! (`cfddem_tools::screen`, docs/PAPER.md).

use cfddem_tools::schedule::Scheduler;
use cfddem_tools::screen::{self, Screen};
use clap::Parser;
use std::num::NonZeroUsize;
use std::path::PathBuf;
use std::process::ExitCode;

/// Screen the paper's unknowns: which reading of what the study leaves open decides each of
/// its findings.
///
/// SCREEN is a TOML file (cases/screening/unknowns.toml is the study's) with a window
/// (`duration_s`) and variants: each names some of the paper's cases and the scene keys it
/// lays over them, physics keys included (`set = { "dem.coulomb.images" = "nearest" }`). The
/// first variant is the reference, the cases as they are, with their seed replicates. Every
/// case of every variant is written as its own scene (OUT/VARIANT/scenes/) and runs through
/// the runner (cfddem-run) into OUT/VARIANT/caseN/, two at a time; each variant gets the paper
/// report (OUT/VARIANT/REPORT.md), and OUT/SCREEN.md and OUT/screen.csv one table of all: the
/// headline numbers (mass in model, deposited, agglomerates, exits) per variant and case, which
/// moved from the reference by more than that case's own seed-to-seed spread in the same
/// window, and each finding's verdict.
///
/// Ctrl-C stops every running case and exits 130; --resume keeps the finished cases and
/// continues the checkpointed ones (a longer duration_s extends them). Exits 1 when a case
/// failed (the tables cover those that finished), 2 for bad input.
#[derive(Parser, Debug)]
#[command(version, about, long_about, bin_name = "scripts/screen-paper")]
struct Args {
    /// The screen file (TOML), e.g. cases/screening/unknowns.toml.
    screen: PathBuf,
    /// Output folder. Default: results/screening/<the screen file's name>.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Cases running at the same time.
    #[arg(long, value_name = "N", default_value = "2")]
    jobs: NonZeroUsize,
    /// Keep the cases that finished in OUT (same window), continue the checkpointed ones.
    #[arg(long)]
    resume: bool,
    /// Only write the reports and tables from the cases already in OUT.
    #[arg(long)]
    report_only: bool,
    /// Folder holding the paper's case1.toml ... case8.toml (and replicates/).
    /// cases/paper has the staggered grain lattice; cases/paper-hexagonal the hexagonal one, in
    /// which the measured tables of docs/ were taken.
    #[arg(long, value_name = "DIR", default_value = "cases/paper")]
    scenes: PathBuf,
    /// The runner command (program and arguments). Default: this build's cfddem-run.
    #[arg(long, value_name = "CMD", hide = true)]
    runner: Option<String>,
}

fn main() -> ExitCode {
    engine_kit::cli::init_logging();
    let args = Args::parse();
    match run(&args) {
        Ok(code) => code,
        Err(message) => {
            eprintln!("screen-paper: error: {message}");
            ExitCode::from(2)
        }
    }
}

fn run(args: &Args) -> Result<ExitCode, String> {
    let screen = Screen::read(&args.screen).map_err(|e| e.to_string())?;
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args.screen.file_stem().unwrap_or_default();
        PathBuf::from("results/screening").join(stem)
    });
    screen
        .write_scenes(&args.scenes, &out)
        .map_err(|e| e.to_string())?;
    let jobs = screen.jobs(&out);

    let mut failed = false;
    if !args.report_only {
        let scheduler = Scheduler::for_tool(
            "screen-paper",
            args.runner.as_deref(),
            args.jobs,
            args.resume,
        )?;
        eprintln!(
            "screen-paper: {} variants, {} runs of {} s, {} at a time, into {}",
            screen.variant.len(),
            jobs.len(),
            screen.duration_s,
            args.jobs,
            out.display()
        );
        let report = scheduler.run_interruptible(&jobs);
        if report.stopped {
            eprintln!(
                "screen-paper: interrupted; --resume continues in {}",
                out.display()
            );
            return Ok(ExitCode::from(130));
        }
        for (job, outcome) in jobs.iter().zip(&report.outcomes) {
            if !outcome.is_done() {
                failed = true;
                eprintln!(
                    "screen-paper: error: {} did not finish (see {}/run.log)",
                    job.name,
                    job.out.display()
                );
            }
        }
    }

    let summaries = screen.reports(&out).map_err(|e| e.to_string())?;
    if summaries[0].is_empty() {
        eprintln!(
            "screen-paper: error: the reference variant '{}' has no finished case in {}",
            screen.variant[0].name,
            out.display()
        );
        return Ok(ExitCode::FAILURE);
    }
    let write = |name: &str, text: String| {
        let path = out.join(name);
        std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))
    };
    write("SCREEN.md", screen::markdown(&screen, &summaries))?;
    write("screen.csv", screen::csv(&screen, &summaries))?;
    eprintln!(
        "screen-paper: SCREEN.md and screen.csv in {}",
        out.display()
    );
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}
