//! Outputs of the DEM side, in the run's output folder: CSV with a header row and SI units in
//! the column names (any plot tool reads it), and particle snapshots as VTK PolyData (`.vtp`,
//! with a `.pvd` series) that ParaView opens.

use crate::agglomerates::Agglomerates;
use crate::observables::{mass_in_pack, SceneObservables};
use crate::particles::ParticleSet;
use crate::simulation::DemSimulation;
use engine_kit::csv::{
    contacts_per_particle, particle_row, CsvFile, DEM_TIMESERIES_COMMON, PARTICLES_HEADER,
};
use engine_kit::vtk::Appended;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Where the outputs of a run stood at a checkpoint.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct OutputMarks {
    /// Bytes of `dem_timeseries.csv` and `particles.csv`.
    pub timeseries_len: u64,
    pub particles_len: u64,
    /// The `particles.pvd` series so far (time s, file).
    pub snapshots: Vec<(f64, String)>,
    /// The counters of the last row written, for the next row's rates.
    pub last_row: Option<RowCounters>,
}

/// What a row's rates are taken against: the previous row's time and outflow counters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RowCounters {
    pub time_s: f64,
    pub exited: u64,
    pub exited_inlet: u64,
}

/// The columns of `dem_timeseries.csv` after the ones every DEM engine writes
/// ([`DEM_TIMESERIES_COMMON`]). After `exited_inlet` (count), the paper report's
/// observables (crate::observables; the criteria: tools/src/paper.rs):
/// - `mass_in_pack_kg`: mass of the particles whose centre lies between the first and the last
///   grain column, from min(cx - r) to max(cx + r) over `dem.cylinders` (0 without them), kg;
/// - `immobile`: particles in contact and slower than 1 % of the fluid speed sampled at them,
///   without a break for more than 10 ms (count);
/// - `throats_blocked`: pore throats whose occupancy exceeds 0.3 (count);
/// - `throat_occupancy_max`: the largest throat occupancy, particle volume in the throat's
///   region over its open volume (dimensionless; 0 without throats);
/// - `effluent_c_over_c0`: particles out through the outlet since the previous row, per
///   second, over the injection rate `dem.insertion.rate_per_s` (dimensionless; 0 in the first
///   row and without insertion);
/// - `exited_inlet_rate_per_s`: particles out back through the inlet face since the previous
///   row, per second (1/s; 0 in the first row).
const TIMESERIES_OWN: [&str; 7] = [
    "exited_inlet",
    "mass_in_pack_kg",
    "immobile",
    "throats_blocked",
    "throat_occupancy_max",
    "effluent_c_over_c0",
    "exited_inlet_rate_per_s",
];

fn timeseries_header() -> String {
    let mut columns = DEM_TIMESERIES_COMMON.to_vec();
    columns.extend(TIMESERIES_OWN);
    columns.join(",")
}

/// The final state of every particle, written once at the end of a run.
pub const FINAL_PARTICLES_FILE: &str = "particles_final.csv";
/// The columns of [`PARTICLES_HEADER`] (with the angular velocity and the contacts per
/// particle), then the radius and the agglomerate.
pub const FINAL_PARTICLES_HEADER: &str = "time_s,id,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,\
     wx_rad_s,wy_rad_s,wz_rad_s,contacts,radius_m,agglomerate,agglomerate_size";

/// `dem_timeseries.csv`, `particles.csv`, `particles_final.csv`, and `particles/particles_NNNNNN.vtp` with
/// `particles.pvd`.
pub struct DemOutput {
    dir: PathBuf,
    timeseries: CsvFile,
    particles: CsvFile,
    snapshots: Vec<(f64, String)>,
    observables: SceneObservables,
    last_row: Option<RowCounters>,
}

impl DemOutput {
    pub fn create(dir: &Path, observables: SceneObservables) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir.join("particles"))?;
        Ok(Self {
            dir: dir.to_owned(),
            timeseries: CsvFile::create(&dir.join("dem_timeseries.csv"), &timeseries_header())?,
            particles: CsvFile::create(&dir.join("particles.csv"), PARTICLES_HEADER)?,
            snapshots: Vec::new(),
            observables,
            last_row: None,
        })
    }

    /// Continues the outputs of a stopped run from a checkpoint's marks.
    pub fn resume(
        dir: &Path,
        marks: &OutputMarks,
        observables: SceneObservables,
    ) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir.join("particles"))?;
        Ok(Self {
            dir: dir.to_owned(),
            timeseries: CsvFile::reopen(&dir.join("dem_timeseries.csv"), marks.timeseries_len)?,
            particles: CsvFile::reopen(&dir.join("particles.csv"), marks.particles_len)?,
            snapshots: marks.snapshots.clone(),
            observables,
            last_row: marks.last_row,
        })
    }

    /// Flushes both CSV files to disk and returns where the outputs stand, for a checkpoint.
    pub fn marks(&mut self) -> std::io::Result<OutputMarks> {
        Ok(OutputMarks {
            timeseries_len: self.timeseries.mark()?,
            particles_len: self.particles.mark()?,
            snapshots: self.snapshots.clone(),
            last_row: self.last_row,
        })
    }

    /// A row of the time series and of `particles.csv`; with `snapshot`, also a VTK snapshot.
    pub fn write(&mut self, sim: &DemSimulation, snapshot: bool) -> std::io::Result<()> {
        let p = &sim.state.particles;
        let time_s = sim.state.time_s;
        let contacts = sim.contacts();
        let agg = Agglomerates::from_contacts(p.len(), &contacts);
        let m = p.momentum();
        let mut from_fluid = [0.0; 3];
        // With the particles that left through the outlet during the interval: the fluid gave
        // them momentum too.
        let departed = sim.state.departed.iter().map(|d| &d.momentum_from_fluid);
        for j in p.momentum_from_fluid.iter().chain(departed) {
            for k in 0..3 {
                from_fluid[k] += j[k];
            }
        }
        let xs: Vec<[f64; 3]> = p.position.iter().map(|&x| x.into()).collect();
        let throats = self.observables.throat_measure(&xs, &p.radius);
        let now = RowCounters {
            time_s,
            exited: sim.state.counters.exited,
            exited_inlet: sim.state.counters.exited_inlet,
        };
        // Outflow per second since the previous row.
        let (outlet_rate, inlet_rate) = match self.last_row {
            Some(last) if time_s > last.time_s => {
                let dt = time_s - last.time_s;
                (
                    now.exited.saturating_sub(last.exited) as f64 / dt,
                    now.exited_inlet.saturating_sub(last.exited_inlet) as f64 / dt,
                )
            }
            _ => (0.0, 0.0),
        };
        let rate = self.observables.injection_rate_per_s;
        let effluent_c_over_c0 = if rate > 0.0 { outlet_rate / rate } else { 0.0 };
        self.timeseries.row(&[
            time_s,
            p.len() as f64,
            p.mass.iter().sum(),
            sim.state.counters.inserted as f64,
            sim.state.counters.exited as f64,
            sim.deposited() as f64,
            agg.count() as f64,
            agg.largest() as f64,
            p.kinetic_energy(),
            contacts.len() as f64,
            m[0],
            m[1],
            m[2],
            from_fluid[0],
            from_fluid[1],
            from_fluid[2],
            sim.state.counters.exited_inlet as f64,
            mass_in_pack(
                self.observables.pack_x_m,
                p.position.iter().map(|x| x[0]),
                &p.mass,
            ),
            sim.immobile() as f64,
            throats.blocked as f64,
            throats.largest_occupancy,
            effluent_c_over_c0,
            inlet_rate,
        ])?;
        self.last_row = Some(now);
        let per_particle = contacts_per_particle(p.len(), &contacts);
        for i in 0..p.len() {
            self.particles.row(&particle_row(
                time_s,
                p.id[i],
                p.position[i].into(),
                p.velocity[i].into(),
                p.omega[i].into(),
                per_particle[i],
            ))?;
        }
        if !snapshot {
            return Ok(());
        }
        let name = format!("particles/particles_{:06}.vtp", self.snapshots.len());
        write_vtp(
            &self.dir.join(&name),
            p,
            &agg.label,
            &sim.force_magnitudes(),
            &per_particle,
        )?;
        self.snapshots.push((time_s, name));
        write_pvd(&self.dir.join("particles.pvd"), &self.snapshots)
    }

    /// `particles_final.csv`: every particle at the end of the run with its agglomerate (the
    /// component label of the contact graph) and that agglomerate's size (1 = a singleton),
    /// for the particle-distribution pictures of the paper report.
    pub fn write_final(&mut self, sim: &DemSimulation) -> std::io::Result<()> {
        let p = &sim.state.particles;
        let contacts = sim.contacts();
        let agg = Agglomerates::from_contacts(p.len(), &contacts);
        let per_particle = contacts_per_particle(p.len(), &contacts);
        let mut csv =
            CsvFile::create(&self.dir.join(FINAL_PARTICLES_FILE), FINAL_PARTICLES_HEADER)?;
        for i in 0..p.len() {
            let label = agg.label[i];
            let head = particle_row(
                sim.state.time_s,
                p.id[i],
                p.position[i].into(),
                p.velocity[i].into(),
                p.omega[i].into(),
                per_particle[i],
            );
            let tail = [p.radius[i], label as f64, agg.sizes[label as usize] as f64];
            csv.row(&[head.as_slice(), &tail].concat())?;
        }
        csv.flush()
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.timeseries.flush()?;
        self.particles.flush()
    }
}

/// One snapshot as VTK XML PolyData (binary, compressed: `engine_kit::vtk`): points with
/// velocity, angular velocity, id, radius, agglomerate id, force magnitude and contact count.
/// ParaView: open `particles.pvd`, apply the Glyph filter (sphere, scale by radius) to see the
/// particles.
fn write_vtp(
    path: &Path,
    p: &ParticleSet,
    agglomerate: &[u32],
    force: &[f64],
    contacts: &[u32],
) -> std::io::Result<()> {
    let n = p.len();
    let mut data = Appended::default();
    let points = data.array("", 3, p.position.iter().flat_map(|x| [x[0], x[1], x[2]]))?;
    let velocity = data.array(
        "velocity",
        3,
        p.velocity.iter().flat_map(|v| [v[0], v[1], v[2]]),
    )?;
    let angular_velocity = data.array(
        "angular_velocity",
        3,
        p.omega.iter().flat_map(|w| [w[0], w[1], w[2]]),
    )?;
    let id = data.array("id", 1, p.id.iter().copied())?;
    let radius = data.array("radius", 1, p.radius.iter().copied())?;
    let agglomerate = data.array("agglomerate", 1, agglomerate.iter().copied())?;
    let force = data.array("force_magnitude", 1, force.iter().copied())?;
    let contacts = data.array("contacts", 1, contacts.iter().copied())?;
    let connectivity = data.array("connectivity", 1, 0..n as i64)?;
    let offsets = data.array("offsets", 1, 1..=n as i64)?;
    let body = format!(
        r#"<PolyData><Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" NumberOfStrips="0" NumberOfPolys="0">
<Points>{points}</Points>
<PointData Scalars="radius" Vectors="velocity">
{velocity}
{angular_velocity}
{id}
{radius}
{agglomerate}
{force}
{contacts}
</PointData>
<Verts>{connectivity}{offsets}</Verts>
</Piece></PolyData>"#
    );
    data.write(path, "PolyData", &body)
}

/// The ParaView collection of all snapshots so far, rewritten after each one so that a stopped
/// run's series still opens.
fn write_pvd(path: &Path, snapshots: &[(f64, String)]) -> std::io::Result<()> {
    let tmp = path.with_extension("pvd.tmp");
    {
        let mut w = BufWriter::new(File::create(&tmp)?);
        writeln!(w, r#"<?xml version="1.0"?>"#)?;
        writeln!(
            w,
            r#"<VTKFile type="Collection" version="0.1"><Collection>"#
        )?;
        for (t, file) in snapshots {
            writeln!(w, r#"<DataSet timestep="{t:e}" part="0" file="{file}"/>"#)?;
        }
        writeln!(w, "</Collection></VTKFile>")?;
        w.flush()?;
    }
    std::fs::rename(tmp, path)
}
