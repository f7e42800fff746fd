//! `rollwatch-web`: the cab page on 127.0.0.1:8080 by default; elsewhere with TLS and a
//! token (`access`). See `rollwatch-web --help` and docs/web.md.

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
use crate::server::{AppState, CabSnapshot, Counters};

#[derive(Parser)]
#[command(
    name = "rollwatch-web",
    version,
    about = "rollwatch in a web browser: the cab page for a tablet or a phone, served from the tractor"
)]
struct Args {
    /// Vehicle configuration. Default: $ROLLWATCH_CONFIG, else
    /// /etc/rollwatch/rollwatch.toml.
    #[arg(long)]
    config: Option<PathBuf>,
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

/// The token file's token, refusing a file other users may read.
fn read_token(p: &Path) -> Result<String, String> {
    use std::os::unix::fs::MetadataExt;
    let meta = std::fs::metadata(p).map_err(|e| format!("--token-file {}: {e}", p.display()))?;
    if meta.mode() & 0o004 != 0 {
        return Err(format!(
            "--token-file {}: readable by every user (mode {:o}): chmod o-r it",
            p.display(),
            meta.mode() & 0o777
        ));
    }
    let text =
        std::fs::read_to_string(p).map_err(|e| format!("--token-file {}: {e}", p.display()))?;
    access::parse_token(&text).map_err(|e| format!("--token-file {}: {e}", p.display()))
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
    let cfg = match rollwatch_io::config_source::find(
        args.config.as_deref(),
        rollwatch_io::config_source::Fallback::Required,
    ) {
        Ok((c, _)) => c,
        Err(e) => return fail(e.exit_status(), e.to_string()),
    };
    let ice = match rollwatch_ipc::services::iceoryx2_config(&cfg.daemon) {
        Ok(c) => c,
        Err(e) => return fail(exit::OS_ERROR, e.to_string()),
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
    let names: Vec<String> = std::iter::once("none".to_string())
        .chain(cfg.implements.iter().map(|i| i.name.clone()))
        .collect();
    let (tx, rx) = tokio::sync::watch::channel(CabSnapshot::default());
    let stop = Arc::new(AtomicBool::new(false));
    // iceoryx2's ports stay on the thread that made them: the node is made there, and
    // its error comes back here.
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
    let reader = {
        let stop = stop.clone();
        let daemon = cfg.daemon.clone();
        let stale_ms = args.stale_ms;
        std::thread::Builder::new()
            .name("daemon-reader".into())
            .spawn(move || {
                let node = match rollwatch_ipc::services::client_node(
                    &ice,
                    SignalHandlingMode::Disabled,
                ) {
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
    };
    let reader = match reader {
        Ok(r) => r,
        Err(e) => return fail(exit::OS_ERROR, format!("reader thread: {e}")),
    };
    match ready_rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return fail(exit::OS_ERROR, e),
        Err(_) => return fail(exit::OS_ERROR, "the reader thread ended at once".into()),
    }
    let counters = Arc::new(Counters::default());
    let state = AppState {
        cab: rx,
        token: token.map(Into::into),
        tls: tls.is_some(),
        stale_ms: args.stale_ms,
        streams: Arc::new(AtomicUsize::new(0)),
        max_streams: usize::from(args.max_pages),
        counters: counters.clone(),
        title: cfg.name.clone().into(),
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
        let app = crate::server::router(state);
        let server = match tls {
            Some(t) => {
                let l = crate::tls::TlsListener::new(tcp, t, failed_handshakes.clone())
                    .map_err(|e| format!("TLS listener: {e}"))?;
                tokio::spawn(async move { axum::serve(l, app).await })
            }
            None => tokio::spawn(async move { axum::serve(tcp, app).await }),
        };
        if let Some(a) = local {
            tracing::info!("serving the cab page on {scheme}://{a}/");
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
    let read = reader.join().unwrap_or_default();
    tracing::info!(
        pages_opened = counters.pages_opened.load(Ordering::Relaxed),
        streams_refused = counters.streams_refused.load(Ordering::Relaxed),
        denied = counters.denied.load(Ordering::Relaxed),
        failed_handshakes = failed_handshakes.load(Ordering::Relaxed),
        ?read,
        "rollwatch-web stopped"
    );
    match served {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(exit::FAILED, e),
    }
}
