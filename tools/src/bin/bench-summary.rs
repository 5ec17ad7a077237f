//! `bench-summary` (called by `scripts/bench-dem`): the side-by-side table of the DEM
//! benchmark from the logs in its output folder (`cfddem_tools::bench`).

use cfddem_tools::bench::{side_by_side_table, summarize_size, BenchSetting};
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// The side-by-side table of the DEM benchmark (docs/BENCHMARKS.md, "DEM"): per size, the
/// medians over every timed chunk of dem-solver (RESULT lines of ours-N-k.log) and LIGGGHTS
/// ("Loop time of" lines of liggghts-N-k.log after the warm-up), their ratio, the range of
/// the per-run medians, contacts per particle and the median process wall time; then whether
/// dem-solver met LIGGGHTS' per-core throughput at every size. Exits 1 when a log is missing
/// or lacks a line the table needs.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Folder holding ours-N-k.log and liggghts-N-k.log.
    #[arg(long, value_name = "DIR")]
    dir: PathBuf,
    /// Bed sizes, e.g. 2000,20000,100000.
    #[arg(long, value_name = "LIST", value_delimiter = ',', required = true)]
    sizes: Vec<u64>,
    /// Alternating runs per engine and size.
    #[arg(long, value_name = "N")]
    reps: usize,
    /// CPU both engines were pinned to (for the heading).
    #[arg(long, value_name = "CPU")]
    cpu: String,
    /// Load averages at the start (for the heading).
    #[arg(long, value_name = "TEXT", default_value = "unknown")]
    load_start: String,
    /// Load averages at the end (for the heading).
    #[arg(long, value_name = "TEXT", default_value = "unknown")]
    load_end: String,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let rows: Result<Vec<_>, _> = args
        .sizes
        .iter()
        .map(|&n| summarize_size(&args.dir, n))
        .collect();
    match rows {
        Ok(rows) => {
            let setting = BenchSetting {
                cpu: args.cpu,
                reps: args.reps,
                load_start: args.load_start,
                load_end: args.load_end,
            };
            print!("{}", side_by_side_table(&setting, &rows));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("bench-summary: error: {e}");
            ExitCode::FAILURE
        }
    }
}
