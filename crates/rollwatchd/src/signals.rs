//! SIGTERM and SIGINT: a flag the loop looks at, set by our own handlers (iceoryx2's
//! are disabled) or by `request_stop` when the daemon runs inside another program (the
//! demo).

use std::sync::atomic::{AtomicBool, Ordering};

/// Set by SIGTERM / SIGINT.
static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// Installs our own SIGTERM/SIGINT handlers (iceoryx2's are disabled).
pub fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
    }
}

/// Asks a daemon running in this process to stop (as SIGTERM would).
pub fn request_stop() {
    STOP.store(true, Ordering::Relaxed);
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}
