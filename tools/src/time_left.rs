//! The time a run still needs, from the progress it reports.
//!
//! A coupled step costs more as particles fill the domain, so the rate of the last few seconds
//! says little about the rest of the run, and on a shared machine it jumps with every other job.
//! [`TimeLeft`] fits the cost of one coupling step as `a + b N` (N: particles in the domain)
//! over every interval of the run so far, weighted by its steps, extrapolates N over the steps
//! still ahead at the rate it grew over the last [`GROWTH_WINDOW_S`] (up to the scene's
//! capacity), and sums the cost over those steps. A run whose particle count levels off below
//! the capacity is overestimated while N still grows, less and less as its growth slows; in
//! the first quarter of a run the slope is still uncertain (see the tests for how much).

use std::collections::VecDeque;

/// Wall time over which the growth of the particle count is measured, s.
pub const GROWTH_WINDOW_S: f64 = 60.0;

/// Least wall time between two readings the fit keeps, s: readings closer than this are
/// merged, so that a long run keeps a bounded number of intervals.
const MIN_INTERVAL_S: f64 = 1.0;

/// One reading of the progress file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    pub wall_s: f64,
    pub step: u64,
    pub particles: u64,
}

/// Estimates the wall time left from successive [`Reading`]s.
#[derive(Debug, Clone)]
pub struct TimeLeft {
    capacity: f64,
    /// The last kept reading.
    last: Option<Reading>,
    /// Weighted sums of the fit over the kept intervals: weight (steps), sum of w N, w N^2,
    /// w c and w c N, with c the wall time per step and N the mean particle count.
    sums: [f64; 5],
    /// Recent readings, for the growth of N.
    recent: VecDeque<Reading>,
}

impl TimeLeft {
    /// `capacity`: the largest particle count the scene allows.
    pub fn new(capacity: u64) -> Self {
        Self {
            capacity: capacity as f64,
            last: None,
            sums: [0.0; 5],
            recent: VecDeque::new(),
        }
    }

    /// Takes a reading (ignored if no step passed since the last one kept).
    pub fn add(&mut self, r: Reading) {
        if let Some(last) = self.last {
            if r.step <= last.step || r.wall_s - last.wall_s < MIN_INTERVAL_S {
                return;
            }
            let w = (r.step - last.step) as f64;
            let cost = (r.wall_s - last.wall_s) / w;
            let n = 0.5 * (r.particles + last.particles) as f64;
            for (s, v) in self.sums.iter_mut().zip([1.0, n, n * n, cost, cost * n]) {
                *s += w * v;
            }
        }
        self.last = Some(r);
        self.recent.push_back(r);
        while self.recent.len() > 2 && r.wall_s - self.recent[1].wall_s > GROWTH_WINDOW_S {
            self.recent.pop_front();
        }
    }

    /// Wall time per coupling step at `n` particles, s: the fitted `a + b n`, or the mean cost
    /// when the particle count has not varied enough to tell `b` (or `b` comes out negative).
    fn cost_at(&self, n: f64) -> Option<f64> {
        let [w, sn, snn, sc, scn] = self.sums;
        if w <= 0.0 {
            return None;
        }
        let mean_c = sc / w;
        let mean_n = sn / w;
        let var_n = snn / w - mean_n * mean_n;
        // Below one particle of spread the slope is noise.
        if var_n < 1.0 {
            return Some(mean_c);
        }
        let b = (scn / w - mean_n * mean_c) / var_n;
        if b <= 0.0 {
            return Some(mean_c);
        }
        let a = mean_c - b * mean_n;
        Some((a + b * n).max(0.0))
    }

    /// Wall time left for the steps up to `steps`, s; `None` before two readings.
    pub fn estimate(&self, steps: u64) -> Option<f64> {
        let last = self.last?;
        let ahead = steps.saturating_sub(last.step) as f64;
        let first = self.recent.front()?;
        let growth = if last.step > first.step {
            (last.particles as f64 - first.particles as f64) / (last.step - first.step) as f64
        } else {
            0.0
        };
        // The mean particle count over the steps ahead: N growing (or shrinking) linearly
        // until it reaches the capacity (or zero), then staying there. The cost is linear in
        // N, so the cost at the mean is the mean cost.
        let now = last.particles as f64;
        let bound = if growth > 0.0 { self.capacity } else { 0.0 };
        let to_bound = if growth != 0.0 {
            ((bound - now) / growth).clamp(0.0, ahead)
        } else {
            ahead
        };
        let n_mean = if ahead > 0.0 {
            let reached = now + growth * to_bound;
            (0.5 * (now + reached) * to_bound + bound * (ahead - to_bound)) / ahead
        } else {
            now
        };
        Some(ahead * self.cost_at(n_mean)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run whose step costs 1 ms + 2 us per particle, particles inserted at 0.01 per step
    /// up to the capacity of 1000, read every 2000 steps: the readings, the true wall time of
    /// each, and the run's total. With `jitter` the machine's speed changes every 1000 steps
    /// by up to +-20 % (other jobs), deterministically.
    fn run(jitter: bool) -> (Vec<Reading>, Vec<f64>, f64) {
        let cost = |n: f64| 1e-3 + 2e-6 * n;
        let particles = |step: u64| (step as f64 * 0.01).min(1000.0);
        let steps = 200_000u64;
        let (mut readings, mut walls) = (Vec::new(), Vec::new());
        let (mut wall, mut step) = (0.0, 0u64);
        let mut i = 0u64;
        while step < steps {
            let next = (step + 1000).min(steps);
            let load = if jitter {
                1.0 + 0.2 * ((i * 7919 % 11) as f64 / 5.0 - 1.0)
            } else {
                1.0
            };
            wall += load * (step..next).map(|s| cost(particles(s))).sum::<f64>();
            step = next;
            i += 1;
            if step % 2000 == 0 {
                readings.push(Reading {
                    wall_s: wall,
                    step,
                    particles: particles(step) as u64,
                });
                walls.push(wall);
            }
        }
        (readings, walls, wall)
    }

    /// The worst error of an estimate over the run, from a quarter of it on, as a fraction of
    /// the whole run's wall time. (Earlier, with the particle count still low, a +-20 % load
    /// noise can double the fitted slope: the estimate is then off by up to a fifth.)
    fn worst_error(jitter: bool, estimate: impl Fn(&[Reading], u64) -> f64) -> f64 {
        let (readings, walls, total) = run(jitter);
        let steps = readings.last().unwrap().step;
        (readings.len() / 4..readings.len() - 1)
            .map(|k| (estimate(&readings[..=k], steps) - (total - walls[k])).abs() / total)
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_estimate_follows_the_growing_cost_and_ignores_a_noisy_clock() {
        let fitted = |readings: &[Reading], steps: u64| {
            let mut t = TimeLeft::new(1000);
            readings.iter().for_each(|r| t.add(*r));
            t.estimate(steps).unwrap()
        };
        // The rate of the last interval alone, as the display had it.
        let last_interval = |readings: &[Reading], steps: u64| {
            let (a, b) = (readings[readings.len() - 2], readings[readings.len() - 1]);
            (steps - b.step) as f64 * (b.wall_s - a.wall_s) / (b.step - a.step) as f64
        };
        let exact = worst_error(false, fitted);
        assert!(exact < 0.02, "no jitter: worst error {exact:.3} of the run");
        let noisy = worst_error(true, fitted);
        let naive = worst_error(true, last_interval);
        assert!(noisy < 0.1, "jitter: worst error {noisy:.3} of the run");
        assert!(
            naive > 3.0 * noisy,
            "jitter: last interval {naive:.3}, fitted {noisy:.3}"
        );
    }

    #[test]
    fn a_rate_from_the_last_interval_alone_would_be_far_off() {
        // The reason for the fit: at 10 % of the run, the cost per step of the last interval
        // times the steps ahead misses the growth of the particle count.
        let (readings, walls, total) = run(false);
        let steps = readings.last().unwrap().step;
        let k = readings.len() / 10;
        let (a, b) = (readings[k - 1], readings[k]);
        let naive = (steps - b.step) as f64 * (b.wall_s - a.wall_s) / (b.step - a.step) as f64;
        let mut t = TimeLeft::new(1000);
        readings[..=k].iter().for_each(|r| t.add(*r));
        let truth = total - walls[k];
        let fitted = t.estimate(steps).unwrap();
        assert!(
            (naive - truth).abs() > 0.3 * truth,
            "naive {naive}, truth {truth}"
        );
        assert!(
            (fitted - truth).abs() < 0.1 * truth,
            "fitted {fitted}, truth {truth}"
        );
    }

    #[test]
    fn no_estimate_before_a_reading_and_none_left_at_the_end() {
        let mut t = TimeLeft::new(10);
        assert_eq!(t.estimate(100), None);
        t.add(Reading {
            wall_s: 0.0,
            step: 0,
            particles: 0,
        });
        assert_eq!(t.estimate(100), None);
        t.add(Reading {
            wall_s: 2.0,
            step: 100,
            particles: 0,
        });
        assert_eq!(t.estimate(100), Some(0.0));
    }
}
