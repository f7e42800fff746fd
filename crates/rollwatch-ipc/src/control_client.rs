//! The client side of rollwatchd's control socket (a Unix stream socket, one request
//! line, one answer line): `rollwatch implement set`, `rollwatch alarm cancel`,
//! `rollwatch mark` and the display's cancel key. The daemon's side is
//! `rollwatchd::control_socket`; who may ask what is decided there, by the peer's
//! credentials.

use std::io::{self, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::Duration;

/// Why a client's request got no answer.
#[derive(Debug)]
pub enum ClientError {
    /// Nothing listens at the path (no daemon, or switching disabled).
    NotRunning(String),
    Io(String),
}

/// Sends one request line to the socket at `path` and returns the answer line.
pub fn request(path: &Path, line: &str, timeout: Duration) -> Result<String, ClientError> {
    let mut s = UnixStream::connect(path).map_err(|e| {
        ClientError::NotRunning(format!(
            "no rollwatchd control socket at {} ({e}; [daemon] control_socket)",
            path.display()
        ))
    })?;
    let io = |e: io::Error| ClientError::Io(format!("{}: {e}", path.display()));
    s.set_read_timeout(Some(timeout)).map_err(io)?;
    s.set_write_timeout(Some(timeout)).map_err(io)?;
    s.write_all(format!("{line}\n").as_bytes()).map_err(io)?;
    let mut reply = Vec::with_capacity(128);
    let mut byte = [0u8; 1];
    while reply.len() < 4096 {
        match s.read(&mut byte) {
            Ok(0) => break,
            Ok(_) if byte[0] == b'\n' => break,
            Ok(_) => reply.push(byte[0]),
            Err(e) => return Err(io(e)),
        }
    }
    if reply.is_empty() {
        return Err(ClientError::Io(format!(
            "{}: rollwatchd closed the connection without an answer",
            path.display()
        )));
    }
    Ok(String::from_utf8_lossy(&reply).into_owned())
}
