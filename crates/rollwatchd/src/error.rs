//! Why the daemon stopped other than cleanly, and the exit status of each.

use rollwatch_io::source::SourceError;
use rollwatch_ipc::services::ServiceError;

/// Why the daemon stopped other than cleanly; each kind has its exit status (the table in
/// docs/daemon.md).
#[derive(Debug, Clone, PartialEq)]
pub enum DaemonError {
    /// Options that cannot work together (exit 2).
    Usage(String),
    /// Another rollwatchd owns the services or the control socket, or another program
    /// made a service of rollwatchd's name (exit 73, EX_CANTCREAT).
    AlreadyRunning(String),
    /// iceoryx2 could not be set up: its files, their permissions (exit 71, EX_OSERR).
    Ipc(String),
    /// A process that is not rollwatchd holds a service of rollwatchd's name (exit 75,
    /// EX_TEMPFAIL: systemd starts the daemon again, and it takes over once that process
    /// is gone — unlike 73, which the unit does not retry).
    Squatted(String),
    /// The daemon ran and stopped, but the `--record` file lost frames (exit 74,
    /// EX_IOERR): a black box that cannot write must not look complete.
    RecordingIncomplete(String),
    /// The frame source cannot be had (its own exit status: 2 or 66).
    Source(SourceError),
    /// The configuration cannot work as given (exit 78).
    Config(String),
    /// Anything else that stops it (exit 1).
    Failed(String),
}

impl From<SourceError> for DaemonError {
    fn from(e: SourceError) -> Self {
        DaemonError::Source(e)
    }
}

impl rollwatch_io::exit::ExitStatus for DaemonError {
    fn exit_status(&self) -> u8 {
        use rollwatch_io::exit;
        match self {
            DaemonError::Usage(_) => exit::USAGE,
            DaemonError::AlreadyRunning(_) => exit::CANNOT_CREATE,
            DaemonError::Ipc(_) => exit::OS_ERROR,
            DaemonError::Squatted(_) => exit::TEMPORARY,
            DaemonError::RecordingIncomplete(_) => exit::IO_ERROR,
            DaemonError::Source(e) => e.exit_status(),
            DaemonError::Config(_) => exit::CONFIG,
            DaemonError::Failed(_) => exit::FAILED,
        }
    }
}

impl std::fmt::Display for DaemonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DaemonError::Usage(m)
            | DaemonError::AlreadyRunning(m)
            | DaemonError::Ipc(m)
            | DaemonError::Squatted(m)
            | DaemonError::RecordingIncomplete(m)
            | DaemonError::Config(m)
            | DaemonError::Failed(m) => f.write_str(m),
            DaemonError::Source(e) => e.fmt(f),
        }
    }
}

impl From<ServiceError> for DaemonError {
    fn from(e: ServiceError) -> Self {
        match e {
            ServiceError::AlreadyRunning(m) | ServiceError::Foreign(m) => {
                DaemonError::AlreadyRunning(m)
            }
            ServiceError::Ipc(m) => DaemonError::Ipc(m),
            ServiceError::Settings(m) => DaemonError::Config(m),
            ServiceError::Squatted(m) => DaemonError::Squatted(m),
        }
    }
}
