//! rollwatch: an onboard rollover-stability monitor for farm tractors.
//!
//! The library is the pure core — configuration, the paper's static rollover models and
//! the envelope they produce — plus thin adapters (plotting) used by the binaries. See
//! ARCHITECTURE.md for the map.

pub mod builtin_scenarios;
pub mod calibrate;
pub mod can;
pub mod clock;
pub mod config;
pub mod config_source;
pub mod control;
pub mod control_socket;
pub mod daemon;
pub mod daemon_settings;
pub mod display;
pub mod display_terminal;
pub mod envelope;
pub mod estimator;
pub mod guard;
pub mod model;
pub mod monitor;
pub mod pipeline;
pub mod plot;
pub mod replay;
pub mod services;
pub mod simulate;
pub mod source;
pub mod state_file;
pub mod status;
pub mod switching;
pub mod timeline;
pub mod vehicle;
