//! rollwatchd, the daemon: the run loop that drives the core's `Pipeline` from a frame
//! source and publishes over iceoryx2, the control socket and the rules it applies, the
//! persisted implement choice. `cli::main` is the `rollwatchd` binary's body. See
//! ARCHITECTURE.md.

mod alarm;
pub mod cli;
pub mod control_socket;
pub mod error;
mod event_writer;
pub mod realtime;
mod recorder;
pub mod run_loop;
/// The process's stop flag (rollwatch-io's, shared with the other programs' loops).
pub use rollwatch_io::stop_signal as signals;
pub mod state_file;
mod switcher;
pub mod switching;

// An implement name the configuration accepts fits the control service's name field.
const _: () =
    assert!(rollwatch_io::config::MAX_IMPLEMENT_NAME_BYTES < rollwatch_ipc::control::NAME_LEN);
