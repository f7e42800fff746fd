//! CAN input, pure: frames, the J1939 / ISOBUS and NMEA 2000 decoders, sensor profiles,
//! the encoders the simulator and tests use, and the input stage that turns frames into
//! measurements. Bytes and timestamps in, values out. The candump reader and the SocketCAN
//! adapter are `rollwatch_io::can`'s.

pub mod encode;
pub mod fast_packet;
pub mod frame;
pub mod input;
pub mod j1939;
pub mod message;
pub mod nmea2000;
pub mod profile;
pub mod sender_watch;
pub mod signal;
