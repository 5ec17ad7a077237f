//! The finite-volume flow model as the coupled run uses it: built from the scene, stepped once
//! per coupling step (or solved once, steady/frozen), sampled at the particles.

use crate::cost::FlowCounters;
use crate::coupling::{MappingError, MappingParams, MappingReport, ParticleMapper};
use crate::flow::{
    side_outflow, side_pressure, FlowParams, FlowState, StepReport, TransientSolver,
};
use crate::geometry::Solid;
use crate::grid::{FluidGrid, GridError, GridSpec, Side};
use crate::pressure::PressureError;
use crate::sample::{PointSample, Sampler};
use crate::steady::{solve_steady, SteadyError, SteadyReport};
use cfddem_scene::{
    CouplingMode, FiniteVolumeSection, FluidBoundary, FluidMode, FluidObstacle, InitialFlow, Scene,
};
use coupling_protocol::drag::DragLaw;
use coupling_protocol::{FluidAtParticle, FluidSample, Medium, ParticleState};
use nalgebra::{Point2, Point3, Vector3};
use std::collections::HashMap;

#[derive(Debug, thiserror::Error)]
pub enum FvError {
    #[error("fluid.finite_volume: {0}")]
    Grid(#[from] GridError),
    #[error(transparent)]
    Pressure(#[from] PressureError),
    #[error(transparent)]
    Steady(#[from] SteadyError),
    #[error("the scene has no [fluid.finite_volume] section or no [domain]")]
    NotConfigured,
    #[error(transparent)]
    Mapping(#[from] MappingError),
}

/// The grid specification of a scene: the domain box, its sides, `dem.cylinders` (solid for
/// both phases) plus the fluid-only obstacles.
pub fn grid_spec(scene: &Scene) -> Result<GridSpec, FvError> {
    let fv = flow_section(scene)?;
    let Some(domain) = &scene.domain else {
        return Err(FvError::NotConfigured);
    };
    let origin = Point3::from(domain.min_m);
    let length: [f64; 3] = (Point3::from(domain.max_m) - origin).into();
    let cells = scene
        .fluid_cells()
        .ok_or(FvError::NotConfigured)?
        .map(|c| c as usize);
    let side = |b: &FluidBoundary| match b {
        FluidBoundary::Periodic => Side::Periodic,
        FluidBoundary::VelocityInlet { velocity_m_s } => Side::Inlet(*velocity_m_s),
        FluidBoundary::PressureOutlet { pressure_pa } => Side::Outlet(*pressure_pa),
        FluidBoundary::Wall => Side::Wall,
    };
    let sides = core::array::from_fn(|k| {
        let (lo, hi) = fv.boundaries.axis(k);
        [side(lo), side(hi)]
    });
    let mut solids: Vec<Solid> = scene
        .dem
        .cylinders
        .iter()
        .map(|c| Solid::Cylinder {
            center_m: Point2::from(c.center_m),
            radius_m: c.radius_m,
        })
        .collect();
    for o in &fv.obstacles {
        solids.push(match o {
            FluidObstacle::Cylinder { center_m, radius_m } => Solid::Cylinder {
                center_m: Point2::from(*center_m),
                radius_m: *radius_m,
            },
            FluidObstacle::Box { min_m, max_m } => Solid::Box {
                min_m: Point3::from(*min_m),
                max_m: Point3::from(*max_m),
            },
        });
    }
    Ok(GridSpec {
        origin_m: origin,
        length_m: length,
        cells,
        sides,
        solids,
        treatment: fv.wall_treatment,
    })
}

/// The scene's `[fluid.finite_volume]`.
fn flow_section(scene: &Scene) -> Result<&FiniteVolumeSection, FvError> {
    (scene.fluid.as_ref())
        .and_then(|f| f.finite_volume.as_ref())
        .ok_or(FvError::NotConfigured)
}

pub fn flow_params(scene: &Scene, fv: &FiniteVolumeSection) -> FlowParams {
    let fluid = (scene.fluid.as_ref())
        .expect("the fluid engine refuses a scene without [fluid] at start (run.rs)");
    FlowParams {
        density: fluid.density_kg_m3,
        viscosity: fluid.viscosity_pa_s,
        driving_gradient: Vector3::from(fv.driving_pressure_gradient_pa_m),
        max_cfl: fv.max_cfl,
        max_viscous_number: fv.max_viscous_number,
        pressure_solver: fv.pressure_solver,
        fluid_fraction_lag_steps: fv.fluid_fraction_lag_steps,
    }
}

/// Flux and pressure balance of the inlet/outlet sides.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlowBalance {
    /// Volume flow in through the inlet sides, m^3/s.
    pub inlet_flux_m3_s: f64,
    /// Volume flow out through the outlet sides, m^3/s.
    pub outlet_flux_m3_s: f64,
    /// Flux / full side area, m/s.
    pub inlet_mean_velocity_m_s: f64,
    pub outlet_mean_velocity_m_s: f64,
    /// Area-mean pressures of the inlet and outlet sides, Pa.
    pub inlet_pressure_pa: f64,
    pub outlet_pressure_pa: f64,
}

impl FlowBalance {
    /// (outlet - inlet) / inlet flux.
    pub fn mass_error(&self) -> f64 {
        if self.inlet_flux_m3_s != 0.0 {
            (self.outlet_flux_m3_s - self.inlet_flux_m3_s) / self.inlet_flux_m3_s
        } else {
            0.0
        }
    }

    pub fn pressure_drop_pa(&self) -> f64 {
        self.inlet_pressure_pa - self.outlet_pressure_pa
    }
}

/// The fluid's velocity along gravity, u . g / |g| (positive: moving the way gravity pulls),
/// over the fluid volume (open volume times fluid fraction) of two zones: upstream of the grain pack (x below the first column's
/// leading edge; the whole domain without grains) and within it (from there to the last
/// column's trailing edge). The check of `coupling.periodic_weight`: with gravity along a
/// periodic axis, an unbalanced suspension weight drives the open entry zone fastest.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AlongGravity {
    /// Mean over the fluid volume, m/s.
    pub mean_upstream_m_s: f64,
    /// Largest |u . g / |g||, m/s.
    pub max_upstream_m_s: f64,
    pub mean_pack_m_s: f64,
    pub max_pack_m_s: f64,
}

/// Where [`AlongGravity`] looks: the unit vector of gravity and the pack's x range.
#[derive(Debug, Clone, Copy, PartialEq)]
struct GravityProbe {
    unit: Vector3<f64>,
    pack_x_m: Option<(f64, f64)>,
}

/// Everything of a [`FiniteVolumeFlow`] that the next steps depend on (the grid, parameters,
/// sampler and mapper follow from the scene and the state).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct FvCheckpoint {
    state: FlowState,
    transient: crate::flow::TransientCheckpoint,
    /// The pressure impulses of the last samples sent, by particle id (sorted).
    pressure_impulse: Vec<(u64, [f64; 3])>,
}

/// The finite-volume fluid of a run.
pub struct FiniteVolumeFlow {
    pub grid: FluidGrid,
    pub params: FlowParams,
    pub state: FlowState,
    pub transient: TransientSolver,
    pub sampler: Sampler,
    pub mode: FluidMode,
    pub steady_report: Option<SteadyReport>,
    drag_law: DragLaw,
    /// Two-way coupling: maps the particles onto the grid (None: one-way).
    pub mapper: Option<ParticleMapper>,
    /// Whether the DEM applies -V grad p (`coupling.pressure_gradient_force`): the fluid then
    /// carries that force's reaction through its -eps grad p term, not as a source.
    pressure_gradient_force: bool,
    /// Per particle id, the impulse -V grad p dt the DEM applies over the interval of the last
    /// sample sent, N s.
    pressure_impulse: HashMap<u64, Vector3<f64>>,
    /// Scratch: that impulse in the order of the particles being mapped.
    reaction: Vec<Vector3<f64>>,
    /// The zones of [`AlongGravity`]; None without gravity.
    gravity_probe: Option<GravityProbe>,
    /// How often each part ran (the cost breakdown of `run.json`; not part of a checkpoint).
    pub counters: FlowCounters,
}

impl FiniteVolumeFlow {
    pub fn from_scene(scene: &Scene) -> Result<Self, FvError> {
        let mut flow = Self::unsolved_from_scene(scene)?;
        let fv = flow_section(scene)?;
        if fv.mode == FluidMode::Steady || fv.initial == InitialFlow::Steady {
            flow.solve_steady(fv.steady_tolerance, fv.steady_max_iterations as u32)?;
        }
        Ok(flow)
    }

    /// The flow of `scene` at rest, without the steady initial flow it may ask for: for a
    /// run resumed from a checkpoint, whose state replaces it ([`Self::restore`]).
    pub fn unsolved_from_scene(scene: &Scene) -> Result<Self, FvError> {
        let fv = flow_section(scene)?;
        let grid = FluidGrid::build(&grid_spec(scene)?)?;
        let params = flow_params(scene, fv);
        let mut flow = Self::new(grid, params, fv.mode, scene.coupling.drag_law)?;
        if scene.coupling_mode() == CouplingMode::TwoWay {
            flow.mapper = Some(ParticleMapper::new(
                &flow.grid,
                MappingParams {
                    half_width_m: scene.mapping_half_width_m(),
                    half_width_diameters: scene.mapping_half_width_diameters(),
                    min_fluid_fraction: scene.coupling.min_fluid_fraction,
                    fluid_fraction_tolerance: scene.coupling.fluid_fraction_tolerance,
                    volume_lead_s: f64::from(fv.fluid_fraction_lag_steps)
                        * scene.coupling.dt_fluid_s,
                    periodic_weight_axes: scene.periodic_weight_axes(),
                    periodic_weight: scene.coupling.periodic_weight,
                },
            ));
        }
        flow.pressure_gradient_force = scene.coupling.pressure_gradient_force;
        let g = Vector3::from(scene.run.gravity_m_s2);
        let g_norm = g.norm();
        if g_norm > 0.0 {
            let cylinders = &scene.dem.cylinders;
            let pack_x_m = (!cylinders.is_empty()).then(|| {
                let lo = cylinders
                    .iter()
                    .map(|c| c.center_m[0] - c.radius_m)
                    .fold(f64::INFINITY, f64::min);
                let hi = cylinders
                    .iter()
                    .map(|c| c.center_m[0] + c.radius_m)
                    .fold(f64::NEG_INFINITY, f64::max);
                (lo, hi)
            });
            flow.gravity_probe = Some(GravityProbe {
                unit: g / g_norm,
                pack_x_m,
            });
        }
        Ok(flow)
    }

    /// A flow at rest on `grid`.
    pub fn new(
        grid: FluidGrid,
        params: FlowParams,
        mode: FluidMode,
        drag_law: DragLaw,
    ) -> Result<Self, FvError> {
        let state = FlowState::at_rest(&grid);
        let transient = TransientSolver::new(&grid, &state, params)?;
        let sampler = Sampler::new(&grid, &state, &params);
        tracing::info!(
            cells = ?grid.n,
            h_m = ?grid.h,
            fluid_cells = grid.fluid_cell_count(),
            pressure_factor_nonzeros = transient.pressure.factor_nonzeros(),
            treatment = ?grid.treatment,
            "finite-volume grid"
        );
        Ok(FiniteVolumeFlow {
            grid,
            params,
            state,
            transient,
            sampler,
            mode,
            steady_report: None,
            drag_law,
            mapper: None,
            pressure_gradient_force: false,
            pressure_impulse: HashMap::new(),
            reaction: Vec::new(),
            gravity_probe: None,
            counters: FlowCounters::default(),
        })
    }

    pub fn checkpoint(&self) -> FvCheckpoint {
        let mut pressure_impulse: Vec<_> = self
            .pressure_impulse
            .iter()
            .map(|(k, v)| (*k, (*v).into()))
            .collect();
        pressure_impulse.sort_by_key(|e| e.0);
        FvCheckpoint {
            state: self.state.clone(),
            transient: self.transient.checkpoint(),
            pressure_impulse,
        }
    }

    /// Takes the state of a checkpoint written by a flow built from the same scene.
    pub fn restore(&mut self, c: FvCheckpoint) -> Result<(), FvError> {
        if c.state.p.len() != self.state.p.len() {
            return Err(FvError::Pressure(PressureError::Build(format!(
                "checkpoint has {} pressure nodes, this grid {}",
                c.state.p.len(),
                self.state.p.len()
            ))));
        }
        self.transient.restore(&self.grid, c.transient)?;
        self.state = c.state;
        self.pressure_impulse = c
            .pressure_impulse
            .into_iter()
            .map(|(id, j)| (id, Vector3::from(j)))
            .collect();
        self.sampler.refresh(&self.grid, &self.state, &self.params);
        Ok(())
    }

    /// Solves the steady flow from the current state, logging the residual.
    pub fn solve_steady(
        &mut self,
        tolerance: f64,
        max_iterations: u32,
    ) -> Result<&SteadyReport, FvError> {
        let t0 = std::time::Instant::now();
        let report = solve_steady(
            &self.grid,
            &self.params,
            &mut self.state,
            tolerance,
            max_iterations,
        )?;
        tracing::info!(
            iterations = report.iterations,
            factorizations = report.factorizations,
            residual = report.final_residual(),
            unknowns = report.unknowns,
            seconds = t0.elapsed().as_secs_f64(),
            "steady flow converged"
        );
        self.sampler.refresh(&self.grid, &self.state, &self.params);
        self.steady_report = Some(report);
        Ok(self.steady_report.as_ref().unwrap())
    }

    /// Two-way coupling: maps `particles` (their volume, and the momentum they report from
    /// the last interval of `dt_s`) onto the grid for the next step. `None` in one-way
    /// coupling.
    pub fn map_particles(
        &mut self,
        particles: &[ParticleState],
        dt_s: f64,
    ) -> Result<Option<MappingReport>, FvError> {
        self.take_reaction(particles);
        self.map_taken(particles, dt_s)
    }

    /// The first half of [`Self::map_particles`]: takes, in the order of `particles`, the
    /// pressure impulses of the samples last sent, before the next samples replace them.
    pub fn take_reaction(&mut self, particles: &[ParticleState]) {
        self.reaction.clear();
        if self.pressure_gradient_force && self.mapper.is_some() {
            self.reaction.extend(particles.iter().map(|p| {
                self.pressure_impulse
                    .get(&p.id)
                    .copied()
                    .unwrap_or_else(Vector3::zeros)
            }));
        }
    }

    /// The second half of [`Self::map_particles`]: maps `particles` with the impulses
    /// [`Self::take_reaction`] took from them.
    pub fn map_taken(
        &mut self,
        particles: &[ParticleState],
        dt_s: f64,
    ) -> Result<Option<MappingReport>, FvError> {
        let Some(mapper) = self.mapper.as_mut() else {
            return Ok(None);
        };
        let report = mapper.map(&self.grid, particles, &self.reaction, dt_s, &mut self.state)?;
        self.counters.mapping_calls += 1;
        self.counters.fluid_fraction_updates += u64::from(report.fluid_fraction_updated);
        Ok(Some(report))
    }

    /// One coupling step of `dt_s` (transient mode); nothing in steady (frozen) mode.
    pub fn step(&mut self, dt_s: f64) -> Result<StepReport, FvError> {
        if self.mode == FluidMode::Steady {
            self.state.time += dt_s;
            return Ok(StepReport {
                substeps: 0,
                dt_s,
                ..Default::default()
            });
        }
        let factor_solves = self.transient.pressure.factor_solves();
        // Two-way coupling hook: a changed fluid fraction refactorises the pressure matrix.
        let refactorized = self
            .transient
            .update_coupling_fields(&self.grid, &self.state)?;
        let mut report = self.transient.advance(&self.grid, &mut self.state, dt_s)?;
        report.refactorized = refactorized;
        self.counters.transient_steps += 1;
        self.counters.substeps += u64::from(report.substeps);
        self.counters.refactorisations += u64::from(refactorized);
        self.counters.cg_iterations += u64::from(report.pressure_iterations);
        self.counters.factor_solves += self.transient.pressure.factor_solves() - factor_solves;
        if report.substeps > 1 {
            tracing::debug!(
                substeps = report.substeps,
                dt_s = report.dt_s,
                "fluid step sub-cycled for stability"
            );
        }
        self.sampler.refresh(&self.grid, &self.state, &self.params);
        Ok(report)
    }

    pub fn sample_at(&self, x: &Point3<f64>) -> PointSample {
        self.sampler
            .sample(&self.grid, &self.state, &self.params, x)
    }

    /// Forgets the pressure impulses of the last interval; call before sampling a new one.
    pub fn begin_samples(&mut self) {
        self.pressure_impulse.clear();
    }

    /// [`FiniteVolumeFlow::sample`], remembering the pressure-gradient impulse the DEM will
    /// apply over the interval of `dt_s` (for the momentum balance of the next mapping).
    pub fn sample_for_interval(&mut self, p: &ParticleState, dt_s: f64) -> FluidSample {
        let s = self.sample(p);
        if self.pressure_gradient_force && self.mapper.is_some() {
            let v = 4.0 / 3.0 * core::f64::consts::PI * p.radius_m.powi(3);
            let g = Vector3::from(s.pressure_gradient_pa_m);
            self.pressure_impulse.insert(p.id, -v * g * dt_s);
        }
        s
    }

    /// The fluid sample and drag for one particle (paper eqs. 19-22). The drag law sees the
    /// local fluid fraction (only voidage-corrected laws use it).
    pub fn sample(&self, p: &ParticleState) -> FluidSample {
        let s = self.sample_at(&Point3::from(p.position_m));
        let at = FluidAtParticle {
            velocity_m_s: s.velocity.into(),
            fluid_fraction: s.fluid_fraction,
            pressure_gradient_pa_m: s.pressure_gradient.into(),
        };
        let medium = Medium {
            density_kg_m3: self.params.density,
            viscosity_pa_s: self.params.viscosity,
            drag_law: self.drag_law,
        };
        FluidSample::for_particle(p, at, &medium)
    }

    /// The fluid's velocity along gravity upstream of and within the grain pack (zeros
    /// without gravity).
    pub fn along_gravity(&self) -> AlongGravity {
        let Some(probe) = self.gravity_probe else {
            return AlongGravity::default();
        };
        let (grid, cl) = (&self.grid, &self.grid.cells.layout);
        // (weighted sum, weight, largest |value|) of each zone.
        let mut zones = [(0.0, 0.0, 0.0f64); 2];
        cl.for_each_real(|r| {
            let p = cl.index(r);
            // The fluid's own volume: open volume times the fluid fraction the particles left
            // (so that the mean is the fluid's momentum over its mass, the quantity the
            // particles and the mean pressure gradient change).
            let open = grid.cells.open_volume[p] * self.state.eps[p];
            if grid.cells.unknown[p] == crate::grid::NONE || open <= 0.0 {
                return;
            }
            let x = grid.cell_center(r).x;
            let zone = match probe.pack_x_m {
                Some((lo, _)) if x < lo => 0,
                Some((_, hi)) if x <= hi => 1,
                Some(_) => return,
                None => 0,
            };
            let u = crate::output::cell_velocity(grid, &self.state, r);
            let along = u.dot(&probe.unit);
            let z = &mut zones[zone];
            z.0 += along * open;
            z.1 += open;
            z.2 = z.2.max(along.abs());
        });
        let mean = |z: (f64, f64, f64)| if z.1 > 0.0 { z.0 / z.1 } else { 0.0 };
        AlongGravity {
            mean_upstream_m_s: mean(zones[0]),
            max_upstream_m_s: zones[0].2,
            mean_pack_m_s: mean(zones[1]),
            max_pack_m_s: zones[1].2,
        }
    }

    pub fn balance(&self) -> FlowBalance {
        balance(
            &self.grid,
            &self.state,
            &self.params,
            self.transient.flux_weight(),
        )
    }
}

/// Inlet/outlet fluxes and pressures of a state.
pub fn balance(
    grid: &FluidGrid,
    state: &FlowState,
    params: &FlowParams,
    weight: &[Vec<f64>; 3],
) -> FlowBalance {
    let mut b = FlowBalance::default();
    let (mut in_area, mut out_area, mut pin_a, mut pout_a) = (0.0, 0.0, 0.0, 0.0);
    for axis in 0..3 {
        let area: f64 = (0..3)
            .filter(|&a| a != axis)
            .map(|a| grid.length[a])
            .product();
        for high in [false, true] {
            // Periodic sides and walls carry no flux into the balance: not even read.
            let side = grid.sides[axis][usize::from(high)];
            if !matches!(side, Side::Inlet(_) | Side::Outlet(_)) {
                continue;
            }
            let out = side_outflow(grid, weight, &state.u, axis, high);
            let p = side_pressure(grid, state, params, axis, high);
            if let Side::Inlet(_) = side {
                b.inlet_flux_m3_s -= out;
                in_area += area;
                pin_a += p * area;
            } else {
                b.outlet_flux_m3_s += out;
                out_area += area;
                pout_a += p * area;
            }
        }
    }
    if in_area > 0.0 {
        b.inlet_mean_velocity_m_s = b.inlet_flux_m3_s / in_area;
        b.inlet_pressure_pa = pin_a / in_area;
    }
    if out_area > 0.0 {
        b.outlet_mean_velocity_m_s = b.outlet_flux_m3_s / out_area;
        b.outlet_pressure_pa = pout_a / out_area;
    }
    b
}
