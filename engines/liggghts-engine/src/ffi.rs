//! The LIGGGHTS 3.8 C library interface (`/usr/include/liggghts/library.h`), declared by hand,
//! and [`Liggghts`], one LIGGGHTS instance behind a safe wrapper.
//!
//! NOTE: LIGGGHTS does not return errors: a bad command prints `ERROR: ...` to its screen and
//! log and calls `exit(1)` (`Error::all`). The engine therefore checks the scene itself before
//! any command reaches LIGGGHTS (`crate::input`), and [`install_exit_report`] turns an exit
//! from inside LIGGGHTS into one `liggghts-engine: error: ...` line on stderr (the runner shows
//! that line), read from the LIGGGHTS log.

use std::ffi::{c_char, c_int, c_void, CString};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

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
        pub fn lammps_open_no_mpi(argc: c_int, argv: *mut *mut c_char, ptr: *mut *mut c_void);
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
    pub unsafe fn lammps_open_no_mpi(_: c_int, _: *mut *mut c_char, ptr: *mut *mut c_void) {
        *ptr = std::ptr::null_mut();
    }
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

/// One LIGGGHTS instance (serial: `MPI_COMM_WORLD` of this one process).
pub struct Liggghts {
    handle: *mut c_void,
}

impl Liggghts {
    /// Starts LIGGGHTS with its screen output off and its log in `log`. Initialises MPI as a
    /// singleton when nobody has (no `mpirun` needed).
    pub fn open(log: &Path) -> Result<Self, String> {
        if !LINKED {
            return Err(format!(
                "this liggghts-engine was built without libliggghts.so: {INSTALL_HINT}"
            ));
        }
        let args = [
            "liggghts-engine",
            "-screen",
            "none",
            "-echo",
            "log",
            "-nocite",
            "-log",
            &log.display().to_string(),
        ]
        .map(|a| CString::new(a).expect("no NUL in the arguments"));
        let mut argv: Vec<*mut c_char> = args.iter().map(|a| a.as_ptr() as *mut c_char).collect();
        let mut handle = std::ptr::null_mut();
        // SAFETY: argv holds argc valid C strings that outlive the call (LAMMPS copies what it
        // keeps); handle receives the instance.
        unsafe { lammps_open_no_mpi(argv.len() as c_int, argv.as_mut_ptr(), &mut handle) };
        if handle.is_null() {
            return Err("lammps_open_no_mpi returned no instance".into());
        }
        Ok(Self { handle })
    }

    /// Runs one input command. A command LIGGGHTS refuses ends the process (see the module
    /// note), so only commands built from a checked scene are passed here.
    pub fn command(&mut self, cmd: &str) {
        tracing::debug!("liggghts: {cmd}");
        let c = CString::new(cmd).expect("no NUL in a LIGGGHTS command");
        // SAFETY: valid instance and C string; the returned pointer is LIGGGHTS' own (the
        // command word) and is not freed by the caller.
        unsafe { lammps_command(self.handle, c.as_ptr()) };
    }

    /// Number of atoms in the system.
    pub fn natoms(&self) -> usize {
        // SAFETY: valid instance.
        unsafe { lammps_get_natoms(self.handle) }.max(0) as usize
    }

    /// Atoms owned by this process (all of them, serially).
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
    /// ...), ordered by atom id 1..=natoms. Needs consecutive ids and an atom map.
    pub fn gather(&self, name: &str, count: usize) -> Vec<f64> {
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

    /// Atom ids of the local atoms, in local order.
    pub fn local_ids(&self) -> Vec<i32> {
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

    /// Writes `value(id)` into the per-atom array of fix `fix` (a `fix property/atom` of `C`
    /// columns), for every local atom.
    pub fn set_fix_per_atom<const C: usize>(
        &mut self,
        fix: &str,
        mut value: impl FnMut(i32) -> [f64; C],
    ) -> Result<(), String> {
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
            let v = value(*id);
            // SAFETY: array_atom has at least nlocal rows of C doubles (the fix was declared
            // with C values and grows with the atom arrays), and nothing in LIGGGHTS runs
            // while we write.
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

impl Drop for Liggghts {
    fn drop(&mut self) {
        // SAFETY: the instance is valid and dropped once.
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
