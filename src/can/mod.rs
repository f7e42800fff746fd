//! CAN input: frames, the J1939 / ISOBUS and NMEA 2000 decoders, sensor profiles, the
//! input stage that turns frames into measurements, candump logs, and the SocketCAN
//! adapter. Everything but `socket` is pure: bytes and timestamps in, values out.

pub mod candump;
pub mod encode;
pub mod frame;
pub mod input;
pub mod j1939;
pub mod message;
pub mod nmea2000;
pub mod pgn_names;
pub mod profile;
pub mod signal;
pub mod socket;
