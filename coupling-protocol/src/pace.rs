//! When a wait for the peer polls instead of sleeping.
//!
//! In the sequential scheme each engine waits for the other twice a coupling step, and a wait
//! that sleeps in the event listener ends a wake-up after the message comes: on the 2-vCPU
//! machine of docs/BENCHMARKS.md ("Waiting for the peer") about 0.1 ms a hand-off, 3 % of a
//! case whose fluid step takes 6 ms. The peer's work changes little from one step to the
//! next, so a wait expects its message about as long after its start as the shortest of the
//! last three waits (the shortest, because the fluid's steps come in two lengths, with a
//! factorisation and without): it sleeps until a lead before that, then polls, yielding the
//! core between polls so that other work on a loaded machine still runs, and sleeps again
//! when the message is more than a lead late. A message that comes before the polling starts
//! wakes the sleeper as before. The results are the same bits either way; only the wall time
//! and the CPU time spent polling differ.
//!
//! Polling pays only on a core nobody else wants: with two cases on two cores (four engines),
//! a polling engine can take its core from another case's working one (two at a time the
//! measured overhead barely moved either way: docs/BENCHMARKS.md, "Waiting for the peer").
//! So the poll yields between its looks at the
//! subscriber and times each yield: one that returned late ran other work meanwhile, and the
//! endpoint then sleeps through its next waits before it tries again: 32 after a first late
//! yield (over 1 ms; alone on the machine about one in a million yields is, from the system's
//! own work), twice as many after each further one, up to 1024, and one step back down the
//! ladder after each wait that polled without one.
//!
//! `CFDDEM_WAIT=block` in the environment turns the polling off (every wait sleeps until it is
//! woken); `CFDDEM_WAIT=paced` is the default.

use std::time::Duration;

/// The environment variable that picks the wait.
pub const WAIT_ENV: &str = "CFDDEM_WAIT";

/// The shortest lead: more than the wake-up a sleeping wait pays (from the peer's event or
/// from its own timer), so that a message on time finds the wait polling.
const MIN_LEAD: Duration = Duration::from_micros(300);
/// A wait polls from its start when it would sleep less than this: a short sleep ends a
/// timer's wake-up late, which is what the polling is there to avoid.
const MIN_SLEEP: Duration = Duration::from_micros(500);
/// The longest lead: at most this much polling a wait.
const MAX_LEAD: Duration = Duration::from_millis(2);
/// The lead is this fraction of the expected wait (1/8), between the two bounds.
const LEAD_DIVISOR: u32 = 8;
/// A yield that took longer than this gave the core to other work for a scheduler slice:
/// more runnable work than cores. (Alone on the machine, 0.02 s of staggered case 6 made 1.26
/// million yields: 199 took 50-200 us, 24 0.2-1 ms, one longer.)
pub(crate) const CONTENDED_YIELD: Duration = Duration::from_millis(1);
/// After a first contended yield, this many waits sleep throughout before polling is tried
/// again; each further one doubles it, up to `MIN_BACKOFF << MAX_DOUBLINGS`.
const MIN_BACKOFF: u32 = 32;
const MAX_DOUBLINGS: u32 = 5;
/// Waits longer than this are not paced: the wake-up is a small part of them, and the peer's
/// pace (a long checkpoint, a slow start) says little about the next one.
const MAX_PACED: Duration = Duration::from_secs(1);

/// How the endpoint waits for the peer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitMode {
    /// Sleep until a lead before the expected message, then poll ([`Pace`]).
    Paced,
    /// Sleep until woken.
    Block,
}

impl WaitMode {
    /// From `CFDDEM_WAIT` (unset: paced), or the unknown value.
    pub fn from_env() -> Result<Self, String> {
        Self::parse(std::env::var(WAIT_ENV).ok().as_deref())
    }

    fn parse(value: Option<&str>) -> Result<Self, String> {
        match value {
            None | Some("" | "paced") => Ok(Self::Paced),
            Some("block") => Ok(Self::Block),
            Some(other) => Err(other.to_owned()),
        }
    }
}

/// The expected length of the next wait, from the last three.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pace {
    mode: WaitMode,
    /// How long the last waits that got their message lasted, newest first.
    recent: [Option<Duration>; 3],
    /// Waits left to sleep throughout after a contended yield.
    backoff: u32,
    /// Contended yields not yet made up for by waits that polled without one.
    contentions: u32,
}

impl Pace {
    pub fn new(mode: WaitMode) -> Self {
        Self {
            mode,
            recent: [None; 3],
            backoff: 0,
            contentions: 0,
        }
    }

    /// A yield while polling ran other work: sleep through the next waits, the more of them
    /// the more often it happened.
    pub fn contended(&mut self) {
        self.backoff = MIN_BACKOFF << self.contentions.min(MAX_DOUBLINGS);
        self.contentions += 1;
    }

    /// A wait polled and got its message without a contended yield.
    pub fn polled_freely(&mut self) {
        self.contentions = self.contentions.saturating_sub(1);
    }

    /// A wait that got its message after `waited`.
    pub fn record(&mut self, waited: Duration) {
        self.recent = [Some(waited), self.recent[0], self.recent[1]];
    }

    /// From when to when (time since the wait's start) the next wait polls, or `None`: it
    /// sleeps throughout (blocking mode, no wait yet, an expected one too long to pace, or
    /// backing off after contention). Called once a wait.
    pub fn polling_window(&mut self) -> Option<(Duration, Duration)> {
        if self.mode == WaitMode::Block {
            return None;
        }
        if self.backoff > 0 {
            self.backoff -= 1;
            return None;
        }
        let expected = self.recent.iter().flatten().min().copied()?;
        if expected > MAX_PACED {
            return None;
        }
        let lead = (expected / LEAD_DIVISOR).clamp(MIN_LEAD, MAX_LEAD);
        let from = expected.saturating_sub(lead);
        let from = if from < MIN_SLEEP {
            Duration::ZERO
        } else {
            from
        };
        Some((from, expected + lead))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn us(n: u64) -> Duration {
        Duration::from_micros(n)
    }

    /// A pace that has seen these waits, oldest first.
    fn after(waits_us: &[u64]) -> Pace {
        let mut pace = Pace::new(WaitMode::Paced);
        for &w in waits_us {
            pace.record(us(w));
        }
        pace
    }

    #[test]
    fn the_window_opens_a_lead_before_the_expected_wait_and_closes_a_lead_after() {
        assert_eq!(after(&[]).polling_window(), None, "nothing to expect yet");
        // A short wait: the lead is the floor, and the window starts at once.
        assert_eq!(after(&[150]).polling_window(), Some((us(0), us(450))));
        // It would sleep less than 0.5 ms: it polls from the start.
        assert_eq!(after(&[700]).polling_window(), Some((us(0), us(1000))));
        // Sleeping 0.5 ms is long enough.
        assert_eq!(after(&[800]).polling_window(), Some((us(500), us(1100))));
        // 6 ms: an eighth of it.
        assert_eq!(after(&[6000]).polling_window(), Some((us(5250), us(6750))));
        // 40 ms: the ceiling.
        assert_eq!(
            after(&[40_000]).polling_window(),
            Some((us(38_000), us(42_000)))
        );
        // Beyond a second: not paced.
        assert_eq!(after(&[1_500_000]).polling_window(), None);
    }

    #[test]
    fn the_expected_wait_is_the_shortest_of_the_last_three() {
        // A fluid step with a factorisation (16 ms) between two without (4 ms): the next is
        // expected short.
        assert_eq!(
            after(&[4000, 16_000]).polling_window(),
            Some((us(3500), us(4500)))
        );
        // The short one has left the last three.
        let window = after(&[4000, 16_000, 16_000, 16_000]).polling_window();
        assert_eq!(window, Some((us(14_000), us(18_000))));
    }

    #[test]
    fn the_mode_is_read_from_its_two_names_and_anything_else_is_refused() {
        assert_eq!(WaitMode::parse(None), Ok(WaitMode::Paced));
        assert_eq!(WaitMode::parse(Some("paced")), Ok(WaitMode::Paced));
        assert_eq!(WaitMode::parse(Some("block")), Ok(WaitMode::Block));
        assert_eq!(WaitMode::parse(Some("spin")), Err("spin".to_owned()));
    }

    #[test]
    fn blocking_mode_never_polls() {
        let mut pace = Pace::new(WaitMode::Block);
        pace.record(us(500));
        assert_eq!(pace.polling_window(), None);
    }

    /// Sleeps through as many waits as `pace` backs off for, and returns how many.
    fn backed_off(pace: &mut Pace) -> u32 {
        let mut n = 0;
        while pace.polling_window().is_none() {
            pace.record(us(6000));
            n += 1;
            assert!(n <= 1024, "backs off for good");
        }
        n
    }

    #[test]
    fn contention_backs_off_32_waits_doubling_to_1024_and_free_polls_climb_back_down() {
        let mut pace = after(&[6000]);
        let mut ladder = Vec::new();
        for _ in 0..7 {
            pace.contended();
            ladder.push(backed_off(&mut pace));
        }
        assert_eq!(ladder, [32, 64, 128, 256, 512, 1024, 1024]);
        // Polling resumes with the window of the waits it slept through.
        assert_eq!(pace.polling_window(), Some((us(5250), us(6750))));
        // One wait polled without contention makes up for one contended yield.
        let mut pace = after(&[6000]);
        pace.contended();
        backed_off(&mut pace);
        pace.contended();
        assert_eq!(backed_off(&mut pace), 64);
        pace.polled_freely();
        pace.contended();
        assert_eq!(backed_off(&mut pace), 64, "one free poll made up for one");
    }
}
