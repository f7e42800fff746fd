//! rollwatch on the farm's network, over Zenoh (docs/fleet.md): the tractor's bridge
//! (`bridge` decides, `bridge_run` does the I/O), the office's view of the fleet
//! (`office` decides, `office_run` does the I/O and the screen), a router, and what
//! they share: the key space (`keys`), the messages (`wire`), the status rate
//! (`limiter`), the journal of what must not be lost (`journal`) and the Zenoh
//! configurations (`link`). The only crate of rollwatch that links zenoh.

pub mod acl;
pub mod bridge;
pub mod bridge_run;
pub mod cli;
pub mod journal;
pub mod journal_file;
pub mod keys;
pub mod limiter;
pub mod link;
pub mod office;
pub mod office_run;
pub mod office_view;
pub mod router;
pub mod wire;
