//! Ctrl-C and SIGTERM for the tools that supervise child processes: the signal only raises a
//! flag, and the tool's poll loop forwards it to its children and winds down, so that no
//! engine, shared memory or half-written file is left behind.

use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Routes SIGINT and SIGTERM to [`flag`] instead of ending the process.
pub fn install() {
    // SAFETY: installs a handler that only stores to an atomic.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

/// Gives SIGINT and SIGTERM their default action (end the process) back.
pub fn restore_default() {
    // SAFETY: resets the dispositions to SIG_DFL.
    unsafe {
        libc::signal(libc::SIGINT, libc::SIG_DFL);
        libc::signal(libc::SIGTERM, libc::SIG_DFL);
    }
}

/// The flag [`install`] raises on a signal.
pub fn flag() -> &'static AtomicBool {
    &INTERRUPTED
}

/// Whether a SIGINT or SIGTERM arrived since [`install`].
pub fn requested() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}
