//! CSV outputs every engine writes: a header row with SI units in the column names (any plot
//! tool reads it), one row of numbers per line in `{:e}` form, continued after a resume at the
//! length a checkpoint recorded. The columns both DEM engines write are named here once, so
//! that their outputs compare column by column.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// A CSV file being written.
pub struct CsvFile {
    out: BufWriter<File>,
}

impl CsvFile {
    /// Creates `path` (truncating it) and writes `header`.
    pub fn create(path: &Path, header: &str) -> std::io::Result<Self> {
        let file = File::create(path)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
        let mut out = BufWriter::new(file);
        writeln!(out, "{header}")?;
        Ok(Self { out })
    }

    /// Continues a file at its first `len` bytes (a checkpoint's mark).
    pub fn reopen(path: &Path, len: u64) -> std::io::Result<Self> {
        let out = crate::checkpoint::reopen_at(path, len)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
        Ok(Self {
            out: BufWriter::new(out),
        })
    }

    /// One row of numbers.
    pub fn row(&mut self, values: &[f64]) -> std::io::Result<()> {
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                self.out.write_all(b",")?;
            }
            write!(self.out, "{v:e}")?;
        }
        self.out.write_all(b"\n")
    }

    /// One row already formatted (without its line end).
    pub fn line(&mut self, text: &str) -> std::io::Result<()> {
        writeln!(self.out, "{text}")
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }

    /// Flushes to disk; the length, for a checkpoint.
    pub fn mark(&mut self) -> std::io::Result<u64> {
        crate::checkpoint::sync_mark(&mut self.out)
    }
}

/// The first columns of `dem_timeseries.csv`, which every DEM engine writes, in order.
/// `dem-solver` adds the paper report's observables after them (dem-solver/src/output.rs).
pub const DEM_TIMESERIES_COMMON: [&str; 16] = [
    "time_s",
    "particles_in_domain",
    "mass_in_model_kg",
    "inserted",
    "exited",
    "deposited",
    "agglomerates",
    "largest_agglomerate",
    "kinetic_energy_j",
    "contacts",
    "momentum_x_kg_m_s",
    "momentum_y_kg_m_s",
    "momentum_z_kg_m_s",
    "momentum_from_fluid_x_n_s",
    "momentum_from_fluid_y_n_s",
    "momentum_from_fluid_z_n_s",
];

/// The columns of `particles.csv`: every particle at every output interval.
pub const PARTICLES_HEADER: &str = "time_s,id,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_comma_separated_in_exponent_form_and_continue_at_a_mark() {
        let dir = std::env::temp_dir().join(format!("engine-kit-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.csv");
        let mut f = CsvFile::create(&path, "a,b").unwrap();
        f.row(&[1.0, -0.25]).unwrap();
        let mark = f.mark().unwrap();
        f.row(&[2.0, 3.0]).unwrap();
        f.flush().unwrap();
        drop(f);
        let mut f = CsvFile::reopen(&path, mark).unwrap();
        f.line("7e0,8e0").unwrap();
        f.flush().unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "a,b\n1e0,-2.5e-1\n7e0,8e0\n"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
