//! A dry scene: one without `[fluid]`, which the DEM engine runs alone (docs/DEM.md, "A dry
//! run").
//!
//! Its `[coupling]` holds the DEM step only: `dt_dem_s`, and optionally `substeps` (the DEM
//! steps of one step of the engine's loop, at whose ends outputs, progress and checkpoints
//! fall) or `dt_fluid_s` (that loop step in seconds). What is left out is completed here,
//! on the table before it is read, so that every step count of a dry scene is what it is for a
//! coupled one. Every other `[coupling]` key is about the fluid or the peer (drag, scheme,
//! mode, mapping, waits) and is refused by name: a dry scene that names one was written for a
//! fluid it does not have.

use crate::error::Location;
use crate::SceneError;
use std::path::Path;

/// The `[coupling]` keys a dry scene may give.
const DRY_COUPLING_KEYS: [&str; 3] = ["dt_dem_s", "dt_fluid_s", "substeps"];

/// On a scene table without `fluid`: refuses the fluid's `[coupling]` keys, and completes
/// `dt_fluid_s` and `substeps` from `dt_dem_s`. A table with `fluid` is left as it is.
pub(crate) fn complete_dry_scene(table: &mut toml::Table, path: &Path) -> Result<(), SceneError> {
    if table.contains_key("fluid") {
        return Ok(());
    }
    let Some(toml::Value::Table(coupling)) = table.get_mut("coupling") else {
        // Missing, or not a table: the schema's error names it.
        return Ok(());
    };
    if let Some(key) = coupling
        .keys()
        .find(|k| !DRY_COUPLING_KEYS.contains(&k.as_str()))
    {
        return Err(SceneError::Invalid {
            at: Location::file(path),
            key: format!("coupling.{key}"),
            value: coupling[key].to_string(),
            reason: "needs a fluid, and the scene has no [fluid] section (a dry scene runs the DEM alone): remove the key, or add [fluid]".into(),
        });
    }
    let number = |v: Option<&toml::Value>| match v {
        Some(toml::Value::Float(x)) => Some(*x),
        Some(toml::Value::Integer(n)) => Some(*n as f64),
        _ => None,
    };
    let Some(dt_dem_s) = number(coupling.get("dt_dem_s")) else {
        // Named here: the schema would first miss dt_fluid_s, which a dry scene need not give.
        return Err(SceneError::Invalid {
            at: Location::file(path),
            key: "coupling.dt_dem_s".into(),
            value: coupling
                .get("dt_dem_s")
                .map_or("(absent)".into(), |v| v.to_string()),
            reason: "must be given, a number of seconds: the DEM step (a dry scene's [coupling] holds it alone)".into(),
        });
    };
    match (
        coupling.contains_key("dt_fluid_s"),
        coupling.get("substeps"),
    ) {
        (true, Some(_)) => {}
        (false, None) => {
            coupling.insert("substeps".into(), toml::Value::Integer(1));
            coupling.insert("dt_fluid_s".into(), toml::Value::Float(dt_dem_s));
        }
        (false, Some(toml::Value::Integer(n))) => {
            let dt = *n as f64 * dt_dem_s;
            coupling.insert("dt_fluid_s".into(), toml::Value::Float(dt));
        }
        // A substeps of the wrong type: the schema's error names it.
        (false, Some(_)) => {}
        (true, None) => {
            // The rule dt_fluid_s = substeps * dt_dem_s is checked on the completed scene,
            // naming dt_fluid_s when it is no whole number of DEM steps.
            if let Some(dt) = number(coupling.get("dt_fluid_s")) {
                let n = (dt / dt_dem_s).round();
                let n = if n.is_finite() && n >= 1.0 { n } else { 1.0 };
                coupling.insert(
                    "substeps".into(),
                    toml::Value::Integer(n.min(i64::MAX as f64) as i64),
                );
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::testing::parse;

    /// A dry scene: two particles, no `[fluid]`.
    pub(crate) const DRY: &str = r#"
[run]
name = "dry"
end_time_s = 1e-6
gravity_m_s2 = [0.0, 0.0, -9.81]

[coupling]
dt_dem_s = 1e-8

[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 2
positions_m = [[0.0, 0.0, 0.0], [1e-4, 0.0, 0.0]]
"#;

    #[test]
    fn a_dry_scene_steps_its_loop_one_dem_step_at_a_time_unless_told() {
        let s = parse(DRY).unwrap();
        assert!(s.fluid.is_none());
        assert_eq!((s.coupling.substeps, s.coupling.dt_fluid_s), (1, 1e-8));
        assert_eq!(s.coupling_steps(), 100);
        let s = parse(&DRY.replace("dt_dem_s = 1e-8", "dt_dem_s = 1e-8\nsubsteps = 10")).unwrap();
        assert_eq!((s.coupling.substeps, s.coupling.dt_fluid_s), (10, 1e-7));
        assert_eq!(s.coupling_steps(), 10);
        let s =
            parse(&DRY.replace("dt_dem_s = 1e-8", "dt_dem_s = 1e-8\ndt_fluid_s = 5e-8")).unwrap();
        assert_eq!(s.coupling.substeps, 5);
        // A loop step of no whole number of DEM steps is refused naming the key.
        let e = parse(&DRY.replace("dt_dem_s = 1e-8", "dt_dem_s = 1e-8\ndt_fluid_s = 5.5e-8"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`coupling.dt_fluid_s`"), "{e}");
        // No buoyancy without a fluid: gravity as given.
        assert_eq!(s.buoyancy_fluid_density_kg_m3(), None);
        assert!(s.medium().is_none());
    }

    #[test]
    fn a_dry_scene_refuses_every_fluid_key_naming_it() {
        for (key, value) in [
            ("drag_law", "\"stokes\""),
            ("drag_update", "\"substep\""),
            ("mode", "\"one-way\""),
            ("scheme", "\"parallel\""),
            ("buoyancy", "false"),
            ("timeout_s", "10.0"),
            ("mapping_half_width_m", "1e-5"),
        ] {
            let text = DRY.replace(
                "dt_dem_s = 1e-8",
                &format!("dt_dem_s = 1e-8\n{key} = {value}"),
            );
            let e = parse(&text).unwrap_err().to_string();
            assert!(
                e.contains(&format!("case.toml:9:1: `coupling.{key}`"))
                    && e.contains("no [fluid] section"),
                "{key}: {e}"
            );
        }
        for (key, line) in [
            ("record_exchange", "record_exchange = true"),
            ("settling_figure", "settling_figure = true"),
        ] {
            let e = parse(&format!("{DRY}\n[output]\n{line}\n"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(&format!("`output.{key}`")) && e.contains("no [fluid]"),
                "{e}"
            );
        }
        // The DEM step is still required.
        let e = parse(&DRY.replace("dt_dem_s = 1e-8", ""))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`coupling.dt_dem_s` = (absent): must be given"),
            "{e}"
        );
    }

    #[test]
    fn a_dry_scene_with_insertion_must_give_the_insertion_velocity() {
        let insertion = "\n[domain]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [1e-3, 1e-3, 1e-3]\n\
                         [dem.insertion]\nplane_x_m = 1e-4\nrate_per_s = 1e5\nseed = 1\n";
        let e = parse(&format!("{DRY}{insertion}")).unwrap_err().to_string();
        assert!(
            e.contains("`dem.insertion.velocity_m_s`") && e.contains("no [fluid]"),
            "{e}"
        );
    }

    #[test]
    fn a_coupled_scene_still_needs_its_fluid_step_and_substeps() {
        let text = crate::testing::MINIMAL.replace("substeps = 100\n", "");
        let e = parse(&text).unwrap_err().to_string();
        assert!(e.contains("`coupling.substeps`: missing field"), "{e}");
    }
}
