//! Why the display or a status client stopped, and the exit status of each.

use rollwatch_io::exit::{self, ExitStatus};
use rollwatch_ipc::services::{ClientError, ServiceError};

/// Why the display stopped other than by q / Ctrl-C.
#[derive(Debug)]
pub enum DisplayError {
    /// The services: no daemon, settings iceoryx2 cannot use, iceoryx2 itself.
    Client(ClientError),
    /// Standard input and output are not a terminal (scripts use `--json`/`--once`).
    NoTerminal,
    /// The terminal failed under us (input, drawing).
    Terminal(std::io::Error),
}

impl From<ClientError> for DisplayError {
    fn from(e: ClientError) -> Self {
        DisplayError::Client(e)
    }
}

impl From<ServiceError> for DisplayError {
    fn from(e: ServiceError) -> Self {
        DisplayError::Client(ClientError::Service(e))
    }
}

impl From<std::io::Error> for DisplayError {
    fn from(e: std::io::Error) -> Self {
        DisplayError::Terminal(e)
    }
}

impl std::fmt::Display for DisplayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DisplayError::Client(e) => e.fmt(f),
            DisplayError::NoTerminal => f.write_str(
                "rollwatch-display needs a terminal (its standard input and output are not \
                 one); for scripts and services without a screen use --json or --once",
            ),
            DisplayError::Terminal(e) => write!(f, "rollwatch-display: the terminal: {e}"),
        }
    }
}

impl std::error::Error for DisplayError {}

/// The exit status of a client's error: no daemon is 69 as for `implement set`; settings
/// iceoryx2 cannot use, 78; anything else, 1.
pub fn client_exit_status(e: &ClientError) -> u8 {
    match e {
        ClientError::NoDaemon(_) => exit::UNAVAILABLE,
        ClientError::Service(ServiceError::Settings(_)) => exit::CONFIG,
        ClientError::Service(_) | ClientError::Failed(_) => exit::FAILED,
    }
}

impl ExitStatus for DisplayError {
    fn exit_status(&self) -> u8 {
        match self {
            DisplayError::Client(e) => client_exit_status(e),
            DisplayError::NoTerminal | DisplayError::Terminal(_) => exit::FAILED,
        }
    }
}
