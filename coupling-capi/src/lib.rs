//! The C interface to the coupling protocol (coupling-protocol/PROTOCOL.md, "The C
//! interface"): what a fluid or DEM engine written in C links against (a FLUENT UDF, an EDEM
//! coupling plug-in, Code_Saturne user sources) to take part in a run, `-lcfddem_coupling`
//! with `include/cfddem_coupling.h`, generated from this file by cbindgen (build.rs).
//!
//! It is a thin layer over [`coupling_protocol::endpoint`]: the C side names the scene file,
//! the run id and its role; the library loads the scene as the Rust engines do
//! (`cfddem_scene::Scene::load`, the case hash and handshake terms of `Scene::case_terms`),
//! so that the handshake with a Rust peer matches, and then drives the same endpoint in the
//! preCICE style: open, connect, receive / send, advance, finalize or abort, close.
//!
//! Every function returns an `int` status (`CFDDEM_OK` or a `CFDDEM_ERR_*` code) and leaves
//! the error's text for `cfddem_last_error_message`. No panic crosses the boundary: one is
//! caught and returned as `CFDDEM_ERR_INTERNAL`.
//!
//! The records are the protocol crate's own `#[repr(C)]` types ([`ParticleState`],
//! [`FluidSample`]), not copies: the header declares them from `coupling-protocol/src/messages.rs`
//! (as `CfddemParticleState`, `CfddemFluidSample`), whose test `layout_matches_protocol_md`
//! pins their byte layouts to PROTOCOL.md section 3.

use cfddem_scene::{FluidSolverKind, Scene, SceneError};
use coupling_protocol::{
    CouplingEndpoint, CouplingError, DemEndpoint, EndpointConfig, FluidAtParticle, FluidEndpoint,
    FluidSample, Handshake, Medium, OpenEndpoint, ParticleState, Role,
};
use std::cell::RefCell;
use std::ffi::{c_char, c_int, CStr, CString, OsStr};
use std::os::unix::ffi::OsStrExt;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::time::Duration;

/// Major version of this C interface. Bumped when a change breaks a program built against an
/// earlier header: a function removed or its signature changed, a struct's layout changed, a
/// code's meaning changed (coupling-protocol/PROTOCOL.md, "The C interface").
pub const CFDDEM_CAPI_VERSION_MAJOR: u32 = 1;
/// Minor version of this C interface. Bumped when something is added that an earlier program
/// does not see: a new function, a new error code, a new constant.
pub const CFDDEM_CAPI_VERSION_MINOR: u32 = 0;

/// Success.
pub const CFDDEM_OK: c_int = 0;
/// The peer is gone: it aborted (its reason is in the message), died, left without a stop
/// message, or stopped the run while this engine waited for data.
pub const CFDDEM_ERR_PEER_LOST: c_int = 1;
/// The handshake was refused: the peer runs another protocol version, another scene (case
/// hash), other time steps, end time or particle capacity. The message lists every
/// difference with both values. An `Abort` has been sent to the peer already.
pub const CFDDEM_ERR_REFUSED: c_int = 2;
/// A wait ran out: no peer shook hands within `coupling.connect_timeout_s`, or the peer sent
/// nothing for `coupling.timeout_s`.
pub const CFDDEM_ERR_TIMEOUT: c_int = 3;
/// The caller passed something this library cannot use: a null pointer, a string that is not
/// UTF-8, an invalid run id, a buffer smaller than the particle capacity, an answer that does
/// not match the message it answers, a call in the wrong state (e.g. `cfddem_fluid_receive`
/// on a DEM endpoint, or before `cfddem_connect`).
pub const CFDDEM_ERR_BAD_ARGUMENT: c_int = 4;
/// A failure inside the library or the transport: shared memory, the recording file, or a bug
/// (a panic, caught at the boundary).
pub const CFDDEM_ERR_INTERNAL: c_int = 5;
/// The peer broke the protocol: a message of the wrong step (a repeat, a gap, one from the
/// future), a wrong time stamp, an unknown control message.
pub const CFDDEM_ERR_PROTOCOL: c_int = 6;
/// SIGINT or SIGTERM arrived (the library's iceoryx2 node catches both while an endpoint is
/// open).
pub const CFDDEM_ERR_INTERRUPTED: c_int = 7;
/// The scene file cannot be read or is invalid (the message names the file, line and key, as
/// the Rust engines do), or it has no `[fluid]` section (a dry scene has no coupling). An
/// engine exits with status 2 for it, as for any bad input.
pub const CFDDEM_ERR_SCENE: c_int = 8;

/// The fluid role (PROTOCOL.md section 1.1): the time master; receives particle states,
/// answers with fluid samples, ends the run with `Stop`.
pub const CFDDEM_ROLE_FLUID: c_int = 1;
/// The DEM role: sends particle states, receives fluid samples, waits for the fluid's `Stop`.
pub const CFDDEM_ROLE_DEM: c_int = 2;

/// `fluid.solver = "prescribed-flow"`: the fluid velocity is the scene's `fluid.flow`
/// (`cfddem_prescribed_flow_velocity` evaluates it).
pub const CFDDEM_FLUID_PRESCRIBED_FLOW: u32 = 1;
/// `fluid.solver = "finite-volume"`: the scene asks for a computed flow.
pub const CFDDEM_FLUID_FINITE_VOLUME: u32 = 2;

/// An endpoint of a coupled run, opaque to C: created by `cfddem_open`, freed by
/// `cfddem_close`. Not thread-safe: call its functions from the thread that opened it only
/// (its iceoryx2 ports are of the single-threaded `ipc` variant).
pub struct CfddemEndpoint {
    scene: Scene,
    medium: Medium,
    role: Role,
    link: Link,
    /// Ids of the particles of the last `Particles` message the fluid received, in order: its
    /// answer must have one sample per particle in the same order (PROTOCOL.md section 3.3).
    received_ids: Vec<u64>,
    /// Whether the fluid has received the message of the current step and not answered it.
    awaiting_answer: bool,
}

/// Where an endpoint is in its life: ports open, connected to the peer, or ended.
enum Link {
    OpenFluid(OpenEndpoint<FluidSample, ParticleState>),
    OpenDem(OpenEndpoint<ParticleState, FluidSample>),
    Fluid(FluidEndpoint),
    Dem(DemEndpoint),
    /// After `cfddem_finalize`, `cfddem_abort` or a failed `cfddem_connect`.
    Ended,
}

/// What the scene gives an engine: its steps, its capacity, its fluid. Filled by
/// `cfddem_case_info`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CfddemCaseInfo {
    /// Coupling steps N of the run: round(`run.end_time_s` / `coupling.dt_fluid_s`). The fluid
    /// receives `Particles(0..=N)` and answers `Fluid(1..=N)` (PROTOCOL.md section 6.2).
    pub coupling_steps: u64,
    /// Coupling (fluid) step, seconds: `coupling.dt_fluid_s`.
    pub dt_fluid_s: f64,
    /// DEM step, seconds: `coupling.dt_dem_s`.
    pub dt_dem_s: f64,
    /// DEM steps per coupling step: `coupling.substeps`.
    pub substeps: u64,
    /// Simulated end time, seconds: `run.end_time_s`, after the end time given to `cfddem_open`.
    pub end_time_s: f64,
    /// Most particle records in one message: `particles.capacity`. A receive buffer holds at
    /// least this many.
    pub particle_capacity: u64,
    /// The case hash of the handshake (PROTOCOL.md section 5).
    pub case_hash: u64,
    /// Fluid density, kg/m^3: `fluid.density_kg_m3`.
    pub fluid_density_kg_m3: f64,
    /// Fluid dynamic viscosity, Pa s: `fluid.viscosity_pa_s`.
    pub fluid_viscosity_pa_s: f64,
    /// Gravity, m/s^2: `run.gravity_m_s2`.
    pub gravity_m_s2: [f64; 3],
    /// `fluid.solver`: `CFDDEM_FLUID_PRESCRIBED_FLOW` or `CFDDEM_FLUID_FINITE_VOLUME`.
    pub fluid_solver: u32,
    /// This endpoint's role: `CFDDEM_ROLE_FLUID` or `CFDDEM_ROLE_DEM`.
    pub role: u32,
}

// --- errors ------------------------------------------------------------------------------

/// A failed call: its code and the text `cfddem_last_error_message` gives.
struct Failure {
    code: c_int,
    message: String,
}

fn bad(message: impl Into<String>) -> Failure {
    Failure {
        code: CFDDEM_ERR_BAD_ARGUMENT,
        message: message.into(),
    }
}

impl From<CouplingError> for Failure {
    fn from(e: CouplingError) -> Self {
        let code = match &e {
            CouplingError::BadRunId(_)
            | CouplingError::BadWaitMode(_)
            | CouplingError::ForeignFile { .. }
            | CouplingError::CapacityExceeded { .. } => CFDDEM_ERR_BAD_ARGUMENT,
            CouplingError::Refused(_) => CFDDEM_ERR_REFUSED,
            CouplingError::NoPeer { .. }
            | CouplingError::PeerSettingUp { .. }
            | CouplingError::PeerTimeout { .. } => CFDDEM_ERR_TIMEOUT,
            CouplingError::PeerDied { .. }
            | CouplingError::PeerGone { .. }
            | CouplingError::PeerAborted { .. }
            | CouplingError::UnexpectedStop { .. } => CFDDEM_ERR_PEER_LOST,
            CouplingError::StepMismatch { .. }
            | CouplingError::Protocol(_)
            | CouplingError::ReplayDiverged(_)
            | CouplingError::Replay(_) => CFDDEM_ERR_PROTOCOL,
            CouplingError::Interrupted => CFDDEM_ERR_INTERRUPTED,
            CouplingError::Transport { .. } | CouplingError::Recording(_) => CFDDEM_ERR_INTERNAL,
        };
        Failure {
            code,
            message: e.to_string(),
        }
    }
}

impl From<SceneError> for Failure {
    fn from(e: SceneError) -> Self {
        Failure {
            code: CFDDEM_ERR_SCENE,
            message: e.to_string(),
        }
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(message: &str) {
    // A NUL inside the text would end the C string early: show it escaped.
    let text = CString::new(message.replace('\0', "\\0")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = text);
}

/// Runs `body`, turning its failure or panic into a status code and the thread's last error.
fn status(body: impl FnOnce() -> Result<(), Failure>) -> c_int {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => CFDDEM_OK,
        Ok(Err(failure)) => {
            set_last_error(&failure.message);
            failure.code
        }
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".to_owned());
            set_last_error(&format!(
                "internal error of cfddem_coupling (a bug, please report it): {what}"
            ));
            CFDDEM_ERR_INTERNAL
        }
    }
}

// --- arguments from C --------------------------------------------------------------------

/// The C string `ptr`, named `what` in errors; `None` for a null pointer when `optional`.
///
/// # Safety
/// `ptr` is null or points to a NUL-terminated string.
unsafe fn c_str<'a>(ptr: *const c_char, what: &str) -> Result<&'a CStr, Failure> {
    if ptr.is_null() {
        return Err(bad(format!("{what} is a null pointer")));
    }
    // SAFETY: non-null and NUL-terminated by the caller's contract.
    Ok(unsafe { CStr::from_ptr(ptr) })
}

/// # Safety
/// As [`c_str`].
unsafe fn utf8<'a>(ptr: *const c_char, what: &str) -> Result<&'a str, Failure> {
    // SAFETY: forwarded contract.
    let s = unsafe { c_str(ptr, what) }?;
    s.to_str()
        .map_err(|_| bad(format!("{what} {s:?} is not UTF-8")))
}

/// A path from C: any bytes but NUL (a Unix path need not be UTF-8).
///
/// # Safety
/// As [`c_str`].
unsafe fn path(ptr: *const c_char, what: &str) -> Result<PathBuf, Failure> {
    // SAFETY: forwarded contract.
    let s = unsafe { c_str(ptr, what) }?;
    Ok(PathBuf::from(OsStr::from_bytes(s.to_bytes())))
}

/// # Safety
/// `ptr` is null or valid for reads of `len` elements.
unsafe fn slice<'a, T>(ptr: *const T, len: usize, what: &str) -> Result<&'a [T], Failure> {
    if len == 0 {
        return Ok(&[]);
    }
    if ptr.is_null() {
        return Err(bad(format!("{what} is a null pointer for {len} records")));
    }
    // SAFETY: non-null, and valid for `len` reads by the caller's contract.
    Ok(unsafe { std::slice::from_raw_parts(ptr, len) })
}

/// # Safety
/// `ptr` is null or valid for reads of 3 doubles.
unsafe fn vec3(ptr: *const f64, what: &str) -> Result<[f64; 3], Failure> {
    // SAFETY: forwarded contract.
    let v = unsafe { slice(ptr, 3, what) }?;
    let v = [v[0], v[1], v[2]];
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(bad(format!("{what} = {v:?} is not finite")))
    }
}

/// # Safety
/// `ptr` is null or points to a live endpoint of `cfddem_open`, used by no other thread.
unsafe fn endpoint_mut<'a>(ptr: *mut CfddemEndpoint) -> Result<&'a mut CfddemEndpoint, Failure> {
    // SAFETY: a pointer from cfddem_open (a Box), not yet closed, by the caller's contract.
    unsafe { ptr.as_mut() }.ok_or_else(|| bad("endpoint is a null pointer"))
}

/// # Safety
/// As [`endpoint`].
unsafe fn endpoint_ref<'a>(ptr: *const CfddemEndpoint) -> Result<&'a CfddemEndpoint, Failure> {
    // SAFETY: as `endpoint`.
    unsafe { ptr.as_ref() }.ok_or_else(|| bad("endpoint is a null pointer"))
}

/// # Safety
/// `ptr` is null or valid for one write of `T`.
unsafe fn write_out<T>(ptr: *mut T, value: T, what: &str) -> Result<(), Failure> {
    if ptr.is_null() {
        return Err(bad(format!("{what} is a null pointer")));
    }
    // SAFETY: non-null, and valid for a write by the caller's contract.
    unsafe { ptr.write(value) };
    Ok(())
}

impl CfddemEndpoint {
    fn state(&self) -> &'static str {
        match self.link {
            Link::OpenFluid(_) | Link::OpenDem(_) => "open, not connected (call cfddem_connect)",
            Link::Fluid(_) | Link::Dem(_) => "connected",
            Link::Ended => "ended (finalized, aborted or failed to connect)",
        }
    }

    fn fluid(&mut self, call: &str) -> Result<&mut FluidEndpoint, Failure> {
        let state = self.state();
        match &mut self.link {
            Link::Fluid(ep) => Ok(ep),
            Link::Dem(_) | Link::OpenDem(_) => Err(bad(format!(
                "{call} is for the fluid role; this endpoint plays the dem role"
            ))),
            _ => Err(bad(format!("{call}: the endpoint is {state}"))),
        }
    }

    fn dem(&mut self, call: &str) -> Result<&mut DemEndpoint, Failure> {
        let state = self.state();
        match &mut self.link {
            Link::Dem(ep) => Ok(ep),
            Link::Fluid(_) | Link::OpenFluid(_) => Err(bad(format!(
                "{call} is for the dem role; this endpoint plays the fluid role"
            ))),
            _ => Err(bad(format!("{call}: the endpoint is {state}"))),
        }
    }

    fn capacity(&self) -> usize {
        self.scene.particles.capacity as usize
    }
}

// --- the functions -----------------------------------------------------------------------

/// This library's C interface version: `CFDDEM_CAPI_VERSION_MAJOR << 16 |
/// CFDDEM_CAPI_VERSION_MINOR`. A program checks at start-up that the major version equals the
/// one of the header it was built with, and that the minor version is at least the header's.
#[no_mangle]
pub extern "C" fn cfddem_capi_version() -> u32 {
    (CFDDEM_CAPI_VERSION_MAJOR << 16) | CFDDEM_CAPI_VERSION_MINOR
}

/// The text of the last error of a function of this library called on this thread (empty
/// when none failed yet): one line, as a Rust engine prints it after `<engine>: error: `.
/// The pointer stays valid until the next failing call on this thread; copy the text to keep
/// it. Never null.
#[no_mangle]
pub extern "C" fn cfddem_last_error_message() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// Loads the scene and opens this engine's side of the run: its iceoryx2 node and ports
/// (PROTOCOL.md section 2), without the handshake yet, so that an engine with a long set-up
/// (a mesh) is seen running by its peer meanwhile. Then `cfddem_connect`.
///
/// - `role`: `CFDDEM_ROLE_FLUID` or `CFDDEM_ROLE_DEM`.
/// - `scene_path`: the scene file (`--case`), loaded, validated and hashed as the Rust
///   engines do.
/// - `run_id`: the run id (`--run-id`), 1-40 characters of `A-Z a-z 0-9 -`.
/// - `end_time_s`: the `--end-time` override in seconds, or NaN to keep `run.end_time_s`.
/// - `record_path`: write every exchanged message to this file (`--record`, PROTOCOL.md
///   section 8), or NULL.
/// - `engine_name`, `engine_version`: this engine as the handshake names it (at most 32 and
///   16 bytes of UTF-8).
/// - `endpoint`: receives the new endpoint (NULL on failure); free it with `cfddem_close`.
///
/// # Safety
/// The strings are NUL-terminated (`record_path` may be NULL); `endpoint` is valid for a write.
#[no_mangle]
pub unsafe extern "C" fn cfddem_open(
    role: c_int,
    scene_path: *const c_char,
    run_id: *const c_char,
    end_time_s: f64,
    record_path: *const c_char,
    engine_name: *const c_char,
    engine_version: *const c_char,
    endpoint: *mut *mut CfddemEndpoint,
) -> c_int {
    status(|| {
        if endpoint.is_null() {
            return Err(bad(
                "endpoint (the pointer that receives it) is a null pointer",
            ));
        }
        // SAFETY: checked non-null; the caller gives a pointer valid for a write.
        unsafe { endpoint.write(std::ptr::null_mut()) };
        let role = match role {
            CFDDEM_ROLE_FLUID => Role::Fluid,
            CFDDEM_ROLE_DEM => Role::Dem,
            other => {
                return Err(bad(format!(
                    "role {other} is neither CFDDEM_ROLE_FLUID (1) nor CFDDEM_ROLE_DEM (2)"
                )))
            }
        };
        // SAFETY (all four): NUL-terminated strings by the caller's contract.
        let case = unsafe { path(scene_path, "scene_path") }?;
        let run_id = unsafe { utf8(run_id, "run_id") }?.to_owned();
        let name = unsafe { utf8(engine_name, "engine_name") }?;
        let version = unsafe { utf8(engine_version, "engine_version") }?;
        let record = match record_path.is_null() {
            true => None,
            // SAFETY: non-null and NUL-terminated by the caller's contract.
            false => Some(unsafe { path(record_path, "record_path") }?),
        };
        let mut scene = Scene::load(&case)?;
        if !end_time_s.is_nan() {
            scene = scene.with_end_time(end_time_s, &case)?;
        }
        let Some(medium) = scene.medium() else {
            return Err(Failure {
                code: CFDDEM_ERR_SCENE,
                message: format!(
                    "{}: the scene has no [fluid] section: a dry scene runs the DEM engine alone, with no coupling",
                    case.display()
                ),
            });
        };
        let config = EndpointConfig {
            run_id,
            handshake: Handshake::new(role, &scene.case_terms(), name, version),
            timeout: Duration::from_secs_f64(scene.coupling.timeout_s),
            connect_timeout: Duration::from_secs_f64(scene.coupling.connect_timeout_s),
            slow_setup_advice: scene.slow_setup_advice(),
            record,
            replay: None,
        };
        let link = match role {
            Role::Fluid => Link::OpenFluid(CouplingEndpoint::open(config)?),
            Role::Dem => Link::OpenDem(CouplingEndpoint::open(config)?),
        };
        let opened = Box::new(CfddemEndpoint {
            scene,
            medium,
            role,
            link,
            received_ids: Vec::new(),
            awaiting_answer: false,
        });
        // SAFETY: checked non-null above.
        unsafe { endpoint.write(Box::into_raw(opened)) };
        Ok(())
    })
}

/// Fills `info` with what the endpoint's scene says about the run (`CfddemCaseInfo`). Works
/// in any state of the endpoint.
///
/// # Safety
/// `endpoint` comes from `cfddem_open` and is not closed; `info` is valid for a write.
#[no_mangle]
pub unsafe extern "C" fn cfddem_case_info(
    endpoint: *const CfddemEndpoint,
    info: *mut CfddemCaseInfo,
) -> c_int {
    status(|| {
        // SAFETY: the caller's contract.
        let ep = unsafe { endpoint_ref(endpoint) }?;
        let terms = ep.scene.case_terms();
        let fluid_solver = match ep.scene.fluid.as_ref().map(|f| f.solver) {
            Some(FluidSolverKind::FiniteVolume) => CFDDEM_FLUID_FINITE_VOLUME,
            _ => CFDDEM_FLUID_PRESCRIBED_FLOW,
        };
        let value = CfddemCaseInfo {
            coupling_steps: ep.scene.coupling_steps(),
            dt_fluid_s: terms.dt_fluid_s,
            dt_dem_s: terms.dt_dem_s,
            substeps: terms.substeps,
            end_time_s: terms.end_time_s,
            particle_capacity: terms.particle_capacity,
            case_hash: terms.case_hash,
            fluid_density_kg_m3: ep.medium.density_kg_m3,
            fluid_viscosity_pa_s: ep.medium.viscosity_pa_s,
            gravity_m_s2: ep.scene.run.gravity_m_s2,
            fluid_solver,
            role: ep.role as u32,
        };
        // SAFETY: the caller's contract.
        unsafe { write_out(info, value, "info") }
    })
}

/// The scene's prescribed flow `fluid.flow` (uniform or shear, PROTOCOL.md section 11.1) at
/// `position_m` (3 doubles, m), written to `velocity_m_s` (3 doubles, m/s). Refused with
/// `CFDDEM_ERR_BAD_ARGUMENT` when the scene's `fluid.solver` is not `prescribed-flow`.
///
/// # Safety
/// `endpoint` comes from `cfddem_open` and is not closed; `position_m` is valid for reading
/// 3 doubles, `velocity_m_s` for writing 3.
#[no_mangle]
pub unsafe extern "C" fn cfddem_prescribed_flow_velocity(
    endpoint: *const CfddemEndpoint,
    position_m: *const f64,
    velocity_m_s: *mut f64,
) -> c_int {
    status(|| {
        // SAFETY (both): the caller's contract.
        let ep = unsafe { endpoint_ref(endpoint) }?;
        let x = unsafe { vec3(position_m, "position_m") }?;
        let fluid = ep
            .scene
            .fluid
            .as_ref()
            .expect("a dry scene is refused at open");
        if fluid.solver != FluidSolverKind::PrescribedFlow {
            return Err(bad(
                "`fluid.solver` = \"finite-volume\": the scene has no prescribed flow to sample (set fluid.solver = \"prescribed-flow\")",
            ));
        }
        let u = fluid.flow.velocity_at(&x);
        if velocity_m_s.is_null() {
            return Err(bad("velocity_m_s is a null pointer"));
        }
        // SAFETY: non-null, valid for 3 writes by the caller's contract.
        unsafe { std::ptr::copy_nonoverlapping(u.as_ptr(), velocity_m_s, 3) };
        Ok(())
    })
}

/// Shakes hands with the peer (PROTOCOL.md section 4): publishes this engine's handshake,
/// waits up to `coupling.connect_timeout_s` for the peer's and checks it. On a refusal
/// (`CFDDEM_ERR_REFUSED`) the peer has been told why. After a failure the endpoint is ended:
/// only `cfddem_close` is left to call.
///
/// # Safety
/// `endpoint` comes from `cfddem_open` and is not closed.
#[no_mangle]
pub unsafe extern "C" fn cfddem_connect(endpoint: *mut CfddemEndpoint) -> c_int {
    status(|| {
        // SAFETY: the caller's contract.
        let ep = unsafe { endpoint_mut(endpoint) }?;
        let state = ep.state();
        ep.link = match std::mem::replace(&mut ep.link, Link::Ended) {
            Link::OpenFluid(open) => Link::Fluid(open.connect()?),
            Link::OpenDem(open) => Link::Dem(open.connect()?),
            other => {
                ep.link = other;
                return Err(bad(format!("cfddem_connect: the endpoint is {state}")));
            }
        };
        Ok(())
    })
}

/// Fluid role: waits for the DEM's `Particles` message of the current step n and copies its
/// records into `particles`, their number into `count`. `capacity` is the length of
/// `particles` and must be at least the scene's `particles.capacity`
/// (`CfddemCaseInfo.particle_capacity`), so that no message can be cut. Answer it with
/// `cfddem_fluid_send` (except at the last step N), then `cfddem_advance`.
///
/// # Safety
/// `endpoint` comes from `cfddem_open` and is not closed; `particles` is valid for writing
/// `capacity` records; `count` is valid for a write.
#[no_mangle]
pub unsafe extern "C" fn cfddem_fluid_receive(
    endpoint: *mut CfddemEndpoint,
    particles: *mut ParticleState,
    capacity: usize,
    count: *mut usize,
) -> c_int {
    status(|| {
        // SAFETY: the caller's contract.
        let ep = unsafe { endpoint_mut(endpoint) }?;
        let needed = ep.capacity();
        if capacity < needed {
            return Err(bad(format!(
                "cfddem_fluid_receive: the buffer holds {capacity} records, less than the particle capacity {needed} (particles.capacity)"
            )));
        }
        if particles.is_null() || count.is_null() {
            return Err(bad(
                "cfddem_fluid_receive: particles or count is a null pointer",
            ));
        }
        let mut ids = std::mem::take(&mut ep.received_ids);
        let received = ep.fluid("cfddem_fluid_receive")?.receive(|_, records| {
            // The endpoint refuses a message beyond the capacity the handshake agreed, so
            // it fits: `capacity >= needed` was checked above.
            let n = records.len().min(capacity);
            // SAFETY: `particles` is valid for `capacity` writes by the caller's contract,
            // and does not overlap the received sample (iceoryx2's shared memory).
            unsafe { std::ptr::copy_nonoverlapping(records.as_ptr(), particles, n) };
            ids.clear();
            ids.extend(records[..n].iter().map(|p| p.id));
            n
        });
        ep.received_ids = ids;
        let n = received?;
        ep.awaiting_answer = true;
        // SAFETY: checked non-null; the caller's contract.
        unsafe { count.write(n) };
        Ok(())
    })
}

/// Fluid role: sends the answer `Fluid(n + 1)` to the `Particles(n)` message just received:
/// `count` samples, one per particle of that message in the same order, each with its
/// particle's id (PROTOCOL.md section 3.3; refused with `CFDDEM_ERR_BAD_ARGUMENT` otherwise,
/// before anything is sent). The time stamp is (n + 1) `coupling.dt_fluid_s`.
///
/// # Safety
/// `endpoint` comes from `cfddem_open` and is not closed; `samples` is valid for reading
/// `count` records (it may be NULL when `count` is 0).
#[no_mangle]
pub unsafe extern "C" fn cfddem_fluid_send(
    endpoint: *mut CfddemEndpoint,
    samples: *const FluidSample,
    count: usize,
) -> c_int {
    status(|| {
        // SAFETY (both): the caller's contract.
        let ep = unsafe { endpoint_mut(endpoint) }?;
        let samples = unsafe { slice(samples, count, "samples") }?;
        ep.fluid("cfddem_fluid_send")?;
        if !ep.awaiting_answer {
            return Err(bad(
                "cfddem_fluid_send: no Particles message of this step to answer (cfddem_fluid_receive first, one answer per step)",
            ));
        }
        let in_order = samples.len() == ep.received_ids.len()
            && samples
                .iter()
                .zip(&ep.received_ids)
                .all(|(s, id)| s.id == *id);
        if !in_order {
            return Err(bad(format!(
                "cfddem_fluid_send: {} samples for the {} particles received, or ids out of order: one sample per particle, in the received order",
                samples.len(),
                ep.received_ids.len()
            )));
        }
        // Stamped as the Rust engines stamp it, so that a recording replays bit for bit.
        let dt = ep.scene.coupling.dt_fluid_s;
        let fluid = ep.fluid("cfddem_fluid_send")?;
        let time_s = (fluid.step() + 1) as f64 * dt;
        fluid.send(time_s, samples.len(), |i| samples[i])?;
        ep.awaiting_answer = false;
        Ok(())
    })
}

/// DEM role: sends the `Particles(n)` message of the current step n: `count` records, at most
/// the particle capacity (PROTOCOL.md sections 3.2 and 6.2). The time stamp is
/// n `coupling.dt_fluid_s`.
///
/// # Safety
/// `endpoint` comes from `cfddem_open` and is not closed; `particles` is valid for reading
/// `count` records (it may be NULL when `count` is 0).
#[no_mangle]
pub unsafe extern "C" fn cfddem_dem_send(
    endpoint: *mut CfddemEndpoint,
    particles: *const ParticleState,
    count: usize,
) -> c_int {
    status(|| {
        // SAFETY (both): the caller's contract.
        let ep = unsafe { endpoint_mut(endpoint) }?;
        let particles = unsafe { slice(particles, count, "particles") }?;
        let dt = ep.scene.coupling.dt_fluid_s;
        let dem = ep.dem("cfddem_dem_send")?;
        let time_s = dem.step() as f64 * dt;
        dem.send(time_s, particles.len(), |i| particles[i])?;
        Ok(())
    })
}

/// DEM role: waits for the fluid's answer `Fluid(n + 1)` and copies its samples into
/// `samples`, their number into `count` (one per particle sent, in order; the library does
/// not check it). `capacity` is the length of `samples`, at least the particle capacity.
///
/// # Safety
/// `endpoint` comes from `cfddem_open` and is not closed; `samples` is valid for writing
/// `capacity` records; `count` is valid for a write.
#[no_mangle]
pub unsafe extern "C" fn cfddem_dem_receive(
    endpoint: *mut CfddemEndpoint,
    samples: *mut FluidSample,
    capacity: usize,
    count: *mut usize,
) -> c_int {
    status(|| {
        // SAFETY: the caller's contract.
        let ep = unsafe { endpoint_mut(endpoint) }?;
        let needed = ep.capacity();
        if capacity < needed {
            return Err(bad(format!(
                "cfddem_dem_receive: the buffer holds {capacity} records, less than the particle capacity {needed} (particles.capacity)"
            )));
        }
        if samples.is_null() || count.is_null() {
            return Err(bad(
                "cfddem_dem_receive: samples or count is a null pointer",
            ));
        }
        let n = ep.dem("cfddem_dem_receive")?.receive(|_, records| {
            let n = records.len().min(capacity);
            // SAFETY: `samples` is valid for `capacity` writes by the caller's contract.
            unsafe { std::ptr::copy_nonoverlapping(records.as_ptr(), samples, n) };
            n
        })?;
        // SAFETY: checked non-null; the caller's contract.
        unsafe { count.write(n) };
        Ok(())
    })
}

/// Builds the sample of one particle as every fluid engine of the project does
/// (`FluidSample::for_particle`, paper eqs. 19-22): the drag coefficient K_D of the scene's
/// `coupling.drag_law` at the slip |u - v| with the scene's fluid density and viscosity and the
/// local fluid fraction, and the drag K_D (u - v).
///
/// - `particle`: the record received;
/// - `fluid_velocity_m_s`: u at the particle's centre (3 doubles, m/s);
/// - `fluid_fraction`: in (0, 1], 1 in free fluid;
/// - `pressure_gradient_pa_m`: without the hydrostatic part (3 doubles, Pa/m);
/// - `sample`: receives the sample.
///
/// Values that are not finite, or a fraction outside (0, 1], are refused with
/// `CFDDEM_ERR_BAD_ARGUMENT` naming the argument.
///
/// # Safety
/// `endpoint` comes from `cfddem_open` and is not closed; the pointers are valid for what
/// they point to (`sample` for a write).
#[no_mangle]
pub unsafe extern "C" fn cfddem_fluid_sample(
    endpoint: *const CfddemEndpoint,
    particle: *const ParticleState,
    fluid_velocity_m_s: *const f64,
    fluid_fraction: f64,
    pressure_gradient_pa_m: *const f64,
    sample: *mut FluidSample,
) -> c_int {
    status(|| {
        // SAFETY (all): the caller's contract.
        let ep = unsafe { endpoint_ref(endpoint) }?;
        let p = unsafe { particle.as_ref() }.ok_or_else(|| bad("particle is a null pointer"))?;
        let velocity_m_s = unsafe { vec3(fluid_velocity_m_s, "fluid_velocity_m_s") }?;
        let pressure_gradient_pa_m =
            unsafe { vec3(pressure_gradient_pa_m, "pressure_gradient_pa_m") }?;
        if !(fluid_fraction > 0.0 && fluid_fraction <= 1.0) {
            return Err(bad(format!(
                "fluid_fraction = {fluid_fraction} is not in (0, 1]"
            )));
        }
        let at = FluidAtParticle {
            velocity_m_s,
            fluid_fraction,
            pressure_gradient_pa_m,
        };
        let value = FluidSample::for_particle(p, at, &ep.medium);
        // SAFETY: the caller's contract.
        unsafe { write_out(sample, value, "sample") }
    })
}

/// Moves on to the next coupling step (n -> n + 1), after the step's messages: the fluid
/// after its `cfddem_fluid_send`, the DEM after its `cfddem_dem_receive`.
///
/// # Safety
/// `endpoint` comes from `cfddem_open` and is not closed.
#[no_mangle]
pub unsafe extern "C" fn cfddem_advance(endpoint: *mut CfddemEndpoint) -> c_int {
    status(|| {
        // SAFETY: the caller's contract.
        let ep = unsafe { endpoint_mut(endpoint) }?;
        if ep.awaiting_answer {
            return Err(bad(
                "cfddem_advance: the Particles message of this step is not answered yet (cfddem_fluid_send first)",
            ));
        }
        match &mut ep.link {
            Link::Fluid(fluid) => fluid.advance(),
            Link::Dem(dem) => dem.advance(),
            _ => {
                return Err(bad(format!(
                    "cfddem_advance: the endpoint is {}",
                    ep.state()
                )))
            }
        }
        Ok(())
    })
}

/// Ends the run in order (PROTOCOL.md section 6.2): the fluid, after it received
/// `Particles(N)`, sends `Stop`; the DEM, after it sent `Particles(N)`, waits for it. Flushes
/// the recording. The endpoint is ended afterwards, whatever the result: `cfddem_close` it.
///
/// # Safety
/// `endpoint` comes from `cfddem_open` and is not closed.
#[no_mangle]
pub unsafe extern "C" fn cfddem_finalize(endpoint: *mut CfddemEndpoint) -> c_int {
    status(|| {
        // SAFETY: the caller's contract.
        let ep = unsafe { endpoint_mut(endpoint) }?;
        let state = ep.state();
        match std::mem::replace(&mut ep.link, Link::Ended) {
            Link::Fluid(fluid) => fluid.finalize()?,
            Link::Dem(dem) => dem.finalize()?,
            other => {
                ep.link = other;
                return Err(bad(format!("cfddem_finalize: the endpoint is {state}")));
            }
        }
        Ok(())
    })
}

/// Gives up the run: sends `Abort` with `reason` (UTF-8, cut to 240 bytes; NULL for none) to
/// the peer, which stops with that reason (PROTOCOL.md section 7.2), and keeps what was
/// recorded. An engine calls it after any error past `cfddem_open`, its own or this library's
/// (prefix the reason with the engine's name, as `<engine>: <message>`). Works before and after
/// `cfddem_connect`; on an ended endpoint it does nothing. The endpoint is ended afterwards.
///
/// # Safety
/// `endpoint` comes from `cfddem_open` and is not closed; `reason` is NULL or NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn cfddem_abort(
    endpoint: *mut CfddemEndpoint,
    reason: *const c_char,
) -> c_int {
    status(|| {
        // SAFETY (both): the caller's contract.
        let ep = unsafe { endpoint_mut(endpoint) }?;
        let reason = match reason.is_null() {
            true => String::new(),
            false => unsafe { c_str(reason, "reason") }?
                .to_string_lossy()
                .into_owned(),
        };
        match std::mem::replace(&mut ep.link, Link::Ended) {
            Link::OpenFluid(open) => open.abort(&reason),
            Link::OpenDem(open) => open.abort(&reason),
            Link::Fluid(fluid) => fluid.abort(&reason),
            Link::Dem(dem) => dem.abort(&reason),
            Link::Ended => {}
        }
        Ok(())
    })
}

/// Frees the endpoint: closes its ports and node and, as the last engine of the run, removes
/// the run's shared memory (PROTOCOL.md section 7.6). Closing an endpoint that is still
/// connected, without `cfddem_finalize` or `cfddem_abort`, leaves the peer to find this engine
/// gone. NULL is accepted and does nothing. The pointer must not be used afterwards.
///
/// # Safety
/// `endpoint` is NULL or comes from `cfddem_open` and is not closed yet.
#[no_mangle]
pub unsafe extern "C" fn cfddem_close(endpoint: *mut CfddemEndpoint) -> c_int {
    status(|| {
        if !endpoint.is_null() {
            // SAFETY: a Box from cfddem_open, freed once by the caller's contract.
            drop(unsafe { Box::from_raw(endpoint) });
        }
        Ok(())
    })
}
