//! `rollwatch-fleet`: the tractor's bridge (default), or a router for the office
//! (`--router`). See `rollwatch-fleet --help` and docs/fleet.md.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rollwatch_io::exit::{self, ExitStatus};

#[derive(Parser)]
#[command(
    name = "rollwatch-fleet",
    version,
    about = "The tractor's link to the farm office over Zenoh (or, with --router, the office's router)"
)]
struct Args {
    /// Vehicle configuration with a [fleet] table. Default: $ROLLWATCH_CONFIG, else
    /// /etc/rollwatch/rollwatch.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// A daemon status older than this (ms, 100–10000) is not believed: the fleet hears
    /// FAULT with the reason.
    #[arg(long, default_value_t = 1000, value_parser = rollwatch_ipc::guard::parse_stale_ms)]
    stale_ms: u64,
    /// Run a Zenoh router instead (the office's), until SIGTERM.
    #[arg(long)]
    router: bool,
    /// With --router: a Zenoh configuration file (zenohd's format, e.g.
    /// config/fleet/router.json5: listen endpoints, TLS, access control).
    #[arg(long, requires = "router")]
    router_config: Option<PathBuf>,
    /// With --router: listen here (e.g. tcp/127.0.0.1:7447), over the file's endpoints.
    #[arg(long, requires = "router")]
    listen: Vec<String>,
    /// Log level (overrides RUST_LOG): error, warn, info, debug, trace.
    #[arg(long)]
    log_level: Option<String>,
}

fn init_logging(level: Option<&str>) {
    use tracing_subscriber::EnvFilter;
    let filter = match level {
        Some(l) => EnvFilter::new(l),
        None => {
            EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info,zenoh=error"))
        }
    };
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
}

/// The binary's body.
pub fn main() -> ExitCode {
    let args = Args::parse();
    init_logging(args.log_level.as_deref());
    rollwatch_io::stop_signal::install_signal_handlers();
    if args.router {
        return match crate::router::run(args.router_config.as_deref(), &args.listen) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(exit::CONFIG)
            }
        };
    }
    let cfg = match rollwatch_io::config_source::find(
        args.config.as_deref(),
        rollwatch_io::config_source::Fallback::Required,
    ) {
        Ok((c, _)) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(e.exit_status());
        }
    };
    match crate::bridge_run::run(&cfg, args.stale_ms) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(match e {
                crate::bridge_run::BridgeError::Config(_) => exit::CONFIG,
                crate::bridge_run::BridgeError::Ipc(_) => exit::OS_ERROR,
            })
        }
    }
}
