//! Two-way coupling inside the fluid engine: what the particles report taking from the fluid
//! is what the fluid loses, checked against the fluid's own momentum integral.

use cfddem_scene::{FluidMode, PeriodicWeight, WallTreatment};
use coupling_protocol::drag::DragLaw;
use coupling_protocol::ParticleState;
use fluid_solver::coupling::{MappingParams, ParticleMapper};
use fluid_solver::flow::FlowParams;
use fluid_solver::fv::FiniteVolumeFlow;
use fluid_solver::grid::{FluidGrid, GridSpec, NodeKind, Side};
use nalgebra::{Point3, Vector3};

/// rho sum over the active faces of u h^3, N s, per component.
fn fluid_momentum(flow: &FiniteVolumeFlow) -> [f64; 3] {
    let g = &flow.grid;
    let v = g.h[0] * g.h[1] * g.h[2];
    core::array::from_fn(|c| {
        let f = &g.faces[c];
        let mut sum = 0.0;
        f.layout.for_each_real(|r| {
            let p = f.layout.index(r);
            if f.kind[p] == NodeKind::Active {
                sum += flow.state.u[c][p];
            }
        });
        flow.params.density * sum * v
    })
}

/// A fully periodic box of water at rest, 8 x 6 x 4 cells of 20 um, no wall and no inlet (no
/// external force on the fluid), two-way coupled with a 40 um kernel and the weight balance
/// `weight` along `axes`.
fn periodic_box(axes: [bool; 3], weight: PeriodicWeight) -> FiniteVolumeFlow {
    let h = 20e-6;
    let grid = FluidGrid::build(&GridSpec {
        origin_m: Point3::origin(),
        length_m: [8.0 * h, 6.0 * h, 4.0 * h],
        cells: [8, 6, 4],
        sides: [[Side::Periodic; 2]; 3],
        solids: Vec::new(),
        treatment: WallTreatment::CutCell,
    })
    .unwrap();
    let params = FlowParams {
        density: 998.2,
        viscosity: 1e-3,
        driving_gradient: Vector3::zeros(),
        max_cfl: 0.5,
        max_viscous_number: 0.4,
        pressure_solver: Default::default(),
        fluid_fraction_lag_steps: 0,
    };
    let mut flow =
        FiniteVolumeFlow::new(grid, params, FluidMode::Transient, DragLaw::Stokes).unwrap();
    flow.mapper = Some(ParticleMapper::new(
        &flow.grid,
        MappingParams {
            half_width_m: 40e-6,
            half_width_diameters: None,
            min_fluid_fraction: 0.05,
            fluid_fraction_tolerance: 0.0,
            volume_lead_s: 0.0,
            periodic_weight_axes: axes,
            periodic_weight: weight,
        },
    ));
    flow
}

/// A fully periodic box of water at rest (no wall, no inlet: no external force on the fluid),
/// with point-like particles (radius 1 nm, so the fluid fraction stays 1 - 1e-14) that report
/// a momentum from the fluid every step. Conservation law: the fluid's momentum after each step
/// is minus the sum of everything the particles reported, to round-off (the velocities stay
/// ~1e-10 m/s: advection, quadratic in u and not conservative in this form, is ~1e-12 of it).
#[test]
fn the_fluid_loses_exactly_the_momentum_the_particles_report() {
    let mut flow = periodic_box([false; 3], PeriodicWeight::None);
    let dt = 1e-5;
    let mut reported = [0.0; 3];
    let mut largest_error: f64 = 0.0;
    for n in 0..50 {
        // Three particles, one across the periodic corner, with impulses of both signs.
        let t = n as f64;
        let particles = [
            ([10e-6, 10e-6, 5e-6], [1e-21, -2e-21, 3e-21]),
            (
                [155e-6, 118e-6, 79e-6],
                [-0.5e-21, 1e-21 * (t / 50.0), 2e-21],
            ),
            ([80e-6 + 0.3e-6 * t, 60e-6, 40e-6], [2e-21, 0.0, -1e-21]),
        ]
        .map(|(x, j)| ParticleState {
            id: 0,
            position_m: x,
            velocity_m_s: [0.0; 3],
            radius_m: 1e-9,
            momentum_from_fluid_n_s: j,
        });
        let m = flow.map_particles(&particles, dt).unwrap().unwrap();
        assert!(m.momentum_imbalance() < 1e-14, "{m:?}");
        for p in &particles {
            for k in 0..3 {
                reported[k] += p.momentum_from_fluid_n_s[k];
            }
        }
        flow.step(dt).unwrap();
        let fluid = fluid_momentum(&flow);
        for k in 0..3 {
            largest_error = largest_error.max((fluid[k] + reported[k]).abs() / reported[k].abs());
        }
    }
    println!("fluid momentum against the particles' reports: relative error {largest_error:e}");
    assert!(largest_error < 1e-10, "relative error {largest_error:e}");
}

/// The same periodic box with the balancing pressure gradient of `coupling.periodic_weight`
/// along z, per column and over the whole domain: the fluid still loses exactly what the
/// particles report along x and y, and along z the gradient gives it back every step, so its z
/// momentum stays at round-off of what the particles took (it would be minus their sum without
/// the balance, as above). Per column, the z sources of every column add up to zero.
#[test]
fn a_balanced_periodic_axis_gives_the_fluid_back_what_the_particles_take() {
    for weight in [PeriodicWeight::Column, PeriodicWeight::MeanPressureGradient] {
        balanced_box(weight);
    }
}

/// Particles whose momenta along the balanced axis cancel within a column (one above the
/// other, equal and opposite to 1e-9): the balance is 1e-9 of each particle's share and the net
/// sums terms a billion times larger than it. The imbalance is measured against those terms, so
/// it stays at round-off (it was |net| / |balance|, round-off over round-off, up to 9e-5 on a
/// pack symmetric about the slab's mid-plane, which stopped the run).
#[test]
fn momenta_that_cancel_in_a_column_keep_the_periodic_balance_at_round_off() {
    for weight in [PeriodicWeight::Column, PeriodicWeight::MeanPressureGradient] {
        let mut flow = periodic_box([false, false, true], weight);
        let particles = [
            ([70e-6, 50e-6, 20e-6], 3e-21),
            ([70e-6, 50e-6, 60e-6], -3e-21 * (1.0 - 1e-9)),
            ([130e-6, 90e-6, 35e-6], 1e-21),
            ([130e-6, 90e-6, 75e-6], -1e-21 * (1.0 + 1e-9)),
        ]
        .map(|(x, jz)| ParticleState {
            id: 0,
            position_m: x,
            velocity_m_s: [0.0; 3],
            radius_m: 1e-9,
            momentum_from_fluid_n_s: [0.0, 0.0, jz],
        });
        for _ in 0..5 {
            let m = flow.map_particles(&particles, 1e-5).unwrap().unwrap();
            assert!(m.periodic_balance_n_s[2].abs() < 1e-8 * 3e-21, "{m:?}");
            assert!(m.periodic_imbalance() < 1e-12, "{weight:?}: {m:?}");
            flow.step(1e-5).unwrap();
        }
    }
}

fn balanced_box(weight: PeriodicWeight) {
    let mut flow = periodic_box([false, false, true], weight);
    let dt = 1e-5;
    let mut reported = [0.0; 3];
    for n in 0..50 {
        // Settling particles: drag up (+z) on them, so the fluid is pushed down; some sideways.
        let t = n as f64;
        let particles = [
            ([10e-6, 10e-6, 5e-6], [1e-21, -2e-21, 3e-21]),
            (
                [155e-6, 118e-6, 79e-6],
                [-0.5e-21, 1e-21 * (t / 50.0), 2e-21],
            ),
            ([80e-6 + 0.3e-6 * t, 60e-6, 40e-6], [2e-21, 0.0, 4e-21]),
        ]
        .map(|(x, j)| ParticleState {
            id: 0,
            position_m: x,
            velocity_m_s: [0.0; 3],
            radius_m: 1e-9,
            momentum_from_fluid_n_s: j,
        });
        let m = flow.map_particles(&particles, dt).unwrap().unwrap();
        assert!(m.momentum_imbalance() < 1e-14, "{m:?}");
        assert!(m.periodic_imbalance() < 1e-12, "{m:?}");
        assert_eq!(m.periodic_balance_n_s[0..2], [0.0, 0.0]);
        for p in &particles {
            for k in 0..3 {
                reported[k] += p.momentum_from_fluid_n_s[k];
            }
        }
        // What the gradient gave back is what the particles took along z.
        let jz: f64 = particles.iter().map(|p| p.momentum_from_fluid_n_s[2]).sum();
        assert!((m.periodic_balance_n_s[2] - jz).abs() < 1e-12 * jz);
        if weight == PeriodicWeight::Column {
            let f = &flow.grid.faces[2];
            let mut columns = std::collections::BTreeMap::<[isize; 2], (f64, f64)>::new();
            f.layout.for_each_real(|r| {
                let v = flow.state.source[2][f.layout.index(r)];
                let c = columns.entry([r[0], r[1]]).or_default();
                c.0 += v;
                c.1 = c.1.max(v.abs());
            });
            for (key, (sum, largest)) in columns {
                assert!(
                    sum.abs() <= 1e-12 * largest,
                    "column {key:?}: {sum:e} of {largest:e}"
                );
            }
        }
        flow.step(dt).unwrap();
    }
    let fluid = fluid_momentum(&flow);
    for k in 0..2 {
        assert!(
            (fluid[k] + reported[k]).abs() < 1e-10 * reported[k].abs(),
            "axis {k}: {fluid:?} vs {reported:?}"
        );
    }
    assert!(
        fluid[2].abs() < 1e-10 * reported[2],
        "z momentum {:e} against {:e} taken",
        fluid[2],
        reported[2]
    );
}
