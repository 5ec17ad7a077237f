//! The tools around the engines: the runner `cfddem-run`, the scheduler that runs many cases
//! through it (`reproduce-paper`), the conformance kit (a scripted fake peer for either role),
//! `exchange` (show and diff recordings), the paper report with its figures and the comparison of two reproductions (`paper-compare`), the DEM
//! benchmark's summary, the bonds read back from particle frames (`contact-history`), the runner's time-left estimate, the trade study (`trade-study`) and its named profiles, the screening of the paper's unknowns (`screen-paper`), the output folder rule and the
//! summary and figures it leaves after a run. Tools drive engines as processes and read what
//! they write; no engine depends on them (`docs/ARCHITECTURE.md`).

pub mod bench;
pub mod compare;
pub mod conformance;
pub mod contacts;
pub mod display;
pub mod figures;
pub mod interrupt;
pub mod paper;
pub mod path_io;
pub mod profile;
pub mod run_folder;
pub mod run_summary;
pub mod schedule;
pub mod screen;
pub mod time_left;
pub mod trade;
