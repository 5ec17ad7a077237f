//! `reproduce-paper` (called by `scripts/reproduce-paper`): runs the paper's cases through the
//! runner, a few at a time (`cfddem_tools::schedule`), then writes the report
//! (`cfddem_tools::paper::write_report`).

use cfddem_tools::paper;
use cfddem_tools::schedule::{Job, Scheduler};
use clap::Parser;
use std::num::NonZeroUsize;
use std::path::PathBuf;
use std::process::ExitCode;

/// Reproduce the paper's eight cases end to end, then write the report.
///
/// Each case of cases/paper/ (the table in docs/PAPER.md) runs through the runner
/// (cfddem-run, as scripts/run-case) into OUT/caseN/, its log in OUT/caseN/run.log; then the
/// report writes OUT/caseN/summary.json, OUT/caseN/distribution.png, the mass-in-model
/// figures and OUT/REPORT.md (as target/release/paper-report).
///
/// Why 2 at a time: one coupled run keeps about one core busy, because the fluid and the DEM
/// engine take turns (each waits, blocked, while the other steps): case 6 for 0.01 s alone
/// took 5.3 s wall for 5.2 s user+sys. So on 2 cores two runs side by side should take little
/// more than one. Measured on the shared 2-core machine (load average 3-4 from other builds),
/// cases 1 and 8 for 0.01 s, the two runs' wall times from their run.log: one after the other
/// 46.6 s and 43.7 s, two at a time 43.8 s and 36.7 s in the two trials. Two at a time was
/// faster in both, and should approach 2x on an idle machine; more than 2 on 2 cores only
/// contends. Give --jobs 1 when the machine is busy with other work.
///
/// Each DEM engine then gets cores / jobs force-pass threads (RAYON_NUM_THREADS, unless set):
/// with two runs on two cores a second DEM thread only takes the core from the other run's
/// fluid (rayon's workers wake and spin every DEM step). With --jobs 1 the runner chooses: every
/// core, or one fewer in the parallel scheme (the `paper-parallel` profile), where the fluid
/// steps beside the DEM. The results are bitwise the same for any thread count
/// (dem-solver/tests/determinism.rs).
///
/// Progress: one line redrawn every second on a terminal (cases done, share of the work done,
/// time left, and each running case's share, simulated time and particles in the domain), a
/// plain line every 30 s otherwise. Ctrl-C stops every running case (each runner stops its
/// engines) and exits 130. Exits 1 when a case failed (the report still covers the cases that
/// finished), 2 for bad arguments.
#[derive(Parser, Debug)]
#[command(version, about, long_about, args_override_self = true)]
struct Args {
    /// Simulated duration of each case, seconds (the paper's is 1 s).
    #[arg(
        long,
        value_name = "S",
        default_value_t = 1.0,
        value_parser = positive_seconds,
        allow_negative_numbers = true
    )]
    duration: f64,
    /// Cases to run, e.g. 1,2,3 (the paper has 1-8).
    #[arg(
        long,
        value_name = "LIST",
        value_delimiter = ',',
        default_value = "1,2,3,4,5,6,7,8"
    )]
    cases: Vec<u32>,
    /// Cases running at the same time (see above for why 2).
    #[arg(long, value_name = "N", default_value = "2")]
    jobs: NonZeroUsize,
    /// Output folder: OUT/caseN/ per case, the figures and REPORT.md.
    #[arg(long, value_name = "DIR", default_value = "results/paper")]
    out: PathBuf,
    /// Continue in OUT: a case whose run.json says it finished (with the same --duration) is
    /// kept; one with a checkpoint before the end continues from it (the runner's --resume,
    /// bitwise the same result as an uninterrupted run), so a longer --duration extends the
    /// finished cases; the others start afresh.
    #[arg(long)]
    resume: bool,
    /// Also run the seed replicates of the cases that have them (cases 1, 2, 5 and 8 with
    /// insertion seed 4, cases 1, 2, 3, 5, 6 and 8 with seed 2, cases 1, 2 and 6 with seed 3;
    /// cases/paper/replicates/, into OUT/caseN-seedS/): the report and paper-compare then hold
    /// each of those cases to its own run-to-run spread instead of that of cases 3/4 or 6/7,
    /// which form no agglomerates (docs/TRADEOFFS.md); case 3's second seed joins cases 3 and
    /// 4. Thirteen more runs, a little longer than the eight cases.
    #[arg(long)]
    replicates: bool,
    /// Folder holding case1.toml ... case8.toml (and replicates/caseN-seedS.toml).
    /// cases/paper has the staggered grain lattice; cases/paper-hexagonal the hexagonal one, in
    /// which the measured tables of docs/ were taken.
    #[arg(long, value_name = "DIR", default_value = "cases/paper")]
    scenes: PathBuf,
    /// Run every case with a speed-for-accuracy profile laid over it: `paper`,
    /// `paper-parallel`, `fast`, `accurate` (cases/profiles/) or a profile file (the runner's
    /// --profile; docs/TRADEOFFS.md "Profiles"). Give it its own --out.
    #[arg(long, value_name = "NAME|FILE")]
    profile: Option<String>,
    /// The runner command (program and arguments). Default: this build's cfddem-run.
    #[arg(long, value_name = "CMD", hide = true)]
    runner: Option<String>,
}

fn positive_seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 => Ok(s),
        _ => Err(format!("want a positive number of seconds, got '{text}'")),
    }
}

fn main() -> ExitCode {
    engine_kit::cli::init_logging();
    let args = Args::parse();
    match run(&args) {
        Ok(code) => code,
        Err(message) => {
            eprintln!("reproduce-paper: error: {message}");
            ExitCode::from(2)
        }
    }
}

fn run(args: &Args) -> Result<ExitCode, String> {
    // The cases, then their seed replicates: each a number of cfddem_tools::paper.
    let numbers = match args.replicates {
        true => paper::with_seed_replicates(&args.cases),
        false => args.cases.clone(),
    };
    for &n in &numbers {
        let scene = paper::case_scene(&args.scenes, n);
        if !scene.is_file() {
            return Err(format!(
                "--cases: no case '{}' ({}; the paper has 1-8)",
                paper::case_label(n),
                scene.display()
            ));
        }
    }
    // A bad profile is refused here, before any case starts.
    let mut runner_args = Vec::new();
    if let Some(p) = &args.profile {
        for &n in &numbers {
            let scene = paper::case_scene(&args.scenes, n);
            cfddem_tools::profile::Profile::find(p, &scene)
                .and_then(|profile| profile.apply(&scene))
                .map_err(|e| format!("case {}: {e}", paper::case_label(n)))?;
        }
        runner_args = vec!["--profile".to_owned(), p.clone()];
    }
    let scheduler = Scheduler::for_tool(
        "reproduce-paper",
        args.runner.as_deref(),
        args.jobs,
        args.resume,
    )?;
    std::fs::create_dir_all(&args.out).map_err(|e| {
        format!(
            "{}: cannot create the output folder: {e}",
            args.out.display()
        )
    })?;

    let jobs: Vec<Job> = numbers
        .iter()
        .map(|&n| Job {
            name: paper::case_folder(n),
            scene: paper::case_scene(&args.scenes, n),
            duration_s: Some(args.duration),
            runner_args: runner_args.clone(),
            out: args.out.join(paper::case_folder(n)),
        })
        .collect();

    let list: Vec<String> = numbers.iter().map(|&n| paper::case_label(n)).collect();
    eprintln!(
        "reproduce-paper: cases {}, {} s each, {} at a time, into {}",
        list.join(" "),
        args.duration,
        args.jobs,
        args.out.display()
    );
    let report = scheduler.run_interruptible(&jobs);
    if report.stopped {
        eprintln!(
            "reproduce-paper: interrupted; partial output in {}",
            args.out.display()
        );
        return Ok(ExitCode::from(130));
    }

    let cases_where = |done: bool| -> Vec<u32> {
        numbers
            .iter()
            .zip(&report.outcomes)
            .filter(|(_, o)| o.is_done() == done)
            .map(|(&n, _)| n)
            .collect()
    };
    let (done, failed) = (cases_where(true), cases_where(false));
    eprintln!(
        "reproduce-paper: all cases ended in {:.0} s; writing the report",
        report.wall.as_secs_f64()
    );
    // The report reads a case's seed replicate by itself, where it finished.
    let done_cases: Vec<u32> = done
        .iter()
        .copied()
        .filter(|n| args.cases.contains(n))
        .collect();
    if !done_cases.is_empty() {
        match paper::write_report(&args.out, &done_cases, &args.scenes) {
            Ok(summaries) if summaries.is_empty() => {
                eprintln!(
                    "reproduce-paper: error: no case output (caseN/dem_timeseries.csv) in {}",
                    args.out.display()
                );
                return Ok(ExitCode::FAILURE);
            }
            Ok(_) => {}
            Err(e) => {
                eprintln!("reproduce-paper: error: the report: {e}");
                return Ok(ExitCode::FAILURE);
            }
        }
    }
    if !failed.is_empty() {
        let names: Vec<String> = failed.iter().map(|&n| paper::case_label(n)).collect();
        eprintln!(
            "reproduce-paper: error: case {} failed (see {}/caseN/run.log)",
            names.join(" "),
            args.out.display()
        );
        return Ok(ExitCode::FAILURE);
    }
    eprintln!(
        "reproduce-paper: report in {}",
        args.out.join("REPORT.md").display()
    );
    Ok(ExitCode::SUCCESS)
}
