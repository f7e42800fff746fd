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
    #[arg(long)]
    listen: Vec<String>,
    /// Print a router configuration (zenohd's format, for `zenohd -c` or
    /// `--router --router-config`) for --fleet, its --tractor and --office names, on
    /// --listen, with --tls-* and the access rules (docs/fleet.md), and exit.
    #[arg(long, requires = "fleet")]
    print_router_config: bool,
    /// With --print-router-config: the fleet (`rollwatch/<fleet>/…`).
    #[arg(long)]
    fleet: Option<String>,
    /// A tractor of the fleet (its certificate's common name); repeatable.
    #[arg(long)]
    tractor: Vec<String>,
    /// An office (its certificate's common name); repeatable.
    #[arg(long)]
    office: Vec<String>,
    /// The CA that signed every certificate of the fleet.
    #[arg(long)]
    tls_root_ca: Option<PathBuf>,
    /// The router's certificate.
    #[arg(long)]
    tls_cert: Option<PathBuf>,
    /// The key of --tls-cert.
    #[arg(long)]
    tls_key: Option<PathBuf>,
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
    if args.print_router_config {
        return print_router_config(&args);
    }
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

fn print_router_config(args: &Args) -> ExitCode {
    let fleet = args.fleet.clone().unwrap_or_default();
    for n in std::iter::once(&fleet)
        .chain(&args.tractor)
        .chain(&args.office)
    {
        if let Err(e) = rollwatch_io::config::check_key_name(n) {
            eprintln!("error: {e}");
            return ExitCode::from(exit::USAGE);
        }
    }
    let tls = crate::link::TlsFiles {
        root_ca: args.tls_root_ca.clone(),
        cert: args.tls_cert.clone(),
        key: args.tls_key.clone(),
    };
    let secured = tls.root_ca.is_some() && tls.cert.is_some() && tls.key.is_some();
    if !secured {
        eprintln!(
            "error: the access rules know tractors by their certificates: --tls-root-ca, --tls-cert and --tls-key are needed"
        );
        return ExitCode::from(exit::USAGE);
    }
    let listen = if args.listen.is_empty() {
        vec!["tls/0.0.0.0:7447".to_string()]
    } else {
        args.listen.clone()
    };
    let acl = crate::acl::access_control(&fleet, &args.tractor, &args.office);
    let c = crate::link::router(&listen, &tls, Some(acl));
    println!("{}", serde_json::to_string_pretty(&c).unwrap_or_default());
    ExitCode::SUCCESS
}
