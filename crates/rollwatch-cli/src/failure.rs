//! How a command fails: a message and its exit status (the table in README.md), and
//! the helpers every command uses to get its configuration, inputs and output right.

use std::io::Write;
use std::path::Path;

use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::config;
use rollwatch_io::config_source::{self, Fallback};
use rollwatch_io::exit::{self, ExitStatus};

/// A failure with its exit status.
pub(crate) struct Failure {
    pub(crate) code: u8,
    pub(crate) message: String,
}

impl Failure {
    pub(crate) fn new(code: u8, message: impl Into<String>) -> Failure {
        Failure {
            code,
            message: message.into(),
        }
    }
}

/// A typed error becomes a failure with the exit status its type gives.
macro_rules! failure_from {
    ($($t:ty),* $(,)?) => {$(
        impl From<$t> for Failure {
            fn from(e: $t) -> Self {
                Failure::new(e.exit_status(), e.to_string())
            }
        }
    )*};
}

failure_from!(
    config::ConfigError,
    rollwatch_io::simulate::ScenarioError,
    rollwatch_io::replay::PipelineError,
    rollwatch_io::replay::NoSuchImplement,
    rollwatch_display::error::DisplayError,
    rollwatchd::error::DaemonError,
);

impl From<rollwatch_ipc::services::ClientError> for Failure {
    fn from(e: rollwatch_ipc::services::ClientError) -> Self {
        Failure::new(
            rollwatch_display::error::client_exit_status(&e),
            e.to_string(),
        )
    }
}

impl From<String> for Failure {
    fn from(message: String) -> Self {
        Failure::new(1, message)
    }
}

/// A missing input file is exit 66 everywhere, said before anything else happens.
pub(crate) fn require_input(path: &Path, what: &str) -> Result<(), Failure> {
    if path.as_os_str() == "-" || path.exists() {
        return Ok(());
    }
    Err(Failure::new(
        exit::NO_INPUT,
        format!("{}: no such {what}", path.display()),
    ))
}

/// The configuration by the one search order (rollwatch falls back to the built-in paper
/// tractor).
pub(crate) fn load_config(flag: Option<&Path>) -> Result<VehicleConfig, Failure> {
    Ok(config_source::find(flag, Fallback::BuiltIn)?.0)
}

/// [`load_config`] for a client of the daemon (`watch`, `status`, `implement`, `alarm`,
/// `mark`, `fleet`): a file with only `[daemon]` is enough.
pub(crate) fn load_client_config(flag: Option<&Path>) -> Result<VehicleConfig, Failure> {
    Ok(config_source::find_client(flag, Fallback::BuiltIn)?.0)
}

/// [`load_config`], with the configuration's name for a summary: its path, or "the
/// built-in paper tractor".
pub(crate) fn load_named_config(flag: Option<&Path>) -> Result<(VehicleConfig, String), Failure> {
    let (cfg, origin) = config_source::find(flag, Fallback::BuiltIn)?;
    let name = origin.path().map_or_else(
        || "the built-in paper tractor".to_string(),
        |p| p.display().to_string(),
    );
    Ok((cfg, name))
}

/// Writes `bytes` to standard output; a reader that closed it early (`| head`) ends the
/// output quietly, as cat does.
pub(crate) fn write_stdout(bytes: &[u8]) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    match out.write_all(bytes).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(Failure::new(1, format!("standard output: {e}")))
        }
        _ => Ok(()),
    }
}
