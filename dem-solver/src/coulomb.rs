//! Coulomb repulsion between charged particles (paper eq. 15): the law itself lives in the
//! shared `particle-forces` crate (its `coulomb` module documents the cutoff, the screening, the
//! periodic images and the permittivity), so that every DEM engine computes the same force.
//! Here: the mapping from the scene's `[dem.coulomb]` section onto it.

pub use particle_forces::coulomb::*;

use cfddem_scene::CoulombSection;

/// The shared law's image rule for the scene's `dem.coulomb.images`.
pub fn images_of(scene: cfddem_scene::CoulombImages) -> CoulombImages {
    match scene {
        cfddem_scene::CoulombImages::Sum => CoulombImages::Sum,
        cfddem_scene::CoulombImages::Nearest => CoulombImages::Nearest,
        cfddem_scene::CoulombImages::FreeSpace => CoulombImages::FreeSpace,
    }
}

/// The pass of the scene's `[dem.coulomb]` section and the domain's periods
/// (`DomainSection::periods`). `allow_short_cutoff` is `dem.allow_short_coulomb_cutoff`: the
/// cutoff is then not checked against `contact_range_m`.
pub fn from_section(
    section: &CoulombSection,
    periodicity: Periodicity,
    contact_range_m: f64,
    allow_short_cutoff: bool,
) -> Result<CoulombRepulsion, CoulombError> {
    let params = CoulombParams {
        cutoff_m: section.cutoff_m,
        debye_length_m: section.debye_length_m,
        periodicity,
        images: images_of(section.images),
        relative_permittivity: section.relative_permittivity,
    };
    CoulombRepulsion::new(
        params,
        if allow_short_cutoff {
            0.0
        } else {
            contact_range_m
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `dem.allow_short_coulomb_cutoff` lets a cutoff within the contact range through, and
    /// only it; the refusal names the key to raise.
    #[test]
    fn the_scenes_escape_hatch_for_a_short_cutoff() {
        let section = CoulombSection {
            charge_c: 1e-14,
            cutoff_m: 15e-6,
            debye_length_m: None,
            refresh_every_steps: 1,
            images: cfddem_scene::CoulombImages::Sum,
            relative_permittivity: 1.0,
        };
        assert!(from_section(&section, Periodicity::NONE, 20e-6, true).is_ok());
        let err = from_section(&section, Periodicity::NONE, 20e-6, false).unwrap_err();
        assert!(err.to_string().contains("dem.coulomb.cutoff_m"), "{err}");
    }

    #[test]
    fn every_scene_image_rule_maps_onto_its_own() {
        use cfddem_scene::CoulombImages as Scene;
        assert_eq!(images_of(Scene::Sum), CoulombImages::Sum);
        assert_eq!(images_of(Scene::Nearest), CoulombImages::Nearest);
        assert_eq!(images_of(Scene::FreeSpace), CoulombImages::FreeSpace);
    }
}
