//! SIGTERM and SIGINT: one flag per process that its loop looks at, set by our own
//! handlers (iceoryx2's are disabled) or by `request_stop` when a loop runs inside
//! another program (the daemon in the demo). rollwatchd, `rollwatch replay --onto`,
//! the fleet bridge and the office share it.

use std::sync::atomic::{AtomicBool, Ordering};

/// Set by SIGTERM / SIGINT.
static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// Installs our own SIGTERM/SIGINT handlers.
pub fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
    }
}

/// Asks the loop running in this process to stop (as SIGTERM would).
pub fn request_stop() {
    STOP.store(true, Ordering::Relaxed);
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}
