//! CSV outputs every engine writes: a header row with SI units in the column names (any plot
//! tool reads it), one row of numbers per line ([`Number`]: counts and ids as integers, other
//! values in the shortest `{:e}` form that reads back bit for bit), continued after a resume at the
//! length a checkpoint recorded. The columns both DEM engines write are named here once, so
//! that their outputs compare column by column.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// How a CSV cell shows a number: an integral value below 1e15 (a count, an id, an exact
/// zero) as an integer, so that pandas and spreadsheets read counts as integers (`337`, not
/// `3.37e2`; `0`, not `-0e0`); any other in the shortest exponent form that reads back to the
/// same `f64`.
#[derive(Debug, Clone, Copy)]
pub struct Number(pub f64);

impl std::fmt::Display for Number {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        if v.fract() == 0.0 && v.abs() < 1e15 {
            write!(f, "{}", v as i64)
        } else {
            write!(f, "{v:e}")
        }
    }
}

/// A CSV file being written. A row with a value that is not finite is refused: an overflowed
/// state must stop the run, not end up in the results as `inf`.
pub struct CsvFile {
    out: BufWriter<File>,
    path: PathBuf,
    columns: Vec<String>,
}

fn columns_of(header: &str) -> Vec<String> {
    header.split(',').map(str::to_owned).collect()
}

impl CsvFile {
    /// Creates `path` (truncating it) and writes `header`.
    pub fn create(path: &Path, header: &str) -> std::io::Result<Self> {
        let file = File::create(path)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
        let mut out = BufWriter::new(file);
        writeln!(out, "{header}")?;
        Ok(Self {
            out,
            path: path.to_owned(),
            columns: columns_of(header),
        })
    }

    /// Continues a file at its first `len` bytes (a checkpoint's mark).
    pub fn reopen(path: &Path, len: u64) -> std::io::Result<Self> {
        let out = crate::checkpoint::reopen_at(path, len)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
        let header = std::io::BufRead::lines(std::io::BufReader::new(File::open(path)?))
            .next()
            .transpose()?
            .unwrap_or_default();
        Ok(Self {
            out: BufWriter::new(out),
            path: path.to_owned(),
            columns: columns_of(&header),
        })
    }

    /// One row of numbers; an error naming the column if one of them is not finite.
    pub fn row(&mut self, values: &[f64]) -> std::io::Result<()> {
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            let column = self.columns.get(k).map_or("?", String::as_str);
            return Err(std::io::Error::other(format!(
                "{}: {column} = {} in the row of {} = {:e}: the state overflowed; check the \
                 forces (run.gravity_m_s2, the fluid) or reduce coupling.dt_dem_s",
                self.path.display(),
                values[k],
                self.columns.first().map_or("?", String::as_str),
                values[0],
            )));
        }
        for (i, &v) in values.iter().enumerate() {
            if i > 0 {
                self.out.write_all(b",")?;
            }
            write!(self.out, "{}", Number(v))?;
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

/// The columns of `particles.csv`: every particle at every output interval. After the
/// position and the velocity, the angular velocity (rad/s) and `contacts`: the
/// particle-particle contacts the particle takes part in (count; each contact of
/// `dem_timeseries.csv`'s `contacts` counted at both its particles, wall contacts not counted).
pub const PARTICLES_HEADER: &str =
    "time_s,id,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,wx_rad_s,wy_rad_s,wz_rad_s,contacts";

/// One row of `particles.csv` ([`PARTICLES_HEADER`]), and the start of a row of
/// `particles_final.csv`: time, id, position, velocity, angular velocity, contacts.
pub fn particle_row(
    time_s: f64,
    id: u64,
    [x, y, z]: [f64; 3],
    [vx, vy, vz]: [f64; 3],
    [wx, wy, wz]: [f64; 3],
    contacts: u32,
) -> [f64; 12] {
    [
        time_s,
        id as f64,
        x,
        y,
        z,
        vx,
        vy,
        vz,
        wx,
        wy,
        wz,
        f64::from(contacts),
    ]
}

/// How many contacts each of `n` particles takes part in, from the contact pairs (slots).
pub fn contacts_per_particle(n: usize, pairs: &[(usize, usize)]) -> Vec<u32> {
    let mut count = vec![0; n];
    for &(i, j) in pairs {
        count[i] += 1;
        count[j] += 1;
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_integers_and_other_values_read_back_bit_for_bit() {
        let values = [
            337.0,
            0.0,
            -0.0,
            -4.0,
            1.5e-3,
            2e20,
            1e15,
            0.1 + 0.2,
            f64::MIN_POSITIVE,
        ];
        let shown: Vec<String> = values.iter().map(|&v| Number(v).to_string()).collect();
        assert_eq!(
            shown,
            [
                "337",
                "0",
                "0",
                "-4",
                "1.5e-3",
                "2e20",
                "1e15",
                "3.0000000000000004e-1",
                "2.2250738585072014e-308"
            ]
        );
        for (v, s) in values.iter().zip(&shown) {
            // -0 reads back as 0: the same number.
            assert_eq!(s.parse::<f64>().unwrap(), *v, "{s}");
        }
    }

    #[test]
    fn each_contact_counts_at_both_its_particles() {
        let pairs = [(0, 2), (2, 3), (1, 2)];
        assert_eq!(contacts_per_particle(5, &pairs), [1, 1, 3, 1, 0]);
        let sum: u32 = contacts_per_particle(5, &pairs).iter().sum();
        assert_eq!(sum as usize, 2 * pairs.len());
    }

    #[test]
    fn rows_are_comma_separated_and_continue_at_a_mark() {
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
            "a,b\n1,-2.5e-1\n7e0,8e0\n"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A gravity of 1e308 m/s^2 once ended "finished" with kinetic_energy_j = inf in the
    /// outputs; a non-finite value is now an error naming the file and the column.
    #[test]
    fn a_row_with_a_value_that_is_not_finite_is_refused_naming_the_column() {
        let dir = std::env::temp_dir().join(format!("engine-kit-csv-inf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.csv");
        let mut f = CsvFile::create(&path, "time_s,kinetic_energy_j").unwrap();
        let e = f.row(&[1e-3, f64::INFINITY]).unwrap_err().to_string();
        assert!(
            e.contains("t.csv: kinetic_energy_j = inf in the row of time_s = 1e-3"),
            "{e}"
        );
        f.row(&[2e-3, 1.0]).unwrap();
        let mark = f.mark().unwrap();
        drop(f);
        let mut f = CsvFile::reopen(&path, mark).unwrap();
        let e = f.row(&[3e-3, f64::NAN]).unwrap_err().to_string();
        assert!(e.contains("kinetic_energy_j = NaN"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
