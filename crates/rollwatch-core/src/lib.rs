//! rollwatch's pure core, sans-IO in the manner of smoltcp and quinn-proto: the vehicle
//! and its implements, the paper's rollover models and the envelope they give, the CAN
//! decoders and the input stage, the estimator, the monitor, and the `Pipeline` that
//! joins them, fed with frames and timestamps and asked for statuses. Nothing here opens
//! a socket or a file or reads a clock; the adapters (SocketCAN, candump logs, iceoryx2,
//! the terminal) live in the crates around it (`rollwatch-io`, `rollwatch-ipc`, `rollwatchd`,
//! `rollwatch-display`, `rollwatch-cli`). See ARCHITECTURE.md.

#![cfg_attr(not(any(test, feature = "std")), no_std)]

extern crate alloc;

pub mod alarm;
pub mod calibrate;
pub mod can;
pub mod daemon_settings;
pub mod envelope;
pub mod estimator;
pub mod fixed_array;
pub mod math;
pub mod model;
pub mod monitor;
pub mod overturn;
pub mod pipeline;
pub mod position;
pub mod recorder;
pub mod settling;
pub mod status;
pub mod time;
pub mod tyre_roll;
pub mod vehicle;
