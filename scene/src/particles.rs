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
    /// Initial velocity of every particle, m/s, unless `velocities_m_s` gives each its own.
    #[serde(default)]
    pub initial_velocity_m_s: [f64; 3],
    /// Initial velocity of each particle, m/s: one entry per `positions_m`, in order. Absent:
    /// `initial_velocity_m_s` for every particle (which must then be left at zero: the scene
    /// says each velocity once). Read it through [`Self::initial_velocity_of`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocities_m_s: Option<Vec<[f64; 3]>>,
    /// Initial angular velocity of each particle, rad/s: one entry per `positions_m`, in
    /// order. Absent: every particle starts without spin. Read it through
    /// [`Self::initial_angular_velocity_of`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_velocities_rad_s: Option<Vec<[f64; 3]>>,
}

impl ParticlesSection {
    /// The initial velocity of the particle at `positions_m[i]`, m/s: its entry of
    /// `velocities_m_s`, or `initial_velocity_m_s`.
    pub fn initial_velocity_of(&self, i: usize) -> [f64; 3] {
        self.velocities_m_s
            .as_ref()
            .and_then(|v| v.get(i).copied())
            .unwrap_or(self.initial_velocity_m_s)
    }

    /// The initial angular velocity of the particle at `positions_m[i]`, rad/s: its entry of
    /// `angular_velocities_rad_s`, or zero.
    pub fn initial_angular_velocity_of(&self, i: usize) -> [f64; 3] {
        self.angular_velocities_rad_s
            .as_ref()
            .and_then(|w| w.get(i).copied())
            .unwrap_or([0.0; 3])
    }
}
