//! `dem_timeseries.csv` and `particles.csv` with `dem-solver`'s columns, so that the two DEM
//! engines' outputs compare column by column (no VTK snapshots: LIGGGHTS' own dump does that).

use crate::state::ParticleArrays;
use cfddem_scene::CylinderWall;
use engine_kit::csv::{
    contacts_per_particle, particle_row, CsvFile, DEM_TIMESERIES_COMMON, PARTICLES_HEADER,
};
use std::path::Path;

pub struct DemOutput {
    timeseries: CsvFile,
    particles: CsvFile,
}

impl DemOutput {
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let timeseries = CsvFile::create(
            &dir.join("dem_timeseries.csv"),
            &DEM_TIMESERIES_COMMON.join(","),
        )?;
        let particles = CsvFile::create(&dir.join("particles.csv"), PARTICLES_HEADER)?;
        Ok(Self {
            timeseries,
            particles,
        })
    }

    /// One row of the time series and one row per particle, at `time_s`.
    pub fn write(
        &mut self,
        time_s: f64,
        p: &ParticleArrays,
        (inserted, exited): (u64, u64),
        departed_momentum: &[[f64; 3]],
        periods: &[Option<f64>; 3],
        cylinders: &[CylinderWall],
    ) -> std::io::Result<()> {
        let contacts = p.contacts(periods);
        let (agglomerates, largest) = agglomerates(p.len(), &contacts);
        let m = p.momentum();
        let mut from_fluid = [0.0; 3];
        // With the particles removed at the end of the interval, as dem-solver: the fluid gave
        // them momentum too.
        for j in p.momentum_from_fluid.iter().chain(departed_momentum) {
            for k in 0..3 {
                from_fluid[k] += j[k];
            }
        }
        let row = [
            time_s,
            p.len() as f64,
            p.mass.iter().sum(),
            inserted as f64,
            exited as f64,
            p.deposited(cylinders, periods) as f64,
            agglomerates as f64,
            largest as f64,
            p.kinetic_energy(),
            contacts.len() as f64,
            m[0],
            m[1],
            m[2],
            from_fluid[0],
            from_fluid[1],
            from_fluid[2],
        ];
        self.timeseries.row(&row)?;
        let per_particle = contacts_per_particle(p.len(), &contacts);
        for i in 0..p.len() {
            self.particles.row(&particle_row(
                time_s,
                p.id[i],
                p.position[i],
                p.velocity[i],
                p.omega[i],
                per_particle[i],
            ))?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.timeseries.flush()?;
        self.particles.flush()
    }
}

/// (agglomerates of two or more particles, size of the largest) of the contact graph, by
/// union-find, as dem-solver's `Agglomerates`.
fn agglomerates(n: usize, contacts: &[(usize, usize)]) -> (usize, usize) {
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut parent: Vec<usize> = (0..n).collect();
    for &(a, b) in contacts {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        if ra != rb {
            parent[ra.max(rb)] = ra.min(rb);
        }
    }
    let mut size = vec![0usize; n];
    for i in 0..n {
        let r = find(&mut parent, i);
        size[r] += 1;
    }
    (
        size.iter().filter(|&&s| s >= 2).count(),
        size.iter().copied().max().unwrap_or(0),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_of_a_small_graph() {
        // 0-1-2 chain, 3-4 pair, 5 alone.
        assert_eq!(agglomerates(6, &[(0, 1), (2, 1), (3, 4)]), (2, 3));
        assert_eq!(agglomerates(0, &[]), (0, 0));
    }
}
