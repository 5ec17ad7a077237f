//! The grain box (cases/scale/, docs/SCALING.md) at its small size, 1e3 particles
//! (cases/scale/grain-box-1e3.toml): the scene reads the particles its generator writes
//! (cases/scale/make-grain-box.py), the stream carries every particle clear of the grains by
//! exactly u t, the run on 2 MPI ranks gives the particles of the run on 1 within the stated
//! tolerance, and the engine reports its gathers to rank 0 and its writes of the fluid force in
//! run.json. Every test skips, printing why, when this build has no libliggghts.so.

mod common;

use common::{engine, main_binaries, mpirun, root, run_with_dem, scratch, skip};
use liggghts_engine::compare::{compare, Table};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// The scene's particles are written once per test process (both tests read them).
static PARTICLES: Mutex<bool> = Mutex::new(false);

/// Particles of the small grain box.
const PARTICLES_1E3: usize = 1000;
/// Largest distance allowed between one particle's positions on 1 and 2 ranks: 1e-6 of a
/// diameter, as for the settling bed (tests/mpi.rs, docs/SCALING.md "Results across rank
/// counts"): the ranks compute the same forces, but a particle's pair forces may be summed in
/// another order near a sub-domain boundary, and contacts amplify that round-off. Measured on
/// this scene (docs/SCALING.md): bitwise equal on 1, 2 and 4 ranks, at 1e3 particles and at
/// 1e5 (118 particle contacts at 5e-4 s).
const POSITION_TOLERANCE_DIAMETERS: f64 = 1e-6;
/// Largest velocity difference allowed, as a fraction of the fastest particle's speed.
const VELOCITY_TOLERANCE: f64 = 1e-6;
/// Largest relative difference of the kinetic energy.
const ENERGY_TOLERANCE: f64 = 1e-6;
/// Per-atom values the engine gathers to rank 0 after each interval: position, velocity and
/// angular velocity (3 each), radius and mass (1 each) (`state::ParticleArrays::read`).
const GATHERED_PER_ATOM: u64 = 11;
/// Columns of the fluid-force table it writes to the ranks before each interval
/// (`input::FLUID_COLUMNS`).
const SCATTERED_PER_ATOM: u64 = 7;

/// Writes cases/scale/grain-box-1e3.csv with the generator, as the scene's comment says (the
/// file is not kept in the repository), once per test process; returns the scene's path.
fn small_scene() -> PathBuf {
    let scale = root().join("cases/scale");
    let mut written = PARTICLES.lock().unwrap_or_else(|e| e.into_inner());
    if !*written {
        let csv = scale.join("grain-box-1e3.csv");
        generate(PARTICLES_1E3, &csv);
        *written = true;
    }
    scale.join("grain-box-1e3.toml")
}

/// Runs cases/scale/make-grain-box.py for `n` particles into `out`.
fn generate(n: usize, out: &Path) {
    let status = Command::new("python3")
        .arg(root().join("cases/scale/make-grain-box.py"))
        .arg(n.to_string())
        .arg("--out")
        .arg(out)
        .status()
        .expect("python3 runs (the grain box's generator needs Python 3's standard library)");
    assert!(status.success(), "make-grain-box.py {n} failed");
}

#[test]
fn the_scene_reads_the_generators_particles() {
    // Needs no LIGGGHTS, only the scene crate and Python.
    let scene_path = small_scene();
    let scene = cfddem_scene::Scene::load(&scene_path).unwrap();
    let p = &scene.particles;
    assert_eq!(
        p.positions_m.len(),
        PARTICLES_1E3,
        "particles read from the file"
    );
    assert_eq!(p.capacity as usize, PARTICLES_1E3);
    // The generator is deterministic: a second file has the same bytes.
    let again = scratch("grain-box-generator").join("again.csv");
    generate(PARTICLES_1E3, &again);
    assert_eq!(
        std::fs::read(&again).unwrap(),
        std::fs::read(root().join("cases/scale/grain-box-1e3.csv")).unwrap(),
        "make-grain-box.py wrote different files for the same size"
    );
    // Its placement rules, as its doc and the scene's comment state them: inside the box,
    // 1.05 d apart (nearest image), the surface 0.05 d clear of every grain.
    let dom = scene.domain.as_ref().unwrap();
    let periods = dom.periods();
    let d = p.diameter_m;
    let near = |a: f64, b: f64, k: usize| {
        let per = periods[k].unwrap();
        let dk = a - b;
        dk - per * (dk / per).round()
    };
    // The printed digits (7 significant) move a centre by up to 5e-7 of the box.
    let slack = 1e-6 * dom.max_m[2].max(dom.max_m[0]);
    for (i, x) in p.positions_m.iter().enumerate() {
        for k in 0..3 {
            assert!(
                (dom.min_m[k]..=dom.max_m[k]).contains(&x[k]),
                "particle {i} at {x:?} is outside the box"
            );
        }
        for c in &scene.dem.cylinders {
            let r = near(x[0], c.center_m[0], 0).hypot(near(x[1], c.center_m[1], 1));
            assert!(
                r >= c.radius_m + 0.55 * d - slack,
                "particle {i} at {x:?} is {r:e} m from the axis of a grain of radius {:e} m",
                c.radius_m
            );
        }
        for (j, y) in p.positions_m.iter().enumerate().skip(i + 1) {
            let r2: f64 = (0..3).map(|k| near(x[k], y[k], k).powi(2)).sum();
            assert!(
                r2.sqrt() >= 1.05 * d - slack,
                "particles {i} and {j} are {:e} m apart",
                r2.sqrt()
            );
        }
    }
    // The scene's box is as long as the generator made it: N x 92 nm.
    let length = dom.max_m[2] - dom.min_m[2];
    assert!(
        (length - PARTICLES_1E3 as f64 * 92e-9).abs() < 1e-12,
        "{length:e} m"
    );
}

/// Runs the small grain box with the DEM command `dem` into `out`.
fn run(bin: &Path, scene: &Path, out: &Path, dem: &str) {
    run_with_dem(bin, scene, out, &[], dem);
}

/// Every particle whose path keeps 3 diameters from every grain's axis beyond the grain's
/// radius (clear of the grains and of a chain of two particles stopped on one) moves with the
/// stream by exactly u t: it starts at the stream's velocity, so Stokes drag gives it no force.
fn check_the_stream_carries_the_free_particles(scene: &cfddem_scene::Scene, out: &Path) {
    let table = Table::read(&out.join("particles.csv")).unwrap();
    let n = scene.particles.positions_m.len();
    let (first, last) = (&table.rows[..n], &table.rows[table.rows.len() - n..]);
    let t = last[0][0];
    let u = [0.02, 0.0, 0.0];
    let periods = scene.domain.as_ref().unwrap().periods();
    let near = |dk: f64, k: usize| {
        let per = periods[k].unwrap();
        dk - per * (dk / per).round()
    };
    let d = scene.particles.diameter_m;
    let (mut free, mut checked) = (0, 0);
    let mut by_id = vec![None; n];
    for row in last {
        by_id[row[1] as usize] = Some(row);
    }
    for row in first {
        let id = row[1] as usize;
        let end = by_id[id].expect("every particle at the end");
        // The path from x0 to x0 + u t, sampled every 0.1 um.
        let clear = (0..=100).all(|s| {
            let x = row[2] + u[0] * t * s as f64 / 100.0;
            scene.dem.cylinders.iter().all(|c| {
                near(x - c.center_m[0], 0).hypot(near(row[3] - c.center_m[1], 1))
                    > c.radius_m + 3.0 * d
            })
        });
        checked += 1;
        if !clear {
            continue;
        }
        free += 1;
        for k in 0..3 {
            let moved = near(end[2 + k] - row[2 + k], k);
            assert!(
                (moved - u[k] * t).abs() < 1e-12,
                "particle {id}, clear of the grains, moved {moved:e} m along axis {k} in {t:e} s, not u t = {:e} m",
                u[k] * t
            );
        }
    }
    assert!(
        free > checked / 4,
        "only {free} of {checked} particles stay clear of the grains: the check has no teeth"
    );
}

#[test]
fn the_grain_box_agrees_on_1_and_2_ranks_and_reports_its_gathers() {
    if skip() {
        return;
    }
    let scene_path = small_scene();
    let scene = cfddem_scene::Scene::load(&scene_path).unwrap();
    let periods = scene.domain.as_ref().unwrap().periods();
    let bin = main_binaries();
    let dir = scratch("scale-agree");
    run(
        &bin,
        &scene_path,
        &dir.join("1"),
        &engine().display().to_string(),
    );
    run(&bin, &scene_path, &dir.join("2"), &mpirun(2));
    let log = std::fs::read_to_string(dir.join("2/log.liggghts")).unwrap();
    assert!(log.contains("on 2 procs"), "the run was not on 2 ranks");

    // The physics, on 1 rank: the stream carries the particles, and some reach a grain.
    check_the_stream_carries_the_free_particles(&scene, &dir.join("1"));
    let ts = Table::read(&dir.join("1/dem_timeseries.csv")).unwrap();
    let deposited = ts.column("deposited").unwrap();
    assert!(
        *deposited.last().unwrap() >= 1.0,
        "no particle reached a grain: {deposited:?}"
    );

    // 2 ranks against 1.
    let d = scene.particles.diameter_m;
    let rows = compare(&dir.join("1"), &dir.join("2"), periods).unwrap();
    assert_eq!(rows.len(), 3, "outputs at 0, 2.5e-4 and 5e-4 s");
    for r in &rows {
        assert!(
            r.max_position_diff_m <= POSITION_TOLERANCE_DIAMETERS * d,
            "t = {:e} s: a particle is {:e} m from its place on 1 rank (tolerance {:e} m)",
            r.time_s,
            r.max_position_diff_m,
            POSITION_TOLERANCE_DIAMETERS * d
        );
        assert!(
            r.max_velocity_diff_m_s <= VELOCITY_TOLERANCE * r.max_speed_m_s,
            "{r:?}"
        );
        let [k1, k2] = r.kinetic_energy_j;
        assert!((k1 - k2).abs() <= ENERGY_TOLERANCE * k1, "{r:?}");
        assert_eq!(r.contacts[0], r.contacts[1], "{r:?}");
    }

    // The gathers to rank 0 and the writes of the fluid force, in run.json (as the runner
    // reads the engine's timing-dem.json), for each rank count.
    let intervals = (scene.run.end_time_s / scene.coupling.dt_fluid_s).round() as u64;
    let n = PARTICLES_1E3 as u64;
    for ranks in ["1", "2"] {
        let text = std::fs::read_to_string(dir.join(ranks).join("run.json")).unwrap();
        let run: serde_json::Value = serde_json::from_str(&text).unwrap();
        let timing = &run["timing"];
        let phase = |name: &str| {
            timing["phases"]["dem"]
                .as_array()
                .unwrap_or_else(|| panic!("{ranks} rank(s): no DEM phases in run.json: {timing}"))
                .iter()
                .find(|p| p["name"] == name)
                .unwrap_or_else(|| panic!("{ranks} rank(s): no phase {name:?}: {timing}"))
                .clone()
        };
        let gather = phase("gather to rank 0");
        let scatter = phase("fluid force to the ranks");
        assert_eq!(gather["count"], 5 * intervals, "{ranks}: {gather}");
        assert_eq!(scatter["count"], intervals, "{ranks}: {scatter}");
        for p in [&gather, &scatter, &phase("liggghts run")] {
            assert!(p["seconds"].as_f64().unwrap() > 0.0, "{ranks}: {p}");
        }
        let counters = &timing["counters"]["dem"];
        assert_eq!(
            counters["gathered_values"],
            GATHERED_PER_ATOM * n * intervals,
            "{ranks}: {counters}"
        );
        assert_eq!(
            counters["scattered_values"],
            SCATTERED_PER_ATOM * n * intervals,
            "{ranks}: {counters}"
        );
        assert_eq!(counters["dem_steps"], intervals * scene.coupling.substeps);
        let per_particle = (gather["seconds"].as_f64().unwrap()
            + scatter["seconds"].as_f64().unwrap())
            / (n * intervals) as f64;
        eprintln!(
            "grain box, 1e3 particles, {ranks} rank(s): gather and fluid force {:.0} ns per particle per interval, {:.1} % of the DEM's step loop",
            1e9 * per_particle,
            100.0
                * (gather["fraction"].as_f64().unwrap() + scatter["fraction"].as_f64().unwrap())
        );
    }
}
