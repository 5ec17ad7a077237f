//! Where an engine's step loop spends its wall time: its own work, phase by phase, or waiting
//! for its peer.
//!
//! The step loop ([`crate::drive`]) times every `exchange` (the engine sends its message and
//! waits for the peer's: with the sequential scheme that wait holds the peer's whole step) and
//! every checkpoint, and counts the rest of the loop as the engine's own work. An engine that
//! times its own phases reports them with its counters ([`EngineCost`], from
//! `CoupledEngine::cost`); the loop adds its own phases ([`CHECKPOINTS`], [`COUPLING_WAIT`])
//! and what is left of the loop time ([`OTHER`]), so that the phases add up to the loop time.
//! At the end of the loop it writes `OUT/timing-<role>.json`, replaced whole, for the runner,
//! which puts both sides into `run.json` with the coupling overhead ([`coupling_overhead_s`])
//! and logs the cost breakdown (docs/RELIABILITY.md, "What run.json holds").

use coupling_protocol::Role;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The loop's phase of the time in `exchange`: sending and waiting for the peer's message
/// (none for an engine alone).
pub const COUPLING_WAIT: &str = "coupling wait";
/// The loop's phase of writing checkpoints.
pub const CHECKPOINTS: &str = "checkpoints";
/// The loop time no other phase holds (the progress file, the last message, what an engine
/// does not time): the phases add up to the loop time with it.
pub const OTHER: &str = "other";

/// One phase of a step loop: its wall time summed over the loop, and a count where one means
/// something.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Phase {
    /// What the phase is (`"contacts"`, `"pressure solve"`), as the runner's table names it.
    pub name: String,
    /// Wall time, s, summed over the loop.
    pub seconds: f64,
    /// How many of what `counts` names the phase did; absent where no count means anything.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<u64>,
    /// What `count` counts (`"pair contacts evaluated"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub counts: Option<String>,
}

impl Phase {
    /// A phase with a count of `counts`.
    pub fn counted(name: &str, seconds: f64, count: u64, counts: &str) -> Self {
        Self {
            name: name.to_owned(),
            seconds,
            count: Some(count),
            counts: Some(counts.to_owned()),
        }
    }

    /// A phase without a count.
    pub fn timed(name: &str, seconds: f64) -> Self {
        Self {
            name: name.to_owned(),
            seconds,
            count: None,
            counts: None,
        }
    }
}

/// What an engine reports of its own work over the loop: the phases it timed (wall time
/// within `exchange` and the checkpoints excluded: the loop times those) and how often it
/// evaluated each model, by name (`"coulomb_pair_evaluations"`): zero for a model the scene
/// does not use.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EngineCost {
    pub phases: Vec<Phase>,
    pub counters: BTreeMap<String, u64>,
    /// Wall time the engine spent outside `exchange` in waking its peer after a send, s (the
    /// endpoint's `notify_time`, for an engine that sends within `advance`): counted with the
    /// exchanges as waiting, since the peer's wake-up can hold this engine's core meanwhile.
    pub sending_s: f64,
}

/// One engine's step loop, in seconds of wall time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopTiming {
    /// Coupling steps the loop ran (this segment of the run).
    pub steps: u64,
    /// Wall time of the whole loop.
    pub loop_s: f64,
    /// Time in `exchange`: sending and waiting for the peer's message.
    pub waiting_s: f64,
    /// The rest: the engine's own work (`loop_s - waiting_s`).
    pub busy_s: f64,
    /// The loop phase by phase: the engine's own phases, then [`CHECKPOINTS`] (if it wrote
    /// any), [`COUPLING_WAIT`] (`waiting_s`; not alone) and [`OTHER`], which add up to `loop_s`.
    /// Absent: the engine reports no phases.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phases: Option<Vec<Phase>>,
    /// The engine's counters ([`EngineCost::counters`]); absent with `phases`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub counters: Option<BTreeMap<String, u64>>,
    /// The engine's own work between one exchange and the next, s, step by step: what the
    /// parallel scheme's overhead needs ([`coupling_overhead_s`]). Written beside the timing
    /// file ([`steps_file`], 4 bytes a step); empty when that file is missing.
    #[serde(skip)]
    pub step_busy_s: Vec<f32>,
}

/// The file a role's [`LoopTiming`] goes to, inside the run's output folder.
pub fn timing_file(dir: &Path, role: Role) -> PathBuf {
    let side = match role {
        Role::Fluid => "fluid",
        Role::Dem => "dem",
    };
    dir.join(format!("timing-{side}.json"))
}

/// The file a role's [`LoopTiming::step_busy_s`] goes to: little-endian `f32`s, one a step.
pub fn steps_file(dir: &Path, role: Role) -> PathBuf {
    timing_file(dir, role).with_extension("steps")
}

impl LoopTiming {
    /// Replaces the role's timing file and its steps file, each whole
    /// ([`crate::output::replace_file`]); the steps first, so that a timing file is never newer
    /// than its steps.
    pub fn write(&self, dir: &Path, role: Role) -> std::io::Result<()> {
        let steps: Vec<u8> = self
            .step_busy_s
            .iter()
            .flat_map(|s| s.to_le_bytes())
            .collect();
        crate::output::replace_file(&steps_file(dir, role), &steps)?;
        let text = serde_json::to_string(self).map_err(std::io::Error::other)?;
        crate::output::replace_file(&timing_file(dir, role), (text + "\n").as_bytes())
    }

    /// Reads the role's timing file (`None` if there is none: an engine that writes none) and
    /// its steps file (none: no steps).
    pub fn read(dir: &Path, role: Role) -> Option<LoopTiming> {
        let text = std::fs::read_to_string(timing_file(dir, role)).ok()?;
        let mut timing: LoopTiming = serde_json::from_str(&text).ok()?;
        if let Ok(bytes) = std::fs::read(steps_file(dir, role)) {
            timing.step_busy_s = bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
        }
        Some(timing)
    }
}

/// Wall time of a coupled loop beyond the work on its critical path, s: what the transfer
/// and the hand-over between the two engines cost.
///
/// The loop time is the mean of the two loops, which start and end within one message of
/// each other. Sequential scheme: the two engines work in turn, so the critical path is both
/// sides' work and the overhead is the loop time left over. Parallel scheme: both work at once,
/// so a step's critical path is the slower side's work in that step, and which side is slower
/// changes during a run (the fluid early in a paper case, the DEM once the particles are in):
/// the overhead is the loop time beyond the sum over the steps of the larger of the two sides'
/// work ([`LoopTiming::step_busy_s`]). Without both sides' steps it falls back to the smaller
/// of the two waits, which counts as overhead the steps on which the usually faster side was
/// the slower.
pub fn coupling_overhead_s(fluid: &LoopTiming, dem: &LoopTiming, parallel: bool) -> f64 {
    let loop_s = 0.5 * (fluid.loop_s + dem.loop_s);
    let (f, d) = (&fluid.step_busy_s, &dem.step_busy_s);
    let overhead = if !parallel {
        loop_s - fluid.busy_s - dem.busy_s
    } else if !f.is_empty() && f.len() == d.len() {
        let critical: f64 = f.iter().zip(d).map(|(&a, &b)| f64::from(a.max(b))).sum();
        loop_s - critical
    } else {
        fluid.waiting_s.min(dem.waiting_s)
    };
    overhead.max(0.0)
}

/// Times a step loop.
pub(crate) struct LoopClock {
    started: Instant,
    waiting: Duration,
    checkpoints: Duration,
    checkpoints_written: u64,
    steps: u64,
    /// When the last exchange ended.
    exchanged: Option<Instant>,
    /// The work between each exchange and the next ([`LoopTiming::step_busy_s`]).
    step_busy_s: Vec<f32>,
}

impl LoopClock {
    pub(crate) fn start() -> Self {
        Self {
            started: Instant::now(),
            waiting: Duration::ZERO,
            checkpoints: Duration::ZERO,
            checkpoints_written: 0,
            steps: 0,
            exchanged: None,
            step_busy_s: Vec::new(),
        }
    }

    /// Runs `f` (a checkpoint), counting its time as the checkpoints'.
    pub(crate) fn checkpoint<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let t0 = Instant::now();
        let out = f();
        self.checkpoints += t0.elapsed();
        self.checkpoints_written += 1;
        out
    }

    /// Runs `f` (an exchange), counting its time as waiting and the time since the last
    /// exchange as that step's work.
    pub(crate) fn waiting<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let t0 = Instant::now();
        if let Some(e) = self.exchanged {
            self.step_busy_s.push((t0 - e).as_secs_f32());
        }
        let out = f();
        let t1 = Instant::now();
        self.waiting += t1 - t0;
        self.exchanged = Some(t1);
        self.steps += 1;
        out
    }

    /// The loop's timing, with the engine's `cost` (if it reports one) completed by the loop's
    /// own phases; `peer`: whether the exchanges waited for a peer (alone their time is
    /// [`OTHER`]'s).
    pub(crate) fn finish(&self, cost: Option<EngineCost>, peer: bool) -> LoopTiming {
        let finished = Instant::now();
        let loop_s = (finished - self.started).as_secs_f64();
        let mut step_busy_s = self.step_busy_s.clone();
        if let Some(e) = self.exchanged {
            step_busy_s.push((finished - e).as_secs_f32());
        }
        let sending_s = cost.as_ref().map_or(0.0, |c| c.sending_s);
        let waiting_s = self.waiting.as_secs_f64() + sending_s;
        let (phases, counters) = match cost {
            Some(EngineCost {
                mut phases,
                counters,
                ..
            }) => {
                if self.checkpoints_written > 0 {
                    phases.push(Phase::counted(
                        CHECKPOINTS,
                        self.checkpoints.as_secs_f64(),
                        self.checkpoints_written,
                        "checkpoints written",
                    ));
                }
                if peer {
                    phases.push(Phase::counted(
                        COUPLING_WAIT,
                        waiting_s,
                        self.steps,
                        "exchanges",
                    ));
                }
                // Every other phase is a part of the loop apart from the rest, so this is the
                // loop's untimed rest (never below 0 but for round-off).
                let timed: f64 = phases.iter().map(|p| p.seconds).sum();
                phases.push(Phase::timed(OTHER, loop_s - timed));
                (Some(phases), Some(counters))
            }
            None => (None, None),
        };
        LoopTiming {
            steps: self.steps,
            loop_s,
            waiting_s,
            busy_s: (loop_s - waiting_s).max(0.0),
            phases,
            counters,
            step_busy_s,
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
            phases: None,
            counters: None,
            step_busy_s: Vec::new(),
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
        // Parallel, the slower side changing: the fluid works 3 + 1 s, the DEM 1 + 3 s, the
        // steps' critical path is 3 + 3 s and the loop 6.2 s, though each side waited 2.2 s.
        let (mut fluid, mut dem) = (timing(6.2, 2.2), timing(6.2, 2.2));
        fluid.step_busy_s = vec![3.0, 1.0];
        dem.step_busy_s = vec![1.0, 3.0];
        assert!((coupling_overhead_s(&fluid, &dem, true) - 0.2).abs() < 1e-6);
        // Steps of one side only: the smaller wait.
        dem.step_busy_s.clear();
        assert!((coupling_overhead_s(&fluid, &dem, true) - 2.2).abs() < 1e-12);
    }

    #[test]
    fn timing_round_trips_through_its_file_per_role() {
        let dir = tempfile::tempdir().unwrap();
        let mut t = timing(2.5, 1.0);
        t.step_busy_s = vec![0.25, 1.0e-7, 1.25];
        t.write(dir.path(), Role::Fluid).unwrap();
        assert_eq!(LoopTiming::read(dir.path(), Role::Fluid), Some(t));
        assert_eq!(LoopTiming::read(dir.path(), Role::Dem), None);
    }

    #[test]
    fn waiting_counts_the_exchange_and_busy_the_rest() {
        let mut clock = LoopClock::start();
        clock.waiting(|| std::thread::sleep(Duration::from_millis(30)));
        std::thread::sleep(Duration::from_millis(20));
        clock.waiting(|| std::thread::sleep(Duration::from_millis(5)));
        let t = clock.finish(None, true);
        assert_eq!(t.steps, 2);
        assert!(t.waiting_s >= 0.035, "{t:?}");
        assert!(t.busy_s >= 0.020, "{t:?}");
        // The work between the two exchanges, and after the last one.
        assert_eq!(t.step_busy_s.len(), 2, "{t:?}");
        assert!(
            t.step_busy_s[0] >= 0.020 && t.step_busy_s[1] < 0.010,
            "{t:?}"
        );
        assert!((t.busy_s + t.waiting_s - t.loop_s).abs() < 1e-9, "{t:?}");
        assert_eq!(t.phases, None);
    }

    /// The time an engine reports of waking its peer outside the exchanges is waiting, in the
    /// coupling-wait phase, and not busy.
    #[test]
    fn the_engines_sending_is_waiting() {
        let mut clock = LoopClock::start();
        clock.waiting(|| std::thread::sleep(Duration::from_millis(10)));
        std::thread::sleep(Duration::from_millis(40));
        let cost = EngineCost {
            sending_s: 0.030,
            ..EngineCost::default()
        };
        let t = clock.finish(Some(cost), true);
        assert!(t.waiting_s >= 0.040, "{t:?}");
        assert!(
            t.busy_s >= 0.010 && t.busy_s < t.loop_s - 0.040 + 1e-9,
            "{t:?}"
        );
        let phases = t.phases.unwrap();
        let wait = phases.iter().find(|p| p.name == COUPLING_WAIT).unwrap();
        assert_eq!(wait.seconds, t.waiting_s);
    }

    /// The engine's phases (two sleeps it timed), the checkpoint, the wait and the rest add up
    /// to the loop time, and the rest is what nobody timed (a third sleep).
    #[test]
    fn the_phases_and_the_rest_add_up_to_the_loop_time() {
        let mut clock = LoopClock::start();
        let sleep = |ms| std::thread::sleep(Duration::from_millis(ms));
        clock.waiting(|| sleep(20));
        clock.checkpoint(|| sleep(10));
        let (mut a, mut b) = (Duration::ZERO, Duration::ZERO);
        for (ms, into) in [(15, &mut a), (25, &mut b)] {
            let t0 = Instant::now();
            sleep(ms);
            *into += t0.elapsed();
        }
        sleep(30);
        let cost = EngineCost {
            phases: vec![
                Phase::counted("a", a.as_secs_f64(), 3, "things"),
                Phase::timed("b", b.as_secs_f64()),
            ],
            counters: BTreeMap::from([("model_evaluations".to_owned(), 0)]),
            sending_s: 0.0,
        };
        let t = clock.finish(Some(cost), true);
        let phases = t.phases.clone().unwrap();
        let names: Vec<&str> = phases.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["a", "b", CHECKPOINTS, COUPLING_WAIT, OTHER]);
        let sum: f64 = phases.iter().map(|p| p.seconds).sum();
        assert!((sum - t.loop_s).abs() < 1e-9, "{t:?}");
        assert_eq!(phases[3].seconds, t.waiting_s);
        assert_eq!(phases[2].count, Some(1));
        assert!(phases[4].seconds >= 0.030, "{t:?}");
        assert_eq!(t.counters.as_ref().unwrap()["model_evaluations"], 0);
        // Alone, the exchanges are no phase: their time is the rest's.
        let alone = clock.finish(Some(EngineCost::default()), false);
        let names: Vec<String> = alone.phases.unwrap().into_iter().map(|p| p.name).collect();
        assert_eq!(names, [CHECKPOINTS, OTHER]);
        // No checkpoint written, no such phase.
        let fresh = LoopClock::start().finish(Some(EngineCost::default()), true);
        let names: Vec<String> = fresh.phases.unwrap().into_iter().map(|p| p.name).collect();
        assert_eq!(names, [COUPLING_WAIT, OTHER]);
        // Through the file and back (serde_json reads floats to within an ulp or so).
        let dir = tempfile::tempdir().unwrap();
        t.write(dir.path(), Role::Dem).unwrap();
        let back = LoopTiming::read(dir.path(), Role::Dem).unwrap();
        assert_eq!(back.counters, t.counters);
        let back = back.phases.unwrap();
        assert_eq!(back.len(), phases.len());
        for (b, p) in back.iter().zip(&phases) {
            assert_eq!((&b.name, b.count, &b.counts), (&p.name, p.count, &p.counts));
            assert!((b.seconds - p.seconds).abs() <= 1e-15 * p.seconds.abs());
        }
    }
}
