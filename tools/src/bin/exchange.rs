//! `exchange`: look into recorded exchanges.

use clap::{Parser, Subcommand};
use coupling_protocol::record::{diff_recordings, Frame, Recording, Tolerance};
use std::path::PathBuf;
use std::process::ExitCode;

/// Inspect and compare recorded coupling exchanges (`exchange.rec`, written by an engine's
/// --record).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print the header and one line per frame (offset, sender, kind, step, time, size).
    Show {
        file: PathBuf,
        /// Also print every record of every bulk message.
        #[arg(long)]
        records: bool,
    },
    /// Print the first divergence between two recordings (frame, step, message, particle id,
    /// field, both values). Exit status 0 if they agree, 1 if they differ.
    Diff {
        a: PathBuf,
        b: PathBuf,
        /// Relative tolerance for floating-point fields. Default: bitwise equality.
        #[arg(long, value_name = "REL")]
        tolerance: Option<f64>,
    },
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("exchange: error: {e}");
            ExitCode::from(2)
        }
    }
}

fn run(args: Args) -> Result<ExitCode, coupling_protocol::record::RecordingError> {
    match args.command {
        Command::Show { file, records } => {
            let rec = Recording::read(&file)?;
            println!(
                "{}: protocol version {}, {} frames",
                file.display(),
                rec.protocol_version,
                rec.frames.len()
            );
            for (i, (frame, offset)) in rec.frames.iter().zip(&rec.offsets).enumerate() {
                let from = frame.sender().map_or("?", |r| r.as_str());
                println!("{i:>6} @{offset:<10} {from:<5} {}", frame.summary());
                if records {
                    match frame {
                        Frame::Particles { records, .. } => {
                            records.iter().for_each(|r| println!("         {r:?}"))
                        }
                        Frame::Fluid { records, .. } => {
                            records.iter().for_each(|r| println!("         {r:?}"))
                        }
                        _ => {}
                    }
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Diff { a, b, tolerance } => {
            let (ra, rb) = (Recording::read(&a)?, Recording::read(&b)?);
            let tolerance = tolerance.map_or(Tolerance::Bitwise, Tolerance::Relative);
            match diff_recordings(&ra, &rb, tolerance) {
                None => {
                    println!("identical: {} frames ({tolerance:?})", ra.frames.len());
                    Ok(ExitCode::SUCCESS)
                }
                Some(d) => {
                    println!("first divergence: {d}");
                    println!("  {}: {}", a.display(), d.expected);
                    println!("  {}: {}", b.display(), d.found);
                    Ok(ExitCode::from(1))
                }
            }
        }
    }
}
