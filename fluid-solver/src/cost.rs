//! What the fluid engine spends its time on, phase by phase, and how often it runs each part
//! of the flow model: the fluid's part of every run's cost breakdown (docs/RELIABILITY.md,
//! "What run.json holds").
//!
//! Two clock reads per phase and coupling step (the transient solver's own phase times,
//! `TransientSolver::times`, are summed in); nothing of it feeds back into the flow.

use crate::flow::PhaseTimes;
use engine_kit::timing::{EngineCost, Phase};
use std::collections::BTreeMap;
use std::time::Duration;

/// How often the finite-volume flow ran each of its parts over the run (this segment).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FlowCounters {
    /// Particle mappings onto the grid (two-way coupling only).
    pub mapping_calls: u64,
    /// Of those, the ones that took a new fluid fraction field.
    pub fluid_fraction_updates: u64,
    /// Coupling steps with a transient fluid step (none for a frozen flow after its steady
    /// solve).
    pub transient_steps: u64,
    /// Projection substeps of those steps: pressure solves.
    pub substeps: u64,
    /// Refactorisations of the pressure matrix in the coupling updates.
    pub refactorisations: u64,
    /// Solves with the pressure factor (`cholesky`): one per direct solve, one per
    /// preconditioning in CG. With the factorisations, what the pressure solve cost in units
    /// that do not depend on the machine's load.
    pub factor_solves: u64,
    /// CG iterations of the pressure solves (0 for direct solves).
    pub cg_iterations: u64,
}

/// The fluid engine's phase times and counters.
#[derive(Debug, Clone, Default)]
pub struct FluidCost {
    /// Mapping the particles onto the grid.
    pub mapping: Duration,
    /// The transient solver's phases, summed over the steps.
    pub coupling_update_s: f64,
    pub factorization_wait_s: f64,
    pub predictor_s: f64,
    pub pressure_s: f64,
    pub correction_s: f64,
    /// The rest of a fluid step: the stable step (CFL), the sampler's pressure gradients.
    pub step_rest_s: f64,
    /// Sampling the flow at the particles and writing the samples into the shared memory.
    pub sampling: Duration,
    /// Waking the DEM after the samples are sent: waiting, not the fluid's work
    /// (`EngineCost::sending_s`).
    pub sending: Duration,
    /// The fluid's CSV and VTK outputs, with the per-step balance checks and diagnostics.
    pub output: Duration,
    /// Particles sampled.
    pub samples: u64,
}

impl FluidCost {
    /// Adds one fluid step that took `total` of wall time, `times` of it in the solver's phases.
    pub fn add_step(&mut self, total: Duration, times: &PhaseTimes) {
        let inner = times.coupling_update_s + times.predictor_s + times.pressure_s;
        let inner = inner + times.correction_s + times.factorization_wait_s;
        self.coupling_update_s += times.coupling_update_s;
        self.factorization_wait_s += times.factorization_wait_s;
        self.predictor_s += times.predictor_s;
        self.pressure_s += times.pressure_s;
        self.correction_s += times.correction_s;
        self.step_rest_s += total.as_secs_f64() - inner;
    }

    /// The breakdown for the step loop ([`engine_kit::timing`]), with the flow's counters
    /// (`None`: a prescribed flow, which has no grid: only sampling and output).
    pub fn report(&self, flow: Option<&FlowCounters>) -> EngineCost {
        let mut phases = Vec::new();
        let c = flow.copied().unwrap_or_default();
        if flow.is_some() {
            phases.extend([
                Phase::counted(
                    "mapping",
                    self.mapping.as_secs_f64(),
                    c.mapping_calls,
                    "mappings",
                ),
                Phase::counted(
                    "coupling update",
                    self.coupling_update_s,
                    c.refactorisations,
                    "pressure refactorisations",
                ),
                // Only with `fluid_fraction_lag_steps`: the factorisations' thread was late.
                Phase::timed("factorisation wait", self.factorization_wait_s),
                Phase::counted(
                    "momentum predictor",
                    self.predictor_s,
                    c.substeps,
                    "fluid substeps",
                ),
                Phase::counted(
                    "pressure solve",
                    self.pressure_s,
                    c.substeps,
                    "pressure solves",
                ),
                Phase::timed("momentum correction", self.correction_s),
                Phase::counted(
                    "step, rest",
                    self.step_rest_s,
                    c.transient_steps,
                    "transient fluid steps",
                ),
            ]);
        }
        phases.push(Phase::counted(
            "sampling",
            self.sampling.as_secs_f64(),
            self.samples,
            "particles sampled",
        ));
        phases.push(Phase::timed("output", self.output.as_secs_f64()));
        // The solver's phases a frozen flow never enters are left out; the counters say so.
        phases.retain(|p| p.seconds > 0.0 || p.count.is_some_and(|n| n > 0));
        let counters = BTreeMap::from(
            [
                ("mapping_calls", c.mapping_calls),
                ("fluid_fraction_updates", c.fluid_fraction_updates),
                ("transient_steps", c.transient_steps),
                ("fluid_substeps", c.substeps),
                ("pressure_refactorisations", c.refactorisations),
                ("pressure_factor_solves", c.factor_solves),
                ("pressure_cg_iterations", c.cg_iterations),
                ("samples", self.samples),
            ]
            .map(|(k, v)| (k.to_owned(), v)),
        );
        EngineCost {
            phases,
            counters,
            sending_s: self.sending.as_secs_f64(),
        }
    }
}
