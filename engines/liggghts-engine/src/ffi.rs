//! The LIGGGHTS 3.8 C library interface (`/usr/include/liggghts/library.h`), declared by hand,
//! and [`Liggghts`], one LIGGGHTS instance behind a safe wrapper.
//!
//! NOTE: LIGGGHTS does not return errors: a bad command prints `ERROR: ...` to its screen and
//! log and calls `exit(1)` (`Error::all`). The engine therefore checks the scene itself before
//! any command reaches LIGGGHTS (`crate::input`), and [`install_exit_report`] turns an exit
//! from inside LIGGGHTS into one `liggghts-engine: error: ...` line on stderr (the runner shows
//! that line), read from the LIGGGHTS log.
//!
//! On N MPI ranks every call that touches the instance is led by rank 0 and followed by the
//! others in the same order ([`crate::mpi`]): [`Liggghts`] broadcasts each operation before
//! performing it on rank 0, and [`Liggghts::perform`] performs it on a follower. Only the
//! reads of this rank's own numbers ([`Liggghts::natoms`], [`Liggghts::nlocal`]) are not led.

use std::cell::Cell;
use std::ffi::{c_char, c_int, c_void, CString};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use crate::mpi::{self, cfddem_lammps_open_world, Op, World};

/// How to get the library, for the refusal of a build without it.
pub const INSTALL_HINT: &str = "install Debian's LIGGGHTS library (scripts/install-liggghts, or apt-get install -y --no-install-recommends liggghts libliggghts-dev) and rebuild liggghts-engine";

/// Whether this build links LIGGGHTS (`build.rs` found `libliggghts.so`).
pub const LINKED: bool = !cfg!(liggghts_missing);

#[cfg(not(liggghts_missing))]
use sys::*;
#[cfg(not(liggghts_missing))]
mod sys {
    use std::ffi::{c_char, c_int, c_void};
    extern "C" {
        pub fn lammps_close(ptr: *mut c_void);
        pub fn lammps_command(ptr: *mut c_void, cmd: *const c_char) -> *mut c_char;
        pub fn lammps_extract_atom(ptr: *mut c_void, name: *const c_char) -> *mut c_void;
        pub fn lammps_extract_global(ptr: *mut c_void, name: *const c_char) -> *mut c_void;
        pub fn lammps_extract_fix(
            ptr: *mut c_void,
            id: *const c_char,
            style: c_int,
            kind: c_int,
            i: c_int,
            j: c_int,
        ) -> *mut c_void;
        pub fn lammps_get_natoms(ptr: *mut c_void) -> c_int;
        pub fn lammps_gather_atoms(
            ptr: *mut c_void,
            name: *const c_char,
            kind: c_int,
            count: c_int,
            data: *mut c_void,
        );
    }
}

/// A build without the library: the same names, never reached past [`Liggghts::open`].
#[cfg(liggghts_missing)]
use missing::*;
#[cfg(liggghts_missing)]
#[allow(clippy::missing_safety_doc)]
mod missing {
    use std::ffi::{c_char, c_int, c_void};
    pub unsafe fn lammps_close(_: *mut c_void) {}
    pub unsafe fn lammps_command(_: *mut c_void, _: *const c_char) -> *mut c_char {
        unreachable!("no LIGGGHTS instance without the library")
    }
    pub unsafe fn lammps_extract_atom(_: *mut c_void, _: *const c_char) -> *mut c_void {
        unreachable!("no LIGGGHTS instance without the library")
    }
    pub unsafe fn lammps_extract_global(_: *mut c_void, _: *const c_char) -> *mut c_void {
        unreachable!("no LIGGGHTS instance without the library")
    }
    pub unsafe fn lammps_extract_fix(
        _: *mut c_void,
        _: *const c_char,
        _: c_int,
        _: c_int,
        _: c_int,
        _: c_int,
    ) -> *mut c_void {
        unreachable!("no LIGGGHTS instance without the library")
    }
    pub unsafe fn lammps_get_natoms(_: *mut c_void) -> c_int {
        unreachable!("no LIGGGHTS instance without the library")
    }
    pub unsafe fn lammps_gather_atoms(
        _: *mut c_void,
        _: *const c_char,
        _: c_int,
        _: c_int,
        _: *mut c_void,
    ) {
        unreachable!("no LIGGGHTS instance without the library")
    }
}

/// `type` argument of `lammps_gather_atoms`: 1 = double (0 = int).
const GATHER_DOUBLE: c_int = 1;
/// `style` / `type` arguments of `lammps_extract_fix`: per-atom data, an array.
const FIX_PER_ATOM: c_int = 1;
const FIX_ARRAY: c_int = 2;

/// One LIGGGHTS instance on all ranks of `MPI_COMM_WORLD` (one rank without `mpirun`).
pub struct Liggghts {
    handle: *mut c_void,
    world: World,
    /// What the transfers between rank 0 and the ranks' atoms cost so far ([`Transfers`]).
    transfers: Cell<Transfers>,
}

/// The wall time rank 0 spent in the transfers between its own arrays and the atoms of all
/// ranks, and how many values they moved (docs/SCALING.md, "What limits scaling"): each
/// includes the broadcast that leads the operation to the followers and any wait for them to
/// reach it. Read with [`Liggghts::transfers`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Transfers {
    /// `lammps_gather_atoms` calls: one per-atom quantity of every atom to every rank (an
    /// `MPI_Allreduce` of the whole array), rank 0 keeping it.
    pub gathers: u64,
    pub gather: Duration,
    /// Doubles gathered (atoms times values per atom, summed over the calls).
    pub gathered_values: u64,
    /// Per-atom tables written (the fluid force, with the Coulomb force): the whole table
    /// broadcast to the followers, then each rank's own rows written.
    pub scatters: u64,
    pub scatter: Duration,
    /// Doubles of the tables written (summed over the calls).
    pub scattered_values: u64,
}

impl Liggghts {
    /// Starts LIGGGHTS on every rank with its screen output off and its log in `log` (written
    /// by rank 0). Called on rank 0, which leads the others ([`crate::mpi::follow`]).
    pub fn open(log: &Path, world: World) -> Result<Self, String> {
        if !LINKED {
            return Err(format!(
                "this liggghts-engine was built without libliggghts.so: {INSTALL_HINT}"
            ));
        }
        let args: Vec<String> = [
            "liggghts-engine",
            "-screen",
            "none",
            "-echo",
            "log",
            "-nocite",
            "-log",
            &log.display().to_string(),
        ]
        .map(str::to_owned)
        .into();
        lead(world, || Op::Open(args.clone()));
        Self::open_with(world, &args)
    }

    /// A follower's instance, with rank 0's arguments (LIGGGHTS writes the log on rank 0 only).
    pub(crate) fn open_follower(world: World, args: &[String]) -> Result<Self, String> {
        Self::open_with(world, args)
    }

    fn open_with(world: World, args: &[String]) -> Result<Self, String> {
        let args: Vec<CString> = args
            .iter()
            .map(|a| CString::new(a.as_str()).expect("no NUL in the arguments"))
            .collect();
        let mut argv: Vec<*mut c_char> = args.iter().map(|a| a.as_ptr() as *mut c_char).collect();
        let mut handle = std::ptr::null_mut();
        // SAFETY: argv holds argc valid C strings that outlive the call (LAMMPS copies what it
        // keeps); handle receives the instance. Collective: every rank calls it.
        unsafe { cfddem_lammps_open_world(argv.len() as c_int, argv.as_mut_ptr(), &mut handle) };
        if handle.is_null() {
            return Err("lammps_open returned no instance".into());
        }
        Ok(Self {
            handle,
            world,
            transfers: Cell::new(Transfers::default()),
        })
    }

    /// What the gathers and the per-atom writes cost since the start or the last
    /// [`Liggghts::reset_transfers`] (on rank 0: a follower's own share is not measured).
    pub fn transfers(&self) -> Transfers {
        self.transfers.get()
    }

    /// Starts the count of [`Liggghts::transfers`] again (at the start of the step loop).
    pub fn reset_transfers(&self) {
        self.transfers.set(Transfers::default());
    }

    /// Adds the time since `t0` and `values` moved to the gathers (`gather`) or the writes.
    fn count_transfer(&self, gather: bool, t0: Instant, values: usize) {
        let mut t = self.transfers.get();
        let took = t0.elapsed();
        if gather {
            t.gathers += 1;
            t.gather += took;
            t.gathered_values += values as u64;
        } else {
            t.scatters += 1;
            t.scatter += took;
            t.scattered_values += values as u64;
        }
        self.transfers.set(t);
    }

    fn lead(&self, op: impl FnOnce() -> Op) {
        lead(self.world, op)
    }

    /// A follower: performs one operation rank 0 leads (the same call rank 0 makes).
    pub(crate) fn perform(&mut self, op: &Op) -> Result<(), String> {
        match op {
            Op::Command(c) => self.command_here(c),
            Op::Gather { name, count } => {
                self.gather_here(name, *count);
            }
            Op::SetFix { fix, cols, table } => self.set_fix_here(fix, *cols, table)?,
            Op::Present { expected } => {
                self.present_here(*expected);
            }
            Op::Open(_) | Op::Close | Op::Stop => {
                return Err(format!("{op:?} is not an operation on an open instance"))
            }
        }
        Ok(())
    }

    /// Runs one input command (on every rank). A command LIGGGHTS refuses ends the process
    /// (see the module note), so only commands built from a checked scene are passed here.
    pub fn command(&mut self, cmd: &str) {
        self.lead(|| Op::Command(cmd.to_owned()));
        self.command_here(cmd);
    }

    fn command_here(&mut self, cmd: &str) {
        tracing::debug!("liggghts: {cmd}");
        let c = CString::new(cmd).expect("no NUL in a LIGGGHTS command");
        // SAFETY: valid instance and C string; the returned pointer is LIGGGHTS' own (the
        // command word) and is not freed by the caller.
        unsafe { lammps_command(self.handle, c.as_ptr()) };
    }

    /// Number of atoms in the system (all ranks').
    pub fn natoms(&self) -> usize {
        // SAFETY: valid instance.
        unsafe { lammps_get_natoms(self.handle) }.max(0) as usize
    }

    /// Atoms owned by this rank.
    pub fn nlocal(&self) -> usize {
        let name = CString::new("nlocal").unwrap();
        // SAFETY: `nlocal` is an int of the instance.
        let p = unsafe { lammps_extract_global(self.handle, name.as_ptr()) } as *const c_int;
        if p.is_null() {
            0
        } else {
            // SAFETY: non-null pointer to LIGGGHTS' atom->nlocal.
            unsafe { *p }.max(0) as usize
        }
    }

    /// `count` doubles per atom of the per-atom quantity `name` (`x`, `v`, `radius`, `rmass`,
    /// ...) of all ranks' atoms, ordered by atom id 1..=natoms (`lammps_gather_atoms`, an
    /// `MPI_Allreduce` over the ranks). Needs consecutive ids and an atom map: LIGGGHTS
    /// returns without the collective on rank 0 alone otherwise, so this is called only once
    /// every atom is known to be there ([`Liggghts::present`]).
    pub fn gather(&self, name: &str, count: usize) -> Vec<f64> {
        let t0 = Instant::now();
        self.lead(|| Op::Gather {
            name: name.to_owned(),
            count,
        });
        let data = self.gather_here(name, count);
        self.count_transfer(true, t0, data.len());
        data
    }

    fn gather_here(&self, name: &str, count: usize) -> Vec<f64> {
        let mut data = vec![0.0f64; self.natoms() * count];
        let c = CString::new(name).unwrap();
        // SAFETY: data holds natoms * count doubles, as lammps_gather_atoms writes.
        unsafe {
            lammps_gather_atoms(
                self.handle,
                c.as_ptr(),
                GATHER_DOUBLE,
                count as c_int,
                data.as_mut_ptr().cast(),
            )
        };
        data
    }

    /// Atom ids of this rank's atoms, in local order (rank-local: `lammps_extract_atom`).
    fn local_ids(&self) -> Vec<i32> {
        let c = CString::new("id").unwrap();
        let n = self.nlocal();
        // SAFETY: atom->tag is an int array of at least nlocal entries.
        let p = unsafe { lammps_extract_atom(self.handle, c.as_ptr()) } as *const c_int;
        if p.is_null() || n == 0 {
            return Vec::new();
        }
        // SAFETY: see above; copied before LIGGGHTS can reallocate it.
        unsafe { std::slice::from_raw_parts(p, n) }.to_vec()
    }

    /// Which of atoms 1..=`expected` exist on some rank (slot `id - 1`; collective).
    pub fn present(&self, expected: usize) -> Vec<bool> {
        self.lead(|| Op::Present { expected });
        self.present_here(expected)
    }

    fn present_here(&self, expected: usize) -> Vec<bool> {
        let mut here = vec![0 as c_int; expected];
        for id in self.local_ids() {
            if let Some(slot) = here.get_mut((id - 1) as usize) {
                *slot = 1;
            }
        }
        self.world.max_over_ranks(&mut here);
        here.into_iter().map(|h| h != 0).collect()
    }

    /// Writes the per-atom array of fix `fix` (a `fix property/atom` of `cols` columns) from
    /// `table`, whose row `id - 1` holds atom `id`'s values: every rank writes its own atoms.
    pub fn set_fix_per_atom(
        &mut self,
        fix: &str,
        cols: usize,
        table: &[f64],
    ) -> Result<(), String> {
        let t0 = Instant::now();
        self.lead(|| Op::SetFix {
            fix: fix.to_owned(),
            cols,
            table: table.to_vec(),
        });
        let done = self.set_fix_here(fix, cols, table);
        self.count_transfer(false, t0, table.len());
        done
    }

    fn set_fix_here(&mut self, fix: &str, cols: usize, table: &[f64]) -> Result<(), String> {
        let ids = self.local_ids();
        let c = CString::new(fix).unwrap();
        // SAFETY: valid instance; the fix's array_atom pointer (double**), or null.
        let rows =
            unsafe { lammps_extract_fix(self.handle, c.as_ptr(), FIX_PER_ATOM, FIX_ARRAY, 0, 0) }
                as *mut *mut f64;
        if rows.is_null() {
            return Err(format!("LIGGGHTS has no per-atom array for fix {fix}"));
        }
        for (i, id) in ids.iter().enumerate() {
            let Some(v) = table.get((*id as usize - 1) * cols..*id as usize * cols) else {
                return Err(format!("fix {fix}: no row for atom {id}"));
            };
            // SAFETY: array_atom has at least nlocal rows of `cols` doubles (the fix was
            // declared with that many values and grows with the atom arrays), and nothing in
            // LIGGGHTS runs while we write.
            unsafe {
                let row = *rows.add(i);
                for (k, vk) in v.iter().enumerate() {
                    *row.add(k) = *vk;
                }
            }
        }
        Ok(())
    }
}

/// Rank 0 of several: broadcasts the operation the caller performs next (built only then).
fn lead(world: World, op: impl FnOnce() -> Op) {
    if world.is_root() && world.is_parallel() {
        mpi::lead(&op());
    }
}

impl Drop for Liggghts {
    fn drop(&mut self) {
        self.lead(|| Op::Close);
        // SAFETY: the instance is valid and dropped once (collective: every rank drops it).
        unsafe { lammps_close(self.handle) };
    }
}

static LOG_PATH: OnceLock<PathBuf> = OnceLock::new();
static FINISHED: AtomicBool = AtomicBool::new(false);

/// Registers an `atexit` hook that, when the process exits from inside LIGGGHTS (an `ERROR`
/// there calls `exit(1)`), prints the last `ERROR` line of the LIGGGHTS log as this engine's
/// error line. [`mark_finished`] turns it off for a normal exit.
pub fn install_exit_report(log: &Path) {
    if LOG_PATH.set(log.to_owned()).is_ok() {
        // SAFETY: registers a plain extern "C" function without arguments.
        unsafe { libc::atexit(report_liggghts_exit) };
    }
}

/// The engine leaves through its own code path from here on: no LIGGGHTS exit report.
pub fn mark_finished() {
    FINISHED.store(true, Ordering::SeqCst);
}

extern "C" fn report_liggghts_exit() {
    if FINISHED.load(Ordering::SeqCst) {
        return;
    }
    let Some(path) = LOG_PATH.get() else { return };
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let line = text
        .lines()
        .rev()
        .find(|l| l.starts_with("ERROR"))
        .unwrap_or("LIGGGHTS ended the process without an ERROR line");
    eprintln!(
        "liggghts-engine: error: LIGGGHTS stopped: {line} (log: {})",
        path.display()
    );
}
