//! Validation of the finite-volume solver against analytic flows, with the order of accuracy
//! measured on three (or more) grids. Numbers are reported in docs/FLUID.md; run with
//! `cargo test --release -p fluid-solver --test validation -- --nocapture` to print them.

mod common;

use cfddem_scene::WallTreatment;
use common::*;
use fluid_solver::flow::{FlowState, TransientSolver};
use fluid_solver::geometry::Solid;
use fluid_solver::grid::{FluidGrid, GridSpec, NodeKind, Side};
use fluid_solver::steady::momentum_residual;
use nalgebra::{Point2, Point3};

/// Driving pressure gradient of the Poiseuille tests, Pa/m (flow along +x).
const G: f64 = 1000.0;
/// Channel width, m.
const H: f64 = 1e-4;

/// Largest |u - u_exact| over the x-velocity nodes at one x-station, relative to u_max.
fn profile_error(
    grid: &FluidGrid,
    st: &FlowState,
    i_station: isize,
    exact: impl Fn(f64) -> f64,
    umax: f64,
) -> f64 {
    let f = &grid.faces[0];
    let mut err: f64 = 0.0;
    f.layout.for_each_real(|r| {
        if r[0] == i_station {
            let y = grid.face_position(0, r)[1];
            err = err.max((st.u[0][f.layout.index(r)] - exact(y)).abs() / umax);
        }
    });
    err
}

/// Periodic, pressure-driven plane Poiseuille flow between walls at y = a and y = a + H:
/// u = G / (2 mu) (y - a)(a + H - y). `theta` places the walls between grid nodes: the first
/// fluid node sits theta*h from each wall on every grid (so the convergence is not masked by a
/// wall position that changes relative to the grid); `None` puts the walls on the domain sides.
fn poiseuille(n: usize, treatment: WallTreatment, theta: Option<f64>) -> (f64, f64) {
    let (h, a, ly, sides_y, solids) = match theta {
        None => (H / n as f64, 0.0, H, [Side::Wall; 2], vec![]),
        Some(t) => {
            // Nodes j = 1..=n are fluid: a = (1.5 - t) h and a + H = (n + 0.5 + t) h.
            let h = H / (n as f64 - 1.0 + 2.0 * t);
            let a = (1.5 - t) * h;
            let ly = (n + 2) as f64 * h;
            let solids = vec![
                Solid::Box {
                    min_m: Point3::new(-1.0, -1.0, -1.0),
                    max_m: Point3::new(1.0, a, 1.0),
                },
                Solid::Box {
                    min_m: Point3::new(-1.0, a + H, -1.0),
                    max_m: Point3::new(1.0, 1.0, 1.0),
                },
            ];
            (h, a, ly, [Side::Wall; 2], solids)
        }
    };
    let ny = (ly / h).round() as usize;
    let spec = GridSpec {
        origin_m: Point3::origin(),
        length_m: [4.0 * h, ly, h],
        cells: [4, ny, 1],
        sides: [[Side::Periodic; 2], sides_y, [Side::Periodic; 2]],
        solids,
        treatment,
    };
    let (grid, st) = steady(&spec, &params(-G));
    let umax = G * H * H / (8.0 * MU);
    let exact = |y: f64| {
        if y > a && y < a + H {
            G / (2.0 * MU) * (y - a) * (a + H - y)
        } else {
            0.0
        }
    };
    (h, profile_error(&grid, &st, 0, exact, umax))
}

#[test]
fn periodic_poiseuille_is_second_order_with_grid_walls_and_cut_cell_walls() {
    for (label, treatment, theta, min_order) in [
        ("walls on the grid", WallTreatment::CutCell, None, 1.95),
        (
            "cut-cell walls, theta = 0.3",
            WallTreatment::CutCell,
            Some(0.3),
            1.9,
        ),
        (
            "cut-cell walls, theta = 0.8",
            WallTreatment::CutCell,
            Some(0.8),
            1.9,
        ),
    ] {
        let (hs, es): (Vec<f64>, Vec<f64>) = [10, 20, 40]
            .iter()
            .map(|&n| poiseuille(n, treatment, theta))
            .unzip();
        let p = observed_order(&hs, &es);
        println!("Poiseuille, {label}: errors [{}], order {p:.2}", sci(&es));
        assert!(p > min_order, "{label}: order {p}");
        assert!(es[2] < 2e-3, "{label}: error on the finest grid {}", es[2]);
    }
}

/// The same flow between walls at y = 0 and y = H on a box periodic along y too, ly = H + 2 h:
/// the solid is one box, H < y < ly, so the wall at y = 0 is the periodic image of its far
/// face: the fluid nodes next to it find their solid neighbour across the periodic side.
fn poiseuille_across_a_periodic_side(n: usize, treatment: WallTreatment) -> f64 {
    let h = H / n as f64;
    let spec = GridSpec {
        origin_m: Point3::origin(),
        length_m: [4.0 * h, H + 2.0 * h, h],
        cells: [4, n + 2, 1],
        sides: [
            [Side::Periodic; 2],
            [Side::Periodic; 2],
            [Side::Periodic; 2],
        ],
        solids: vec![Solid::Box {
            min_m: Point3::new(-1.0, H, -1.0),
            max_m: Point3::new(1.0, H + 2.0 * h, 1.0),
        }],
        treatment,
    };
    let (grid, st) = steady(&spec, &params(-G));
    let umax = G * H * H / (8.0 * MU);
    let exact = |y: f64| {
        if y > 0.0 && y < H {
            G / (2.0 * MU) * y * (H - y)
        } else {
            0.0
        }
    };
    profile_error(&grid, &st, 0, exact, umax)
}

/// A wall whose solid lies across a periodic side (a grain cut by the side, or a channel
/// wall on it) holds the flow as a wall inside the box does: on walls at grid faces the error
/// against the parabola is that of walls on the domain sides (the same discretisation),
/// whichever treatment. Without the solid's image the nodes next to y = 0 saw a free node
/// there and the channel carried 9 % more (docs/FLUID.md).
#[test]
fn a_wall_across_a_periodic_side_holds_the_flow_like_a_wall_inside() {
    for treatment in [WallTreatment::Staircase, WallTreatment::CutCell] {
        let n = 20;
        let (_, sides) = poiseuille(n, WallTreatment::CutCell, None);
        let across = poiseuille_across_a_periodic_side(n, treatment);
        println!("Poiseuille with a wall across the periodic side, {treatment:?}: error {across:.3e} (walls on the sides: {sides:.3e})");
        assert!(
            across < 2.0 * sides + 1e-9,
            "{treatment:?}: error {across:e} against {sides:e} with walls on the sides"
        );
    }
}

#[test]
fn staircase_walls_are_first_order_on_the_same_poiseuille_flow() {
    let (hs, es): (Vec<f64>, Vec<f64>) = [10, 20, 40]
        .iter()
        .map(|&n| poiseuille(n, WallTreatment::Staircase, Some(0.3)))
        .unzip();
    let (_, cut): (Vec<f64>, Vec<f64>) = [10, 20, 40]
        .iter()
        .map(|&n| poiseuille(n, WallTreatment::CutCell, Some(0.3)))
        .unzip();
    let p = observed_order(&hs, &es);
    println!(
        "Poiseuille, staircase walls (true wall 0.2 h inside the fluid cell): errors [{}], order {p:.2}",
        sci(&es)
    );
    assert!((0.8..1.3).contains(&p), "staircase order {p}");
    for k in 0..3 {
        assert!(
            cut[k] < 0.2 * es[k],
            "cut-cell {} vs staircase {}",
            cut[k],
            es[k]
        );
    }
}

/// Flow through a straight channel: uniform inlet U at x = 0, p = 0 at x = L = 6 H, no-slip
/// walls; at x = 4.5 H the profile is the developed u = 1.5 U (1 - (2 (y - a)/H - 1)^2) and the
/// pressure gradient -12 mu U / H^2. Re = U H / nu = 1.
fn channel(n: usize, theta: Option<f64>) -> (f64, f64, f64) {
    let u_in = 0.01;
    let (h, a, ly, solids) = match theta {
        None => (H / n as f64, 0.0, H, vec![]),
        Some(t) => {
            let h = H / (n as f64 - 1.0 + 2.0 * t);
            let a = (1.5 - t) * h;
            let solids = vec![
                Solid::Box {
                    min_m: Point3::new(-1.0, -1.0, -1.0),
                    max_m: Point3::new(1.0, a, 1.0),
                },
                Solid::Box {
                    min_m: Point3::new(-1.0, a + H, -1.0),
                    max_m: Point3::new(1.0, 1.0, 1.0),
                },
            ];
            (h, a, (n + 2) as f64 * h, solids)
        }
    };
    let ny = (ly / h).round() as usize;
    let nx = (6.0 * H / h).round() as usize;
    let lx = nx as f64 * h;
    let spec = GridSpec {
        origin_m: Point3::origin(),
        length_m: [lx, ly, h],
        cells: [nx, ny, 1],
        sides: [
            [Side::Inlet([u_in, 0.0, 0.0]), Side::Outlet(0.0)],
            [Side::Wall; 2],
            [Side::Periodic; 2],
        ],
        solids,
        treatment: WallTreatment::CutCell,
    };
    let (grid, st) = steady(&spec, &params(0.0));
    // The mean velocity in the channel: the inlet flux over the open inlet area.
    let f = &grid.faces[0];
    let (mut q, mut area) = (0.0, 0.0);
    f.layout.for_each_real(|r| {
        if r[0] == 0 {
            let p = f.layout.index(r);
            q += f.open_area[p] * st.u[0][p];
            area += f.open_area[p];
        }
    });
    let u_mean = q / (H * h);
    let exact = |y: f64| {
        if y > a && y < a + H {
            1.5 * u_mean * (1.0 - (2.0 * (y - a) / H - 1.0).powi(2))
        } else {
            0.0
        }
    };
    let station = (4.5 * H / h).round() as isize;
    let err = profile_error(&grid, &st, station, exact, 1.5 * u_mean);
    // Pressure gradient along the centre line between 3 H and 4.5 H.
    let cl = &grid.cells.layout;
    let jc = (ny / 2) as isize;
    let i1 = (3.0 * H / h).round() as isize;
    let dpdx = (st.p[cl.index([station, jc, 0])] - st.p[cl.index([i1, jc, 0])])
        / ((station - i1) as f64 * h);
    let grad_err = (dpdx + 12.0 * MU * u_mean / (H * H)).abs() / (12.0 * MU * u_mean / (H * H));
    let _ = area;
    (h, err, grad_err)
}

#[test]
fn channel_with_inlet_and_outlet_recovers_the_developed_profile_at_second_order() {
    for (label, theta) in [
        ("walls on the grid", None),
        ("cut-cell walls, theta = 0.3", Some(0.3)),
    ] {
        let runs: Vec<(f64, f64, f64)> = [8, 16, 32].iter().map(|&n| channel(n, theta)).collect();
        let hs: Vec<f64> = runs.iter().map(|r| r.0).collect();
        let es: Vec<f64> = runs.iter().map(|r| r.1).collect();
        let gs: Vec<f64> = runs.iter().map(|r| r.2).collect();
        let p = observed_order(&hs, &es);
        let pg = observed_order(&hs, &gs);
        println!(
            "channel, {label}: profile errors [{}] (order {p:.2}), dp/dx errors [{}] (order {pg:.2})",
            sci(&es),
            sci(&gs)
        );
        assert!(p > 1.8, "{label}: profile order {p}");
        assert!(
            es[2] < 5e-3 && gs[2] < 5e-3,
            "{label}: finest-grid errors {} {}",
            es[2],
            gs[2]
        );
    }
}

/// The transient scheme's explicit rate and the steady solver's assembled residual are the
/// same discrete operator: at an arbitrary state they agree to round-off.
#[test]
fn transient_rate_and_steady_residual_are_the_same_operator() {
    let spec = GridSpec {
        origin_m: Point3::origin(),
        length_m: [1e-3, 0.4e-3, 0.1e-3],
        cells: [20, 8, 4],
        sides: [
            [Side::Inlet([0.01, 0.001, 0.0]), Side::Outlet(0.0)],
            [Side::Wall; 2],
            [Side::Periodic; 2],
        ],
        solids: vec![
            Solid::Cylinder {
                center_m: Point2::new(0.5e-3, 0.21e-3),
                radius_m: 0.11e-3,
            },
            Solid::Box {
                min_m: Point3::new(0.8e-3, -1.0, 0.03e-3),
                max_m: Point3::new(0.9e-3, 0.1e-3, 0.07e-3),
            },
        ],
        treatment: WallTreatment::CutCell,
    };
    let grid = FluidGrid::build(&spec).unwrap();
    let params = params(123.0);
    let mut st = FlowState::at_rest(&grid);
    // A smooth but arbitrary state.
    for c in 0..3 {
        let f = &grid.faces[c];
        for p in 0..f.layout.len {
            if f.kind[p] == NodeKind::Active {
                let x = grid.face_position(c, f.layout.coords(p));
                st.u[c][p] = 0.01
                    * ((x[0] * 3e3 + c as f64).sin() + (x[1] * 7e3).cos() * (x[2] * 5e4).sin());
            }
        }
    }
    grid.cells.layout.for_each_real(|r| {
        let x = grid.cell_center(r);
        st.p[grid.cells.layout.index(r)] = 5.0 * (x[0] * 2e3).cos() + x[1] * 1e3;
    });
    st.fill_ghosts(&grid);
    let mut transient = TransientSolver::new(&grid, &st, params).unwrap();
    let rate = transient.predictor_rate(&grid, &mut st);
    let resid = momentum_residual(&grid, &params, &st);
    let scale = rate.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    for c in 0..3 {
        for (p, (a, b)) in rate[c].iter().zip(&resid[c]).enumerate() {
            assert!(
                (a - b).abs() <= 1e-7 * scale,
                "component {c} node {p}: transient {a} vs steady {b}"
            );
        }
    }
}

/// From rest, the transient scheme relaxes to the steady solution (Poiseuille between grid
/// walls, t = 5 H^2 / nu), and the projection keeps the velocity divergence-free to round-off.
#[test]
fn transient_from_rest_relaxes_to_the_steady_flow() {
    let n = 8;
    let h = H / n as f64;
    let spec = GridSpec {
        origin_m: Point3::origin(),
        length_m: [4.0 * h, H, h],
        cells: [4, n, 1],
        sides: [[Side::Periodic; 2], [Side::Wall; 2], [Side::Periodic; 2]],
        solids: vec![],
        treatment: WallTreatment::CutCell,
    };
    let params = params(-G);
    let (grid, steady_state) = steady(&spec, &params);
    let mut st = FlowState::at_rest(&grid);
    let mut transient = TransientSolver::new(&grid, &st, params).unwrap();
    let t_end = 5.0 * H * H / params.nu();
    let dt = 1e-4;
    let steps = (t_end / dt).round() as usize;
    let mut substeps = 0;
    for _ in 0..steps {
        substeps = transient.advance(&grid, &mut st, dt).unwrap().substeps;
    }
    assert!(
        substeps > 1,
        "dt = 1e-4 s exceeds the viscous limit here and must be sub-cycled"
    );
    let umax = G * H * H / (8.0 * MU);
    let f = &grid.faces[0];
    let diff = (0..f.layout.len)
        .filter(|&p| f.kind[p] == NodeKind::Active)
        .map(|p| (st.u[0][p] - steady_state.u[0][p]).abs())
        .fold(0.0f64, f64::max);
    // The slowest mode decays as exp(-pi^2 nu t / H^2) = exp(-49).
    assert!(diff < 1e-9 * umax, "{diff}");
    assert!(transient.relative_divergence(&grid, &st) < 1e-12);
}
