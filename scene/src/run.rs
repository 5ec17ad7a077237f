//! `[run]`: the scene's name, end time and gravity.

use crate::STANDARD_GRAVITY_M_S2;
use serde::{Deserialize, Serialize};

#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// Short name of the scene, used for output folders and the run id: 1-64 characters from
    /// A-Z a-z 0-9 - _ . starting with a letter or digit.
    pub name: String,
    /// Simulated end time, seconds. Must be a whole number of fluid steps.
    pub end_time_s: f64,
    /// Gravitational acceleration, m/s^2. Default: standard gravity along -z. The range is
    /// that of its magnitude.
    #[serde(default = "default_gravity")]
    pub gravity_m_s2: [f64; 3],
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -STANDARD_GRAVITY_M_S2]
}
