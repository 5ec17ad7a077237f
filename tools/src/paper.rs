//! The paper's eight cases (docs/PAPER.md case table, paper section 3, Figures 3-5): what a case's
//! run folder says once the run is over, against the paper's findings.
//!
//! A case folder (`results/paper/caseN/`) holds what the runner and both engines wrote:
//! `dem_timeseries.csv`, `particles_final.csv`, `fluid_flux.csv` (finite-volume fluid only) and
//! `run.json`. From them [`summarize_case`] computes the numbers of `summary.json`, with the
//! criteria stated here once (the DEM's measurements, [`crate::observables`] and the immobile
//! count, take their thresholds from here):
//!
//! - equilibrium ([`equilibrium`]): from the first time t after which the least-squares slope
//!   of the mass in model over every [`EQUILIBRIUM_WINDOW_S`] (0.1 s) window starting at t or
//!   later stays below [`EQUILIBRIUM_SLOPE_FRACTION`] (5 %) of the injection mass rate
//!   (rate_per_s x particle mass) in magnitude; the equilibrium mass is the mean from t to the
//!   end. A 90-particle count fluctuates by a few particles from sample to sample: a slope over
//!   0.1 s averages that out, where a band around a mean is crossed by single samples;
//! - clogging ([`clogging`]): at least one pore throat blocked at the end, or the pack's
//!   permeability fallen below [`CLOG_PERMEABILITY_FRACTION`] (half) of the clean pack's. A
//!   throat is blocked when the particle volume in it exceeds [`THROAT_BLOCKED_OCCUPANCY`]
//!   (0.3) of its open volume. The throats are the gaps between neighbouring grains, centre
//!   distance below [`THROAT_NEIGHBOUR_FACTOR`] (1.5) x the smallest, periodic images counted;
//!   the region of a throat is its gap segment widened to one particle diameter
//!   (crate::observables). A jam of agglomerates in front of a throat leaves the gap itself
//!   nearly empty and stops the flow all the same; at the fixed inlet flow rate Darcy's law
//!   makes the permeability inversely proportional to the pressure drop across the model, so
//!   the second test is the pressure drop at the end more than twice that of the first row of
//!   fluid_flux.csv (docs/PAPER.md, Criteria, "Clogging (permeability)"). The
//!   earlier rule (hold-up upstream of the first column above [`CLOG_HOLDUP_FACTOR`] (2) x the
//!   free stream's, or the pressure drop risen by more than [`CLOG_PRESSURE_RISE`] (20 %)) is
//!   still computed and reported beside it, but does not decide;
//! - immobile (attached) particles: in contact with another particle, a wall or a cylinder and
//!   slower than [`IMMOBILE_SPEED_FRACTION`] (1 %) of the fluid speed sampled at the particle,
//!   at the end of every coupling step for more than [`IMMOBILE_HOLD_S`] (10 ms) in a row;
//! - uniformity ([`uniformity_cv`]): coefficient of variation of the particle count over
//!   0.1 mm x 0.1 mm bins of the pore space between the insertion plane and the outlet;
//! - run-to-run spread ([`replicate_spread`]): cases 4 and 7 are cases 3 and 6 with other
//!   insertion seeds, and cases 1, 2, 3, 5, 6 and 8 have seed replicates
//!   (`cases/paper/replicates/caseN-seedS.toml`, [`SEED_REPLICATES`], run by
//!   `reproduce-paper --replicates` into `caseN-seedS/`; [`replicate_groups`]). A case's numbers
//!   are held to the largest relative difference of two runs of its own group where two of it
//!   were run, else to the pairs at the same inlet velocity (the largest of them, or of all
//!   pairs at a velocity without one). A comparison of two cases says "cannot tell" unless
//!   their relative difference exceeds the larger of the two cases' spreads.
//!
//! [`write_report`] then draws the figures and writes `REPORT.md`, one verdict per finding.

use crate::figures::{self, Circle2, FigureError, MassSeries};
use cfddem_scene::{Scene, SceneError};
use dem_solver::observables::{SceneObservables, ThroatMeasure};
pub use dem_solver::observables::{
    IMMOBILE_HOLD_S, IMMOBILE_SPEED_FRACTION, THROAT_BLOCKED_OCCUPANCY, THROAT_NEIGHBOUR_FACTOR,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Equilibrium: the window of the least-squares slope of the mass in model, s.
pub const EQUILIBRIUM_WINDOW_S: f64 = 0.1;
/// Equilibrium: |dM/dt| below this fraction of the injection mass rate.
pub const EQUILIBRIUM_SLOPE_FRACTION: f64 = 0.05;
/// Clogging, the earlier rule (reported, not deciding): the hold-up upstream of the first
/// column exceeds this many free-stream ones.
pub const CLOG_HOLDUP_FACTOR: f64 = 2.0;
/// Clogging, the earlier rule (reported, not deciding): the pressure drop across the model
/// rose by more than this fraction.
pub const CLOG_PRESSURE_RISE: f64 = 0.2;
/// Clogging: the pack's permeability at the end below this fraction of the clean pack's, that
/// is the pressure drop at the fixed inlet flow rate risen to more than its inverse (twice).
/// Every run of the hexagonal lattice rises by at most 40 %, the staggered lattice's case 1,
/// jammed in front of its throats, by 240-320 % (docs/PAPER.md, Criteria, "Clogging
/// (permeability)").
pub const CLOG_PERMEABILITY_FRACTION: f64 = 0.5;
/// Bin size of the uniformity measure, m.
pub const UNIFORMITY_BIN_M: f64 = 1e-4;
/// The paper's simulated duration of every case, s.
pub const PAPER_DURATION_S: f64 = 1.0;
/// Cases 4 and 7: the scenes of cases 3 and 6 with other insertion seeds.
const REPLICATE_CASES: [(u32, u32); 2] = [(3, 4), (6, 7)];

/// The seed replicates, (case, insertion seed): `cases/paper/replicates/caseN-seedS.toml`, the
/// scene of case N with seed S (nzvi-base.toml has seed 1, case 4 seed 4 and case 7 seed 7).
/// Seed 4 gives the cases without a pair their own one; seeds 2 and 3 add a third and fourth
/// seed where two seeds agreed on a count of a handful (the deposits of cases 6-8), where a
/// count scatters most (case 1's agglomerates and deposits: a fourth seed) or where one pair's
/// close agreement was the whole tolerance (cases 3/4's deposits); a third seed of case 5 and a
/// fourth of case 2 narrow their prediction intervals (two runs give Student's t 12.7, three
/// 4.3, four 3.2; tools/src/compare.rs): docs/TRADEOFFS.md, "The seed replicates".
pub const SEED_REPLICATES: [(u32, u32); 13] = [
    (1, 4),
    (2, 4),
    (5, 4),
    (8, 4),
    (1, 2),
    (2, 2),
    (3, 2),
    (6, 2),
    (6, 3),
    (8, 2),
    (1, 3),
    (5, 2),
    (2, 3),
];
/// Case `SEED_REPLICATE_OFFSET * S + n` is case n with insertion seed S.
pub const SEED_REPLICATE_OFFSET: u32 = 100;

/// The number of case `n` with insertion seed `seed`, a seed replicate.
pub fn seed_replicate_number(n: u32, seed: u32) -> u32 {
    SEED_REPLICATE_OFFSET * seed + n
}

/// The numbers of case `n`'s seed replicates, in the order of [`SEED_REPLICATES`].
pub fn seed_replicates(n: u32) -> impl Iterator<Item = u32> {
    SEED_REPLICATES
        .into_iter()
        .filter(move |&(case, _)| case == n)
        .map(|(case, seed)| seed_replicate_number(case, seed))
}

/// `cases`, then the seed replicates of each.
pub fn with_seed_replicates(cases: &[u32]) -> Vec<u32> {
    with_seed_replicates_of(cases, |_| true)
}

/// `cases`, then the seed replicates of each whose seed `keep` accepts.
pub fn with_seed_replicates_of(cases: &[u32], keep: impl Fn(u32) -> bool) -> Vec<u32> {
    let replicates = cases
        .iter()
        .flat_map(|&n| seed_replicates(n))
        .filter(|&r| case_of(r).1.is_some_and(&keep));
    cases.iter().copied().chain(replicates).collect()
}

/// The replicate groups: cases with the same scene and other insertion seeds, whose
/// differences are the run-to-run spread. Cases 3/4 and 6/7 with the seed replicates of their
/// first case, then each other case with seed replicates and those.
pub fn replicate_groups() -> Vec<Vec<u32>> {
    let paired = REPLICATE_CASES.map(|(a, b)| {
        let mut g = vec![a, b];
        g.extend(seed_replicates(a));
        g
    });
    let mut seeded: Vec<u32> = SEED_REPLICATES
        .into_iter()
        .map(|(case, _)| case)
        .filter(|&c| !paired.iter().any(|g| g.contains(&c)))
        .collect();
    seeded.sort_unstable();
    seeded.dedup();
    let own = seeded.into_iter().map(|n| {
        let mut g = vec![n];
        g.extend(seed_replicates(n));
        g
    });
    paired.into_iter().chain(own).collect()
}

/// Every pair within a replicate group.
pub fn replicate_pairs() -> Vec<(u32, u32)> {
    replicate_groups()
        .iter()
        .flat_map(|g| pairs_of(g).map(|(&a, &b)| (a, b)).collect::<Vec<_>>())
        .collect()
}

/// Every unordered pair of `items`, each once, in order.
fn pairs_of<T>(items: &[T]) -> impl Iterator<Item = (&T, &T)> {
    items
        .iter()
        .enumerate()
        .flat_map(move |(i, a)| items[i + 1..].iter().map(move |b| (a, b)))
}

/// The paper case a number stands for, and the seed replicate's seed if it is one.
fn case_of(n: u32) -> (u32, Option<u32>) {
    match n / SEED_REPLICATE_OFFSET {
        0 => (n, None),
        seed => (n % SEED_REPLICATE_OFFSET, Some(seed)),
    }
}

/// The folder of case (or seed replicate) `n` in a reproduction: `case1`, `case1-seed4`,
/// `case6-seed2`.
pub fn case_folder(n: u32) -> String {
    match case_of(n) {
        (case, Some(seed)) => format!("case{case}-seed{seed}"),
        (case, None) => format!("case{case}"),
    }
}

/// The scene of case (or seed replicate) `n` in the folder of the paper's scenes:
/// `caseN.toml`, `replicates/caseN-seedS.toml`.
pub fn case_scene(scenes: &Path, n: u32) -> PathBuf {
    let file = format!("{}.toml", case_folder(n));
    match case_of(n) {
        (_, Some(_)) => scenes.join("replicates").join(file),
        (_, None) => scenes.join(file),
    }
}

/// How a report names case (or seed replicate) `n`: `1`, `1 (seed 4)`.
pub fn case_label(n: u32) -> String {
    match case_of(n) {
        (case, Some(seed)) => format!("{case} (seed {seed})"),
        (case, None) => case.to_string(),
    }
}

/// How a report names a replicate pair: `cases 3/4`, `case 1, seeds 1/4`, `case 6, seeds 2/3`,
/// `cases 7 and 6 (seed 2)`.
fn pair_label(a: u32, b: u32) -> String {
    match (case_of(a), case_of(b)) {
        ((_, None), (_, None)) => format!("cases {a}/{b}"),
        ((ca, None), (cb, Some(sb))) if ca == cb => format!("case {ca}, seeds 1/{sb}"),
        ((ca, Some(sa)), (cb, Some(sb))) if ca == cb => format!("case {ca}, seeds {sa}/{sb}"),
        _ => format!("cases {} and {}", case_label(a), case_label(b)),
    }
}

/// How a report names a replicate group: `cases 3/4`, `case 1, seeds 1/4/2`, `cases 6/7, case
/// 6 with seeds 2/3`.
fn group_label(g: &[u32]) -> String {
    let plain: Vec<String> = g
        .iter()
        .filter(|&&n| case_of(n).1.is_none())
        .map(u32::to_string)
        .collect();
    let seeds: Vec<String> = g
        .iter()
        .filter_map(|&n| case_of(n).1)
        .map(|s| s.to_string())
        .collect();
    match (plain.as_slice(), seeds.is_empty()) {
        ([one], false) => format!("case {one}, seeds 1/{}", seeds.join("/")),
        (_, true) => format!("cases {}", plain.join("/")),
        ([first, ..], false) => format!(
            "cases {}, case {first} with seed{} {}",
            plain.join("/"),
            if seeds.len() == 1 { "" } else { "s" },
            seeds.join("/")
        ),
        ([], false) => format!("seeds {}", seeds.join("/")),
    }
}

const EQUILIBRIUM_CRITERION: &str = "from the first time t after which the least-squares slope of the mass in model over every 0.1 s window starting at t or later stays below 5 % of the injection mass rate (rate_per_s x particle mass) in magnitude; equilibrium mass: the mean from t to the end";
const CLOGGING_CRITERION: &str = "at least one pore throat blocked at the end, or the permeability halved. A throat is blocked when the particle volume (particles counted by their centre) in its region exceeds 0.3 of its open volume, the region being the gap segment between two neighbouring grains (centre distance below 1.5 x the smallest, periodic images counted) widened to one particle diameter, over the slab's thickness. The permeability is halved when the pressure drop across the model (fluid_flux.csv) at the end is more than twice that of its first row: at the fixed inlet flow rate Darcy's law makes the permeability inversely proportional to it, and a jam in front of a throat, which leaves the gap nearly empty, shows there. The earlier rule, particles upstream of the first cylinder column at the end > 2 x the free-stream hold-up or pressure drop risen by > 20 %, is reported beside it and does not decide";
const UNIFORMITY_CRITERION: &str = "coefficient of variation of particle counts over 0.1 x 0.1 mm bins (x-y) between the insertion plane and the outlet whose centre lies in the pore space; lower = more uniform";
const IMMOBILE_CRITERION: &str = "particles in contact (with another particle, a wall or a cylinder) and slower than 1 % of the fluid speed sampled at the particle, at the end of every coupling step for more than 10 ms in a row";
const SPREAD_CRITERION: &str = "cases 4 and 7 are cases 3 and 6 with other insertion seeds, and cases 1, 2, 3, 5, 6 and 8 have seed replicates (seeds 4, 2 and 3: cases/paper/replicates/, reproduce-paper --replicates); a case's spread is the largest relative difference |a - b| / mean(|a|, |b|) of two runs of its own group (the case, its pair and its seed replicates) where two of them were run, else of the pairs at its inlet velocity (the largest of them), else the largest of all pairs; a comparison of two cases says 'cannot tell' unless their relative difference exceeds the larger of their two spreads. Equal numbers are always inside the spread; a pair of which only one case has the number (an equilibrium reached in one replicate only) has an unbounded spread";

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
    /// Mean mass in model from that time to the end, kg (when reached): the equilibrium mass.
    pub mass_kg: Option<f64>,
    /// Least-squares slope of the mass over the last full window, kg/s.
    pub final_slope_kg_s: Option<f64>,
    /// The bound on |dM/dt|, kg/s: EQUILIBRIUM_SLOPE_FRACTION x the injection mass rate.
    pub slope_limit_kg_s: f64,
}

/// Least-squares slope of y(t); `None` with fewer than 3 samples or no spread in t.
pub fn least_squares_slope(t: &[f64], y: &[f64]) -> Option<f64> {
    let n = t.len().min(y.len());
    if n < 3 {
        return None;
    }
    let (t_mean, y_mean) = (
        t[..n].iter().sum::<f64>() / n as f64,
        y[..n].iter().sum::<f64>() / n as f64,
    );
    let (mut sty, mut stt) = (0.0, 0.0);
    for (ti, yi) in t[..n].iter().zip(&y[..n]) {
        sty += (ti - t_mean) * (yi - y_mean);
        stt += (ti - t_mean) * (ti - t_mean);
    }
    (stt > 0.0).then(|| sty / stt)
}

/// The equilibrium criterion on (t, mass) samples in time order, with the injection mass rate
/// in kg/s: the windows [t_k, t_k + EQUILIBRIUM_WINDOW_S] start at every sample k whose window
/// ends within the run; the time is the earliest start from which every later window's slope
/// stays below EQUILIBRIUM_SLOPE_FRACTION x the injection mass rate in magnitude. An empty
/// model (mean mass 0) and a scene without injection never reach it.
pub fn equilibrium(time_s: &[f64], mass_kg: &[f64], injection_mass_rate_kg_s: f64) -> Equilibrium {
    let limit = EQUILIBRIUM_SLOPE_FRACTION * injection_mass_rate_kg_s.abs();
    let n = time_s.len().min(mass_kg.len());
    let mut out = Equilibrium {
        reached: false,
        time_s: None,
        mass_kg: None,
        final_slope_kg_s: None,
        slope_limit_kg_s: limit,
    };
    let Some(&t_end) = time_s[..n].last() else {
        return out;
    };
    // Output times are n x interval in floating point: a window of 0.1 s holds the samples
    // within it to 1e-9 of its length.
    let slack = 1e-9 * EQUILIBRIUM_WINDOW_S;
    let window_end = |k: usize| {
        let stop = time_s[k] + EQUILIBRIUM_WINDOW_S + slack;
        k + time_s[k..n].partition_point(|&t| t <= stop)
    };
    // Walk back from the last window that ends within the run while the windows stay level.
    let mut level_from = None;
    let mut k = time_s[..n].partition_point(|&t| t + EQUILIBRIUM_WINDOW_S <= t_end + slack);
    while k > 0 {
        k -= 1;
        let e = window_end(k);
        let slope = least_squares_slope(&time_s[k..e], &mass_kg[k..e]);
        if out.final_slope_kg_s.is_none() {
            out.final_slope_kg_s = slope;
        }
        match slope {
            Some(s) if s.abs() < limit => level_from = Some(k),
            _ => break,
        }
    }
    let Some(k) = level_from else { return out };
    let mean = mass_kg[k..n].iter().sum::<f64>() / (n - k) as f64;
    if mean > 0.0 {
        out.reached = true;
        out.time_s = Some(time_s[k]);
        out.mass_kg = Some(mean);
    }
    out
}

/// The clogging criterion's numbers (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Clogging {
    /// The verdict: at least one throat blocked at the end, or the permeability halved.
    pub clogged: bool,
    /// The pack's permeability at the end below [`CLOG_PERMEABILITY_FRACTION`] of the clean
    /// pack's (the pressure drop doubled); false in summaries written before the rule.
    #[serde(default)]
    pub permeability_fallen: bool,
    /// The throat measure at the end (particles_final.csv).
    pub throats: ThroatMeasure,
    /// The earlier rule, hold-up or pressure-drop rise: reported, not deciding.
    pub holdup_or_pressure_rule: bool,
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
    throats: ThroatMeasure,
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
    // Permeability ratio k / k0 = dp0 / dp at a fixed flow rate (Darcy).
    let permeability_fallen = rise.is_some_and(|r| 1.0 / (1.0 + r) < CLOG_PERMEABILITY_FRACTION);
    Clogging {
        clogged: throats.blocked > 0 || permeability_fallen,
        permeability_fallen,
        throats,
        holdup_or_pressure_rule: held_up || rise.is_some_and(|r| r > CLOG_PRESSURE_RISE),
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
    /// Mass of the particles between the first and the last grain column at the end, kg
    /// (column mass_in_pack_kg; absent from older outputs).
    pub final_mass_in_pack_kg: Option<f64>,
    pub final_particles_in_domain: u64,
    pub inserted: u64,
    /// Left through the outlet.
    pub exited: u64,
    /// Pushed back upstream out through the inlet face (dem.inlet_x_m).
    #[serde(default)]
    pub exited_inlet: u64,
    /// Effluent concentration C/C0 over the final EQUILIBRIUM_WINDOW_S of the run: particles
    /// out through the outlet per second over the injection rate.
    pub effluent_c_over_c0: Option<f64>,
    /// Inlet losses over the same window: particles out back through the inlet face per
    /// second, 1/s.
    pub inlet_loss_rate_per_s: Option<f64>,
    /// Mass in model / mass inserted, at the end.
    pub retained_fraction: Option<f64>,
    pub equilibrium_criterion: String,
    pub equilibrium_reached: bool,
    pub time_to_equilibrium_s: Option<f64>,
    /// The mean mass in model from the time to equilibrium to the end, when reached.
    pub equilibrium_mass_in_model_kg: Option<f64>,
    /// Slope of the mass in model over the last 0.1 s window, and the equilibrium's bound on
    /// its magnitude, kg/s.
    pub final_mass_slope_kg_s: Option<f64>,
    pub equilibrium_slope_limit_kg_s: f64,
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
    /// Particles touching a cylinder, mean over the last [`EQUILIBRIUM_WINDOW_S`] (0.1 s) of
    /// the run: the count at one instant is one sample of a count that passing particles
    /// change from one output step to the next (cases 6-8: 1-13 around 6 over 0.9-1 s).
    /// `None` in summaries written before it.
    #[serde(default)]
    pub deposited_mean_last_window: Option<f64>,
    /// Agglomerates, mean over the last [`EQUILIBRIUM_WINDOW_S`] (0.1 s): pairs form and part
    /// between output steps (case 2: 26-32 over 0.9-1 s, a standard deviation of 1.8-2.8 in
    /// each seed). `None` in summaries written before it.
    #[serde(default)]
    pub agglomerates_mean_last_window: Option<f64>,
    pub deposited_fraction: Option<f64>,
    pub immobile_criterion: String,
    /// Immobile (attached) particles at the end (column immobile; absent from older outputs).
    pub immobile: Option<u64>,
    pub uniformity_criterion: String,
    pub uniformity_cv: Option<f64>,
    pub wall_time_s: Option<f64>,
    pub exit_status: Option<String>,
    /// The fluid's velocity along gravity (fluid_flux.csv, positive downwards), m/s: the
    /// largest over the run of its mean over the entry zone (upstream of the first grain
    /// column), and its largest magnitude anywhere in the entry zone and the pack. With the
    /// particles' weight carried per column these stay at each particle's own wake
    /// (docs/COUPLING.md, "Gravity along a periodic axis").
    pub fluid_along_g_entry_mean_m_s: Option<f64>,
    pub fluid_along_g_largest_m_s: Option<f64>,
    /// The particles' mean velocity along z at the end (z momentum over their mass), m/s.
    pub particles_mean_vz_final_m_s: Option<f64>,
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

/// Particles per second through a boundary over the final `window_s` of the run, from its
/// cumulative count: (count(T) - count(t0)) / (T - t0), t0 the first sample at or after
/// T - window_s (the whole run if shorter). `None` without two distinct times.
pub fn final_rate_per_s(time_s: &[f64], cumulative: &[f64], window_s: f64) -> Option<f64> {
    let n = time_s.len().min(cumulative.len());
    let t_end = *time_s[..n].last()?;
    let k = time_s[..n].partition_point(|&t| t < t_end - window_s - 1e-9 * window_s);
    let dt = t_end - time_s[k];
    (dt > 0.0).then(|| (cumulative[n - 1] - cumulative[k]) / dt)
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
    // Columns of later versions, and not written by every engine: `None` when absent.
    let last_if = |name: &str| ts.column(name).and_then(|c| c.last().copied());
    let time = ts.need("time_s", &ts_path)?;
    let mass = ts.need("mass_in_model_kg", &ts_path)?;
    let insertion = scene.dem.insertion.as_ref();
    let rate_per_s = insertion.map_or(0.0, |i| i.rate_per_s);
    let particle_mass =
        scene.particles.density_kg_m3 * std::f64::consts::PI * scene.particles.diameter_m.powi(3)
            / 6.0;
    let eq = equilibrium(time, mass, rate_per_s * particle_mass);
    let particles = read_final_particles(&dir.join(dem_solver::output::FINAL_PARTICLES_FILE))?;
    let outflow = |column: &str| {
        ts.column(column)
            .and_then(|c| final_rate_per_s(time, c, EQUILIBRIUM_WINDOW_S))
    };
    let effluent = outflow("exited")
        .filter(|_| rate_per_s > 0.0)
        .map(|r| r / rate_per_s);

    let cylinders = &scene.dem.cylinders;
    let first_column_x_m = cylinders
        .iter()
        .map(|c| c.center_m[0] - c.radius_m)
        .fold(f64::INFINITY, f64::min);
    let inlet_velocity_m_s = scene.insertion_velocity_m_s().map_or(0.0, |v| v[0]);
    let entrance = Entrance {
        insertion_x_m: insertion.map_or(0.0, |i| i.plane_x_m),
        first_column_x_m,
        rate_per_s,
        inlet_velocity_m_s,
    };
    let flux = Table::read(&dir.join("fluid_flux.csv")).ok();
    let dp = flux.as_ref().and_then(|f| f.column("pressure_drop_pa"));
    let inserted = last("inserted")? as u64;
    let xs: Vec<f64> = particles.iter().map(|p| p.position_m[0]).collect();
    let positions: Vec<[f64; 3]> = particles.iter().map(|p| p.position_m).collect();
    let radii: Vec<f64> = particles.iter().map(|p| p.radius_m).collect();
    let throats = SceneObservables::from_scene(&scene).throat_measure(&positions, &radii);
    let clog = clogging(&entrance, &xs, inserted, dp, throats);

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

    let largest = |name: &str| {
        flux.as_ref()
            .and_then(|f| f.column(name))
            .map(|c| c.iter().fold(0.0f64, |a, v| a.max(v.abs())))
    };
    let fluid_along_g_entry_mean_m_s = largest("fluid_along_g_mean_upstream_m_s");
    let fluid_along_g_largest_m_s = match (
        largest("fluid_along_g_max_upstream_m_s"),
        largest("fluid_along_g_max_pack_m_s"),
    ) {
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, b) => a.or(b),
    };
    let final_mass = last("mass_in_model_kg")?;
    let particles_mean_vz_final_m_s = last_if("momentum_z_kg_m_s")
        .filter(|_| final_mass > 0.0)
        .map(|pz| pz / final_mass);
    let in_domain = last("particles_in_domain")? as u64;
    let deposited = last("deposited")? as u64;
    let deposited_mean = window_mean(time, ts.need("deposited", &ts_path)?, EQUILIBRIUM_WINDOW_S);
    let agglomerates_mean = window_mean(
        time,
        ts.need("agglomerates", &ts_path)?,
        EQUILIBRIUM_WINDOW_S,
    );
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
        final_mass_in_pack_kg: last_if("mass_in_pack_kg"),
        final_particles_in_domain: in_domain,
        inserted,
        exited: last("exited")? as u64,
        exited_inlet: last_if("exited_inlet").map_or(0, |v| v as u64),
        effluent_c_over_c0: effluent,
        inlet_loss_rate_per_s: outflow("exited_inlet"),
        retained_fraction: (inserted > 0).then(|| final_mass / (inserted as f64 * particle_mass)),
        equilibrium_criterion: EQUILIBRIUM_CRITERION.to_owned(),
        equilibrium_reached: eq.reached,
        time_to_equilibrium_s: eq.time_s,
        equilibrium_mass_in_model_kg: eq.mass_kg,
        final_mass_slope_kg_s: eq.final_slope_kg_s,
        equilibrium_slope_limit_kg_s: eq.slope_limit_kg_s,
        agglomerates: last("agglomerates")? as u64,
        largest_agglomerate: last("largest_agglomerate")? as u64,
        mean_agglomerate_size: mean_size,
        clogging_criterion: CLOGGING_CRITERION.to_owned(),
        clogged: clog.clogged,
        clogging: clog,
        deposited_on_cylinders: deposited,
        deposited_mean_last_window: deposited_mean,
        agglomerates_mean_last_window: agglomerates_mean,
        deposited_fraction: (in_domain > 0).then(|| deposited as f64 / in_domain as f64),
        immobile_criterion: IMMOBILE_CRITERION.to_owned(),
        immobile: last_if("immobile").map(|v| v as u64),
        uniformity_criterion: UNIFORMITY_CRITERION.to_owned(),
        uniformity_cv: uniformity,
        wall_time_s: run.wall_time_s,
        exit_status: run.exit_status,
        fluid_along_g_entry_mean_m_s,
        fluid_along_g_largest_m_s,
        particles_mean_vz_final_m_s,
    })
}

/// A verdict on one of the paper's findings.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Reproduced,
    NotReproduced,
    CannotTell(String),
}

/// One of the paper's findings (docs/PAPER.md case table), checked on our runs.
pub struct Finding {
    /// The finding in the paper's words, as REPORT.md names it.
    pub title: &'static str,
    pub verdict: Verdict,
    /// The numbers behind the verdict, one line each.
    pub evidence: Vec<String>,
}

/// The paper's findings, in the order of the docs/PAPER.md case table.
pub const FINDING_TITLES: [&str; 6] = [
    "Case 1: clogging at the entrance; most mass retained (of cases 1-3)",
    "Case 2: no clog, agglomerates; equilibrium after ~0.6 s",
    "Case 3: fewer, smaller agglomerates than case 2; least mass of cases 1-3",
    "Case 5: earlier equilibrium, lower mass than case 4",
    "Case 6: earliest equilibrium, lowest mass of cases 4-6; a few agglomerates",
    "Case 8: more mass in the model than case 7, more uniform, fewer agglomerates",
];

/// The cases each finding of [`FINDING_TITLES`] compares (it cannot tell without all of them).
pub const FINDING_CASES: [&[u32]; 6] = [&[1, 2, 3], &[2], &[1, 2, 3], &[4, 5], &[4, 5, 6], &[7, 8]];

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

/// A number the findings compare between cases.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    FinalMass,
    EquilibriumMass,
    EquilibriumTime,
    Agglomerates,
    LargestAgglomerate,
    UniformityCv,
    Deposited,
    DepositedMean,
    AgglomeratesMean,
}

impl Quantity {
    pub const ALL: [Quantity; 9] = [
        Quantity::FinalMass,
        Quantity::EquilibriumMass,
        Quantity::EquilibriumTime,
        Quantity::Agglomerates,
        Quantity::LargestAgglomerate,
        Quantity::UniformityCv,
        Quantity::Deposited,
        Quantity::DepositedMean,
        Quantity::AgglomeratesMean,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Quantity::FinalMass => "final mass in model",
            Quantity::EquilibriumMass => "equilibrium mass",
            Quantity::EquilibriumTime => "time to equilibrium",
            Quantity::Agglomerates => "agglomerates",
            Quantity::LargestAgglomerate => "largest agglomerate",
            Quantity::UniformityCv => "uniformity CV",
            Quantity::Deposited => "deposited on the grains",
            Quantity::DepositedMean => "deposited on the grains, mean of the last 0.1 s",
            Quantity::AgglomeratesMean => "agglomerates, mean of the last 0.1 s",
        }
    }

    /// The case's value; `None` where it has none (no equilibrium, too few particles).
    pub fn of(self, s: &CaseSummary) -> Option<f64> {
        match self {
            Quantity::FinalMass => Some(s.final_mass_in_model_kg),
            Quantity::EquilibriumMass => s.equilibrium_mass_in_model_kg,
            Quantity::EquilibriumTime => s.time_to_equilibrium_s,
            Quantity::Agglomerates => Some(s.agglomerates as f64),
            Quantity::LargestAgglomerate => Some(s.largest_agglomerate as f64),
            Quantity::UniformityCv => s.uniformity_cv,
            Quantity::Deposited => Some(s.deposited_on_cylinders as f64),
            Quantity::DepositedMean => s.deposited_mean_last_window,
            Quantity::AgglomeratesMean => s.agglomerates_mean_last_window,
        }
    }
}

/// Mean of `values` over the samples after `time_s`'s last value less `window_s` (the whole
/// series when it is shorter); `None` for an empty series.
pub fn window_mean(time_s: &[f64], values: &[f64], window_s: f64) -> Option<f64> {
    let end = *time_s.last()?;
    let from = time_s.partition_point(|&t| t <= end - window_s);
    let w = &values[from.min(values.len())..];
    (!w.is_empty()).then(|| w.iter().sum::<f64>() / w.len() as f64)
}

/// |a - b| / mean(|a|, |b|); 0 when both are 0.
pub fn relative_difference(a: f64, b: f64) -> f64 {
    let scale = 0.5 * (a.abs() + b.abs());
    if scale > 0.0 {
        (a - b).abs() / scale
    } else {
        0.0
    }
}

/// One replicate pair's spread of a quantity: their relative difference when both have the
/// value, unbounded when only one has it, `None` (nothing to learn) when neither has it.
pub fn pair_spread(q: Quantity, a: &CaseSummary, b: &CaseSummary) -> Option<f64> {
    match (q.of(a), q.of(b)) {
        (Some(x), Some(y)) => Some(relative_difference(x, y)),
        (Some(_), None) | (None, Some(_)) => Some(f64::INFINITY),
        (None, None) => None,
    }
}

/// The run-to-run spread that applies to a comparison (module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Spread {
    /// Relative difference of the replicate pair, or the largest of those that apply.
    pub relative: f64,
    /// The pair it comes from, e.g. "cases 3/4".
    pub from: String,
}

/// The values of `q` over the runs of case `case`'s replicate group that have it (the case
/// alone when it has no group), in the group's order.
pub fn group_values(summaries: &[CaseSummary], q: Quantity, case: u32) -> Vec<f64> {
    let group = replicate_groups()
        .into_iter()
        .find(|g| g.contains(&case))
        .unwrap_or_else(|| vec![case]);
    group
        .iter()
        .filter_map(|&n| summaries.iter().find(|s| s.case == n))
        .filter_map(|s| q.of(s))
        .collect()
}

/// The spread of `q` for a comparison among `cases`: for each case, the spread of its own
/// replicate group where two of it were run (the largest of its pairs; 0 when no replicate has
/// the value: they agree that it is absent, e.g. no equilibrium in any), else of the pairs with
/// the value at its inlet velocity (the largest), else the largest of all pairs with it; the
/// largest of those over `cases`. An error names why there is none (no pair run, or no pair
/// with the value).
pub fn replicate_spread(
    summaries: &[CaseSummary],
    q: Quantity,
    cases: &[&CaseSummary],
) -> Result<Spread, String> {
    struct Pair {
        group: usize,
        velocity: f64,
        /// None: neither replicate has the value.
        relative: Option<f64>,
        from: String,
    }
    let get = |n: u32| summaries.iter().find(|s| s.case == n);
    let groups = replicate_groups();
    let pairs: Vec<Pair> = groups
        .iter()
        .enumerate()
        .flat_map(|(group, g)| pairs_of(g).map(move |(&a, &b)| (group, a, b)))
        .filter_map(|(group, a, b)| {
            let (sa, sb) = (get(a)?, get(b)?);
            Some(Pair {
                group,
                velocity: sa.inlet_velocity_m_s,
                relative: pair_spread(q, sa, sb),
                from: pair_label(a, b),
            })
        })
        .collect();
    if pairs.is_empty() {
        return Err(
            "no replicate spread: no replicate pair (cases 3/4, 6/7, or a case and its seed \
             replicate) was run"
                .to_owned(),
        );
    }
    let spread = |p: &Pair, relative: f64| Spread {
        relative,
        from: p.from.clone(),
    };
    // The largest spread of the pairs that have the value among `ps`.
    let largest = |ps: &mut dyn Iterator<Item = &Pair>| -> Option<Spread> {
        ps.filter_map(|p| Some((p, p.relative?)))
            .fold(None::<(&Pair, f64)>, |m, (p, r)| match m {
                Some(m) if m.1 >= r => Some(m),
                _ => Some((p, r)),
            })
            .map(|(p, r)| spread(p, r))
    };
    let mut out: Option<Spread> = None;
    for c in cases {
        let v = c.inlet_velocity_m_s;
        let group = groups.iter().position(|g| g.contains(&c.case));
        let mut own = pairs.iter().filter(|p| Some(p.group) == group).peekable();
        let s = match own.peek() {
            Some(&first) => {
                let first = spread(first, 0.0);
                largest(&mut own).unwrap_or(first)
            }
            None => largest(
                &mut pairs
                    .iter()
                    .filter(|p| (p.velocity - v).abs() <= 1e-9 * v.abs().max(p.velocity.abs())),
            )
            .or_else(|| largest(&mut pairs.iter()))
            .ok_or_else(|| format!("no replicate spread: no replicate pair has a {}", q.name()))?,
        };
        if out.as_ref().is_none_or(|o| s.relative > o.relative) {
            out = Some(s);
        }
    }
    out.ok_or_else(|| "no case to compare".to_owned())
}

pub(crate) fn percent(relative: f64) -> String {
    if relative.is_finite() {
        format!("{:.1} %", 100.0 * relative)
    } else {
        "unbounded".to_owned()
    }
}

/// `a < b` in `q`, judged against the replicate spread: a relative difference not above the
/// spread cannot tell.
fn less_than(summaries: &[CaseSummary], q: Quantity, a: &CaseSummary, b: &CaseSummary) -> Claim {
    let (Some(x), Some(y)) = (q.of(a), q.of(b)) else {
        return Err(format!("no {} for case {} or {}", q.name(), a.case, b.case));
    };
    let spread = replicate_spread(summaries, q, &[a, b])?;
    let d = relative_difference(x, y);
    if d > spread.relative {
        Ok(x < y)
    } else {
        Err(format!(
            "{} of cases {} and {} differ by {}, inside the run-to-run spread of {} ({})",
            q.name(),
            a.case,
            b.case,
            percent(d),
            percent(spread.relative),
            spread.from
        ))
    }
}

/// Several claims as one: false if any is false, else unknown if any is, else true.
fn all_of(claims: Vec<Claim>) -> Claim {
    if claims.iter().any(|c| matches!(c, Ok(false))) {
        return Ok(false);
    }
    let unknown: Vec<String> = claims.into_iter().filter_map(Result::err).collect();
    if unknown.is_empty() {
        Ok(true)
    } else {
        Err(unknown.join("; "))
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

/// `mass(a) < mass(b)` for every pair in `less`, as one claim with the numbers: equilibrium
/// masses when every case compared reached one, else final masses.
fn mass_order(
    summaries: &[CaseSummary],
    cases: &[&CaseSummary],
    less: &[(u32, u32)],
) -> (String, Claim) {
    let all_reached = cases.iter().all(|s| s.equilibrium_reached);
    let (q, kind) = if all_reached {
        (Quantity::EquilibriumMass, "equilibrium mass")
    } else {
        (
            Quantity::FinalMass,
            "final mass (no equilibrium in every case)",
        )
    };
    let get = |n: u32| cases.iter().find(|s| s.case == n).expect("case present");
    let claim = all_of(
        less.iter()
            .map(|&(a, b)| less_than(summaries, q, get(a), get(b)))
            .collect(),
    );
    let numbers: Vec<String> = cases
        .iter()
        .map(|s| format!("case {} {}", s.case, q.of(s).map_or("-".to_owned(), ug)))
        .collect();
    let order: Vec<String> = less.iter().map(|(a, b)| format!("{a} < {b}")).collect();
    (
        format!("{kind} {} ({})", order.join(", "), numbers.join(", ")),
        claim,
    )
}

/// Equilibrium of `a` earlier than of `b`. Both reached: the times compared against the
/// spread. Only one reached: that one is earlier, unless a replicate pair at their velocities
/// reached it in one run only (unbounded spread). Neither: open.
fn earlier(summaries: &[CaseSummary], a: &CaseSummary, b: &CaseSummary) -> Claim {
    let (ta, tb) = (a.time_to_equilibrium_s, b.time_to_equilibrium_s);
    match (ta, tb) {
        (Some(_), Some(_)) => less_than(summaries, Quantity::EquilibriumTime, a, b),
        (None, None) => Err(format!(
            "neither case {} nor case {} reached equilibrium",
            a.case, b.case
        )),
        _ => match replicate_spread(summaries, Quantity::EquilibriumTime, &[a, b]) {
            Ok(s) if s.relative.is_infinite() => Err(format!(
                "one case reached equilibrium and the other not, as did one replicate of {} and not the other",
                s.from
            )),
            _ => Ok(ta.is_some()),
        },
    }
}

/// Checks every finding on the summaries at hand, against their own run-to-run spread.
pub fn findings(summaries: &[CaseSummary]) -> Vec<Finding> {
    findings_with_spread(summaries, summaries)
}

/// Checks every finding on `summaries`, against the run-to-run spread of the replicate pairs
/// in `spread` (another reproduction's, e.g. the reference of a profile comparison, so that
/// both are judged against the same scatter).
pub fn findings_with_spread(summaries: &[CaseSummary], spread: &[CaseSummary]) -> Vec<Finding> {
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
        let c = &s.clogging;
        format!(
            "case {}: {} of {} throats blocked, largest occupancy {:.3}; pressure drop rise {}{}; beside it, {} particles upstream of the first column vs {:.1} free-stream",
            s.case,
            c.throats.blocked,
            c.throats.throats,
            c.throats.largest_occupancy,
            c.pressure_drop_rise
                .map_or("n/a".to_owned(), |r| format!("{:+.1} %", 100.0 * r)),
            if c.permeability_fallen { " (permeability below half the clean pack's)" } else { "" },
            c.upstream_particles,
            c.free_stream_upstream_particles,
        )
    };
    let less = |q: Quantity, a: &CaseSummary, b: &CaseSummary| less_than(spread, q, a, b);
    push(FINDING_TITLES[0], FINDING_CASES[0], &|| {
        let (c1, c2, c3) = (get(1).unwrap(), get(2).unwrap(), get(3).unwrap());
        vec![
            (
                format!("case 1 clogged ({})", clog_text(c1)),
                Ok(c1.clogged),
            ),
            mass_order(spread, &[c1, c2, c3], &[(2, 1), (3, 1)]),
        ]
    });
    push(FINDING_TITLES[1], FINDING_CASES[1], &|| {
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
    push(FINDING_TITLES[2], FINDING_CASES[2], &|| {
        let (c1, c2, c3) = (get(1).unwrap(), get(2).unwrap(), get(3).unwrap());
        vec![
            (
                format!(
                    "fewer agglomerates in case 3 than in case 2 ({} vs {})",
                    c3.agglomerates, c2.agglomerates
                ),
                less(Quantity::Agglomerates, c3, c2),
            ),
            (
                format!(
                    "smaller largest agglomerate in case 3 than in case 2 ({} vs {})",
                    c3.largest_agglomerate, c2.largest_agglomerate
                ),
                less(Quantity::LargestAgglomerate, c3, c2),
            ),
            mass_order(spread, &[c1, c2, c3], &[(3, 1), (3, 2)]),
        ]
    });
    push(FINDING_TITLES[3], FINDING_CASES[3], &|| {
        let (c4, c5) = (get(4).unwrap(), get(5).unwrap());
        vec![
            (
                format!("earlier equilibrium ({}; {})", eq_text(c5), eq_text(c4)),
                earlier(spread, c5, c4),
            ),
            mass_order(spread, &[c4, c5], &[(5, 4)]),
        ]
    });
    push(FINDING_TITLES[4], FINDING_CASES[4], &|| {
        let (c4, c5, c6) = (get(4).unwrap(), get(5).unwrap(), get(6).unwrap());
        let few: Claim = if c6.agglomerates == 0 {
            Ok(false)
        } else {
            less(Quantity::Agglomerates, c6, c4)
        };
        vec![
            (
                format!(
                    "earliest equilibrium ({}; {}; {})",
                    eq_text(c6),
                    eq_text(c5),
                    eq_text(c4)
                ),
                all_of(vec![earlier(spread, c6, c5), earlier(spread, c6, c4)]),
            ),
            mass_order(spread, &[c4, c5, c6], &[(6, 4), (6, 5)]),
            (
                format!(
                    "a few agglomerates in case 6 (at least one, fewer than case 4: {} vs {})",
                    c6.agglomerates, c4.agglomerates
                ),
                few,
            ),
        ]
    });
    push(FINDING_TITLES[5], FINDING_CASES[5], &|| {
        let (c7, c8) = (get(7).unwrap(), get(8).unwrap());
        let cv = |s: &CaseSummary| {
            s.uniformity_cv
                .map_or("n/a".to_owned(), |v| format!("{v:.3}"))
        };
        vec![
            mass_order(spread, &[c7, c8], &[(7, 8)]),
            (
                format!("more uniform (bin-count CV {} vs {})", cv(c8), cv(c7)),
                match (c8.uniformity_cv, c7.uniformity_cv) {
                    (Some(_), Some(_)) => less(Quantity::UniformityCv, c8, c7),
                    _ => Err("fewer than 10 particles in the pores".to_owned()),
                },
            ),
            (
                format!(
                    "fewer agglomerates ({} vs {})",
                    c8.agglomerates, c7.agglomerates
                ),
                less(Quantity::Agglomerates, c8, c7),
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

/// Reads every `dir/caseN/` of `cases`, and `dir/caseN-seedS/` of their seed replicates
/// where they ran as long as their case, writes its `summary.json` and `distribution.png`, the
/// mass figures and `dir/REPORT.md`. `scenes` is where `caseN.toml` (and
/// `replicates/caseN-seedS.toml`) is when a folder has no `run.json` naming its scene. Returns
/// the summaries, the seed replicates' last.
pub fn write_report(
    dir: &Path,
    cases: &[u32],
    scenes: &Path,
) -> Result<Vec<CaseSummary>, PaperError> {
    write_report_of(dir, &with_seed_replicates(cases), scenes)
}

/// [`write_report`] of the cases and seed replicates `numbers` exactly (each replicate after
/// its case), for a caller that knows which of them finished.
pub fn write_report_of(
    dir: &Path,
    numbers: &[u32],
    scenes: &Path,
) -> Result<Vec<CaseSummary>, PaperError> {
    let mut summaries: Vec<CaseSummary> = Vec::new();
    let mut series: BTreeMap<u32, Vec<(f64, f64)>> = BTreeMap::new();
    for &n in numbers {
        let case_dir = dir.join(case_folder(n));
        if !case_dir.join("dem_timeseries.csv").exists() {
            continue;
        }
        let s = summarize_case(&case_dir, n, &case_scene(scenes, n))?;
        // A replicate that ran shorter than its case (stopped, or another --duration) would
        // make a spread of the time between them.
        if let (case, Some(_)) = case_of(n) {
            let ran = |d: f64| (d - s.simulated_duration_s).abs() <= 1e-6 * d.abs();
            match summaries.iter().find(|c| c.case == case) {
                Some(c) if ran(c.simulated_duration_s) => {}
                _ => continue,
            }
        }
        let json = serde_json::to_string_pretty(&s).expect("plain JSON") + "\n";
        write_text(&case_dir.join("summary.json"), &json)?;
        let ts_path = case_dir.join("dem_timeseries.csv");
        let ts = Table::read(&ts_path)?;
        let (t, m) = (
            ts.need("time_s", &ts_path)?,
            ts.need("mass_in_model_kg", &ts_path)?,
        );
        series.insert(n, t.iter().copied().zip(m.iter().copied()).collect());
        let scene = Scene::load(Path::new(&s.scene))?;
        let particles =
            read_final_particles(&case_dir.join(dem_solver::output::FINAL_PARTICLES_FILE))?;
        let title = format!(
            "Case {}: charge {:.0e} C, inlet {} m/s, SED {} J/m2; t = {:.4} s, {} particles, {} agglomerates",
            case_label(n),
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
    let _ = writeln!(r, "| case | charge (C) | inlet (m/s) | SED (J/m2) | simulated (s) | final mass in model | in the pack | equilibrium (s) | equilibrium mass | agglomerates (largest) | clogged: blocked throats (largest occupancy) | immobile | C/C0, last 0.1 s | exited: outlet, inlet | inlet losses, last 0.1 s (1/s) | wall time (paper: 30-168 h) |");
    let _ = writeln!(
        r,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for s in summaries {
        let t = &s.clogging.throats;
        let _ = writeln!(
            r,
            "| {} | {:.0e} | {} | {} | {} | {} | {} | {} | {} | {} ({}) | {}: {} of {} ({:.3}) | {} | {} | {}, {} | {} | {} |",
            case_label(s.case),
            s.charge_c,
            s.inlet_velocity_m_s,
            s.surface_energy_j_m2,
            s.simulated_duration_s,
            ug(s.final_mass_in_model_kg),
            opt(s.final_mass_in_pack_kg, ug),
            opt(s.time_to_equilibrium_s, |t| format!("{t:.3}")),
            opt(s.equilibrium_mass_in_model_kg, ug),
            s.agglomerates,
            s.largest_agglomerate,
            if s.clogged { "yes" } else { "no" },
            t.blocked,
            t.throats,
            t.largest_occupancy,
            s.immobile.map_or("-".to_owned(), |n| n.to_string()),
            opt(s.effluent_c_over_c0, |c| format!("{c:.3}")),
            s.exited,
            s.exited_inlet,
            opt(s.inlet_loss_rate_per_s, |r| format!("{r:.0}")),
            opt(s.wall_time_s, hours),
        );
    }
    let _ = writeln!(r, "\nMass in micrograms (ug); one particle is {} ug.", {
        let m = 2600.0 * std::f64::consts::PI * (20e-6f64).powi(3) / 6.0;
        format!("{:.4e}", m * 1e9)
    });
    let _ = writeln!(r, "Cases 4 and 7 are the scenes of cases 3 and 6 (the paper's series bases) with other insertion seeds, and \"N (seed S)\" is case N with insertion seed S (cases/paper/replicates/, `reproduce-paper --replicates`): replicates, whose differences are the run-to-run spread below.\n");
    let _ = writeln!(r, "## Gravity along the periodic axis\n");
    let _ = writeln!(r, "The fluid's velocity along gravity (positive downwards) over the run: the largest mean over the entry zone, and the largest magnitude anywhere; the particles' mean v_z at the end. With the weight carried per column (coupling.periodic_weight) the fluid moves only in each particle's wake and the particles settle at the Stokes velocity; without it the entry zone is driven along gravity (docs/COUPLING.md).\n");
    let _ = writeln!(r, "| case | fluid along g, entry-zone mean (mm/s) | fluid along g, largest (mm/s) | particles' mean v_z (mm/s) |");
    let _ = writeln!(r, "|---|---|---|---|");
    let mm = |v: f64| format!("{:.4}", v * 1e3);
    for s in summaries {
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} |",
            case_label(s.case),
            opt(s.fluid_along_g_entry_mean_m_s, mm),
            opt(s.fluid_along_g_largest_m_s, mm),
            opt(s.particles_mean_vz_final_m_s, mm),
        );
    }
    let _ = writeln!(r);
    let _ = writeln!(r, "## Run-to-run spread\n");
    let _ = writeln!(r, "Relative difference |a - b| / mean(|a|, |b|) of each replicate group, the largest over its pairs that ran (the number of runs in brackets where more than two); a comparison in the findings that does not exceed it says \"cannot tell\".\n");
    let groups = replicate_groups();
    let heads: Vec<String> = groups.iter().map(|g| group_label(g)).collect();
    let _ = writeln!(r, "| quantity | {} |", heads.join(" | "));
    let _ = writeln!(r, "|---|{}", "---|".repeat(groups.len()));
    let get = |n: u32| summaries.iter().find(|s| s.case == n);
    for q in Quantity::ALL {
        let cells: Vec<String> = groups
            .iter()
            .map(|g| {
                let ran: Vec<&CaseSummary> = g.iter().filter_map(|&n| get(n)).collect();
                if ran.len() < 2 {
                    return "not run".to_owned();
                }
                let spreads = pairs_of(&ran).filter_map(|(a, b)| pair_spread(q, a, b));
                let cell = spreads.reduce(f64::max).map_or("-".to_owned(), percent);
                match ran.len() {
                    2 => cell,
                    n => format!("{cell} ({n})"),
                }
            })
            .collect();
        let _ = writeln!(r, "| {} | {} |", q.name(), cells.join(" | "));
    }
    let _ = writeln!(r);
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
            "![Case {n}: particles in the pores at t = {t} s]({folder}/distribution.png)\n",
            n = case_label(s.case),
            folder = case_folder(s.case),
            t = s.simulated_duration_s
        );
    }
    let _ = writeln!(r, "## Criteria\n");
    let _ = writeln!(r, "- Equilibrium: {EQUILIBRIUM_CRITERION}.");
    let _ = writeln!(r, "- Clogging: {CLOGGING_CRITERION}.");
    let _ = writeln!(r, "- Immobile (attached): {IMMOBILE_CRITERION}; the DEM counts them (column immobile of dem_timeseries.csv).");
    let _ = writeln!(r, "- In the pack: particles whose centre lies between the first column's leading edge and the last column's trailing edge, min(cx - r) to max(cx + r) over the grains.");
    let _ = writeln!(r, "- C/C0: particles out through the outlet per second over the injection rate; inlet losses: particles out back through the inlet face per second; both over the last 0.1 s.");
    let _ = writeln!(r, "- Uniformity: {UNIFORMITY_CRITERION}.");
    let _ = writeln!(r, "- Agglomerates: connected components of 2 or more particles of the contact graph at the end.");
    let _ = writeln!(r, "- Masses compared between cases are equilibrium masses when every case compared reached one, else final masses.");
    let _ = writeln!(r, "- Run-to-run spread: {SPREAD_CRITERION}.");
    r
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn samples(f: impl Fn(f64) -> f64, end: f64, dt: f64) -> (Vec<f64>, Vec<f64>) {
        let n = (end / dt).round() as usize;
        let t: Vec<f64> = (0..=n).map(|i| i as f64 * dt).collect();
        let m = t.iter().map(|&t| f(t)).collect();
        (t, m)
    }

    /// One paper particle, kg, and the injection mass rate at 1000/s, kg/s.
    const PARTICLE_KG: f64 = 1.0891e-11;
    const INJECTION_KG_S: f64 = 1000.0 * PARTICLE_KG;

    /// A small linear congruential generator: reproducible noise without a dependency.
    fn noise(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn least_squares_slope_of_a_line_is_its_slope() {
        let (t, y) = samples(|t| 3.0 - 2.5 * t, 1.0, 0.1);
        assert!((least_squares_slope(&t, &y).unwrap() + 2.5).abs() < 1e-12);
        assert_eq!(least_squares_slope(&t[..2], &y[..2]), None);
        assert_eq!(least_squares_slope(&[1.0; 4], &[0.0, 1.0, 2.0, 3.0]), None);
    }

    /// A model filling at the injection rate R with first-order losses, M = R tau (1 -
    /// e^(-t/tau)). The least-squares slope over [t, t + W] is R tau e^(-t/tau) 12 I / W^3 with
    /// I = integral over s in [0, W] of (W/2 - s) e^(-s/tau) ds, so it falls below 0.05 R at
    /// t* = tau ln(tau 12 I / (0.05 W^3)) (0.2521 s for tau = W = 0.1 s); sampled every
    /// 1 ms, the criterion's time is the first sample from there, and the equilibrium mass
    /// the mean from then on.
    #[test]
    fn exponential_filling_levels_off_where_its_window_slope_falls_below_5_percent() {
        let (tau, w) = (0.1, EQUILIBRIUM_WINDOW_S);
        let r = INJECTION_KG_S;
        let (t, m) = samples(|t| r * tau * (1.0 - (-t / tau).exp()), 1.0, 1e-3);
        let eq = equilibrium(&t, &m, r);
        assert!(eq.reached, "{eq:?}");
        let a = 1.0 / tau;
        let e = (-a * w).exp();
        let i = 0.5 * w * (1.0 - e) / a - (1.0 - e * (1.0 + a * w)) / (a * a);
        let expected = tau * (tau * 12.0 * i / (EQUILIBRIUM_SLOPE_FRACTION * w.powi(3))).ln();
        assert!((expected - 0.2521).abs() < 1e-3, "{expected}");
        let got = eq.time_s.unwrap();
        assert!(
            got >= expected - 1e-3 && got <= expected + 2e-3,
            "{got} vs {expected}"
        );
        let k = t.iter().position(|&x| x == got).unwrap();
        let mean = m[k..].iter().sum::<f64>() / (m.len() - k) as f64;
        assert_eq!(eq.mass_kg, Some(mean));
        assert!((eq.slope_limit_kg_s - 0.05 * r).abs() < 1e-20);
    }

    /// A model still filling at the injection rate (no outflow yet) has no equilibrium; nor
    /// has an empty model, or a scene without injection.
    #[test]
    fn a_filling_model_has_no_equilibrium_and_an_empty_one_none() {
        let (t, m) = samples(|t| INJECTION_KG_S * t, 1.0, 1e-3);
        let eq = equilibrium(&t, &m, INJECTION_KG_S);
        assert!(!eq.reached);
        assert_eq!(eq.time_s, None);
        let slope = eq.final_slope_kg_s.unwrap();
        assert!((slope - INJECTION_KG_S).abs() < 1e-9 * INJECTION_KG_S);
        let (t, m) = samples(|_| 0.0, 1.0, 1e-3);
        assert!(!equilibrium(&t, &m, INJECTION_KG_S).reached);
        let (t, m) = samples(|_| 90.0 * PARTICLE_KG, 1.0, 1e-3);
        assert!(!equilibrium(&t, &m, 0.0).reached);
        // A run shorter than one window cannot show a level.
        let (t, m) = samples(|_| 90.0 * PARTICLE_KG, 0.05, 1e-3);
        assert!(!equilibrium(&t, &m, INJECTION_KG_S).reached);
    }

    /// Case 6's kind of series: 90 particles, each sample off by up to 2 (uniform integers),
    /// and single samples dipping to 84. The slope's noise over a 0.1 s window of 101 samples
    /// is sd / sqrt(sum (t - t_mean)^2) = 1.4 / 0.29 = 5 particles/s, a tenth of the 50/s
    /// bound. The count fills at 1000/s up to 0.09 s: a window holding the last u of the fill
    /// has the slope 12/W^3 x 1000 u^2 (W/4 - u/6), below 50/s for u < 13 ms, so the level
    /// starts at about 0.077 s. The same series drifting by 10 % of the injection rate (100
    /// particles/s) is never level.
    #[test]
    fn a_noisy_flat_count_is_level_and_a_slow_drift_is_not() {
        let mut rnd = noise(42);
        let (t, _) = samples(|_| 0.0, 1.0, 1e-3);
        let jitter: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(k, _)| {
                if k % 97 == 50 {
                    -6.0
                } else {
                    (rnd() * 5.0).floor() - 2.0
                }
            })
            .collect();
        // Filling at the injection rate for 0.09 s, then flat.
        let count = |t: f64, k: usize, drift: f64| {
            let base = if t < 0.09 {
                1000.0 * t
            } else {
                90.0 + drift * (t - 0.09)
            };
            (base + if t < 0.09 { 0.0 } else { jitter[k] }).max(0.0)
        };
        let flat: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(k, &t)| count(t, k, 0.0) * PARTICLE_KG)
            .collect();
        let eq = equilibrium(&t, &flat, INJECTION_KG_S);
        assert!(eq.reached, "{eq:?}");
        let start = eq.time_s.unwrap();
        assert!((0.07..=0.085).contains(&start), "{start}");
        assert!((eq.mass_kg.unwrap() / PARTICLE_KG - 90.0).abs() < 0.5);
        // The earlier rule (every sample within 5 % of a mean) fails on the dips alone.
        assert!(flat
            .iter()
            .any(|m| (m / PARTICLE_KG - 90.0).abs() > 0.05 * 90.0));
        let drifting: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(k, &t)| count(t, k, 100.0) * PARTICLE_KG)
            .collect();
        let eq = equilibrium(&t, &drifting, INJECTION_KG_S);
        assert!(!eq.reached, "{eq:?}");
        let slope = eq.final_slope_kg_s.unwrap() / PARTICLE_KG;
        assert!((slope - 100.0).abs() < 15.0, "{slope}");
    }

    /// A level count broken by a rise of 200 particles/s over 0.5-0.6 s, flat again after.
    /// A window [s, s + W] that still holds the last u = 0.6 - s of the rise has the slope
    /// 12/W^3 x 200 u^2 (W/4 - u/6), rising with u: the windows are level from where that
    /// slope is 50/s (u = 0.0327 s), so the equilibrium starts at 0.567 s, after the rise's
    /// start and before its end.
    #[test]
    fn a_late_rise_delays_equilibrium() {
        let level = |t: f64| {
            90.0 + if t < 0.5 {
                0.0
            } else if t < 0.6 {
                200.0 * (t - 0.5)
            } else {
                20.0
            }
        };
        let (t, m) = samples(|t| level(t) * PARTICLE_KG, 1.0, 1e-3);
        let eq = equilibrium(&t, &m, INJECTION_KG_S);
        assert!(eq.reached);
        let w = EQUILIBRIUM_WINDOW_S;
        let slope = |u: f64| 12.0 / w.powi(3) * 200.0 * u * u * (w / 4.0 - u / 6.0);
        let (mut lo, mut hi) = (0.0, w);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if slope(mid) < 50.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let expected = 0.6 - lo;
        assert!((expected - 0.5673).abs() < 1e-3, "{expected}");
        let start = eq.time_s.unwrap();
        assert!((start - expected).abs() < 2e-3, "{start} vs {expected}");
    }

    #[test]
    fn the_final_rate_counts_over_the_last_window() {
        let (t, exited) = samples(|t| (700.0 * t).floor(), 1.0, 1e-3);
        let r = final_rate_per_s(&t, &exited, 0.1).unwrap();
        // 700 - 630 = 70 particles in 0.1 s.
        assert!((r - 700.0).abs() < 1e-6, "{r}");
        // A run shorter than the window: the whole run.
        let r = final_rate_per_s(&t[..51], &exited[..51], 0.1).unwrap();
        assert!((r - 35.0 / 0.05).abs() < 1e-6, "{r}");
        assert_eq!(final_rate_per_s(&t[..1], &exited[..1], 0.1), None);
    }

    const ENTRANCE: Entrance = Entrance {
        insertion_x_m: 0.3e-3,
        first_column_x_m: 0.58e-3,
        rate_per_s: 1000.0,
        inlet_velocity_m_s: 0.002,
    };

    const OPEN: ThroatMeasure = ThroatMeasure {
        throats: 26,
        blocked: 0,
        largest_occupancy: 0.1,
    };

    /// Free-stream hold-up between 0.3 and 0.58 mm at 0.002 m/s and 1000/s: 140 particles.
    #[test]
    fn the_earlier_rule_compares_the_upstream_holdup_with_the_free_stream() {
        let mut xs = vec![0.4e-3; 200];
        xs.extend(vec![1.0e-3; 300]);
        let c = clogging(&ENTRANCE, &xs, 1000, None, OPEN);
        assert!((c.free_stream_upstream_particles - 140.0).abs() < 1e-9);
        assert_eq!(c.upstream_particles, 200);
        assert!(!c.holdup_or_pressure_rule, "200 < 2 x 140");
        let xs = vec![0.5e-3; 300];
        let c = clogging(&ENTRANCE, &xs, 1000, None, OPEN);
        assert!(c.holdup_or_pressure_rule);
        // The rule is reported; the throats decide.
        assert!(!c.clogged);
        // Early in a run the hold-up cannot exceed what was inserted: never clogged then.
        let xs = vec![0.35e-3; 5];
        let c = clogging(&ENTRANCE, &xs, 5, None, OPEN);
        assert_eq!(c.free_stream_upstream_particles, 5.0);
        assert!(!c.holdup_or_pressure_rule);
    }

    #[test]
    fn a_pressure_drop_rise_above_20_percent_meets_the_earlier_rule() {
        let c = clogging(&ENTRANCE, &[], 0, Some(&[100.0, 110.0, 119.0]), OPEN);
        assert!(!c.holdup_or_pressure_rule);
        assert!((c.pressure_drop_rise.unwrap() - 0.19).abs() < 1e-12);
        assert!(clogging(&ENTRANCE, &[], 0, Some(&[100.0, 125.0]), OPEN).holdup_or_pressure_rule);
    }

    /// The window mean takes the samples of the last window only, all of a shorter run.
    #[test]
    fn the_window_mean_averages_the_last_window() {
        let t: Vec<f64> = (0..=10).map(|i| 0.02 * i as f64).collect();
        let v: Vec<f64> = (0..=10).map(|i| i as f64).collect();
        // t > 0.2 - 0.1: samples 6..=10.
        assert_eq!(window_mean(&t, &v, 0.1), Some(8.0));
        assert_eq!(window_mean(&t, &v, 1.0), Some(5.0));
        assert_eq!(window_mean(&[], &[], 0.1), None);
    }

    /// A pressure drop more than doubled at the fixed flow rate is a permeability below half
    /// the clean pack's: clogged with every throat open. Doubled exactly is not.
    #[test]
    fn a_halved_permeability_is_clogging_with_every_throat_open() {
        let c = clogging(&ENTRANCE, &[], 0, Some(&[53.6, 225.2]), OPEN);
        assert!(c.permeability_fallen && c.clogged, "{c:?}");
        let c = clogging(&ENTRANCE, &[], 0, Some(&[50.0, 100.0]), OPEN);
        assert!(!c.permeability_fallen && !c.clogged, "{c:?}");
        // The hexagonal pack's largest rise, case 1 with seed 4: +40 %.
        let c = clogging(&ENTRANCE, &[], 0, Some(&[19.27, 26.99]), OPEN);
        assert!(!c.clogged && c.holdup_or_pressure_rule, "{c:?}");
        assert!(!clogging(&ENTRANCE, &[], 0, None, OPEN).clogged);
    }

    #[test]
    fn one_blocked_throat_is_clogging() {
        let blocked = ThroatMeasure {
            blocked: 1,
            largest_occupancy: 0.35,
            ..OPEN
        };
        assert!(clogging(&ENTRANCE, &[], 0, None, blocked).clogged);
        assert!(!clogging(&ENTRANCE, &[], 0, None, OPEN).clogged);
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

    pub(crate) fn summary(case: u32) -> CaseSummary {
        CaseSummary {
            case,
            scene: String::new(),
            charge_c: 1e-14,
            inlet_velocity_m_s: match case {
                5 => 0.008,
                6..=8 => 0.02,
                _ => 0.002,
            },
            surface_energy_j_m2: 0.1,
            simulated_duration_s: 1.0,
            final_mass_in_model_kg: 1e-9,
            final_mass_in_pack_kg: Some(0.8e-9),
            final_particles_in_domain: 100,
            inserted: 1000,
            exited: 900,
            exited_inlet: 0,
            effluent_c_over_c0: Some(0.9),
            inlet_loss_rate_per_s: Some(0.0),
            retained_fraction: Some(0.1),
            equilibrium_criterion: String::new(),
            equilibrium_reached: true,
            time_to_equilibrium_s: Some(0.6),
            equilibrium_mass_in_model_kg: Some(1e-9),
            final_mass_slope_kg_s: Some(0.0),
            equilibrium_slope_limit_kg_s: 0.05 * INJECTION_KG_S,
            agglomerates: 3,
            largest_agglomerate: 4,
            mean_agglomerate_size: Some(3.0),
            clogging_criterion: String::new(),
            clogged: false,
            clogging: clogging(&ENTRANCE, &[], 0, None, OPEN),
            deposited_on_cylinders: 0,
            deposited_mean_last_window: Some(0.0),
            agglomerates_mean_last_window: Some(3.0),
            deposited_fraction: Some(0.0),
            immobile_criterion: String::new(),
            immobile: Some(0),
            uniformity_criterion: String::new(),
            uniformity_cv: Some(1.0),
            wall_time_s: Some(60.0),
            exit_status: Some("finished".to_owned()),
            fluid_along_g_entry_mean_m_s: Some(0.0),
            fluid_along_g_largest_m_s: Some(1e-8),
            particles_mean_vz_final_m_s: Some(-3.49e-4),
        }
    }

    pub(crate) fn set_mass(s: &mut CaseSummary, m: f64) {
        s.final_mass_in_model_kg = m;
        s.equilibrium_mass_in_model_kg = Some(m);
    }

    /// Summaries as the paper describes the cases, with replicates (4 of 3, 7 of 6) that
    /// differ by 1-5 %, well inside every difference the findings compare.
    pub(crate) fn paper_like() -> Vec<CaseSummary> {
        let mut s: Vec<CaseSummary> = (1..=8).map(summary).collect();
        s[0].clogged = true;
        set_mass(&mut s[0], 5e-9);
        s[1].agglomerates = 10;
        s[1].largest_agglomerate = 4;
        set_mass(&mut s[1], 3e-9);
        // Cases 3 and 4: the same scene, other seeds.
        for (k, m) in [(2, 2e-9), (3, 2.02e-9)] {
            s[k].agglomerates = 2;
            s[k].largest_agglomerate = 2;
            set_mass(&mut s[k], m);
        }
        s[3].time_to_equilibrium_s = Some(0.62);
        s[4].time_to_equilibrium_s = Some(0.4);
        set_mass(&mut s[4], 1e-9);
        // Cases 6 and 7.
        for (k, m, t) in [(5, 0.5e-9, 0.2), (6, 0.51e-9, 0.205)] {
            s[k].time_to_equilibrium_s = Some(t);
            s[k].agglomerates = 1;
            set_mass(&mut s[k], m);
        }
        s[7].agglomerates = 0;
        s[7].uniformity_cv = Some(0.5);
        set_mass(&mut s[7], 0.8e-9);
        s
    }

    /// Summaries built to match the paper reproduce every finding; the report names them all.
    #[test]
    fn summaries_that_match_the_paper_reproduce_every_finding() {
        let mut s = paper_like();
        for f in findings(&s) {
            assert_eq!(
                f.verdict,
                Verdict::Reproduced,
                "{}: {:?}",
                f.title,
                f.evidence
            );
        }
        // Flip one: case 8 with clearly less mass than case 7.
        set_mass(&mut s[7], 0.1e-9);
        let f = findings(&s);
        assert_eq!(f[5].verdict, Verdict::NotReproduced);
        let text = report_markdown(&s, &[]);
        for title in FINDING_TITLES {
            assert!(text.contains(title), "{title}");
        }
        assert!(text.contains("## Run-to-run spread"), "{text}");
        // Cases 6/7's masses, 0.50 and 0.51 ug: 2/101 = 2.0 %.
        assert!(
            text.contains("| final mass in model | 1.0 % | 2.0 % |"),
            "{text}"
        );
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

    /// Case 8 with 1.5 % more mass than case 7, where cases 6 and 7 (same scene, other seeds)
    /// differ by 2 %: the mass cannot tell, and neither can the finding; with 10 % more it can.
    /// At 0.002 m/s the pair 3/4 decides: case 3 at 1.5 % below case 2, inside a 3/4 spread of
    /// 4 %, cannot tell either.
    #[test]
    fn a_difference_inside_the_replicate_spread_cannot_tell() {
        let mut s = paper_like();
        set_mass(&mut s[7], 0.51e-9 * 1.015);
        let f = findings(&s);
        let Verdict::CannotTell(why) = &f[5].verdict else {
            panic!("{:?}", f[5].evidence)
        };
        assert!(
            why.contains("inside the run-to-run spread of 2.0 % (cases 6/7)"),
            "{why}"
        );
        set_mass(&mut s[7], 0.51e-9 * 1.1);
        assert_eq!(findings(&s)[5].verdict, Verdict::Reproduced);

        let mut s = paper_like();
        set_mass(&mut s[3], 2e-9 * 1.0408); // 4.0 % above case 3
        set_mass(&mut s[1], 2e-9 * 1.015);
        let f = findings(&s);
        let Verdict::CannotTell(why) = &f[2].verdict else {
            panic!("{:?}", f[2].evidence)
        };
        assert!(why.contains("(cases 3/4)"), "{why}");
        // Equal counts are inside any spread: 0 agglomerates in cases 7 and 8.
        let mut s = paper_like();
        s[6].agglomerates = 0;
        let f = findings(&s);
        assert!(
            matches!(f[5].verdict, Verdict::CannotTell(_)),
            "{:?}",
            f[5].evidence
        );
    }

    /// A comparison across velocities takes the larger spread of the pairs that apply; a
    /// velocity without a pair (0.008 m/s) takes the larger of all. Without any replicate
    /// pair there is no spread, and the comparison cannot tell.
    #[test]
    fn the_spread_follows_the_inlet_velocity() {
        let s = paper_like();
        let spread = |a: usize, b: usize| {
            replicate_spread(&s, Quantity::FinalMass, &[&s[a], &s[b]]).unwrap()
        };
        let (pair34, pair67) = (
            relative_difference(2e-9, 2.02e-9),
            relative_difference(0.5e-9, 0.51e-9),
        );
        assert!(pair67 > pair34);
        assert_eq!(spread(0, 1).relative, pair34);
        assert_eq!(spread(0, 1).from, "cases 3/4");
        assert_eq!(spread(7, 6).relative, pair67);
        assert_eq!(spread(0, 7).relative, pair67);
        assert_eq!(
            spread(3, 4).relative,
            pair67,
            "case 5's 0.008 m/s has no pair"
        );
        let without: Vec<CaseSummary> = s
            .iter()
            .filter(|c| c.case != 4 && c.case != 7)
            .cloned()
            .collect();
        assert!(replicate_spread(&without, Quantity::FinalMass, &[&without[0]]).is_err());
        assert!(less_than(&without, Quantity::FinalMass, &without[2], &without[0]).is_err());
        // Replicates of which one reached equilibrium and the other not: unbounded.
        let mut s = paper_like();
        s[6].time_to_equilibrium_s = None;
        assert_eq!(
            pair_spread(Quantity::EquilibriumTime, &s[5], &s[6]),
            Some(f64::INFINITY)
        );
        assert!(earlier(&s, &s[5], &s[4]).is_err());
    }

    /// A case with a seed replicate is held to its own pair's spread instead of the pair's at
    /// its inlet velocity; a comparison takes the larger of its cases' spreads; a case without
    /// a pair of its own takes the largest pair at its velocity, the seed replicate's included.
    #[test]
    fn a_seed_replicate_gives_its_case_its_own_spread() {
        let q = Quantity::FinalMass;
        let mut s = paper_like();
        let before = replicate_spread(&s, q, &[&s[0]]).unwrap();
        assert_eq!(before.from, "cases 3/4");
        let mut r = s[0].clone();
        r.case = seed_replicate_number(1, 4);
        set_mass(&mut r, 5.5e-9);
        s.push(r);
        let own = replicate_spread(&s, q, &[&s[0]]).unwrap();
        assert_eq!(own.from, "case 1, seeds 1/4");
        assert!((own.relative - 0.5 / 5.25).abs() < 1e-12, "{own:?}");
        assert_eq!(replicate_spread(&s, q, &[&s[2]]).unwrap().from, "cases 3/4");
        assert_eq!(replicate_spread(&s, q, &[&s[0], &s[2]]).unwrap(), own);
        assert_eq!(replicate_spread(&s, q, &[&s[1]]).unwrap(), own);
        // Case 6 at 0.02 m/s keeps its pair.
        assert_eq!(replicate_spread(&s, q, &[&s[5]]).unwrap().from, "cases 6/7");
    }

    /// With a third seed a case's spread is the largest difference of any two of its runs,
    /// the two replicates' own included.
    #[test]
    fn a_third_seed_widens_the_spread_to_the_largest_pair() {
        let q = Quantity::FinalMass;
        let mut s = paper_like();
        let replicate = |s: &[CaseSummary], seed: u32, mass: f64| {
            let mut r = s[0].clone();
            r.case = seed_replicate_number(1, seed);
            set_mass(&mut r, mass);
            r
        };
        s.push(replicate(&s, 4, 5.5e-9));
        s.push(replicate(&s, 2, 4.6e-9));
        let spread = replicate_spread(&s, q, &[&s[0]]).unwrap();
        assert_eq!(spread.from, "case 1, seeds 4/2");
        assert!((spread.relative - 0.9 / 5.05).abs() < 1e-12, "{spread:?}");
        // The same with seed 2 run and seed 4 not.
        s.retain(|c| c.case != seed_replicate_number(1, 4));
        let spread = replicate_spread(&s, q, &[&s[0]]).unwrap();
        assert_eq!(spread.from, "case 1, seeds 1/2");
        assert!((spread.relative - 0.4 / 4.8).abs() < 1e-12, "{spread:?}");
        // Case 6's group holds case 7 and case 6's seed replicates.
        let groups = replicate_groups();
        assert!(groups.contains(&vec![6, 7, 206, 306]), "{groups:?}");
        assert_eq!(
            group_label(&[6, 7, 206, 306]),
            "cases 6/7, case 6 with seeds 2/3"
        );
        assert_eq!(group_label(&[1, 401, 201]), "case 1, seeds 1/4/2");
        assert_eq!(group_label(&[3, 4, 203]), "cases 3/4, case 3 with seed 2");
        assert_eq!(pair_label(7, 206), "cases 7 and 6 (seed 2)");
    }

    /// cases/paper-hexagonal, the named variant with the hexagonal reading of the grains, is
    /// cases/paper but for the cylinders, case by case and replicate by replicate.
    #[test]
    fn the_hexagonal_variant_differs_from_the_cases_only_by_the_grains() {
        let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases"));
        let numbers = (1..=8).chain(
            SEED_REPLICATES
                .iter()
                .map(|&(n, s)| seed_replicate_number(n, s)),
        );
        for n in numbers {
            let load = |dir: &str| Scene::load(&case_scene(&root.join(dir), n)).unwrap();
            let (staggered, mut hexagonal) = (load("paper"), load("paper-hexagonal"));
            let radii_are = |s: &Scene, r: f64| s.dem.cylinders.iter().all(|c| c.radius_m == r);
            assert!(radii_are(&hexagonal, 0.25e-3), "{n}");
            assert!(radii_are(&staggered, 0.2695e-3), "{n}");
            hexagonal.dem.cylinders = staggered.dem.cylinders.clone();
            assert_same_scene(&hexagonal, &staggered, &format!("case {n}"));
        }
    }

    /// Every section of two scenes equal (not their source files' hash).
    fn assert_same_scene(a: &Scene, b: &Scene, what: &str) {
        assert_eq!(a.run, b.run, "{what}");
        assert_eq!(a.coupling, b.coupling, "{what}");
        assert_eq!(a.fluid, b.fluid, "{what}");
        assert_eq!(a.particles, b.particles, "{what}");
        assert_eq!(a.output, b.output, "{what}");
        assert_eq!(a.domain, b.domain, "{what}");
        assert_eq!(a.dem, b.dem, "{what}");
        assert_eq!(a.expect, b.expect, "{what}");
    }

    /// Cases 4 and 7 are cases 3 and 6 with another insertion seed, and the seed replicates
    /// their cases with the seed their name says, and nothing else.
    #[test]
    fn the_replicate_cases_differ_from_their_bases_only_by_the_seed() {
        let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/paper"));
        for (a, b) in replicate_pairs() {
            let load = |n: u32| Scene::load(&case_scene(dir, n)).unwrap();
            let (sa, mut sb) = (load(a), load(b));
            let seed = |s: &Scene| s.dem.insertion.as_ref().unwrap().seed;
            assert_ne!(seed(&sa), seed(&sb), "cases {a}/{b}");
            sb.dem.insertion.as_mut().unwrap().seed = seed(&sa);
            sb.run.name = sa.run.name.clone();
            assert_same_scene(&sa, &sb, &format!("cases {a}/{b}"));
        }
        for (n, seed) in SEED_REPLICATES {
            let r = seed_replicate_number(n, seed);
            assert_eq!(case_of(r), (n, Some(seed)));
            assert_eq!(case_folder(r), format!("case{n}-seed{seed}"));
            assert_eq!(case_label(r), format!("{n} (seed {seed})"));
            let scene = Scene::load(&case_scene(dir, r)).unwrap();
            assert_eq!(scene.dem.insertion.unwrap().seed, u64::from(seed));
            assert_eq!(scene.run.name, case_folder(r));
        }
        assert_eq!(
            (seed_replicates(4).next(), case_folder(4)),
            (None, "case4".to_owned())
        );
    }
}
