//! rollwatchd: reads the tractor's sensors from CAN, estimates its slope, and publishes
//! rollover margins and warnings over iceoryx2. See `rollwatchd --help`.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::run_loop::{self, RunOptions, SourceSpec};
use crate::signals;
use clap::Parser;
use rollwatch_io::exit::ExitStatus;

#[derive(Parser)]
#[command(
    name = "rollwatchd",
    version,
    about = "Rollover-stability monitor daemon"
)]
struct Args {
    /// Vehicle configuration (TOML). Default: $ROLLWATCH_CONFIG, else
    /// /etc/rollwatch/rollwatch.toml; there is no built-in fallback for the daemon.
    #[arg(long)]
    config: Option<PathBuf>,
    /// `can:IFACE` (default: the configuration's [daemon] interface) or `log:FILE`.
    #[arg(long)]
    source: Option<String>,
    /// Replay speed for a log source (1 = recorded timing, 0 = as fast as possible).
    /// Default: 1 for a file, 0 for `log:-` (standard input is paced by its arrival:
    /// `candump -L can0 | rollwatchd --source log:-` uses each frame as it comes).
    #[arg(long)]
    speed: Option<f64>,
    /// Record every frame received, with its receive time, to this candump log.
    #[arg(long)]
    record: Option<PathBuf>,
    /// With a log source: exit when the log ends.
    #[arg(long)]
    exit_at_end: bool,
    /// With a log source: play it again and again; at each start the estimator and the
    /// monitor start afresh (the log's end is not its start).
    #[arg(long = "loop")]
    looping: bool,
    /// With a log source: stamp each frame with the present time as it is handed to the
    /// frame path (a live rehearsal, as a CAN socket stamps what it receives) instead of
    /// keeping its recorded time.
    #[arg(long)]
    stamp_now: bool,
    /// Log level (overrides RUST_LOG): error, warn, info, debug, trace.
    #[arg(long)]
    log_level: Option<String>,
}

/// Log level: --log-level, else RUST_LOG, else the configuration's, else info. Under
/// systemd (JOURNAL_STREAM set) structured records go to journald; on a terminal,
/// human-readable lines to stderr.
fn init_logging(cli: Option<&str>, config: Option<&str>) {
    use tracing_subscriber::EnvFilter;
    use tracing_subscriber::prelude::*;
    let filter = match cli {
        Some(l) => EnvFilter::new(l),
        None => EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| EnvFilter::new(config.unwrap_or("info"))),
    };
    if std::env::var_os("JOURNAL_STREAM").is_some() {
        if let Ok(journald) = tracing_journald::layer() {
            tracing_subscriber::registry()
                .with(filter)
                .with(journald)
                .init();
            return;
        }
    }
    // Colour codes only for a terminal that wants them (not into pipes, files or the
    // journal's stderr capture).
    use std::io::IsTerminal;
    let colour = std::io::stderr().is_terminal()
        && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(colour)
        .init();
}

/// The binary's body.
pub fn main() -> ExitCode {
    let args = Args::parse();
    signals::install_signal_handlers();
    let found = rollwatch_io::config_source::find(
        args.config.as_deref(),
        rollwatch_io::config_source::Fallback::Required,
    );
    let cfg = match found {
        Ok((c, _)) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(e.exit_status());
        }
    };
    init_logging(args.log_level.as_deref(), cfg.daemon.log_level.as_deref());
    let spec = match args.source.as_deref() {
        None => Ok(SourceSpec::Can(cfg.daemon.interface.clone())),
        Some(s) => SourceSpec::parse(s, args.speed, args.looping, args.stamp_now),
    };
    // A missing input is exit 66, as for every rollwatch program; options that cannot
    // work, 2.
    let source = match spec.and_then(|s| s.check().map(|()| s)) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(e.exit_status());
        }
    };
    let opts = RunOptions {
        source,
        record: args.record,
        exit_at_end: args.exit_at_end,
    };
    match run_loop::run(&cfg, &cfg.daemon, opts) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // To the journal under systemd, to stderr otherwise (once).
            tracing::error!("{e}");
            ExitCode::from(e.exit_status())
        }
    }
}
