//! The integration tests, one binary (one link instead of one per file): each module is
//! what a `tests/NAME.rs` was. Apart: `tests/vcan.rs` (real SocketCAN, run in the VM by
//! .ci/run) and `tests/no_alloc.rs` (a counting global allocator, alone in its process).
//! `cargo test --test it MODULE::` runs one module.

#[path = "../common/mod.rs"]
mod common;

mod alarm;
mod architecture;
mod c_header;
mod can_decode;
mod can_input;
mod cli_calibrate;
mod cli_decode;
mod cli_demo;
mod cli_envelope;
mod config_errors;
mod daemon;
mod display_json;
mod display_screens;
mod display_tmux;
mod envelope_cbor;
mod envelope_family;
mod envelope_properties;
mod estimator;
mod estimator_drives;
mod estimator_settling;
mod event_replay;
mod first_hour;
mod fleet;
mod fuzz_inputs;
mod heartbeats;
mod implement_state;
mod integrity;
mod integrity_second_pass;
mod model_c;
mod monitor;
mod overturn;
mod paper_numbers;
mod position;
mod real_logs;
mod recorder;
mod replay_offline;
mod robustness;
mod scenarios;
mod second_hour;
mod survives_matrix;
mod web;
