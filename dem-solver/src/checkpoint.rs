//! The DEM engine's checkpoint: what `--resume` needs to continue a run bit for bit, in the
//! container of [`coupling_protocol::checkpoint`] (written at the top of coupling step n,
//! before `Particles(n)` is sent).

use crate::output::OutputMarks;
use crate::simulation::state::DemState;
use coupling_protocol::checkpoint::{self, CheckpointError, CheckpointHeader, CHECKPOINT_DIR};
use coupling_protocol::{Role, Scene};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The DEM's state at the top of a coupling step, and where its outputs stood.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DemCheckpoint {
    pub simulation: DemState,
    pub output: OutputMarks,
    /// The settling figure's points so far (t, fall velocity, fall distance) and the first
    /// particle's starting height, m.
    pub settling: Vec<[f64; 3]>,
    pub z0_m: f64,
}

/// Writes the checkpoint of step `step` into `OUT/checkpoint/`; returns its path and size.
pub fn write(
    out: &Path,
    scene: &Scene,
    step: u64,
    state: &DemCheckpoint,
) -> Result<(PathBuf, u64), CheckpointError> {
    let header = CheckpointHeader {
        role: Role::Dem,
        case_hash: scene.hash(),
        step,
        time_s: step as f64 * scene.coupling.dt_fluid_s,
    };
    checkpoint::write(&out.join(CHECKPOINT_DIR), &header, state)
}

/// Reads the DEM checkpoint `--resume PATH` names (a file, or an output folder's newest
/// complete pair); returns its step and state.
pub fn read(path: &Path, scene: &Scene) -> Result<(u64, DemCheckpoint), CheckpointError> {
    let file = checkpoint::resolve(path, Role::Dem)?;
    let (header, state) = checkpoint::read(&file, Role::Dem, scene.hash())?;
    tracing::info!(
        step = header.step,
        time_s = header.time_s,
        "resuming from {}",
        file.display()
    );
    Ok((header.step, state))
}
