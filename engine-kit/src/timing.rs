//! Where an engine's step loop spends its wall time: its own work, or waiting for its peer.
//!
//! The step loop ([`crate::drive`]) times every `exchange` (the engine sends its message and
//! waits for the peer's: with the sequential scheme that wait holds the peer's whole step) and
//! counts the rest of the loop as the engine's own work. At the end of the loop it writes
//! `OUT/timing-<role>.json`, replaced whole, for the runner, which puts both sides into
//! `run.json` with the coupling overhead ([`coupling_overhead_s`]).

use coupling_protocol::Role;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// One engine's step loop, in seconds of wall time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoopTiming {
    /// Coupling steps the loop ran (this segment of the run).
    pub steps: u64,
    /// Wall time of the whole loop.
    pub loop_s: f64,
    /// Time in `exchange`: sending and waiting for the peer's message.
    pub waiting_s: f64,
    /// The rest: the engine's own work (`loop_s - waiting_s`).
    pub busy_s: f64,
}

/// The file a role's [`LoopTiming`] goes to, inside the run's output folder.
pub fn timing_file(dir: &Path, role: Role) -> PathBuf {
    let side = match role {
        Role::Fluid => "fluid",
        Role::Dem => "dem",
    };
    dir.join(format!("timing-{side}.json"))
}

impl LoopTiming {
    /// Replaces the role's timing file (temp file, then rename).
    pub fn write(&self, dir: &Path, role: Role) -> std::io::Result<()> {
        let path = timing_file(dir, role);
        let tmp = path.with_extension("tmp");
        let text = serde_json::to_string(self).map_err(std::io::Error::other)?;
        std::fs::write(&tmp, text + "\n")?;
        std::fs::rename(tmp, path)
    }

    /// Reads the role's timing file; `None` if there is none (an engine that writes none).
    pub fn read(dir: &Path, role: Role) -> Option<LoopTiming> {
        let text = std::fs::read_to_string(timing_file(dir, role)).ok()?;
        serde_json::from_str(&text).ok()
    }
}

/// Wall time of a coupled loop beyond the work on its critical path, s: what the transfer
/// and the hand-over between the two engines cost.
///
/// Sequential scheme: the two engines work in turn, so the critical path is both sides' work
/// and the overhead is the loop time left over (the mean of the two loops, which start and end
/// within one message of each other). Parallel scheme: both work at once and the slower side
/// waits only for the transfer (and for the faster side on the steps where that one was
/// slower), so the overhead is the smaller of the two waits.
pub fn coupling_overhead_s(fluid: &LoopTiming, dem: &LoopTiming, parallel: bool) -> f64 {
    let overhead = if parallel {
        fluid.waiting_s.min(dem.waiting_s)
    } else {
        0.5 * (fluid.loop_s + dem.loop_s) - fluid.busy_s - dem.busy_s
    };
    overhead.max(0.0)
}

/// Times a step loop.
pub(crate) struct LoopClock {
    started: Instant,
    waiting: Duration,
    steps: u64,
}

impl LoopClock {
    pub(crate) fn start() -> Self {
        Self {
            started: Instant::now(),
            waiting: Duration::ZERO,
            steps: 0,
        }
    }

    /// Runs `f` (an exchange), counting its time as waiting.
    pub(crate) fn waiting<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let t0 = Instant::now();
        let out = f();
        self.waiting += t0.elapsed();
        self.steps += 1;
        out
    }

    pub(crate) fn finish(&self) -> LoopTiming {
        let loop_s = self.started.elapsed().as_secs_f64();
        let waiting_s = self.waiting.as_secs_f64();
        LoopTiming {
            steps: self.steps,
            loop_s,
            waiting_s,
            busy_s: (loop_s - waiting_s).max(0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timing(loop_s: f64, waiting_s: f64) -> LoopTiming {
        LoopTiming {
            steps: 10,
            loop_s,
            waiting_s,
            busy_s: loop_s - waiting_s,
        }
    }

    #[test]
    fn the_overhead_is_what_neither_side_worked_in_turn_or_the_slower_side_waited_at_once() {
        // Sequential: fluid works 6 s, DEM 3 s, 1 s lost in the hand-overs of a 10 s loop.
        let (fluid, dem) = (timing(10.0, 4.0), timing(10.0, 7.0));
        assert!((coupling_overhead_s(&fluid, &dem, false) - 1.0).abs() < 1e-12);
        // Parallel: the fluid (slower) waited 0.2 s, the DEM 3.2 s.
        let (fluid, dem) = (timing(6.2, 0.2), timing(6.2, 3.2));
        assert!((coupling_overhead_s(&fluid, &dem, true) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn timing_round_trips_through_its_file_per_role() {
        let dir = tempfile::tempdir().unwrap();
        let t = timing(2.5, 1.0);
        t.write(dir.path(), Role::Fluid).unwrap();
        assert_eq!(LoopTiming::read(dir.path(), Role::Fluid), Some(t));
        assert_eq!(LoopTiming::read(dir.path(), Role::Dem), None);
    }

    #[test]
    fn waiting_counts_the_exchange_and_busy_the_rest() {
        let mut clock = LoopClock::start();
        clock.waiting(|| std::thread::sleep(Duration::from_millis(30)));
        std::thread::sleep(Duration::from_millis(20));
        let t = clock.finish();
        assert_eq!(t.steps, 1);
        assert!(t.waiting_s >= 0.030, "{t:?}");
        assert!(t.busy_s >= 0.020, "{t:?}");
        assert!((t.busy_s + t.waiting_s - t.loop_s).abs() < 1e-9, "{t:?}");
    }
}
