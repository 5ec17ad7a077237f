//! Named speed-for-accuracy profiles (docs/TRADEOFFS.md, "Profiles"): a small TOML file of
//! the numerical knobs the trade study measured, laid over a scene by the runner's
//! `--profile` (and `reproduce-paper --profile`, `trade-study`'s `profile = ` points).
//!
//! A profile changes how accurately a scene is computed, never what it simulates, so it may
//! set only the keys of [`KNOBS`]; anything else is refused, naming the key. A knob of a model
//! the scene does not have (the Coulomb refresh of an uncharged scene, the fluid keys of a dry
//! one) is left out rather than switching the model on.
//!
//! The runner writes the profiled scene, the scene with its `base` laid in and the profile
//! over both, into the run's folder ([`PROFILED_SCENE`]) and gives that file to the engines, so
//! the case hash covers the profile and a run can be resumed only with the same profile.

use crate::trade::set_dotted;
use cfddem_scene::{Scene, SceneError};
use std::path::{Path, PathBuf};

/// The profiled scene's file name inside a run folder.
pub const PROFILED_SCENE: &str = "scene-profiled.toml";

/// The keys a profile may set (dotted), with the table that must exist in the scene for the
/// key to apply (the model it tunes).
pub const KNOBS: &[(&str, &str)] = &[
    // The steps of a coupled scene: a dry scene's DEM step is its own (an impact's).
    ("coupling.dt_fluid_s", "fluid"),
    ("coupling.dt_dem_s", "fluid"),
    ("coupling.substeps", "fluid"),
    ("coupling.fluid_fraction_tolerance", "fluid"),
    ("coupling.drag_update", "fluid"),
    ("coupling.scheme", "fluid"),
    ("coupling.mapping_half_width_m", "fluid"),
    ("coupling.connect_timeout_s", "fluid"),
    ("fluid.finite_volume.cell_size_m", "fluid.finite_volume"),
    ("fluid.finite_volume.pressure_solver", "fluid.finite_volume"),
    (
        "fluid.finite_volume.fluid_fraction_lag_steps",
        "fluid.finite_volume",
    ),
    ("dem.coulomb.refresh_every_steps", "dem.coulomb"),
];

#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    #[error("--profile {name}: no profile of that name (looked for {tried}); give a profile file's path, or one of the names in cases/profiles/")]
    NotFound { name: String, tried: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error(transparent)]
    Scene(#[from] SceneError),
}

/// A profile file read and checked.
#[derive(Debug, Clone)]
pub struct Profile {
    /// The name users give (`fast`), or the file's stem.
    pub name: String,
    pub path: PathBuf,
    /// (dotted key, value) in the file's order.
    pub keys: Vec<(String, toml::Value)>,
}

impl Profile {
    /// A profile by name (`paper`, `paper-parallel`, `fast`, `accurate`: `profiles/NAME.toml`
    /// in the scene's folder or one above it, then `cases/profiles/` of the working folder) or
    /// by path (an argument with a `/` or ending in `.toml`).
    pub fn find(name_or_path: &str, scene: &Path) -> Result<Profile, ProfileError> {
        let path = if name_or_path.contains('/') || name_or_path.ends_with(".toml") {
            PathBuf::from(name_or_path)
        } else {
            let file = format!("{name_or_path}.toml");
            let mut tried: Vec<PathBuf> = scene
                .parent()
                .into_iter()
                .flat_map(Path::ancestors)
                .take(3)
                .map(|d| d.join("profiles").join(&file))
                .collect();
            tried.push(Path::new("cases").join("profiles").join(&file));
            match tried.iter().find(|p| p.is_file()) {
                Some(p) => p.clone(),
                None => {
                    return Err(ProfileError::NotFound {
                        name: name_or_path.to_owned(),
                        tried: tried
                            .iter()
                            .map(|p| p.display().to_string())
                            .collect::<Vec<_>>()
                            .join(", "),
                    })
                }
            }
        };
        Self::read(&path)
    }

    /// Reads a profile file, refusing any key that is not one of [`KNOBS`].
    pub fn read(path: &Path) -> Result<Profile, ProfileError> {
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io {
            path: path.to_owned(),
            source,
        })?;
        let invalid = |message: String| ProfileError::Invalid {
            path: path.to_owned(),
            message,
        };
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| invalid(e.to_string()))?;
        let mut keys = Vec::new();
        flatten("", &table, &mut keys);
        if keys.is_empty() {
            return Err(invalid(
                "sets no key: a profile sets at least one knob".into(),
            ));
        }
        if let Some((key, _)) = keys
            .iter()
            .find(|(k, _)| !KNOBS.iter().any(|(n, _)| n == k))
        {
            return Err(invalid(format!(
                "`{key}` is not a speed knob a profile may set (a profile changes how accurately a scene is computed, not what it simulates); the knobs: {}",
                KNOBS.iter().map(|(k, _)| *k).collect::<Vec<_>>().join(", ")
            )));
        }
        let name = path.file_stem().map_or_else(
            || "profile".to_owned(),
            |s| s.to_string_lossy().into_owned(),
        );
        Ok(Profile {
            name,
            path: path.to_owned(),
            keys,
        })
    }

    /// The scene `scene` with this profile laid over it, as the text of a self-contained scene
    /// file (its `base` laid in, a particle file's path made absolute), and the keys left out
    /// because the scene does not have their model.
    pub fn apply(&self, scene: &Path) -> Result<(String, Vec<String>), ProfileError> {
        let mut table = Scene::merged_table(scene)?;
        let mut skipped = Vec::new();
        for (key, value) in &self.keys {
            let model = KNOBS.iter().find(|(k, _)| k == key).map_or("", |k| k.1);
            if !has_table(&table, model) {
                skipped.push(format!("{key} (the scene has no [{model}])"));
                continue;
            }
            set_dotted(&mut table, key, value.clone()).map_err(|message| {
                ProfileError::Invalid {
                    path: self.path.clone(),
                    message,
                }
            })?;
        }
        let folder = scene.parent().unwrap_or(Path::new("."));
        if let Some(toml::Value::Table(particles)) = table.get_mut("particles") {
            if let Some(toml::Value::String(file)) = particles.get_mut("file") {
                let absolute = std::path::absolute(folder.join(&*file)).map_err(|source| {
                    ProfileError::Io {
                        path: folder.join(&*file),
                        source,
                    }
                })?;
                *file = absolute.display().to_string();
            }
        }
        let text = format!(
            "# {} with the profile {} ({}) laid over it: the scene the engines of this run read.\n{}",
            scene.display(),
            self.name,
            self.path.display(),
            toml::to_string(&table).expect("a TOML table serialises")
        );
        Ok((text, skipped))
    }
}

/// Whether the dotted table path exists in `table`.
fn has_table(table: &toml::Table, dotted: &str) -> bool {
    let mut at = table;
    for part in dotted.split('.') {
        match at.get(part) {
            Some(toml::Value::Table(t)) => at = t,
            _ => return false,
        }
    }
    true
}

/// The leaves of `table` as (dotted key, value), in order.
fn flatten(prefix: &str, table: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (key, value) in table {
        let dotted = match prefix {
            "" => key.clone(),
            p => format!("{p}.{key}"),
        };
        match value {
            toml::Value::Table(t) => flatten(&dotted, t, out),
            v => out.push((dotted, v.clone())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cases() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases")
    }

    fn paper_cases() -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = (1..=8)
            .map(|n| cases().join(format!("paper/case{n}.toml")))
            .collect();
        v.push(cases().join("paper/case1-polydisperse.toml"));
        v
    }

    fn profiled(profile: &str, scene: &Path) -> Scene {
        let p = Profile::find(profile, scene).unwrap();
        let (text, skipped) = p.apply(scene).unwrap();
        assert!(
            skipped.is_empty(),
            "{profile} over {}: {skipped:?}",
            scene.display()
        );
        Scene::parse(&text, scene)
            .unwrap_or_else(|e| panic!("{profile} over {}: {e}", scene.display()))
    }

    /// The paper cases are written at the study's own settings (docs/PAPER.md, the paper's
    /// section 2.3): the `paper` profile laid over any of them changes nothing at all.
    #[test]
    fn the_paper_profile_over_a_paper_case_is_that_case() {
        for scene in paper_cases() {
            let case = serde_json::to_value(Scene::load(&scene).unwrap()).unwrap();
            let over = serde_json::to_value(profiled("paper", &scene)).unwrap();
            assert_eq!(case, over, "{}", scene.display());
        }
    }

    /// Every profile applies to every paper case, which still validates, and sets what the
    /// profile file says.
    #[test]
    fn every_profile_over_every_paper_case_loads_with_the_profile_values() {
        for scene in paper_cases() {
            let fast = profiled("fast", &scene);
            assert_eq!(fast.coupling.dt_fluid_s, 5e-5);
            assert_eq!(fast.coupling.substeps, 500);
            assert_eq!(fast.coupling.fluid_fraction_tolerance, 3e-2);
            assert_eq!(
                fast.coupling.drag_update,
                cfddem_scene::DragUpdate::Exponential
            );
            // Not the parallel scheme: it alone moves case 2's agglomerates beyond the seed
            // spread (docs/TRADEOFFS.md, "Which knob moves case 2's agglomerates").
            assert_eq!(
                fast.coupling.scheme,
                cfddem_scene::CouplingScheme::Sequential
            );
            let accurate = profiled("accurate", &scene);
            assert_eq!(accurate.coupling.fluid_fraction_tolerance, 1e-3);
            let fast_fv = serde_json::to_value(&fast.fluid).unwrap();
            let accurate_fv = serde_json::to_value(&accurate.fluid).unwrap();
            assert_eq!(fast_fv["finite_volume"]["cell_size_m"], 20e-6);
            assert_eq!(accurate_fv["finite_volume"]["cell_size_m"], 10e-6);
        }
    }

    /// The one-knob files and the tried variants of docs/TRADEOFFS.md ("Which knob lowers the
    /// deposits at 0.02 m/s", "The fast profile with the interval at 2e-5 s") apply over a
    /// paper case, validate and change it.
    #[test]
    fn every_one_knob_profile_changes_a_paper_case() {
        let scene = cases().join("paper/case6.toml");
        let case = serde_json::to_value(Scene::load(&scene).unwrap()).unwrap();
        for (folder, count) in [("profiles/knobs", 4), ("profiles/variants", 1)] {
            let mut files: Vec<_> = std::fs::read_dir(cases().join(folder))
                .unwrap()
                .map(|e| e.unwrap().path())
                .collect();
            files.sort();
            assert_eq!(files.len(), count, "{files:?}");
            for file in files {
                let over = serde_json::to_value(profiled(file.to_str().unwrap(), &scene)).unwrap();
                assert_ne!(over, case, "{}", file.display());
            }
        }
    }

    #[test]
    fn a_key_that_is_not_a_knob_is_refused_by_name() {
        let dir = std::env::temp_dir().join(format!("profile-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("bad.toml");
        std::fs::write(&file, "[dem.coulomb]\ncharge_c = 1e-13\n").unwrap();
        let e = Profile::read(&file).unwrap_err().to_string();
        assert!(
            e.contains("`dem.coulomb.charge_c` is not a speed knob"),
            "{e}"
        );
        std::fs::write(&file, "# nothing\n").unwrap();
        let e = Profile::read(&file).unwrap_err().to_string();
        assert!(e.contains("sets no key"), "{e}");
        let e = Profile::find("no-such-profile", &cases().join("paper/case1.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no profile of that name") && e.contains("profiles/no-such-profile.toml"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A knob of a model the scene does not have is left out, not switched on: the fast
    /// profile over a dry impact keeps its own DEM step and gains no Coulomb table.
    #[test]
    fn a_dry_scene_keeps_its_own_steps_and_models() {
        let scene = cases().join("validation/head-on-impact.toml");
        let before = Scene::load(&scene).unwrap();
        let p = Profile::find("fast", &scene).unwrap();
        let (text, skipped) = p.apply(&scene).unwrap();
        assert!(
            skipped.iter().any(|s| s.starts_with("coupling.dt_dem_s")),
            "{skipped:?}"
        );
        assert!(
            skipped
                .iter()
                .any(|s| s.starts_with("dem.coulomb.refresh_every_steps")),
            "{skipped:?}"
        );
        let after = Scene::parse(&text, &scene).unwrap();
        assert_eq!(after.coupling.dt_dem_s, before.coupling.dt_dem_s);
        assert!(after.dem.coulomb.is_none());
    }
}
