//! The summary of the side-by-side DEM benchmark (`scripts/bench-dem`, docs/BENCHMARKS.md
//! "DEM"): medians, ratios and ranges of the timed chunks of dem-solver and LIGGGHTS, read
//! from the logs the script leaves in its output folder, and the verdict on the target
//! (dem-solver at least LIGGGHTS' per-core throughput at every size).
//!
//! The logs, per size N and repetition k:
//! - `ours-N-k.log`: the benchmark binary's `RESULT ... steps=S seconds=T psps=R` line per timed
//!   chunk and one `CONTACTS ... per_particle_start=A per_particle_end=B` line
//!   (`dem-solver/benches/dem.rs`);
//! - `liggghts-N-k.log`: LIGGGHTS' `Loop time of T on P procs for S steps with A atoms` line per
//!   run, the first run with steps after the warm-up; the timed chunks are the others with
//!   steps, and `CONTACTS_START W SUM` / `CONTACTS_END SUM` lines with the contact sums
//!   (`scripts/liggghts/dense-bed.in`);
//! - both: `WALL seconds=T`, the wall time of the whole process, added by the script.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why the summary cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: no log of N = {size} in this folder", dir.display())]
    NoLogs { dir: PathBuf, size: u64 },
    #[error("{}: {what}", path.display())]
    Missing { path: PathBuf, what: &'static str },
}

/// The median; `None` for no values. An even count takes the mean of the two middle values.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some(0.5 * (sorted[n / 2 - 1] + sorted[n / 2])),
    }
}

/// One `Loop time of T on P procs for S steps with A atoms` line of a LIGGGHTS log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopTime {
    /// Wall time of the run loop, s (MPI_Wtime, setup excluded).
    pub seconds: f64,
    pub procs: u64,
    pub steps: u64,
    pub atoms: u64,
}

/// Reads a LIGGGHTS `Loop time of ...` line; `None` for any other line.
pub fn parse_loop_time(line: &str) -> Option<LoopTime> {
    let words: Vec<&str> = line.split_whitespace().collect();
    match words.as_slice() {
        ["Loop", "time", "of", seconds, "on", procs, "procs", "for", steps, "steps", "with", atoms, "atoms", ..] => {
            Some(LoopTime {
                seconds: seconds.parse().ok()?,
                procs: procs.parse().ok()?,
                steps: steps.parse().ok()?,
                atoms: atoms.parse().ok()?,
            })
        }
        _ => None,
    }
}

/// The value of `key=` among the `key=value` words of a line.
fn field<T: std::str::FromStr>(line: &str, key: &str) -> Option<T> {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
        .and_then(|v| v.parse().ok())
}

/// One timed chunk of dem-solver: a `RESULT` line of the benchmark binary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chunk {
    pub steps: u64,
    pub seconds: f64,
    /// Particle-steps per second.
    pub psps: f64,
}

/// Reads a `RESULT ... steps=S seconds=T psps=R` line; `None` for any other line.
pub fn parse_result(line: &str) -> Option<Chunk> {
    if !line.starts_with("RESULT ") {
        return None;
    }
    Some(Chunk {
        steps: field(line, "steps")?,
        seconds: field(line, "seconds")?,
        psps: field(line, "psps")?,
    })
}

/// Reads a `WALL seconds=T` line the script appends; `None` for any other line.
fn parse_wall(line: &str) -> Option<f64> {
    line.strip_prefix("WALL seconds=")?.trim().parse().ok()
}

/// One run of dem-solver (`ours-N-k.log`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OursLog {
    pub chunks: Vec<Chunk>,
    /// Contacts per particle at the start and at the end of the timed part.
    pub contacts: Option<(f64, f64)>,
    pub wall_s: Option<f64>,
}

impl OursLog {
    pub fn parse(text: &str) -> OursLog {
        let mut log = OursLog::default();
        for line in text.lines() {
            if let Some(c) = parse_result(line) {
                log.chunks.push(c);
            } else if line.starts_with("CONTACTS ") {
                if let (Some(a), Some(b)) = (
                    field(line, "per_particle_start"),
                    field(line, "per_particle_end"),
                ) {
                    log.contacts = Some((a, b));
                }
            } else if let Some(w) = parse_wall(line) {
                log.wall_s = Some(w);
            }
        }
        log
    }

    pub fn psps(&self) -> Vec<f64> {
        self.chunks.iter().map(|c| c.psps).collect()
    }
}

/// One run of LIGGGHTS (`liggghts-N-k.log`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LiggghtsLog {
    pub loops: Vec<LoopTime>,
    /// Sum over the particles of their contacts, at the start and at the end of the timed part.
    pub contact_sums: (Option<f64>, Option<f64>),
    pub wall_s: Option<f64>,
}

impl LiggghtsLog {
    pub fn parse(text: &str) -> LiggghtsLog {
        let mut log = LiggghtsLog::default();
        for line in text.lines() {
            if let Some(l) = parse_loop_time(line) {
                log.loops.push(l);
            } else if let Some(rest) = line.strip_prefix("CONTACTS_START ") {
                // "CONTACTS_START <warm-up steps> <sum>"
                log.contact_sums.0 = rest.split_whitespace().nth(1).and_then(|v| v.parse().ok());
            } else if let Some(rest) = line.strip_prefix("CONTACTS_END ") {
                log.contact_sums.1 = rest.trim().parse().ok();
            } else if let Some(w) = parse_wall(line) {
                log.wall_s = Some(w);
            }
        }
        log
    }

    /// The timed chunks: the runs with steps, after the first of them (the warm-up).
    pub fn timed(&self) -> impl Iterator<Item = &LoopTime> {
        self.loops.iter().filter(|l| l.steps > 0).skip(1)
    }

    /// Particle-steps per second of each timed chunk, for a bed of `n` particles.
    pub fn psps(&self, n: u64) -> Vec<f64> {
        self.timed()
            .map(|l| n as f64 * l.steps as f64 / l.seconds)
            .collect()
    }

    /// Contacts per particle at the start and the end: the sums count each contact twice.
    pub fn contacts(&self, n: u64) -> Option<(f64, f64)> {
        let per = |sum: f64| sum / (2.0 * n as f64);
        Some((per(self.contact_sums.0?), per(self.contact_sums.1?)))
    }
}

/// The row of one size.
#[derive(Debug, Clone, PartialEq)]
pub struct SizeSummary {
    pub n: u64,
    /// Steps per timed chunk and timed chunks per run (dem-solver's first run).
    pub steps_per_chunk: u64,
    pub chunks: usize,
    /// Timed chunks of LIGGGHTS' first run (the same as `chunks` when the schedules agree).
    pub liggghts_chunks: usize,
    pub runs: usize,
    /// Medians over every timed chunk of every run, particle-steps/s.
    pub ours_psps: f64,
    pub liggghts_psps: f64,
    /// Lowest and highest per-run median, particle-steps/s.
    pub ours_run_medians: (f64, f64),
    pub liggghts_run_medians: (f64, f64),
    pub ours_contacts: (f64, f64),
    pub liggghts_contacts: (f64, f64),
    /// Median process wall time, s.
    pub ours_wall_s: f64,
    pub liggghts_wall_s: f64,
}

impl SizeSummary {
    pub fn ratio(&self) -> f64 {
        self.ours_psps / self.liggghts_psps
    }

    /// The target: dem-solver at least LIGGGHTS' per-core throughput.
    pub fn target_met(&self) -> bool {
        self.ours_psps >= self.liggghts_psps
    }
}

/// `prefix-N-k.log` files of `dir`, in the order of k.
fn logs(dir: &Path, prefix: &str, n: u64) -> Result<Vec<(PathBuf, String)>, BenchError> {
    let read_error = |source| BenchError::Read {
        path: dir.to_owned(),
        source,
    };
    let stem = format!("{prefix}-{n}-");
    let mut found: Vec<(u64, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(read_error)? {
        let entry = entry.map_err(read_error)?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(k) = name
            .strip_prefix(&stem)
            .and_then(|r| r.strip_suffix(".log"))
            .and_then(|k| k.parse().ok())
        {
            found.push((k, entry.path()));
        }
    }
    if found.is_empty() {
        return Err(BenchError::NoLogs {
            dir: dir.to_owned(),
            size: n,
        });
    }
    found.sort();
    found
        .into_iter()
        .map(|(_, path)| {
            let text = std::fs::read_to_string(&path).map_err(|source| BenchError::Read {
                path: path.clone(),
                source,
            })?;
            Ok((path, text))
        })
        .collect()
}

/// (lowest, highest) of the per-run medians.
fn range_of_medians(
    runs: &[Vec<f64>],
    paths: &[PathBuf],
    what: &'static str,
) -> Result<(f64, f64), BenchError> {
    let mut medians = Vec::new();
    for (values, path) in runs.iter().zip(paths) {
        medians.push(median(values).ok_or_else(|| BenchError::Missing {
            path: path.clone(),
            what,
        })?);
    }
    let lo = medians.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = medians.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Ok((lo, hi))
}

/// Summarises the logs of size `n` in `dir`.
pub fn summarize_size(dir: &Path, n: u64) -> Result<SizeSummary, BenchError> {
    let (ours_paths, ours): (Vec<PathBuf>, Vec<OursLog>) = logs(dir, "ours", n)?
        .into_iter()
        .map(|(p, t)| (p, OursLog::parse(&t)))
        .unzip();
    let (lig_paths, lig): (Vec<PathBuf>, Vec<LiggghtsLog>) = logs(dir, "liggghts", n)?
        .into_iter()
        .map(|(p, t)| (p, LiggghtsLog::parse(&t)))
        .unzip();
    let missing = |path: &PathBuf, what| BenchError::Missing {
        path: path.clone(),
        what,
    };
    const NO_RESULT: &str = "no RESULT line (timed chunk)";
    const NO_LOOP: &str = "no timed 'Loop time of' line after the warm-up";
    let ours_runs: Vec<Vec<f64>> = ours.iter().map(OursLog::psps).collect();
    let lig_runs: Vec<Vec<f64>> = lig.iter().map(|l| l.psps(n)).collect();
    let all = |runs: &[Vec<f64>]| runs.concat();
    let first = &ours[0];
    let first_chunk = first
        .chunks
        .first()
        .ok_or_else(|| missing(&ours_paths[0], NO_RESULT))?;
    let walls = |w: Vec<Option<f64>>, path: &PathBuf| {
        median(&w.into_iter().flatten().collect::<Vec<_>>())
            .ok_or_else(|| missing(path, "no WALL line"))
    };
    Ok(SizeSummary {
        n,
        steps_per_chunk: first_chunk.steps,
        chunks: first.chunks.len(),
        liggghts_chunks: lig[0].timed().count(),
        runs: ours.len(),
        ours_psps: median(&all(&ours_runs)).ok_or_else(|| missing(&ours_paths[0], NO_RESULT))?,
        liggghts_psps: median(&all(&lig_runs)).ok_or_else(|| missing(&lig_paths[0], NO_LOOP))?,
        ours_run_medians: range_of_medians(&ours_runs, &ours_paths, NO_RESULT)?,
        liggghts_run_medians: range_of_medians(&lig_runs, &lig_paths, NO_LOOP)?,
        ours_contacts: first
            .contacts
            .ok_or_else(|| missing(&ours_paths[0], "no CONTACTS line"))?,
        liggghts_contacts: lig[0]
            .contacts(n)
            .ok_or_else(|| missing(&lig_paths[0], "no CONTACTS_START / CONTACTS_END line"))?,
        ours_wall_s: walls(ours.iter().map(|l| l.wall_s).collect(), &ours_paths[0])?,
        liggghts_wall_s: walls(lig.iter().map(|l| l.wall_s).collect(), &lig_paths[0])?,
    })
}

/// How the runs were made, for the table's heading.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchSetting {
    /// The CPU both engines were pinned to.
    pub cpu: String,
    /// Alternating runs per engine and size.
    pub reps: usize,
    /// `/proc/loadavg`'s three load averages at the start and at the end.
    pub load_start: String,
    pub load_end: String,
}

/// The side-by-side table (docs/BENCHMARKS.md's format) and the verdict line.
pub fn side_by_side_table(setting: &BenchSetting, rows: &[SizeSummary]) -> String {
    let mut t = String::new();
    let _ = writeln!(t);
    let _ = writeln!(
        t,
        "Dense Hertz-Mindlin bed, one thread each, pinned to CPU {}; medians over every timed chunk of {} alternating runs per engine",
        setting.cpu, setting.reps
    );
    let _ = writeln!(
        t,
        "(load average at start {}, at end {})",
        setting.load_start, setting.load_end
    );
    let _ = writeln!(t);
    let _ = writeln!(t, "| N | timed steps (chunk x chunks x runs) | dem-solver Mpart-steps/s | LIGGGHTS Mpart-steps/s | ratio | dem-solver run medians | LIGGGHTS run medians | contacts/particle dem-solver (start, end) | LIGGGHTS (start, end) | process wall s (ours, LIGGGHTS) |");
    let _ = writeln!(t, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in rows {
        let _ = writeln!(
            t,
            "| {} | {} x {} x {} | {:.2} | {:.2} | {:.2}x | {:.2}-{:.2} | {:.2}-{:.2} | {:.2}, {:.2} | {:.2}, {:.2} | {:.1}, {:.1} |",
            r.n,
            r.steps_per_chunk,
            r.chunks,
            setting.reps,
            r.ours_psps / 1e6,
            r.liggghts_psps / 1e6,
            r.ratio(),
            r.ours_run_medians.0 / 1e6,
            r.ours_run_medians.1 / 1e6,
            r.liggghts_run_medians.0 / 1e6,
            r.liggghts_run_medians.1 / 1e6,
            r.ours_contacts.0,
            r.ours_contacts.1,
            r.liggghts_contacts.0,
            r.liggghts_contacts.1,
            r.ours_wall_s,
            r.liggghts_wall_s
        );
        if r.chunks != r.liggghts_chunks {
            let _ = writeln!(
                t,
                "WARNING: N = {}: {} chunks here, {} in LIGGGHTS",
                r.n, r.chunks, r.liggghts_chunks
            );
        }
    }
    let _ = writeln!(t);
    let below: Vec<String> = rows
        .iter()
        .filter(|r| !r.target_met())
        .map(|r| r.n.to_string())
        .collect();
    if below.is_empty() {
        let _ = writeln!(
            t,
            "target (dem-solver >= LIGGGHTS per core at every size): met"
        );
    } else {
        let _ = writeln!(
            t,
            "EXPECTATION NOT MET: dem-solver below LIGGGHTS per core at N = {}",
            below.join(", ")
        );
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_an_odd_count_is_the_middle_value() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[5.0]), Some(5.0));
    }

    #[test]
    fn median_of_an_even_count_is_the_mean_of_the_two_middle_values() {
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[1e6, 3e6]), Some(2e6));
    }

    #[test]
    fn median_of_nothing_is_none() {
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn a_liggghts_loop_time_line_is_read() {
        let l = parse_loop_time("Loop time of 1.23 on 1 procs for 1000 steps with 2000 atoms");
        assert_eq!(
            l,
            Some(LoopTime {
                seconds: 1.23,
                procs: 1,
                steps: 1000,
                atoms: 2000
            })
        );
        // LIGGGHTS 3.8 adds nothing after "atoms", but a trailing remark is not an error.
        assert!(
            parse_loop_time("Loop time of 0.5 on 1 procs for 0 steps with 2000 atoms\n").is_some()
        );
        assert_eq!(
            parse_loop_time("Loop time of x on 1 procs for 1 steps with 2 atoms"),
            None
        );
        assert_eq!(parse_loop_time("Performance: 1.2 ns/day"), None);
    }

    /// A LIGGGHTS log of the dense-bed input: the warm-up, a `run 0`, two timed chunks, a
    /// `run 0`, the contact sums and the script's wall line.
    const LIGGGHTS_LOG: &str = "\
LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0)
Loop time of 0.8 on 1 procs for 200 steps with 2000 atoms
Loop time of 1.1e-05 on 1 procs for 0 steps with 2000 atoms
CONTACTS_START 200 15760
Loop time of 2.0 on 1 procs for 5000 steps with 2000 atoms
Loop time of 4.0 on 1 procs for 5000 steps with 2000 atoms
Loop time of 1.2e-05 on 1 procs for 0 steps with 2000 atoms
CONTACTS_END 15800
WALL seconds=14.1
";

    #[test]
    fn liggghts_timed_chunks_skip_the_warm_up_and_the_runs_without_steps() {
        let log = LiggghtsLog::parse(LIGGGHTS_LOG);
        assert_eq!(log.timed().count(), 2);
        assert_eq!(log.psps(2000), [5e6, 2.5e6]);
        assert_eq!(log.contacts(2000), Some((3.94, 3.95)));
        assert_eq!(log.wall_s, Some(14.1));
    }

    const OURS_LOG: &str = "\
RESULT scene=bed n=2000 chunk=0 steps=5000 seconds=1.800000 psps=5555555.6
RESULT scene=bed n=2000 chunk=1 steps=5000 seconds=2.000000 psps=5000000.0
CONTACTS scene=bed n=2000 per_particle_start=3.9400 per_particle_end=3.9500 warmup_steps=200
WALL seconds=9.0
";

    #[test]
    fn our_log_gives_its_chunks_contacts_and_wall_time() {
        let log = OursLog::parse(OURS_LOG);
        assert_eq!(log.psps(), [5555555.6, 5e6]);
        assert_eq!(log.chunks[0].steps, 5000);
        assert_eq!(log.contacts, Some((3.94, 3.95)));
        assert_eq!(log.wall_s, Some(9.0));
    }

    #[test]
    fn a_folder_of_logs_gives_the_table_row_and_the_verdict() {
        let dir = tempfile::tempdir().unwrap();
        for k in 1..=2 {
            std::fs::write(dir.path().join(format!("ours-2000-{k}.log")), OURS_LOG).unwrap();
            std::fs::write(
                dir.path().join(format!("liggghts-2000-{k}.log")),
                LIGGGHTS_LOG,
            )
            .unwrap();
        }
        let row = summarize_size(dir.path(), 2000).unwrap();
        assert_eq!(
            (
                row.steps_per_chunk,
                row.chunks,
                row.liggghts_chunks,
                row.runs
            ),
            (5000, 2, 2, 2)
        );
        // Ours: 5.0e6, 5.0e6, 5.56e6, 5.56e6 -> 5.28e6; LIGGGHTS: 2.5e6, 2.5e6, 5e6, 5e6 -> 3.75e6.
        assert!((row.ours_psps - 5277777.8).abs() < 1e-3, "{row:?}");
        assert_eq!(row.liggghts_psps, 3.75e6);
        assert_eq!(row.liggghts_run_medians, (3.75e6, 3.75e6));
        assert!(row.target_met());
        let setting = BenchSetting {
            cpu: "1".to_owned(),
            reps: 2,
            load_start: "0.1 0.2 0.3".to_owned(),
            load_end: "0.4 0.5 0.6".to_owned(),
        };
        let table = side_by_side_table(&setting, std::slice::from_ref(&row));
        assert!(
            table.contains("| 2000 | 5000 x 2 x 2 | 5.28 | 3.75 | 1.41x | 5.28-5.28 | 3.75-3.75 | 3.94, 3.95 | 3.94, 3.95 | 9.0, 14.1 |"),
            "{table}"
        );
        assert!(table.ends_with("at every size): met\n"), "{table}");

        let slower = SizeSummary {
            ours_psps: 1e6,
            ..row
        };
        let table = side_by_side_table(&setting, &[slower]);
        assert!(
            table.contains("EXPECTATION NOT MET: dem-solver below LIGGGHTS per core at N = 2000"),
            "{table}"
        );
    }

    #[test]
    fn a_missing_log_is_an_error_naming_the_size() {
        let dir = tempfile::tempdir().unwrap();
        let e = summarize_size(dir.path(), 20000).unwrap_err();
        assert!(e.to_string().contains("N = 20000"), "{e}");
    }
}
