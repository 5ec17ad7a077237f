//! `[expect]`: what a scene of the extremes suite (`cases/extremes/`) is expected to do. Read
//! only by that suite's test (`tests/tests/extremes.rs`); the engines and the runner ignore it.

use serde::{Deserialize, Serialize};

/// The outcome a scene declares for itself (`expect.outcome`).
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// The run finishes (exit 0) with every invariant holding: no value that is not finite in
    /// any output, no particle faster than `expect.max_speed_m_s`, the particles counted
    /// exactly (inserted = in the model + exited through the outlet + exited upstream), the
    /// fluid's momentum balance within 1e-10 every step.
    Runs,
    /// The runner refuses the scene before any engine starts (the scene's validation).
    Refused,
    /// An engine stops the run, at its start or during it, with an error naming the cause.
    Stops,
}

/// What the extremes suite checks of a run of this scene. Ignored by the engines and the
/// runner.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectSection {
    /// `"runs"`, `"refused"` or `"stops"`.
    pub outcome: Outcome,
    /// A fragment of the error the run must end with (`"refused"` and `"stops"` only, where it
    /// is required).
    #[serde(default)]
    pub message: Option<String>,
    /// How long the suite runs the scene, s (the runner's `--duration`). Default: the scene's
    /// `run.end_time_s`. Must be a whole number of fluid steps.
    #[serde(default)]
    pub end_time_s: Option<f64>,
    /// The fastest a particle may move at any output time, m/s (`"runs"` only, where it is
    /// required): bounds the kinetic energy. The scene's comment says where it comes from.
    #[serde(default)]
    pub max_speed_m_s: Option<f64>,
}
