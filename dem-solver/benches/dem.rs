//! DEM throughput benchmark: particle-steps per second per core of `DemSimulation` on three
//! scenes (docs/BENCHMARKS.md, section "DEM").
//!
//! ```sh
//! cargo bench -p dem-solver --bench dem                       # every scene and size
//! CFDDEM_DEM_BENCH_SIZES=2000 CFDDEM_DEM_BENCH_SCENES=bed cargo bench -p dem-solver --bench dem
//! scripts/bench-dem                                           # the bed, side by side with LIGGGHTS
//! ```
//!
//! Scenes (the paper's particles: d = 20 um, rho = 2600 kg/m^3, G = 1e7 Pa, nu = 0.25,
//! e = 0.55, mu = 0.8, in water; dt = 1e-7 s, 100 DEM steps per `advance_interval`):
//!
//! - `charged`: dilute suspension, 5 % solids by volume, fully periodic cube, gravity off,
//!   Hertz-Mindlin + JKR (gamma = 0.1 J/m^2) + Coulomb (1e-14 C on every particle, cutoff
//!   1e-4 m = 5 d, unscreened). Jittered simple-cubic lattice, random velocity components uniform
//!   in +-0.01 m/s (the paper's inlet speeds are 0.002-0.02 m/s), so that pairs collide and the
//!   neighbour list is rebuilt as in a flowing suspension.
//! - `uncharged`: the same without charge (Hertz-Mindlin + JKR).
//! - `bed`: dense bed, Hertz-Mindlin only (no JKR, no charge): an FCC lattice ([001] vertical)
//!   whose neighbours nearly touch (centre distance d (1 + 1e-4), every coordinate jittered by
//!   up to 0.25e-4 d: gaps of 0.1 to 2 nm), on a rigid floor plane z = 0, box
//!   periodic in x and y, about 40 layers high, gravity on (reduced by buoyancy). It starts at
//!   rest and compresses under its own weight during the warm-up, so that every timed step has
//!   the contacts of a settled bed (about 7-9 per particle; printed).
//!
//! Each (scene, N) builds the scene as TOML text through `Scene::parse`, runs untimed warm-up
//! intervals, then times `chunks` chunks of K `advance_interval` calls each and reports
//! N * steps / seconds per chunk and the median over the chunks (single thread, so per core).
//!
//! Environment:
//! - `CFDDEM_DEM_BENCH_SIZES` (default `2000,20000,100000`), `CFDDEM_DEM_BENCH_SCENES`
//!   (default `charged,uncharged,bed`);
//! - `CFDDEM_DEM_BENCH_CHUNKS` (default 5), `CFDDEM_DEM_BENCH_CHUNK_WORK` (particle-steps per
//!   chunk, default 1e7: K = round(work / (100 N)), at least 1);
//! - `CFDDEM_DEM_BENCH_BED_WARMUP_STEPS` (default 1000; the dilute scenes warm up one chunk);
//! - `CFDDEM_DEM_BENCH_TRACE=1`: print the contacts per particle after every warm-up interval;
//! - `CFDDEM_DEM_BENCH_LIGGGHTS_DIR=DIR`: write `DIR/bed-N.data` (LIGGGHTS data file, the same
//!   particles) and `DIR/bed-N.vars` (the `-var` arguments of `scripts/liggghts/dense-bed.in`:
//!   material, dt, skin, gravity and the same warm-up/chunk schedule) for every bed size;
//!   with `CFDDEM_DEM_BENCH_WRITE_ONLY=1`, only that.
//!
//! Every timed chunk prints a line `RESULT scene=.. n=.. chunk=.. steps=.. seconds=.. psps=..`
//! for `scripts/bench-dem`.

use coupling_protocol::scene::{Scene, STANDARD_GRAVITY_M_S2};
use dem_solver::DemSimulation;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

const DIAMETER_M: f64 = 20e-6;
const DENSITY_KG_M3: f64 = 2600.0;
const SHEAR_MODULUS_PA: f64 = 1e7;
const POISSON_RATIO: f64 = 0.25;
const RESTITUTION: f64 = 0.55;
const FRICTION: f64 = 0.8;
const SURFACE_ENERGY_J_M2: f64 = 0.1;
const CHARGE_C: f64 = 1e-14;
const COULOMB_CUTOFF_M: f64 = 1e-4;
const WATER_DENSITY_KG_M3: f64 = 998.2;
const DT_DEM_S: f64 = 1e-7;
const SUBSTEPS: u64 = 100;
/// Solids volume fraction of the dilute suspensions.
const SOLIDS_FRACTION: f64 = 0.05;
/// Largest initial velocity component of the dilute suspensions, m/s.
const DILUTE_SPEED_M_S: f64 = 0.01;
/// FCC unit cells stacked in z for the bed (two atomic layers each): 40 layers.
const BED_CELL_LAYERS: usize = 20;
/// Bed lattice: nearest-neighbour distance d (1 + BED_GAP), every coordinate jittered by up to
/// BED_JITTER d, so pairs start 0.13 to 2 nm apart (never overlapping: 2 sqrt(3) BED_JITTER <
/// BED_GAP) and the lattice is not perfectly symmetric (in a perfect one the sideways pushes
/// cancel and the in-layer contacts stay open by round-off).
const BED_GAP: f64 = 1e-5;
const BED_JITTER: f64 = 0.25e-5;
/// Our neighbour-list skin: `SKIN_FRACTION` (0.1) of the diameter, in src/simulation.rs.
const SKIN_M: f64 = 0.1 * DIAMETER_M;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Charged,
    Uncharged,
    Bed,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Charged => "charged",
            Kind::Uncharged => "uncharged",
            Kind::Bed => "bed",
        }
    }

    fn describe(self) -> &'static str {
        match self {
            Kind::Charged => "dilute 5 %, HM + JKR + Coulomb",
            Kind::Uncharged => "dilute 5 %, HM + JKR",
            Kind::Bed => "dense bed, HM only",
        }
    }
}

/// A scene ready to parse, plus what the scene file cannot say.
struct Built {
    toml: String,
    positions: Vec<[f64; 3]>,
    /// Initial velocities (the scene gives one velocity for all).
    velocities: Option<Vec<[f64; 3]>>,
    lo: [f64; 3],
    hi: [f64; 3],
}

/// SplitMix64: reproducible placement and velocities.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [-1, 1).
    fn sym(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }
}

fn particle_volume() -> f64 {
    std::f64::consts::PI / 6.0 * DIAMETER_M.powi(3)
}

/// Reduced gravity g (1 - rho_f / rho_p), m/s^2, as DemSimulation applies it.
fn reduced_gravity() -> f64 {
    STANDARD_GRAVITY_M_S2 * (1.0 - WATER_DENSITY_KG_M3 / DENSITY_KG_M3)
}

/// Dilute suspension: N of the n^3 sites of a simple-cubic lattice filling a periodic cube at
/// 5 % solids, chosen at random, each jittered by less than (spacing - d) / (2 sqrt 3) per
/// component, so that no two particles overlap (across the periodic faces too).
fn dilute(n: usize, charged: bool, seed: u64) -> Built {
    let side = (n as f64 * particle_volume() / SOLIDS_FRACTION).cbrt();
    let cells = (n as f64).cbrt().ceil() as usize;
    let spacing = side / cells as f64;
    let jitter = 0.95 * (spacing - DIAMETER_M) / (2.0 * 3f64.sqrt());
    assert!(jitter > 0.0, "the lattice is too dense for 5 % solids");
    let mut rng = Rng(seed);
    let mut sites: Vec<usize> = (0..cells.pow(3)).collect();
    // Fisher-Yates, then keep the first n sites in lattice order (memory follows space).
    for i in (1..sites.len()).rev() {
        let j = (rng.unit() * (i + 1) as f64) as usize;
        sites.swap(i, j.min(i));
    }
    sites.truncate(n);
    sites.sort_unstable();
    let positions: Vec<[f64; 3]> = sites
        .iter()
        .map(|&s| {
            let (i, j, k) = (s / (cells * cells), (s / cells) % cells, s % cells);
            [i, j, k].map(|c| (c as f64 + 0.5) * spacing + jitter * rng.sym())
        })
        .collect();
    let velocities = (0..n).map(|_| [(); 3].map(|_| DILUTE_SPEED_M_S * rng.sym())).collect();
    let (lo, hi) = ([0.0; 3], [side; 3]);
    let mut extra = String::new();
    if charged {
        writeln!(extra, "[dem.coulomb]\ncharge_c = {CHARGE_C:e}\ncutoff_m = {COULOMB_CUTOFF_M:e}").unwrap();
    }
    let toml = scene_toml(
        if charged { "dem-bench-charged" } else { "dem-bench-uncharged" },
        [0.0; 3],
        &positions,
        lo,
        hi,
        [true; 3],
        SURFACE_ENERGY_J_M2,
        &extra,
    );
    Built { toml, positions, velocities: Some(velocities), lo, hi }
}

/// Dense bed: FCC with the cube axes along x, y, z, nearest neighbours touching, m x m unit
/// cells across (m from N and the 40-layer height), filled layer by layer from the floor up
/// until N particles (the top layer may be partial).
fn bed(n: usize) -> Built {
    let r = 0.5 * DIAMETER_M;
    let s = DIAMETER_M * (1.0 + BED_GAP);
    let a = s * 2f64.sqrt();
    let m = ((n as f64 / (4 * BED_CELL_LAYERS) as f64).sqrt().round() as usize).max(2);
    let per_layer = 2 * m * m;
    let layers = n.div_ceil(per_layer);
    let mut positions = Vec::with_capacity(n);
    let mut rng = Rng(0xBED + n as u64);
    'fill: for layer in 0..layers {
        // Even layers: (0, 0), (1/2, 1/2) of each cell; odd: (1/2, 0), (0, 1/2).
        let basis: [[f64; 2]; 2] = if layer % 2 == 0 { [[0.0, 0.0], [0.5, 0.5]] } else { [[0.5, 0.0], [0.0, 0.5]] };
        let z = r * (1.0 + BED_GAP) + layer as f64 * 0.5 * a;
        for i in 0..m {
            for j in 0..m {
                for b in basis {
                    if positions.len() == n {
                        break 'fill;
                    }
                    let x = [(i as f64 + b[0] + 0.25) * a, (j as f64 + b[1] + 0.25) * a, z];
                    positions.push(x.map(|c| c + BED_JITTER * DIAMETER_M * rng.sym()));
                }
            }
        }
    }
    let top = positions.iter().map(|x| x[2]).fold(0.0, f64::max);
    let (lo, hi) = ([0.0; 3], [m as f64 * a, m as f64 * a, top + 4.0 * DIAMETER_M]);
    let extra = "[[dem.planes]]\npoint_m = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\n";
    let toml = scene_toml("dem-bench-bed", [0.0, 0.0, -STANDARD_GRAVITY_M_S2], &positions, lo, hi, [true, true, false], 0.0, extra);
    Built { toml, positions, velocities: None, lo, hi }
}

#[allow(clippy::too_many_arguments)]
fn scene_toml(
    name: &str,
    gravity: [f64; 3],
    positions: &[[f64; 3]],
    lo: [f64; 3],
    hi: [f64; 3],
    periodic: [bool; 3],
    surface_energy: f64,
    extra: &str,
) -> String {
    let mut t = String::with_capacity(80 * positions.len() + 1024);
    let dt_fluid = DT_DEM_S * SUBSTEPS as f64;
    writeln!(t, "[run]\nname = \"{name}\"\nend_time_s = 1.0\ngravity_m_s2 = {gravity:?}\n").unwrap();
    writeln!(t, "[coupling]\ndt_fluid_s = {dt_fluid:e}\ndt_dem_s = {DT_DEM_S:e}\nsubsteps = {SUBSTEPS}\n").unwrap();
    writeln!(t, "[fluid]\ndensity_kg_m3 = {WATER_DENSITY_KG_M3:?}\nviscosity_pa_s = 0.001\n").unwrap();
    writeln!(t, "[particles]\ndiameter_m = {DIAMETER_M:e}\ndensity_kg_m3 = {DENSITY_KG_M3:?}\ncapacity = {}", positions.len()).unwrap();
    t.push_str("positions_m = [\n");
    for x in positions {
        writeln!(t, "[{:e}, {:e}, {:e}],", x[0], x[1], x[2]).unwrap();
    }
    t.push_str("]\n\n");
    writeln!(t, "[domain]\nmin_m = [{:e}, {:e}, {:e}]\nmax_m = [{:e}, {:e}, {:e}]\nperiodic = {periodic:?}\n", lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]).unwrap();
    writeln!(
        t,
        "[dem.material]\nshear_modulus_pa = {SHEAR_MODULUS_PA:e}\npoisson_ratio = {POISSON_RATIO:?}\nrestitution = {RESTITUTION:?}\nfriction = {FRICTION:?}\nsurface_energy_j_m2 = {surface_energy:?}\n"
    )
    .unwrap();
    t.push_str(extra);
    t
}

/// Warm-up and timed intervals of one (scene, N).
#[derive(Debug, Clone, Copy)]
struct Schedule {
    warmup_intervals: u64,
    chunk_intervals: u64,
    chunks: usize,
}

fn schedule(kind: Kind, n: usize) -> Schedule {
    let work = env_f64("CFDDEM_DEM_BENCH_CHUNK_WORK", 1e7);
    let chunk_intervals = ((work / (n as f64 * SUBSTEPS as f64)).round() as u64).max(1);
    let chunks = env_f64("CFDDEM_DEM_BENCH_CHUNKS", 5.0) as usize;
    let warmup_intervals = match kind {
        Kind::Bed => (env_f64("CFDDEM_DEM_BENCH_BED_WARMUP_STEPS", 1000.0) / SUBSTEPS as f64).ceil() as u64,
        _ => chunk_intervals,
    };
    Schedule { warmup_intervals, chunk_intervals, chunks: chunks.max(1) }
}

fn env_f64(key: &str, default: f64) -> f64 {
    match std::env::var(key) {
        Ok(v) => v.trim().parse().unwrap_or_else(|_| panic!("{key}={v}: not a number")),
        Err(_) => default,
    }
}

fn env_list(key: &str, default: &str) -> Vec<String> {
    std::env::var(key).unwrap_or_else(|_| default.to_owned()).split(',').map(|s| s.trim().to_owned()).filter(|s| !s.is_empty()).collect()
}

fn build(kind: Kind, n: usize) -> Built {
    match kind {
        Kind::Charged => dilute(n, true, 0xD1CE + n as u64),
        Kind::Uncharged => dilute(n, false, 0xD1CE + n as u64),
        Kind::Bed => bed(n),
    }
}

/// LIGGGHTS data file (atom_style granular: id type diameter density x y z) with the bed's
/// particles, and the `-var` arguments of scripts/liggghts/dense-bed.in.
fn write_liggghts(dir: &Path, n: usize) -> std::io::Result<PathBuf> {
    let b = bed(n);
    let data = dir.join(format!("bed-{n}.data"));
    let mut t = String::with_capacity(90 * n + 512);
    writeln!(t, "LIGGGHTS data file: dem-solver benches/dem.rs dense bed, N = {n}\n").unwrap();
    writeln!(t, "{n} atoms\n2 atom types\n").unwrap();
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        writeln!(t, "{:e} {:e} {axis}lo {axis}hi", b.lo[k], b.hi[k]).unwrap();
    }
    t.push_str("\nAtoms\n\n");
    for (i, x) in b.positions.iter().enumerate() {
        writeln!(t, "{} 1 {DIAMETER_M:e} {DENSITY_KG_M3:?} {:e} {:e} {:e}", i + 1, x[0], x[1], x[2]).unwrap();
    }
    std::fs::write(&data, t)?;
    let s = schedule(Kind::Bed, n);
    let youngs = 2.0 * SHEAR_MODULUS_PA * (1.0 + POISSON_RATIO);
    // The rigid floor (ours: WallElasticity::Rigid) as a wall type 1e9 times stiffer: its
    // compliance is 1e-9 of the particle's.
    let vars = format!(
        "-var data {} -var youngs {youngs:e} -var youngs_wall {:e} -var poisson {POISSON_RATIO:?} -var restitution {RESTITUTION:?} \
         -var friction {FRICTION:?} -var dt {DT_DEM_S:e} -var skin {SKIN_M:e} -var gravity {:?} -var warmup {} -var steps {} -var chunks {} -var top {:e}\n",
        data.display(),
        youngs * 1e9,
        reduced_gravity(),
        s.warmup_intervals * SUBSTEPS,
        s.chunk_intervals * SUBSTEPS,
        s.chunks,
        b.hi[2],
    );
    let path = dir.join(format!("bed-{n}.vars"));
    std::fs::write(&path, vars)?;
    Ok(path)
}

struct Outcome {
    kind: Kind,
    n: usize,
    steps_per_chunk: u64,
    psps: Vec<f64>,
    contacts_start: f64,
    contacts_end: f64,
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let m = s.len() / 2;
    if s.len() % 2 == 1 {
        s[m]
    } else {
        0.5 * (s[m - 1] + s[m])
    }
}

fn run(kind: Kind, n: usize) -> Outcome {
    let s = schedule(kind, n);
    let t0 = Instant::now();
    let b = build(kind, n);
    let scene = Scene::parse(&b.toml, Path::new(&format!("{}-{n}.toml", kind.name()))).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = DemSimulation::from_scene(&scene).unwrap_or_else(|e| panic!("{e}"));
    if let Some(v) = &b.velocities {
        sim.particles.velocity.copy_from_slice(v);
    }
    let setup_s = t0.elapsed().as_secs_f64();
    let mut interval = 0u64;
    let trace = std::env::var("CFDDEM_DEM_BENCH_TRACE").is_ok_and(|v| v == "1");
    for _ in 0..s.warmup_intervals {
        sim.advance_interval(interval).unwrap_or_else(|e| panic!("warm-up: {e}"));
        interval += 1;
        if trace {
            println!("TRACE scene={} n={n} step={} contacts_per_particle={:.4}", kind.name(), interval * SUBSTEPS, sim.contacts().len() as f64 / n as f64);
        }
    }
    let contacts_start = sim.contacts().len() as f64 / n as f64;
    let steps = s.chunk_intervals * SUBSTEPS;
    let mut psps = Vec::with_capacity(s.chunks);
    for chunk in 0..s.chunks {
        let t = Instant::now();
        for _ in 0..s.chunk_intervals {
            sim.advance_interval(interval).unwrap_or_else(|e| panic!("{e}"));
            interval += 1;
        }
        let seconds = t.elapsed().as_secs_f64();
        let rate = (n as u64 * steps) as f64 / seconds;
        println!("RESULT scene={} n={n} chunk={} steps={steps} seconds={seconds:.6} psps={rate:.1}", kind.name(), chunk + 1);
        psps.push(rate);
    }
    assert_eq!(sim.particles.len(), n, "particles were lost");
    let contacts_end = sim.contacts().len() as f64 / n as f64;
    println!(
        "CONTACTS scene={} n={n} per_particle_start={contacts_start:.4} per_particle_end={contacts_end:.4} warmup_steps={} setup_s={setup_s:.3}",
        kind.name(),
        s.warmup_intervals * SUBSTEPS
    );
    Outcome { kind, n, steps_per_chunk: steps, psps, contacts_start, contacts_end }
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg").map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" ")).unwrap_or_default()
}

fn main() {
    // `cargo bench` passes `--bench`; this harness has no options of its own.
    let sizes: Vec<usize> = env_list("CFDDEM_DEM_BENCH_SIZES", "2000,20000,100000")
        .iter()
        .map(|s| s.replace('_', "").parse::<f64>().unwrap_or_else(|_| panic!("CFDDEM_DEM_BENCH_SIZES: {s} is not a number")) as usize)
        .collect();
    let kinds: Vec<Kind> = env_list("CFDDEM_DEM_BENCH_SCENES", "charged,uncharged,bed")
        .iter()
        .map(|s| match s.as_str() {
            "charged" => Kind::Charged,
            "uncharged" => Kind::Uncharged,
            "bed" => Kind::Bed,
            other => panic!("CFDDEM_DEM_BENCH_SCENES: unknown scene {other} (charged, uncharged, bed)"),
        })
        .collect();
    if let Ok(dir) = std::env::var("CFDDEM_DEM_BENCH_LIGGGHTS_DIR") {
        let dir = PathBuf::from(dir);
        std::fs::create_dir_all(&dir).expect("create CFDDEM_DEM_BENCH_LIGGGHTS_DIR");
        for &n in &sizes {
            let vars = write_liggghts(&dir, n).expect("write the LIGGGHTS data file");
            println!("LIGGGHTS n={n} vars={}", vars.display());
        }
        if std::env::var("CFDDEM_DEM_BENCH_WRITE_ONLY").is_ok_and(|v| v == "1") {
            return;
        }
    }
    println!("DEM benchmark: dt = {DT_DEM_S:e} s, {SUBSTEPS} steps per interval, one thread; load average {}", loadavg());
    let mut outcomes = Vec::new();
    for &kind in &kinds {
        for &n in &sizes {
            outcomes.push(run(kind, n));
        }
    }
    println!("\nload average {}\n", loadavg());
    println!("| scene | N | steps x chunks | median particle-steps/s | min | max | ns per particle-step | contacts/particle (start, end) |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for o in &outcomes {
        let med = median(&o.psps);
        let min = o.psps.iter().copied().fold(f64::INFINITY, f64::min);
        let max = o.psps.iter().copied().fold(0.0, f64::max);
        println!(
            "| {} ({}) | {} | {} x {} | {:.3e} | {:.3e} | {:.3e} | {:.0} | {:.2}, {:.2} |",
            o.kind.name(),
            o.kind.describe(),
            o.n,
            o.steps_per_chunk,
            o.psps.len(),
            med,
            min,
            max,
            1e9 / med,
            o.contacts_start,
            o.contacts_end
        );
    }
}
