//! What the runner shows at the end of a finished run: its key numbers, read from the files
//! the engines wrote (nothing is computed that the engines did not already count), and two
//! figures.
//!
//! The numbers are those of the last row of `dem_timeseries.csv` (the columns every DEM engine
//! writes, `engine_kit::csv::DEM_TIMESERIES_COMMON`, and `exited_inlet` where the engine
//! writes it), the worst momentum balance of `fluid_timeseries.csv` (two-way coupling) and the
//! runner's wall time. A number the scene cannot produce is left out: the counts of insertion,
//! outlet, inlet and cylinders only with `dem.insertion`, `dem.outlet_x_m`, `dem.inlet_x_m`
//! and `dem.cylinders`.
//!
//! The figures, into the run folder, only when the scene has something to show:
//! - `mass_in_model.png`: mass in model against time (with insertion or an outlet);
//! - `breakthrough.png`: the breakthrough curve, outlet C/C0 against time (with insertion and
//!   an outlet), defined at [`breakthrough`];
//! - `size_distribution.png` and its table `sizes.csv` (with a
//!   `dem.insertion.size_distribution`): the diameters of the particles in the model at the end
//!   (`particles_final.csv`) in bins, against the count the scene's distribution expects
//!   ([`size_bins`]).

use crate::figures::{self, MassSeries};
use crate::paper::{PaperError, Table};
use cfddem_scene::{CouplingMode, Scene, SizeDistribution};
use serde::Serialize;
use std::path::{Path, PathBuf};

pub const MASS_FIGURE: &str = "mass_in_model.png";
pub const BREAKTHROUGH_FIGURE: &str = "breakthrough.png";
pub const SIZE_FIGURE: &str = "size_distribution.png";
/// The table [`SIZE_FIGURE`] draws: one row per diameter bin.
pub const SIZES_TABLE: &str = "sizes.csv";
/// The columns of [`SIZES_TABLE`].
pub const SIZES_HEADER: &str = "diameter_low_m,diameter_high_m,count,expected_count";

/// Bins of a log-normal's diameters in [`size_bins`], equal in ln d over [min_m, max_m].
const LOG_NORMAL_BINS: usize = 16;

/// One diameter bin of [`SIZES_TABLE`]: (low, high], the first bin closed at its low end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SizeBin {
    /// Bin edges, m.
    pub low_m: f64,
    pub high_m: f64,
    /// Particles whose diameter falls in the bin.
    pub count: u64,
    /// The particles the distribution expects in it: N (F(high) - F(low)), N the particles
    /// counted, F the distribution's CDF (`SizeDistribution::cdf`), 0 below the first bin and
    /// 1 above the last.
    pub expected: f64,
}

/// `diameters_m` in bins of `sizes`, with the count `sizes` expects in each: for a log-normal,
/// [`LOG_NORMAL_BINS`] bins equal in ln d over its bounds; for discrete sizes, one bin per
/// listed diameter, bounded at the geometric means of neighbouring diameters (and at the
/// smallest and the largest), so that each size is its own bin.
pub fn size_bins(sizes: &SizeDistribution, diameters_m: &[f64]) -> Vec<SizeBin> {
    let edges: Vec<f64> = match sizes {
        SizeDistribution::LogNormal { min_m, max_m, .. } => (0..=LOG_NORMAL_BINS)
            .map(|k| min_m * (max_m / min_m).powf(k as f64 / LOG_NORMAL_BINS as f64))
            .collect(),
        SizeDistribution::Discrete { diameters_m, .. } => {
            let mut d = diameters_m.clone();
            d.sort_by(f64::total_cmp);
            d.dedup();
            let mut edges = vec![d[0]];
            edges.extend(d.windows(2).map(|w| (w[0] * w[1]).sqrt()));
            edges.push(d[d.len() - 1]);
            edges
        }
    };
    let bins = edges.len() - 1;
    let n = diameters_m.len() as f64;
    let mut out: Vec<SizeBin> = (0..bins)
        .map(|k| {
            let low = if k == 0 { 0.0 } else { sizes.cdf(edges[k]) };
            let high = if k + 1 == bins {
                1.0
            } else {
                sizes.cdf(edges[k + 1])
            };
            SizeBin {
                low_m: edges[k],
                high_m: edges[k + 1],
                count: 0,
                expected: n * (high - low),
            }
        })
        .collect();
    for &d in diameters_m {
        // The inner edges below d: d on an edge belongs to the bin below it.
        let k = edges[1..bins].iter().filter(|&&e| e < d).count();
        out[k].count += 1;
    }
    out
}

/// Writes [`SIZES_TABLE`] and [`SIZE_FIGURE`] of the finished run in `out` from its
/// `particles_final.csv`; returns the figure's path.
fn write_size_outputs(
    scene: &Scene,
    sizes: &SizeDistribution,
    out: &Path,
) -> Result<PathBuf, PaperError> {
    let particles = crate::paper::read_final_particles(&out.join("particles_final.csv"))?;
    let diameters: Vec<f64> = particles.iter().map(|p| 2.0 * p.radius_m).collect();
    let bins = size_bins(sizes, &diameters);
    let mut table = format!("{SIZES_HEADER}\n");
    for b in &bins {
        table += &format!(
            "{:e},{:e},{},{:e}\n",
            b.low_m, b.high_m, b.count, b.expected
        );
    }
    let path = out.join(SIZES_TABLE);
    std::fs::write(&path, table).map_err(|e| read_error(&path, e))?;
    let figure = out.join(SIZE_FIGURE);
    figures::write_size_figure(
        &figure,
        &format!(
            "{}: diameters of the {} particles in the model at the end",
            scene.run.name,
            diameters.len()
        ),
        &bins,
    )?;
    Ok(figure)
}

/// The key numbers of a run, as `run.json` holds them under `summary`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// Simulated time at the last row, s.
    pub simulated_s: f64,
    pub particles_in_domain: u64,
    /// Mass of the particles in the domain at the last row, kg.
    pub mass_in_model_kg: f64,
    /// Particles inserted since t = 0 (with `dem.insertion`).
    pub inserted: Option<u64>,
    /// Particles out through the outlet since t = 0 (with `dem.outlet_x_m`).
    pub exited_outlet: Option<u64>,
    /// Particles out back through the inlet face since t = 0 (with `dem.inlet_x_m`, from an
    /// engine that writes the column).
    pub exited_inlet: Option<u64>,
    /// Particles deposited on the cylinders at the last row (with `dem.cylinders`).
    pub deposited_on_cylinders: Option<u64>,
    pub agglomerates: u64,
    /// Particles in the largest agglomerate.
    pub largest_agglomerate: u64,
    /// Largest `momentum_imbalance` of `fluid_timeseries.csv` over the run (relative; two-way
    /// coupling, which stops the run above 1e-10).
    pub worst_momentum_imbalance: Option<f64>,
    /// Largest outlet C/C0 of the [`breakthrough`] curve (with insertion and an outlet).
    pub breakthrough_peak_c_over_c0: Option<f64>,
    /// The whole run's wall time (every segment of a resumed run), s.
    pub wall_time_s: f64,
}

fn read_error(path: &Path, message: impl std::fmt::Display) -> PaperError {
    PaperError::Read {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

fn column<'a>(table: &'a Table, name: &str, path: &Path) -> Result<&'a [f64], PaperError> {
    table
        .column(name)
        .ok_or_else(|| read_error(path, format!("no column '{name}'")))
}

/// The breakthrough curve of a run: outlet C/C0 against time, one point per row of
/// `dem_timeseries.csv`. At row k (time t_k, cumulative count N_k of particles out through the
/// outlet, column `exited`),
///
/// C/C0(t_k) = (N_k - N_{k-1}) / (t_k - t_{k-1}) / R,
///
/// the particles leaving through the outlet per second over the output interval, over the
/// injection rate R = `dem.insertion.rate_per_s`; 0 at the first row. The particles of a scene
/// are all alike, so it is the ratio of mass rates too. It is the `effluent_c_over_c0` column
/// `dem-solver` writes (dem-solver/src/output.rs), rebuilt here from the columns every DEM
/// engine writes.
pub fn breakthrough(time_s: &[f64], exited: &[f64], rate_per_s: f64) -> Vec<(f64, f64)> {
    let n = time_s.len().min(exited.len());
    let mut points = Vec::with_capacity(n);
    for k in 0..n {
        let c = match k.checked_sub(1) {
            Some(j) if time_s[k] > time_s[j] => {
                let out = (exited[k] - exited[j]).max(0.0);
                out / (time_s[k] - time_s[j]) / rate_per_s
            }
            _ => 0.0,
        };
        points.push((time_s[k], c));
    }
    points
}

/// The series a summary and its figures are made of.
struct Series {
    time_s: Vec<f64>,
    mass_kg: Vec<f64>,
    breakthrough: Option<Vec<(f64, f64)>>,
}

/// Reads the run in `out` (finished, of `scene`) into its summary, with the series of the
/// figures.
fn read(scene: &Scene, out: &Path, wall_time_s: f64) -> Result<(RunSummary, Series), PaperError> {
    let path = out.join("dem_timeseries.csv");
    let ts = Table::read(&path)?;
    let last = |name: &str| -> Result<f64, PaperError> {
        column(&ts, name, &path)?
            .last()
            .copied()
            .ok_or_else(|| read_error(&path, "no rows"))
    };
    let count = |name: &str| last(name).map(|v| v as u64);
    let dem = &scene.dem;
    let outlet = dem.outlet_x_m.is_some();
    let rate = dem.insertion.as_ref().map(|i| i.rate_per_s);
    let time_s = column(&ts, "time_s", &path)?.to_vec();
    let breakthrough = match rate {
        Some(rate) if outlet => Some(breakthrough(&time_s, column(&ts, "exited", &path)?, rate)),
        _ => None,
    };
    let exited_inlet = match (dem.inlet_x_m, ts.column("exited_inlet")) {
        (Some(_), Some(_)) => Some(count("exited_inlet")?),
        _ => None,
    };
    let fluid_path = out.join("fluid_timeseries.csv");
    let worst_momentum_imbalance = match scene.coupling_mode() {
        CouplingMode::TwoWay if fluid_path.is_file() => {
            let fluid = Table::read(&fluid_path)?;
            fluid
                .column("momentum_imbalance")
                .map(|m| m.iter().copied().fold(0.0, f64::max))
        }
        _ => None,
    };
    let summary = RunSummary {
        simulated_s: last("time_s")?,
        particles_in_domain: count("particles_in_domain")?,
        mass_in_model_kg: last("mass_in_model_kg")?,
        inserted: rate.map(|_| count("inserted")).transpose()?,
        exited_outlet: outlet.then(|| count("exited")).transpose()?,
        exited_inlet,
        deposited_on_cylinders: (!dem.cylinders.is_empty())
            .then(|| count("deposited"))
            .transpose()?,
        agglomerates: count("agglomerates")?,
        largest_agglomerate: count("largest_agglomerate")?,
        worst_momentum_imbalance,
        breakthrough_peak_c_over_c0: breakthrough
            .as_ref()
            .map(|b| b.iter().map(|p| p.1).fold(0.0, f64::max)),
        wall_time_s,
    };
    let series = Series {
        mass_kg: column(&ts, "mass_in_model_kg", &path)?.to_vec(),
        time_s,
        breakthrough,
    };
    Ok((summary, series))
}

/// The summary of the finished run in `out`.
pub fn summarize(scene: &Scene, out: &Path, wall_time_s: f64) -> Result<RunSummary, PaperError> {
    read(scene, out, wall_time_s).map(|(summary, _)| summary)
}

/// The figures a run of `scene` gets, as file names in its folder (see the module doc).
pub fn figure_names(scene: &Scene) -> Vec<&'static str> {
    let (insertion, outlet) = (
        scene.dem.insertion.is_some(),
        scene.dem.outlet_x_m.is_some(),
    );
    let mut names = Vec::new();
    if insertion || outlet {
        names.push(MASS_FIGURE);
    }
    if insertion && outlet {
        names.push(BREAKTHROUGH_FIGURE);
    }
    if size_distribution(scene).is_some() {
        names.push(SIZE_FIGURE);
    }
    names
}

fn size_distribution(scene: &Scene) -> Option<&SizeDistribution> {
    scene.dem.insertion.as_ref()?.size_distribution.as_ref()
}

/// Draws the figures of [`figure_names`] for the finished run in `out`; returns their paths.
pub fn write_figures(scene: &Scene, out: &Path) -> Result<Vec<PathBuf>, PaperError> {
    let names = figure_names(scene);
    if names.is_empty() {
        return Ok(Vec::new());
    }
    let (_, series) = read(scene, out, 0.0)?;
    let mut written = Vec::new();
    for name in names {
        let path = out.join(name);
        if let (SIZE_FIGURE, Some(sizes)) = (name, size_distribution(scene)) {
            written.push(write_size_outputs(scene, sizes, out)?);
            continue;
        }
        match name {
            MASS_FIGURE => figures::write_mass_figure(
                &path,
                &format!("{}: mass of particles in the model", scene.run.name),
                &[MassSeries {
                    label: scene.run.name.clone(),
                    points: series
                        .time_s
                        .iter()
                        .copied()
                        .zip(series.mass_kg.iter().copied())
                        .collect(),
                }],
            )?,
            _ => figures::write_breakthrough_figure(
                &path,
                &format!("{}: breakthrough at the outlet", scene.run.name),
                series.breakthrough.as_deref().unwrap_or_default(),
            )?,
        }
        written.push(path);
    }
    Ok(written)
}

impl RunSummary {
    /// The summary as the runner prints it: a title and one line per number, name then value,
    /// to 4 significant digits (`run.json` holds every digit).
    pub fn lines(&self, name: &str) -> Vec<String> {
        let mut lines = vec![format!(
            "summary of {name} at t = {:e} s:",
            self.simulated_s
        )];
        let mut row = |what: &str, value: String| lines.push(format!("  {what:<27} {value}"));
        row(
            "particles in the domain",
            self.particles_in_domain.to_string(),
        );
        row(
            "mass in model (kg)",
            format!("{:.4e}", self.mass_in_model_kg),
        );
        if let Some(n) = self.inserted {
            row("inserted", n.to_string());
        }
        if let Some(n) = self.exited_outlet {
            row("exited through the outlet", n.to_string());
        }
        if let Some(n) = self.exited_inlet {
            row("exited through the inlet", n.to_string());
        }
        if let Some(n) = self.deposited_on_cylinders {
            row("deposited on cylinders", n.to_string());
        }
        row(
            "agglomerates",
            format!(
                "{} (the largest of {} particles)",
                self.agglomerates, self.largest_agglomerate
            ),
        );
        if let Some(c) = self.breakthrough_peak_c_over_c0 {
            row("breakthrough peak C/C0", format!("{c:.3}"));
        }
        if let Some(m) = self.worst_momentum_imbalance {
            row("worst momentum balance", format!("{m:.1e} (relative)"));
        }
        row("wall time (s)", format!("{:.1}", self.wall_time_s));
        lines
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn breakthrough_is_the_outlet_rate_over_each_interval_over_the_injection_rate() {
        let t = [0.0, 0.25, 0.5, 1.0, 1.5];
        let exited = [0.0, 0.0, 2.0, 6.0, 7.0];
        let c = breakthrough(&t, &exited, 4.0);
        // 2 in 0.25 s at 4/s injected: C/C0 = 2; 4 in 0.5 s: 2 again; 1 in 0.5 s: 0.5.
        assert_eq!(
            c,
            [(0.0, 0.0), (0.25, 0.0), (0.5, 2.0), (1.0, 2.0), (1.5, 0.5)]
        );
    }
}
