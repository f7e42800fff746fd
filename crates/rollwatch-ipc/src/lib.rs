//! rollwatch's iceoryx2 side, shared by the daemon and its clients: the configuration
//! every participant must share and the services made for one writer each (`services`),
//! the status as iceoryx2 carries it (`services::StatusSample`), the read-only control
//! service's payloads (`control`), and what a client checks before it believes a sample
//! (`guard`), the client's connection to them (`reader`), a relaying client's reading of them (`feed`), and where iceoryx2 keeps its files (`root_path`: rollwatch's own, checked);
//! and the client of the daemon's control socket (`control_client`).
//! Built on the pure core; no daemon, terminal or command line here.

pub mod control;
pub mod control_client;
pub mod feed;
pub mod guard;
pub mod process;
pub mod reader;
pub mod root_path;
pub mod services;

// The core's modules these files name as `crate::…`.
pub(crate) use rollwatch_core::{daemon_settings, status};
#[cfg(test)]
pub(crate) use rollwatch_core::{monitor, vehicle};
