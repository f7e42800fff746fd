//! CAN input: the core's frames, decoders, profiles and input stage
//! (`rollwatch_core::can`, re-exported here), and the adapters around them: candump logs
//! and the SocketCAN socket.

pub use rollwatch_core::can::*;

pub mod candump;
pub mod pgn_names;
pub mod socket;
