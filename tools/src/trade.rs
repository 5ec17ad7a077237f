//! The trade study: what each knob that buys speed costs in accuracy, measured on the user's
//! own scene (`trade-study`, docs/TRADEOFFS.md).
//!
//! A sweep file names a scene, the knobs to turn (a scene key and its values, or a list of
//! settings of several keys), the observables to compare and their tolerances. Each knob is
//! turned alone from the scene's own settings: every value is one *point*, a copy of the scene
//! with that setting, run through the runner ([`crate::schedule`], a few at a time, resumable).
//! A point's errors are measured against its knob's *reference* value, the most accurate one
//! (by default the first listed), or against an exact value the sweep gives (an analytic
//! answer, for a validation scene). Points whose scenes are the same are run once.
//!
//! What it writes into the output folder: `points/<hash>.toml` and `points/<hash>/` (each
//! point's scene and run), `trade.csv` (one row per point), `trade.png` (the headline
//! observable's error against the engines' CPU time, log-log, one marker per knob, the Pareto
//! front drawn)
//! and `trade.md` (the tables, and per knob the cheapest value, by the engines' CPU time,
//! within every tolerance).

use crate::figures::{self, FigureError};
use crate::paper::{PaperError, Table};
use crate::path_io::{self, PathIoError};
use cfddem_scene::{Scene, SceneError};
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Folder of the points inside a study's output folder.
pub const POINTS_DIR: &str = "points";

#[derive(Debug, thiserror::Error)]
pub enum TradeError {
    #[error("{path}: {message}")]
    Sweep { path: String, message: String },
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Io(#[from] PathIoError),
    #[error(transparent)]
    Read(#[from] PaperError),
    #[error(transparent)]
    Figure(#[from] FigureError),
}

/// A sweep file (TOML).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    /// The scene every point starts from; relative to the sweep file's folder.
    pub scene: PathBuf,
    /// Simulated duration of every point, s (the runner's `--duration`). Absent: the
    /// scene's `run.end_time_s`.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// What is compared, the first one is the headline of `trade.png`.
    pub observables: Vec<Observable>,
    /// The largest error of an observable a user accepts, in the unit its error is given in
    /// (relative, or diameters for `positions`); absent: [`Observable::default_tolerance`].
    #[serde(default)]
    pub tolerance: BTreeMap<Observable, f64>,
    /// Exact values to measure scalar observables against instead of the reference point (an
    /// analytic answer).
    #[serde(default)]
    pub exact: BTreeMap<Observable, f64>,
    /// The knobs, each turned alone.
    pub knob: Vec<Knob>,
}

/// One knob: a scene key with its values, or settings of several keys.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Knob {
    /// Shown in the tables and the legend ("DEM step").
    pub name: String,
    /// The dotted scene key the values go to (`coupling.dt_dem_s`).
    #[serde(default)]
    pub key: Option<String>,
    /// The values of `key`.
    #[serde(default)]
    pub values: Vec<toml::Value>,
    /// Instead of `key` and `values`: each point's label and the keys it sets, e.g.
    /// `{ label = "1e-6 s", set = { "coupling.dt_fluid_s" = 1e-6, "coupling.substeps" = 10 } }`,
    /// or a named profile's, `{ label = "fast", profile = "../profiles/fast.toml" }`.
    #[serde(default)]
    pub points: Vec<KnobPoint>,
    /// Index of the most accurate value, the reference of this knob's errors. Default 0.
    #[serde(default)]
    pub reference: usize,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KnobPoint {
    pub label: String,
    /// Dotted scene keys and their values.
    #[serde(default)]
    pub set: toml::Table,
    /// A profile file (crate::profile; relative to the sweep file's folder) whose keys the
    /// point sets, under those of `set`.
    #[serde(default)]
    pub profile: Option<PathBuf>,
}

/// What a point is compared on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Observable {
    /// Mass of the particles in the model against time (`dem_timeseries.csv`); error: the
    /// largest difference over the run over the reference's largest mass.
    MassInModel,
    /// Particles deposited on the grains at the end; error relative (to at least 1).
    Deposited,
    /// Agglomerates at the end; error relative (to at least 1).
    Agglomerates,
    /// Particles in the largest agglomerate at the end; error relative (to at least 1).
    LargestAgglomerate,
    /// Pressure drop at the end (`fluid_flux.csv`, finite-volume fluid); error relative.
    PressureDrop,
    /// Particle positions at the end (`particles_final.csv`, particles matched by id); error:
    /// the mean distance in particle diameters (the max is reported beside it).
    Positions,
    /// Mean particle velocity along z at the end (z momentum over mass); error relative.
    MeanVelocityZ,
    /// Mean displacement along z of the scene's initial particles at the end; error relative.
    MeanDisplacementZ,
}

impl Observable {
    pub fn name(self) -> &'static str {
        match self {
            Observable::MassInModel => "mass_in_model",
            Observable::Deposited => "deposited",
            Observable::Agglomerates => "agglomerates",
            Observable::LargestAgglomerate => "largest_agglomerate",
            Observable::PressureDrop => "pressure_drop",
            Observable::Positions => "positions",
            Observable::MeanVelocityZ => "mean_vz",
            Observable::MeanDisplacementZ => "mean_dz",
        }
    }

    /// What its error is measured in.
    pub fn error_unit(self) -> &'static str {
        match self {
            Observable::Positions => "diameters",
            _ => "relative",
        }
    }

    /// The tolerance when the sweep gives none: 1 % for a relative error, a tenth of a
    /// diameter for positions (where a particle ends up within its own size is what a deposit
    /// pattern can resolve).
    pub fn default_tolerance(self) -> f64 {
        match self {
            Observable::Positions => 0.1,
            _ => 0.01,
        }
    }
}

impl Sweep {
    /// Reads a sweep file; the scene path becomes relative to the working folder.
    pub fn load(path: &Path) -> Result<Sweep, TradeError> {
        let text = std::fs::read_to_string(path).map_err(path_io::at(path))?;
        let fail = |message: String| TradeError::Sweep {
            path: path.display().to_string(),
            message,
        };
        let mut sweep: Sweep = toml::from_str(&text).map_err(|e| fail(e.to_string()))?;
        let folder = path.parent().unwrap_or(Path::new("."));
        sweep.scene = folder.join(&sweep.scene);
        for point in sweep.knob.iter_mut().flat_map(|k| k.points.iter_mut()) {
            let Some(file) = point.profile.take() else {
                continue;
            };
            let profile = crate::profile::Profile::read(&folder.join(file))
                .map_err(|e| fail(format!("point '{}': {e}", point.label)))?;
            for (key, value) in profile.keys {
                point.set.entry(key).or_insert(value);
            }
        }
        if sweep.observables.is_empty() {
            return Err(fail("`observables` is empty: name at least one".into()));
        }
        if let Some(d) = sweep.duration_s {
            if !(d.is_finite() && d > 0.0) {
                return Err(fail(format!("`duration_s` = {d}: want a positive time")));
            }
        }
        for (k, knob) in sweep.knob.iter().enumerate() {
            let count = knob
                .settings()
                .map_err(|m| fail(format!("knob {k}: {m}")))?
                .len();
            if knob.reference >= count {
                return Err(fail(format!(
                    "knob {k} ('{}'): `reference` = {} but it has {count} values",
                    knob.name, knob.reference
                )));
            }
        }
        if sweep.knob.is_empty() {
            return Err(fail("no `[[knob]]`: name at least one".into()));
        }
        Ok(sweep)
    }

    fn tolerance_of(&self, o: Observable) -> f64 {
        self.tolerance
            .get(&o)
            .copied()
            .unwrap_or(o.default_tolerance())
    }
}

/// One setting of a knob: its label and the (dotted key, value) pairs it writes.
#[derive(Debug, Clone, PartialEq)]
pub struct Setting {
    pub label: String,
    pub keys: Vec<(String, toml::Value)>,
}

impl Knob {
    /// The knob's settings, in the order written.
    pub fn settings(&self) -> Result<Vec<Setting>, String> {
        match (&self.key, self.values.is_empty(), self.points.is_empty()) {
            (Some(key), false, true) => Ok(self
                .values
                .iter()
                .map(|v| Setting {
                    label: v.to_string(),
                    keys: vec![(key.clone(), v.clone())],
                })
                .collect()),
            (None, true, false) => Ok(self
                .points
                .iter()
                .map(|p| Setting {
                    label: p.label.clone(),
                    keys: p.set.iter().map(|(k, v)| (k.clone(), v.clone())).collect(),
                })
                .collect()),
            _ => Err(format!(
                "'{}': give either `key` with `values`, or `points`",
                self.name
            )),
        }
    }
}

/// Writes `value` at the dotted `key` of `table`, creating the tables on the way.
pub fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().filter(|s| !s.is_empty()).ok_or("empty key")?;
    let mut at = table;
    for (k, part) in parts.iter().enumerate() {
        let entry = at
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        at = entry.as_table_mut().ok_or_else(|| {
            format!(
                "`{key}`: `{}` is a value, not a table",
                parts[..=k].join(".")
            )
        })?;
    }
    at.insert(last.to_owned(), value);
    Ok(())
}

/// One point of the study: a knob's setting applied to the scene.
#[derive(Debug, Clone)]
pub struct Point {
    pub knob: usize,
    pub setting: usize,
    pub label: String,
    /// The point's scene file and run folder, shared by points with the same scene.
    pub scene: PathBuf,
    pub dir: PathBuf,
}

/// Writes every point's scene into `out/points/` (named by the hash of its text) and checks
/// that it loads; points whose scenes load the same share one run. Returns the points, knob
/// by knob.
pub fn write_points(sweep: &Sweep, out: &Path) -> Result<Vec<Point>, TradeError> {
    let base = Scene::merged_table(&sweep.scene)?;
    let points_dir = out.join(POINTS_DIR);
    std::fs::create_dir_all(&points_dir).map_err(path_io::at(&points_dir))?;
    let mut points = Vec::new();
    // (the loaded scene as JSON, its point's name) of every distinct scene so far.
    let mut seen: Vec<(String, String)> = Vec::new();
    for (k, knob) in sweep.knob.iter().enumerate() {
        let settings = knob.settings().map_err(|message| TradeError::Sweep {
            path: sweep.scene.display().to_string(),
            message,
        })?;
        for (s, setting) in settings.into_iter().enumerate() {
            let mut table = base.clone();
            for (key, value) in &setting.keys {
                set_dotted(&mut table, key, value.clone()).map_err(|message| {
                    TradeError::Sweep {
                        path: sweep.scene.display().to_string(),
                        message: format!("knob '{}': {message}", knob.name),
                    }
                })?;
            }
            let text = format!(
                "# A point of a trade study (tools/src/trade.rs): {} with {} = {}.\n{}",
                sweep.scene.display(),
                knob.name,
                setting.label,
                toml::to_string(&table).expect("a TOML table serialises")
            );
            // Named by the hash of the written table, which stays the same as long as the
            // scene files do; points whose scenes load the same (a default written out or
            // left out) share the first one's run.
            let body = toml::to_string(&table).expect("a TOML table serialises");
            let name = format!("{:016x}", xxhash_rust::xxh3::xxh3_64(body.as_bytes()));
            let scene = points_dir.join(format!("{name}.toml"));
            std::fs::write(&scene, text).map_err(path_io::at(&scene))?;
            let loaded = serde_json::to_string(&Scene::load(&scene)?).expect("a scene serialises");
            let (scene, name) = match seen.iter().find(|(l, _)| *l == loaded) {
                Some((_, first)) => (points_dir.join(format!("{first}.toml")), first.clone()),
                None => {
                    seen.push((loaded, name.clone()));
                    (scene, name)
                }
            };
            points.push(Point {
                knob: k,
                setting: s,
                label: setting.label,
                dir: points_dir.join(&name),
                scene,
            });
        }
    }
    Ok(points)
}

/// What was read off one finished point's folder.
#[derive(Debug, Clone, Default)]
pub struct Measured {
    pub status: String,
    pub wall_time_s: Option<f64>,
    pub engine_cpu_s: Option<f64>,
    /// (time, mass) of `dem_timeseries.csv`.
    pub mass_series: Vec<(f64, f64)>,
    pub scalars: HashMap<Observable, f64>,
    /// id -> final position, m.
    pub positions: HashMap<u64, [f64; 3]>,
}

fn last(t: &Table, name: &str) -> Option<f64> {
    t.column(name).and_then(|c| c.last().copied())
}

/// Reads a point's run: run.json, dem_timeseries.csv, particles_final.csv, fluid_flux.csv.
pub fn measure(dir: &Path, scene: &Scene) -> Measured {
    let mut m = Measured::default();
    let record: Option<serde_json::Value> = std::fs::read_to_string(dir.join("run.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    m.status = record
        .as_ref()
        .and_then(|r| r["exit_status"].as_str().map(str::to_owned))
        .unwrap_or_else(|| "missing".into());
    m.wall_time_s = record.as_ref().and_then(|r| r["wall_time_s"].as_f64());
    m.engine_cpu_s = record.as_ref().and_then(|r| r["engine_cpu_s"].as_f64());
    if m.status != "finished" {
        return m;
    }
    if let Ok(t) = Table::read(&dir.join("dem_timeseries.csv")) {
        if let (Some(time), Some(mass)) = (t.column("time_s"), t.column("mass_in_model_kg")) {
            m.mass_series = time.iter().copied().zip(mass.iter().copied()).collect();
            m.scalars
                .insert(Observable::MassInModel, *mass.last().unwrap_or(&0.0));
        }
        for (o, col) in [
            (Observable::Deposited, "deposited"),
            (Observable::Agglomerates, "agglomerates"),
            (Observable::LargestAgglomerate, "largest_agglomerate"),
        ] {
            if let Some(v) = last(&t, col) {
                m.scalars.insert(o, v);
            }
        }
        if let (Some(pz), Some(mass)) =
            (last(&t, "momentum_z_kg_m_s"), last(&t, "mass_in_model_kg"))
        {
            if mass > 0.0 {
                m.scalars.insert(Observable::MeanVelocityZ, pz / mass);
            }
        }
    }
    if let Ok(t) = Table::read(&dir.join("fluid_flux.csv")) {
        if let Some(v) = last(&t, "pressure_drop_pa") {
            m.scalars.insert(Observable::PressureDrop, v);
        }
    }
    if let Ok(t) = Table::read(&dir.join("particles_final.csv")) {
        if let (Some(id), Some(x), Some(y), Some(z)) = (
            t.column("id"),
            t.column("x_m"),
            t.column("y_m"),
            t.column("z_m"),
        ) {
            m.positions = (0..t.rows)
                .map(|i| (id[i] as u64, [x[i], y[i], z[i]]))
                .collect();
        }
        let initial = &scene.particles.positions_m;
        let moved: Vec<f64> = initial
            .iter()
            .enumerate()
            .filter_map(|(i, p0)| m.positions.get(&(i as u64)).map(|p| p[2] - p0[2]))
            .collect();
        if !moved.is_empty() {
            m.scalars.insert(
                Observable::MeanDisplacementZ,
                moved.iter().sum::<f64>() / moved.len() as f64,
            );
        }
    }
    m
}

/// Linear interpolation of a (t, y) series at `t` (held beyond its ends).
fn interpolate(series: &[(f64, f64)], t: f64) -> Option<f64> {
    let (first, last) = (series.first()?, series.last()?);
    if t <= first.0 {
        return Some(first.1);
    }
    if t >= last.0 {
        return Some(last.1);
    }
    let k = series.partition_point(|p| p.0 <= t);
    let (a, b) = (series[k - 1], series[k]);
    Some(a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0))
}

/// The largest difference of `series` from `reference` at the reference's times, over the
/// reference's largest magnitude.
pub fn series_error(series: &[(f64, f64)], reference: &[(f64, f64)]) -> Option<f64> {
    let scale = reference.iter().map(|p| p.1.abs()).fold(0.0f64, f64::max);
    let worst = reference
        .iter()
        .map(|&(t, y)| interpolate(series, t).map(|v| (v - y).abs()))
        .try_fold(0.0f64, |w, d| d.map(|d| w.max(d)))?;
    Some(if scale > 0.0 { worst / scale } else { worst })
}

/// |a - b| / |b|, or over `floor` when |b| is smaller (a count of zero).
fn relative(a: f64, b: f64, floor: f64) -> f64 {
    (a - b).abs() / b.abs().max(floor)
}

/// Mean and largest distance of matched particles, in diameters.
pub fn position_error(
    a: &HashMap<u64, [f64; 3]>,
    reference: &HashMap<u64, [f64; 3]>,
    diameter_m: f64,
) -> Option<(f64, f64)> {
    let d: Vec<f64> = reference
        .iter()
        .filter_map(|(id, r)| {
            a.get(id).map(|p| {
                let dx = nalgebra::Vector3::from(*p) - nalgebra::Vector3::from(*r);
                dx.norm() / diameter_m
            })
        })
        .collect();
    if d.is_empty() {
        return None;
    }
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    Some((mean, d.iter().copied().fold(0.0, f64::max)))
}

/// A point's errors: per observable (the positions' mean), and the positions' max.
#[derive(Debug, Clone, Default)]
pub struct Errors {
    pub of: BTreeMap<Observable, f64>,
    pub positions_max_d: Option<f64>,
}

/// The errors of `m` against `reference` (or the sweep's exact values).
pub fn errors(sweep: &Sweep, m: &Measured, reference: &Measured, diameter_m: f64) -> Errors {
    let mut e = Errors::default();
    for &o in &sweep.observables {
        let value = match o {
            Observable::MassInModel if !sweep.exact.contains_key(&o) => {
                series_error(&m.mass_series, &reference.mass_series)
            }
            Observable::Positions => position_error(&m.positions, &reference.positions, diameter_m)
                .map(|(mean, max)| {
                    e.positions_max_d = Some(max);
                    mean
                }),
            _ => {
                let floor = match o {
                    Observable::Deposited
                    | Observable::Agglomerates
                    | Observable::LargestAgglomerate => 1.0,
                    _ => f64::MIN_POSITIVE,
                };
                let target = sweep
                    .exact
                    .get(&o)
                    .copied()
                    .or_else(|| reference.scalars.get(&o).copied());
                m.scalars
                    .get(&o)
                    .zip(target)
                    .map(|(&a, b)| relative(a, b, floor))
            }
        };
        if let Some(v) = value {
            e.of.insert(o, v);
        }
    }
    e
}

/// The points on the Pareto front of (wall time, error), both smaller is better: each is
/// faster than every point at least as accurate. Returns indices into `points`, by wall time.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].0.is_finite() && points[i].1.is_finite())
        .collect();
    order.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
    });
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for i in order {
        if points[i].1 < best {
            best = points[i].1;
            front.push(i);
        }
    }
    front
}

/// One row of the study: a point and what was measured.
#[derive(Debug, Clone)]
pub struct Row {
    pub point: Point,
    pub measured: Measured,
    pub errors: Errors,
}

/// Measures every point and its errors against its knob's reference.
pub fn evaluate(sweep: &Sweep, points: &[Point]) -> Result<Vec<Row>, TradeError> {
    let mut measured: HashMap<PathBuf, Measured> = HashMap::new();
    for p in points {
        if !measured.contains_key(&p.dir) {
            let scene = Scene::load(&p.scene)?;
            measured.insert(p.dir.clone(), measure(&p.dir, &scene));
        }
    }
    let diameter_m = Scene::load(&sweep.scene)?.particles.diameter_m;
    Ok(points
        .iter()
        .map(|p| {
            let m = measured[&p.dir].clone();
            let reference = points
                .iter()
                .find(|q| q.knob == p.knob && q.setting == sweep.knob[p.knob].reference)
                .map(|q| &measured[&q.dir]);
            let errors = match reference {
                Some(r) if r.status == "finished" && m.status == "finished" => {
                    errors(sweep, &m, r, diameter_m)
                }
                _ => Errors::default(),
            };
            Row {
                point: p.clone(),
                measured: m,
                errors,
            }
        })
        .collect())
}

fn cell(v: Option<f64>) -> String {
    v.map(|v| format!("{v:e}")).unwrap_or_default()
}

/// `trade.csv`: one row per point.
pub fn csv(sweep: &Sweep, rows: &[Row]) -> String {
    let mut header = vec![
        "knob".to_owned(),
        "setting".to_owned(),
        "keys".to_owned(),
        "reference".to_owned(),
        "status".to_owned(),
        "wall_time_s".to_owned(),
        "engine_cpu_s".to_owned(),
    ];
    for o in &sweep.observables {
        header.push(o.name().to_owned());
        header.push(format!("{}_error", o.name()));
        if *o == Observable::Positions {
            header.push("positions_max_error".to_owned());
        }
    }
    let quote = |s: &str| format!("\"{}\"", s.replace('"', "\"\""));
    let mut out = header.join(",") + "\n";
    for r in rows {
        let knob = &sweep.knob[r.point.knob];
        let keys = knob
            .settings()
            .map(|s| {
                s[r.point.setting]
                    .keys
                    .iter()
                    .map(|(k, v)| format!("{k}={v}"))
                    .collect::<Vec<_>>()
                    .join("; ")
            })
            .unwrap_or_default();
        let mut fields = vec![
            quote(&knob.name),
            quote(&r.point.label),
            quote(&keys),
            (r.point.setting == knob.reference).to_string(),
            r.measured.status.clone(),
            cell(r.measured.wall_time_s),
            cell(r.measured.engine_cpu_s),
        ];
        for o in &sweep.observables {
            let value = match o {
                Observable::Positions => None,
                _ => r.measured.scalars.get(o).copied(),
            };
            fields.push(cell(value));
            fields.push(cell(r.errors.of.get(o).copied()));
            if *o == Observable::Positions {
                fields.push(cell(r.errors.positions_max_d));
            }
        }
        out += &(fields.join(",") + "\n");
    }
    out
}

/// What a point cost: the engines' CPU time (`run.json` `engine_cpu_s`), or its wall time
/// from a runner that does not record it. CPU time, because wall times on a machine shared
/// with other work vary with the load (measured: a case 6 window took 63 s alone and 284 s
/// beside five builds, for 42 and 46 s of CPU).
fn cost_s(m: &Measured) -> Option<f64> {
    m.engine_cpu_s.or(m.wall_time_s)
}

/// The cheapest setting of a knob whose every error is within its tolerance (its reference
/// qualifies by definition when it has no exact value to miss).
fn recommended<'a>(sweep: &Sweep, rows: &[&'a Row]) -> Option<&'a Row> {
    rows.iter()
        .copied()
        .filter(|r| {
            r.measured.status == "finished"
                && sweep.observables.iter().all(|o| {
                    r.errors
                        .of
                        .get(o)
                        .is_some_and(|&e| e <= sweep.tolerance_of(*o))
                })
        })
        .min_by(|a, b| {
            let w = |r: &Row| cost_s(&r.measured).unwrap_or(f64::INFINITY);
            w(a).total_cmp(&w(b))
        })
}

/// `trade.md`: per knob a table of its settings, and the recommendation.
pub fn markdown(sweep: &Sweep, rows: &[Row], duration_s: f64) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Trade study of {}\n\nEach knob turned alone from the scene's settings, {} s of \
         simulated time per point; errors against the knob's reference setting (marked \\*){}. \
         Wall and engine CPU time as the runner measured them (run.json); the speed-up and the \
         recommendation go by CPU time, which a shared machine's load changes far less.\n",
        sweep.scene.display(),
        duration_s,
        if sweep.exact.is_empty() {
            String::new()
        } else {
            let exact: Vec<String> = sweep
                .exact
                .iter()
                .map(|(o, v)| format!("{} = {v:e}", o.name()))
                .collect();
            format!(", or against the exact values {}", exact.join(", "))
        }
    );
    let tolerances: Vec<String> = sweep
        .observables
        .iter()
        .map(|o| format!("{} {} {}", o.name(), sweep.tolerance_of(*o), o.error_unit()))
        .collect();
    let _ = writeln!(md, "Tolerances: {}.\n", tolerances.join(", "));
    for (k, knob) in sweep.knob.iter().enumerate() {
        let of_knob: Vec<&Row> = rows.iter().filter(|r| r.point.knob == k).collect();
        let reference_cost = of_knob
            .iter()
            .find(|r| r.point.setting == knob.reference)
            .and_then(|r| cost_s(&r.measured));
        let _ = writeln!(md, "## {}\n", knob.name);
        let mut head = "| setting | status | wall s | CPU s | CPU speed-up |".to_owned();
        let mut rule = "|---|---|---|---|---|".to_owned();
        for o in &sweep.observables {
            head += &format!(" {} error |", o.name());
            rule += "---|";
            if *o == Observable::Positions {
                head += " positions max |";
                rule += "---|";
            }
        }
        let _ = writeln!(md, "{head}\n{rule}");
        for r in &of_knob {
            let star = if r.point.setting == knob.reference {
                " \\*"
            } else {
                ""
            };
            let f = |v: Option<f64>, digits: usize| {
                v.map(|v| format!("{v:.digits$}"))
                    .unwrap_or_else(|| "-".into())
            };
            let speed_up = reference_cost.zip(cost_s(&r.measured)).map(|(a, b)| a / b);
            let mut line = format!(
                "| {}{star} | {} | {} | {} | {} |",
                r.point.label,
                r.measured.status,
                f(r.measured.wall_time_s, 1),
                f(r.measured.engine_cpu_s, 1),
                f(speed_up, 2)
            );
            for o in &sweep.observables {
                line += &format!(
                    " {} |",
                    r.errors
                        .of
                        .get(o)
                        .map(|e| format!("{e:.2e}"))
                        .unwrap_or_else(|| "-".into())
                );
                if *o == Observable::Positions {
                    line += &format!(
                        " {} |",
                        r.errors
                            .positions_max_d
                            .map(|e| format!("{e:.2e}"))
                            .unwrap_or_else(|| "-".into())
                    );
                }
            }
            let _ = writeln!(md, "{line}");
        }
        match recommended(sweep, &of_knob) {
            Some(r) => {
                let _ = writeln!(
                    md,
                    "\nCheapest within every tolerance: **{}** ({}).\n",
                    r.point.label,
                    reference_cost
                        .zip(cost_s(&r.measured))
                        .map(|(a, b)| format!("{:.2}x cheaper than the reference", a / b))
                        .unwrap_or_else(|| "no time recorded".into())
                );
            }
            None => {
                let _ = writeln!(md, "\nNo setting stays within every tolerance.\n");
            }
        }
    }
    md
}

/// `trade.png`: the headline observable's error against cost (the engines' CPU time, as the
/// tables; wall time from a runner that records no CPU time).
pub fn figure(sweep: &Sweep, rows: &[Row], path: &Path) -> Result<(), TradeError> {
    let headline = sweep.observables[0];
    let series: Vec<figures::TradeSeries> = sweep
        .knob
        .iter()
        .enumerate()
        .map(|(k, knob)| figures::TradeSeries {
            label: knob.name.clone(),
            points: rows
                .iter()
                .filter(|r| r.point.knob == k)
                .filter_map(|r| {
                    let e = *r.errors.of.get(&headline)?;
                    Some((cost_s(&r.measured)?, e, r.point.label.clone()))
                })
                .filter(|p| p.0 > 0.0 && p.1 > 0.0)
                .collect(),
        })
        .collect();
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| (p.0, p.1)))
        .collect();
    let front: Vec<(f64, f64)> = pareto_front(&all).into_iter().map(|i| all[i]).collect();
    let cpu = rows.iter().any(|r| r.measured.engine_cpu_s.is_some());
    figures::write_trade_figure(
        path,
        &format!("{} error against cost", headline.name()),
        if cpu {
            "engine CPU time (s)"
        } else {
            "wall time (s)"
        },
        &format!("{} error ({})", headline.name(), headline.error_unit()),
        &series,
        &front,
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_front_keeps_each_point_faster_than_every_more_accurate_one() {
        // (wall, error): 3 is dominated by 1 (slower and less accurate), 4 by 0.
        let p = [(1.0, 0.5), (2.0, 0.1), (4.0, 0.01), (3.0, 0.2), (1.5, 0.6)];
        assert_eq!(pareto_front(&p), vec![0, 1, 2]);
    }

    #[test]
    fn a_series_error_is_the_largest_gap_over_the_reference_scale() {
        let reference = [(0.0, 0.0), (1.0, 2.0), (2.0, 4.0)];
        // Compared at the reference's times: t = 1 interpolates to 2.2 (gap 0.2), t = 2 gives
        // 4.4 (gap 0.4); the reference's scale is 4.
        let series = [(0.0, 0.0), (0.5, 1.1), (2.0, 4.4)];
        let e = series_error(&series, &reference).unwrap();
        assert!((e - 0.1).abs() < 1e-12, "{e}");
    }

    #[test]
    fn a_dotted_key_lands_in_its_table_and_a_value_in_the_way_is_named() {
        let mut t: toml::Table = toml::from_str("[coupling]\ndt_dem_s = 1e-7\n").unwrap();
        set_dotted(&mut t, "coupling.dt_dem_s", toml::Value::Float(2e-7)).unwrap();
        set_dotted(&mut t, "dem.coulomb.cutoff_m", toml::Value::Float(1e-4)).unwrap();
        assert_eq!(t["coupling"]["dt_dem_s"].as_float(), Some(2e-7));
        assert_eq!(t["dem"]["coulomb"]["cutoff_m"].as_float(), Some(1e-4));
        let e = set_dotted(&mut t, "coupling.dt_dem_s.x", toml::Value::Integer(1)).unwrap_err();
        assert!(e.contains("`coupling.dt_dem_s` is a value"), "{e}");
    }

    #[test]
    fn positions_are_compared_by_id_in_diameters() {
        let a: HashMap<u64, [f64; 3]> = [(1, [0.0, 0.0, 3e-6]), (2, [0.0, 0.0, 0.0])].into();
        let r: HashMap<u64, [f64; 3]> =
            [(1, [0.0, 0.0, 0.0]), (2, [4e-6, 0.0, 0.0]), (7, [0.0; 3])].into();
        let (mean, max) = position_error(&a, &r, 20e-6).unwrap();
        assert!(
            (mean - 0.175).abs() < 1e-12 && (max - 0.2).abs() < 1e-12,
            "{mean} {max}"
        );
    }
}
