//! The coupled run loop of the fluid engine (time master). The flow model comes from the
//! scene's `fluid.solver`: the prescribed field, or the finite-volume solver.

use crate::checkpoint::FluidCheckpoint;
use crate::cost::FluidCost;
use crate::coupling::MappingReport;
use crate::flow::PhaseTimes;
use crate::fv::{AlongGravity, FiniteVolumeFlow, FlowBalance, FvError};
use crate::memory::{self, GridEstimate, GridTooLarge};
use crate::output::{flux_csv_row, VtkSeries, FLUX_CSV_HEADER};
use crate::prescribed::PrescribedFlowField;
use cfddem_scene::{CouplingScheme, FluidSolverKind, Scene, SceneError};
use coupling_protocol::{CouplingError, FluidEndpoint, FluidSample, ParticleState, Role};
use engine_kit::checkpoint::{self as ckpt, CheckpointError};
use engine_kit::cli::EngineArgs;
use engine_kit::drive::{drive_open, open, CoupledEngine, Engine};
use engine_kit::output::{lock_folder, OutputError};
use engine_kit::timing::EngineCost;
use nalgebra::Vector3;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

pub const ENGINE_NAME: &str = "fluid-solver";

#[derive(Debug, thiserror::Error)]
pub enum FluidError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    GridTooLarge(#[from] GridTooLarge),
    #[error(transparent)]
    Coupling(#[from] CouplingError),
    #[error(transparent)]
    FiniteVolume(#[from] FvError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("momentum balance broken at coupling step {step}: the particles received {given:?} N s from the fluid, the fluid gave up {taken:?} N s (relative imbalance {imbalance:e} > 1e-10); check coupling.mapping_half_width_m and that every particle lies in the fluid")]
    MomentumBalance {
        step: u64,
        given: [f64; 3],
        taken: [f64; 3],
        imbalance: f64,
    },
    #[error("periodic weight balance broken at coupling step {step}: along the balanced axes the mean pressure gradient gave the fluid {balance:?} N s, and with the particles' momentum the fluid still received a net {net:?} N s (relative {imbalance:e} > 1e-10); check coupling.periodic_weight")]
    PeriodicBalance {
        step: u64,
        balance: [f64; 3],
        net: [f64; 3],
        imbalance: f64,
    },
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("{path}: the scene has no [fluid] section: it is a dry scene, which the DEM engine runs alone (scripts/run-case starts no fluid engine for it)")]
    Dry { path: String },
}

/// The flow model of a run, chosen once from the scene.
enum FlowModel {
    Prescribed(PrescribedFlowField),
    FiniteVolume(Box<FiniteVolumeFlow>),
}

/// Sends the samples of the current flow at `particles` as the message of coupling step `step`
/// (stamped t = step dt_s), answering their message.
fn send_samples(
    endpoint: &mut FluidEndpoint,
    model: &mut FlowModel,
    particles: &[ParticleState],
    step: u64,
    dt_s: f64,
) -> Result<(), CouplingError> {
    let time_s = step as f64 * dt_s;
    match model {
        FlowModel::Prescribed(f) => {
            endpoint.send(time_s, particles.len(), |i| f.sample(&particles[i]))
        }
        FlowModel::FiniteVolume(f) => {
            f.begin_samples();
            endpoint.send(time_s, particles.len(), |i| {
                f.sample_for_interval(&particles[i], dt_s)
            })
        }
    }
}

/// Largest relative difference between the momentum the particles received from the fluid
/// and the momentum the fluid gives up for it, per step, before the run stops.
pub const MAX_MOMENTUM_IMBALANCE: f64 = 1e-10;

/// One row of `fluid_timeseries.csv`: the momentum balance of a coupling step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MomentumBalance {
    /// Momentum the particles report from the fluid over the last interval, N s.
    pub to_particles: [f64; 3],
    /// Momentum the fluid gives up for it (two-way), N s; 0 in one-way coupling.
    pub from_fluid: [f64; 3],
    /// Relative imbalance (two-way), else 0.
    pub imbalance: f64,
    pub mapping: Option<MappingReport>,
}

impl MomentumBalance {
    pub const CSV_HEADER: &'static str = "time_s,particles,momentum_to_particles_x_n_s,momentum_to_particles_y_n_s,momentum_to_particles_z_n_s,momentum_from_fluid_x_n_s,momentum_from_fluid_y_n_s,momentum_from_fluid_z_n_s,momentum_imbalance,particle_volume_m3,mapped_volume_m3,clamped_cells,fluid_fraction_updated,periodic_balance_x_n_s,periodic_balance_y_n_s,periodic_balance_z_n_s,periodic_imbalance";

    fn csv_row(&self, time_s: f64, particles: usize) -> String {
        let m = self.mapping.unwrap_or_default();
        let (j, f) = (self.to_particles, self.from_fluid);
        format!(
            "{time_s:e},{particles},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{},{:e},{:e},{:e},{:e}",
            j[0],
            j[1],
            j[2],
            f[0],
            f[1],
            f[2],
            self.imbalance,
            m.particle_volume_m3,
            m.mapped_volume_m3,
            m.clamped_cells,
            u8::from(m.fluid_fraction_updated),
            m.periodic_balance_n_s[0],
            m.periodic_balance_n_s[1],
            m.periodic_balance_n_s[2],
            m.periodic_imbalance()
        )
    }
}

fn momentum_balance(
    particles: &[ParticleState],
    mapping: Option<&MappingReport>,
) -> MomentumBalance {
    match mapping {
        Some(m) => MomentumBalance {
            to_particles: m.momentum_to_particles_n_s,
            from_fluid: m.momentum_from_fluid_n_s,
            imbalance: m.momentum_imbalance(),
            mapping: Some(*m),
        },
        None => {
            let j: Vector3<f64> = particles
                .iter()
                .map(|p| Vector3::from(p.momentum_from_fluid_n_s))
                .sum();
            MomentumBalance {
                to_particles: j.into(),
                ..Default::default()
            }
        }
    }
}

/// Runs the fluid side of a coupled run to the end time.
pub fn run(args: &EngineArgs) -> Result<(), FluidError> {
    let scene = args.load_scene()?;
    let Some(fluid) = &scene.fluid else {
        return Err(FluidError::Dry {
            path: args.case.display().to_string(),
        });
    };
    let grid = GridEstimate::of(&scene).filter(|_| fluid.solver == FluidSolverKind::FiniteVolume);
    if let Some(grid) = &grid {
        grid.check_fits(&scene, memory::available_bytes())?;
    }
    // Held to the end of the run: a second fluid engine on this folder is refused.
    let _lock = lock_folder(&args.out, "fluid")?;
    // --resume: the state of step `start`, and where the outputs stood then.
    let (start, resumed) = match &args.resume {
        Some(path) => {
            let (step, state): (u64, FluidCheckpoint) = ckpt::load(path, &scene, Role::Fluid)?;
            (step, Some(state))
        }
        None => (0, None),
    };
    // Opened before the set-up, which may take minutes on a large grid: meanwhile the DEM sees
    // this engine running, and if its handshake wait (coupling.connect_timeout_s) ends first it
    // says the fluid is still setting up, not that it is missing.
    let link = open::<FluidEngine>(args, &scene)?;
    match set_up(args, &scene, grid, start, resumed) {
        Ok(mut engine) => drive_open(&mut engine, link, args, &scene, start),
        Err(e) => {
            link.abort(&format!("{ENGINE_NAME}: {e}"));
            Err(e)
        }
    }
}

/// The outputs and the flow model of a run from step `start` (`resumed`: its checkpoint).
fn set_up(
    args: &EngineArgs,
    scene: &Scene,
    grid: Option<GridEstimate>,
    start: u64,
    mut resumed: Option<FluidCheckpoint>,
) -> Result<FluidEngine, FluidError> {
    let out_err = OutputError::at(&args.out);
    let reopen = |name: &str, len: u64| {
        let path = args.out.join(name);
        ckpt::reopen_at(&path, len).map_err(OutputError::at(&path))
    };
    let path = args.out.join("fluid_timeseries.csv");
    let csv = match &resumed {
        Some(r) => std::io::BufWriter::new(reopen("fluid_timeseries.csv", r.timeseries_len)?),
        None => {
            let mut csv = std::io::BufWriter::new(std::fs::File::create(&path).map_err(out_err)?);
            writeln!(csv, "{}", MomentumBalance::CSV_HEADER).map_err(out_err)?;
            csv
        }
    };

    // Built before the handshake: a steady start may take seconds, and the peer waits for it
    // (coupling.connect_timeout_s).
    let fluid = (scene.fluid.as_ref()).expect("refused at the start of run");
    let mut model = match fluid.solver {
        FluidSolverKind::PrescribedFlow => {
            FlowModel::Prescribed(PrescribedFlowField::from_scene(scene))
        }
        FluidSolverKind::FiniteVolume => {
            if let Some(grid) = grid {
                tracing::info!(
                    "setting up the grid: {} cells, estimated {:.2} GiB",
                    grid.cells,
                    grid.gib()
                );
            }
            // A resumed run takes its flow from the checkpoint: the steady initial flow would
            // be solved (1.3 s on the paper's grid) only to be replaced.
            FlowModel::FiniteVolume(Box::new(match resumed {
                Some(_) => FiniteVolumeFlow::unsolved_from_scene(scene)?,
                None => FiniteVolumeFlow::from_scene(scene)?,
            }))
        }
    };
    let fv_every = scene.fluid_snapshot_every_steps();
    let mut last_substeps = 1;
    if let Some(r) = resumed.as_mut() {
        last_substeps = r.last_substeps;
        if let (FlowModel::FiniteVolume(flow), Some(state)) = (&mut model, r.flow.take()) {
            flow.restore(state)?;
        }
    }
    let fv_out = match &mut model {
        FlowModel::FiniteVolume(_) if resumed.is_some() => {
            let r = resumed.as_ref().expect("resumed");
            let mut series = VtkSeries::new(&args.out.join("fluid"), "fluid").map_err(out_err)?;
            series.resume(r.vtk_entries.clone());
            let flux = reopen("fluid_flux.csv", r.flux_len.unwrap_or(0))?;
            Some((series, std::io::BufWriter::new(flux)))
        }
        FlowModel::FiniteVolume(flow) => {
            let mut series = VtkSeries::new(&args.out.join("fluid"), "fluid").map_err(out_err)?;
            series
                .write(0, 0.0, &flow.grid, &flow.state, &flow.params)
                .map_err(out_err)?;
            let mut flux = std::io::BufWriter::new(
                std::fs::File::create(args.out.join("fluid_flux.csv")).map_err(out_err)?,
            );
            writeln!(flux, "{FLUX_CSV_HEADER}").map_err(out_err)?;
            let div = flow.transient.relative_divergence(&flow.grid, &flow.state);
            writeln!(
                flux,
                "{}",
                flux_csv_row(
                    0,
                    0.0,
                    &Default::default(),
                    &flow.balance(),
                    &flow.along_gravity(),
                    div
                )
            )
            .map_err(out_err)?;
            Some((series, flux))
        }
        FlowModel::Prescribed(_) => None,
    };

    tracing::info!(dt_fluid_s = scene.coupling.dt_fluid_s, solver = ?fluid.solver, "fluid model");
    Ok(FluidEngine {
        model,
        csv,
        fv_out,
        fv_every,
        last_substeps,
        // Grows with the particles received, never to `particles.capacity`: a capacity of
        // 1e10 (880 GB of records) aborted the engine here.
        particles: Vec::new(),
        parallel: scene.coupling.scheme == CouplingScheme::Parallel,
        dt: scene.coupling.dt_fluid_s,
        time_s: start as f64 * scene.coupling.dt_fluid_s,
        out: args.out.clone(),
        cost: FluidCost::default(),
        frozen_diagnostics: None,
    })
}

/// The fluid solver's side of the coupled step loop ([`engine_kit::drive`]).
struct FluidEngine {
    model: FlowModel,
    /// `fluid_timeseries.csv`.
    csv: std::io::BufWriter<std::fs::File>,
    /// The finite-volume outputs: the VTK series and `fluid_flux.csv`.
    fv_out: Option<(VtkSeries, std::io::BufWriter<std::fs::File>)>,
    /// Steps between VTK files (`fluid.finite_volume.vtk_every_steps`), 0 = none.
    fv_every: u64,
    /// Substeps of the last fluid step, to log when sub-cycling changes.
    last_substeps: u32,
    /// The particles of the current step, as received.
    particles: Vec<ParticleState>,
    /// The parallel (Jacobi) scheme: answer before stepping the flow.
    parallel: bool,
    dt: f64,
    /// Simulated time the flow has reached, s.
    time_s: f64,
    /// The output folder, for error messages.
    out: PathBuf,
    /// Phase times and sample count of the cost breakdown.
    cost: FluidCost,
    /// A frozen flow's divergence, balance and velocity along gravity: computed at its first
    /// step and written unchanged after (the field never changes, so neither do they).
    frozen_diagnostics: Option<(f64, FlowBalance, AlongGravity)>,
}

impl FluidEngine {
    /// Writes the momentum balance of step `n` and stops the run if it is broken.
    fn check_balance(&mut self, n: u64, mapping: Option<&MappingReport>) -> Result<(), FluidError> {
        let balance = momentum_balance(&self.particles, mapping);
        writeln!(
            self.csv,
            "{}",
            balance.csv_row(n as f64 * self.dt, self.particles.len())
        )
        .map_err(OutputError::at(&self.out))?;
        if balance.imbalance > MAX_MOMENTUM_IMBALANCE {
            return Err(FluidError::MomentumBalance {
                step: n,
                given: balance.to_particles,
                taken: balance.from_fluid,
                imbalance: balance.imbalance,
            });
        }
        if let Some(m) = balance.mapping {
            if m.periodic_imbalance() > MAX_MOMENTUM_IMBALANCE {
                return Err(FluidError::PeriodicBalance {
                    step: n,
                    balance: m.periodic_balance_n_s,
                    net: m.periodic_net_n_s,
                    imbalance: m.periodic_imbalance(),
                });
            }
        }
        Ok(())
    }

    fn receive(&mut self, link: &mut FluidEndpoint) -> Result<(), FluidError> {
        let particles = &mut self.particles;
        link.receive(|_, records| {
            particles.clear();
            particles.extend_from_slice(records);
        })?;
        Ok(())
    }

    /// Maps the particles (a finite-volume flow only) with the impulses taken from them, and
    /// writes and checks the step's momentum balance.
    fn map_and_balance(&mut self, n: u64) -> Result<(), FluidError> {
        let t0 = Instant::now();
        let mapping = match &mut self.model {
            FlowModel::FiniteVolume(flow) => flow.map_taken(&self.particles, self.dt)?,
            FlowModel::Prescribed(_) => None,
        };
        let t1 = Instant::now();
        self.cost.mapping += t1 - t0;
        self.check_balance(n, mapping.as_ref())?;
        self.cost.output += t1.elapsed();
        Ok(())
    }

    fn answer(&mut self, n: u64, link: &mut FluidEndpoint) -> Result<(), FluidError> {
        let (t0, woken) = (Instant::now(), link.notify_time());
        send_samples(link, &mut self.model, &self.particles, n + 1, self.dt)?;
        let waking = link.notify_time() - woken;
        self.cost.sampling += t0.elapsed() - waking;
        self.cost.sending += waking;
        self.cost.samples += self.particles.len() as u64;
        Ok(())
    }

    /// Steps the finite-volume flow over the interval of step `n` and writes its outputs.
    fn step_flow(&mut self, n: u64) -> Result<(), FluidError> {
        let FlowModel::FiniteVolume(flow) = &mut self.model else {
            return Ok(());
        };
        let t0 = Instant::now();
        let report = flow.step(self.dt)?;
        let stepped = t0.elapsed();
        // A frozen flow (no substep) ran none of the solver's phases.
        match report.substeps {
            0 => self.cost.add_step(stepped, &PhaseTimes::default()),
            _ => self.cost.add_step(stepped, &flow.transient.times),
        }
        let t1 = Instant::now();
        if report.substeps != self.last_substeps && report.substeps > 0 {
            tracing::info!(
                step = n,
                substeps = report.substeps,
                cfl = report.cfl,
                viscous_number = report.viscous_number,
                "fluid step sub-cycled for stability"
            );
            self.last_substeps = report.substeps;
        }
        // The frozen flow's diagnostics once: each is a pass over the whole grid.
        let (div, balance, along) = match self.frozen_diagnostics {
            Some(d) => d,
            None => {
                let div = flow.transient.relative_divergence(&flow.grid, &flow.state);
                let d = (div, flow.balance(), flow.along_gravity());
                if flow.mode == cfddem_scene::FluidMode::Steady {
                    self.frozen_diagnostics = Some(d);
                }
                d
            }
        };
        tracing::debug!(
            step = n,
            cfl = report.cfl,
            viscous_number = report.viscous_number,
            divergence = div,
            "fluid step"
        );
        let out_err = OutputError::at(&self.out);
        let (series, flux) = self.fv_out.as_mut().expect("finite-volume output");
        let t = (n + 1) as f64 * self.dt;
        writeln!(
            flux,
            "{}",
            flux_csv_row(n + 1, t, &report, &balance, &along, div)
        )
        .map_err(out_err)?;
        if self.fv_every > 0 && (n + 1).is_multiple_of(self.fv_every) {
            series
                .write(n + 1, t, &flow.grid, &flow.state, &flow.params)
                .map_err(out_err)?;
        }
        self.cost.output += t1.elapsed();
        Ok(())
    }
}

impl Engine for FluidEngine {
    type Error = FluidError;
    type Checkpoint = FluidCheckpoint;
    const NAME: &'static str = ENGINE_NAME;
    const ROLE: Role = Role::Fluid;
    const CHECKPOINTS: bool = true;

    fn checkpoint(&mut self) -> Result<FluidCheckpoint, FluidError> {
        let out_err = OutputError::at(&self.out);
        Ok(FluidCheckpoint {
            timeseries_len: ckpt::sync_mark(&mut self.csv).map_err(out_err)?,
            flux_len: match self.fv_out.as_mut() {
                Some((_, f)) => Some(ckpt::sync_mark(f).map_err(out_err)?),
                None => None,
            },
            vtk_entries: self
                .fv_out
                .as_ref()
                .map_or(Vec::new(), |(s, _)| s.entries().to_vec()),
            last_substeps: self.last_substeps,
            flow: match &self.model {
                FlowModel::FiniteVolume(flow) => Some(flow.checkpoint()),
                FlowModel::Prescribed(_) => None,
            },
        })
    }

    fn status(&self) -> (f64, u64) {
        (self.time_s, self.particles.len() as u64)
    }

    fn cost(&self) -> Option<EngineCost> {
        let flow = match &self.model {
            FlowModel::FiniteVolume(flow) => Some(&flow.counters),
            FlowModel::Prescribed(_) => None,
        };
        Some(self.cost.report(flow))
    }
}

impl CoupledEngine for FluidEngine {
    type Tx = FluidSample;
    type Rx = ParticleState;
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");

    fn exchange(&mut self, _: u64, link: &mut FluidEndpoint) -> Result<(), FluidError> {
        self.receive(link)
    }

    fn advance(&mut self, n: u64, link: &mut FluidEndpoint) -> Result<(), FluidError> {
        // Two-way coupling: the particles' volume, and the momentum they took from the
        // fluid during the interval that just ended, go onto the grid for the next step.
        // The impulses of the samples last sent are taken first: an answer replaces them.
        if let FlowModel::FiniteVolume(flow) = &mut self.model {
            let t0 = Instant::now();
            flow.take_reaction(&self.particles);
            self.cost.mapping += t0.elapsed();
        }
        if self.parallel {
            // Parallel (Jacobi) scheme: answer at once, from the current flow and the fluid
            // fraction of the last mapping, so that the DEM runs its interval while the fluid
            // maps the particles and steps. The mapping is then off the DEM's critical path
            // (docs/BENCHMARKS.md, "Both cores for one case").
            self.answer(n, link)?;
            self.map_and_balance(n)?;
            self.step_flow(n)?;
        } else {
            self.map_and_balance(n)?;
            self.step_flow(n)?;
            self.answer(n, link)?;
        }
        self.time_s = (n + 1) as f64 * self.dt;
        Ok(())
    }

    fn finish(&mut self, link: &mut FluidEndpoint) -> Result<(), FluidError> {
        // The particles of the end time: their balance, and no more flow.
        let steps = link.step();
        self.receive(link)?;
        self.check_balance(steps, None)?;
        if let Some((_, flux)) = self.fv_out.as_mut() {
            flux.flush().map_err(OutputError::at(&self.out))?;
        }
        Ok(self.csv.flush().map_err(OutputError::at(&self.out))?)
    }
}
