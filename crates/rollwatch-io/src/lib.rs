//! rollwatch's files, logs, sockets and clocks: what stands between the pure core
//! (`rollwatch_core`) and the world, shared by the daemon, the display and the
//! command-line tool. The configuration file and where it is found, candump logs and
//! SocketCAN, the frame sources over them, the offline replay, the scenario simulator and
//! its built-in scenarios, the timeline writers (CSV, JSON lines, CBOR), the clocks, and
//! the exit statuses every binary shares. See ARCHITECTURE.md.

pub mod builtin_scenarios;
pub mod can;
pub mod clock;
pub mod config;
pub mod config_source;
pub mod event_file;
pub mod exit;
pub mod replay;
pub mod simulate;
pub mod source;
pub mod stop_signal;
pub mod timeline;
