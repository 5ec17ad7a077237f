//! The fluid engine of the nZVI CFD-DEM co-simulation. Two flow models, chosen by the scene's
//! `fluid.solver`:
//! - `prescribed-flow` ([`prescribed`]): an analytic field, no CFD (one-way coupling).
//! - `finite-volume` ([`fv`]): incompressible, volume-averaged Navier-Stokes on a staggered
//!   Cartesian grid with cut-cell solids ([`grid`]), a projection scheme for the transient
//!   ([`flow`]), a coupled steady solver ([`steady`]), faer sparse factorisations or
//!   multigrid-preconditioned CG for the pressure ([`pressure`], [`multigrid`]), point sampling ([`sample`]) and VTK/CSV output ([`output`]).
//!   In two-way coupling the particles' volume and momentum are mapped onto the grid by
//!   [`coupling`].
//!
//! docs/FLUID.md describes the discretisation and its verification.

pub mod checkpoint;
pub mod cost;
pub mod coupling;
pub mod flow;
pub mod fv;
pub mod geometry;
pub mod grid;
pub mod memory;
pub mod multigrid;
pub mod output;
pub mod prescribed;
pub mod pressure;
pub mod run;
pub mod sample;
pub mod steady;

pub use run::{run, FluidError};
