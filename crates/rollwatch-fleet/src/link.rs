//! Zenoh configurations for the three roles — a tractor's bridge, the office, a router —
//! built as JSON from rollwatch's own settings (never a file found by search), and
//! opening a session without holding anyone back.

use std::path::PathBuf;
use std::time::Duration;

use serde_json::{Value, json};
use zenoh::Wait;

use rollwatch_core::daemon_settings::{FleetMode, FleetSettings};

/// TLS files of one side of a link.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TlsFiles {
    /// The CA that signed the other side's certificate.
    pub root_ca: Option<PathBuf>,
    /// This side's certificate and key (a router always; a tractor or the office for
    /// mutual TLS, which the access rules need: they match the certificate's name).
    pub cert: Option<PathBuf>,
    pub key: Option<PathBuf>,
}

impl TlsFiles {
    pub fn of(f: &FleetSettings) -> TlsFiles {
        TlsFiles {
            root_ca: f.tls_root_ca.clone(),
            cert: f.tls_cert.clone(),
            key: f.tls_key.clone(),
        }
    }
}

impl TlsFiles {
    /// Each file named can be read (said at start, not at every try to connect).
    pub fn check(&self) -> Result<(), LinkError> {
        for (what, p) in [
            ("TLS root CA", &self.root_ca),
            ("TLS certificate", &self.cert),
            ("TLS key", &self.key),
        ] {
            if let Some(p) = p
                && let Err(e) = std::fs::File::open(p)
            {
                return Err(LinkError(format!("{what} {}: {e}", p.display())));
            }
        }
        Ok(())
    }
}

/// A link that is down is seen within this (Zenoh's lease; keep-alives at a quarter).
pub const LEASE_MS: u64 = 3000;

fn path(p: &Option<PathBuf>) -> Value {
    p.as_ref()
        .map_or(Value::Null, |p| Value::String(p.display().to_string()))
}

/// What every role shares: no multicast scouting (a farm's network is not trusted to
/// find routers; endpoints are configured), no shared memory, the lease, TLS.
fn base(mode: &str, tls: &TlsFiles, listening: bool) -> Value {
    let mut tls_cfg = json!({
        "root_ca_certificate": path(&tls.root_ca),
        "enable_mtls": tls.cert.is_some() && tls.root_ca.is_some(),
        "verify_name_on_connect": true,
    });
    if listening {
        tls_cfg["listen_certificate"] = path(&tls.cert);
        tls_cfg["listen_private_key"] = path(&tls.key);
    } else {
        tls_cfg["connect_certificate"] = path(&tls.cert);
        tls_cfg["connect_private_key"] = path(&tls.key);
    }
    json!({
        "mode": mode,
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "link": { "tls": tls_cfg, "tx": { "lease": LEASE_MS, "keep_alive": 4 } },
        },
    })
}

/// A session that connects to `endpoints` (a tractor's bridge, the office).
pub fn connecting(mode: FleetMode, endpoints: &[String], tls: &TlsFiles) -> Value {
    let mode = match mode {
        FleetMode::Client => "client",
        FleetMode::Peer => "peer",
    };
    let mut c = base(mode, tls, false);
    c["connect"] = json!({
        "endpoints": endpoints,
        // One try per open: the caller retries (a client must reach its router to open).
        "timeout_ms": 0,
        "exit_on_failure": false,
        "retry": { "period_init_ms": 500, "period_max_ms": 2000, "period_increase_factor": 2 },
    });
    c["listen"] = json!({ "endpoints": [] });
    c
}

/// A router listening on `endpoints`, with `acl` (Zenoh's access_control table) if any.
pub fn router(endpoints: &[String], tls: &TlsFiles, acl: Option<Value>) -> Value {
    let mut c = base("router", tls, true);
    c["listen"] = json!({ "endpoints": endpoints });
    c["connect"] = json!({ "endpoints": [] });
    if let Some(a) = acl {
        c["access_control"] = a;
    }
    c
}

/// Why a session did not open.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkError(pub String);

impl std::fmt::Display for LinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// Whether Zenoh takes `config` (a wrong TLS setting is said before any try).
pub fn check(config: &Value) -> Result<zenoh::Config, LinkError> {
    zenoh::Config::from_json5(&config.to_string())
        .map_err(|e| LinkError(format!("Zenoh configuration: {e}")))
}

/// Opens a session with `config` (one try).
pub fn open(config: &Value) -> Result<zenoh::Session, LinkError> {
    zenoh::open(check(config)?)
        .wait()
        .map_err(|e| LinkError(format!("Zenoh session: {e}")))
}

/// Opens a session on a thread of its own, trying every `retry` until it opens or
/// `stop` is set: the caller (the bridge reading the daemon) is never held back by a
/// link that is down or slow to answer. The session comes back on the channel.
pub fn open_in_background(
    config: Value,
    retry: Duration,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::sync::mpsc::Receiver<zenoh::Session> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("fleet-link".into())
        .spawn(move || {
            let mut said = false;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                match open(&config) {
                    Ok(s) => {
                        let _ = tx.send(s);
                        return;
                    }
                    Err(e) => {
                        if !said {
                            tracing::warn!(
                                "fleet link not open yet, trying again every {retry:?}: {e}"
                            );
                            said = true;
                        }
                        std::thread::sleep(retry);
                    }
                }
            }
        })
        .expect("spawn the fleet link thread");
    rx
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_configurations_are_zenohs() {
        let tls = TlsFiles {
            root_ca: Some("/etc/rollwatch/fleet/ca.pem".into()),
            cert: Some("/etc/rollwatch/fleet/t1.pem".into()),
            key: Some("/etc/rollwatch/fleet/t1.key".into()),
        };
        for c in [
            connecting(FleetMode::Client, &["tls/office.example:7447".into()], &tls),
            connecting(
                FleetMode::Peer,
                &["tcp/127.0.0.1:7447".into()],
                &TlsFiles::default(),
            ),
            router(&["tcp/127.0.0.1:7447".into()], &TlsFiles::default(), None),
        ] {
            zenoh::Config::from_json5(&c.to_string()).unwrap_or_else(|e| panic!("{e}: {c}"));
        }
    }
}
