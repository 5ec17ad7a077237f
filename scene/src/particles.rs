//! `[particles]`: size, density, capacity and the initial particles.

use serde::{Deserialize, Serialize};

#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticlesSection {
    /// Particle diameter, metres. The paper: 20e-6.
    pub diameter_m: f64,
    /// Particle density, kg/m^3. The paper: 2600.
    pub density_kg_m3: f64,
    /// Most particles the run may ever hold; sizes the shared-memory segments.
    pub capacity: u64,
    /// Initial particle centres, metres.
    #[serde(default)]
    pub positions_m: Vec<[f64; 3]>,
    /// Initial velocity of every particle, m/s.
    #[serde(default)]
    pub initial_velocity_m_s: [f64; 3],
}
