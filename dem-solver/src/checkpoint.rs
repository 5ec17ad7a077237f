//! The DEM engine's checkpoint: what `--resume` needs to continue a run bit for bit, in the
//! container of [`engine_kit::checkpoint`] (written at the top of coupling step n,
//! before `Particles(n)` is sent).

use crate::output::OutputMarks;
use crate::simulation::state::DemState;
use serde::{Deserialize, Serialize};

/// The DEM's state at the top of a coupling step, and where its outputs stood.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DemCheckpoint {
    pub simulation: DemState,
    pub output: OutputMarks,
}
