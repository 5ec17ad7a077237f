//! Output: VTK image data snapshots (`.vti`, cell data) collected in a `.pvd` series, and the
//! per-step CSV of inlet/outlet flux and pressure drop.

use crate::flow::{FlowParams, FlowState, StepReport};
use crate::fv::{AlongGravity, FlowBalance};
use crate::grid::FluidGrid;
use engine_kit::vtk::Appended;
use nalgebra::Vector3;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Cell-centred velocity: mean of the two faces of each component.
pub fn cell_velocity(grid: &FluidGrid, state: &FlowState, r: [isize; 3]) -> Vector3<f64> {
    Vector3::from_fn(|c, _| {
        let l = &grid.faces[c].layout;
        let lo = l.index(r);
        0.5 * (state.u[c][lo] + state.u[c][lo + l.stride[c]])
    })
}

/// Writes one `.vti` snapshot (binary, compressed: `engine_kit::vtk`): velocity
/// (cell-centred), pressure (with the driving part), fluid_fraction (particles), solid_mask
/// (cell centre in a solid) and open_volume_fraction.
pub fn write_vti(
    path: &Path,
    grid: &FluidGrid,
    state: &FlowState,
    params: &FlowParams,
) -> std::io::Result<()> {
    let [nx, ny, nz] = grid.n;
    let o = grid.origin;
    let h = grid.h;
    let cl = &grid.cells.layout;
    let mut cells = Vec::with_capacity(grid.cell_count());
    cl.for_each_real(|r| cells.push(r));
    let mut data = Appended::default();
    let velocity = data.array(
        "velocity",
        3,
        cells.iter().flat_map(|&r| {
            let v = cell_velocity(grid, state, r);
            [v.x, v.y, v.z]
        }),
    )?;
    let pressure = data.array(
        "pressure",
        1,
        cells.iter().map(|&r| {
            let p = cl.index(r);
            if grid.cells.unknown[p] == crate::grid::NONE {
                0.0
            } else {
                state.p[p] + params.driving_gradient.dot(&(grid.cell_center(r) - o))
            }
        }),
    )?;
    let fraction = data.array(
        "fluid_fraction",
        1,
        cells.iter().map(|&r| state.eps[cl.index(r)]),
    )?;
    let open = data.array(
        "open_volume_fraction",
        1,
        cells.iter().map(|&r| grid.cells.open_volume[cl.index(r)]),
    )?;
    let mask = data.array(
        "solid_mask",
        1,
        cells.iter().map(|&r| grid.cells.solid_mask[cl.index(r)]),
    )?;
    let body = format!(
        r#"<ImageData WholeExtent="0 {nx} 0 {ny} 0 {nz}" Origin="{:e} {:e} {:e}" Spacing="{:e} {:e} {:e}">
<Piece Extent="0 {nx} 0 {ny} 0 {nz}">
<CellData Vectors="velocity" Scalars="pressure">
{velocity}
{pressure}
{fraction}
{open}
{mask}
</CellData>
</Piece>
</ImageData>"#,
        o[0], o[1], o[2], h[0], h[1], h[2]
    );
    data.write(path, "ImageData", &body)
}

/// A series of snapshots and its `.pvd` index.
pub struct VtkSeries {
    dir: PathBuf,
    name: String,
    entries: Vec<(f64, String)>,
}

impl VtkSeries {
    pub fn new(dir: &Path, name: &str) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(VtkSeries {
            dir: dir.to_owned(),
            name: name.to_owned(),
            entries: Vec::new(),
        })
    }

    /// The snapshots so far, (time s, file name), for a checkpoint.
    pub fn entries(&self) -> &[(f64, String)] {
        &self.entries
    }

    /// Continues a series from a checkpoint's entries.
    pub fn resume(&mut self, entries: Vec<(f64, String)>) {
        self.entries = entries;
    }

    /// Writes snapshot `step` at `time_s` and rewrites the `.pvd` (valid after every call).
    pub fn write(
        &mut self,
        step: u64,
        time_s: f64,
        grid: &FluidGrid,
        state: &FlowState,
        params: &FlowParams,
    ) -> std::io::Result<PathBuf> {
        let file = format!("{}_{step:07}.vti", self.name);
        let path = self.dir.join(&file);
        write_vti(&path, grid, state, params)?;
        self.entries.push((time_s, file));
        let mut w = std::io::BufWriter::new(std::fs::File::create(
            self.dir.join(format!("{}.pvd", self.name)),
        )?);
        writeln!(w, r#"<?xml version="1.0"?>"#)?;
        writeln!(
            w,
            r#"<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">"#
        )?;
        writeln!(w, "<Collection>")?;
        for (t, f) in &self.entries {
            writeln!(
                w,
                r#"<DataSet timestep="{t:e}" group="" part="0" file="{f}"/>"#
            )?;
        }
        writeln!(w, "</Collection>\n</VTKFile>")?;
        w.flush()?;
        Ok(path)
    }
}

/// Header of the per-step flux CSV.
pub const FLUX_CSV_HEADER: &str = "step,time_s,substeps,cfl,viscous_number,inlet_flux_m3_s,outlet_flux_m3_s,inlet_mean_velocity_m_s,outlet_mean_velocity_m_s,mass_error,inlet_pressure_pa,outlet_pressure_pa,pressure_drop_pa,divergence,refactorized,pressure_cg_iterations,fluid_along_g_mean_upstream_m_s,fluid_along_g_max_upstream_m_s,fluid_along_g_mean_pack_m_s,fluid_along_g_max_pack_m_s";

/// One CSV row; `divergence` is max |D u| relative to the largest face flux.
pub fn flux_csv_row(
    step: u64,
    time_s: f64,
    r: &StepReport,
    b: &FlowBalance,
    g: &AlongGravity,
    divergence: f64,
) -> String {
    format!(
        "{step},{time_s:e},{},{:.4e},{:.4e},{:.9e},{:.9e},{:.9e},{:.9e},{:.3e},{:.9e},{:.9e},{:.9e},{:.3e},{},{},{:.6e},{:.6e},{:.6e},{:.6e}",
        r.substeps,
        r.cfl,
        r.viscous_number,
        b.inlet_flux_m3_s,
        b.outlet_flux_m3_s,
        b.inlet_mean_velocity_m_s,
        b.outlet_mean_velocity_m_s,
        b.mass_error(),
        b.inlet_pressure_pa,
        b.outlet_pressure_pa,
        b.pressure_drop_pa(),
        divergence,
        u8::from(r.refactorized),
        r.pressure_iterations,
        g.mean_upstream_m_s,
        g.max_upstream_m_s,
        g.mean_pack_m_s,
        g.max_pack_m_s
    )
}
