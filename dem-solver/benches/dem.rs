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
//! - `charged-multirate`: the same with `dem.coulomb.refresh_every_steps = 100` (the Coulomb
//!   sum once per coupling interval, held in between: the multi-rate lever of dem.coulomb.refresh_every_steps).
//! - `uncharged`: the same without charge (Hertz-Mindlin + JKR).
//! - `sizes-1`, `sizes-10`: the neighbour search at mixed sizes: dilute 5 % solids (periodic
//!   cube, gravity off, HM + JKR, random velocities as above), 1 % of the particles of 10 d
//!   (`sizes-10`; they hold 91 % of the solids) or of d (`sizes-1`, the same placement with one
//!   size), the others of d = 20 um. These two also print a line `NEIGHBOURS ...`: listed pairs
//!   per particle, rebuilds in the run, and the neighbour search alone (the median of 5
//!   rebuilds from the final state), ns per particle.
//! - `bed`: dense settled bed, Hertz-Mindlin only (no JKR, no charge), the scene measured side
//!   by side with LIGGGHTS: an FCC lattice ([001] vertical, nearest-neighbour distance
//!   d (1 + 1e-5), every coordinate jittered by up to 2.5e-6 d, so pairs start 0.03 to 0.37 nm
//!   apart) on a rigid floor plane z = 0, box periodic in x and y, 40 layers high, gravity on
//!   (reduced by buoyancy), settled by this DEM for 1e4 steps (1 ms: the bed falls onto the
//!   floor, rings, and comes to rest with about 4 contacts per particle). The timed runs (ours
//!   and LIGGGHTS') start from that settled state: positions, velocities and spins, no contact
//!   history.
//!
//! Each (scene, N) builds the scene as TOML text through `Scene::parse` (for the bed, the
//! lattice; the settled state is then set on `sim.state.particles`, since settled particles overlap
//! by nanometres, which a scene file refuses), runs untimed warm-up intervals, then times
//! `chunks` chunks of K `advance_interval` calls each and reports N * steps / seconds per chunk
//! and the median over the chunks (one thread, so per core).
//!
//! Environment:
//! - `CFDDEM_DEM_BENCH_SIZES` (default `2000,20000,100000`), `CFDDEM_DEM_BENCH_SCENES`
//!   (default `charged,charged-multirate,uncharged,bed`);
//! - `CFDDEM_DEM_BENCH_CHUNKS` (default 5), `CFDDEM_DEM_BENCH_CHUNK_WORK` (particle-steps per
//!   chunk, default 1e7, a fifth of it for `charged`: K = round(work / (100 N)), at least 1);
//! - `CFDDEM_DEM_BENCH_BED_SETTLE_STEPS` (default 10000), `CFDDEM_DEM_BENCH_BED_WARMUP_STEPS`
//!   (after settling, default 200; the dilute scenes warm up one chunk, at most 10 intervals);
//! - `CFDDEM_DEM_BENCH_TRACE=1`: print the contacts per particle after every settling and
//!   warm-up interval;
//! - `CFDDEM_DEM_BENCH_LIGGGHTS_DIR=DIR`: for every bed size, settle the bed and write
//!   `DIR/bed-N.state` (our settled state), `DIR/bed-N.data` (the same particles as a LIGGGHTS
//!   data file, with velocities and spins) and `DIR/bed-N.vars` (the `-var` arguments of
//!   `scripts/liggghts/dense-bed.in`: material, dt, skin, gravity and the same warm-up/chunk
//!   schedule); with `CFDDEM_DEM_BENCH_WRITE_ONLY=1`, only that;
//!   `CFDDEM_DEM_BENCH_REUSE_STATE=1` reuses a `bed-N.state` already in DIR instead of settling;
//! - `CFDDEM_DEM_BENCH_BED_STATE_DIR=DIR`: start the bed from `DIR/bed-N.state` instead of
//!   settling it here;
//! - `CFDDEM_DEM_BENCH_THREADS` (default 1): threads of the DEM's rayon loops
//!   (`RAYON_NUM_THREADS`); the per-core figures are the one-thread runs.
//!
//! Every timed chunk prints a line `RESULT scene=.. n=.. chunk=.. steps=.. seconds=.. psps=..`
//! for `scripts/bench-dem`.

use cfddem_scene::{Scene, STANDARD_GRAVITY_M_S2};
use dem_solver::simulation::SplitMix64;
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
/// Multi-rate Coulomb of the `charged-multirate` scene: once per coupling interval.
const COULOMB_REFRESH_STEPS: u64 = 100;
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
/// BED_JITTER d: pairs start 0.03 to 0.37 nm apart (never overlapping: 2 sqrt(3) BED_JITTER <
/// BED_GAP). The jitter breaks the lattice's symmetry: in a perfect lattice the sideways pushes
/// cancel exactly and whether in-layer contacts close is decided by round-off.
const BED_GAP: f64 = 1e-5;
const BED_JITTER: f64 = 0.25e-5;
/// Our neighbour-list skin: `SKIN_FRACTION` (0.1) of the diameter, in src/simulation.rs.
const SKIN_M: f64 = 0.1 * DIAMETER_M;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Charged,
    /// `Charged` with the Coulomb sum refreshed every `COULOMB_REFRESH_STEPS` steps.
    ChargedMultirate,
    Uncharged,
    Bed,
    /// Dilute 5 % solids, HM + JKR, with 1 % of the particles `ratio` times the diameter of
    /// the others (`sizes-1`, `sizes-10`).
    Sizes(u32),
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Charged => "charged",
            Kind::ChargedMultirate => "charged-multirate",
            Kind::Uncharged => "uncharged",
            Kind::Bed => "bed",
            Kind::Sizes(1) => "sizes-1",
            Kind::Sizes(_) => "sizes-10",
        }
    }

    fn describe(self) -> &'static str {
        match self {
            Kind::Charged => "dilute 5 %, HM + JKR + Coulomb",
            Kind::ChargedMultirate => "dilute 5 %, HM + JKR + Coulomb every 100 steps",
            Kind::Uncharged => "dilute 5 %, HM + JKR",
            Kind::Bed => "dense bed, HM only",
            Kind::Sizes(1) => "dilute 5 %, HM + JKR, one size (1 % of them as 'large')",
            Kind::Sizes(_) => "dilute 5 %, HM + JKR, 1 % of the particles 10 d",
        }
    }
}

/// A scene ready to parse, plus what the scene file cannot say.
struct Built {
    toml: String,
    /// Initial velocities (the scene gives one velocity for all).
    velocities: Option<Vec<[f64; 3]>>,
    /// Diameters of the particles that are not `DIAMETER_M` (slot, diameter): a scene's
    /// particles all have `particles.diameter_m`, the sizes are set after it is built.
    large: Vec<(usize, f64)>,
    lo: [f64; 3],
    hi: [f64; 3],
}

/// Reproducible placement and velocities: the DEM's own generator.
struct Rng(SplitMix64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0.unit()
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
/// `coulomb_refresh`: `None` uncharged, else `dem.coulomb.refresh_every_steps`.
fn dilute(n: usize, coulomb_refresh: Option<u64>, seed: u64) -> Built {
    let side = (n as f64 * particle_volume() / SOLIDS_FRACTION).cbrt();
    let cells = (n as f64).cbrt().ceil() as usize;
    let spacing = side / cells as f64;
    let jitter = 0.95 * (spacing - DIAMETER_M) / (2.0 * 3f64.sqrt());
    assert!(jitter > 0.0, "the lattice is too dense for 5 % solids");
    let mut rng = Rng(SplitMix64(seed));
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
    let velocities = (0..n)
        .map(|_| [(); 3].map(|_| DILUTE_SPEED_M_S * rng.sym()))
        .collect();
    let (lo, hi) = ([0.0; 3], [side; 3]);
    let mut extra = String::new();
    if let Some(refresh) = coulomb_refresh {
        writeln!(extra, "[dem.coulomb]\ncharge_c = {CHARGE_C:e}\ncutoff_m = {COULOMB_CUTOFF_M:e}\nrefresh_every_steps = {refresh}").unwrap();
    }
    let toml = scene_toml(
        if coulomb_refresh.is_some() {
            "dem-bench-charged"
        } else {
            "dem-bench-uncharged"
        },
        [0.0; 3],
        &positions,
        lo,
        hi,
        [true; 3],
        SURFACE_ENERGY_J_M2,
        &extra,
    );
    Built {
        toml,
        velocities: Some(velocities),
        large: Vec::new(),
        lo,
        hi,
    }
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
    let mut rng = Rng(SplitMix64(0xBED + n as u64));
    'fill: for layer in 0..layers {
        // Even layers: (0, 0), (1/2, 1/2) of each cell; odd: (1/2, 0), (0, 1/2).
        let basis: [[f64; 2]; 2] = if layer % 2 == 0 {
            [[0.0, 0.0], [0.5, 0.5]]
        } else {
            [[0.5, 0.0], [0.0, 0.5]]
        };
        let z = r * (1.0 + BED_GAP) + layer as f64 * 0.5 * a;
        for i in 0..m {
            for j in 0..m {
                for b in basis {
                    if positions.len() == n {
                        break 'fill;
                    }
                    let x = [
                        (i as f64 + b[0] + 0.25) * a,
                        (j as f64 + b[1] + 0.25) * a,
                        z,
                    ];
                    positions.push(x.map(|c| c + BED_JITTER * DIAMETER_M * rng.sym()));
                }
            }
        }
    }
    let top = positions.iter().map(|x| x[2]).fold(0.0, f64::max);
    let (lo, hi) = (
        [0.0; 3],
        [m as f64 * a, m as f64 * a, top + 4.0 * DIAMETER_M],
    );
    let extra = "[[dem.planes]]\npoint_m = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\n";
    let toml = scene_toml(
        "dem-bench-bed",
        [0.0, 0.0, -STANDARD_GRAVITY_M_S2],
        &positions,
        lo,
        hi,
        [true, true, false],
        0.0,
        extra,
    );
    Built {
        toml,
        velocities: None,
        large: Vec::new(),
        lo,
        hi,
    }
}

/// Mixed sizes at the dilute scenes' 5 % solids: 1 % of the N particles (at least one) of
/// `ratio` d, placed at random at least 0.1 d apart (periodic images too), the others on the
/// free sites of a jittered simple-cubic lattice of about 2 N sites (0.1 d clear of every large
/// particle), chosen at random; velocities as the dilute scenes'. The scene's insertion (at a
/// rate that inserts nothing) carries the two sizes as a discrete distribution, so that the
/// DEM sizes its neighbour search and checks its time step for both; the large particles get
/// their diameter after the scene is built. `ratio` 1 is the same placement with one size.
fn sizes(n: usize, ratio: u32, seed: u64) -> Built {
    let (d_s, d_l) = (DIAMETER_M, ratio as f64 * DIAMETER_M);
    let n_large = ((0.01 * n as f64).round() as usize).max(1);
    let n_small = n - n_large;
    let volume =
        std::f64::consts::PI / 6.0 * (n_small as f64 * d_s.powi(3) + n_large as f64 * d_l.powi(3));
    let side = (volume / SOLIDS_FRACTION).cbrt();
    let mut rng = Rng(SplitMix64(seed));
    let image = |a: &[f64; 3], b: &[f64; 3]| -> f64 {
        (0..3)
            .map(|k| {
                let d = a[k] - b[k];
                let d = d - side * (d / side).round();
                d * d
            })
            .sum::<f64>()
            .sqrt()
    };
    let mut large: Vec<[f64; 3]> = Vec::with_capacity(n_large);
    while large.len() < n_large {
        let x = [(); 3].map(|_| rng.unit() * side);
        if large.iter().all(|q| image(&x, q) > d_l + 0.1 * d_s) {
            large.push(x);
        }
    }
    let cells = (2.0 * n as f64).cbrt().ceil() as usize;
    let spacing = side / cells as f64;
    let jitter = 0.95 * (spacing - d_s) / (2.0 * 3f64.sqrt());
    assert!(jitter > 0.0, "the lattice is too dense");
    let mut sites: Vec<[f64; 3]> = (0..cells.pow(3))
        .map(|s| {
            let (i, j, k) = (s / (cells * cells), (s / cells) % cells, s % cells);
            [i, j, k].map(|c| (c as f64 + 0.5) * spacing + jitter * rng.sym())
        })
        .filter(|x| {
            large
                .iter()
                .all(|q| image(x, q) > 0.5 * (d_l + d_s) + 0.1 * d_s)
        })
        .collect();
    assert!(
        sites.len() >= n_small,
        "{} free sites for {n_small}",
        sites.len()
    );
    for i in (1..sites.len()).rev() {
        let j = (rng.unit() * (i + 1) as f64) as usize;
        sites.swap(i, j.min(i));
    }
    sites.truncate(n_small);
    sites.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let mut positions = sites;
    let first_large = positions.len();
    positions.extend(large);
    let velocities = (0..n)
        .map(|_| [(); 3].map(|_| DILUTE_SPEED_M_S * rng.sym()))
        .collect();
    let (lo, hi) = ([0.0; 3], [side; 3]);
    let extra = format!(
        "[dem.insertion]\nplane_x_m = {:e}\nrate_per_s = 1e-9\nvelocity_m_s = [0.0, 0.0, 0.0]\n\
         size_distribution = {{ kind = \"discrete\", diameters_m = [{d_s:e}, {d_l:e}], number_fractions = [0.99, 0.01] }}\n",
        0.5 * side
    );
    let toml = scene_toml(
        "dem-bench-sizes",
        [0.0; 3],
        &positions,
        lo,
        hi,
        [true; 3],
        SURFACE_ENERGY_J_M2,
        &extra,
    );
    Built {
        toml,
        velocities: Some(velocities),
        large: (first_large..n).map(|i| (i, d_l)).collect(),
        lo,
        hi,
    }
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
    writeln!(
        t,
        "[run]\nname = \"{name}\"\nend_time_s = 1.0\ngravity_m_s2 = {gravity:?}\n"
    )
    .unwrap();
    writeln!(
        t,
        "[coupling]\ndt_fluid_s = {dt_fluid:e}\ndt_dem_s = {DT_DEM_S:e}\nsubsteps = {SUBSTEPS}\n"
    )
    .unwrap();
    writeln!(
        t,
        "[fluid]\ndensity_kg_m3 = {WATER_DENSITY_KG_M3:?}\nviscosity_pa_s = 0.001\n"
    )
    .unwrap();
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
    let mut work = env_f64("CFDDEM_DEM_BENCH_CHUNK_WORK", 1e7);
    if kind == Kind::Charged {
        // The every-step Coulomb pass is ~20x the cost of the others: a fifth of the work
        // keeps a chunk near 10 s (at N = 1e5 a chunk is still one interval).
        work /= 5.0;
    }
    let chunk_intervals = ((work / (n as f64 * SUBSTEPS as f64)).round() as u64).max(1);
    let chunks = env_f64("CFDDEM_DEM_BENCH_CHUNKS", 5.0) as usize;
    let warmup_intervals = match kind {
        Kind::Bed => {
            (env_f64("CFDDEM_DEM_BENCH_BED_WARMUP_STEPS", 200.0) / SUBSTEPS as f64).ceil() as u64
        }
        _ => chunk_intervals.min(10),
    };
    Schedule {
        warmup_intervals,
        chunk_intervals,
        chunks: chunks.max(1),
    }
}

fn settle_steps() -> u64 {
    let steps = env_f64("CFDDEM_DEM_BENCH_BED_SETTLE_STEPS", 10000.0);
    ((steps / SUBSTEPS as f64).ceil() as u64) * SUBSTEPS
}

fn trace_on() -> bool {
    std::env::var("CFDDEM_DEM_BENCH_TRACE").is_ok_and(|v| v == "1")
}

/// Position, velocity and spin of every bed particle, by slot.
struct BedState {
    position: Vec<[f64; 3]>,
    velocity: Vec<[f64; 3]>,
    omega: Vec<[f64; 3]>,
}

/// Sets the particle set's vectors from the benchmark's plain arrays, slot by slot.
fn set_vectors(dst: &mut [nalgebra::Vector3<f64>], src: &[[f64; 3]]) {
    assert_eq!(dst.len(), src.len(), "one value per particle");
    for (d, s) in dst.iter_mut().zip(src) {
        *d = (*s).into();
    }
}

fn new_sim(b: &Built, name: &str) -> DemSimulation {
    let scene = Scene::parse(&b.toml, Path::new(name)).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = DemSimulation::from_scene(&scene).unwrap_or_else(|e| panic!("{e}"));
    if let Some(v) = &b.velocities {
        set_vectors(&mut sim.state.particles.velocity, v);
    }
    let p = &mut sim.state.particles;
    for &(i, d) in &b.large {
        let r = 0.5 * d;
        let mass = DENSITY_KG_M3 * std::f64::consts::PI / 6.0 * d.powi(3);
        p.radius[i] = r;
        p.mass[i] = mass;
        p.inv_mass[i] = 1.0 / mass;
        p.inv_inertia[i] = 1.0 / (0.4 * mass * r * r);
    }
    sim
}

/// Builds the bed lattice and lets it settle under gravity in this DEM.
fn settle_bed(n: usize) -> BedState {
    let b = bed(n);
    let mut sim = new_sim(&b, &format!("bed-{n}.toml"));
    let t = Instant::now();
    let intervals = settle_steps() / SUBSTEPS;
    for k in 0..intervals {
        sim.advance_interval(k)
            .unwrap_or_else(|e| panic!("settling: {e}"));
        if trace_on() {
            println!(
                "TRACE scene=bed n={n} settle_step={} contacts_per_particle={:.4}",
                (k + 1) * SUBSTEPS,
                sim.contacts().len() as f64 / n as f64
            );
        }
    }
    let p = &sim.state.particles;
    let ke: f64 = p.kinetic_energy();
    let top = p.position.iter().map(|x| x[2]).fold(0.0, f64::max);
    println!(
        "SETTLED n={n} steps={} seconds={:.1} contacts_per_particle={:.4} kinetic_energy_j={ke:.3e} top_m={top:.6e}",
        intervals * SUBSTEPS,
        t.elapsed().as_secs_f64(),
        sim.contacts().len() as f64 / n as f64
    );
    BedState {
        position: p.position.iter().map(|&x| x.into()).collect(),
        velocity: p.velocity.iter().map(|&x| x.into()).collect(),
        omega: p.omega.iter().map(|&x| x.into()).collect(),
    }
}

fn write_state(path: &Path, s: &BedState) -> std::io::Result<()> {
    let mut t = String::with_capacity(200 * s.position.len());
    for i in 0..s.position.len() {
        let (x, v, w) = (s.position[i], s.velocity[i], s.omega[i]);
        writeln!(
            t,
            "{:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e}",
            x[0], x[1], x[2], v[0], v[1], v[2], w[0], w[1], w[2]
        )
        .unwrap();
    }
    std::fs::write(path, t)
}

fn read_state(path: &Path, n: usize) -> BedState {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut s = BedState {
        position: Vec::with_capacity(n),
        velocity: Vec::with_capacity(n),
        omega: Vec::with_capacity(n),
    };
    for line in text.lines() {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| {
                x.parse()
                    .unwrap_or_else(|_| panic!("{}: bad number {x}", path.display()))
            })
            .collect();
        assert_eq!(v.len(), 9, "{}: 9 numbers a line", path.display());
        s.position.push([v[0], v[1], v[2]]);
        s.velocity.push([v[3], v[4], v[5]]);
        s.omega.push([v[6], v[7], v[8]]);
    }
    assert_eq!(
        s.position.len(),
        n,
        "{}: {} particles, expected {n}",
        path.display(),
        s.position.len()
    );
    s
}

fn env_f64(key: &str, default: f64) -> f64 {
    match std::env::var(key) {
        Ok(v) => v
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("{key}={v}: not a number")),
        Err(_) => default,
    }
}

fn env_list(key: &str, default: &str) -> Vec<String> {
    std::env::var(key)
        .unwrap_or_else(|_| default.to_owned())
        .split(',')
        .map(|s| s.trim().to_owned())
        .filter(|s| !s.is_empty())
        .collect()
}

fn build(kind: Kind, n: usize) -> Built {
    match kind {
        Kind::Charged => dilute(n, Some(1), 0xD1CE + n as u64),
        Kind::ChargedMultirate => dilute(n, Some(COULOMB_REFRESH_STEPS), 0xD1CE + n as u64),
        Kind::Uncharged => dilute(n, None, 0xD1CE + n as u64),
        Kind::Bed => bed(n),
        Kind::Sizes(ratio) => sizes(n, ratio, 0x5123 + n as u64),
    }
}

/// Settles the bed and writes our state, the LIGGGHTS data file (atom_style granular: id type
/// diameter density x y z; velocities: id vx vy vz wx wy wz) with the same particles, and the
/// `-var` arguments of scripts/liggghts/dense-bed.in.
fn write_liggghts(dir: &Path, n: usize) -> std::io::Result<PathBuf> {
    let b = bed(n);
    let state_path = dir.join(format!("bed-{n}.state"));
    let state = if state_path.exists()
        && std::env::var("CFDDEM_DEM_BENCH_REUSE_STATE").is_ok_and(|v| v == "1")
    {
        println!("SETTLED n={n} reused {}", state_path.display());
        read_state(&state_path, n)
    } else {
        let state = settle_bed(n);
        write_state(&state_path, &state)?;
        state
    };
    let data = dir.join(format!("bed-{n}.data"));
    let mut t = String::with_capacity(200 * n + 512);
    writeln!(
        t,
        "LIGGGHTS data file: dem-solver benches/dem.rs dense bed, N = {n}, settled for {} steps\n",
        settle_steps()
    )
    .unwrap();
    writeln!(t, "{n} atoms\n2 atom types\n").unwrap();
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        writeln!(t, "{:e} {:e} {axis}lo {axis}hi", b.lo[k], b.hi[k]).unwrap();
    }
    t.push_str("\nAtoms\n\n");
    for (i, x) in state.position.iter().enumerate() {
        writeln!(
            t,
            "{} 1 {DIAMETER_M:e} {DENSITY_KG_M3:?} {:e} {:e} {:e}",
            i + 1,
            x[0],
            x[1],
            x[2]
        )
        .unwrap();
    }
    t.push_str("\nVelocities\n\n");
    for i in 0..n {
        let (v, w) = (state.velocity[i], state.omega[i]);
        writeln!(
            t,
            "{} {:e} {:e} {:e} {:e} {:e} {:e}",
            i + 1,
            v[0],
            v[1],
            v[2],
            w[0],
            w[1],
            w[2]
        )
        .unwrap();
    }
    std::fs::write(&data, t)?;
    let s = schedule(Kind::Bed, n);
    let youngs = 2.0 * SHEAR_MODULUS_PA * (1.0 + POISSON_RATIO);
    // The rigid floor (ours: WallElasticity::Rigid) as a wall type 1e9 times stiffer: its
    // compliance is 1e-9 of the particle's.
    let vars = format!(
        "-var data {} -var youngs {youngs:e} -var youngs_wall {:e} -var poisson {POISSON_RATIO:?} -var restitution {RESTITUTION:?} \
         -var friction {FRICTION:?} -var dt {DT_DEM_S:e} -var skin {SKIN_M:e} -var gravity {:?} -var warmup {} -var steps {} -var chunks {}\n",
        data.display(),
        youngs * 1e9,
        reduced_gravity(),
        s.warmup_intervals * SUBSTEPS,
        s.chunk_intervals * SUBSTEPS,
        s.chunks,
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

fn run(kind: Kind, n: usize, state_dir: Option<&Path>) -> Outcome {
    let s = schedule(kind, n);
    let b = build(kind, n);
    let mut sim = new_sim(&b, &format!("{}-{n}.toml", kind.name()));
    if kind == Kind::Bed {
        let state = match state_dir {
            Some(dir) => read_state(&dir.join(format!("bed-{n}.state")), n),
            None => settle_bed(n),
        };
        let p = &mut sim.state.particles;
        set_vectors(&mut p.position, &state.position);
        set_vectors(&mut p.velocity, &state.velocity);
        set_vectors(&mut p.omega, &state.omega);
    }
    let mut interval = 0u64;
    for _ in 0..s.warmup_intervals {
        sim.advance_interval(interval)
            .unwrap_or_else(|e| panic!("warm-up: {e}"));
        interval += 1;
        if trace_on() {
            println!(
                "TRACE scene={} n={n} step={} contacts_per_particle={:.4}",
                kind.name(),
                interval * SUBSTEPS,
                sim.contacts().len() as f64 / n as f64
            );
        }
    }
    let contacts_start = sim.contacts().len() as f64 / n as f64;
    let steps = s.chunk_intervals * SUBSTEPS;
    let mut psps = Vec::with_capacity(s.chunks);
    for chunk in 0..s.chunks {
        let t = Instant::now();
        for _ in 0..s.chunk_intervals {
            sim.advance_interval(interval)
                .unwrap_or_else(|e| panic!("{e}"));
            interval += 1;
        }
        let seconds = t.elapsed().as_secs_f64();
        let rate = (n as u64 * steps) as f64 / seconds;
        println!(
            "RESULT scene={} n={n} chunk={} steps={steps} seconds={seconds:.6} psps={rate:.1}",
            kind.name(),
            chunk + 1
        );
        psps.push(rate);
    }
    assert_eq!(sim.state.particles.len(), n, "particles were lost");
    if let Kind::Sizes(_) = kind {
        // The neighbour search alone: the list's pairs, and the median of 5 rebuilds from the
        // final state, per particle.
        let p = &sim.state.particles;
        let (x, r, id) = (p.position.clone(), p.radius.clone(), p.id.clone());
        let nl = sim.state.neighbors.as_mut().expect("a contact law");
        let mut times: Vec<f64> = (0..5)
            .map(|_| {
                let t = Instant::now();
                nl.rebuild(&x, &r, &id);
                t.elapsed().as_secs_f64()
            })
            .collect();
        times.sort_by(f64::total_cmp);
        println!(
            "NEIGHBOURS scene={} n={n} pairs_per_particle={:.3} rebuilds={} rebuild_ns_per_particle={:.0}",
            kind.name(),
            nl.pairs.len() as f64 / n as f64,
            nl.rebuilds,
            times[2] * 1e9 / n as f64
        );
    }
    let contacts_end = sim.contacts().len() as f64 / n as f64;
    println!(
        "CONTACTS scene={} n={n} per_particle_start={contacts_start:.4} per_particle_end={contacts_end:.4} warmup_steps={}",
        kind.name(),
        s.warmup_intervals * SUBSTEPS
    );
    Outcome {
        kind,
        n,
        steps_per_chunk: steps,
        psps,
        contacts_start,
        contacts_end,
    }
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn main() {
    // `cargo bench` passes `--bench`; this harness has no options of its own.
    // Per core: the DEM's rayon loops get one thread unless asked otherwise (set before the
    // first parallel loop creates the global pool).
    let threads = std::env::var("CFDDEM_DEM_BENCH_THREADS").unwrap_or_else(|_| "1".to_owned());
    std::env::set_var("RAYON_NUM_THREADS", &threads);
    let sizes: Vec<usize> = env_list("CFDDEM_DEM_BENCH_SIZES", "2000,20000,100000")
        .iter()
        .map(|s| {
            s.replace('_', "")
                .parse::<f64>()
                .unwrap_or_else(|_| panic!("CFDDEM_DEM_BENCH_SIZES: {s} is not a number"))
                as usize
        })
        .collect();
    let kinds: Vec<Kind> = env_list("CFDDEM_DEM_BENCH_SCENES", "charged,charged-multirate,uncharged,bed")
        .iter()
        .map(|s| match s.as_str() {
            "charged" => Kind::Charged,
            "charged-multirate" => Kind::ChargedMultirate,
            "uncharged" => Kind::Uncharged,
            "bed" => Kind::Bed,
            "sizes-1" => Kind::Sizes(1),
            "sizes-10" => Kind::Sizes(10),
            other => panic!("CFDDEM_DEM_BENCH_SCENES: unknown scene {other} (charged, charged-multirate, uncharged, bed, sizes-1, sizes-10)"),
        })
        .collect();
    let mut state_dir = std::env::var("CFDDEM_DEM_BENCH_BED_STATE_DIR")
        .ok()
        .map(PathBuf::from);
    if let Ok(dir) = std::env::var("CFDDEM_DEM_BENCH_LIGGGHTS_DIR") {
        let dir = PathBuf::from(dir);
        std::fs::create_dir_all(&dir).expect("create CFDDEM_DEM_BENCH_LIGGGHTS_DIR");
        for &n in &sizes {
            let vars = write_liggghts(&dir, n).expect("write the LIGGGHTS data file");
            println!("LIGGGHTS n={n} vars={}", vars.display());
        }
        if kinds.contains(&Kind::Bed) {
            state_dir = Some(dir.clone());
        }
        if std::env::var("CFDDEM_DEM_BENCH_WRITE_ONLY").is_ok_and(|v| v == "1") {
            return;
        }
    }
    println!("DEM benchmark: dt = {DT_DEM_S:e} s, {SUBSTEPS} steps per interval, {threads} thread(s) (CFDDEM_DEM_BENCH_THREADS); load average {}", loadavg());
    let mut outcomes = Vec::new();
    for &kind in &kinds {
        for &n in &sizes {
            outcomes.push(run(kind, n, state_dir.as_deref()));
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
