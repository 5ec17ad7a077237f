//! Flow state and the transient step: incremental pressure-correction projection (Chorin's
//! scheme with the pressure increment, van Kan 1986) on the MAC grid.
//!
//! Equations (paper eqs. 16-18 for an incompressible Newtonian fluid, volume-averaged with the
//! fluid fraction eps from the particles; rho g is absorbed into the hydrostatic pressure):
//!   d(eps)/dt + div(eps u) = 0
//!   du/dt + u . grad u = -grad p / rho + nu lap u - G / rho + f_p / (eps rho)
//! with G the scene's driving pressure gradient and f_p the particle momentum source (N/m^3).
//!
//! One (sub)step of dt:
//! 1. u* = u^n + dt [nu L u^n - N(u^n) - G p^n / rho - G / rho + f_p / (eps rho)]: explicit
//!    central differences, except the no-slip links to curved walls, which are point-implicit
//!    (stable for any wall distance theta).
//! 2. M phi = -(rho / dt) D u*, with M = -D G (SPD; face weights = open area * eps_face / distance).
//! 3. u^{n+1} = u* - (dt / rho) G phi, p^{n+1} = p^n + phi: D u^{n+1} = 0 to round-off.
//!
//! At a steady state phi = 0 and u^{n+1} = u^n, so the fixed point is exactly the discrete
//! steady problem solved by [`crate::steady`].

use crate::grid::{FluidGrid, Side};
use crate::pressure::{
    face_distances, face_weights_into, PressureCheckpoint, PressureError, PressureSolver,
};
use cfddem_scene::PressureSolverKind;
use nalgebra::Vector3;

/// Physical and numerical parameters of the fluid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowParams {
    /// kg/m^3.
    pub density: f64,
    /// Dynamic viscosity, Pa s.
    pub viscosity: f64,
    /// Driving pressure gradient G, Pa/m (p = p_periodic + G . x).
    pub driving_gradient: Vector3<f64>,
    /// Largest CFL number sum_k |u_k|max dt / h_k of a substep.
    pub max_cfl: f64,
    /// Largest viscous number nu dt sum_k 1/h_k^2 of a substep.
    pub max_viscous_number: f64,
    /// Solver of the pressure equation (`fluid.finite_volume.pressure_solver`).
    pub pressure_solver: PressureSolverKind,
    /// Coupling steps between a replacement of the fluid fraction and its use
    /// (`fluid.finite_volume.fluid_fraction_lag_steps`; 0: at once).
    pub fluid_fraction_lag_steps: u32,
}

impl FlowParams {
    /// Kinematic viscosity, m^2/s.
    pub fn nu(&self) -> f64 {
        self.viscosity / self.density
    }
}

/// The fields. Velocities on faces, pressure and fluid fraction at cells, all padded.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct FlowState {
    pub u: [Vec<f64>; 3],
    /// Pressure without the driving part G . x, Pa.
    pub p: Vec<f64>,
    /// Fluid volume fraction left by the particles, per cell (1 = no particles); written by
    /// [`crate::coupling::ParticleMapper`] in two-way coupling.
    pub eps: Vec<f64>,
    /// Momentum source from the particles on each velocity face, N/m^3.
    pub source: [Vec<f64>; 3],
    /// Bumped by whoever changes `eps`, so that the solvers rebuild what depends on it (and
    /// refactorise the pressure matrix) only then.
    pub coupling_revision: u64,
    /// Bumped by whoever changes `source`.
    pub source_revision: u64,
    /// Simulated time, s.
    pub time: f64,
}

impl FlowState {
    /// Fluid at rest with the boundary values in place.
    pub fn at_rest(grid: &FluidGrid) -> FlowState {
        let mut s = FlowState {
            u: core::array::from_fn(|c| grid.faces[c].fixed_value.clone()),
            p: vec![0.0; grid.cells.layout.len],
            eps: vec![1.0; grid.cells.layout.len],
            source: core::array::from_fn(|c| vec![0.0; grid.faces[c].layout.len]),
            coupling_revision: 0,
            source_revision: 0,
            time: 0.0,
        };
        s.fill_ghosts(grid);
        s
    }

    /// Refills every ghost from the real values.
    pub fn fill_ghosts(&mut self, grid: &FluidGrid) {
        self.fill_flow_ghosts(grid);
        grid.cells.scalar_ghosts.apply(&mut self.eps, 1.0);
    }

    /// Refills the ghosts of velocity and pressure.
    pub fn fill_flow_ghosts(&mut self, grid: &FluidGrid) {
        for c in 0..3 {
            grid.faces[c].ghosts.apply(&mut self.u[c], 1.0);
        }
        grid.cells.pressure_ghosts.apply(&mut self.p, 1.0);
    }

    /// Fluid fraction on each face: mean of the two cells (1 where eps = 1).
    pub fn face_fraction(&self, grid: &FluidGrid) -> [Vec<f64>; 3] {
        let mut out = Default::default();
        self.face_fraction_into(grid, &mut out);
        out
    }

    /// [`FlowState::face_fraction`] into `out`, reusing its memory.
    pub fn face_fraction_into(&self, grid: &FluidGrid, out: &mut [Vec<f64>; 3]) {
        let cl = &grid.cells.layout;
        for (c, out) in out.iter_mut().enumerate() {
            let f = &grid.faces[c];
            out.clear();
            out.resize(f.layout.len, 1.0);
            // The real faces row by row along x: face (i, j, k) lies between cells (i, j, k)
            // less one along c, and (i, j, k) (grid::FluidGrid::face_cells).
            let cs = cl.stride[c];
            let [nx, ny, nz] = f.layout.dims;
            for k in 0..nz as isize {
                for j in 0..ny as isize {
                    let p0 = f.layout.index([0, j, k]);
                    let r0 = cl.index([0, j, k]);
                    let (o, hi, lo) = (
                        &mut out[p0..p0 + nx],
                        &self.eps[r0..r0 + nx],
                        &self.eps[r0 - cs..r0 - cs + nx],
                    );
                    for i in 0..nx {
                        o[i] = 0.5 * (lo[i] + hi[i]);
                    }
                }
            }
            f.ghosts.apply_copy(out);
        }
    }
}

/// What one call of [`TransientSolver::advance`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepReport {
    pub substeps: u32,
    /// Substep length, s.
    pub dt_s: f64,
    /// CFL number sum_k |u_k|max dt / h_k of a substep (velocities at the start of the step).
    pub cfl: f64,
    /// Viscous number nu dt sum_k 1/h_k^2 of a substep.
    pub viscous_number: f64,
    /// Whether the pressure matrix was refactorised (its coefficients changed).
    pub refactorized: bool,
    /// Conjugate-gradient iterations of the pressure solves (0: direct solves with the factor).
    pub pressure_iterations: u32,
}

/// Wall time of the phases of the last [`TransientSolver::update_coupling_fields`] and
/// [`TransientSolver::advance`] (summed over its substeps), s: what `benches/step.rs` reports
/// per phase. Two clock reads per phase, nothing else.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseTimes {
    /// Face fractions, flux and pressure weights, the pressure matrix update (and any
    /// refactorisation) after a new fluid fraction or momentum source.
    pub coupling_update_s: f64,
    /// Waiting for a deferred factorisation's thread (`fluid_fraction_lag_steps`; not in
    /// `coupling_update_s`).
    pub factorization_wait_s: f64,
    /// The momentum predictor u* (three components and the wall links).
    pub predictor_s: f64,
    /// The divergence of u* and the pressure solve.
    pub pressure_s: f64,
    /// The correction of u and p and the ghosts.
    pub correction_s: f64,
}

/// What of a [`TransientSolver`] the next steps depend on beyond the [`FlowState`]: the fields
/// built at the last coupling update (which may lag the state by a mapping) and the scratch
/// fields whose untouched entries carry over between substeps, so that a resumed run continues
/// bit for bit.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct TransientCheckpoint {
    carried: Carried,
    pressure: PressureCheckpoint,
}

/// The fields of a [`TransientSolver`] that carry over from step to step: a checkpoint is
/// these, serialised, and the pressure solver's state.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Carried {
    /// `FlowState::coupling_revision` the coefficients below were built for.
    revision: u64,
    /// `FlowState::source_revision` the body acceleration was built for.
    source_revision: u64,
    face_fraction: [Vec<f64>; 3],
    /// open area * face fluid fraction, m^2.
    flux_weight: [Vec<f64>; 3],
    /// Body acceleration on each face, m/s^2: -G/rho + f_p / (eps_face rho).
    body: [Vec<f64>; 3],
    ustar: [Vec<f64>; 3],
    phi: Vec<f64>,
}

/// A replaced fluid fraction on its way into use (`FlowParams::fluid_fraction_lag_steps`): its
/// fields, built when the replacement was seen, while the pressure matrix of its weights is
/// factorised on a thread of its own.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Adoption {
    /// `FlowState::coupling_revision` of the fluid fraction.
    revision: u64,
    face_fraction: [Vec<f64>; 3],
    flux_weight: [Vec<f64>; 3],
    /// Coupling updates until it is adopted.
    steps_left: u32,
}

/// The transient solver: scratch fields and the pressure factorisation.
pub struct TransientSolver {
    pub params: FlowParams,
    pub pressure: PressureSolver,
    carried: Carried,
    /// A fluid fraction waiting to be adopted; and the buffers of the next (the last one's).
    adoption: Option<Adoption>,
    spare_adoption: Option<Adoption>,
    /// Whether a deferred factorisation runs on a thread of its own (else at once, in this
    /// one: the same bits, the tests compare both).
    pub background_factorization: bool,
    rhs: Vec<f64>,
    /// The distances the pressure weights divide by, per face (fixed per grid).
    distance: [Vec<f64>; 3],
    /// Scratch: the pressure weights of the last update.
    weights: [Vec<f64>; 3],
    /// The phases of the last update and step.
    pub times: PhaseTimes,
}

impl TransientSolver {
    pub fn new(
        grid: &FluidGrid,
        state: &FlowState,
        params: FlowParams,
    ) -> Result<Self, PressureError> {
        let face_fraction = state.face_fraction(grid);
        let distance = face_distances(grid);
        let mut weights = Default::default();
        face_weights_into(grid, &distance, &face_fraction, &mut weights);
        let pressure = PressureSolver::new(grid, &weights, params.pressure_solver)?;
        let flux_weight = flux_weights(grid, &face_fraction);
        let mut body = Default::default();
        body_acceleration(grid, state, &params, &face_fraction, &mut body);
        Ok(TransientSolver {
            params,
            pressure,
            carried: Carried {
                revision: state.coupling_revision,
                source_revision: state.source_revision,
                face_fraction,
                flux_weight,
                body,
                // Fixed nodes never change: u* keeps them from here on, only active nodes and
                // ghosts are rewritten.
                ustar: state.u.clone(),
                phi: vec![0.0; grid.cells.layout.len],
            },
            rhs: vec![0.0; grid.fluid_cell_count()],
            distance,
            weights,
            times: PhaseTimes::default(),
            adoption: None,
            spare_adoption: None,
            background_factorization: true,
        })
    }

    pub fn checkpoint(&self) -> TransientCheckpoint {
        let pressure = self.pressure.checkpoint();
        let pressure = match (&self.adoption, self.pressure.deferred_weights()) {
            (Some(a), Some(w)) => {
                PressureCheckpoint::Deferred(Box::new(pressure), Box::new(a.clone()), w.to_vec())
            }
            _ => pressure,
        };
        TransientCheckpoint {
            carried: self.carried.clone(),
            pressure,
        }
    }

    /// Takes the state of a checkpoint written by a solver of the same grid.
    pub fn restore(
        &mut self,
        grid: &FluidGrid,
        c: TransientCheckpoint,
    ) -> Result<(), PressureError> {
        match c.pressure {
            PressureCheckpoint::Deferred(pressure, adoption, weights) => {
                self.pressure.restore(grid, *pressure)?;
                self.pressure
                    .begin_deferred_flat(weights, self.background_factorization)?;
                self.adoption = Some(*adoption);
            }
            pressure => self.pressure.restore(grid, pressure)?,
        }
        self.carried = c.carried;
        Ok(())
    }

    /// Re-reads the particle fields of `state` (fluid fraction and momentum source) when its
    /// `coupling_revision` changed; refactorises the pressure matrix only if its coefficients
    /// changed. Returns whether it refactorised.
    pub fn update_coupling_fields(
        &mut self,
        grid: &FluidGrid,
        state: &FlowState,
    ) -> Result<bool, PressureError> {
        let t0 = std::time::Instant::now();
        self.times.factorization_wait_s = 0.0;
        let r = self.update_coupling_fields_untimed(grid, state);
        self.times.coupling_update_s = t0.elapsed().as_secs_f64() - self.times.factorization_wait_s;
        r
    }

    fn update_coupling_fields_untimed(
        &mut self,
        grid: &FluidGrid,
        state: &FlowState,
    ) -> Result<bool, PressureError> {
        if self.params.fluid_fraction_lag_steps > 0 {
            return self.update_lagged(grid, state);
        }
        let renewed = self.pressure.renew_if_slow()?;
        let eps_changed = state.coupling_revision != self.carried.revision;
        if !eps_changed && state.source_revision == self.carried.source_revision {
            return Ok(renewed);
        }
        self.carried.revision = state.coupling_revision;
        self.carried.source_revision = state.source_revision;
        if eps_changed {
            let c = &mut self.carried;
            state.face_fraction_into(grid, &mut c.face_fraction);
            flux_weights_into(grid, &c.face_fraction, &mut c.flux_weight);
        }
        body_acceleration(
            grid,
            state,
            &self.params,
            &self.carried.face_fraction,
            &mut self.carried.body,
        );
        if eps_changed {
            face_weights_into(
                grid,
                &self.distance,
                &self.carried.face_fraction,
                &mut self.weights,
            );
            let refactorized = self.pressure.update(grid, &self.weights)?;
            Ok(renewed || refactorized)
        } else {
            Ok(renewed)
        }
    }

    /// [`Self::update_coupling_fields`] with a lag of `fluid_fraction_lag_steps`: a replaced
    /// fluid fraction is seen here, its fields built and the factorisation of its pressure
    /// matrix started on a thread of its own; the current fields and factor keep serving until
    /// the lag's last update, which waits for the factorisation if it still runs and adopts
    /// both. A replacement that comes while one waits is taken after it. Which fluid fraction
    /// a step uses depends on step counts only, so the results do not depend on the threads.
    fn update_lagged(
        &mut self,
        grid: &FluidGrid,
        state: &FlowState,
    ) -> Result<bool, PressureError> {
        let mut adopted = false;
        if let Some(a) = &mut self.adoption {
            a.steps_left = a.steps_left.saturating_sub(1);
            if a.steps_left == 0 {
                let mut a = self.adoption.take().expect("checked above");
                let t0 = std::time::Instant::now();
                self.pressure.finish_deferred(grid)?;
                self.times.factorization_wait_s = t0.elapsed().as_secs_f64();
                let c = &mut self.carried;
                c.revision = a.revision;
                std::mem::swap(&mut c.face_fraction, &mut a.face_fraction);
                std::mem::swap(&mut c.flux_weight, &mut a.flux_weight);
                self.spare_adoption = Some(a);
                adopted = true;
            }
        }
        if self.adoption.is_none() && state.coupling_revision != self.carried.revision {
            let mut a = self.spare_adoption.take().unwrap_or_else(|| Adoption {
                revision: 0,
                face_fraction: Default::default(),
                flux_weight: Default::default(),
                steps_left: 0,
            });
            a.revision = state.coupling_revision;
            a.steps_left = self.params.fluid_fraction_lag_steps;
            state.face_fraction_into(grid, &mut a.face_fraction);
            flux_weights_into(grid, &a.face_fraction, &mut a.flux_weight);
            face_weights_into(grid, &self.distance, &a.face_fraction, &mut self.weights);
            self.pressure
                .begin_deferred(&self.weights, self.background_factorization)?;
            self.adoption = Some(a);
        }
        if adopted || state.source_revision != self.carried.source_revision {
            self.carried.source_revision = state.source_revision;
            body_acceleration(
                grid,
                state,
                &self.params,
                &self.carried.face_fraction,
                &mut self.carried.body,
            );
        }
        Ok(adopted)
    }

    /// sum_k |u_k|max / h_k (1/s) and sum_k |u_k|max^2 (m^2/s^2) over the active nodes.
    fn speeds(grid: &FluidGrid, state: &FlowState) -> (f64, f64) {
        let mut rate = 0.0;
        let mut speed2 = 0.0;
        for c in 0..3 {
            let mut m: f64 = 0.0;
            for &(a, b) in &grid.faces[c].spans {
                for v in &state.u[c][a as usize..b as usize] {
                    // Written so that it vectorises (maxpd); velocities are never NaN here.
                    let x = v.abs();
                    m = if x > m { x } else { m };
                }
            }
            rate += m / grid.h[c];
            speed2 += m * m;
        }
        (rate, speed2)
    }

    /// Largest stable substep for the current velocity, s: CFL, viscous number, and the
    /// forward-Euler central-advection bound dt < 2 nu / |u|^2 (von Neumann), each with the
    /// scene's margin.
    pub fn stable_dt(&self, grid: &FluidGrid, state: &FlowState) -> f64 {
        let (rate, speed2) = Self::speeds(grid, state);
        self.limit(grid, rate, speed2)
    }

    fn limit(&self, grid: &FluidGrid, rate: f64, speed2: f64) -> f64 {
        let nu = self.params.nu();
        let visc: f64 = nu * grid.h.iter().map(|h| 1.0 / (h * h)).sum::<f64>();
        let mut dt = self.params.max_viscous_number / visc;
        if rate > 0.0 {
            dt = dt.min(self.params.max_cfl / rate);
        }
        if speed2 > 0.0 {
            dt = dt.min(self.params.max_cfl * 2.0 * nu / speed2);
        }
        dt
    }

    /// Advances `state` by `dt` (one coupling step), in as many equal substeps as stability
    /// requires.
    /// Expects the ghosts of `state` filled (every constructor and solver leaves them so).
    pub fn advance(
        &mut self,
        grid: &FluidGrid,
        state: &mut FlowState,
        dt: f64,
    ) -> Result<StepReport, PressureError> {
        let (rate, speed2) = Self::speeds(grid, state);
        let substeps = (dt / self.limit(grid, rate, speed2)).ceil().max(1.0) as u32;
        let h = dt / substeps as f64;
        let mut pressure_iterations = 0;
        self.times.predictor_s = 0.0;
        self.times.pressure_s = 0.0;
        self.times.correction_s = 0.0;
        for _ in 0..substeps {
            self.substep(grid, state, h)?;
            pressure_iterations += self.pressure.last_cg_iterations();
        }
        Ok(StepReport {
            substeps,
            dt_s: h,
            cfl: h * rate,
            viscous_number: self.params.nu()
                * h
                * grid.h.iter().map(|x| 1.0 / (x * x)).sum::<f64>(),
            refactorized: false,
            pressure_iterations,
        })
    }

    /// One projection step of length dt. Expects (and leaves) the ghosts of `state` filled.
    pub fn substep(
        &mut self,
        grid: &FluidGrid,
        state: &mut FlowState,
        dt: f64,
    ) -> Result<(), PressureError> {
        let rho = self.params.density;
        let nu = self.params.nu();
        let t0 = std::time::Instant::now();
        let c = &mut self.carried;
        momentum_predictor::<0>(grid, state, dt, nu, rho, &c.body[0], &mut c.ustar[0]);
        momentum_predictor::<1>(grid, state, dt, nu, rho, &c.body[1], &mut c.ustar[1]);
        momentum_predictor::<2>(grid, state, dt, nu, rho, &c.body[2], &mut c.ustar[2]);
        // The divergence reads u* on the real faces and, across a periodic seam, on the ghost
        // face beyond the last cell along the normal: only those ghosts are needed.
        for c in 0..3 {
            grid.faces[c]
                .ghosts
                .copy_periodic_axis(&mut self.carried.ustar[c], c);
        }
        let t1 = std::time::Instant::now();
        self.times.predictor_s += (t1 - t0).as_secs_f64();
        // Pressure increment: M phi = -(rho / dt) D u*.
        divergence(
            grid,
            &self.carried.ustar,
            &self.carried.flux_weight,
            &mut self.rhs,
        );
        let scale = -rho / dt;
        for v in self.rhs.iter_mut() {
            *v *= scale;
        }
        self.pressure.solve(&mut self.rhs)?;
        let t2 = std::time::Instant::now();
        self.times.pressure_s += (t2 - t1).as_secs_f64();
        for (&cell, &x) in grid.cells.cell_of.iter().zip(&self.rhs) {
            self.carried.phi[cell as usize] = x;
            state.p[cell as usize] += x;
        }
        grid.cells.pressure_ghosts.apply(&mut self.carried.phi, 0.0);
        // Correction u = u* - dt/rho G phi on the active faces.
        for c in 0..3 {
            let f = &grid.faces[c];
            let k = dt / (rho * grid.h[c]);
            let cs = grid.cells.layout.stride[c];
            for &(a, b) in &f.spans {
                let (a, b) = (a as usize, b as usize);
                let (l0, _) = grid.face_cells(c, a);
                let len = b - a;
                let us = &self.carried.ustar[c][a..b];
                let pl = &self.carried.phi[l0..l0 + len];
                let pr = &self.carried.phi[l0 + cs..l0 + cs + len];
                for (((u, us), pl), pr) in state.u[c][a..b].iter_mut().zip(us).zip(pl).zip(pr) {
                    *u = us - k * (pr - pl);
                }
            }
        }
        state.fill_flow_ghosts(grid);
        state.time += dt;
        self.times.correction_s += t2.elapsed().as_secs_f64();
        Ok(())
    }

    /// max |D u| over cells divided by the largest face flux magnitude (round-off after a
    /// projection).
    pub fn relative_divergence(&mut self, grid: &FluidGrid, state: &FlowState) -> f64 {
        divergence(grid, &state.u, &self.carried.flux_weight, &mut self.rhs);
        let dmax = self.rhs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut fmax: f64 = 0.0;
        for c in 0..3 {
            for (w, u) in self.carried.flux_weight[c].iter().zip(&state.u[c]) {
                fmax = fmax.max((w * u).abs());
            }
        }
        if fmax > 0.0 {
            dmax / fmax
        } else {
            dmax
        }
    }

    pub fn flux_weight(&self) -> &[Vec<f64>; 3] {
        &self.carried.flux_weight
    }

    /// (u* - u^n) / dt of the momentum predictor as dt -> 0, per face (0 where not active): the
    /// explicit rate the steady assembly must reproduce (consistency checks).
    pub fn predictor_rate(&mut self, grid: &FluidGrid, state: &mut FlowState) -> [Vec<f64>; 3] {
        state.fill_flow_ghosts(grid);
        // Small enough that the point-implicit wall factor 1 + dt nu / (theta h^2) is 1 to
        // ~1e-9, large enough that the increment is far above the round-off of u.
        let dt = 1e-13;
        let (rho, nu) = (self.params.density, self.params.nu());
        momentum_predictor::<0>(
            grid,
            state,
            dt,
            nu,
            rho,
            &self.carried.body[0],
            &mut self.carried.ustar[0],
        );
        momentum_predictor::<1>(
            grid,
            state,
            dt,
            nu,
            rho,
            &self.carried.body[1],
            &mut self.carried.ustar[1],
        );
        momentum_predictor::<2>(
            grid,
            state,
            dt,
            nu,
            rho,
            &self.carried.body[2],
            &mut self.carried.ustar[2],
        );
        core::array::from_fn(|c| {
            let f = &grid.faces[c];
            let mut out = vec![0.0; f.layout.len];
            for &(a, b) in &f.spans {
                for i in a as usize..b as usize {
                    out[i] = (self.carried.ustar[c][i] - state.u[c][i]) / dt;
                }
            }
            out
        })
    }
}

/// -G/rho + f_p / (eps_face rho) per face, m/s^2, into `body` (refilled in place: this runs
/// every fluid step that particles exchange momentum).
fn body_acceleration(
    grid: &FluidGrid,
    state: &FlowState,
    params: &FlowParams,
    face_fraction: &[Vec<f64>; 3],
    body: &mut [Vec<f64>; 3],
) {
    for (c, body) in body.iter_mut().enumerate() {
        let drive = -params.driving_gradient[c] / params.density;
        let len = grid.faces[c].layout.len;
        let (source, fraction) = (&state.source[c][..len], &face_fraction[c][..len]);
        body.clear();
        // Zipped slices, no indexing: the divisions vectorise (this runs every coupling step).
        body.extend(
            source
                .iter()
                .zip(fraction)
                .map(|(s, f)| drive + s / (params.density * f)),
        );
    }
}

/// open area * face fluid fraction, m^2, per padded face.
pub fn flux_weights(grid: &FluidGrid, face_fraction: &[Vec<f64>; 3]) -> [Vec<f64>; 3] {
    let mut out = Default::default();
    flux_weights_into(grid, face_fraction, &mut out);
    out
}

/// [`flux_weights`] into `out`, reusing its memory.
fn flux_weights_into(grid: &FluidGrid, face_fraction: &[Vec<f64>; 3], out: &mut [Vec<f64>; 3]) {
    for ((w, f), e) in out.iter_mut().zip(&grid.faces).zip(face_fraction) {
        w.clear();
        w.extend(f.open_area.iter().zip(e).map(|(a, e)| a * e));
    }
}

/// Net outflow of every pressure cell, m^3/s: sum over its faces of weight * u (signed).
pub fn divergence(grid: &FluidGrid, u: &[Vec<f64>; 3], weight: &[Vec<f64>; 3], out: &mut [f64]) {
    let st: [usize; 3] = core::array::from_fn(|c| grid.faces[c].layout.stride[c]);
    for (o, lo) in out.iter_mut().zip(&grid.cells.low_face) {
        let mut d = 0.0;
        for c in 0..3 {
            let lo = lo[c] as usize;
            let hi = lo + st[c];
            d += weight[c][hi] * u[c][hi] - weight[c][lo] * u[c][lo];
        }
        *o = d;
    }
}

/// u* for the active nodes of component `C` (see the module doc, step 1); `out` keeps u^n on
/// the fixed nodes. The neighbour streams are sliced per run of active nodes so that the inner
/// loop has no bounds checks.
#[inline]
fn sl(v: &[f64], start: usize, len: usize) -> &[f64] {
    &v[start..start + len]
}

fn momentum_predictor<const C: usize>(
    grid: &FluidGrid,
    state: &FlowState,
    dt: f64,
    nu: f64,
    rho: f64,
    body: &[f64],
    out: &mut [f64],
) {
    let f = &grid.faces[C];
    let u = &state.u[C];
    let s = f.layout.stride;
    let ih2: [f64; 3] = grid.h.map(|h| 1.0 / (h * h));
    let i2h: [f64; 3] = grid.h.map(|h| 0.5 / h);
    let (d1, d2) = ((C + 1) % 3, (C + 2) % 3);
    let (l1, l2) = (&grid.faces[d1].layout, &grid.faces[d2].layout);
    let (v1, v2) = (&state.u[d1], &state.u[d2]);
    // The four faces of each tangential component around a C-face: (cell below along C,
    // face below along d), +C, +d, +C+d.
    let (a1c, a1d) = (l1.stride[C], l1.stride[d1]);
    let (a2c, a2d) = (l2.stride[C], l2.stride[d2]);
    let cs = grid.cells.layout.stride[C];
    let p = &state.p;
    let irh = 1.0 / (rho * grid.h[C]);
    for &(a, b) in &f.spans {
        let (a, b) = (a as usize, b as usize);
        let len = b - a;
        let r0 = f.layout.coords(a);
        let mut q = r0;
        q[C] -= 1;
        let j1 = l1.index(q);
        let j2 = l2.index(q);
        let (l0, _) = grid.face_cells(C, a);
        let (up, ue, uw) = (sl(u, a, len), sl(u, a + s[0], len), sl(u, a - s[0], len));
        let (un, us) = (sl(u, a + s[1], len), sl(u, a - s[1], len));
        let (ut, ub) = (sl(u, a + s[2], len), sl(u, a - s[2], len));
        let (v10, v11, v12, v13) = (
            sl(v1, j1, len),
            sl(v1, j1 + a1c, len),
            sl(v1, j1 + a1d, len),
            sl(v1, j1 + a1c + a1d, len),
        );
        let (v20, v21, v22, v23) = (
            sl(v2, j2, len),
            sl(v2, j2 + a2c, len),
            sl(v2, j2 + a2d, len),
            sl(v2, j2 + a2c + a2d, len),
        );
        let (pl, pr) = (sl(p, l0, len), sl(p, l0 + cs, len));
        let g = sl(body, a, len);
        let o = &mut out[a..b];
        for n in 0..len {
            let c0 = up[n];
            let lap = (ue[n] + uw[n] - 2.0 * c0) * ih2[0]
                + (un[n] + us[n] - 2.0 * c0) * ih2[1]
                + (ut[n] + ub[n] - 2.0 * c0) * ih2[2];
            let w1 = 0.25 * (v10[n] + v11[n] + v12[n] + v13[n]);
            let w2 = 0.25 * (v20[n] + v21[n] + v22[n] + v23[n]);
            // Advecting velocity along x, y, z: the own component along C, the averaged
            // tangential ones along d1 = C+1, d2 = C+2 (mod 3).
            let (ax, ay, az) = match C {
                0 => (c0, w1, w2),
                1 => (w2, c0, w1),
                _ => (w1, w2, c0),
            };
            let adv = ax * (ue[n] - uw[n]) * i2h[0]
                + ay * (un[n] - us[n]) * i2h[1]
                + az * (ut[n] - ub[n]) * i2h[2];
            let grad = (pr[n] - pl[n]) * irh;
            o[n] = c0 + dt * (nu * lap - adv - grad + g[n]);
        }
    }
    // No-slip links at the true wall distance, point-implicit (see grid::WallNode).
    for wn in &f.wall_nodes {
        let i = wn.node as usize;
        out[i] = (out[i] + dt * nu * wn.regular * u[i]) / (1.0 + dt * nu * wn.wall);
    }
}

/// Volume flux through one side of the box, m^3/s, positive out of the domain.
pub fn side_outflow(
    grid: &FluidGrid,
    weight: &[Vec<f64>; 3],
    u: &[Vec<f64>; 3],
    axis: usize,
    high: bool,
) -> f64 {
    let f = &grid.faces[axis];
    let idx = if high {
        f.layout.dims[axis] as isize - 1
    } else {
        0
    };
    let mut sum = 0.0;
    f.layout.for_each_in_plane(axis, idx, |r| {
        let p = f.layout.index(r);
        sum += weight[axis][p] * u[axis][p];
    });
    if high {
        sum
    } else {
        -sum
    }
}

/// Area-weighted mean pressure on one side, Pa (including the driving part G . x): the outlet
/// value on a pressure outlet, else the cell pressures extrapolated linearly to the face.
pub fn side_pressure(
    grid: &FluidGrid,
    state: &FlowState,
    params: &FlowParams,
    axis: usize,
    high: bool,
) -> f64 {
    if let Side::Outlet(p) = grid.sides[axis][usize::from(high)] {
        return p;
    }
    let cl = &grid.cells.layout;
    let f = &grid.faces[axis];
    let n = grid.n[axis] as isize;
    let (i0, i1) = if high { (n - 1, n - 2) } else { (0, 1) };
    let (mut sum, mut area) = (0.0, 0.0);
    cl.for_each_in_plane(axis, i0, |r| {
        let mut fr = r;
        if high {
            fr[axis] = f.layout.dims[axis] as isize - 1;
        }
        let a = f.open_area[f.layout.index(fr)];
        let p0 = cl.index(r);
        if a == 0.0 || grid.cells.unknown[p0] == crate::grid::NONE {
            return;
        }
        let mut r1 = r;
        r1[axis] = i1.clamp(0, n - 1);
        let p1 = cl.index(r1);
        let pp = if grid.cells.unknown[p1] != crate::grid::NONE && n > 1 {
            1.5 * state.p[p0] - 0.5 * state.p[p1]
        } else {
            state.p[p0]
        };
        let x = grid.face_position(axis, fr);
        let drive = params.driving_gradient.dot(&(x - grid.origin));
        sum += a * (pp + drive);
        area += a;
    });
    if area > 0.0 {
        sum / area
    } else {
        0.0
    }
}
