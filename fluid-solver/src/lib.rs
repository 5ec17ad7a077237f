//! The fluid engine. Today it carries the prescribed-flow engine: an analytic flow field from
//! the scene, no CFD, which stays as the one-way-coupling engine.

pub mod prescribed;
pub mod run;

pub use run::{run, FluidError};
