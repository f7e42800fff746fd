//! The `[daemon]` and `[realtime]` tables: the daemon's settings over their defaults.

use std::path::PathBuf;

use toml::Spanned;

use rollwatch_core::daemon_settings::DaemonSettings;

use super::error::{ConfigError, Locator};
use super::raw::*;

/// The daemon's settings: the defaults, overridden by what the file gives; each bad
/// value noted in `errs`.
pub(super) fn settings(
    raw: Option<&Spanned<RawDaemon>>,
    realtime: Option<&Spanned<RawRealtime>>,
    alarm: Option<&Spanned<RawAlarm>>,
    recorder: Option<&Spanned<RawRecorder>>,
    locate: &Locator<'_>,
    errs: &mut Vec<ConfigError>,
) -> DaemonSettings {
    let mut daemon = DaemonSettings::default();
    if let Some(d) = raw {
        let d = d.get_ref();
        if let Some(i) = &d.interface {
            daemon.interface = i.clone();
        }
        if let Some(h) = &d.heartbeat_ms {
            let v = *h.get_ref();
            if !(10..=5000).contains(&v) {
                errs.push(locate.at(
                    h.span(),
                    "daemon.heartbeat_ms",
                    format!("{v}: must be 10..=5000 ms"),
                ));
            }
            daemon.heartbeat_ms = v as u64;
        }
        if let Some(v) = &d.status_service {
            daemon.status_service = v.clone();
        }
        if let Some(v) = &d.envelope_service {
            daemon.envelope_service = v.clone();
        }
        if let Some(v) = &d.control_service {
            daemon.control_service = v.clone();
        }
        daemon.iceoryx2_prefix = d.iceoryx2_prefix.clone();
        daemon.iceoryx2_root_path = d.iceoryx2_root_path.clone();
        daemon.accept_local_frames = d.accept_local_frames.unwrap_or(false);
        daemon.cache_dir = d.cache_dir.as_ref().map(PathBuf::from);
        if let Some(c) = &d.control_socket {
            daemon.control_socket = (!c.is_empty()).then(|| PathBuf::from(c));
        }
        if let Some(g) = &d.admin_group {
            let v = g.get_ref();
            let ok = !v.is_empty()
                && v.len() <= 32
                && v.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b));
            if !ok {
                errs.push(locate.at(
                    g.span(),
                    "daemon.admin_group",
                    format!("\"{v}\": must be a group name (letters, digits, . _ -; up to 32)"),
                ));
            }
            daemon.admin_group = v.clone();
        }
        daemon.state_dir = d.state_dir.as_ref().map(PathBuf::from);
        daemon.log_level = d.log_level.clone();
    }
    if let Some(r) = realtime {
        let r = r.get_ref();
        if let Some(p) = &r.priority {
            let v = *p.get_ref();
            if !(0..=99).contains(&v) {
                errs.push(locate.at(
                    p.span(),
                    "realtime.priority",
                    format!("{v}: must be 0 (off) or a SCHED_FIFO priority 1..=99"),
                ));
            }
            daemon.realtime.priority = v as u8;
        }
        if let Some(c) = &r.cpu {
            let v = *c.get_ref();
            if !(0..1024).contains(&v) {
                errs.push(locate.at(c.span(), "realtime.cpu", format!("{v}: not a CPU number")));
            }
            daemon.realtime.cpu = Some(v as usize);
        }
        daemon.realtime.mlockall = r.mlockall;
        daemon.realtime.required = r.required;
    }
    if let Some(a) = alarm {
        let a = a.get_ref();
        if let Some(c) = &a.countdown_s {
            let v = *c.get_ref();
            if !(0..=600).contains(&v) {
                errs.push(locate.at(
                    c.span(),
                    "alarm.countdown_s",
                    format!("{v}: must be 0..=600 s (the time to cancel before help is called)"),
                ));
            }
            daemon.alarm.countdown_s = v.clamp(0, 600) as u32;
        }
        if let Some(c) = &a.command {
            let argv = c.get_ref();
            if argv.first().is_none_or(|p| !p.starts_with('/')) {
                errs.push(locate.at(
                    c.span(),
                    "alarm.command",
                    "must be a program by its absolute path and its arguments, e.g. [\"/usr/local/bin/call-for-help\", \"--farm\", \"north\"] (no shell)".to_string(),
                ));
            }
            daemon.alarm.command = argv.clone();
        }
    }
    if let Some(r) = recorder {
        let r = r.get_ref();
        let rec = &mut daemon.recorder;
        if let Some(e) = r.enabled {
            rec.enabled = e;
        }
        rec.dir = r.dir.as_ref().map(PathBuf::from);
        let mut check = |v, key, lo, hi, unit| in_range(v, key, lo, hi, unit, locate, errs);
        if let Some(x) = check(&r.pre_s, "recorder.pre_s", 1.0, 600.0, "s") {
            rec.pre_s = x;
        }
        if let Some(x) = check(&r.post_s, "recorder.post_s", 0.0, 600.0, "s") {
            rec.post_s = x;
        }
        let mut check = |v, key, lo, hi, unit| in_range(v, key, lo, hi, unit, locate, errs);
        if let Some(x) = check(
            &r.max_bytes,
            "recorder.max_bytes",
            1_000_000,
            1_000_000_000_000,
            "bytes",
        ) {
            rec.max_bytes = x as u64;
        }
        if let Some(x) = check(&r.max_events, "recorder.max_events", 1, 1_000_000, "events") {
            rec.max_events = x as usize;
        }
    }
    daemon
}

/// A number of the configuration within `lo..=hi` (`unit` for the error): out of range is
/// an error located at it, and the value is clamped so the others are still checked.
pub(super) fn in_range<T: PartialOrd + Copy + std::fmt::Display>(
    v: &Option<Spanned<T>>,
    key: &str,
    lo: T,
    hi: T,
    unit: &str,
    locate: &Locator<'_>,
    errs: &mut Vec<ConfigError>,
) -> Option<T> {
    let v = v.as_ref()?;
    let x = *v.get_ref();
    if !(lo..=hi).contains(&x) {
        errs.push(locate.at(v.span(), key, format!("{x}: must be {lo}..={hi} {unit}")));
    }
    Some(if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    })
}
