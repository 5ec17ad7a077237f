//! The scenes the unit tests start from.

use crate::{Scene, SceneError};
use std::path::Path;

pub(crate) const MINIMAL: &str = r#"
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

pub(crate) fn parse(text: &str) -> Result<Scene, SceneError> {
    Scene::parse(text, Path::new("case.toml"))
}

pub(crate) const MATERIAL: &str = "\n[dem.material]\nshear_modulus_pa = 1e7\npoisson_ratio = 0.25\nrestitution = 0.55\nfriction = 0.8\n";
