//! Loading and validating the vehicle configuration (TOML).
//!
//! The file is parsed into a "raw" mirror of [`VehicleConfig`] whose values keep their
//! byte spans, every value is checked, and only then is the plain [`VehicleConfig`] built.
//! An error names the file, line and column, the key and the reason, in the manner of
//! rustc: `config/rollwatch.toml:14:15: [tractor] cg_height_m = -0.8: must be > 0 (...)`.
//! Unknown keys are errors, with the nearest known key suggested.

use std::path::Path;

use rollwatch_core::vehicle::VehicleConfig;

use error::Locator;
use raw::RawConfig;

pub use rollwatch_core::daemon_settings::{DaemonSettings, RealtimeSettings};

mod check;
mod daemon;
mod document;
mod error;
mod fleet;
mod raw;
mod sensors;
mod vehicle;

pub use error::ConfigError;
pub use fleet::check_key_name;
pub use vehicle::check_vehicle;

pub use rollwatch_core::daemon_settings::{DEFAULT_ADMIN_GROUP, DEFAULT_CONTROL_SOCKET};
/// A configuration file is at most this large (a real one is a few kB).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// The longest vehicle, sensor or layout name, characters.
pub const MAX_NAME_CHARS: usize = 128;
/// The longest implement name, bytes: it must fit the control service's name field
/// (`rollwatch_ipc::control::NAME_LEN`, checked where both are known: rollwatchd).
pub const MAX_IMPLEMENT_NAME_BYTES: usize = 47;

/// What makes a configuration one the daemon can never judge by (empty: nothing): no
/// slope sensor at all — every status would be FAULT. `check-config` fails on it; the
/// daemon says it at start.
pub fn judging_problems(cfg: &VehicleConfig) -> Vec<String> {
    use rollwatch_core::can::profile::Role;
    let slope = cfg
        .sensors
        .iter()
        .any(|s| matches!(s.role, Role::Inclination | Role::Acceleration));
    if slope {
        return Vec::new();
    }
    vec![format!(
        "no slope sensor: no [[sensor]] with role = \"inclination\" (an inclinometer) or \
         role = \"acceleration\" (an IMU's accelerometer){}: rollwatchd could never judge \
         the slope, and every status would be FAULT",
        if cfg.sensors.is_empty() {
            " — the configuration has no [[sensor]] at all".to_string()
        } else {
            let roles: Vec<&str> = cfg.sensors.iter().map(|s| s.role.name()).collect();
            format!(" — its sensors are {}", roles.join(", "))
        }
    )]
}

/// What a valid configuration may still get wrong in the field, in words (the daemon
/// logs them at start-up, `rollwatch check-config` prints them): an implement that rides
/// on a hitch no sensor reports, or carries a payload no sensor measures, is judged at
/// its worst state all the time.
pub fn warnings(cfg: &VehicleConfig) -> Vec<String> {
    use rollwatch_core::can::profile::Role;
    use rollwatch_core::vehicle::HitchSide;
    let hitch_sensor = |side: HitchSide| {
        cfg.sensors
            .iter()
            .any(|s| s.role == Role::Hitch && s.is_front_hitch() == (side == HitchSide::Front))
    };
    let fill_sensor = cfg.sensors.iter().any(|s| s.role == Role::FillLevel);
    let mut out = Vec::new();
    for imp in &cfg.implements {
        if let Some(l) = imp.lift {
            if !hitch_sensor(l.hitch) {
                out.push(format!(
                    "implement \"{}\" rides on the {} hitch, but no sensor reports its position \
                     ({}): its envelope is always the one of the worst hitch position",
                    imp.name,
                    l.hitch.name(),
                    if l.hitch == HitchSide::Front {
                        "role = \"hitch\", message = \"FHS\""
                    } else {
                        "role = \"hitch\", message = \"RHS\""
                    }
                ));
            }
        }
        if imp.payload.is_some() && !fill_sensor {
            out.push(format!(
                "implement \"{}\" carries a payload, but no sensor measures its fill (role = \
                 \"fill_level\"): its envelope is always the one of the worst fill",
                imp.name
            ));
        }
    }
    out
}

/// Reads and validates a configuration file.
pub fn load(path: &Path) -> Result<VehicleConfig, ConfigError> {
    let text = read_config_text(path)?;
    parse(&text, path)
}

/// [`read_text`] of a configuration, its failure a located error.
fn read_config_text(path: &Path) -> Result<String, ConfigError> {
    read_text(path).map_err(|why| ConfigError {
        file: path.to_path_buf(),
        line: 0,
        column: 0,
        key: String::new(),
        value: None,
        message: format!("cannot read the configuration: {why}"),
        also: Box::default(),
    })
}

/// The text of a configuration file: a regular file (not a FIFO, which would block, nor a
/// device, which never ends) of at most [`MAX_CONFIG_BYTES`].
fn read_text(path: &Path) -> Result<String, String> {
    use std::io::Read;
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    // Non-blocking, so that opening a FIFO does not wait for a writer; then judged by
    // what was opened, not by a name that may change in between.
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| e.to_string())?;
    let meta = f.metadata().map_err(|e| e.to_string())?;
    let t = meta.file_type();
    if !t.is_file() {
        let kind = if t.is_dir() {
            "a directory"
        } else if t.is_fifo() {
            "a FIFO"
        } else if t.is_char_device() || t.is_block_device() {
            "a device"
        } else if t.is_socket() {
            "a socket"
        } else {
            "not a file"
        };
        return Err(format!("not a regular file ({kind})"));
    }
    let too_big = |n: u64| {
        format!("{n} bytes: larger than the {MAX_CONFIG_BYTES} bytes a configuration may have")
    };
    if meta.len() > MAX_CONFIG_BYTES {
        return Err(too_big(meta.len()));
    }
    let mut text = String::new();
    f.take(MAX_CONFIG_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| e.to_string())?;
    if text.len() as u64 > MAX_CONFIG_BYTES {
        return Err(too_big(text.len() as u64));
    }
    Ok(text)
}

/// A configuration for a client of the daemon (`watch`, `status`, `implement`, the
/// display): a vehicle file as [`load`] reads it, or a file with only the client's
/// tables (`[daemon]`, `[fleet]`, …) — which made "missing field `model`" before. Such a
/// file gives the defaults of `built_in` (the built-in configuration's text) with its
/// settings, and no vehicle: no sensors, no implements (a client names what the daemon
/// reports, never the paper tractor's).
pub fn load_client(path: &Path, built_in: &str) -> Result<VehicleConfig, ConfigError> {
    let text = read_config_text(path)?;
    let vehicle = match toml::from_str::<toml::Table>(&text) {
        Ok(t) => raw::VEHICLE_KEYS.iter().any(|k| t.contains_key(*k)),
        // Not TOML: the full parse says where.
        Err(_) => true,
    };
    if vehicle {
        return parse(&text, path);
    }
    let locate = Locator {
        text: &text,
        file: path,
        files: &[],
    };
    let raw: raw::RawClientConfig = toml::from_str(&text).map_err(|e| locate.toml_error(&e))?;
    let mut errs = Vec::new();
    let mut settings = daemon::settings(
        raw.daemon.as_ref(),
        raw.realtime.as_ref(),
        raw.alarm.as_ref(),
        raw.recorder.as_ref(),
        &locate,
        &mut errs,
    );
    settings.fleet = fleet::settings(raw.fleet.as_ref(), &locate, &mut errs);
    ConfigError::combine(errs)?;
    let mut cfg = parse(built_in, Path::new("(built-in)/rollwatch.toml"))?;
    cfg.daemon = settings;
    cfg.name = format!("no vehicle ({} has client settings only)", path.display());
    cfg.sensors.clear();
    cfg.implements.clear();
    cfg.active_implement = None;
    Ok(cfg)
}

/// Parses and validates configuration text; `file` labels errors and is where its
/// `implement_files` are read from.
pub fn parse(text: &str, file: &Path) -> Result<VehicleConfig, ConfigError> {
    parse_with_files(text, file, &[])
}

/// [`parse`] with implement files given by their `implement_files` name instead of read
/// from the disk (a vehicle built into the binaries: the scenarios made for it run from
/// any folder).
pub fn parse_with_files(
    text: &str,
    file: &Path,
    files: &[(&str, &str)],
) -> Result<VehicleConfig, ConfigError> {
    let locate = Locator { text, file, files };
    match toml::from_str::<RawConfig>(text) {
        Ok(raw) => raw.validate(&locate),
        Err(e) => Err(past_unknown_keys(&locate, e)),
    }
}

/// An unknown key (a typo) stops serde: nothing after it was checked, although every
/// problem is to be named. Each unknown key is replaced in a copy of the text by the
/// known key it nearly is (or the line blanked when none is near), keeping every byte's
/// place, so the file is parsed again and the rest validated; the unknown keys come
/// first, then the problems found after them. Where a key cannot be replaced in place
/// (the suggestion does not fit its line), only what was found so far is said.
fn past_unknown_keys(locate: &Locator<'_>, first: toml::de::Error) -> ConfigError {
    let mut errs = vec![locate.toml_error(&first)];
    let mut text = locate.text.to_string();
    let mut e = first;
    // Bounded: each round removes one unknown key.
    for _ in 0..32 {
        let Some(fixed) = replaced_in_place(&text, &e) else {
            break;
        };
        text = fixed;
        match toml::from_str::<RawConfig>(&text) {
            Ok(raw) => {
                let again = Locator {
                    text: &text,
                    file: locate.file,
                    files: locate.files,
                };
                if let Err(more) = raw.validate(&again) {
                    errs.extend(more.all().map(|e| ConfigError {
                        also: Box::default(),
                        ..e.clone()
                    }));
                }
                break;
            }
            Err(next) if error::unknown_key(next.message()).is_some() => {
                errs.push(locate.toml_error(&next));
                e = next;
            }
            // Something else now (a required key that was the blanked line): what was
            // found is said, nothing invented.
            Err(_) => break,
        }
    }
    let mut first = errs.remove(0);
    // The unknown keys first (the cause), then the rest in file order.
    let (mut unknown, mut rest): (Vec<_>, Vec<_>) = errs
        .into_iter()
        .partition(|e| e.message.starts_with("unknown field"));
    rest.sort_by_key(|e| (e.line, e.column));
    unknown.append(&mut rest);
    first.also = unknown.into_boxed_slice();
    first
}

/// `text` with the unknown key of `e` replaced by its suggestion, or its line blanked,
/// every other byte where it was; `None` when it cannot be done in place.
fn replaced_in_place(text: &str, e: &toml::de::Error) -> Option<String> {
    let (unknown, suggestion) = error::unknown_key(e.message())?;
    let span = e.span()?;
    let at = text.get(span.clone())?;
    // The span is the key (perhaps quoted): find the key in it.
    let key_start = span.start + at.find(unknown.as_str())?;
    let key_end = key_start + unknown.len();
    let line_end = text[key_end..]
        .find('\n')
        .map_or(text.len(), |i| key_end + i);
    let line_start = text[..key_start].rfind('\n').map_or(0, |i| i + 1);
    let mut out = text.to_string();
    match suggestion {
        Some(known) => {
            // The key, then the spaces up to "=": room for the known name.
            let after = &text[key_end..line_end];
            let spaces = after.len() - after.trim_start().len();
            let room = unknown.len() + spaces.saturating_sub(1);
            if known.len() > room || !after.trim_start().starts_with('=') {
                return None;
            }
            let replacement = format!(
                "{known}{}",
                " ".repeat(unknown.len() + spaces - known.len())
            );
            out.replace_range(key_start..key_end + spaces, &replacement);
        }
        None => {
            // A value that goes on past its line cannot be blanked by lines.
            let line = &text[line_start..line_end];
            if line.matches(['[', '{']).count() != line.matches([']', '}']).count()
                || line.contains("\"\"\"")
                || line.contains("'''")
            {
                return None;
            }
            out.replace_range(line_start..line_end, &" ".repeat(line_end - line_start));
        }
    }
    Some(out)
}
