//! The coupled run loop: the same step sequence as `dem-solver` (PROTOCOL.md 6.2), with
//! LIGGGHTS advancing the particles `coupling.substeps` steps per interval under the drag
//! received for that interval.

use crate::coulomb::CoulombOnLiggghts;
use crate::ffi::{self, Liggghts};
use crate::input::{self, SceneRefusal, FLUID_COLUMNS, FLUID_FORCE_FIX};
use crate::insertion::{leaves, Insertion, GONE_GROUP};
use crate::mpi::World;
use crate::output::DemOutput;
use crate::state::ParticleArrays;
use cfddem_scene::{DragUpdate, SceneError};
use coupling_protocol::{CouplingError, DemEndpoint, FluidSample, ParticleState, Role};
use engine_kit::cli::EngineArgs;
use engine_kit::drive::{drive, CoupledEngine, Engine};
use engine_kit::output::{lock_folder, OutputError};
use engine_kit::timing::{EngineCost, Phase};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub const ENGINE_NAME: &str = "liggghts-engine";
/// The data file of the scene's initial particles, in the run's folder
/// (`input::LiggghtsInput::atoms`).
pub const ATOMS_FILE: &str = "liggghts-atoms.data";

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Refused(#[from] SceneRefusal),
    #[error(transparent)]
    Coupling(#[from] CouplingError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("fluid message of step {step} has {found} samples for {expected} particles, or ids out of order")]
    FluidMismatch {
        step: u64,
        expected: usize,
        found: usize,
    },
    #[error("{lost} particle(s) left the domain through a non-periodic side by t = {time_s:e} s (first: id {first}); check the walls, or reduce coupling.dt_dem_s")]
    LeftDomain {
        lost: usize,
        first: u64,
        time_s: f64,
    },
    #[error("particle {id} at {position:?} m lies outside the [domain] box, where LIGGGHTS creates no atom")]
    OutsideBox { id: u64, position: [f64; 3] },
    #[error("particle {id} has a non-finite {what} at t = {time_s:e} s; reduce coupling.dt_dem_s or check the fluid forces")]
    NonFinite {
        id: u64,
        what: &'static str,
        time_s: f64,
    },
    #[error("LIGGGHTS: {0}")]
    Liggghts(String),
    /// Never made: liggghts-engine writes no checkpoints (the step loop's error type must hold one).
    #[error(transparent)]
    Checkpoint(#[from] engine_kit::checkpoint::CheckpointError),
    #[error("--resume {0}: liggghts-engine writes no checkpoints and cannot resume a run; start it again without --resume")]
    CannotResume(String),
}

/// Runs the DEM side of a coupled run to the end time, with LIGGGHTS doing the particle physics
/// on every rank of `world` (this is rank 0: it leads the others, [`crate::mpi`]).
pub fn run(args: &EngineArgs, world: World) -> Result<(), EngineError> {
    if let Some(from) = &args.resume {
        return Err(EngineError::CannotResume(from.display().to_string()));
    }
    let scene = args.load_scene()?;
    // Held to the end of the run: a second DEM engine on this folder is refused.
    let _lock = lock_folder(&args.out, "dem")?;
    // Refuse what LIGGGHTS cannot do before anything starts, naming the key.
    let lig_input = input::build_on(&scene, &args.case, world.size, &args.out.join(ATOMS_FILE))?;
    let coulomb = CoulombOnLiggghts::from_scene(&scene, &args.case)?;
    let out_err = OutputError::at(&args.out);
    let output = DemOutput::create(&args.out).map_err(out_err)?;
    let log = args.out.join("log.liggghts");
    ffi::install_exit_report(&log);
    let mut lmp = Liggghts::open(&log, world).map_err(EngineError::Liggghts)?;
    lig_input.write_atoms().map_err(out_err)?;
    for c in &lig_input.commands {
        lmp.command(c);
    }
    // Full set-up once (neighbour lists, forces at t = 0), before the handshake, so that a
    // LIGGGHTS failure comes before the peer waits; every interval then runs `pre no`. A
    // scene that starts empty and inserts is set up by the first run after the first
    // insertion (LIGGGHTS' granular models need an atom to set up).
    let n_particles = scene.particles.positions_m.len();
    let insertion = Insertion::from_scene(&scene);
    let deferred = n_particles == 0 && insertion.is_some();
    if !deferred {
        lmp.command("run 0 post no");
    }
    if let Err(EngineError::LeftDomain { first, .. }) = check_all_present(&lmp, n_particles, 0.0) {
        return Err(EngineError::OutsideBox {
            id: first,
            position: scene.particles.positions_m[first as usize],
        });
    }
    let mut p = ParticleArrays::default();
    p.read(&lmp, &[]);
    tracing::info!(
        particles = p.len(),
        ranks = world.size,
        reduced_gravity_m_s2 = ?lig_input.reduced_gravity_m_s2,
        "LIGGGHTS set up (log: {})",
        log.display()
    );

    let periods = scene.domain.as_ref().map_or([None; 3], |d| d.periods());
    let mut engine = LiggghtsEngine {
        lmp,
        p,
        output,
        n_particles,
        gone: Vec::new(),
        departed: Vec::new(),
        exited: 0,
        insertion,
        outlet_x_m: scene.dem.outlet_x_m,
        inlet_x_m: scene.dem.inlet_x_m,
        diameter_m: scene.particles.diameter_m,
        density_kg_m3: scene.particles.density_kg_m3,
        needs_setup: deferred,
        periods,
        cylinders: scene.dem.cylinders.clone(),
        coulomb,
        drag_update: scene.coupling.drag_update,
        with_pressure: scene.coupling.pressure_gradient_force,
        stepping: Stepping {
            dt_s: scene.coupling.dt_dem_s,
            steps: scene.coupling.substeps,
            periods,
        },
        dt_fluid: scene.coupling.dt_fluid_s,
        steps: scene.coupling_steps(),
        output_every: scene.output_every_steps(),
        time_s: 0.0,
        fluid: Vec::new(),
        out: args.out.clone(),
        cost: Cost::default(),
    };
    engine.start_coulomb()?;
    drive(&mut engine, args, &scene, 0)
}

/// The LIGGGHTS engine's side of the coupled step loop ([`engine_kit::drive`]).
struct LiggghtsEngine {
    lmp: Liggghts,
    /// The particles as last read from LIGGGHTS.
    p: ParticleArrays,
    output: DemOutput,
    /// Atoms created (the scene's particles and the inserted ones), all of which must stay in
    /// the LIGGGHTS box: those removed through an open side are parked, not deleted.
    n_particles: usize,
    /// Per protocol id: removed through an open side (its atom parked in group `gone`).
    gone: Vec<bool>,
    /// Departure records of the particles removed at the end of the last interval, sent once
    /// after the live ones (PROTOCOL.md 3.2).
    departed: Vec<ParticleState>,
    /// Particles removed through the outlet so far (`exited` of dem_timeseries.csv).
    exited: u64,
    insertion: Option<Insertion>,
    outlet_x_m: Option<f64>,
    inlet_x_m: Option<f64>,
    diameter_m: f64,
    density_kg_m3: f64,
    /// Atoms were created or parked (or LIGGGHTS never set up): the next `run` sets up again
    /// (`pre yes`: neighbour lists with the new atoms and the exclusions, forces).
    needs_setup: bool,
    periods: [Option<f64>; 3],
    cylinders: Vec<cfddem_scene::CylinderWall>,
    /// The Coulomb pass of a charged scene: the interval then runs in chunks, the force
    /// recomputed before each ([`crate::coulomb`]).
    coulomb: Option<CoulombOnLiggghts>,
    drag_update: DragUpdate,
    with_pressure: bool,
    stepping: Stepping,
    dt_fluid: f64,
    steps: u64,
    output_every: u64,
    time_s: f64,
    /// The fluid's answer of the current step.
    fluid: Vec<FluidPart>,
    /// The output folder, for error messages.
    out: PathBuf,
    /// The step loop's own phases so far (the transfers are the instance's,
    /// [`Liggghts::transfers`]).
    cost: Cost,
}

/// Wall time of the engine's phases over the step loop, on rank 0 ([`Engine::cost`]).
#[derive(Debug, Clone, Default)]
struct Cost {
    /// The `run` commands: LIGGGHTS' own loop on every rank.
    run: Duration,
    /// DEM steps those commands ran.
    steps: u64,
    /// The Coulomb force from the gathered positions (`crate::coulomb`).
    coulomb: Duration,
    /// Removal through the open sides and insertion, less their gathers.
    boundaries: Duration,
    /// dem_timeseries.csv and particles.csv.
    output: Duration,
}

impl LiggghtsEngine {
    fn write_output(&mut self) -> Result<(), EngineError> {
        let t0 = Instant::now();
        let n = self.n_particles as u64;
        let departed: Vec<[f64; 3]> = self
            .departed
            .iter()
            .map(|d| d.momentum_from_fluid_n_s)
            .collect();
        self.output
            .write(
                self.time_s,
                &self.p,
                (n, self.exited),
                &departed,
                &self.periods,
                &self.cylinders,
            )
            .map_err(OutputError::at(&self.out))?;
        self.cost.output += t0.elapsed();
        Ok(())
    }

    /// Whether the scene inserts or removes particles (else that phase is not reported).
    fn has_boundaries(&self) -> bool {
        self.insertion.is_some() || self.outlet_x_m.is_some() || self.inlet_x_m.is_some()
    }

    /// Removes the particles past the outlet or back upstream of the open inlet, as
    /// `dem-solver` at the end of an interval: a departure record each, and the atom parked
    /// (`crate::insertion`).
    fn remove_leaving(&mut self) {
        if self.outlet_x_m.is_none() && self.inlet_x_m.is_none() {
            return;
        }
        let mut parked = Vec::new();
        let mut i = 0;
        while i < self.p.len() {
            let Some(outlet) = leaves(&self.p.position[i], self.outlet_x_m, self.inlet_x_m) else {
                i += 1;
                continue;
            };
            self.departed.push(ParticleState {
                id: self.p.id[i],
                position_m: self.p.position[i],
                velocity_m_s: self.p.velocity[i],
                radius_m: 0.0,
                momentum_from_fluid_n_s: self.p.momentum_from_fluid[i],
            });
            let id = self.p.remove(i);
            self.gone.resize(self.n_particles, false);
            self.gone[id as usize] = true;
            parked.push((id + 1).to_string());
            if outlet {
                self.exited += 1;
            }
        }
        if !parked.is_empty() {
            self.lmp
                .command(&format!("group {GONE_GROUP} id {}", parked.join(" ")));
            self.lmp
                .command(&format!("velocity {GONE_GROUP} set 0 0 0 units box"));
            self.needs_setup = true;
        }
    }

    /// Creates the particles due at the places `dem-solver` draws (`crate::insertion`), atom id
    /// = protocol id + 1, and reads the particles again.
    fn insert(&mut self) -> Result<(), EngineError> {
        let Some(ins) = self.insertion.as_mut() else {
            return Ok(());
        };
        let places = ins.places(self.dt_fluid, &self.p.position);
        if places.is_empty() {
            return Ok(());
        }
        let v = ins.velocity_m_s;
        for x in places {
            self.n_particles += 1;
            let atom = self.n_particles;
            self.lmp.command(&format!(
                "create_atoms 1 single {:e} {:e} {:e} units box",
                x[0], x[1], x[2]
            ));
            self.lmp.command(&format!(
                "set atom {atom} diameter {:e} density {:e} vx {:e} vy {:e} vz {:e}",
                self.diameter_m, self.density_kg_m3, v[0], v[1], v[2]
            ));
        }
        self.needs_setup = true;
        check_all_present(&self.lmp, self.n_particles, self.time_s)?;
        self.p.read(&self.lmp, &self.gone);
        Ok(())
    }

    /// `run` of `steps`, setting LIGGGHTS up again first when atoms changed.
    fn run_steps(&mut self, steps: u64) {
        let pre = if self.needs_setup { "yes" } else { "no" };
        self.needs_setup = false;
        let t0 = Instant::now();
        self.lmp.command(&format!("run {steps} pre {pre} post no"));
        self.cost.run += t0.elapsed();
        self.cost.steps += steps;
    }

    /// The fluid's answer as the per-atom table of the interval (row `id` of the table is
    /// protocol id `id`, atom `id + 1`), and the columns the Coulomb force is added to (the
    /// held force of "interval", the pressure-gradient force of "substep": both applied as
    /// they are at every step). Also sets the momentum from the fluid of "interval".
    fn fluid_table(&mut self) -> (Vec<f64>, usize) {
        let fluid = &self.fluid;
        let mut table = vec![0.0; self.n_particles * FLUID_COLUMNS];
        let mut rows: Vec<&mut [f64]> = table.chunks_exact_mut(FLUID_COLUMNS).collect();
        let rows: Vec<(&mut [f64], &FluidPart)> = self
            .p
            .id
            .iter()
            .map(|&id| core::mem::take(&mut rows[id as usize]))
            .zip(fluid)
            .collect();
        match self.drag_update {
            DragUpdate::Interval => {
                // Held for the interval: the momentum received is exactly F dt_fluid.
                for (j, f) in self.p.momentum_from_fluid.iter_mut().zip(fluid) {
                    *j = core::array::from_fn(|k| (f.drag[k] + f.pressure[k]) * self.dt_fluid);
                }
                for (row, f) in rows {
                    for k in 0..3 {
                        row[k] = f.drag[k] + f.pressure[k];
                    }
                }
            }
            DragUpdate::Substep => {
                for (row, f) in rows {
                    let (u, fp) = (f.velocity, f.pressure);
                    row.copy_from_slice(&[
                        u[0],
                        u[1],
                        u[2],
                        f.drag_coefficient,
                        fp[0],
                        fp[1],
                        fp[2],
                    ]);
                }
            }
            DragUpdate::Exponential => unreachable!("refused by input::check_supported"),
        }
        (table, held_columns(self.drag_update))
    }

    /// With a charge: the Coulomb force at the starting positions written into the fluid
    /// slot and the forces set up again (`run 0`), so that the first step's first half kick
    /// has it, as `dem-solver`'s first force pass does (`crate::coulomb`, module docs).
    fn start_coulomb(&mut self) -> Result<(), EngineError> {
        let Some(coulomb) = self.coulomb.as_mut() else {
            return Ok(());
        };
        if self.p.is_empty() {
            // Not set up yet (the scene starts empty): the first run after the first
            // insertion is `pre yes`, whose set-up computes the forces with the Coulomb
            // force already in the slot.
            return Ok(());
        }
        let mut table = vec![0.0; self.n_particles * FLUID_COLUMNS];
        add_coulomb(
            &mut table,
            held_columns(self.drag_update),
            &self.p.id,
            coulomb.forces(&self.p.position),
        );
        self.lmp
            .set_fix_per_atom(FLUID_FORCE_FIX, FLUID_COLUMNS, &table)
            .map_err(EngineError::Liggghts)?;
        self.lmp.command("run 0 post no");
        Ok(())
    }

    /// Runs one interval: in one `run` without charge, else in chunks with the Coulomb force
    /// recomputed from the gathered positions before each (`crate::coulomb`, module docs).
    fn run_interval(&mut self) -> Result<(), EngineError> {
        let (table, held) = self.fluid_table();
        if self.coulomb.is_none() {
            self.lmp
                .set_fix_per_atom(FLUID_FORCE_FIX, FLUID_COLUMNS, &table)
                .map_err(EngineError::Liggghts)?;
            self.run_steps(self.stepping.steps);
            return Ok(());
        }
        let chunk = self.coulomb.as_ref().map_or(1, |c| c.chunk_steps());
        for k in 0..self.stepping.steps / chunk {
            let gathered;
            let positions = if k == 0 {
                &self.p.position
            } else {
                let t = self.time_s + (k * chunk) as f64 * self.stepping.dt_s;
                check_all_present(&self.lmp, self.n_particles, t)?;
                let x = self.lmp.gather("x", 3);
                gathered = self
                    .p
                    .id
                    .iter()
                    .map(|&id| {
                        let i = 3 * id as usize;
                        [x[i], x[i + 1], x[i + 2]]
                    })
                    .collect::<Vec<_>>();
                &gathered
            };
            let coulomb = self.coulomb.as_mut().expect("checked above");
            let mut with_coulomb = table.clone();
            let t0 = Instant::now();
            add_coulomb(
                &mut with_coulomb,
                held,
                &self.p.id,
                coulomb.forces(positions),
            );
            self.cost.coulomb += t0.elapsed();
            self.lmp
                .set_fix_per_atom(FLUID_FORCE_FIX, FLUID_COLUMNS, &with_coulomb)
                .map_err(EngineError::Liggghts)?;
            self.run_steps(chunk);
        }
        Ok(())
    }
}

impl Engine for LiggghtsEngine {
    type Error = EngineError;
    /// liggghts-engine writes no checkpoints.
    type Checkpoint = ();
    const NAME: &'static str = ENGINE_NAME;
    const ROLE: Role = Role::Dem;
    const CHECKPOINTS: bool = false;

    fn begin(&mut self) -> Result<(), EngineError> {
        self.write_output()?;
        // The step loop's cost starts here: the set-up's gathers and outputs are not its.
        self.cost = Cost::default();
        self.lmp.reset_transfers();
        Ok(())
    }

    fn checkpoint(&mut self) -> Result<(), EngineError> {
        Ok(())
    }

    fn salvage(&mut self) {
        let _ = self.output.flush();
    }

    fn status(&self) -> (f64, u64) {
        (self.time_s, self.p.len() as u64)
    }

    /// The phases of rank 0's loop (docs/RELIABILITY.md, "What run.json holds"): LIGGGHTS'
    /// `run` commands, the gathers of per-atom quantities to rank 0 and the per-atom writes of
    /// the fluid force (with the broadcast to the followers: docs/SCALING.md, "What limits
    /// scaling"), the Coulomb force, insertion and removal, the outputs. A phase the run never
    /// entered is left out.
    fn cost(&self) -> Option<EngineCost> {
        let t = self.lmp.transfers();
        let c = &self.cost;
        let phases = [
            Phase::counted("liggghts run", c.run.as_secs_f64(), c.steps, "DEM steps"),
            Phase::counted(
                "gather to rank 0",
                t.gather.as_secs_f64(),
                t.gathers,
                "per-atom quantities gathered",
            ),
            Phase::counted(
                "fluid force to the ranks",
                t.scatter.as_secs_f64(),
                t.scatters,
                "per-atom tables written",
            ),
            Phase::timed("coulomb", c.coulomb.as_secs_f64()),
            Phase::timed("insertion and removal", c.boundaries.as_secs_f64()),
            Phase::timed("output", c.output.as_secs_f64()),
        ]
        .into_iter()
        .filter(|p| p.seconds > 0.0)
        .filter(|p| p.name != "insertion and removal" || self.has_boundaries())
        .collect();
        let counters = BTreeMap::from(
            [
                ("dem_steps", c.steps),
                ("gathers", t.gathers),
                ("gathered_values", t.gathered_values),
                ("scatters", t.scatters),
                ("scattered_values", t.scattered_values),
            ]
            .map(|(k, v)| (k.to_owned(), v)),
        );
        Some(EngineCost {
            phases,
            counters,
            sending_s: 0.0,
        })
    }
}

impl CoupledEngine for LiggghtsEngine {
    type Tx = ParticleState;
    type Rx = FluidSample;
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");

    fn exchange(&mut self, _: u64, link: &mut DemEndpoint) -> Result<(), EngineError> {
        send_particles(link, self.time_s, &self.p, &self.departed)?;
        let (p, with_pressure) = (&self.p, self.with_pressure);
        let sent: Vec<u64> =
            p.id.iter()
                .copied()
                .chain(self.departed.iter().map(|d| d.id))
                .collect();
        // The departed particles' answers are dropped: they are no longer in the model.
        self.departed.clear();
        self.fluid = link.receive(|header, samples| {
            if samples.len() != sent.len() || samples.iter().zip(&sent).any(|(s, id)| s.id != *id) {
                return Err(EngineError::FluidMismatch {
                    step: header.step,
                    expected: sent.len(),
                    found: samples.len(),
                });
            }
            Ok(samples
                .iter()
                .zip(&p.radius)
                .map(|(s, &r)| FluidPart::new(s, r, with_pressure))
                .collect())
        })??;
        Ok(())
    }

    fn advance(&mut self, n: u64, _: &mut DemEndpoint) -> Result<(), EngineError> {
        // Nothing to step while no particle is live (before the first insertion, or after
        // the last one left): parked atoms do not move.
        let stepping = !self.p.is_empty();
        let start = (self.p.position.clone(), self.p.velocity.clone());
        if stepping {
            self.run_interval()?;
        }
        self.time_s = (n + 1) as f64 * self.dt_fluid;
        if stepping {
            check_all_present(&self.lmp, self.n_particles, self.time_s)?;
            self.p.read(&self.lmp, &self.gone);
            if let Some((id, what)) = self.p.first_non_finite() {
                return Err(EngineError::NonFinite {
                    id,
                    what,
                    time_s: self.time_s,
                });
            }
            if self.drag_update == DragUpdate::Substep {
                let all = self.lmp.gather("f", 3);
                let force: Vec<f64> = self
                    .p
                    .id
                    .iter()
                    .flat_map(|&id| all[3 * id as usize..][..3].to_vec())
                    .collect();
                substep_momentum(&mut self.p, &self.fluid, &start, &force, &self.stepping);
            }
        }
        // As dem-solver at the end of an interval: removal through the open sides, then
        // insertion (their gathers are the gathers' phase).
        let (t0, moved) = (Instant::now(), self.lmp.transfers());
        self.remove_leaving();
        self.insert()?;
        let after = self.lmp.transfers();
        let transfers = (after.gather + after.scatter).saturating_sub(moved.gather + moved.scatter);
        self.cost.boundaries += t0.elapsed().saturating_sub(transfers);
        if (n + 1).is_multiple_of(self.output_every) || n + 1 == self.steps {
            self.write_output()?;
        }
        Ok(())
    }

    fn finish(&mut self, link: &mut DemEndpoint) -> Result<(), EngineError> {
        send_particles(link, self.time_s, &self.p, &self.departed)?;
        self.departed.clear();
        let t = self.lmp.transfers();
        let moved = (t.gather + t.scatter).as_secs_f64();
        let per_particle_interval = self.p.len() as f64 * self.steps as f64;
        tracing::info!(
            gathers = t.gathers,
            gather_s = t.gather.as_secs_f64(),
            scatters = t.scatters,
            scatter_s = t.scatter.as_secs_f64(),
            liggghts_run_s = self.cost.run.as_secs_f64(),
            "transfers between rank 0 and the ranks' atoms: {:.0} ns per particle per interval, \
             {:.1} % of LIGGGHTS' own run time",
            1e9 * moved / per_particle_interval.max(1.0),
            100.0 * moved / self.cost.run.as_secs_f64().max(f64::MIN_POSITIVE)
        );
        Ok(self.output.flush().map_err(OutputError::at(&self.out))?)
    }
}

/// The first of the three columns of the fluid slot (`input::FLUID_COLUMNS`) that the variables
/// apply as they are, as a force, at every step: the held force of "interval", the
/// pressure-gradient force of "substep". The Coulomb force is added there.
fn held_columns(drag_update: DragUpdate) -> usize {
    match drag_update {
        DragUpdate::Substep => 4,
        _ => 0,
    }
}

/// Adds the Coulomb force of each live particle (of protocol id `ids[i]`) to its row of the
/// fluid slot (row = protocol id).
fn add_coulomb(table: &mut [f64], held: usize, ids: &[u64], force: &[[f64; 3]]) {
    for (&id, f) in ids.iter().zip(force) {
        let row = &mut table[id as usize * FLUID_COLUMNS..][..FLUID_COLUMNS];
        for k in 0..3 {
            row[held + k] += f[k];
        }
    }
}

/// What the fluid sent for one particle, with the pressure-gradient force made from it.
struct FluidPart {
    /// Fluid velocity u at the particle, m/s.
    velocity: [f64; 3],
    /// K_D, N s/m.
    drag_coefficient: f64,
    /// Drag the fluid evaluated for the sent velocity, N.
    drag: [f64; 3],
    /// -V grad p with `coupling.pressure_gradient_force`, else 0, N (as dem-solver's).
    pressure: [f64; 3],
}

impl FluidPart {
    fn new(s: &FluidSample, radius_m: f64, with_pressure: bool) -> Self {
        let volume = 4.0 / 3.0 * core::f64::consts::PI * radius_m * radius_m * radius_m;
        let v = if with_pressure { -volume } else { 0.0 };
        let g = s.pressure_gradient_pa_m;
        Self {
            velocity: s.fluid_velocity_m_s,
            drag_coefficient: s.drag_coefficient_n_s_m,
            drag: s.drag_force_n,
            pressure: [v * g[0], v * g[1], v * g[2]],
        }
    }
}

/// The DEM steps of one interval.
struct Stepping {
    /// LIGGGHTS' time step, s.
    dt_s: f64,
    /// Steps per interval.
    steps: u64,
    /// Periodic axes, m (displacements by nearest image).
    periods: [Option<f64>; 3],
}

/// The momentum the fluid gave each particle over an interval with substep drag, N s: exactly
/// the impulse velocity-Verlet applied, as dem-solver sums it half kick by half kick.
///
/// NOTE: with F_k = K (u - v_(k-1/2)) the force of step k (k = 1..N; F_0 = K (u - v_0) at the
/// interval's set-up), the half kicks apply dt/2 F_0 + dt (F_1 + ... + F_(N-1)) + dt/2 F_N.
/// The drifts give dt (v_(1/2) + ... + v_(N-1/2)) = x_N - x_0, so the impulse is
///   K (u N dt - (x_N - x_0) - dt/2 v_0 + dt/2 v_(N-1/2)) + N dt F_p,
/// and v_(N-1/2) = v_N - dt/2 f_N / m from the last total force f_N LIGGGHTS computed.
fn substep_momentum(
    p: &mut ParticleArrays,
    fluid: &[FluidPart],
    (x0, v0): &(Vec<[f64; 3]>, Vec<[f64; 3]>),
    force: &[f64],
    s: &Stepping,
) {
    let half = 0.5 * s.dt_s;
    let t = s.steps as f64 * s.dt_s;
    for i in 0..p.len() {
        let f = &fluid[i];
        for k in 0..3 {
            let mut dx = p.position[i][k] - x0[i][k];
            if let Some(per) = s.periods[k] {
                dx -= per * (dx / per).round();
            }
            let v_half = p.velocity[i][k] - half * force[3 * i + k] / p.mass[i];
            p.momentum_from_fluid[i][k] = f.drag_coefficient
                * (f.velocity[k] * t - dx - half * v0[i][k] + half * v_half)
                + t * f.pressure[k];
        }
    }
}

/// LIGGGHTS drops atoms that cross a non-periodic side (`thermo_modify lost ignore`); the
/// engine reports them instead, naming the first missing particle. Checked before any gather,
/// which needs every atom (`Liggghts::gather`).
fn check_all_present(lmp: &Liggghts, expected: usize, time_s: f64) -> Result<(), EngineError> {
    let n = lmp.natoms();
    if n == expected {
        return Ok(());
    }
    // Over all ranks: an atom lost on one is not on another.
    let present = lmp.present(expected);
    let first = present.iter().position(|&here| !here).unwrap_or(0) as u64;
    Err(EngineError::LeftDomain {
        lost: expected.saturating_sub(n),
        first,
        time_s,
    })
}

/// The live particles, then the departure records of those removed at the end of the last
/// interval (radius 0, PROTOCOL.md 3.2).
fn send_particles(
    endpoint: &mut DemEndpoint,
    time_s: f64,
    p: &ParticleArrays,
    departed: &[ParticleState],
) -> Result<(), CouplingError> {
    let live = p.len();
    endpoint.send(time_s, live + departed.len(), |i| {
        if i >= live {
            return departed[i - live];
        }
        ParticleState {
            id: p.id[i],
            position_m: p.position[i],
            velocity_m_s: p.velocity[i],
            radius_m: p.radius[i],
            momentum_from_fluid_n_s: p.momentum_from_fluid[i],
        }
    })
}
