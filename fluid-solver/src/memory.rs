//! How much memory a finite-volume grid needs, estimated from its cell count before anything
//! is allocated, and checked against what the machine has: a grid that cannot fit is refused
//! at start with the key to change, instead of swapping or being killed while it is built.

use cfddem_scene::{FluidMode, InitialFlow, Scene};

/// Peak resident memory of the fluid engine per grid cell, bytes, for a transient flow that
/// starts at rest (`fluid.finite_volume.initial = "rest"`).
///
/// NOTE: measured, not derived. Per cell the engine holds the flow fields, the three face
/// arrays (kinds, open areas, weights, velocities), the momentum and pressure matrices and the
/// pressure matrix's sparse Cholesky factor, whose fill-in dominates and grows faster than the
/// cell count (AMD ordering of a 3-D Laplacian); a steady solve (`mode = "steady"` or
/// `initial = "steady"`) adds the coupled system's sparse LU, see
/// [`BYTES_PER_CELL_STEADY`]. Measured as the peak RSS of the fluid engine alone, which builds
/// its grid and factorises before the handshake and then waits for a peer that never comes:
///
/// ```text
/// sed 's/^cell_size_m = .*/cell_size_m = 10e-6/; s/^dt_fluid_s = .*/&\nconnect_timeout_s = 1/' \
///     cases/paper-hexagonal/fluid-pack.toml > g.toml        # and initial = "rest" for this constant
/// /usr/bin/time -v target/release/fluid-solver --case g.toml --run-id mem --out o
/// ```
///
/// "Maximum resident set size" against the cells of the log's "setting up the grid" line
/// ([`MEASURED_REST`], [`MEASURED_STEADY`]; release build, 2026-12). The constant is the slope
/// between the two largest grids, with no intercept: it errs high for small grids (the
/// binary's own 100 MB or so) and low for grids much larger than 2e6 cells, where the
/// factor's fill per cell has grown further. So a grid it refuses surely does not fit; one it
/// accepts may still not.
pub const BYTES_PER_CELL_REST: f64 = 2400.0;

/// As [`BYTES_PER_CELL_REST`], for a scene that solves a steady flow at set-up.
pub const BYTES_PER_CELL_STEADY: f64 = 4000.0;

/// (cells, peak RSS in KiB) of `cases/paper-hexagonal/fluid-pack.toml` at cell sizes 10 and 5 um,
/// `initial = "rest"`.
pub const MEASURED_REST: [(u64, u64); 2] = [(224_400, 265_688), (1_795_200, 3_940_440)];

/// (cells, peak RSS in KiB) of `cases/paper-hexagonal/fluid-pack.toml` (`initial = "steady"`) at cell
/// sizes 20, 10, 7 and 5 um.
pub const MEASURED_STEADY: [(u64, u64); 4] = [
    (33_660, 137_516),
    (224_400, 785_224),
    (639_198, 2_133_300),
    (1_795_200, 6_632_804),
];

const MIB: f64 = 1024.0 * 1024.0;
const GIB: f64 = 1024.0 * MIB;

/// A grid too large for the memory this machine has available.
#[derive(Debug, thiserror::Error)]
#[error("{key} gives a grid of {cells:e} cells, which needs about {estimate_gib:.1} GiB, but this machine has {available_gib:.1} GiB available (MemAvailable in /proc/meminfo); use a coarser {key}")]
pub struct GridTooLarge {
    /// The scene key that sets the grid's size.
    pub key: &'static str,
    pub cells: f64,
    pub estimate_gib: f64,
    pub available_gib: f64,
}

/// The size of a scene's finite-volume grid and the memory it needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridEstimate {
    pub cells: u64,
    /// Estimated peak resident memory of the fluid engine, bytes.
    pub bytes: f64,
}

impl GridEstimate {
    /// The estimate for the scene's grid; `None` without a finite-volume fluid.
    pub fn of(scene: &Scene) -> Option<Self> {
        let fv = scene.fluid.as_ref()?.finite_volume.as_ref()?;
        let cells = scene.fluid_cells()?.iter().product::<u64>();
        let per_cell = if fv.mode == FluidMode::Steady || fv.initial == InitialFlow::Steady {
            BYTES_PER_CELL_STEADY
        } else {
            BYTES_PER_CELL_REST
        };
        Some(Self {
            cells,
            bytes: per_cell * cells as f64,
        })
    }

    pub fn gib(&self) -> f64 {
        self.bytes / GIB
    }

    /// Refuses the grid if it needs more than `available` bytes; `None` (the machine does not
    /// say) lets it pass.
    pub fn check_fits(&self, scene: &Scene, available: Option<u64>) -> Result<(), GridTooLarge> {
        match available {
            Some(a) if self.bytes > a as f64 => Err(GridTooLarge {
                key: scene.fluid_grid_key(),
                cells: self.cells as f64,
                estimate_gib: self.gib(),
                available_gib: a as f64 / GIB,
            }),
            _ => Ok(()),
        }
    }
}

/// The memory available for a new process (`MemAvailable` of `/proc/meminfo`), bytes; `None`
/// where the file or the line cannot be read.
pub fn available_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    mem_available(&text)
}

fn mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut words = line.split_whitespace().skip(1);
    let kib: u64 = words.next()?.parse().ok()?;
    (words.next() == Some("kB")).then_some(kib.checked_mul(1024)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene_with_cell_size(h: &str) -> Scene {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../cases/paper-hexagonal/fluid-pack.toml"
        );
        let text = std::fs::read_to_string(path).unwrap();
        let line = text
            .lines()
            .find(|l| l.starts_with("cell_size_m"))
            .expect("the case sets its cell size");
        let text = text.replace(line, &format!("cell_size_m = {h}"));
        Scene::parse(&text, path.as_ref()).unwrap()
    }

    /// A grid of 1.3e8 cells (the issue's) passes validation's 2e8 cap, but not a machine
    /// with 16 GiB available: refused naming the key, the cells, the estimate and what is
    /// available.
    #[test]
    fn a_grid_larger_than_the_available_memory_is_refused_naming_the_cell_size() {
        let scene = scene_with_cell_size("1.2e-6");
        let estimate = GridEstimate::of(&scene).unwrap();
        assert!(estimate.cells > 100_000_000, "{}", estimate.cells);
        let message = estimate
            .check_fits(&scene, Some(16 << 30))
            .unwrap_err()
            .to_string();
        for part in [
            "fluid.finite_volume.cell_size_m",
            "cells",
            "GiB",
            "16.0 GiB available",
        ] {
            assert!(message.contains(part), "{part:?} in {message}");
        }
        assert!(estimate.check_fits(&scene, None).is_ok());
        // The paper's own grid fits in 1 GiB.
        let paper = scene_with_cell_size("20e-6");
        let estimate = GridEstimate::of(&paper).unwrap();
        assert!(estimate.check_fits(&paper, Some(1 << 30)).is_ok());
    }

    /// The constants against their measurements: the estimate is within 10 % of the peak RSS
    /// of the largest grid measured.
    #[test]
    fn the_estimate_follows_the_measured_peak_memory() {
        for (per_cell, measured) in [
            (BYTES_PER_CELL_REST, &MEASURED_REST[..]),
            (BYTES_PER_CELL_STEADY, &MEASURED_STEADY[..]),
        ] {
            let (cells, kib) = *measured.last().unwrap();
            let ratio = per_cell * cells as f64 / (kib as f64 * 1024.0);
            assert!((ratio - 1.0).abs() < 0.1, "{ratio}");
        }
    }

    #[test]
    fn mem_available_is_read_in_kib_and_a_line_it_cannot_read_is_none() {
        let meminfo = "MemTotal:       24000000 kB\nMemAvailable:   2048 kB\n";
        assert_eq!(mem_available(meminfo), Some(2048 * 1024));
        assert_eq!(mem_available("MemAvailable: lots\n"), None);
        assert_eq!(mem_available("MemTotal: 1 kB\n"), None);
    }
}
