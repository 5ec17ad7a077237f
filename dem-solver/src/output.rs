//! CSV outputs of the DEM side, in the run's output folder. Plain CSV with a header row, SI
//! units in the column names, readable by any plot tool.

use crate::particles::ParticleSet;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

pub struct CsvFile {
    path: PathBuf,
    out: BufWriter<File>,
}

impl CsvFile {
    pub fn create(path: &Path, header: &str) -> std::io::Result<Self> {
        let mut out = BufWriter::new(File::create(path)?);
        writeln!(out, "{header}")?;
        Ok(Self { path: path.to_owned(), out })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn row(&mut self, values: &[f64]) -> std::io::Result<()> {
        let mut first = true;
        for v in values {
            if !first {
                self.out.write_all(b",")?;
            }
            first = false;
            write!(self.out, "{v:e}")?;
        }
        self.out.write_all(b"\n")
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// `dem_timeseries.csv` and `particles.csv`.
pub struct DemOutput {
    pub timeseries: CsvFile,
    pub particles: CsvFile,
}

impl DemOutput {
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Self {
            timeseries: CsvFile::create(
                &dir.join("dem_timeseries.csv"),
                "time_s,particles_in_domain,kinetic_energy_j,momentum_x_kg_m_s,momentum_y_kg_m_s,momentum_z_kg_m_s,momentum_from_fluid_x_n_s,momentum_from_fluid_y_n_s,momentum_from_fluid_z_n_s",
            )?,
            particles: CsvFile::create(&dir.join("particles.csv"), "time_s,id,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s")?,
        })
    }

    pub fn write(&mut self, time_s: f64, p: &ParticleSet) -> std::io::Result<()> {
        let m = p.momentum();
        let mut from_fluid = [0.0; 3];
        for j in &p.momentum_from_fluid {
            for k in 0..3 {
                from_fluid[k] += j[k];
            }
        }
        self.timeseries.row(&[
            time_s,
            p.len() as f64,
            p.kinetic_energy(),
            m[0],
            m[1],
            m[2],
            from_fluid[0],
            from_fluid[1],
            from_fluid[2],
        ])?;
        for i in 0..p.len() {
            let (x, v) = (p.position[i], p.velocity[i]);
            self.particles.row(&[time_s, p.id[i] as f64, x[0], x[1], x[2], v[0], v[1], v[2]])?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.timeseries.flush()?;
        self.particles.flush()
    }
}
