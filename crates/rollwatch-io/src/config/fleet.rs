//! The `[fleet]` table: how rollwatch-fleet puts this tractor on the farm's Zenoh network.
//! The daemon never reads it (it links no network stack beyond CAN).

use std::path::{Path, PathBuf};

use toml::Spanned;

use rollwatch_core::daemon_settings::{FleetMode, FleetSettings};

use super::error::{ConfigError, Locator};
use super::raw::RawFleet;

/// A fleet or tractor name: one level of a Zenoh key, so none of Zenoh's wildcards,
/// separators or verbatim marks (`*`, `/`, `$`, `?`, `#`) can slip into the key space.
pub fn check_key_name(name: &str) -> Result<(), String> {
    if name.is_empty() || name.len() > 64 {
        return Err(format!("{name:?}: must be 1..=64 characters"));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '-' || *c == '_'))
    {
        return Err(format!(
            "{name:?}: {c:?} is not allowed (letters, digits, '-' and '_' only: it is one level of a Zenoh key)"
        ));
    }
    Ok(())
}

/// The fleet settings of `raw`; each bad value noted in `errs`.
pub(super) fn settings(
    raw: Option<&Spanned<RawFleet>>,
    locate: &Locator<'_>,
    errs: &mut Vec<ConfigError>,
) -> FleetSettings {
    let mut f = FleetSettings::default();
    let Some(r) = raw else {
        return f;
    };
    let r = r.get_ref();
    f.configured = true;
    for (v, key) in [(&r.fleet, "fleet.fleet"), (&r.tractor, "fleet.tractor")] {
        if let Err(e) = check_key_name(v.get_ref()) {
            errs.push(locate.at(v.span(), key, e));
        }
    }
    f.fleet = r.fleet.get_ref().clone();
    f.tractor = r.tractor.get_ref().clone();
    if let Some(m) = &r.mode {
        f.mode = match m.get_ref().as_str() {
            "client" => FleetMode::Client,
            "peer" => FleetMode::Peer,
            other => {
                errs.push(locate.at(
                    m.span(),
                    "fleet.mode",
                    format!("{other:?}: must be \"client\" (through a router) or \"peer\""),
                ));
                FleetMode::Client
            }
        };
    }
    for e in &r.endpoints {
        let text = e.get_ref();
        let ok = ["tcp/", "tls/"]
            .iter()
            .any(|p| text.strip_prefix(p).is_some_and(|rest| rest.contains(':')));
        if !ok {
            errs.push(locate.at(
                e.span(),
                "fleet.endpoints",
                format!("{text:?}: must be tcp/HOST:PORT or tls/HOST:PORT"),
            ));
        }
        f.endpoints.push(text.clone());
    }
    if f.mode == FleetMode::Client && r.endpoints.is_empty() {
        errs.push(locate.at(
            r.fleet.span(),
            "fleet.endpoints",
            "a client needs the router's endpoint, e.g. endpoints = [\"tls/office.example:7447\"]"
                .into(),
        ));
    }
    if let Some(hz) = super::daemon::in_range(
        &r.status_hz,
        "fleet.status_hz",
        0.1,
        50.0,
        "Hz",
        locate,
        errs,
    ) {
        f.status_hz = hz;
    }
    let beside = |p: &String| -> PathBuf {
        let p = Path::new(p);
        match locate.file.parent() {
            Some(dir) if p.is_relative() => dir.join(p),
            _ => p.to_path_buf(),
        }
    };
    f.tls_root_ca = r.tls_root_ca.as_ref().map(beside);
    f.tls_cert = r.tls_cert.as_ref().map(beside);
    f.tls_key = r.tls_key.as_ref().map(beside);
    let tls_endpoint = f.endpoints.iter().any(|e| e.starts_with("tls/"));
    if tls_endpoint && f.tls_root_ca.is_none() {
        errs.push(
            locate.at(
                r.fleet.span(),
                "fleet.tls_root_ca",
                "a tls/ endpoint needs tls_root_ca (the CA that signed the router's certificate)"
                    .into(),
            ),
        );
    }
    if f.tls_cert.is_some() != f.tls_key.is_some() {
        errs.push(locate.at(
            r.fleet.span(),
            "fleet.tls_cert",
            "tls_cert and tls_key go together (this tractor's certificate and its key)".into(),
        ));
    }
    f
}
