//! Particle force laws shared by the DEM engines: one copy of each law, which `dem-solver` and
//! `engines/liggghts-engine` both call, so that the two engines cannot drift apart on it.
//!
//! - [`coulomb`]: the Coulomb repulsion of paper eq. 15 with its cutoff, screening, periodic
//!   images and permittivity (docs/DEM.md).

pub mod coulomb;

pub use coulomb::{
    CoulombCells, CoulombError, CoulombImages, CoulombParams, CoulombPassStats, CoulombRepulsion,
    Periodicity, COULOMB_CONSTANT_N_M2_C2,
};
