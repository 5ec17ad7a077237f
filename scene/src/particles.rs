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
    /// Diameter of each initial particle, m: one entry per `positions_m`, in order. Absent:
    /// `diameter_m` for every particle (inserted particles always take `diameter_m`). Read it
    /// through [`Self::diameter_of`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diameters_m: Option<Vec<f64>>,
    /// Material of each initial particle by name (`[[dem.materials]]`, or `"default"` for
    /// `[dem.material]` with `density_kg_m3`): one entry per `positions_m`, in order. Absent:
    /// every particle is of the default material, as inserted particles are.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub materials: Option<Vec<String>>,
    /// The initial particles from a CSV file instead (path relative to the scene file's
    /// folder): a header line naming the columns, then one particle a line. Columns `x`, `y`,
    /// `z` (m) are required; `vx`, `vy`, `vz` (m/s), `wx`, `wy`, `wz` (rad/s), `diameter`
    /// (m) and `material` (a name) optional, in any order; lines starting with `#` and blank
    /// lines are skipped. Fills `positions_m` and the per-particle keys, which the scene must
    /// then leave out; the case hash covers the file's bytes. An error names the file and line.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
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

    /// The diameter of the particle at `positions_m[i]`, m: its entry of `diameters_m`, or
    /// `diameter_m`.
    pub fn diameter_of(&self, i: usize) -> f64 {
        self.diameters_m
            .as_ref()
            .and_then(|d| d.get(i).copied())
            .unwrap_or(self.diameter_m)
    }

    /// The largest diameter of any particle, initial or inserted (`diameter_m`), m.
    pub fn largest_diameter_m(&self) -> f64 {
        self.diameters_m
            .iter()
            .flatten()
            .fold(self.diameter_m, |a, &b| a.max(b))
    }

    /// The material name of the particle at `positions_m[i]`: its entry of `materials`, or
    /// `"default"`.
    pub fn material_of(&self, i: usize) -> &str {
        self.materials
            .as_ref()
            .and_then(|m| m.get(i))
            .map_or(crate::DEFAULT_MATERIAL, String::as_str)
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
