//! `[domain]`: the simulation box and its periodic axes.

use serde::{Deserialize, Serialize};

#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSection {
    /// Lower corner, m.
    pub min_m: [f64; 3],
    /// Upper corner, m.
    pub max_m: [f64; 3],
    /// Periodic axes (x, y, z). The paper: y and z.
    #[serde(default)]
    pub periodic: [bool; 3],
}

impl DomainSection {
    /// Period length of each periodic axis, m.
    pub fn periods(&self) -> [Option<f64>; 3] {
        core::array::from_fn(|k| self.periodic[k].then(|| self.max_m[k] - self.min_m[k]))
    }
}
