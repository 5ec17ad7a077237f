//! What a DEM run spends its time on, phase by phase, and how often it evaluates each model:
//! the DEM's part of every run's cost breakdown (docs/RELIABILITY.md, "What run.json holds").
//!
//! One clock read closes a phase and opens the next ([`DemCost::split`]), four per DEM step
//! with contacts, walls and Coulomb, never one per pair or particle (what they cost:
//! docs/RELIABILITY.md, "What run.json holds"); the counters are sums the passes already branch
//! on. None of it feeds back into the physics.

use engine_kit::timing::{EngineCost, Phase};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// The DEM's phases, in the order the breakdown lists them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum DemPhase {
    /// The kicks and drifts of velocity Verlet, and each step's drag and force reset.
    Integration,
    /// Neighbour-list rebuilds (with the cell sort of the particles and the walls near each).
    NeighbourLists,
    /// Particle-particle contacts.
    Contacts,
    /// Particle-wall contacts.
    Walls,
    /// Both in one pass (one thread: each particle's walls in its pair loop).
    ContactsAndWalls,
    /// Coulomb repulsion (its cell list and pair sum when due, and adding the held forces).
    Coulomb,
    /// After the interval: the finiteness and domain checks, immobile particles, the outlet
    /// and inlet, insertion and the forces of the particles inserted.
    Boundaries,
    /// The DEM's CSV and VTK outputs.
    Output,
}

const PHASES: usize = 8;

impl DemPhase {
    fn name(self) -> &'static str {
        match self {
            DemPhase::Integration => "integration",
            DemPhase::NeighbourLists => "neighbour lists",
            DemPhase::Contacts => "contacts",
            DemPhase::Walls => "walls",
            DemPhase::ContactsAndWalls => "contacts and walls",
            DemPhase::Coulomb => "coulomb",
            DemPhase::Boundaries => "insertion and removal",
            DemPhase::Output => "output",
        }
    }

    const ALL: [DemPhase; PHASES] = [
        DemPhase::Integration,
        DemPhase::NeighbourLists,
        DemPhase::Contacts,
        DemPhase::Walls,
        DemPhase::ContactsAndWalls,
        DemPhase::Coulomb,
        DemPhase::Boundaries,
        DemPhase::Output,
    ];
}

/// How often the DEM evaluated each model over the run (this segment).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DemCounters {
    /// DEM steps.
    pub steps: u64,
    /// Particle pairs whose contact law was evaluated (touching, or attached across a gap).
    pub pair_contact_evaluations: u64,
    /// Particle-wall contacts whose law was evaluated.
    pub wall_contact_evaluations: u64,
    /// Evaluations of a cohesive law: pair contacts under JKR (paper eqs. 3-4) and wall
    /// contacts under the linear wall cohesion (paper eq. 14).
    pub cohesion_evaluations: u64,
    /// Neighbour-list rebuilds of the contact pass.
    pub neighbour_list_builds: u64,
    /// Coulomb pair evaluations (paper eq. 15): the pairs of neighbouring cells of the pass,
    /// each with its images, and the pairs of newly inserted particles.
    pub coulomb_pair_evaluations: u64,
    /// Builds of the Coulomb pass's cell list.
    pub coulomb_list_builds: u64,
}

/// The DEM's phase clock and counters.
#[derive(Debug, Clone)]
pub struct DemCost {
    /// When the phase under way began.
    lap: Instant,
    seconds: [Duration; PHASES],
    pub(crate) counters: DemCounters,
}

impl Default for DemCost {
    fn default() -> Self {
        Self {
            lap: Instant::now(),
            seconds: [Duration::ZERO; PHASES],
            counters: DemCounters::default(),
        }
    }
}

impl DemCost {
    /// Starts a phase now (at the start of an interval: what came before is not the DEM's).
    pub(crate) fn restart(&mut self) {
        self.lap = Instant::now();
    }

    /// Ends the phase under way as `phase`'s and starts the next.
    #[inline]
    pub(crate) fn split(&mut self, phase: DemPhase) {
        let now = Instant::now();
        self.seconds[phase as usize] += now - self.lap;
        self.lap = now;
    }

    /// Adds `d` to `phase` (timed apart from the interval, as the outputs).
    pub(crate) fn add(&mut self, phase: DemPhase, d: Duration) {
        self.seconds[phase as usize] += d;
    }

    pub fn counters(&self) -> DemCounters {
        self.counters
    }

    /// Wall time of a phase so far, s.
    pub(crate) fn seconds(&self, phase: DemPhase) -> f64 {
        self.seconds[phase as usize].as_secs_f64()
    }

    /// The breakdown for the step loop ([`engine_kit::timing`]): every phase the run went
    /// through (the walls apart from the contacts or with them, as it ran), each with its
    /// count, and every counter.
    pub fn report(&self) -> EngineCost {
        let c = &self.counters;
        let mut phases = Vec::new();
        for phase in DemPhase::ALL {
            let s = self.seconds(phase);
            // A phase the run never entered (a model the scene lacks, the walls when they went
            // with the contacts) is left out; its counters stay at zero.
            if s == 0.0 {
                continue;
            }
            let counted = |n: u64, what: &str| Phase::counted(phase.name(), s, n, what);
            let p = match phase {
                DemPhase::Integration => counted(c.steps, "DEM steps"),
                DemPhase::NeighbourLists => counted(c.neighbour_list_builds, "rebuilds"),
                DemPhase::Contacts => {
                    counted(c.pair_contact_evaluations, "pair contacts evaluated")
                }
                DemPhase::Walls => counted(c.wall_contact_evaluations, "wall contacts evaluated"),
                DemPhase::ContactsAndWalls => counted(
                    c.pair_contact_evaluations + c.wall_contact_evaluations,
                    "pair and wall contacts evaluated",
                ),
                DemPhase::Coulomb => counted(c.coulomb_pair_evaluations, "pair evaluations"),
                DemPhase::Boundaries | DemPhase::Output => Phase::timed(phase.name(), s),
            };
            phases.push(p);
        }
        let counters = BTreeMap::from(
            [
                ("dem_steps", c.steps),
                ("pair_contact_evaluations", c.pair_contact_evaluations),
                ("wall_contact_evaluations", c.wall_contact_evaluations),
                ("cohesion_evaluations", c.cohesion_evaluations),
                ("neighbour_list_builds", c.neighbour_list_builds),
                ("coulomb_pair_evaluations", c.coulomb_pair_evaluations),
                ("coulomb_list_builds", c.coulomb_list_builds),
            ]
            .map(|(k, v)| (k.to_owned(), v)),
        );
        // The particles go out within the exchange, whose time the loop counts as waiting.
        EngineCost {
            phases,
            counters,
            sending_s: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_share_the_time_between_phases_and_unused_contact_phases_are_left_out() {
        let mut cost = DemCost::default();
        cost.restart();
        std::thread::sleep(Duration::from_millis(5));
        cost.split(DemPhase::Coulomb);
        cost.split(DemPhase::Integration);
        cost.counters.coulomb_list_builds = 2;
        let report = cost.report();
        let names: Vec<&str> = report.phases.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["integration", "coulomb"]);
        assert!(report.phases[1].seconds >= 0.005);
        assert_eq!(report.counters["coulomb_list_builds"], 2);
    }
}
