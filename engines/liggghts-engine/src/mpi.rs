//! The engine on N MPI ranks (docs/SCALING.md): rank 0 runs the coupled step loop and speaks
//! the coupling protocol; every other rank only follows LIGGGHTS' operations as rank 0 leads
//! them, in the same order.
//!
//! Rank 0 broadcasts each operation on the LIGGGHTS instance ([`Op`]: a command, a gather, the
//! fluid's per-atom values, a presence check, the close) before it performs it itself; a
//! follower ([`follow`]) receives the operation and performs it. The collective calls inside
//! LIGGGHTS (`run`, `lammps_gather_atoms`' `MPI_Allreduce`) therefore meet on all ranks in
//! one order by construction, and the followers never see the scene, the fluid or the files:
//! the broadcast carries what they need (the commands, the received fluid force per atom).
//! Between two operations a follower waits in the next broadcast, so rank 0 ends the job in
//! order from there ([`Op::Stop`]) whatever made it stop: the run's end, a refused scene, a lost
//! or aborting fluid peer, Ctrl-C.
//!
//! Without `mpirun` MPI starts as a singleton world of one rank: nothing is broadcast, and the
//! engine runs as it always did.

use std::ffi::c_int;

#[cfg(not(liggghts_missing))]
mod sys {
    use std::ffi::{c_char, c_int, c_void};
    extern "C" {
        // csrc/mpi_shim.c
        pub fn cfddem_mpi_init(rank: *mut c_int, size: *mut c_int) -> c_int;
        pub fn cfddem_lammps_open_world(argc: c_int, argv: *mut *mut c_char, ptr: *mut *mut c_void);
        pub fn cfddem_mpi_bcast(buf: *mut c_void, len: u64, root: c_int) -> c_int;
        pub fn cfddem_mpi_allreduce_max_int(buf: *mut c_int, n: c_int) -> c_int;
        pub fn cfddem_mpi_abort(code: c_int);
        pub fn cfddem_mpi_finalize() -> c_int;
    }
}

/// A build without LIGGGHTS (and its shim): a world of one, never reaching LIGGGHTS.
#[cfg(liggghts_missing)]
#[allow(clippy::missing_safety_doc)]
mod sys {
    use std::ffi::{c_char, c_int, c_void};
    pub unsafe fn cfddem_mpi_init(rank: *mut c_int, size: *mut c_int) -> c_int {
        *rank = 0;
        *size = 1;
        0
    }
    pub unsafe fn cfddem_lammps_open_world(_: c_int, _: *mut *mut c_char, ptr: *mut *mut c_void) {
        *ptr = std::ptr::null_mut();
    }
    pub unsafe fn cfddem_mpi_bcast(_: *mut c_void, _: u64, _: c_int) -> c_int {
        unreachable!("a world of one broadcasts nothing")
    }
    pub unsafe fn cfddem_mpi_allreduce_max_int(_: *mut c_int, _: c_int) -> c_int {
        0
    }
    pub unsafe fn cfddem_mpi_abort(code: c_int) {
        std::process::exit(code)
    }
    pub unsafe fn cfddem_mpi_finalize() -> c_int {
        0
    }
}

pub(crate) use sys::cfddem_lammps_open_world;

/// The rank that speaks the coupling protocol and leads the others.
pub const ROOT: c_int = 0;

/// This process's place in `MPI_COMM_WORLD`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct World {
    pub rank: usize,
    pub size: usize,
}

impl World {
    /// Initialises MPI (a singleton world without `mpirun`) and says where this process is.
    pub fn init() -> Result<Self, String> {
        let (mut rank, mut size) = (0, 1);
        // SAFETY: the shim writes two ints.
        let rc = unsafe { sys::cfddem_mpi_init(&mut rank, &mut size) };
        if rc != 0 {
            return Err(format!("MPI_Init failed (MPI error {rc})"));
        }
        Ok(Self {
            rank: rank.max(0) as usize,
            size: size.max(1) as usize,
        })
    }

    pub fn is_root(&self) -> bool {
        self.rank == ROOT as usize
    }

    /// Whether other ranks follow this one (more than one rank).
    pub fn is_parallel(&self) -> bool {
        self.size > 1
    }

    /// Element-wise maximum over all ranks (collective).
    pub fn max_over_ranks(&self, values: &mut [c_int]) {
        if self.is_parallel() {
            // SAFETY: values holds values.len() ints on every rank (same length everywhere).
            let rc = unsafe {
                sys::cfddem_mpi_allreduce_max_int(values.as_mut_ptr(), values.len() as c_int)
            };
            check(rc, "MPI_Allreduce");
        }
    }

    /// Rank 0: the followers stop (after [`Op::Close`], if LIGGGHTS was opened); then MPI is
    /// finalised on every rank. The exit code is rank 0's own: `mpirun` reports it.
    pub fn stop(&self) {
        if self.is_root() && self.is_parallel() {
            lead(&Op::Stop);
        }
        finalize();
    }
}

/// Finalises MPI (collective; once).
pub fn finalize() {
    // SAFETY: no MPI call follows on this rank.
    unsafe { sys::cfddem_mpi_finalize() };
}

/// Ends every rank of the job with `code` (a failure no orderly stop can follow).
pub fn abort(code: i32) -> ! {
    // SAFETY: MPI_Abort does not return.
    unsafe { sys::cfddem_mpi_abort(code) };
    std::process::exit(code)
}

/// An MPI call that failed leaves the ranks out of step: the job ends.
fn check(rc: c_int, what: &str) {
    if rc != 0 {
        eprintln!("liggghts-engine: error: {what} failed (MPI error {rc}); ending every rank");
        abort(1);
    }
}

fn bcast(buf: &mut [u8]) {
    if buf.is_empty() {
        return;
    }
    // SAFETY: buf holds buf.len() bytes on every rank (the header told the followers).
    let rc = unsafe { sys::cfddem_mpi_bcast(buf.as_mut_ptr().cast(), buf.len() as u64, ROOT) };
    check(rc, "MPI_Ibcast");
}

/// One operation on the LIGGGHTS instance, as rank 0 leads it.
#[derive(Debug, Clone, PartialEq)]
pub enum Op {
    /// `lammps_open` with these arguments.
    Open(Vec<String>),
    /// One input command.
    Command(String),
    /// `lammps_gather_atoms(name, double, count)`.
    Gather { name: String, count: usize },
    /// Writes the per-atom array of fix `fix` (`cols` columns) from `table`, row `id - 1` for
    /// atom `id`: each rank writes its own atoms.
    SetFix {
        fix: String,
        cols: usize,
        table: Vec<f64>,
    },
    /// Which of atoms 1..=`expected` exist on some rank.
    Present { expected: usize },
    /// `lammps_close`.
    Close,
    /// The run is over: finalise MPI and exit 0.
    Stop,
}

impl Op {
    fn encode(&self) -> (u64, Vec<u8>) {
        let mut b = Vec::new();
        let put_str = |b: &mut Vec<u8>, s: &str| {
            b.extend((s.len() as u64).to_le_bytes());
            b.extend(s.as_bytes());
        };
        let kind = match self {
            Op::Open(args) => {
                b.extend((args.len() as u64).to_le_bytes());
                for a in args {
                    put_str(&mut b, a);
                }
                1
            }
            Op::Command(c) => {
                put_str(&mut b, c);
                2
            }
            Op::Gather { name, count } => {
                b.extend((*count as u64).to_le_bytes());
                put_str(&mut b, name);
                3
            }
            Op::SetFix { fix, cols, table } => {
                b.extend((*cols as u64).to_le_bytes());
                put_str(&mut b, fix);
                b.extend((table.len() as u64).to_le_bytes());
                for v in table {
                    b.extend(v.to_le_bytes());
                }
                4
            }
            Op::Present { expected } => {
                b.extend((*expected as u64).to_le_bytes());
                5
            }
            Op::Close => 6,
            Op::Stop => 7,
        };
        (kind, b)
    }

    fn decode(kind: u64, b: &[u8]) -> Option<Op> {
        let mut r = Reader { b, at: 0 };
        let op = match kind {
            1 => {
                let n = r.word()? as usize;
                let args = (0..n).map(|_| r.string()).collect::<Option<Vec<_>>>()?;
                Op::Open(args)
            }
            2 => Op::Command(r.string()?),
            3 => {
                let count = r.word()? as usize;
                Op::Gather {
                    name: r.string()?,
                    count,
                }
            }
            4 => {
                let cols = r.word()? as usize;
                let fix = r.string()?;
                let n = r.word()? as usize;
                let table = r
                    .bytes(n.checked_mul(8)?)?
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                    .collect();
                Op::SetFix { fix, cols, table }
            }
            5 => Op::Present {
                expected: r.word()? as usize,
            },
            6 => Op::Close,
            7 => Op::Stop,
            _ => return None,
        };
        (r.at == b.len()).then_some(op)
    }
}

/// Reads an [`Op`]'s payload in the order [`Op::encode`] writes it.
struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn bytes(&mut self, n: usize) -> Option<&[u8]> {
        let s = self.b.get(self.at..self.at.checked_add(n)?)?;
        self.at += n;
        Some(s)
    }

    fn word(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.bytes(8)?.try_into().ok()?))
    }

    fn string(&mut self) -> Option<String> {
        let n = self.word()? as usize;
        Some(std::str::from_utf8(self.bytes(n)?).ok()?.to_owned())
    }
}

/// Rank 0: sends `op` to the followers (they perform it as rank 0 does next).
pub fn lead(op: &Op) {
    let (kind, mut payload) = op.encode();
    let mut header = [kind.to_le_bytes(), (payload.len() as u64).to_le_bytes()].concat();
    bcast(&mut header);
    bcast(&mut payload);
}

/// A follower: the next operation rank 0 leads.
fn next_op() -> Op {
    let mut header = [0u8; 16];
    bcast(&mut header);
    let kind = u64::from_le_bytes(header[..8].try_into().expect("8 bytes"));
    let len = u64::from_le_bytes(header[8..].try_into().expect("8 bytes")) as usize;
    let mut payload = vec![0u8; len];
    bcast(&mut payload);
    Op::decode(kind, &payload).unwrap_or_else(|| {
        eprintln!("liggghts-engine: error: an operation of kind {kind} from rank 0 cannot be read; ending every rank");
        abort(1)
    })
}

/// A rank other than 0: performs the operations rank 0 leads until it says [`Op::Stop`], then
/// finalises MPI. Returns the process's exit code.
///
/// A follower ignores SIGINT and SIGTERM: a Ctrl-C reaches every process of the terminal's
/// group, and `mpirun` answers one with SIGTERM to all ranks and SIGKILL a second later
/// (OpenMPI's `odls_base_sigkill_timeout`). Rank 0 takes the signal (its iceoryx2 node
/// catches it), ends the coupled run in order and stops the followers; a follower that died
/// at once would leave rank 0 waiting inside a LIGGGHTS collective until it is killed, with
/// its shared memory left behind.
pub fn follow(world: World) -> i32 {
    // SAFETY: sets two signal dispositions to SIG_IGN; no handler runs.
    unsafe {
        libc::signal(libc::SIGINT, libc::SIG_IGN);
        libc::signal(libc::SIGTERM, libc::SIG_IGN);
    }
    let mut lmp: Option<crate::ffi::Liggghts> = None;
    loop {
        let op = next_op();
        let result = match (&op, lmp.as_mut()) {
            (Op::Open(args), None) => match crate::ffi::Liggghts::open_follower(world, args) {
                Ok(l) => {
                    lmp = Some(l);
                    Ok(())
                }
                Err(e) => Err(e),
            },
            (Op::Close, Some(_)) => {
                lmp = None;
                Ok(())
            }
            (Op::Stop, _) => {
                // A LIGGGHTS instance still open is closed with the world, as rank 0's is.
                drop(lmp.take());
                finalize();
                return 0;
            }
            (op, Some(l)) => l.perform(op),
            (op, None) => Err(format!("{op:?} before LIGGGHTS was opened")),
        };
        if let Err(e) = result {
            eprintln!(
                "liggghts-engine: error: rank {}: {e}; ending every rank",
                world.rank
            );
            abort(1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operations_survive_the_wire() {
        for op in [
            Op::Open(vec![
                "liggghts-engine".into(),
                "-log".into(),
                "a b/log".into(),
            ]),
            Op::Command("run 100 pre no post no".into()),
            Op::Gather {
                name: "x".into(),
                count: 3,
            },
            Op::SetFix {
                fix: "fluid_force".into(),
                cols: 7,
                table: vec![1.5, -2e-9, f64::MAX, 0.0, 3.0, 4.0, 5.0],
            },
            Op::Present { expected: 300 },
            Op::Close,
            Op::Stop,
        ] {
            let (kind, bytes) = op.encode();
            assert_eq!(Op::decode(kind, &bytes), Some(op));
        }
        assert_eq!(Op::decode(99, &[]), None);
        assert_eq!(Op::decode(2, &[1, 2, 3]), None, "a cut payload");
    }
}
