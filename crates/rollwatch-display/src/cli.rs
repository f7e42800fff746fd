//! rollwatch-display: the operator's warning display. A full-screen terminal UI fed by
//! rollwatchd over iceoryx2 (blocks on the event service; redraws at most 20 times a
//! second), or `--json` / `--once` for scripts.

use std::path::PathBuf;
use std::process::ExitCode;

use rollwatch_io::exit::ExitStatus;

use clap::Parser;

use crate::watch;

#[derive(Parser)]
#[command(
    name = "rollwatch-display",
    version,
    about = "Operator warning display for rollwatchd"
)]
struct Args {
    /// Configuration whose [daemon] settings name the services. Default:
    /// $ROLLWATCH_CONFIG, /etc/rollwatch/rollwatch.toml, else the built-in defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// One JSON object per status on stdout instead of the screen.
    #[arg(long)]
    json: bool,
    /// Print the current status and exit (the line `rollwatch watch --once` prints, or
    /// with --json its object) — a health check: 0 below --fail-on; 1 at or above it,
    /// or not believed; 69 when no rollwatchd publishes.
    #[arg(long)]
    once: bool,
    /// With --once: the level that fails the check, caution, warning, danger or fault
    /// (SETTLING counts as fault).
    #[arg(long, requires = "once", default_value = "fault", value_parser = watch::parse_fail_on)]
    fail_on: rollwatch_core::monitor::Level,
    /// A status older than this (ms, on the monotonic clock, 100–10000): the daemon is
    /// quiet, show FAULT.
    #[arg(long, default_value_t = 1000, value_parser = rollwatch_ipc::guard::parse_stale_ms)]
    stale_ms: u64,
    /// Run this (sh -c) on entering WARNING or DANGER, besides the terminal bell.
    #[arg(long)]
    alarm_command: Option<String>,
}

/// The binary's body.
pub fn main() -> ExitCode {
    let args = Args::parse();
    let found = rollwatch_io::config_source::find_client(
        args.config.as_deref(),
        rollwatch_io::config_source::Fallback::BuiltIn,
    );
    let cfg = match found {
        Ok((c, _)) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(e.exit_status());
        }
    };
    if args.json || args.once {
        // --json: one JSON object per status, every one (scripts read this); --once
        // alone: the line `rollwatch watch --once` prints.
        let opts = watch::WatchOptions {
            json: args.json,
            once: args.once,
            fail_on: args.fail_on,
            all: true,
            wait_s: if args.once { 5.0 } else { 86_400.0 },
            stale_ms: args.stale_ms,
            stamp: None,
        };
        return match watch::run(&cfg, opts) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(crate::error::client_exit_status(&e))
            }
        };
    }
    let opts = crate::terminal::TerminalOptions {
        stale_ms: args.stale_ms,
        alarm_command: args.alarm_command.clone(),
    };
    match crate::terminal::run(&cfg, &opts, None) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_status())
        }
    }
}
