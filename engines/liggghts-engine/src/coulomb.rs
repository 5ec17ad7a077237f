//! The Coulomb repulsion of paper eq. 15 on LIGGGHTS, which has no Coulomb pair style in
//! Debian's 3.8 build (README, "How the scene maps onto LIGGGHTS"): rank 0 computes it from the
//! gathered positions with the law both DEM engines share (`particle-forces`, the same cutoff,
//! screening, image rule and permittivity as `dem-solver`), and hands it in with the fluid
//! force through the per-atom `fluidForce` property.
//!
//! # The multi-rate split
//!
//! LIGGGHTS takes a new per-atom value only between two `run` commands, so the interval of
//! `coupling.substeps` steps is run as chunks of [`CoulombOnLiggghts::chunk_steps`] steps: the
//! largest divisor of `coupling.substeps` not above `dem.coulomb.refresh_every_steps` (the
//! refresh itself when it divides the interval; at most one interval). Before each chunk the
//! positions are gathered to rank 0, the force F_C(x) of every particle is computed from them
//! and written, with the fluid's part, into the property, and `run chunk pre no post no` applies
//! it, held, at every step of the chunk (`fix addforce`).
//!
//! So the Coulomb force is evaluated at the positions of steps 0, R, 2R, ... of the run (R the
//! chunk), as `dem-solver` evaluates it every `refresh_every_steps` force passes, and held in
//! between. What differs is when a new value starts to act, by one DEM step: `run ... pre no`
//! does not recompute the forces before its first step, so that step's first half kick still
//! applies the force of the chunk that ended, and the new value acts from its second half kick
//! to the first half kick of the next chunk's first step; `dem-solver` applies the force it
//! evaluated at step kR from the second half kick of step kR on. Each particle's velocity thus
//! differs by dt (F_new - F_old) / m once per refresh, where F_new - F_old is the change of its
//! Coulomb force over one refresh. (The fluid force of each interval enters LIGGGHTS the same
//! way.) At the start the Coulomb force of the starting positions is set before a second
//! `run 0` (`run.rs`, `start_coulomb`), so the first step has it in both half kicks, as
//! `dem-solver`'s first force pass has (a scene that starts empty gets the same from the
//! `pre yes` run after its first insertion; every `pre yes` run, after an interval that
//! created or parked atoms, applies the new value from its first half kick): tests/coulomb.rs checks the speed of a charged pair
//! after one interval against F t / m to 1e-4, which the missing half kick (dt / 2 of 1e-5 s,
//! 0.5 %) would fail.

use crate::input::SceneRefusal;
use cfddem_scene::Scene;
use particle_forces::coulomb::{
    CoulombCells, CoulombError, CoulombImages, CoulombParams, CoulombRepulsion, Periodicity,
};
use std::path::Path;

/// The Coulomb pass of a charged scene, and the buffers it reuses.
#[derive(Debug, Clone)]
pub struct CoulombOnLiggghts {
    model: CoulombRepulsion,
    /// Charge of every particle, C (`dem.coulomb.charge_c`).
    charge_c: f64,
    chunk_steps: u64,
    cells: CoulombCells,
    charges: Vec<f64>,
    force: Vec<[f64; 3]>,
}

impl CoulombOnLiggghts {
    /// The pass of `scene` (read from `path`), `None` without charge, or a refusal naming the
    /// `dem.coulomb` key that the shared law refuses.
    pub fn from_scene(scene: &Scene, path: &Path) -> Result<Option<Self>, SceneRefusal> {
        let Some(c) = scene.dem.coulomb.as_ref().filter(|c| c.charge_c > 0.0) else {
            return Ok(None);
        };
        let images = match c.images {
            cfddem_scene::CoulombImages::Sum => CoulombImages::Sum,
            cfddem_scene::CoulombImages::Nearest => CoulombImages::Nearest,
            cfddem_scene::CoulombImages::FreeSpace => CoulombImages::FreeSpace,
        };
        let periods = scene.domain.as_ref().map_or([None; 3], |d| d.periods());
        let params = CoulombParams {
            cutoff_m: c.cutoff_m,
            debye_length_m: c.debye_length_m,
            periodicity: Periodicity::new(periods),
            images,
            relative_permittivity: c.relative_permittivity,
        };
        // One diameter (one particle type is mapped): the contact range, as dem-solver's.
        let contact_range_m = if scene.dem.allow_short_coulomb_cutoff {
            0.0
        } else {
            scene.particles.diameter_m
        };
        let model = CoulombRepulsion::new(params, contact_range_m).map_err(|e| {
            let (key, value) = match &e {
                CoulombError::InvalidCutoff { cutoff_m }
                | CoulombError::CutoffWithinContact { cutoff_m, .. } => {
                    ("dem.coulomb.cutoff_m", format!("{cutoff_m:e}"))
                }
                CoulombError::InvalidDebyeLength { debye_length_m } => {
                    ("dem.coulomb.debye_length_m", format!("{debye_length_m:e}"))
                }
                CoulombError::InvalidPermittivity {
                    relative_permittivity,
                } => (
                    "dem.coulomb.relative_permittivity",
                    format!("{relative_permittivity}"),
                ),
                CoulombError::InvalidPeriod { period_m, .. } => {
                    ("domain.max_m", format!("period {period_m:e}"))
                }
                CoulombError::InvalidContactRange { contact_range_m } => {
                    ("particles.diameter_m", format!("{contact_range_m:e}"))
                }
            };
            SceneRefusal {
                path: path.to_owned(),
                key: key.to_owned(),
                value,
                reason: e.to_string(),
            }
        })?;
        if let Some((axis, period)) = model.ambiguous_nearest_image() {
            tracing::warn!(
                "dem.coulomb.images = \"nearest\" with dem.coulomb.cutoff_m = {:e} m, more than \
                 half the period along {axis} ({period:e} m): a partner can have two images \
                 within the cutoff, and its force jumps where the nearest one changes \
                 (docs/DEM.md)",
                c.cutoff_m
            );
        }
        Ok(Some(Self {
            model,
            charge_c: c.charge_c,
            chunk_steps: chunk_steps(scene.coupling.substeps, c.refresh_every_steps),
            cells: CoulombCells::new(),
            charges: Vec::new(),
            force: Vec::new(),
        }))
    }

    /// DEM steps between two evaluations (module docs): a divisor of the interval.
    pub fn chunk_steps(&self) -> u64 {
        self.chunk_steps
    }

    /// The Coulomb force on every particle, N, at `positions` (m, in protocol-id order).
    pub fn forces(&mut self, positions: &[[f64; 3]]) -> &[[f64; 3]] {
        let n = positions.len();
        self.charges.clear();
        self.charges.resize(n, self.charge_c);
        self.force.clear();
        self.force.resize(n, [0.0; 3]);
        self.model
            .add_forces(positions, &self.charges, &mut self.force, &mut self.cells);
        &self.force
    }
}

/// The largest divisor of `substeps` not above `refresh_every_steps` (at least 1).
pub fn chunk_steps(substeps: u64, refresh_every_steps: u64) -> u64 {
    let cap = refresh_every_steps.clamp(1, substeps.max(1));
    (1..=cap)
        .rev()
        .find(|r| substeps.is_multiple_of(*r))
        .unwrap_or(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_divide_the_interval_and_never_exceed_the_refresh() {
        assert_eq!(chunk_steps(100, 1), 1);
        assert_eq!(chunk_steps(100, 20), 20);
        assert_eq!(chunk_steps(100, 30), 25);
        assert_eq!(chunk_steps(100, 100), 100);
        assert_eq!(chunk_steps(100, 1000), 100);
        assert_eq!(chunk_steps(7, 5), 1);
        assert_eq!(chunk_steps(0, 5), 1);
    }
}
