//! The DEM engine: particles stepped with velocity-Verlet under gravity, buoyancy and the fluid
//! forces received through the coupling protocol.

pub mod contact;
pub mod output;
pub mod particles;
pub mod run;
pub mod simulation;

pub use particles::ParticleSet;
pub use run::{run, DemError};
pub use simulation::DemSimulation;
