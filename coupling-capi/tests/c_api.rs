//! The C interface called as a C program calls it (through the same `extern "C"` functions),
//! against a Rust peer in the same process: the DEM role through a whole run, and the codes
//! and messages of its errors (coupling-protocol/PROTOCOL.md, "The C interface"). The fluid
//! role is exercised by the C example engine in tests/tests/c_engine.rs.

use cfddem_coupling::*;
use cfddem_scene::Scene;
use coupling_protocol::ports::resource_files;
use coupling_protocol::{
    EndpointConfig, FluidAtParticle, FluidEndpoint, FluidSample, Handshake, ParticleState, Role,
};
use std::ffi::{c_int, CStr, CString};
use std::path::Path;
use std::time::Duration;

/// Three free 20 um particles in water at rest, 5 coupling steps, short waits.
const SCENE: &str = r#"[run]
name = "capi"
end_time_s = 5e-5

[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
timeout_s = 5
connect_timeout_s = 5

[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001

[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 4
positions_m = [[0.0, 0.0, 1e-3], [1e-4, 0.0, 1e-3], [0.0, 1e-4, 1e-3]]
"#;

fn write_scene(dir: &Path, name: &str, text: &str) -> CString {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    CString::new(path.to_str().unwrap()).unwrap()
}

fn c(s: &str) -> CString {
    CString::new(s).unwrap()
}

fn last_error() -> String {
    // SAFETY: the library's last-error text is a NUL-terminated string, never null.
    unsafe { CStr::from_ptr(cfddem_last_error_message()) }
        .to_string_lossy()
        .into_owned()
}

/// Opens an endpoint of `role` on `scene` as a C engine would; the code and the endpoint.
fn open(role: c_int, scene: &CStr, run_id: &str) -> (c_int, *mut CfddemEndpoint) {
    let mut ep = std::ptr::null_mut();
    let run_id = c(run_id);
    let (name, version) = (c("capi-test"), c("0.1.0"));
    // SAFETY: valid strings and a valid out pointer.
    let rc = unsafe {
        cfddem_open(
            role,
            scene.as_ptr(),
            run_id.as_ptr(),
            f64::NAN,
            std::ptr::null(),
            name.as_ptr(),
            version.as_ptr(),
            &mut ep,
        )
    };
    (rc, ep)
}

/// The Rust fluid peer of a run: the scene's prescribed flow (at rest) for `steps` steps, then
/// `Stop`; with `vanish_at`, it drops its endpoint at that step instead.
fn rust_fluid(
    scene_path: &str,
    run_id: &str,
    capacity_offset: u64,
    vanish_at: Option<u64>,
) -> std::thread::JoinHandle<Result<(), String>> {
    let scene = Scene::load(Path::new(scene_path)).unwrap();
    let run_id = run_id.to_owned();
    std::thread::spawn(move || {
        let mut terms = scene.case_terms();
        terms.particle_capacity += capacity_offset;
        let config = EndpointConfig {
            run_id,
            handshake: Handshake::new(Role::Fluid, &terms, "rust-fluid", "0.1.0"),
            timeout: Duration::from_secs(5),
            connect_timeout: Duration::from_secs(5),
            slow_setup_advice: String::new(),
            record: None,
            replay: None,
        };
        let mut ep = FluidEndpoint::initialize(config).map_err(|e| e.to_string())?;
        let medium = scene.medium().unwrap();
        let dt = scene.coupling.dt_fluid_s;
        for n in 0..scene.coupling_steps() {
            let particles = ep.receive(|_, p| p.to_vec()).map_err(|e| e.to_string())?;
            if vanish_at == Some(n) {
                return Ok(());
            }
            let at = FluidAtParticle {
                velocity_m_s: [0.0; 3],
                fluid_fraction: 1.0,
                pressure_gradient_pa_m: [0.0; 3],
            };
            ep.send((n + 1) as f64 * dt, particles.len(), |i| {
                FluidSample::for_particle(&particles[i], at, &medium)
            })
            .map_err(|e| e.to_string())?;
            ep.advance();
        }
        ep.receive(|_, _| ()).map_err(|e| e.to_string())?;
        ep.finalize().map_err(|e| e.to_string())
    })
}

fn particles() -> Vec<ParticleState> {
    (0..3)
        .map(|i| ParticleState {
            id: 10 + i,
            position_m: [1e-4 * i as f64, 0.0, 1e-3],
            velocity_m_s: [0.0, 0.0, -1e-4 * (i + 1) as f64],
            radius_m: 10e-6,
            momentum_from_fluid_n_s: [0.0; 3],
        })
        .collect()
}

#[test]
fn the_version_is_the_header_constants() {
    assert_eq!(
        cfddem_capi_version(),
        CFDDEM_CAPI_VERSION_MAJOR << 16 | CFDDEM_CAPI_VERSION_MINOR
    );
}

/// The DEM role through a whole run with a Rust fluid: every answer has one sample per
/// particle in order, with Stokes drag K_D = 3 pi mu d and F = K_D (u - v) for fluid at rest
/// (PROTOCOL.md section 11.1), and the run ends with the fluid's Stop and no file left.
#[test]
fn a_dem_through_the_c_interface_plays_a_whole_run_with_a_rust_fluid() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "capi.toml", SCENE);
    let run_id = "capi-dem-run";
    let fluid = rust_fluid(scene.to_str().unwrap(), run_id, 0, None);
    let (rc, ep) = open(CFDDEM_ROLE_DEM, &scene, run_id);
    assert_eq!(rc, CFDDEM_OK, "{}", last_error());
    let mut info = CfddemCaseInfo::default();
    // SAFETY (all calls below): `ep` is a live endpoint, the buffers are as long as said.
    unsafe {
        assert_eq!(cfddem_case_info(ep, &mut info), CFDDEM_OK);
        assert_eq!(info.coupling_steps, 5);
        assert_eq!(info.particle_capacity, 4);
        assert_eq!(info.role, CFDDEM_ROLE_DEM as u32);
        assert_eq!(cfddem_connect(ep), CFDDEM_OK, "{}", last_error());
        let sent = particles();
        let mut samples = vec![FluidSample::default(); 4];
        let k_stokes = 3.0 * std::f64::consts::PI * 1e-3 * 20e-6;
        for _ in 0..info.coupling_steps {
            assert_eq!(
                cfddem_dem_send(ep, sent.as_ptr(), sent.len()),
                CFDDEM_OK,
                "{}",
                last_error()
            );
            let mut count = 0;
            let rc = cfddem_dem_receive(ep, samples.as_mut_ptr(), samples.len(), &mut count);
            assert_eq!(rc, CFDDEM_OK, "{}", last_error());
            assert_eq!(count, 3);
            for (s, p) in samples.iter().zip(&sent) {
                assert_eq!(s.id, p.id);
                assert!((s.drag_coefficient_n_s_m - k_stokes).abs() <= 1e-15 * k_stokes);
                let f = -k_stokes * p.velocity_m_s[2];
                assert!((s.drag_force_n[2] - f).abs() <= 1e-14 * f.abs(), "{s:?}");
            }
            assert_eq!(cfddem_advance(ep), CFDDEM_OK);
        }
        assert_eq!(cfddem_dem_send(ep, sent.as_ptr(), sent.len()), CFDDEM_OK);
        assert_eq!(cfddem_finalize(ep), CFDDEM_OK, "{}", last_error());
        // The fluid leaves first, so that this endpoint is the run's last and removes its
        // shared memory (PROTOCOL.md, Open point 8: two last leavers).
        fluid.join().unwrap().unwrap();
        assert_eq!(cfddem_close(ep), CFDDEM_OK);
    }
    assert!(resource_files(run_id).is_empty());
}

/// A peer that runs another scene (here: another particle capacity) is refused with
/// `CFDDEM_ERR_REFUSED` and both values; a peer that vanishes mid-run is `CFDDEM_ERR_PEER_LOST`.
#[test]
fn a_refusal_and_a_lost_peer_have_their_codes() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "capi.toml", SCENE);
    let fluid = rust_fluid(scene.to_str().unwrap(), "capi-refused", 1, None);
    let (rc, ep) = open(CFDDEM_ROLE_DEM, &scene, "capi-refused");
    assert_eq!(rc, CFDDEM_OK, "{}", last_error());
    // SAFETY: a live endpoint, closed once.
    unsafe {
        assert_eq!(cfddem_connect(ep), CFDDEM_ERR_REFUSED);
        let e = last_error();
        assert!(
            e.contains("particle capacity") && e.contains("has 4") && e.contains("has 5"),
            "{e}"
        );
        // The endpoint is ended: only close is left.
        assert_eq!(cfddem_advance(ep), CFDDEM_ERR_BAD_ARGUMENT);
        assert!(fluid.join().unwrap().is_err());
        assert_eq!(cfddem_close(ep), CFDDEM_OK);
    }

    let fluid = rust_fluid(scene.to_str().unwrap(), "capi-lost", 0, Some(2));
    let (rc, ep) = open(CFDDEM_ROLE_DEM, &scene, "capi-lost");
    assert_eq!(rc, CFDDEM_OK, "{}", last_error());
    let sent = particles();
    let mut samples = vec![FluidSample::default(); 4];
    let mut count = 0;
    // SAFETY: a live endpoint and buffers as long as said.
    let rc = unsafe {
        assert_eq!(cfddem_connect(ep), CFDDEM_OK, "{}", last_error());
        let mut rc = CFDDEM_OK;
        for _ in 0..3 {
            assert_eq!(cfddem_dem_send(ep, sent.as_ptr(), sent.len()), CFDDEM_OK);
            rc = cfddem_dem_receive(ep, samples.as_mut_ptr(), samples.len(), &mut count);
            if rc != CFDDEM_OK {
                break;
            }
            cfddem_advance(ep);
        }
        rc
    };
    assert_eq!(rc, CFDDEM_ERR_PEER_LOST, "{}", last_error());
    assert!(
        last_error().contains("peer rust-fluid 0.1.0 (fluid)"),
        "{}",
        last_error()
    );
    // SAFETY: a live endpoint, closed once.
    unsafe {
        assert_eq!(
            cfddem_abort(ep, c("capi-test: the fluid is gone").as_ptr()),
            CFDDEM_OK
        );
        fluid.join().unwrap().unwrap();
        assert_eq!(cfddem_close(ep), CFDDEM_OK);
    }
    for id in ["capi-refused", "capi-lost"] {
        assert!(resource_files(id).is_empty(), "{id}");
    }
}

/// Bad input from C is refused with its code and a message that names it, and the endpoint
/// is never left half-made.
#[test]
fn bad_arguments_are_refused_naming_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "capi.toml", SCENE);
    let quick = SCENE.replace("connect_timeout_s = 5", "connect_timeout_s = 0.2");
    let lonely = write_scene(dir.path(), "lonely.toml", &quick);
    let dry_text = "[run]\nname = \"dry\"\nend_time_s = 1e-6\n[coupling]\ndt_dem_s = 1e-7\n\
                    [particles]\ndiameter_m = 20e-6\ndensity_kg_m3 = 2600\ncapacity = 1\n";
    let dry = write_scene(dir.path(), "dry.toml", dry_text);
    let missing = c(dir.path().join("none.toml").to_str().unwrap());

    let (rc, ep) = open(3, &scene, "capi-bad");
    assert_eq!((rc, ep.is_null()), (CFDDEM_ERR_BAD_ARGUMENT, true));
    assert!(last_error().contains("role 3"), "{}", last_error());
    let (rc, _) = open(CFDDEM_ROLE_FLUID, &scene, "no_underscore");
    assert_eq!(rc, CFDDEM_ERR_BAD_ARGUMENT);
    assert!(last_error().contains("invalid run id"), "{}", last_error());
    let (rc, _) = open(CFDDEM_ROLE_FLUID, &missing, "capi-bad");
    assert_eq!(rc, CFDDEM_ERR_SCENE);
    assert!(last_error().contains("none.toml"), "{}", last_error());
    let (rc, _) = open(CFDDEM_ROLE_FLUID, &dry, "capi-bad");
    assert_eq!(rc, CFDDEM_ERR_SCENE);
    assert!(
        last_error().contains("no [fluid] section"),
        "{}",
        last_error()
    );
    // SAFETY: null pointers are what is being refused.
    unsafe {
        assert_eq!(
            cfddem_connect(std::ptr::null_mut()),
            CFDDEM_ERR_BAD_ARGUMENT
        );
        assert!(last_error().contains("endpoint is a null pointer"));
    }

    // No peer: the connect wait runs out.
    let (rc, ep) = open(CFDDEM_ROLE_FLUID, &lonely, "capi-lonely");
    assert_eq!(rc, CFDDEM_OK, "{}", last_error());
    let p = particles()[0];
    let mut s = FluidSample::default();
    // SAFETY: a live endpoint; the arrays hold 3 doubles.
    unsafe {
        let u = [0.0, 0.0, 0.0];
        assert_eq!(
            cfddem_fluid_sample(ep, &p, u.as_ptr(), 0.0, u.as_ptr(), &mut s),
            CFDDEM_ERR_BAD_ARGUMENT
        );
        assert!(
            last_error().contains("fluid_fraction = 0"),
            "{}",
            last_error()
        );
        let nan = [f64::NAN, 0.0, 0.0];
        assert_eq!(
            cfddem_fluid_sample(ep, &p, nan.as_ptr(), 1.0, u.as_ptr(), &mut s),
            CFDDEM_ERR_BAD_ARGUMENT
        );
        assert!(
            last_error().contains("fluid_velocity_m_s"),
            "{}",
            last_error()
        );
        assert_eq!(
            cfddem_dem_send(ep, std::ptr::null(), 0),
            CFDDEM_ERR_BAD_ARGUMENT
        );
        assert!(
            last_error().contains("for the dem role"),
            "{}",
            last_error()
        );
        let mut buf = vec![ParticleState::default(); 3];
        let mut count = 0;
        assert_eq!(
            cfddem_fluid_receive(ep, buf.as_mut_ptr(), buf.len(), &mut count),
            CFDDEM_ERR_BAD_ARGUMENT
        );
        assert!(last_error().contains("less than the particle capacity 4"));
        assert_eq!(cfddem_connect(ep), CFDDEM_ERR_TIMEOUT);
        assert!(
            last_error().contains("did not shake hands"),
            "{}",
            last_error()
        );
        assert_eq!(cfddem_close(ep), CFDDEM_OK);
    }
    // The last error is the calling thread's own.
    let other = std::thread::spawn(last_error).join().unwrap();
    assert_eq!(other, "");
    assert!(resource_files("capi-lonely").is_empty());
}
