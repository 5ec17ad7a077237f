//! The DEM engine: particles stepped with velocity-Verlet under gravity, buoyancy and the fluid
//! forces received through the coupling protocol.

pub mod agglomerates;
pub mod checkpoint;
pub mod contact;
pub mod coulomb;
pub mod neighbors;
pub mod observables;
pub mod output;
pub mod particles;
pub mod physics;
pub mod run;
pub mod simulation;
pub mod walls;

pub use particles::ParticleSet;
pub use run::{run, DemError};
pub use simulation::DemSimulation;
