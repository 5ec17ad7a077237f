//! What every engine of the co-simulation shares beyond the wire: the command line and logging
//! ([`cli`]), the coupled step loop ([`drive`]), checkpoints ([`checkpoint`]), CSV outputs
//! ([`csv`]) and their error ([`output`]), the progress file the runner reads ([`progress`]),
//! the signals of an engine that runs alone ([`interrupt`]),
//! where the step loop's wall time goes ([`timing`]), and the format of the VTK snapshots
//! ([`vtk`]). An engine is a scene, an endpoint and its own physics; this crate is the rest
//! (`docs/ARCHITECTURE.md`).

pub mod checkpoint;
pub mod cli;
pub mod csv;
pub mod drive;
pub mod interrupt;
pub mod output;
pub mod progress;
pub mod timing;
pub mod vtk;
