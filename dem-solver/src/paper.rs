//! The paper's eight cases (DESIGN.md case table, seed section 3, Figures 3-5): what a case's
//! run folder says once the run is over, against the paper's findings.
//!
//! A case folder (`results/paper/caseN/`) holds what the runner and both engines wrote:
//! `dem_timeseries.csv`, `particles_final.csv`, `fluid_flux.csv` (finite-volume fluid only) and
//! `run.json`. From them [`summarize_case`] computes the numbers of `summary.json`, with the
//! criteria stated here once:
//!
//! - equilibrium ([`equilibrium`]): mass in model within [`EQUILIBRIUM_TOLERANCE`] (5 %) of its
//!   mean over the final [`FINAL_WINDOW_FRACTION`] (20 %) of the run, from some time on to the
//!   end; that time is the time to equilibrium, and it must come before the final window;
//! - clogging ([`clogging`]): more particles upstream of the first cylinder column at the end
//!   than [`CLOG_HOLDUP_FACTOR`] (2) times what a stream at the inlet velocity holds there, or
//!   the flow's pressure drop risen by more than [`CLOG_PRESSURE_RISE`] (20 %);
//! - uniformity ([`uniformity_cv`]): coefficient of variation of the particle count over
//!   0.1 mm x 0.1 mm bins of the pore space between the insertion plane and the outlet.
//!
//! [`write_report`] then draws the figures and writes `REPORT.md`, one verdict per finding.

use crate::figures::{self, Circle2, FigureError, MassSeries};
use coupling_protocol::scene::{Scene, SceneError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Mass in model within this fraction of its final-window mean counts as equilibrium.
pub const EQUILIBRIUM_TOLERANCE: f64 = 0.05;
/// The final window: this last fraction of the simulated duration.
pub const FINAL_WINDOW_FRACTION: f64 = 0.2;
/// Clogged when the hold-up upstream of the first column exceeds this many free-stream ones.
pub const CLOG_HOLDUP_FACTOR: f64 = 2.0;
/// Clogged when the pressure drop across the model rose by more than this fraction.
pub const CLOG_PRESSURE_RISE: f64 = 0.2;
/// Bin size of the uniformity measure, m.
pub const UNIFORMITY_BIN_M: f64 = 1e-4;
/// The paper's simulated duration of every case, s.
pub const PAPER_DURATION_S: f64 = 1.0;
/// Throats: two grains are neighbours when their centre distance is below this factor times
/// the smallest centre distance of the lattice. In the paper's triangular lattice every
/// neighbour is at 0.6 mm and the next ones at 1.04 mm (sqrt(3) x 0.6 mm); 1.5 x 0.6 = 0.9 mm
/// lies between.
pub const THROAT_NEIGHBOUR_FACTOR: f64 = 1.5;
/// A throat is blocked when the particle volume in its region exceeds this fraction of the
/// region's open volume. The region is one particle diameter wide, so one layer of particles
/// that covers the throat's whole cross-section (square packing of spheres in the slab of the
/// region) fills pi/6 = 0.52 of it: 0.3 means more than half of the throat's flow area is
/// covered by particles (0.3 / 0.52 = 57 %). In the paper's 0.1 mm throats of the 0.05 mm slab
/// that is 8 particles of 20 um or more (7 give 0.29).
pub const THROAT_BLOCKED_OCCUPANCY: f64 = 0.3;
/// Immobile: slower than this fraction of the fluid speed sampled at the particle.
pub const IMMOBILE_SPEED_FRACTION: f64 = 0.01;
/// Immobile: in contact and slow for more than this long without a break, s.
pub const IMMOBILE_HOLD_S: f64 = 0.01;

const EQUILIBRIUM_CRITERION: &str = "mass in model within 5 % of its mean over the final 20 % of the run, from this time to the end; reached only if that time lies before the final window";
const CLOGGING_CRITERION: &str = "particles upstream of the first cylinder column at the end > 2 x the free-stream hold-up (insertion rate x distance from the insertion plane to the column / inlet velocity, at most the particles inserted), or pressure drop (fluid_flux.csv) risen by > 20 % from its first value";
const UNIFORMITY_CRITERION: &str = "coefficient of variation of particle counts over 0.1 x 0.1 mm bins (x-y) between the insertion plane and the outlet whose centre lies in the pore space; lower = more uniform";

#[derive(Debug, thiserror::Error)]
pub enum PaperError {
    #[error("{path}: {message}")]
    Read { path: String, message: String },
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Figure(#[from] FigureError),
    #[error("{path}: cannot write: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
}

fn read_error(path: &Path, message: impl std::fmt::Display) -> PaperError {
    PaperError::Read {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

/// A CSV file of numbers with a header row: the columns by name.
#[derive(Debug, Clone, Default)]
pub struct Table {
    pub columns: BTreeMap<String, Vec<f64>>,
    pub rows: usize,
}

impl Table {
    pub fn read(path: &Path) -> Result<Table, PaperError> {
        let text = std::fs::read_to_string(path).map_err(|e| read_error(path, e))?;
        Self::parse(&text).map_err(|m| read_error(path, m))
    }

    pub fn parse(text: &str) -> Result<Table, String> {
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().ok_or("empty file")?.split(',').collect();
        let mut data: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
        let mut rows = 0;
        for (n, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let values: Vec<&str> = line.split(',').collect();
            if values.len() != header.len() {
                return Err(format!(
                    "row {}: {} values for {} columns",
                    n + 2,
                    values.len(),
                    header.len()
                ));
            }
            for (k, v) in values.iter().enumerate() {
                data[k].push(
                    v.trim()
                        .parse()
                        .map_err(|_| format!("row {}: '{v}' is not a number", n + 2))?,
                );
            }
            rows += 1;
        }
        let columns = header
            .iter()
            .map(|h| h.trim().to_owned())
            .zip(data)
            .collect();
        Ok(Table { columns, rows })
    }

    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns.get(name).map(Vec::as_slice)
    }

    fn need(&self, name: &str, path: &Path) -> Result<&[f64], PaperError> {
        self.column(name)
            .ok_or_else(|| read_error(path, format!("no column '{name}'")))
    }
}

/// Time to equilibrium of a series (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Equilibrium {
    pub reached: bool,
    /// Time to equilibrium, s (when reached).
    pub time_s: Option<f64>,
    /// The final-window mean, kg: the equilibrium mass when reached.
    pub final_window_mean_kg: f64,
}

/// The equilibrium criterion on (t, mass) samples in time order: `reference` is the mean over
/// t >= (1 - FINAL_WINDOW_FRACTION) T; the time is the first sample from which every later
/// sample stays within EQUILIBRIUM_TOLERANCE x reference of it.
pub fn equilibrium(time_s: &[f64], mass_kg: &[f64]) -> Equilibrium {
    let (Some(&t0), Some(&t_end)) = (time_s.first(), time_s.last()) else {
        return Equilibrium {
            reached: false,
            time_s: None,
            final_window_mean_kg: 0.0,
        };
    };
    let window_start = t_end - FINAL_WINDOW_FRACTION * (t_end - t0);
    let window: Vec<f64> = time_s
        .iter()
        .zip(mass_kg)
        .filter(|(t, _)| **t >= window_start)
        .map(|(_, m)| *m)
        .collect();
    let reference = window.iter().sum::<f64>() / window.len() as f64;
    let band = EQUILIBRIUM_TOLERANCE * reference;
    // Walk back from the end while the samples stay in the band.
    let mut first_in = time_s.len();
    while first_in > 0 && (mass_kg[first_in - 1] - reference).abs() <= band {
        first_in -= 1;
    }
    let time = time_s.get(first_in).copied();
    let reached = reference > 0.0 && time.is_some_and(|t| t < window_start);
    Equilibrium {
        reached,
        time_s: time.filter(|_| reached),
        final_window_mean_kg: reference,
    }
}

/// The clogging criterion's numbers (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Clogging {
    pub clogged: bool,
    /// Particles with x below the leading edge of the first cylinder column at the end.
    pub upstream_particles: u64,
    /// What a stream at the inlet velocity holds between the insertion plane and that edge.
    pub free_stream_upstream_particles: f64,
    /// Pressure drop across the model at the first and last row of fluid_flux.csv, Pa.
    pub pressure_drop_initial_pa: Option<f64>,
    pub pressure_drop_final_pa: Option<f64>,
    /// Relative rise of the pressure drop, final / initial - 1.
    pub pressure_drop_rise: Option<f64>,
}

/// Where the particles pile up when the entrance clogs: upstream of the first column.
pub struct Entrance {
    /// Insertion plane, m.
    pub insertion_x_m: f64,
    /// Leading edge of the first cylinder column, m.
    pub first_column_x_m: f64,
    /// Particles inserted per second.
    pub rate_per_s: f64,
    /// Inlet velocity along x, m/s.
    pub inlet_velocity_m_s: f64,
}

pub fn clogging(
    entrance: &Entrance,
    final_x_m: &[f64],
    inserted: u64,
    pressure_drop_pa: Option<&[f64]>,
) -> Clogging {
    let upstream = final_x_m
        .iter()
        .filter(|&&x| x < entrance.first_column_x_m)
        .count() as u64;
    let transit_s = (entrance.first_column_x_m - entrance.insertion_x_m).max(0.0)
        / entrance.inlet_velocity_m_s.abs().max(f64::MIN_POSITIVE);
    let free = (entrance.rate_per_s * transit_s).min(inserted as f64);
    let (dp0, dp1) = match pressure_drop_pa {
        Some(dp) if !dp.is_empty() => (dp.first().copied(), dp.last().copied()),
        _ => (None, None),
    };
    let rise = match (dp0, dp1) {
        (Some(a), Some(b)) if a > 0.0 => Some(b / a - 1.0),
        _ => None,
    };
    let held_up = upstream as f64 > CLOG_HOLDUP_FACTOR * free && upstream > 0;
    Clogging {
        clogged: held_up || rise.is_some_and(|r| r > CLOG_PRESSURE_RISE),
        upstream_particles: upstream,
        free_stream_upstream_particles: free,
        pressure_drop_initial_pa: dp0,
        pressure_drop_final_pa: dp1,
        pressure_drop_rise: rise,
    }
}

/// Coefficient of variation of particle counts over bins of the pore space (module doc);
/// `None` with fewer than 10 particles, where it says nothing.
pub fn uniformity_cv(
    xy_m: &[[f64; 2]],
    x_range_m: (f64, f64),
    y_range_m: (f64, f64),
    solids: &[Circle2],
) -> Option<f64> {
    let nx = ((x_range_m.1 - x_range_m.0) / UNIFORMITY_BIN_M)
        .ceil()
        .max(1.0) as usize;
    let ny = ((y_range_m.1 - y_range_m.0) / UNIFORMITY_BIN_M)
        .ceil()
        .max(1.0) as usize;
    let (hx, hy) = (
        (x_range_m.1 - x_range_m.0) / nx as f64,
        (y_range_m.1 - y_range_m.0) / ny as f64,
    );
    let mut counts = vec![0u32; nx * ny];
    let mut inside = 0;
    for p in xy_m {
        let (fx, fy) = ((p[0] - x_range_m.0) / hx, (p[1] - y_range_m.0) / hy);
        if fx >= 0.0 && fy >= 0.0 && (fx as usize) < nx && (fy as usize) < ny {
            counts[fy as usize * nx + fx as usize] += 1;
            inside += 1;
        }
    }
    if inside < 10 {
        return None;
    }
    let pore: Vec<f64> = (0..nx * ny)
        .filter(|b| {
            let c = [
                x_range_m.0 + (b % nx) as f64 * hx + 0.5 * hx,
                y_range_m.0 + (b / nx) as f64 * hy + 0.5 * hy,
            ];
            !solids.iter().any(|s| s.contains(c))
        })
        .map(|b| counts[b] as f64)
        .collect();
    let mean = pore.iter().sum::<f64>() / pore.len() as f64;
    let var = pore.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / pore.len() as f64;
    (mean > 0.0).then(|| var.sqrt() / mean)
}

/// What `summary.json` holds for one case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseSummary {
    pub case: u32,
    pub scene: String,
    pub charge_c: f64,
    pub inlet_velocity_m_s: f64,
    pub surface_energy_j_m2: f64,
    /// Last time of dem_timeseries.csv, s.
    pub simulated_duration_s: f64,
    pub final_mass_in_model_kg: f64,
    pub final_particles_in_domain: u64,
    pub inserted: u64,
    /// Left through the outlet.
    pub exited: u64,
    /// Pushed back upstream out through the inlet face (dem.inlet_x_m).
    #[serde(default)]
    pub exited_inlet: u64,
    /// Mass in model / mass inserted, at the end.
    pub retained_fraction: Option<f64>,
    pub equilibrium_criterion: String,
    pub equilibrium_reached: bool,
    pub time_to_equilibrium_s: Option<f64>,
    /// The final-window mean when equilibrium is reached.
    pub equilibrium_mass_in_model_kg: Option<f64>,
    /// Agglomerates (2 or more particles in contact) at the end, and the largest's size.
    pub agglomerates: u64,
    pub largest_agglomerate: u64,
    /// Mean size of the agglomerates at the end (particles_final.csv).
    pub mean_agglomerate_size: Option<f64>,
    pub clogging_criterion: String,
    pub clogged: bool,
    pub clogging: Clogging,
    /// Particles touching a cylinder at the end, and their fraction of those in the domain.
    pub deposited_on_cylinders: u64,
    pub deposited_fraction: Option<f64>,
    pub uniformity_criterion: String,
    pub uniformity_cv: Option<f64>,
    pub wall_time_s: Option<f64>,
    pub exit_status: Option<String>,
}

/// One particle of `particles_final.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FinalParticle {
    pub position_m: [f64; 3],
    pub radius_m: f64,
    pub agglomerate: u64,
    pub agglomerate_size: u64,
}

pub fn read_final_particles(path: &Path) -> Result<Vec<FinalParticle>, PaperError> {
    let t = Table::read(path)?;
    let (x, y, z) = (
        t.need("x_m", path)?,
        t.need("y_m", path)?,
        t.need("z_m", path)?,
    );
    let (r, a, s) = (
        t.need("radius_m", path)?,
        t.need("agglomerate", path)?,
        t.need("agglomerate_size", path)?,
    );
    Ok((0..t.rows)
        .map(|i| FinalParticle {
            position_m: [x[i], y[i], z[i]],
            radius_m: r[i],
            agglomerate: a[i] as u64,
            agglomerate_size: s[i] as u64,
        })
        .collect())
}

/// The runner's `run.json`, the fields the report uses.
#[derive(Debug, Clone, Default, Deserialize)]
pub struct RunRecord {
    pub scene: Option<PathBuf>,
    pub wall_time_s: Option<f64>,
    pub exit_status: Option<String>,
    pub duration_s: Option<f64>,
}

impl RunRecord {
    pub fn read(dir: &Path) -> Option<RunRecord> {
        let text = std::fs::read_to_string(dir.join("run.json")).ok()?;
        serde_json::from_str(&text).ok()
    }
}

/// The soil grains in the x-y plane, with the periodic images in y of those the boundary cuts,
/// each clipped to the domain by the figure.
pub fn cylinders_in_view(scene: &Scene) -> Vec<Circle2> {
    let period_y = scene.domain.as_ref().and_then(|d| d.periods()[1]);
    let mut out = Vec::new();
    for c in &scene.dem.cylinders {
        let shifts: &[f64] = match period_y {
            Some(p) => &[-p, 0.0, p],
            None => &[0.0],
        };
        for &s in shifts {
            out.push(Circle2 {
                center_m: [c.center_m[0], c.center_m[1] + s],
                radius_m: c.radius_m,
            });
        }
    }
    out
}

/// The numbers of one case folder.
pub fn summarize_case(
    dir: &Path,
    case: u32,
    scene_fallback: &Path,
) -> Result<CaseSummary, PaperError> {
    let run = RunRecord::read(dir).unwrap_or_default();
    let scene_path = run
        .scene
        .clone()
        .unwrap_or_else(|| scene_fallback.to_owned());
    let scene = Scene::load(&scene_path)?;
    let ts_path = dir.join("dem_timeseries.csv");
    let ts = Table::read(&ts_path)?;
    if ts.rows == 0 {
        return Err(read_error(&ts_path, "no rows"));
    }
    let last = |name: &str| -> Result<f64, PaperError> {
        Ok(*ts.need(name, &ts_path)?.last().expect("rows > 0"))
    };
    let time = ts.need("time_s", &ts_path)?;
    let mass = ts.need("mass_in_model_kg", &ts_path)?;
    let eq = equilibrium(time, mass);
    let particles = read_final_particles(&dir.join(crate::output::FINAL_PARTICLES_FILE))?;

    let insertion = scene.dem.insertion.as_ref();
    let cylinders = &scene.dem.cylinders;
    let first_column_x_m = cylinders
        .iter()
        .map(|c| c.center_m[0] - c.radius_m)
        .fold(f64::INFINITY, f64::min);
    let inlet_velocity_m_s = insertion.map_or(0.0, |i| i.velocity_m_s[0]);
    let entrance = Entrance {
        insertion_x_m: insertion.map_or(0.0, |i| i.plane_x_m),
        first_column_x_m,
        rate_per_s: insertion.map_or(0.0, |i| i.rate_per_s),
        inlet_velocity_m_s,
    };
    let flux = Table::read(&dir.join("fluid_flux.csv")).ok();
    let dp = flux.as_ref().and_then(|f| f.column("pressure_drop_pa"));
    let inserted = last("inserted")? as u64;
    let xs: Vec<f64> = particles.iter().map(|p| p.position_m[0]).collect();
    let clog = clogging(&entrance, &xs, inserted, dp);

    let (outlet, domain_y) = match &scene.domain {
        Some(d) => (
            scene.dem.outlet_x_m.unwrap_or(d.max_m[0]),
            (d.min_m[1], d.max_m[1]),
        ),
        None => (scene.dem.outlet_x_m.unwrap_or(0.0), (0.0, 0.0)),
    };
    let xy: Vec<[f64; 2]> = particles
        .iter()
        .map(|p| [p.position_m[0], p.position_m[1]])
        .collect();
    let uniformity = uniformity_cv(
        &xy,
        (entrance.insertion_x_m, outlet),
        domain_y,
        &cylinders_in_view(&scene),
    );
    let mut sizes: BTreeMap<u64, u64> = BTreeMap::new();
    for p in particles.iter().filter(|p| p.agglomerate_size >= 2) {
        sizes.insert(p.agglomerate, p.agglomerate_size);
    }
    let mean_size =
        (!sizes.is_empty()).then(|| sizes.values().sum::<u64>() as f64 / sizes.len() as f64);

    let final_mass = last("mass_in_model_kg")?;
    let in_domain = last("particles_in_domain")? as u64;
    let particle_mass =
        scene.particles.density_kg_m3 * std::f64::consts::PI * scene.particles.diameter_m.powi(3)
            / 6.0;
    let deposited = last("deposited")? as u64;
    Ok(CaseSummary {
        case,
        scene: scene_path.display().to_string(),
        charge_c: scene.dem.coulomb.as_ref().map_or(0.0, |c| c.charge_c),
        inlet_velocity_m_s,
        surface_energy_j_m2: scene
            .dem
            .material
            .as_ref()
            .map_or(0.0, |m| m.surface_energy_j_m2),
        // The last time stamp, without the round-off of n * dt (0.30000000000000004 s).
        simulated_duration_s: (time.last().expect("rows > 0") * 1e9).round() / 1e9,
        final_mass_in_model_kg: final_mass,
        final_particles_in_domain: in_domain,
        inserted,
        exited: last("exited")? as u64,
        // A column of later versions (and not written by every engine): 0 when absent.
        exited_inlet: last("exited_inlet").map_or(0, |v| v as u64),
        retained_fraction: (inserted > 0).then(|| final_mass / (inserted as f64 * particle_mass)),
        equilibrium_criterion: EQUILIBRIUM_CRITERION.to_owned(),
        equilibrium_reached: eq.reached,
        time_to_equilibrium_s: eq.time_s,
        equilibrium_mass_in_model_kg: eq.reached.then_some(eq.final_window_mean_kg),
        agglomerates: last("agglomerates")? as u64,
        largest_agglomerate: last("largest_agglomerate")? as u64,
        mean_agglomerate_size: mean_size,
        clogging_criterion: CLOGGING_CRITERION.to_owned(),
        clogged: clog.clogged,
        clogging: clog,
        deposited_on_cylinders: deposited,
        deposited_fraction: (in_domain > 0).then(|| deposited as f64 / in_domain as f64),
        uniformity_criterion: UNIFORMITY_CRITERION.to_owned(),
        uniformity_cv: uniformity,
        wall_time_s: run.wall_time_s,
        exit_status: run.exit_status,
    })
}

/// A verdict on one of the paper's findings.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Reproduced,
    NotReproduced,
    CannotTell(String),
}

/// One of the paper's findings (DESIGN.md case table), checked on our runs.
pub struct Finding {
    /// The finding in the paper's words, as REPORT.md names it.
    pub title: &'static str,
    pub verdict: Verdict,
    /// The numbers behind the verdict, one line each.
    pub evidence: Vec<String>,
}

/// The paper's findings, in the order of the DESIGN.md case table.
pub const FINDING_TITLES: [&str; 6] = [
    "Case 1: clogging at the entrance; most mass retained (of cases 1-3)",
    "Case 2: no clog, agglomerates; equilibrium after ~0.6 s",
    "Case 3: fewer, smaller agglomerates than case 2; least mass of cases 1-3",
    "Case 5: earlier equilibrium, lower mass than case 4",
    "Case 6: earliest equilibrium, lowest mass of cases 4-6; a few agglomerates",
    "Case 8: more mass in the model than case 7, more uniform, fewer agglomerates",
];

/// A sub-claim: true, false, or unknown with the reason.
type Claim = Result<bool, String>;

fn combine(claims: &[(String, Claim)]) -> (Verdict, Vec<String>) {
    let mut evidence = Vec::new();
    let mut any_false = false;
    let mut unknown = Vec::new();
    for (what, c) in claims {
        match c {
            Ok(true) => evidence.push(format!("yes: {what}")),
            Ok(false) => {
                any_false = true;
                evidence.push(format!("no: {what}"));
            }
            Err(why) => {
                unknown.push(why.clone());
                evidence.push(format!("cannot tell: {what} ({why})"));
            }
        }
    }
    let verdict = if any_false {
        Verdict::NotReproduced
    } else if !unknown.is_empty() {
        Verdict::CannotTell(unknown.join("; "))
    } else {
        Verdict::Reproduced
    };
    (verdict, evidence)
}

/// The mass compared between cases: the equilibrium mass when both reached one, else the
/// final mass (said in the evidence).
fn compared_mass(s: &CaseSummary, all_reached: bool) -> f64 {
    if all_reached {
        s.equilibrium_mass_in_model_kg
            .unwrap_or(s.final_mass_in_model_kg)
    } else {
        s.final_mass_in_model_kg
    }
}

fn ug(kg: f64) -> String {
    format!("{:.4} ug", kg * 1e9)
}

fn eq_text(s: &CaseSummary) -> String {
    match s.time_to_equilibrium_s {
        Some(t) => format!("case {}: equilibrium at {t:.3} s", s.case),
        None => format!(
            "case {}: no equilibrium within its {} s",
            s.case, s.simulated_duration_s
        ),
    }
}

/// `mass(a) < mass(b)` for every pair in `less`, as one claim with the numbers.
fn mass_order(cases: &[&CaseSummary], less: &[(u32, u32)]) -> (String, Claim) {
    let all_reached = cases.iter().all(|s| s.equilibrium_reached);
    let kind = if all_reached {
        "equilibrium mass"
    } else {
        "final mass (no equilibrium in every case)"
    };
    let get = |n: u32| cases.iter().find(|s| s.case == n).expect("case present");
    let ok = less
        .iter()
        .all(|&(a, b)| compared_mass(get(a), all_reached) < compared_mass(get(b), all_reached));
    let numbers: Vec<String> = cases
        .iter()
        .map(|s| format!("case {} {}", s.case, ug(compared_mass(s, all_reached))))
        .collect();
    let order: Vec<String> = less.iter().map(|(a, b)| format!("{a} < {b}")).collect();
    (
        format!("{kind} {} ({})", order.join(", "), numbers.join(", ")),
        Ok(ok),
    )
}

/// Equilibrium of `a` earlier than of `b`; a case without one counts as later than any that
/// has one; neither having one leaves it open.
fn earlier(a: &CaseSummary, b: &CaseSummary) -> Claim {
    match (a.time_to_equilibrium_s, b.time_to_equilibrium_s) {
        (Some(ta), Some(tb)) => Ok(ta < tb),
        (Some(_), None) => Ok(true),
        (None, Some(_)) => Ok(false),
        (None, None) => Err(format!(
            "neither case {} nor case {} reached equilibrium",
            a.case, b.case
        )),
    }
}

/// Checks every finding on the summaries at hand.
pub fn findings(summaries: &[CaseSummary]) -> Vec<Finding> {
    let get = |n: u32| summaries.iter().find(|s| s.case == n);
    let missing = |ns: &[u32]| -> Option<String> {
        let m: Vec<String> = ns
            .iter()
            .filter(|n| get(**n).is_none())
            .map(|n| n.to_string())
            .collect();
        (!m.is_empty()).then(|| format!("case {} not run", m.join(", ")))
    };
    let mut out = Vec::new();
    let mut push = |title: &'static str,
                    needs: &[u32],
                    check: &dyn Fn() -> Vec<(String, Claim)>| {
        let (verdict, evidence) = match missing(needs) {
            Some(why) => (Verdict::CannotTell(why), Vec::new()),
            None => {
                let (verdict, evidence) = combine(&check());
                // A "no" on a run shorter than the paper's is our early state against the
                // paper's state at 1 s: it does not refute the finding.
                let shortest = needs
                    .iter()
                    .filter_map(|n| get(*n))
                    .map(|s| s.simulated_duration_s)
                    .fold(f64::INFINITY, f64::min);
                let verdict = match verdict {
                    Verdict::NotReproduced if shortest < PAPER_DURATION_S => Verdict::CannotTell(format!(
                        "not yet: a 'no' below is the state at {shortest} s, shorter than the paper's {PAPER_DURATION_S} s"
                    )),
                    v => v,
                };
                (verdict, evidence)
            }
        };
        out.push(Finding {
            title,
            verdict,
            evidence,
        });
    };
    let clog_text = |s: &CaseSummary| {
        format!(
            "case {}: {} particles upstream of the first column vs {:.1} free-stream; pressure drop rise {}",
            s.case,
            s.clogging.upstream_particles,
            s.clogging.free_stream_upstream_particles,
            s.clogging
                .pressure_drop_rise
                .map_or("n/a".to_owned(), |r| format!("{:+.1} %", 100.0 * r))
        )
    };
    push(FINDING_TITLES[0], &[1, 2, 3], &|| {
        let (c1, c2, c3) = (get(1).unwrap(), get(2).unwrap(), get(3).unwrap());
        vec![
            (
                format!("case 1 clogged ({})", clog_text(c1)),
                Ok(c1.clogged),
            ),
            mass_order(&[c1, c2, c3], &[(2, 1), (3, 1)]),
        ]
    });
    push(FINDING_TITLES[1], &[2], &|| {
        let c2 = get(2).unwrap();
        let eq: Claim = match c2.time_to_equilibrium_s {
            Some(t) => Ok((0.4..=0.8).contains(&t)),
            None if c2.simulated_duration_s < PAPER_DURATION_S => Err(format!(
                "the run of {} s is shorter than the paper's 1 s",
                c2.simulated_duration_s
            )),
            None => Ok(false),
        };
        vec![
            (
                format!("case 2 not clogged ({})", clog_text(c2)),
                Ok(!c2.clogged),
            ),
            (
                format!(
                    "case 2 has agglomerates ({} at the end, largest {})",
                    c2.agglomerates, c2.largest_agglomerate
                ),
                Ok(c2.agglomerates > 0),
            ),
            (
                format!("equilibrium within 0.4-0.8 s ({})", eq_text(c2)),
                eq,
            ),
        ]
    });
    push(FINDING_TITLES[2], &[1, 2, 3], &|| {
        let (c1, c2, c3) = (get(1).unwrap(), get(2).unwrap(), get(3).unwrap());
        vec![
            (
                format!(
                    "fewer agglomerates in case 3 than in case 2 ({} vs {})",
                    c3.agglomerates, c2.agglomerates
                ),
                Ok(c3.agglomerates < c2.agglomerates),
            ),
            (
                format!(
                    "smaller largest agglomerate in case 3 than in case 2 ({} vs {})",
                    c3.largest_agglomerate, c2.largest_agglomerate
                ),
                Ok(c3.largest_agglomerate < c2.largest_agglomerate),
            ),
            mass_order(&[c1, c2, c3], &[(3, 1), (3, 2)]),
        ]
    });
    push(FINDING_TITLES[3], &[4, 5], &|| {
        let (c4, c5) = (get(4).unwrap(), get(5).unwrap());
        vec![
            (
                format!("earlier equilibrium ({}; {})", eq_text(c5), eq_text(c4)),
                earlier(c5, c4),
            ),
            mass_order(&[c4, c5], &[(5, 4)]),
        ]
    });
    push(FINDING_TITLES[4], &[4, 5, 6], &|| {
        let (c4, c5, c6) = (get(4).unwrap(), get(5).unwrap(), get(6).unwrap());
        let a: Claim = match (earlier(c6, c5), earlier(c6, c4)) {
            (Ok(x), Ok(y)) => Ok(x && y),
            (Err(e), _) | (_, Err(e)) => Err(e),
        };
        vec![
            (
                format!(
                    "earliest equilibrium ({}; {}; {})",
                    eq_text(c6),
                    eq_text(c5),
                    eq_text(c4)
                ),
                a,
            ),
            mass_order(&[c4, c5, c6], &[(6, 4), (6, 5)]),
            (
                format!(
                    "a few agglomerates in case 6 (at least one, no more than case 4: {} vs {})",
                    c6.agglomerates, c4.agglomerates
                ),
                Ok(c6.agglomerates >= 1 && c6.agglomerates <= c4.agglomerates),
            ),
        ]
    });
    push(FINDING_TITLES[5], &[7, 8], &|| {
        let (c7, c8) = (get(7).unwrap(), get(8).unwrap());
        let uniform: Claim = match (c8.uniformity_cv, c7.uniformity_cv) {
            (Some(a), Some(b)) => Ok(a < b),
            _ => Err("fewer than 10 particles in the pores".to_owned()),
        };
        let cv = |s: &CaseSummary| {
            s.uniformity_cv
                .map_or("n/a".to_owned(), |v| format!("{v:.3}"))
        };
        vec![
            mass_order(&[c7, c8], &[(7, 8)]),
            (
                format!("more uniform (bin-count CV {} vs {})", cv(c8), cv(c7)),
                uniform,
            ),
            (
                format!(
                    "fewer agglomerates ({} vs {})",
                    c8.agglomerates, c7.agglomerates
                ),
                Ok(c8.agglomerates < c7.agglomerates),
            ),
        ]
    });
    out
}

/// Series of the paper's mass figures: (file, title, cases).
pub const MASS_FIGURES: [(&str, &str, [u32; 3]); 3] = [
    (
        "mass_charge.png",
        "Mass in model, particle charge (cf. Figure 3a)",
        [1, 2, 3],
    ),
    (
        "mass_velocity.png",
        "Mass in model, injection velocity (cf. Figure 4a)",
        [4, 5, 6],
    ),
    (
        "mass_sed.png",
        "Mass in model, surface energy density (cf. Figure 5a)",
        [7, 8, 0],
    ),
];

fn write_text(path: &Path, text: &str) -> Result<(), PaperError> {
    std::fs::write(path, text).map_err(|source| PaperError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// Reads every `dir/caseN/` of `cases`, writes its `summary.json` and `distribution.png`, the
/// mass figures and `dir/REPORT.md`. `scenes` is where `caseN.toml` is when a folder has no
/// `run.json` naming its scene. Returns the summaries.
pub fn write_report(
    dir: &Path,
    cases: &[u32],
    scenes: &Path,
) -> Result<Vec<CaseSummary>, PaperError> {
    let mut summaries = Vec::new();
    let mut series: BTreeMap<u32, Vec<(f64, f64)>> = BTreeMap::new();
    for &n in cases {
        let case_dir = dir.join(format!("case{n}"));
        if !case_dir.join("dem_timeseries.csv").exists() {
            continue;
        }
        let s = summarize_case(&case_dir, n, &scenes.join(format!("case{n}.toml")))?;
        let json = serde_json::to_string_pretty(&s).expect("plain JSON") + "\n";
        write_text(&case_dir.join("summary.json"), &json)?;
        let ts = Table::read(&case_dir.join("dem_timeseries.csv"))?;
        let (t, m) = (
            ts.column("time_s").unwrap(),
            ts.column("mass_in_model_kg").unwrap(),
        );
        series.insert(n, t.iter().copied().zip(m.iter().copied()).collect());
        let scene = Scene::load(Path::new(&s.scene))?;
        let particles = read_final_particles(&case_dir.join(crate::output::FINAL_PARTICLES_FILE))?;
        let title = format!(
            "Case {n}: charge {:.0e} C, inlet {} m/s, SED {} J/m2; t = {:.4} s, {} particles, {} agglomerates",
            s.charge_c, s.inlet_velocity_m_s, s.surface_energy_j_m2, s.simulated_duration_s,
            s.final_particles_in_domain, s.agglomerates
        );
        figures::write_distribution_figure(
            &case_dir.join("distribution.png"),
            &title,
            &distribution_view(&scene),
            &particles,
        )?;
        summaries.push(s);
    }
    let mut figures_written = Vec::new();
    for (file, title, members) in MASS_FIGURES {
        let lines: Vec<MassSeries> = members
            .iter()
            .filter_map(|n| {
                let s = summaries.iter().find(|s| s.case == *n)?;
                Some(MassSeries {
                    label: format!(
                        "case {n}: {:.0e} C, {} m/s, SED {}",
                        s.charge_c, s.inlet_velocity_m_s, s.surface_energy_j_m2
                    ),
                    points: series[n].clone(),
                })
            })
            .collect();
        if lines.is_empty() {
            continue;
        }
        figures::write_mass_figure(&dir.join(file), title, &lines)?;
        figures_written.push((file, title));
    }
    let report = report_markdown(&summaries, &figures_written);
    write_text(&dir.join("REPORT.md"), &report)?;
    Ok(summaries)
}

/// What the distribution picture shows of a scene: the domain and the grains.
pub fn distribution_view(scene: &Scene) -> figures::DistributionView {
    let (min, max) = scene
        .domain
        .as_ref()
        .map_or(([0.0; 3], [3.74e-3, 1.2e-3, 0.0]), |d| (d.min_m, d.max_m));
    figures::DistributionView {
        x_range_m: (min[0], max[0]),
        y_range_m: (min[1], max[1]),
        grains: cylinders_in_view(scene),
        insertion_x_m: scene.dem.insertion.as_ref().map(|i| i.plane_x_m),
    }
}

fn opt(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map_or("-".to_owned(), f)
}

fn hours(s: f64) -> String {
    if s < 3600.0 {
        format!("{:.0} s", s)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// The text of REPORT.md.
pub fn report_markdown(summaries: &[CaseSummary], mass_figures: &[(&str, &str)]) -> String {
    let mut r = String::new();
    let _ = writeln!(r, "# The paper's eight cases, reproduced\n");
    let durations: Vec<f64> = summaries.iter().map(|s| s.simulated_duration_s).collect();
    let shortest = durations.iter().copied().fold(f64::INFINITY, f64::min);
    let longest = durations.iter().copied().fold(0.0, f64::max);
    let duration = if summaries.is_empty() {
        "no case was run".to_owned()
    } else if (longest - shortest).abs() < 1e-12 {
        format!("{shortest} s")
    } else {
        format!("{shortest}-{longest} s")
    };
    let _ = writeln!(
        r,
        "Simulated duration: {duration} per case (the paper: {PAPER_DURATION_S} s)."
    );
    if shortest < PAPER_DURATION_S {
        let _ = writeln!(
            r,
            "\n**These runs are shorter than the paper's {PAPER_DURATION_S} s** ({duration}): findings about \
             equilibrium and the final state compare our early state with the paper's late one, and \
             say \"cannot tell\" where the run is too short to decide."
        );
    }
    let total_wall: f64 = summaries.iter().filter_map(|s| s.wall_time_s).sum();
    let _ = writeln!(
        r,
        "\nWall time: {} summed over the {} cases here (each case's run.json; cases may run two at \
         a time), against the paper's 30-168 h per case on an 8-core i9-9900K (ANSYS FLUENT + \
         EDEM).\n",
        hours(total_wall),
        summaries.len()
    );
    let _ = writeln!(r, "## Cases\n");
    let _ = writeln!(r, "| case | charge (C) | inlet (m/s) | SED (J/m2) | simulated (s) | final mass in model | equilibrium (s) | equilibrium mass | agglomerates (largest) | clogged | on cylinders | exited: outlet, inlet | wall time (paper: 30-168 h) |");
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for s in summaries {
        let _ = writeln!(
            r,
            "| {} | {:.0e} | {} | {} | {} | {} | {} | {} | {} ({}) | {} | {} | {}, {} | {} |",
            s.case,
            s.charge_c,
            s.inlet_velocity_m_s,
            s.surface_energy_j_m2,
            s.simulated_duration_s,
            ug(s.final_mass_in_model_kg),
            opt(s.time_to_equilibrium_s, |t| format!("{t:.3}")),
            opt(s.equilibrium_mass_in_model_kg, ug),
            s.agglomerates,
            s.largest_agglomerate,
            if s.clogged { "yes" } else { "no" },
            s.deposited_on_cylinders,
            s.exited,
            s.exited_inlet,
            opt(s.wall_time_s, hours),
        );
    }
    let _ = writeln!(r, "\nMass in micrograms (ug); one particle is {} ug.", {
        let m = 2600.0 * std::f64::consts::PI * (20e-6f64).powi(3) / 6.0;
        format!("{:.4e}", m * 1e9)
    });
    let _ = writeln!(r, "Cases 4 and 7 are the same scenes as 3 and 6 (the paper's series bases); the runs are deterministic, so they repeat them.\n");
    let _ = writeln!(r, "## The paper's findings\n");
    for f in findings(summaries) {
        let verdict = match &f.verdict {
            Verdict::Reproduced => "**reproduced**".to_owned(),
            Verdict::NotReproduced => "**not reproduced**".to_owned(),
            Verdict::CannotTell(why) => format!("**cannot tell** ({why})"),
        };
        let _ = writeln!(r, "### {}\n\n{verdict}\n", f.title);
        for e in &f.evidence {
            let _ = writeln!(r, "- {e}");
        }
        let _ = writeln!(r);
    }
    let _ = writeln!(r, "## Figures\n");
    for (file, title) in mass_figures {
        let _ = writeln!(r, "![{title}]({file})\n");
    }
    for s in summaries {
        let _ = writeln!(
            r,
            "![Case {n}: particles in the pores at t = {t} s](case{n}/distribution.png)\n",
            n = s.case,
            t = s.simulated_duration_s
        );
    }
    let _ = writeln!(r, "## Criteria\n");
    let _ = writeln!(r, "- Equilibrium: {EQUILIBRIUM_CRITERION}.");
    let _ = writeln!(r, "- Clogging: {CLOGGING_CRITERION}.");
    let _ = writeln!(r, "- Uniformity: {UNIFORMITY_CRITERION}.");
    let _ = writeln!(r, "- Agglomerates: connected components of 2 or more particles of the contact graph at the end; deposition: particles touching a cylinder at the end.");
    let _ = writeln!(r, "- Masses compared between cases are equilibrium masses when every case compared reached one, else final masses.");
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(f: impl Fn(f64) -> f64, end: f64, dt: f64) -> (Vec<f64>, Vec<f64>) {
        let n = (end / dt).round() as usize;
        let t: Vec<f64> = (0..=n).map(|i| i as f64 * dt).collect();
        let m = t.iter().map(|&t| f(t)).collect();
        (t, m)
    }

    /// M = M0 (1 - exp(-t/tau)) enters the 5 % band at t = tau ln 20 (to one sample), and the
    /// equilibrium mass is M0 (the final window mean, e^-8 off).
    #[test]
    fn exponential_approach_reaches_equilibrium_at_tau_ln_20() {
        let tau = 0.1;
        let (t, m) = samples(|t| 2.0 * (1.0 - (-t / tau).exp()), 1.0, 1e-3);
        let eq = equilibrium(&t, &m);
        assert!(eq.reached);
        // The band is around the window mean (slightly below 2), so entry is a touch earlier.
        let expected = tau * 20f64.ln();
        assert!(
            (eq.time_s.unwrap() - expected).abs() < 2e-3,
            "{eq:?} vs {expected}"
        );
        assert!((eq.final_window_mean_kg - 2.0).abs() < 2.0 * 1e-3);
    }

    /// A series still rising steadily (filling, no outflow yet) has no equilibrium.
    #[test]
    fn a_linear_ramp_has_no_equilibrium() {
        let (t, m) = samples(|t| t, 1.0, 1e-3);
        let eq = equilibrium(&t, &m);
        assert!(!eq.reached);
        assert_eq!(eq.time_s, None);
    }

    /// An overshoot that leaves the band late counts: equilibrium starts after the last exit.
    #[test]
    fn a_late_excursion_delays_equilibrium() {
        let (t, m) = samples(
            |t| {
                if t < 0.2 {
                    t * 5.0
                } else if (0.5..0.55).contains(&t) {
                    1.2
                } else {
                    1.0
                }
            },
            1.0,
            1e-2,
        );
        let eq = equilibrium(&t, &m);
        assert!(eq.reached);
        assert!((eq.time_s.unwrap() - 0.55).abs() < 1e-9, "{eq:?}");
        // An empty model is never "in equilibrium".
        let (t, m) = samples(|_| 0.0, 1.0, 1e-2);
        assert!(!equilibrium(&t, &m).reached);
    }

    const ENTRANCE: Entrance = Entrance {
        insertion_x_m: 0.3e-3,
        first_column_x_m: 0.58e-3,
        rate_per_s: 1000.0,
        inlet_velocity_m_s: 0.002,
    };

    /// Free-stream hold-up between 0.3 and 0.58 mm at 0.002 m/s and 1000/s: 140 particles.
    #[test]
    fn clogging_compares_the_upstream_holdup_with_the_free_stream() {
        let mut xs = vec![0.4e-3; 200];
        xs.extend(vec![1.0e-3; 300]);
        let c = clogging(&ENTRANCE, &xs, 1000, None);
        assert!((c.free_stream_upstream_particles - 140.0).abs() < 1e-9);
        assert_eq!(c.upstream_particles, 200);
        assert!(!c.clogged, "200 < 2 x 140");
        let xs = vec![0.5e-3; 300];
        assert!(clogging(&ENTRANCE, &xs, 1000, None).clogged);
        // Early in a run the hold-up cannot exceed what was inserted: never clogged then.
        let xs = vec![0.35e-3; 5];
        let c = clogging(&ENTRANCE, &xs, 5, None);
        assert_eq!(c.free_stream_upstream_particles, 5.0);
        assert!(!c.clogged);
    }

    #[test]
    fn a_pressure_drop_rise_above_20_percent_is_clogging() {
        let c = clogging(&ENTRANCE, &[], 0, Some(&[100.0, 110.0, 119.0]));
        assert!(!c.clogged);
        assert!((c.pressure_drop_rise.unwrap() - 0.19).abs() < 1e-12);
        assert!(clogging(&ENTRANCE, &[], 0, Some(&[100.0, 125.0])).clogged);
    }

    /// Evenly spread particles have CV 0; all in one bin have CV sqrt(bins - 1).
    #[test]
    fn uniformity_is_zero_for_an_even_spread() {
        let even: Vec<[f64; 2]> = (0..10)
            .flat_map(|i| (0..10).map(move |j| [(i as f64 + 0.5) * 1e-4, (j as f64 + 0.5) * 1e-4]))
            .collect();
        let cv = uniformity_cv(&even, (0.0, 1e-3), (0.0, 1e-3), &[]).unwrap();
        assert!(cv.abs() < 1e-12);
        let lumped = vec![[0.5e-4, 0.5e-4]; 100];
        let cv = uniformity_cv(&lumped, (0.0, 1e-3), (0.0, 1e-3), &[]).unwrap();
        assert!((cv - 99f64.sqrt()).abs() < 1e-9, "{cv}");
        assert_eq!(
            uniformity_cv(&lumped[..5], (0.0, 1e-3), (0.0, 1e-3), &[]),
            None
        );
    }

    #[test]
    fn csv_tables_are_read_by_column_name() {
        let t = Table::parse("time_s,mass_in_model_kg\n0e0,0e0\n1e-3,2.5e-11\n").unwrap();
        assert_eq!(t.rows, 2);
        assert_eq!(t.column("mass_in_model_kg").unwrap(), &[0.0, 2.5e-11]);
        assert!(Table::parse("a,b\n1\n").unwrap_err().contains("row 2"));
    }

    fn summary(case: u32) -> CaseSummary {
        CaseSummary {
            case,
            scene: String::new(),
            charge_c: 1e-14,
            inlet_velocity_m_s: 0.002,
            surface_energy_j_m2: 0.1,
            simulated_duration_s: 1.0,
            final_mass_in_model_kg: 1e-9,
            final_particles_in_domain: 100,
            inserted: 1000,
            exited: 900,
            exited_inlet: 0,
            retained_fraction: Some(0.1),
            equilibrium_criterion: String::new(),
            equilibrium_reached: true,
            time_to_equilibrium_s: Some(0.6),
            equilibrium_mass_in_model_kg: Some(1e-9),
            agglomerates: 3,
            largest_agglomerate: 4,
            mean_agglomerate_size: Some(3.0),
            clogging_criterion: String::new(),
            clogged: false,
            clogging: clogging(&ENTRANCE, &[], 0, None),
            deposited_on_cylinders: 0,
            deposited_fraction: Some(0.0),
            uniformity_criterion: String::new(),
            uniformity_cv: Some(1.0),
            wall_time_s: Some(60.0),
            exit_status: Some("finished".to_owned()),
        }
    }

    /// Summaries built to match the paper reproduce every finding; the report names them all.
    #[test]
    fn summaries_that_match_the_paper_reproduce_every_finding() {
        let mut s: Vec<CaseSummary> = (1..=8).map(summary).collect();
        let set_mass = |s: &mut CaseSummary, m: f64| {
            s.final_mass_in_model_kg = m;
            s.equilibrium_mass_in_model_kg = Some(m);
        };
        s[0].clogged = true;
        set_mass(&mut s[0], 5e-9);
        set_mass(&mut s[1], 3e-9);
        s[2].agglomerates = 1;
        s[2].largest_agglomerate = 2;
        set_mass(&mut s[2], 2e-9);
        set_mass(&mut s[3], 2e-9);
        s[4].time_to_equilibrium_s = Some(0.4);
        set_mass(&mut s[4], 1e-9);
        s[5].time_to_equilibrium_s = Some(0.2);
        s[5].agglomerates = 2;
        set_mass(&mut s[5], 0.5e-9);
        set_mass(&mut s[6], 0.5e-9);
        s[7].agglomerates = 1;
        s[7].uniformity_cv = Some(0.5);
        set_mass(&mut s[7], 0.8e-9);
        for f in findings(&s) {
            assert_eq!(
                f.verdict,
                Verdict::Reproduced,
                "{}: {:?}",
                f.title,
                f.evidence
            );
        }
        // Flip one: case 8 with less mass than case 7.
        set_mass(&mut s[7], 0.1e-9);
        let f = findings(&s);
        assert_eq!(f[5].verdict, Verdict::NotReproduced);
        let text = report_markdown(&s, &[]);
        for title in FINDING_TITLES {
            assert!(text.contains(title), "{title}");
        }
        // On runs shorter than the paper's 1 s a "no" cannot refute the finding.
        let mut short = s.clone();
        short.iter_mut().for_each(|c| c.simulated_duration_s = 0.01);
        assert!(matches!(
            findings(&short)[5].verdict,
            Verdict::CannotTell(_)
        ));
        // Without case 1 the findings that need it cannot be told.
        let f = findings(&s[1..]);
        assert!(matches!(f[0].verdict, Verdict::CannotTell(_)));
    }
}
