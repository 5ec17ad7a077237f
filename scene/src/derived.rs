//! What follows from a loaded scene: defaults that depend on other sections, step counts,
//! the case hash, the medium and the handshake's terms.

use crate::{CouplingMode, FluidMode, FluidSolverKind, PeriodicWeight, Scene};

impl Scene {
    /// Whether the fluid can feel the particles: a transient finite-volume flow.
    pub(crate) fn fluid_can_take_feedback(&self) -> bool {
        self.fluid.solver == FluidSolverKind::FiniteVolume
            && self
                .fluid
                .finite_volume
                .as_ref()
                .is_some_and(|f| f.mode == FluidMode::Transient)
    }

    /// `coupling.mode`, or its default: two-way where the fluid can feel the particles.
    pub fn coupling_mode(&self) -> CouplingMode {
        self.coupling
            .mode
            .unwrap_or(if self.fluid_can_take_feedback() {
                CouplingMode::TwoWay
            } else {
                CouplingMode::OneWay
            })
    }

    /// The axes along which the fluid's mean pressure gradient balances the particles' weight
    /// (`coupling.periodic_weight`): the periodic axes of the domain with a gravity component,
    /// in two-way coupling.
    pub fn periodic_weight_axes(&self) -> [bool; 3] {
        let on = self.coupling.periodic_weight != PeriodicWeight::None
            && self.coupling_mode() == CouplingMode::TwoWay;
        let periodic = self.domain.as_ref().map_or([false; 3], |d| d.periodic);
        core::array::from_fn(|k| on && periodic[k] && self.run.gravity_m_s2[k] != 0.0)
    }

    /// `coupling.mapping_half_width_m`, or its default: twice `particles.diameter_m` (the
    /// kernel of a particle reported without a radius when
    /// [`Self::mapping_half_width_diameters`] sizes the others).
    pub fn mapping_half_width_m(&self) -> f64 {
        self.coupling
            .mapping_half_width_m
            .unwrap_or(2.0 * self.particles.diameter_m)
    }

    /// The mapping kernel's half-width in diameters of each particle: `Some(2.0)` when
    /// `coupling.mapping_half_width_m` is left out (each particle spreads over twice its own
    /// diameter), `None` when the scene gives one half-width for all.
    pub fn mapping_half_width_diameters(&self) -> Option<f64> {
        match self.coupling.mapping_half_width_m {
            Some(_) => None,
            None => Some(2.0),
        }
    }

    /// Cells per axis of the finite-volume grid: `fluid.finite_volume.cells`, or the domain's
    /// length over `cell_size_m`, rounded, at least 1; `None` without a `[fluid.finite_volume]`
    /// section and a `[domain]`. In `f64`, so that validation can bound a count before it is
    /// one (a cell of 1e-300 m would overflow any integer).
    pub(crate) fn fluid_cells_f64(&self) -> Option<[f64; 3]> {
        let (fv, domain) = (self.fluid.finite_volume.as_ref()?, self.domain.as_ref()?);
        Some(match fv.cells {
            Some(n) => n.map(|c| c as f64),
            None => core::array::from_fn(|k| {
                ((domain.max_m[k] - domain.min_m[k]) / fv.cell_size_m)
                    .round()
                    .max(1.0)
            }),
        })
    }

    /// Cells per axis of the finite-volume grid (see `fluid_cells_f64`); validation bounds
    /// their product by 2e8.
    pub fn fluid_cells(&self) -> Option<[u64; 3]> {
        self.fluid_cells_f64().map(|n| n.map(|c| c as u64))
    }

    /// The key that sets the grid's size, for messages: `fluid.finite_volume.cells` when the
    /// scene gives the counts, else `fluid.finite_volume.cell_size_m`.
    pub fn fluid_grid_key(&self) -> &'static str {
        match self.fluid.finite_volume.as_ref().and_then(|f| f.cells) {
            Some(_) => "fluid.finite_volume.cells",
            None => "fluid.finite_volume.cell_size_m",
        }
    }

    /// What to change when an engine's peer is running but has not shaken hands when
    /// `coupling.connect_timeout_s` ends: a finite-volume fluid builds and factorises its grid
    /// before its handshake, the one set-up that can take that long.
    pub fn slow_setup_advice(&self) -> String {
        let wait = "raise coupling.connect_timeout_s";
        match self.fluid_cells() {
            Some(n) if self.fluid.solver == FluidSolverKind::FiniteVolume => {
                let smaller = match self.fluid_grid_key() {
                    "fluid.finite_volume.cells" => "fewer fluid.finite_volume.cells".to_owned(),
                    key => format!("a coarser {key}"),
                };
                format!(
                    "the fluid sets up a grid of {:e} cells: {wait} or use {smaller}",
                    n.iter().product::<u64>() as f64
                )
            }
            _ => wait.to_owned(),
        }
    }

    /// Number of coupling steps from t = 0 to the end time.
    pub fn coupling_steps(&self) -> u64 {
        (self.run.end_time_s / self.coupling.dt_fluid_s).round() as u64
    }

    /// Number of coupling steps between output rows (at least 1).
    pub fn output_every_steps(&self) -> u64 {
        ((self.output.interval_s / self.coupling.dt_fluid_s).round() as u64).max(1)
    }

    /// Number of coupling steps between VTK snapshots (at least 1).
    pub fn snapshot_every_steps(&self) -> u64 {
        match self.output.snapshot_interval_s {
            Some(s) => ((s / self.coupling.dt_fluid_s).round() as u64).max(1),
            None => self.output_every_steps(),
        }
    }

    /// Number of coupling steps between fluid VTK snapshots (0: the initial field only):
    /// `fluid.finite_volume.vtk_every_steps`, else with the particle snapshots.
    pub fn fluid_snapshot_every_steps(&self) -> u64 {
        let given = self
            .fluid
            .finite_volume
            .as_ref()
            .and_then(|f| f.vtk_every_steps);
        given.unwrap_or_else(|| self.snapshot_every_steps())
    }

    /// Number of coupling steps between checkpoints; `None`: no checkpoints.
    pub fn checkpoint_every_steps(&self) -> Option<u64> {
        let s = self.output.checkpoint_interval_s;
        (s > 0.0).then(|| ((s / self.coupling.dt_fluid_s).round() as u64).max(1))
    }

    /// The case hash of the handshake: xxh3-64 of the scene file's bytes with the effective end
    /// time's IEEE-754 bits as the seed. Language-neutral (any xxh3 implementation with a seed
    /// computes it) and independent of how this crate's types evolve; two engines agree exactly
    /// when they read the same file with the same `--end-time`.
    pub fn hash(&self) -> u64 {
        xxhash_rust::xxh3::xxh3_64_with_seed(
            &self.source_hash.to_le_bytes(),
            self.run.end_time_s.to_bits(),
        )
    }

    /// The fluid's density and viscosity and the drag law, as every fluid engine needs them
    /// to build its samples.
    pub fn medium(&self) -> coupling_protocol::Medium {
        coupling_protocol::Medium {
            density_kg_m3: self.fluid.density_kg_m3,
            viscosity_pa_s: self.fluid.viscosity_pa_s,
            drag_law: self.coupling.drag_law,
        }
    }

    /// What the handshake compares: this scene's hash, steps, end time and capacity.
    pub fn case_terms(&self) -> coupling_protocol::CaseTerms {
        coupling_protocol::CaseTerms {
            case_hash: self.hash(),
            dt_fluid_s: self.coupling.dt_fluid_s,
            dt_dem_s: self.coupling.dt_dem_s,
            substeps: self.coupling.substeps,
            end_time_s: self.run.end_time_s,
            particle_capacity: self.particles.capacity,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{parse, MINIMAL};
    use crate::{CouplingScheme, STANDARD_GRAVITY_M_S2};
    use std::path::Path;

    #[test]
    fn minimal_scene_loads_with_defaults() {
        let s = parse(MINIMAL).unwrap();
        assert_eq!(s.coupling_steps(), 10);
        assert_eq!(s.run.gravity_m_s2[2], -STANDARD_GRAVITY_M_S2);
        assert_eq!(s.output_every_steps(), 1);
    }

    #[test]
    fn coupling_mode_defaults_to_what_the_fluid_can_do_and_refuses_two_way_otherwise() {
        let s = parse(MINIMAL).unwrap();
        // The minimal scene has a prescribed flow: one-way by default, no mapping.
        assert_eq!(s.coupling_mode(), CouplingMode::OneWay);
        assert_eq!(s.coupling.scheme, CouplingScheme::Sequential);
        assert_eq!(s.mapping_half_width_m(), 40e-6);
        assert_eq!(s.mapping_half_width_diameters(), Some(2.0));
        let text = MINIMAL.replace("substeps = 100", "substeps = 100\nmode = \"two-way\"");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(
            msg.contains("coupling.mode") && msg.contains("one-way"),
            "{msg}"
        );
        for (key, value) in [
            ("min_fluid_fraction", "1.0"),
            ("mapping_half_width_m", "0.0"),
            ("fluid_fraction_tolerance", "-1e-3"),
        ] {
            let text = MINIMAL.replace(
                "substeps = 100",
                &format!("substeps = 100\n{key} = {value}"),
            );
            let msg = parse(&text).unwrap_err().to_string();
            assert!(msg.contains(&format!("coupling.{key}")), "{msg}");
        }
    }

    #[test]
    fn checkpoint_interval_is_a_whole_number_of_coupling_steps() {
        assert_eq!(parse(MINIMAL).unwrap().checkpoint_every_steps(), None);
        let with = |v: &str| format!("{MINIMAL}\n[output]\ncheckpoint_interval_s = {v}\n");
        assert_eq!(
            parse(&with("3e-5")).unwrap().checkpoint_every_steps(),
            Some(3)
        );
        assert_eq!(parse(&with("0")).unwrap().checkpoint_every_steps(), None);
        for bad in ["1.5e-5", "-1e-5"] {
            let msg = parse(&with(bad)).unwrap_err().to_string();
            assert!(msg.contains("output.checkpoint_interval_s"), "{msg}");
        }
    }

    #[test]
    fn hash_covers_the_file_bytes_and_the_end_time() {
        let a = parse(MINIMAL).unwrap();
        assert_eq!(a.hash(), parse(MINIMAL).unwrap().hash());
        assert_ne!(
            a.hash(),
            parse(&MINIMAL.replace("capacity = 4", "capacity = 5"))
                .unwrap()
                .hash()
        );
        assert_ne!(
            a.hash(),
            parse(&MINIMAL.replace("capacity = 4", "capacity = 4 # note"))
                .unwrap()
                .hash()
        );
        let longer = a
            .clone()
            .with_end_time(2e-4, Path::new("case.toml"))
            .unwrap();
        assert_ne!(a.hash(), longer.hash());
        // The definition in PROTOCOL.md section 5, computed independently of Scene::hash.
        let file = xxhash_rust::xxh3::xxh3_64(MINIMAL.as_bytes());
        assert_eq!(
            a.hash(),
            xxhash_rust::xxh3::xxh3_64_with_seed(&file.to_le_bytes(), 1e-4f64.to_bits())
        );
    }
}
