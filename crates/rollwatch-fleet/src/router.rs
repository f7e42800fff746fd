//! `rollwatch-fleet --router`: a Zenoh router for the office, from a zenohd-format
//! configuration file (config/fleet/router.json5) or just the endpoints to listen on.
//! zenohd itself serves as well; this one needs nothing installed beside rollwatch.

use std::path::Path;
use std::time::Duration;

use zenoh::Wait;

use crate::link::{self, LinkError, TlsFiles};

/// Runs the router until SIGTERM/SIGINT.
pub fn run(file: Option<&Path>, listen: &[String]) -> Result<(), LinkError> {
    let mut cfg = match file {
        Some(f) => {
            zenoh::Config::from_file(f).map_err(|e| LinkError(format!("{}: {e}", f.display())))?
        }
        None => {
            if listen.is_empty() {
                return Err(LinkError(
                    "--router needs --listen ENDPOINT or --router-config FILE".into(),
                ));
            }
            let c = link::router(listen, &TlsFiles::default(), None);
            zenoh::Config::from_json5(&c.to_string()).map_err(|e| LinkError(e.to_string()))?
        }
    };
    if file.is_some() && !listen.is_empty() {
        let v = serde_json::to_string(listen).unwrap_or_default();
        cfg.insert_json5("listen/endpoints", &v)
            .map_err(|e| LinkError(format!("--listen: {e}")))?;
    }
    cfg.insert_json5("mode", "\"router\"")
        .map_err(|e| LinkError(format!("mode: {e}")))?;
    let session = zenoh::open(cfg)
        .wait()
        .map_err(|e| LinkError(format!("router: {e}")))?;
    tracing::info!(zid = %session.zid(), "router running");
    while !rollwatch_io::stop_signal::stop_requested() {
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = session.close().wait();
    Ok(())
}
