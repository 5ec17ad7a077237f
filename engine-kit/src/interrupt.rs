//! SIGINT and SIGTERM for an engine that runs alone (a dry scene, [`crate::drive::drive_alone`]).
//!
//! A coupled engine learns of the signal from its iceoryx2 node, which catches it; an engine
//! with no peer has no node, so it catches the signal here: the handler only raises a flag,
//! and the step loop, which looks at it every step, stops, keeps what it wrote (flushes the
//! outputs) and returns the interruption as its error, as a coupled engine does.

use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Routes SIGINT and SIGTERM to [`requested`] instead of ending the process.
pub fn install() {
    // SAFETY: installs a handler that only stores to an atomic.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

/// Whether a SIGINT or SIGTERM arrived since [`install`].
pub fn requested() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}
