//! `dem.insertion` and `dem.outlet_x_m` on liggghts-engine (src/insertion.rs): particles carried
//! by a uniform flow from the insertion plane to the outlet, against the insertion rate times
//! the time, the travel time to the outlet, the particle count balance, and `dem-solver`'s
//! particles of the same seed. Skips, printing why, when this build has no libliggghts.so.

mod common;

use common::{engine, main_binaries, mpirun, scratch, skip};
use liggghts_engine::compare::Table;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// Insertion rate, 1/s: one particle every 5 coupling intervals of 1e-5 s.
const RATE_PER_S: f64 = 2e4;
/// Flow (and insertion) velocity along x, m/s.
const FLOW_M_S: f64 = 0.2;
const PLANE_X_M: f64 = 0.1e-3;
const OUTLET_X_M: f64 = 0.5e-3;
const END_TIME_S: f64 = 4e-3;

/// The scene: starts empty (LIGGGHTS set up at the first insertion), contacts and charge on,
/// the slab's periodic y and z, open at x.
fn scene() -> String {
    format!(
        r#"[run]
name = "insertion-outlet"
end_time_s = {END_TIME_S:e}
gravity_m_s2 = [0.0, 0.0, 0.0]

[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
drag_law = "stokes"
drag_update = "interval"

[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001
solver = "prescribed-flow"
flow = {{ kind = "uniform", velocity_m_s = [{FLOW_M_S:e}, 0.0, 0.0] }}

[domain]
min_m = [0.0, 0.0, 0.0]
max_m = [0.6e-3, 0.4e-3, 0.05e-3]
periodic = [false, true, true]

[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 200
positions_m = []

[dem]
outlet_x_m = {OUTLET_X_M:e}

[dem.material]
shear_modulus_pa = 1e7
poisson_ratio = 0.25
restitution = 0.55
friction = 0.8

# The paper's smallest charge, refreshed as the cases do: the Coulomb force of a scene that
# starts empty (set up by the first run after the first insertion).
[dem.coulomb]
charge_c = 1e-15
cutoff_m = 2e-4
refresh_every_steps = 20

[dem.insertion]
plane_x_m = {PLANE_X_M:e}
rate_per_s = {RATE_PER_S:e}
seed = 7

[output]
interval_s = 1e-4
"#
    )
}

/// Runs the scene into `dir/name` with the DEM command `dem` (`None`: dem-solver).
fn run(dir: &Path, name: &str, dem: Option<&str>) {
    let mut cmd = Command::new(main_binaries().join("cfddem-run"));
    cmd.arg(dir.join("scene.toml"))
        .arg("--out")
        .arg(dir.join(name));
    if let Some(dem) = dem {
        cmd.arg("--dem").arg(dem);
    }
    let o = cmd.output().expect("the runner starts");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn column(dir: &Path, run: &str, name: &str) -> Vec<f64> {
    Table::read(&dir.join(run).join("dem_timeseries.csv"))
        .unwrap()
        .column(name)
        .unwrap()
}

/// (time, id) -> position, from particles.csv.
fn positions(dir: &Path, run: &str) -> BTreeMap<(u64, u64), [f64; 3]> {
    let t = Table::read(&dir.join(run).join("particles.csv")).unwrap();
    let c = |n: &str| t.column(n).unwrap();
    let (time, id, x, y, z) = (c("time_s"), c("id"), c("x_m"), c("y_m"), c("z_m"));
    (0..time.len())
        .map(|i| {
            (
                ((time[i] * 1e7).round() as u64, id[i] as u64),
                [x[i], y[i], z[i]],
            )
        })
        .collect()
}

#[test]
fn particles_enter_at_the_rate_and_leave_at_the_outlet() {
    if skip() {
        return;
    }
    let dir = scratch("insertion-outlet");
    std::fs::write(dir.join("scene.toml"), scene()).unwrap();
    run(&dir, "liggghts", Some(&engine().display().to_string()));
    let time = column(&dir, "liggghts", "time_s");
    let inserted = column(&dir, "liggghts", "inserted");
    let exited = column(&dir, "liggghts", "exited");
    let live = column(&dir, "liggghts", "particles_in_domain");
    // A particle inserted at t0 reaches the outlet at t0 + (outlet - plane) / flow (it starts
    // at the flow's velocity, and nothing but a weak Coulomb force acts: no contact, no
    // gravity).
    let travel_s = (OUTLET_X_M - PLANE_X_M) / FLOW_M_S;
    for i in 0..time.len() {
        let t = time[i];
        // Rate times time, within the one particle still due.
        assert!(
            (inserted[i] - RATE_PER_S * t).abs() <= 1.0,
            "t = {t:e} s: {} inserted, rate x time = {}",
            inserted[i],
            RATE_PER_S * t
        );
        // Those inserted more than the travel time ago have left, within one due particle and
        // the interval at which the removal is checked.
        let expected = (RATE_PER_S * (t - travel_s)).max(0.0);
        assert!(
            (exited[i] - expected).abs() <= 1.5,
            "t = {t:e} s: {} exited, {expected} expected",
            exited[i]
        );
        assert_eq!(live[i], inserted[i] - exited[i], "t = {t:e} s");
    }
    let last = time.len() - 1;
    assert!(exited[last] >= 35.0, "{} exited", exited[last]);
    eprintln!(
        "t = {:e} s: inserted {}, exited {}, in the domain {}",
        time[last], inserted[last], exited[last], live[last]
    );

    // dem-solver on the same scene and seed: the same particles at the same places (the
    // same stream of places, the same Coulomb law), the same counts.
    // And on 2 MPI ranks (the atoms created, parked and read back through rank 0).
    run(&dir, "dem-solver", None);
    run(&dir, "liggghts-2", Some(&mpirun(2)));
    for other in ["dem-solver", "liggghts-2"] {
        for name in ["inserted", "exited", "particles_in_domain"] {
            assert_eq!(
                column(&dir, "liggghts", name),
                column(&dir, other, name),
                "{name}, {other}"
            );
        }
        let (a, b) = (positions(&dir, "liggghts"), positions(&dir, other));
        assert_eq!(
            a.keys().collect::<Vec<_>>(),
            b.keys().collect::<Vec<_>>(),
            "the same ids at every output, {other}"
        );
        let worst = a
            .iter()
            .map(|(k, x)| {
                let y = b[k];
                (0..3).map(|j| (x[j] - y[j]).abs()).fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        eprintln!("largest position difference to {other}: {worst:e} m");
        assert!(worst < 1e-9, "{other}: {worst:e} m");
    }
}
