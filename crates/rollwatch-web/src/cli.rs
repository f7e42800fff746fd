//! `rollwatch-web`: the cab page on 127.0.0.1:8080 by default (or, with `--fleet`, the
//! office page); elsewhere with TLS and a token (`access`). See `rollwatch-web --help`
//! and docs/web.md.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;

use clap::Parser;
use iceoryx2::prelude::*;
use rollwatch_io::exit::{self, ExitStatus};

use crate::access::{self, Exposure};
use crate::server::{AppState, Counters, FleetApp};
use crate::snapshot::CabSnapshot;
use zenoh::Wait;

#[derive(Parser)]
#[command(
    name = "rollwatch-web",
    version,
    about = "rollwatch in a web browser: the cab page for a tablet or a phone, served from the tractor; with --fleet, the farm office's page"
)]
struct Args {
    /// Vehicle configuration. Default: $ROLLWATCH_CONFIG, else
    /// /etc/rollwatch/rollwatch.toml. With --fleet: only read for its [fleet] table
    /// (endpoints, TLS files), when given or when --connect is not.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Serve the office page of this fleet (`rollwatch/<fleet>/…` over Zenoh) instead
    /// of the local daemon's cab page.
    #[arg(long)]
    fleet: Option<String>,
    /// With --fleet: the router to connect to (e.g. tcp/127.0.0.1:7447); repeatable.
    /// Default: the configuration's [fleet] endpoints.
    #[arg(long, requires = "fleet")]
    connect: Vec<String>,
    /// With --fleet: a tractor's status older than this (ms, 500–60000) is not
    /// current: its card and its cab page say so instead of showing its level.
    #[arg(long, default_value_t = 3000, requires = "fleet",
          value_parser = clap::value_parser!(u64).range(500..=60000))]
    tractor_stale_ms: u64,
    /// Where to listen. Anything but the loopback needs --tls-cert, --tls-key and
    /// --token-file.
    #[arg(long, default_value = "127.0.0.1:8080")]
    listen: SocketAddr,
    /// The server's certificate chain (PEM): serve HTTPS.
    #[arg(long, requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// The key of --tls-cert (PEM).
    #[arg(long, requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// A file whose first line is the access token (at least 24 characters; not
    /// readable by other users).
    #[arg(long)]
    token_file: Option<PathBuf>,
    /// A status older than this (ms, 100–10000) is not believed; the page calls its
    /// data stale after as long without a message.
    #[arg(long, default_value_t = 1000, value_parser = rollwatch_ipc::guard::parse_stale_ms)]
    stale_ms: u64,
    /// Pages that may be open at once (each holds a stream).
    #[arg(long, default_value_t = 32, value_parser = clap::value_parser!(u16).range(1..=1024))]
    max_pages: u16,
    /// Log level (overrides RUST_LOG): error, warn, info, debug, trace.
    #[arg(long)]
    log_level: Option<String>,
}

fn init_logging(level: Option<&str>) {
    use tracing_subscriber::EnvFilter;
    let filter = match level {
        Some(l) => EnvFilter::new(l),
        None => EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")),
    };
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
}

/// The token file's token, refusing a file other users may read. The mode is read from
/// the descriptor that is read (no swap of the file between the check and the read).
fn read_token(p: &Path) -> Result<String, String> {
    use std::io::Read;
    use std::os::unix::fs::MetadataExt;
    let named = |e: &dyn std::fmt::Display| format!("--token-file {}: {e}", p.display());
    let f = std::fs::File::open(p).map_err(|e| named(&e))?;
    let meta = f.metadata().map_err(|e| named(&e))?;
    if meta.mode() & 0o004 != 0 {
        return Err(format!(
            "--token-file {}: readable by every user (mode {:o}): chmod o-r it",
            p.display(),
            meta.mode() & 0o777
        ));
    }
    let mut text = String::new();
    f.take(64 * 1024)
        .read_to_string(&mut text)
        .map_err(|e| named(&e))?;
    access::parse_token(&text).map_err(|e| named(&e))
}

/// The binary's body.
pub fn main() -> ExitCode {
    let args = Args::parse();
    init_logging(args.log_level.as_deref());
    rollwatch_io::stop_signal::install_signal_handlers();
    let fail = |code: u8, msg: String| {
        eprintln!("error: {msg}");
        ExitCode::from(code)
    };
    let exposure = Exposure {
        listen: args.listen,
        tls: args.tls_cert.is_some(),
        token: args.token_file.is_some(),
    };
    if let Err(e) = access::check_exposure(exposure) {
        return fail(exit::USAGE, e);
    }
    let token = match &args.token_file {
        Some(p) => match read_token(p) {
            Ok(t) => Some(t),
            Err(e) => return fail(exit::CONFIG, e),
        },
        None => None,
    };
    let tls = match (&args.tls_cert, &args.tls_key) {
        (Some(c), Some(k)) => match crate::tls::server_config(c, k) {
            Ok(t) => Some(t),
            Err(e) => return fail(exit::CONFIG, e),
        },
        _ => None,
    };
    // Bound before anything starts, so a port in use is said at once.
    let std_listener = match std::net::TcpListener::bind(args.listen)
        .and_then(|l| l.set_nonblocking(true).map(|()| l))
    {
        Ok(l) => l,
        Err(e) => {
            return fail(
                exit::OS_ERROR,
                format!("cannot listen on {}: {e}", args.listen),
            );
        }
    };
    let local = std_listener.local_addr().ok();
    let stop = Arc::new(AtomicBool::new(false));
    let started = match &args.fleet {
        Some(fleet) => start_fleet(&args, fleet, stop.clone()),
        None => start_cab(&args, stop.clone()),
    };
    let source = match started {
        Ok(s) => s,
        Err((code, e)) => return fail(code, e),
    };
    let counters = Arc::new(Counters::default());
    let state = AppState {
        cab: source.cab,
        fleet: source.fleet,
        token: token.map(Into::into),
        tls: tls.is_some(),
        stale_ms: args.stale_ms,
        streams: Arc::new(AtomicUsize::new(0)),
        max_streams: usize::from(args.max_pages),
        counters: counters.clone(),
        title: source.title.into(),
    };
    let failed_handshakes = Arc::new(AtomicU64::new(0));
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => return fail(exit::OS_ERROR, format!("tokio: {e}")),
    };
    let scheme = if tls.is_some() { "https" } else { "http" };
    let served = rt.block_on(async {
        let tcp = tokio::net::TcpListener::from_std(std_listener)
            .map_err(|e| format!("cannot listen on {}: {e}", args.listen))?;
        let app = crate::routes::router(state);
        let server = match tls {
            Some(t) => {
                let l = crate::tls::TlsListener::new(tcp, t, failed_handshakes.clone())
                    .map_err(|e| format!("TLS listener: {e}"))?;
                tokio::spawn(async move { axum::serve(l, app).await })
            }
            None => tokio::spawn(async move { axum::serve(tcp, app).await }),
        };
        if let Some(a) = local {
            tracing::info!("serving the {} page on {scheme}://{a}/", source.page);
            // The line a test or a script waits for.
            eprintln!("rollwatch-web: listening on {scheme}://{a}/");
        }
        while !rollwatch_io::stop_signal::stop_requested() {
            if server.is_finished() {
                return match server.await {
                    Ok(Ok(())) => Ok(()),
                    Ok(Err(e)) => Err(format!("server: {e}")),
                    Err(e) => Err(format!("server task: {e}")),
                };
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        server.abort();
        Ok::<(), String>(())
    });
    stop.store(true, Ordering::Relaxed);
    let read = (source.join)();
    tracing::info!(
        pages_opened = counters.pages_opened.load(Ordering::Relaxed),
        streams_refused = counters.streams_refused.load(Ordering::Relaxed),
        denied = counters.denied.load(Ordering::Relaxed),
        failed_handshakes = failed_handshakes.load(Ordering::Relaxed),
        read,
        "rollwatch-web stopped"
    );
    match served {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(exit::FAILED, e),
    }
}

/// What serves the page: the local daemon's reader, or the fleet's.
struct Source {
    cab: tokio::sync::watch::Receiver<CabSnapshot>,
    fleet: Option<FleetApp>,
    title: String,
    page: &'static str,
    /// Stops waiting for the reader and says what it counted.
    join: Box<dyn FnOnce() -> String>,
}

type Refused = (u8, String);

/// The cab server: the local daemon read on a thread of its own.
fn start_cab(args: &Args, stop: Arc<AtomicBool>) -> Result<Source, Refused> {
    let (cfg, _) = rollwatch_io::config_source::find(
        args.config.as_deref(),
        rollwatch_io::config_source::Fallback::Required,
    )
    .map_err(|e| (e.exit_status(), e.to_string()))?;
    let ice = rollwatch_ipc::services::iceoryx2_config(&cfg.daemon)
        .map_err(|e| (exit::OS_ERROR, e.to_string()))?;
    let names: Vec<String> = std::iter::once("none".to_string())
        .chain(cfg.implements.iter().map(|i| i.name.clone()))
        .collect();
    let (tx, rx) = tokio::sync::watch::channel(CabSnapshot::default());
    // iceoryx2's ports stay on the thread that made them: the node is made there, and
    // its error comes back here.
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
    let daemon = cfg.daemon.clone();
    let stale_ms = args.stale_ms;
    let reader = std::thread::Builder::new()
        .name("daemon-reader".into())
        .spawn(move || {
            let node =
                match rollwatch_ipc::services::client_node(&ice, SignalHandlingMode::Disabled) {
                    Ok(n) => n,
                    Err(e) => {
                        let _ = ready_tx.send(Err(e.to_string()));
                        return crate::daemon_reader::ReaderCounters::default();
                    }
                };
            let _ = ready_tx.send(Ok(()));
            let feed = rollwatch_ipc::feed::DaemonFeed::new(
                node,
                &daemon,
                stale_ms,
                rollwatch_io::clock::monotonic_ns,
            );
            crate::daemon_reader::run(feed, names, tx, stop)
        })
        .map_err(|e| (exit::OS_ERROR, format!("reader thread: {e}")))?;
    match ready_rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err((exit::OS_ERROR, e)),
        Err(_) => return Err((exit::OS_ERROR, "the reader thread ended at once".into())),
    }
    Ok(Source {
        cab: rx,
        fleet: None,
        title: cfg.name.clone(),
        page: "cab",
        join: Box::new(move || format!("{:?}", reader.join().unwrap_or_default())),
    })
}

/// The office server: the fleet's key space read by the office's own code on a thread
/// of its own (the router waited for while it is not up, as `rollwatch fleet` does).
fn start_fleet(args: &Args, fleet: &str, stop: Arc<AtomicBool>) -> Result<Source, Refused> {
    rollwatch_io::config::check_key_name(fleet)
        .map_err(|e| (exit::USAGE, format!("--fleet {e}")))?;
    let from_file = if args.config.is_some() || args.connect.is_empty() {
        let (cfg, _) = rollwatch_io::config_source::find(
            args.config.as_deref(),
            rollwatch_io::config_source::Fallback::Required,
        )
        .map_err(|e| (e.exit_status(), e.to_string()))?;
        cfg.daemon.fleet
    } else {
        Default::default()
    };
    let endpoints = if args.connect.is_empty() {
        from_file.endpoints.clone()
    } else {
        args.connect.clone()
    };
    if endpoints.is_empty() {
        return Err((
            exit::USAGE,
            "--connect ENDPOINT (e.g. tcp/127.0.0.1:7447), or a configuration whose [fleet] \
             table has endpoints"
                .into(),
        ));
    }
    let opts = rollwatch_fleet::office_run::OfficeOptions {
        fleet: fleet.to_string(),
        mode: from_file.mode,
        endpoints,
        tls: rollwatch_fleet::link::TlsFiles::of(&from_file),
        json: false,
        on_alarm: None,
        for_s: None,
    };
    let (office_tx, office_rx) =
        tokio::sync::watch::channel(crate::snapshot::OfficeSnapshot::default());
    let streams = crate::snapshot::TractorStreams::default();
    // What Zenoh refuses is said now; the router is waited for on the reader's thread
    // (the page is up at once and says it waits).
    opts.tls
        .check()
        .map_err(|e| (exit::CONFIG, e.to_string()))?;
    rollwatch_fleet::link::check(&rollwatch_fleet::link::connecting(
        opts.mode,
        &opts.endpoints,
        &opts.tls,
    ))
    .map_err(|e| (exit::CONFIG, e.to_string()))?;
    // A run's number: the alarms of one run are numbered from 1, and a page keys its
    // acknowledgements by run and number.
    let run = rollwatch_io::clock::wall_ns().unsigned_abs() / 1_000_000;
    let session = Arc::new(std::sync::OnceLock::new());
    let (tx_streams, tx_session, stale_ms) =
        (streams.clone(), session.clone(), args.tractor_stale_ms);
    let thread = std::thread::Builder::new()
        .name("fleet-reader".into())
        .spawn(move || {
            let running = || !stop.load(Ordering::Relaxed);
            let (s, inputs) = match rollwatch_fleet::office_run::connect(&opts, running) {
                Ok(Some(x)) => x,
                Ok(None) => return Default::default(),
                Err(e) => {
                    tracing::error!("the fleet: {e}");
                    return Default::default();
                }
            };
            let _ = tx_session.set(s.clone());
            let reader = crate::fleet_reader::FleetReader {
                session: s.clone(),
                inputs,
                fleet: opts.fleet.clone(),
                stale_ms,
                run,
            };
            let c = reader.run(office_tx, tx_streams, stop);
            let _ = s.close().wait();
            c
        })
        .map_err(|e| (exit::OS_ERROR, format!("reader thread: {e}")))?;
    Ok(Source {
        cab: tokio::sync::watch::channel(CabSnapshot::default()).1,
        fleet: Some(FleetApp {
            office: office_rx,
            streams,
            session,
            fetching: Arc::new(AtomicUsize::new(0)),
            fleet: fleet.into(),
        }),
        title: format!("{fleet} office"),
        page: "office",
        join: Box::new(move || format!("{:?}", thread.join().unwrap_or_default())),
    })
}
