//! `fluid.finite_volume.fluid_fraction_lag_steps`: a replaced fluid fraction is used L coupling
//! steps after the mapping replaced it, its pressure matrix factorised meanwhile on a thread of
//! its own. The checks: which fraction a step uses is the unlagged run's of L steps before; the
//! thread gives the bits of the factorisation done in line; a checkpoint taken while a
//! factorisation is under way resumes bit for bit; and the projection stays exact (the lagged
//! fraction is used by the whole step, so the divergence stays at round-off).

use cfddem_scene::{FluidMode, PeriodicWeight, WallTreatment};
use coupling_protocol::drag::DragLaw;
use coupling_protocol::ParticleState;
use fluid_solver::coupling::{MappingParams, ParticleMapper};
use fluid_solver::flow::FlowParams;
use fluid_solver::fv::FiniteVolumeFlow;
use fluid_solver::grid::{FluidGrid, GridSpec, Side};
use nalgebra::{Point3, Vector3};

const H: f64 = 20e-6;
const DT: f64 = 1e-5;

/// A channel of 120 x 30 x 3 cells of 20 um (10 800 pressure unknowns: the factor is computed
/// supernodally, as on the paper's grid), inlet at x = 0 at 2 mm/s, outlet at the far end,
/// periodic in y and z, two-way coupled with the paper's kernel (2 d) and `tolerance`.
fn channel(lag: u32, tolerance: f64) -> FiniteVolumeFlow {
    let n = [120, 30, 3];
    let grid = FluidGrid::build(&GridSpec {
        origin_m: Point3::origin(),
        length_m: n.map(|k| k as f64 * H),
        cells: n,
        sides: [
            [Side::Inlet([2e-3, 0.0, 0.0]), Side::Outlet(0.0)],
            [Side::Periodic; 2],
            [Side::Periodic; 2],
        ],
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
        fluid_fraction_lag_steps: lag,
    };
    let mut flow =
        FiniteVolumeFlow::new(grid, params, FluidMode::Transient, DragLaw::Stokes).unwrap();
    flow.mapper = Some(ParticleMapper::new(
        &flow.grid,
        MappingParams {
            half_width_m: 40e-6,
            half_width_diameters: Some(2.0),
            min_fluid_fraction: 0.05,
            fluid_fraction_tolerance: tolerance,
            // As the scene sets it (fv.rs): mapped as far ahead as it will be used late.
            volume_lead_s: f64::from(lag) * DT,
            periodic_weight_axes: [false; 3],
            periodic_weight: PeriodicWeight::None,
        },
    ));
    flow
}

/// Six 20 um particles on scripted paths at constant velocity (0.05 m/s along x, some 0.02 m/s
/// across y), each taking a little momentum from the fluid: the fluid fractions they leave are
/// the same in every run, and a position predicted from the velocity is where the particle
/// will be.
fn particles(step: u32) -> Vec<ParticleState> {
    let t = step as f64;
    (0..6)
        .map(|i| {
            let i_f = i as f64;
            ParticleState {
                id: i,
                position_m: [
                    200e-6 + 300e-6 * i_f + 0.5e-6 * t,
                    100e-6 + 70e-6 * i_f + 0.2e-6 * t * (i % 2) as f64,
                    30e-6,
                ],
                velocity_m_s: [0.05, 0.02 * (i % 2) as f64, 0.0],
                radius_m: 10e-6,
                momentum_from_fluid_n_s: [1e-15, -2e-16 * i_f, 0.0],
            }
        })
        .collect()
}

/// One coupling step of the engine's order: map, then step.
fn step(flow: &mut FiniteVolumeFlow, n: u32) -> bool {
    let m = flow.map_particles(&particles(n), DT).unwrap().unwrap();
    flow.step(DT).unwrap();
    m.fluid_fraction_updated
}

fn bits(flow: &FiniteVolumeFlow) -> Vec<u64> {
    let s = &flow.state;
    (s.u.iter().flatten().chain(&s.p))
        .map(|v| v.to_bits())
        .collect()
}

/// Largest relative difference between two sets of face weights.
fn largest_difference(a: &[Vec<f64>; 3], b: &[Vec<f64>; 3]) -> f64 {
    (a.iter().flatten().zip(b.iter().flatten()))
        .map(|(x, y)| (x - y).abs() / x.abs().max(y.abs()).max(f64::MIN_POSITIVE))
        .fold(0.0, f64::max)
}

#[test]
fn a_lagged_fraction_mapped_ahead_is_where_the_particles_are_when_it_is_used() {
    const LAG: u32 = 3;
    // The reference replaces the fraction at every step (tolerance 0): its weights of step n
    // are those of the particles' positions of step n. The lagged run (tolerance 1e-2: a
    // replacement every 7 to 9 steps here, more than the lag apart) maps each particle LAG
    // steps ahead and uses the fraction LAG steps late: from each adoption on it must use the
    // reference's weights of the adoption's step, to round-off in the positions, until the
    // next.
    let (mut every, mut late) = (channel(0, 0.0), channel(LAG, 1e-2));
    let mut adopted = Vec::new();
    let mut in_use = None;
    let mut worst: f64 = 0.0;
    for n in 0..60 {
        step(&mut every, n);
        let before = late.counters.refactorisations;
        step(&mut late, n);
        if late.counters.refactorisations > before {
            adopted.push(n);
            in_use = Some(every.transient.flux_weight().clone());
        }
        if let Some(reference) = &in_use {
            let d = largest_difference(reference, late.transient.flux_weight());
            assert!(
                d < 1e-9,
                "step {n}: {d:e} from the fraction of the adoption's step"
            );
            worst = worst.max(d);
        }
        let divergence = late.transient.relative_divergence(&late.grid, &late.state);
        assert!(
            divergence < 1e-12,
            "step {n}: relative divergence {divergence:e}"
        );
    }
    println!("adopted at {adopted:?}; largest relative difference of the weights {worst:e}");
    assert_eq!(
        adopted.first(),
        Some(&LAG),
        "the first mapping is adopted LAG steps late"
    );
    assert!(adopted.len() >= 5, "adopted at {adopted:?}");
    assert!(
        adopted.windows(2).all(|w| w[1] - w[0] > LAG),
        "replacements closer than the lag: {adopted:?}"
    );
}

/// Without the lead, the fraction is the one of LAG steps before, exactly: what the lead
/// corrects. The unlagged run's weights of step n - LAG are the lagged run's at step n.
#[test]
fn a_lagged_fraction_mapped_where_the_particles_are_is_used_lag_steps_late() {
    const LAG: u32 = 3;
    let (mut now, mut late) = (channel(0, 1e-2), channel(LAG, 1e-2));
    if let Some(m) = late.mapper.as_mut() {
        let mut p = *m.params();
        p.volume_lead_s = 0.0;
        *m = ParticleMapper::new(&late.grid, p);
    }
    let mut history = Vec::new();
    for n in 0..60 {
        step(&mut now, n);
        step(&mut late, n);
        history.push(now.transient.flux_weight().clone());
        if n >= LAG {
            assert!(
                *late.transient.flux_weight() == history[(n - LAG) as usize],
                "step {n}: not the unlagged run's fraction of step {}",
                n - LAG
            );
        }
    }
}

#[test]
fn the_factorisation_thread_gives_the_bits_of_the_factorisation_in_line() {
    // Every step replaces the fraction, so every adoption finds the next replacement waiting;
    // a lag of 1, the shortest, waits for the thread at every adoption.
    for lag in [1, 2] {
        let (mut threaded, mut inline) = (channel(lag, 0.0), channel(lag, 0.0));
        inline.transient.background_factorization = false;
        for n in 0..40 {
            step(&mut threaded, n);
            step(&mut inline, n);
            assert!(
                bits(&threaded) == bits(&inline),
                "lag {lag}, step {n}: the runs differ"
            );
        }
        // One adoption every `lag` steps, the first after the first `lag`.
        assert!(threaded.counters.refactorisations >= 40 / u64::from(lag) - 1);
    }
}

#[test]
fn a_checkpoint_taken_while_a_factorisation_runs_resumes_bit_for_bit() {
    let mut whole = channel(4, 0.0);
    let mut first = channel(4, 0.0);
    for n in 0..10 {
        step(&mut whole, n);
        step(&mut first, n);
    }
    assert!(first.transient.pressure.deferred_weights().is_some());
    let saved = first.checkpoint();
    drop(first);
    let mut resumed = channel(4, 0.0);
    resumed.restore(saved).unwrap();
    for n in 10..30 {
        step(&mut whole, n);
        step(&mut resumed, n);
        assert!(
            bits(&whole) == bits(&resumed),
            "step {n}: the resumed run differs"
        );
    }
}
