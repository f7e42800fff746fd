//! rollwatch: an onboard rollover-stability monitor for farm tractors.
//!
//! The library is the adapters around the pure core (`rollwatch_core`) and the iceoryx2
//! crate (`rollwatch_ipc`), both re-exported here under their old paths: configuration
//! files, candump logs, SocketCAN, the daemon's loop, the replay, the display, plots. See
//! ARCHITECTURE.md for the map.

pub use rollwatch_core::{
    calibrate, daemon_settings, envelope, estimator, math, model, monitor, pipeline, status, time,
    vehicle,
};
pub use rollwatch_ipc::{control, guard, services};

pub mod builtin_scenarios;
pub mod can;
pub mod clock;
pub mod config;
pub mod config_source;
pub mod control_socket;
pub mod daemon;
pub mod display;
pub mod display_terminal;
pub mod exit;
pub mod plot;
pub mod replay;
pub mod simulate;
pub mod source;
pub mod state_file;
pub mod switching;
pub mod timeline;
