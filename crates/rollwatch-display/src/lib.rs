//! The operator's display and the scripts' status client: the view (pure: state fed with
//! samples, rendered with ratatui), its terminal adapter (crossterm, iceoryx2), and
//! `watch`, the line and JSON client that `rollwatch watch` and `rollwatch-display --json`
//! share. `cli::main` is the `rollwatch-display` binary's body. See ARCHITECTURE.md.

pub mod cli;
pub mod error;
pub mod terminal;
pub mod view;
pub mod watch;
