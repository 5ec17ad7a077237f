//! `[output]`: output intervals, recordings, figures, checkpoints.

use serde::{Deserialize, Serialize};

#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Interval between output rows and snapshots, seconds. 0 writes every coupling step.
    #[serde(default)]
    pub interval_s: f64,
    /// Record every exchanged message to `exchange.rec` in the output folder.
    #[serde(default)]
    pub record_exchange: bool,
    /// Interval between VTK particle snapshots, seconds. Default: `interval_s`.
    #[serde(default)]
    pub snapshot_interval_s: Option<f64>,
    /// Draw `settling.png`: the first particle's velocity and displacement against paper
    /// eq. 23 integrated for the scene's drag law (the paper's Figure 2b).
    #[serde(default)]
    pub settling_figure: bool,
    /// Interval between checkpoints of both engines (`OUT/checkpoint/`, for `--resume`),
    /// seconds: a whole number of coupling steps. 0 or absent: no checkpoints (our default: a
    /// short run is cheaper to repeat than to checkpoint).
    #[serde(default)]
    pub checkpoint_interval_s: f64,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self {
            interval_s: 0.0,
            record_exchange: false,
            snapshot_interval_s: None,
            settling_figure: false,
            checkpoint_interval_s: 0.0,
        }
    }
}
