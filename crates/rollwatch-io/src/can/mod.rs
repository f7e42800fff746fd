//! CAN at the edges: candump logs read and written, a SocketCAN socket, and the names of
//! common PGNs for `rollwatch decode`. The decoders themselves are the core's
//! (`rollwatch_core::can`).

pub mod candump;
pub mod pgn_names;
pub mod socket;
