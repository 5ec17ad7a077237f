//! The progress file: an engine tells the runner how far its run has got.
//!
//! `OUT/progress` is one small JSON object, replaced whole (written to `progress.tmp`, then
//! renamed) so that a reader never sees half a file. The DEM side's step loop
//! ([`crate::drive`]) writes it at most every [`PROGRESS_INTERVAL_S`] of wall time and once at
//! the end; the runner polls it for its progress display. An engine that writes none simply gets
//! no display.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// File name of the progress file inside the run's output folder.
pub const PROGRESS_FILE: &str = "progress";

/// Least wall time between two writes of the progress file, seconds: often enough for a
/// display refreshed twice a second, rare enough to cost nothing (one small file).
pub const PROGRESS_INTERVAL_S: f64 = 0.5;

/// How far a run has got.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunProgress {
    /// Simulated time reached, s.
    pub time_s: f64,
    /// Simulated time the run ends at, s.
    pub end_time_s: f64,
    /// Coupling steps done.
    pub step: u64,
    /// Coupling steps of the whole run.
    pub steps: u64,
    /// Particles in the domain.
    pub particles: u64,
    /// Wall time since the engine's step loop started, s.
    pub wall_s: f64,
}

impl RunProgress {
    /// Replaces `dir/progress` atomically (temp file, then rename).
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        let text = serde_json::to_string(self).map_err(std::io::Error::other)?;
        crate::output::replace_file(&dir.join(PROGRESS_FILE), (text + "\n").as_bytes())
    }

    /// Reads `dir/progress`; `None` while there is none (or it cannot be parsed).
    pub fn read(dir: &Path) -> Option<RunProgress> {
        let text = std::fs::read_to_string(dir.join(PROGRESS_FILE)).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Fraction of the run done, 0..=1.
    pub fn fraction(&self) -> f64 {
        if self.steps == 0 {
            1.0
        } else {
            (self.step as f64 / self.steps as f64).clamp(0.0, 1.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_round_trips_through_the_file() {
        let dir = std::env::temp_dir().join(format!("progress-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(RunProgress::read(&dir), None);
        let p = RunProgress {
            time_s: 0.25,
            end_time_s: 1.0,
            step: 25_000,
            steps: 100_000,
            particles: 250,
            wall_s: 12.5,
        };
        p.write(&dir).unwrap();
        assert_eq!(RunProgress::read(&dir), Some(p));
        assert_eq!(p.fraction(), 0.25);
        assert!(!dir.join("progress.tmp").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
