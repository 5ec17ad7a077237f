//! The scene file: the single source of truth for a run. Both engines read the same TOML file;
//! the handshake compares a hash of what each of them parsed.
//!
//! Loading validates every value and names the file, line and key of what is wrong.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Standard gravity, m/s^2 (CGPM 1901 conventional value).
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub run: RunSection,
    pub coupling: CouplingSection,
    pub fluid: FluidSection,
    pub particles: ParticlesSection,
    #[serde(default)]
    pub output: OutputSection,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// Short name of the scene, used for output folders.
    pub name: String,
    /// Simulated end time, seconds. Must be a whole number of fluid steps.
    pub end_time_s: f64,
    /// Gravitational acceleration, m/s^2. Default: standard gravity along -z.
    #[serde(default = "default_gravity")]
    pub gravity_m_s2: [f64; 3],
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -STANDARD_GRAVITY_M_S2]
}

/// How the drag force is applied during the DEM substeps of one coupling interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DragUpdate {
    /// The drag force received from the fluid is held constant for the whole interval.
    #[default]
    Interval,
    /// Drag is re-evaluated every DEM substep from the received fluid sample,
    /// F = K_D (u - v(t)) (FLUENT-EDEM style).
    Substep,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSection {
    /// Fluid (coupling) time step, seconds. The paper: 1e-5 s.
    pub dt_fluid_s: f64,
    /// DEM time step, seconds. The paper: 1e-7 s.
    pub dt_dem_s: f64,
    /// DEM steps per fluid step; must satisfy dt_fluid_s = substeps * dt_dem_s.
    pub substeps: u64,
    #[serde(default)]
    pub drag_update: DragUpdate,
    /// Drag law used by the fluid engine (see `drag::DragLaw`).
    #[serde(default)]
    pub drag_law: crate::drag::DragLaw,
    /// Longest wait for the peer's next message, seconds. Default 60.
    #[serde(default = "default_timeout")]
    pub timeout_s: f64,
    /// Longest wait for the peer to start and shake hands, seconds. Default 30.
    #[serde(default = "default_connect_timeout")]
    pub connect_timeout_s: f64,
}

fn default_timeout() -> f64 {
    60.0
}

fn default_connect_timeout() -> f64 {
    30.0
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSection {
    /// Water at 20 C by default: 998.2 kg/m^3 (the paper's Table 3).
    pub density_kg_m3: f64,
    /// Dynamic viscosity, Pa s. Water: 0.001 (the paper's Table 3).
    pub viscosity_pa_s: f64,
    /// The prescribed flow field used by the `prescribed-flow` engine.
    #[serde(default)]
    pub flow: PrescribedFlow,
}

/// An analytic flow field, for one-way coupling without CFD.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum PrescribedFlow {
    /// The same velocity everywhere.
    Uniform { velocity_m_s: [f64; 3] },
    /// Simple shear: u_x = rate * (z - z0).
    Shear { rate_1_s: f64, z0_m: f64 },
}

impl Default for PrescribedFlow {
    fn default() -> Self {
        PrescribedFlow::Uniform { velocity_m_s: [0.0; 3] }
    }
}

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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Interval between output rows and snapshots, seconds. 0 writes every coupling step.
    #[serde(default)]
    pub interval_s: f64,
    /// Record every exchanged message to `exchange.rec` in the output folder.
    #[serde(default)]
    pub record_exchange: bool,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self { interval_s: 0.0, record_exchange: false }
    }
}

/// What went wrong loading a scene. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: cannot read the case file: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}:{line}:{column}: {message}")]
    Parse { path: PathBuf, line: usize, column: usize, message: String },
    #[error("{path}: `{key}` = {value}: {reason}")]
    Invalid { path: PathBuf, key: String, value: String, reason: String },
}

impl Scene {
    /// Reads, parses and validates a scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| SceneError::Io { path: path.to_owned(), source })?;
        Self::parse(&text, path)
    }

    /// Parses and validates scene text; `path` is only used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Scene, SceneError> {
        let scene: Scene = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map(|s| line_column(text, s.start)).unwrap_or((1, 1));
            SceneError::Parse {
                path: path.to_owned(),
                line,
                column,
                message: e.message().trim().to_owned(),
            }
        })?;
        scene.validate(path)?;
        Ok(scene)
    }

    /// Replaces the end time (the runner's `--duration`), re-validating it.
    pub fn with_end_time(mut self, end_time_s: f64, path: &Path) -> Result<Scene, SceneError> {
        self.run.end_time_s = end_time_s;
        self.validate(path)?;
        Ok(self)
    }

    /// Number of coupling steps from t = 0 to the end time.
    pub fn coupling_steps(&self) -> u64 {
        (self.run.end_time_s / self.coupling.dt_fluid_s).round() as u64
    }

    /// Number of coupling steps between output rows (at least 1).
    pub fn output_every_steps(&self) -> u64 {
        ((self.output.interval_s / self.coupling.dt_fluid_s).round() as u64).max(1)
    }

    /// Stable 64-bit hash of the parsed scene (after overrides). Two engines that parsed the same
    /// file with the same overrides get the same hash; any value that differs changes it.
    pub fn hash(&self) -> u64 {
        let bytes = bincode::serde::encode_to_vec(self, bincode::config::standard())
            .expect("a scene always encodes");
        xxhash_rust::xxh3::xxh3_64(&bytes)
    }

    fn validate(&self, path: &Path) -> Result<(), SceneError> {
        let check = Check { path };
        let c = &self.coupling;
        check.positive("run.end_time_s", self.run.end_time_s)?;
        check.finite3("run.gravity_m_s2", &self.run.gravity_m_s2)?;
        check.positive("coupling.dt_fluid_s", c.dt_fluid_s)?;
        check.positive("coupling.dt_dem_s", c.dt_dem_s)?;
        if c.substeps == 0 {
            return Err(check.invalid("coupling.substeps", 0, "must be at least 1"));
        }
        let implied = c.substeps as f64 * c.dt_dem_s;
        if (implied - c.dt_fluid_s).abs() > 1e-9 * c.dt_fluid_s {
            return Err(check.invalid(
                "coupling.dt_fluid_s",
                c.dt_fluid_s,
                &format!(
                    "must equal coupling.substeps * coupling.dt_dem_s = {} * {} = {}",
                    c.substeps,
                    c.dt_dem_s,
                    crate::handshake::short(implied)
                ),
            ));
        }
        let steps = self.run.end_time_s / c.dt_fluid_s;
        if (steps - steps.round()).abs() > 1e-6 || steps.round() < 1.0 {
            return Err(check.invalid(
                "run.end_time_s",
                self.run.end_time_s,
                &format!("must be a whole number (>= 1) of fluid steps of {} s", c.dt_fluid_s),
            ));
        }
        check.positive("coupling.timeout_s", c.timeout_s)?;
        check.positive("coupling.connect_timeout_s", c.connect_timeout_s)?;
        check.positive("fluid.density_kg_m3", self.fluid.density_kg_m3)?;
        check.positive("fluid.viscosity_pa_s", self.fluid.viscosity_pa_s)?;
        match &self.fluid.flow {
            PrescribedFlow::Uniform { velocity_m_s } => {
                check.finite3("fluid.flow.velocity_m_s", velocity_m_s)?
            }
            PrescribedFlow::Shear { rate_1_s, z0_m } => {
                check.finite("fluid.flow.rate_1_s", *rate_1_s)?;
                check.finite("fluid.flow.z0_m", *z0_m)?;
            }
        }
        let p = &self.particles;
        check.positive("particles.diameter_m", p.diameter_m)?;
        check.positive("particles.density_kg_m3", p.density_kg_m3)?;
        if p.capacity == 0 {
            return Err(check.invalid("particles.capacity", 0, "must be at least 1"));
        }
        if p.positions_m.len() as u64 > p.capacity {
            return Err(check.invalid(
                "particles.capacity",
                p.capacity,
                &format!("is smaller than the {} initial positions", p.positions_m.len()),
            ));
        }
        for (i, x) in p.positions_m.iter().enumerate() {
            check.finite3(&format!("particles.positions_m[{i}]"), x)?;
        }
        check.finite3("particles.initial_velocity_m_s", &p.initial_velocity_m_s)?;
        if !(self.output.interval_s >= 0.0 && self.output.interval_s.is_finite()) {
            return Err(check.invalid("output.interval_s", self.output.interval_s, "must be >= 0"));
        }
        Ok(())
    }
}

struct Check<'a> {
    path: &'a Path,
}

impl Check<'_> {
    fn invalid(&self, key: &str, value: impl std::fmt::Display, reason: &str) -> SceneError {
        SceneError::Invalid {
            path: self.path.to_owned(),
            key: key.to_owned(),
            value: value.to_string(),
            reason: reason.to_owned(),
        }
    }

    fn positive(&self, key: &str, value: f64) -> Result<(), SceneError> {
        if value > 0.0 && value.is_finite() {
            Ok(())
        } else {
            Err(self.invalid(key, value, "must be a finite number > 0"))
        }
    }

    fn finite(&self, key: &str, value: f64) -> Result<(), SceneError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(self.invalid(key, value, "must be finite"))
        }
    }

    fn finite3(&self, key: &str, v: &[f64; 3]) -> Result<(), SceneError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.invalid(key, format!("{v:?}"), "every component must be finite"))
        }
    }
}

/// 1-based line and column of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = crate::test_support::MINIMAL_SCENE;
    const _UNUSED: &str = r#"
[run]
name = "t"
end_time_s = 1e-4

[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100

[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001

[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 4
positions_m = [[0.0, 0.0, 0.0]]
"#;

    fn parse(text: &str) -> Result<Scene, SceneError> {
        Scene::parse(text, Path::new("case.toml"))
    }

    #[test]
    fn minimal_scene_loads_with_defaults() {
        let s = parse(MINIMAL).unwrap();
        assert_eq!(s.coupling_steps(), 10);
        assert_eq!(s.run.gravity_m_s2[2], -STANDARD_GRAVITY_M_S2);
        assert_eq!(s.output_every_steps(), 1);
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let text = MINIMAL.replace("capacity = 4", "capacity = 4\ncolour = \"red\"");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.starts_with("case.toml:19:"), "{msg}");
        assert!(msg.contains("unknown field `colour`"), "{msg}");
    }

    #[test]
    fn malformed_toml_names_the_line() {
        let text = MINIMAL.replace("substeps = 100", "substeps = = 100");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.starts_with("case.toml:9:"), "{msg}");
    }

    #[test]
    fn missing_key_is_named() {
        let text = MINIMAL.replace("viscosity_pa_s = 0.001", "");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.contains("viscosity_pa_s"), "{msg}");
    }

    #[test]
    fn out_of_range_values_name_key_and_value() {
        let cases = [
            ("diameter_m = 20e-6", "diameter_m = -1.0", "particles.diameter_m` = -1"),
            ("dt_dem_s = 1e-7", "dt_dem_s = 2e-7", "coupling.dt_fluid_s` = 0.00001"),
            ("end_time_s = 1e-4", "end_time_s = 1.5e-5", "run.end_time_s"),
            ("capacity = 4", "capacity = 0", "particles.capacity` = 0"),
        ];
        for (from, to, expected) in cases {
            let msg = parse(&MINIMAL.replace(from, to)).unwrap_err().to_string();
            assert!(msg.contains(expected), "{to}: {msg}");
        }
    }

    #[test]
    fn hash_changes_with_any_value_and_not_with_formatting() {
        let a = parse(MINIMAL).unwrap();
        let b = parse(&MINIMAL.replace("capacity = 4", "capacity   =   4 # same")).unwrap();
        let c = parse(&MINIMAL.replace("capacity = 4", "capacity = 5")).unwrap();
        assert_eq!(a.hash(), b.hash());
        assert_ne!(a.hash(), c.hash());
    }
}
