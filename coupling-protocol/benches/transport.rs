//! Coupling transport benchmark: the round trip of ONE coupling step's messages
//! (`Particles(n)` DEM -> fluid, `Fluid(n+1)` fluid -> DEM) for N particles, over
//!
//! 1. iceoryx2 shared memory, through the project's real [`CouplingEndpoint`]
//!    (`DemEndpoint` here, `FluidEndpoint` in a second process), and
//! 2. a Unix-domain stream socket carrying the same messages serialized with bincode 2
//!    (`config::standard()`), each as a length-prefixed frame, also between two processes.
//!
//! Run with `cargo bench -p coupling-protocol --bench transport`. The binary re-executes itself
//! (`std::env::current_exe`) with `CFDDEM_TRANSPORT_BENCH_ROLE` set to play the peer (echo)
//! role. `CFDDEM_TRANSPORT_BENCH_SIZES=1000,10000` restricts the particle counts.
//!
//! Both transports do the same work per round trip:
//! - DEM: builds N `ParticleState`s (`particle(i, k)`), sends them, receives N `FluidSample`s and
//!   reads every one of them (`Checksum`), verifying the echoed ids.
//! - fluid/echo: gets the N particles into a `Vec<ParticleState>` (iceoryx2: one memcpy out of
//!   the shared-memory sample; UDS: bincode decode out of the socket buffer) and answers with
//!   `sample(&p)` for every particle (uniform flow + Stokes drag, as the prescribed-flow engine
//!   does), written in place into the loaned sample (iceoryx2) or into a Vec that is encoded
//!   and written to the socket (UDS).
//!
//! Every round trip is timed individually, from just before the DEM builds its message to just
//! after it has read the whole answer; the report is the median.

use bincode::config::standard;
use coupling_protocol::drag::DragLaw;
use coupling_protocol::{
    CaseTerms, CouplingError, DemEndpoint, EndpointConfig, FluidAtParticle, FluidEndpoint,
    FluidSample, Handshake, Medium, ParticleState, Role,
};
use std::hint::black_box;
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

const ROLE_ENV: &str = "CFDDEM_TRANSPORT_BENCH_ROLE";
const N_ENV: &str = "CFDDEM_TRANSPORT_BENCH_N";
const STEPS_ENV: &str = "CFDDEM_TRANSPORT_BENCH_STEPS";
const ADDR_ENV: &str = "CFDDEM_TRANSPORT_BENCH_ADDR";
const SIZES_ENV: &str = "CFDDEM_TRANSPORT_BENCH_SIZES";

const ROLE_ICEORYX2_FLUID: &str = "iceoryx2-fluid";
const ROLE_UDS_ECHO: &str = "uds-echo";

/// Coupling step of the synthetic scene, seconds. 1 s makes `end_time_s` = the step count.
const DT_FLUID_S: f64 = 1.0;
const FLUID_VELOCITY_M_S: [f64; 3] = [1e-3, 0.0, 0.0];
const FLUID_DENSITY_KG_M3: f64 = 998.2;
const FLUID_VISCOSITY_PA_S: f64 = 1e-3;

/// Raw `repr(C)` sizes of one record of each message (pinned by `layout_matches_protocol_md`).
const PARTICLE_BYTES: usize = size_of::<ParticleState>();
const SAMPLE_BYTES: usize = size_of::<FluidSample>();

/// (N, warm-up round trips, timed round trips): a few seconds per size at most.
const PLAN: [(usize, usize, usize); 4] = [
    (1_000, 200, 2000),
    (10_000, 50, 500),
    (100_000, 6, 60),
    (1_000_000, 3, 12),
];

type BoxError = Box<dyn std::error::Error>;

fn main() {
    if let Ok(role) = std::env::var(ROLE_ENV) {
        if let Err(e) = peer_main(&role) {
            eprintln!("transport bench peer ({role}): {e}");
            std::process::exit(1);
        }
        return;
    }
    if let Err(e) = bench_main() {
        eprintln!("transport bench: {e}");
        std::process::exit(1);
    }
}

// ---------------------------------------------------------------------------------------------
// The work both transports do.

/// The i-th synthetic particle of round trip k.
#[inline]
fn particle(i: usize, k: usize) -> ParticleState {
    let x = i as f64 * 1e-6;
    ParticleState {
        id: i as u64,
        position_m: [x, 0.5 * x, 1e-3],
        velocity_m_s: [0.0, 0.0, -1e-4 * (1 + (k & 7)) as f64],
        radius_m: 10e-6,
        momentum_from_fluid_n_s: [0.0; 3],
    }
}

/// The fluid's answer for one particle: uniform flow, Stokes drag (like `prescribed-flow`).
#[inline]
fn sample(p: &ParticleState) -> FluidSample {
    let at = FluidAtParticle {
        velocity_m_s: FLUID_VELOCITY_M_S,
        fluid_fraction: 1.0,
        pressure_gradient_pa_m: [0.0; 3],
    };
    let medium = Medium {
        density_kg_m3: FLUID_DENSITY_KG_M3,
        viscosity_pa_s: FLUID_VISCOSITY_PA_S,
        drag_law: DragLaw::Stokes,
    };
    FluidSample::for_particle(p, at, &medium)
}

/// What the DEM reads from every sample it receives, so that nothing is optimised away.
#[derive(Default, Clone, Copy)]
struct Checksum {
    ids: u64,
    drag_z: f64,
}

fn checksum(samples: &[FluidSample]) -> Checksum {
    let mut c = Checksum::default();
    for s in samples {
        c.ids = c.ids.wrapping_add(s.id);
        c.drag_z += s.drag_force_n[2];
    }
    c
}

fn check_echo(n: usize, c: Checksum) -> Result<(), BoxError> {
    let expected = (n as u64) * (n as u64 - 1) / 2;
    if c.ids != expected {
        return Err(format!("echoed ids sum to {}, expected {expected}", c.ids).into());
    }
    black_box(c.drag_z);
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// iceoryx2 through the coupling endpoint.

/// The case both peers of the benchmark announce: `steps` coupling steps of `n` particles.
fn bench_terms(n: usize, steps: usize) -> CaseTerms {
    CaseTerms {
        case_hash: 0x7472_616e_7370_6f72,
        dt_fluid_s: DT_FLUID_S,
        dt_dem_s: DT_FLUID_S / 100.0,
        substeps: 100,
        end_time_s: DT_FLUID_S * steps as f64,
        particle_capacity: n as u64,
    }
}

/// Longest wait for a peer's step message.
const STEP_TIMEOUT: Duration = Duration::from_secs(60);

fn endpoint_config(role: Role, terms: &CaseTerms, run_id: &str) -> EndpointConfig {
    EndpointConfig {
        run_id: run_id.to_owned(),
        handshake: Handshake::new(role, terms, "transport-bench", "0"),
        timeout: STEP_TIMEOUT,
        connect_timeout: CONNECT_TIMEOUT,
        slow_setup_advice: "raise CONNECT_TIMEOUT".to_owned(),
        record: None,
        replay: None,
    }
}

/// Longest wait for the peer's handshake in one attempt (see [`iceoryx2_dem`]).
const CONNECT_TIMEOUT: Duration = Duration::from_secs(3);
/// Attempts at coupling the two processes before the benchmark gives up.
const MAX_ATTEMPTS: usize = 10;
/// Exit code of the fluid peer when its handshake did not complete.
const EXIT_NO_HANDSHAKE: i32 = 3;

/// How one attempt at the iceoryx2 measurement failed.
enum Failure {
    /// The handshake did not complete on one side (see [`iceoryx2_dem`]); retry.
    Handshake(String),
    Fatal(BoxError),
}

impl<E: Into<BoxError>> From<E> for Failure {
    fn from(e: E) -> Self {
        Failure::Fatal(e.into())
    }
}

/// DEM side: `warmup + reps` round trips (the last `reps` timed), then the closing
/// `Particles(N)` and `finalize`, which waits for the fluid's Stop. Returns the timings and the
/// number of attempts it took to couple.
///
/// Handshake retries: the endpoint as first benchmarked returned from `shake_hands` as soon
/// as it had the peer's handshake, without a last `hs_pub.update_connections()`; iceoryx2 hands
/// history (our handshake) to a subscriber that appeared after the send only inside the
/// publisher's `update_connections`, so a peer that created its subscriber and sent its own
/// handshake within one 10 ms poll never got ours and timed out (4 of 6 starts here). The
/// current `shake_hands` updates the connections once more after receiving, which closes the
/// race. The benchmark still retries with a fresh run id after a short connect timeout, and
/// prints the attempt it coupled at, so a regression shows up as a note instead of a hang;
/// both processes exit cleanly either way, so nothing is left in /dev/shm.
fn iceoryx2_dem(n: usize, warmup: usize, reps: usize) -> Result<(Vec<Duration>, usize), BoxError> {
    let steps = warmup + reps;
    let scene = bench_terms(n, steps);
    for attempt in 1..=MAX_ATTEMPTS {
        let run_id = format!("tbench{}n{n}a{attempt}", std::process::id());
        let mut peer = spawn_peer(ROLE_ICEORYX2_FLUID, n, steps, &run_id)?;
        let mut coupled = false;
        let result = (|| -> Result<Vec<Duration>, Failure> {
            let mut endpoint =
                match DemEndpoint::initialize(endpoint_config(Role::Dem, &scene, &run_id)) {
                    Ok(endpoint) => endpoint,
                    Err(
                        e @ (CouplingError::NoPeer { .. } | CouplingError::PeerSettingUp { .. }),
                    ) => return Err(Failure::Handshake(e.to_string())),
                    Err(e) => return Err(e.into()),
                };
            let mut times = Vec::with_capacity(reps);
            for k in 0..steps {
                let start = Instant::now();
                endpoint.send(k as f64 * DT_FLUID_S, n, |i| particle(i, k))?;
                let sum =
                    match endpoint.receive(|_, samples| checksum(samples)) {
                        Ok(sum) => sum,
                        // The peer gave up waiting for our handshake.
                        Err(
                            e @ (CouplingError::PeerGone { .. } | CouplingError::PeerDied { .. }),
                        ) if !coupled => return Err(Failure::Handshake(e.to_string())),
                        Err(e) => return Err(e.into()),
                    };
                let elapsed = start.elapsed();
                coupled = true;
                check_echo(n, sum)?;
                endpoint.advance();
                if k >= warmup {
                    times.push(elapsed);
                }
            }
            endpoint.send(steps as f64 * DT_FLUID_S, n, |i| particle(i, steps))?;
            endpoint.finalize()?;
            Ok(times)
        })();
        let status = wait_peer(&mut peer)?;
        match result {
            Ok(times) if status.success() => return Ok((times, attempt)),
            Ok(_) => return Err(format!("the fluid peer failed: {status}").into()),
            Err(Failure::Handshake(why)) => {
                println!("  (N = {}: attempt {attempt} did not couple: {why}; retrying with a new run id)", fmt_n(n))
            }
            Err(Failure::Fatal(e)) => return Err(e),
        }
    }
    Err(format!("no handshake completed in {MAX_ATTEMPTS} attempts").into())
}

/// Fluid side, in the peer process.
fn iceoryx2_fluid(n: usize, steps: usize, run_id: &str) -> Result<(), BoxError> {
    let scene = bench_terms(n, steps);
    let mut endpoint = match FluidEndpoint::initialize(endpoint_config(Role::Fluid, &scene, run_id))
    {
        Ok(endpoint) => endpoint,
        // The handshake race described at `iceoryx2_dem`: the DEM retries.
        Err(CouplingError::NoPeer { .. } | CouplingError::PeerSettingUp { .. }) => {
            std::process::exit(EXIT_NO_HANDSHAKE)
        }
        Err(e) => return Err(e.into()),
    };
    // `receive` lends the shared-memory slice only inside its closure, and `send` needs the
    // endpoint mutably, so the answer cannot be written while the request is still borrowed.
    // The particles are therefore copied (one memcpy of N * 88 bytes) into this reused Vec,
    // exactly as fluid-solver's run loop does; the UDS echo's bincode decode into a Vec is the
    // counterpart of this copy. The answer is then written in place into the loaned sample.
    let mut particles: Vec<ParticleState> = Vec::with_capacity(n);
    for k in 0..=steps {
        endpoint.receive(|_, records| {
            particles.clear();
            particles.extend_from_slice(records);
        })?;
        if k == steps {
            break;
        }
        endpoint.send((k + 1) as f64 * DT_FLUID_S, particles.len(), |i| {
            sample(&particles[i])
        })?;
        endpoint.advance();
    }
    endpoint.finalize()?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Unix-domain socket + bincode.

fn write_frame(stream: &mut UnixStream, bytes: &[u8]) -> std::io::Result<()> {
    stream.write_all(&(bytes.len() as u64).to_le_bytes())?;
    stream.write_all(bytes)
}

/// Reads one frame into `buf` (reused). `Ok(false)` on a clean end of stream.
fn read_frame(stream: &mut UnixStream, buf: &mut Vec<u8>) -> std::io::Result<bool> {
    let mut len = [0u8; 8];
    match stream.read_exact(&mut len) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(false),
        Err(e) => return Err(e),
    }
    buf.resize(u64::from_le_bytes(len) as usize, 0);
    stream.read_exact(buf)?;
    Ok(true)
}

fn socket_path(n: usize) -> PathBuf {
    std::env::temp_dir().join(format!(
        "cfddem-transport-bench-{}-{n}.sock",
        std::process::id()
    ))
}

/// DEM side of the UDS round trip. Returns the timings and the encoded frame sizes.
fn uds_dem(
    n: usize,
    warmup: usize,
    reps: usize,
) -> Result<(Vec<Duration>, usize, usize), BoxError> {
    let path = socket_path(n);
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path)?;
    let mut peer = spawn_peer(
        ROLE_UDS_ECHO,
        n,
        warmup + reps,
        path.to_str().ok_or("non-UTF-8 temp dir")?,
    )?;
    let result = (|| -> Result<(Vec<Duration>, usize, usize), BoxError> {
        let (mut stream, _) = listener.accept()?;
        let mut particles: Vec<ParticleState> = Vec::with_capacity(n);
        let mut buf = Vec::new();
        let mut times = Vec::with_capacity(reps);
        let mut sizes = (0, 0);
        for k in 0..warmup + reps {
            let start = Instant::now();
            particles.clear();
            particles.extend((0..n).map(|i| particle(i, k)));
            let bytes = bincode::serde::encode_to_vec(&particles, standard())?;
            write_frame(&mut stream, &bytes)?;
            if !read_frame(&mut stream, &mut buf)? {
                return Err("the echo closed the socket".into());
            }
            let (samples, _): (Vec<FluidSample>, usize) =
                bincode::serde::decode_from_slice(&buf, standard())?;
            let sum = checksum(&samples);
            let elapsed = start.elapsed();
            check_echo(n, sum)?;
            sizes = (bytes.len(), buf.len());
            if k >= warmup {
                times.push(elapsed);
            }
        }
        // Closing the socket ends the echo.
        drop(stream);
        Ok((times, sizes.0, sizes.1))
    })();
    drop(listener);
    let _ = std::fs::remove_file(&path);
    let status = wait_peer(&mut peer)?;
    if result.is_ok() && !status.success() {
        return Err(format!("the echo peer failed: {status}").into());
    }
    result
}

/// Echo side, in the peer process: decode, answer, encode, until the DEM closes the socket.
fn uds_echo(path: &str) -> Result<(), BoxError> {
    let mut stream = UnixStream::connect(path)?;
    let mut buf = Vec::new();
    while read_frame(&mut stream, &mut buf)? {
        let (particles, _): (Vec<ParticleState>, usize) =
            bincode::serde::decode_from_slice(&buf, standard())?;
        let samples: Vec<FluidSample> = particles.iter().map(sample).collect();
        let bytes = bincode::serde::encode_to_vec(&samples, standard())?;
        write_frame(&mut stream, &bytes)?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Reference: the same work in one process, without any transport.

/// The iceoryx2 round trip's work with the transport taken out, in one process: fill the
/// particle message in place, copy it out (the fluid's copy), write every answer in place,
/// read every answer. A floor for the iceoryx2 column (it also runs on one core, so it has no
/// cross-core cache traffic).
fn in_process_floor(n: usize, warmup: usize, reps: usize) -> Vec<Duration> {
    let mut outgoing = vec![ParticleState::default(); n];
    let mut copy: Vec<ParticleState> = Vec::with_capacity(n);
    let mut answers = vec![FluidSample::default(); n];
    let mut times = Vec::with_capacity(reps);
    for k in 0..warmup + reps {
        let start = Instant::now();
        for (i, slot) in black_box(&mut outgoing).iter_mut().enumerate() {
            *slot = particle(i, k);
        }
        copy.clear();
        copy.extend_from_slice(black_box(&outgoing));
        for (slot, p) in black_box(&mut answers).iter_mut().zip(&copy) {
            *slot = sample(p);
        }
        let sum = checksum(black_box(&answers));
        let elapsed = start.elapsed();
        check_echo(n, sum).expect("the floor computes the same answers");
        if k >= warmup {
            times.push(elapsed);
        }
    }
    times
}

// ---------------------------------------------------------------------------------------------
// Processes.

fn spawn_peer(role: &str, n: usize, steps: usize, addr: &str) -> Result<Child, BoxError> {
    let exe = std::env::current_exe()?;
    Ok(Command::new(exe)
        .env(ROLE_ENV, role)
        .env(N_ENV, n.to_string())
        .env(STEPS_ENV, steps.to_string())
        .env(ADDR_ENV, addr)
        .spawn()?)
}

/// Waits for the peer to exit on its own: a peer that lost its partner notices within its
/// liveness interval and exits cleanly, removing its shared memory. It is killed (which leaves
/// its shared memory behind) only if it hangs.
fn wait_peer(peer: &mut Child) -> Result<std::process::ExitStatus, BoxError> {
    let deadline = Instant::now() + Duration::from_secs(90);
    loop {
        if let Some(status) = peer.try_wait()? {
            return Ok(status);
        }
        if Instant::now() > deadline {
            let _ = peer.kill();
            return Ok(peer.wait()?);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn peer_main(role: &str) -> Result<(), BoxError> {
    let var = |name: &str| std::env::var(name).map_err(|_| format!("{name} is not set"));
    let n: usize = var(N_ENV)?.parse()?;
    let steps: usize = var(STEPS_ENV)?.parse()?;
    let addr = var(ADDR_ENV)?;
    match role {
        ROLE_ICEORYX2_FLUID => iceoryx2_fluid(n, steps, &addr),
        ROLE_UDS_ECHO => uds_echo(&addr),
        other => Err(format!("unknown role {other:?}").into()),
    }
}

// ---------------------------------------------------------------------------------------------
// Statistics and report.

struct Stats {
    median: Duration,
    min: Duration,
    p90: Duration,
    reps: usize,
}

fn stats(mut times: Vec<Duration>) -> Stats {
    times.sort();
    let len = times.len();
    let median = if len % 2 == 1 {
        times[len / 2]
    } else {
        (times[len / 2 - 1] + times[len / 2]) / 2
    };
    Stats {
        median,
        min: times[0],
        p90: times[(len * 9 / 10).min(len - 1)],
        reps: len,
    }
}

fn fmt_duration(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s < 1e-3 {
        format!("{:.1} µs", s * 1e6)
    } else if s < 1.0 {
        format!("{:.2} ms", s * 1e3)
    } else {
        format!("{s:.3} s")
    }
}

fn gb_s(n: usize, d: Duration) -> f64 {
    (n * (PARTICLE_BYTES + SAMPLE_BYTES)) as f64 / d.as_secs_f64() / 1e9
}

fn fmt_n(n: usize) -> String {
    let exp = (n as f64).log10();
    if n >= 10 && (exp - exp.round()).abs() < 1e-12 && 10usize.pow(exp.round() as u32) == n {
        format!("1e{}", exp.round() as u32)
    } else {
        n.to_string()
    }
}

fn shm_leftovers() -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|dir| {
            dir.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|name| name.starts_with("cfddem_"))
                .collect()
        })
        .unwrap_or_default()
}

fn bench_main() -> Result<(), BoxError> {
    let sizes: Option<Vec<usize>> = match std::env::var(SIZES_ENV) {
        Ok(list) => Some(
            list.split(',')
                .map(|s| s.trim().parse::<f64>().map(|x| x as usize))
                .collect::<Result<_, _>>()?,
        ),
        Err(_) => None,
    };
    let plan: Vec<(usize, usize, usize)> = match &sizes {
        None => PLAN.to_vec(),
        Some(sizes) => sizes
            .iter()
            .map(|&n| {
                PLAN.iter().copied().find(|p| p.0 == n).unwrap_or((
                    n,
                    5,
                    (2_000_000 / n.max(1)).clamp(12, 2000),
                ))
            })
            .collect(),
    };
    let before = shm_leftovers();

    println!("coupling transport round trip: Particles(N) DEM -> fluid, Fluid(N) fluid -> DEM, two processes");
    println!("raw message sizes: N * {PARTICLE_BYTES} B + N * {SAMPLE_BYTES} B; GB/s = N * {} B / median", PARTICLE_BYTES + SAMPLE_BYTES);
    let mut rows = Vec::new();
    for &(n, warmup, reps) in &plan {
        let (ice_times, attempts) = iceoryx2_dem(n, warmup, reps)?;
        let ice = stats(ice_times);
        println!(
            "N = {:>7}  iceoryx2      : median {:>10}  min {:>10}  p90 {:>10}  ({} timed, {warmup} warm-up; coupled at attempt {attempts})",
            fmt_n(n),
            fmt_duration(ice.median),
            fmt_duration(ice.min),
            fmt_duration(ice.p90),
            ice.reps
        );
        let (uds_times, enc_p, enc_f) = uds_dem(n, warmup, reps)?;
        let uds = stats(uds_times);
        println!(
            "N = {:>7}  UDS + bincode : median {:>10}  min {:>10}  p90 {:>10}  ({} timed, {warmup} warm-up; frames {enc_p} B + {enc_f} B)",
            fmt_n(n),
            fmt_duration(uds.median),
            fmt_duration(uds.min),
            fmt_duration(uds.p90),
            uds.reps
        );
        let floor = stats(in_process_floor(n, warmup, reps));
        println!(
            "N = {:>7}  floor (no IPC): median {:>10}  min {:>10}  p90 {:>10}",
            fmt_n(n),
            fmt_duration(floor.median),
            fmt_duration(floor.min),
            fmt_duration(floor.p90)
        );
        rows.push((n, ice, uds, floor));
    }

    println!();
    println!("| N | reps | iceoryx2 median | iceoryx2 GB/s | UDS+bincode median | UDS+bincode GB/s | UDS / iceoryx2 | same work, no IPC |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (n, ice, uds, floor) in &rows {
        println!(
            "| {} | {} | {} | {:.2} | {} | {:.2} | {:.2}x | {} |",
            fmt_n(*n),
            ice.reps,
            fmt_duration(ice.median),
            gb_s(*n, ice.median),
            fmt_duration(uds.median),
            gb_s(*n, uds.median),
            uds.median.as_secs_f64() / ice.median.as_secs_f64(),
            fmt_duration(floor.median)
        );
    }

    let left: Vec<String> = shm_leftovers()
        .into_iter()
        .filter(|f| !before.contains(f))
        .collect();
    println!();
    if left.is_empty() {
        println!("/dev/shm: no cfddem_* file left behind by this run");
    } else {
        println!(
            "/dev/shm: this run left {} cfddem_* file(s): {}",
            left.len(),
            left.join(", ")
        );
    }

    let mut failed = Vec::new();
    for (n, ice, uds, _) in &rows {
        let ratio = uds.median.as_secs_f64() / ice.median.as_secs_f64();
        if *n >= 10_000 && ratio <= 1.0 {
            failed.push(format!("iceoryx2 does not beat UDS at N = {}", fmt_n(*n)));
        }
        if *n >= 1_000_000 && ratio < 3.0 {
            failed.push(format!(
                "iceoryx2 wins by only {ratio:.2}x (< 3x) at N = {}",
                fmt_n(*n)
            ));
        }
    }
    for f in &failed {
        println!("EXPECTATION NOT MET: {f}");
    }
    Ok(())
}
