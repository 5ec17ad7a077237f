//! A DEM engine of the nZVI CFD-DEM co-simulation that hands the particle physics to LIGGGHTS
//! 3.8 (Debian's `libliggghts`, GPL-2.0-or-later) through its C library interface and speaks
//! the coupling protocol (`coupling-protocol/PROTOCOL.md`) like `dem-solver`.
//!
//! - [`input`]: the scene as LIGGGHTS commands, or a refusal naming the key LIGGGHTS lacks;
//! - [`cohesion`]: the paper's JKR and wall cohesion on LIGGGHTS' `cohesion sjkr`;
//! - [`coulomb`]: the Coulomb force of paper eq. 15, computed on rank 0 with the shared law;
//! - [`insertion`]: `dem.insertion` at `dem-solver`'s places, removal through the open sides;
//! - [`ffi`]: the C functions of `library.h` and a safe [`ffi::Liggghts`] instance;
//! - [`mpi`]: the engine on N MPI ranks, rank 0 leading the others' LIGGGHTS calls;
//! - [`run`]: the coupled step loop (on rank 0);
//! - [`state`], [`output`]: the particles read back, and `dem-solver`'s CSV columns.
//! - [`compare`]: two DEM engines' outputs of one scene, side by side.

pub mod cohesion;
pub mod compare;
pub mod coulomb;
pub mod ffi;
pub mod input;
pub mod insertion;
pub mod mpi;
pub mod output;
pub mod run;
pub mod state;

pub use run::{run, EngineError, ENGINE_NAME};
