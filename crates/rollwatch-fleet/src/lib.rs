//! rollwatch on the farm's network, over Zenoh (docs/fleet.md): the tractor's bridge
//! (`bridge` decides, `bridge_run` does the I/O), the office's view of the fleet
//! (`office` decides, `office_run` does the I/O; `office_words` says it — the
//! terminal screen is rollwatch-cli's, the web page rollwatch-web's), a router, and what
//! they share: the key space (`keys`), the messages (`wire`), the status rate
//! (`limiter`), the journal of what must not be lost (`journal`) and the Zenoh
//! configurations (`link`). The crate of rollwatch that links zenoh
//! (the tool and rollwatch-web reach it through this one).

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
pub mod office_words;
pub mod router;
pub mod wire;
