//! `rollwatch decode`: a candump log (or stdin) as named signals with units, and a
//! summary of what is on the bus, which configured sensors were found, and what on the
//! bus could serve a role no configured sensor filled. Reads `candump -l`/`-L` logs and
//! what `candump` prints on a terminal (without timestamps unless `-t a`). Angles in
//! degrees and speeds in km/h, as everywhere in rollwatch (`--si`: radians, m/s).

use crate::args::*;
use crate::failure::*;
use rollwatch_io::config_source::{self, Fallback};
use rollwatch_io::exit;
use std::path::Path;

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{BufRead, Write};

use rollwatch_core::can::fast_packet::FastPacket;
use rollwatch_core::can::input::SensorInput;
use rollwatch_core::can::j1939::J1939Id;
use rollwatch_core::can::message::{FieldValue, MessageKind};
use rollwatch_core::can::profile::{Layout, Role};
use rollwatch_core::can::signal::Signal;
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::can::candump::{BadRun, LogReader, Record};

/// How many bad lines are shown at most (the rest are counted).
const BAD_LINES_SHOWN: usize = 20;

#[derive(Clone, Copy, PartialEq, Eq)]
pub enum DecodeFormat {
    Table,
    Jsonl,
}

/// What `rollwatch decode` does.
#[derive(Clone, Copy)]
pub struct DecodeOptions {
    pub format: DecodeFormat,
    pub summary: bool,
    /// Radians and m/s instead of degrees and km/h.
    pub si: bool,
}

/// Why decoding stopped.
pub enum DecodeError {
    Io(std::io::Error),
    /// The input is not a candump log (exit 65, EX_DATAERR).
    NotALog(String),
}

impl From<std::io::Error> for DecodeError {
    fn from(e: std::io::Error) -> Self {
        DecodeError::Io(e)
    }
}

/// A field's name and value in the units shown: degrees and km/h by default (the names
/// carry the unit: `heading_rad` → `heading_deg`), radians and m/s with `si`.
fn shown(name: &str, v: f64, si: bool) -> (Cow<'_, str>, f64) {
    let swap = |from: &str, to: &str, f: fn(f64) -> f64| {
        name.strip_suffix(from)
            .map(|stem| (Cow::Owned(format!("{stem}{to}")), f(v)))
    };
    let converted = if si {
        swap("_deg", "_rad", f64::to_radians).or_else(|| swap("_dps", "_rps", f64::to_radians))
    } else {
        swap("_rad", "_deg", f64::to_degrees)
            .or_else(|| swap("_rps", "_dps", f64::to_degrees))
            .or_else(|| swap("_mps", "_kmh", |x| x * 3.6))
    };
    converted.unwrap_or((Cow::Borrowed(name), v))
}

/// One decoded message: name, sensor (if configured) and its fields.
struct Decoded {
    name: String,
    sensor: Option<String>,
    fields: Vec<(String, FieldValue)>,
}

fn decode_one(cfg: Option<&VehicleConfig>, id: &J1939Id, payload: &[u8]) -> Option<Decoded> {
    let sensor = cfg.and_then(|c| {
        c.sensors
            .iter()
            .find(|s| s.layout.pgn() == id.pgn && s.source_address == id.source_address)
    });
    if let Some(kind) = MessageKind::of_pgn(id.pgn) {
        let m = kind.decode(payload);
        return Some(Decoded {
            name: kind.name().to_string(),
            sensor: sensor.map(|s| s.name.clone()),
            fields: m
                .fields()
                .iter()
                .map(|f| (f.name.to_string(), f.value))
                .collect(),
        });
    }
    // A user-defined layout: decode it for the sensor configured at this address, or for
    // any layout of this PGN when exploring.
    let layout = match sensor.map(|s| &s.layout) {
        Some(Layout::Custom(l)) => Some(l),
        _ => cfg.and_then(|c| c.layouts.iter().find(|l| l.pgn == id.pgn)),
    }?;
    Some(Decoded {
        name: layout.name.clone(),
        sensor: sensor.map(|s| s.name.clone()),
        fields: layout
            .signals
            .iter()
            .map(|s| {
                (
                    s.quantity.name().to_string(),
                    FieldValue::Number(s.decode(payload)),
                )
            })
            .collect(),
    })
}

/// A message's name for the summary: the decoded one, a user layout's, or a common
/// PGN's (marked as not decoded).
fn pgn_name(cfg: Option<&VehicleConfig>, pgn: u32) -> String {
    MessageKind::of_pgn(pgn)
        .map(|k| k.name().to_string())
        .or_else(|| {
            cfg.and_then(|c| c.layouts.iter().find(|l| l.pgn == pgn))
                .map(|l| l.name.clone())
        })
        .or_else(|| {
            rollwatch_io::can::pgn_names::describe(pgn).map(|d| format!("{d} (not decoded)"))
        })
        .unwrap_or_else(|| "-".to_string())
}

fn json_line(
    t_ns: Option<i64>,
    iface: &str,
    id: &J1939Id,
    d: &Decoded,
    si: bool,
) -> serde_json::Value {
    let mut signals = serde_json::Map::new();
    let mut unavailable = serde_json::Map::new();
    for (name, v) in &d.fields {
        match v {
            FieldValue::Number(Signal::Value(x)) => {
                let (n, x) = shown(name, *x, si);
                signals.insert(n.into_owned(), serde_json::json!(x));
            }
            FieldValue::Number(other) => {
                let (n, _) = shown(name, 0.0, si);
                signals.insert(n.to_string(), serde_json::Value::Null);
                unavailable.insert(n.into_owned(), other.describe().into());
            }
            FieldValue::Word(Some(w)) => {
                signals.insert(name.clone(), serde_json::json!(w));
            }
            FieldValue::Raw(Some(b)) => {
                signals.insert(name.clone(), serde_json::json!(b));
            }
            FieldValue::Word(None) | FieldValue::Raw(None) => {
                signals.insert(name.clone(), serde_json::Value::Null);
                unavailable.insert(name.clone(), "missing (frame too short)".into());
            }
        }
    }
    let mut obj = serde_json::json!({
        "t_ns": t_ns,
        "iface": iface,
        "pgn": id.pgn,
        "sa": id.source_address,
        "message": d.name,
        "sensor": d.sensor,
        "signals": signals,
    });
    if !unavailable.is_empty() {
        obj["unavailable"] = unavailable.into();
    }
    obj
}

fn table_fields(d: &Decoded, si: bool) -> String {
    d.fields
        .iter()
        .map(|(name, v)| match v {
            FieldValue::Number(Signal::Value(x)) => {
                let (n, x) = shown(name, *x, si);
                format!("{n}={x:.4}")
            }
            FieldValue::Number(other) => {
                format!("{}={}", shown(name, 0.0, si).0, other.describe())
            }
            FieldValue::Word(w) => format!("{name}={}", w.unwrap_or("missing")),
            FieldValue::Raw(r) => format!(
                "{name}={}",
                r.map_or("missing".to_string(), |b| b.to_string())
            ),
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// One PGN from one source address in a log: how many frames, over which time.
#[derive(Default)]
struct Seen {
    frames: u64,
    /// First and last timestamps of its timed frames, ns.
    span_ns: Option<(i64, i64)>,
    timed: u64,
}

impl Seen {
    fn add(&mut self, t_ns: Option<i64>) {
        self.frames += 1;
        if let Some(t) = t_ns {
            self.timed += 1;
            self.span_ns = Some(self.span_ns.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
        }
    }

    /// Frames a second between its first and its last frame (`None` with fewer than two
    /// timed frames, or all at one instant).
    fn rate_hz(&self) -> Option<f64> {
        let (a, b) = self.span_ns?;
        (self.timed >= 2 && b > a).then(|| (self.timed - 1) as f64 / ((b - a) as f64 * 1e-9))
    }
}

fn rate_text(r: Option<f64>) -> String {
    match r {
        Some(hz) if hz >= 10.0 => format!("{hz:.0}"),
        Some(hz) => format!("{hz:.1}"),
        None => "-".into(),
    }
}

/// Decodes (or with `summary`, sums up) a log; gives the names of the configured sensors
/// that sent nothing in it.
pub fn run(
    input: Box<dyn BufRead>,
    source_name: &str,
    cfg: Option<&VehicleConfig>,
    cfg_name: Option<&str>,
    opts: DecodeOptions,
) -> Result<Vec<String>, DecodeError> {
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut reader = LogReader::new(input).with_display_format();
    let mut sensors = SensorInput::new(cfg.map_or(&[][..], |c| &c.sensors[..]));
    let mut by_pgn: BTreeMap<(u32, u8), Seen> = BTreeMap::new();
    let mut standard_frames = 0u64;
    let mut shown_bad = 0usize;
    let mut bad_run = BadRun::default();
    let mut first_t: Option<i64> = None;
    let mut last_t = 0i64;
    // Fast-packet messages (129029) being gathered, by PGN and sender: shown once whole.
    let mut gathering: BTreeMap<(u32, u8), FastPacket> = BTreeMap::new();

    while let Some(rec) = reader.next_record() {
        let rec = rec?;
        let lf = match rec {
            Ok(Record::Frame(lf)) => lf,
            Ok(_) => continue,
            Err(e) => {
                if shown_bad < BAD_LINES_SHOWN {
                    eprintln!("rollwatch: {source_name}:{}: skipped: {}", e.line, e.reason);
                }
                shown_bad += 1;
                if let Err(n) = bad_run.bad(e) {
                    return Err(DecodeError::NotALog(format!("{source_name}: {n}")));
                }
                continue;
            }
        };
        bad_run.good();
        let untimed = reader.last_untimed();
        let f = lf.frame;
        if !untimed {
            first_t.get_or_insert(f.t_ns);
            last_t = f.t_ns;
        }
        let _ = sensors.handle_frame(&f);
        if f.kind != rollwatch_core::can::frame::FrameKind::Data {
            continue;
        }
        if !f.extended {
            standard_frames += 1;
            continue;
        }
        let id = J1939Id::from_raw(f.id);
        by_pgn
            .entry((id.pgn, id.source_address))
            .or_default()
            .add((!untimed).then_some(f.t_ns));
        if opts.summary {
            continue;
        }
        let payload = match MessageKind::of_pgn(id.pgn) {
            Some(k) if k.is_fast_packet() => {
                let fp = gathering.entry((id.pgn, id.source_address)).or_default();
                if !fp.push(f.payload()) {
                    continue;
                }
                fp.message()
            }
            _ => f.payload(),
        };
        let Some(d) = decode_one(cfg, &id, payload) else {
            continue;
        };
        match opts.format {
            DecodeFormat::Jsonl => {
                let t = (!untimed).then_some(f.t_ns);
                writeln!(out, "{}", json_line(t, lf.iface.as_str(), &id, &d, opts.si))?;
            }
            DecodeFormat::Table => {
                let t = if untimed {
                    "-".to_string()
                } else {
                    format!(
                        "{}.{:06}",
                        f.t_ns.div_euclid(1_000_000_000),
                        f.t_ns.rem_euclid(1_000_000_000) / 1000
                    )
                };
                writeln!(
                    out,
                    "{t} {} {:>6} 0x{:02X} {:<10} {}{}",
                    lf.iface,
                    id.pgn,
                    id.source_address,
                    d.name,
                    d.sensor
                        .as_deref()
                        .map(|s| format!("[{s}] "))
                        .unwrap_or_default(),
                    table_fields(&d, opts.si)
                )?;
            }
        }
    }

    let counts = reader.counts;
    if shown_bad > BAD_LINES_SHOWN {
        eprintln!(
            "rollwatch: {source_name}: {} more bad lines not shown",
            shown_bad - BAD_LINES_SHOWN
        );
    }
    if counts.untimed > 0 && !opts.summary {
        eprintln!(
            "rollwatch: {source_name}: {} frames without timestamps (candump's display \
             format; `candump -L can0` records them with theirs)",
            counts.untimed
        );
    }
    let missing: Vec<String> = cfg.map_or_else(Vec::new, |c| {
        c.sensors
            .iter()
            .zip(&sensors.per_sensor)
            .filter(|(_, s)| s.frames == 0)
            .map(|(p, _)| p.name.clone())
            .collect()
    });
    if !opts.summary {
        out.flush()?;
        return Ok(missing);
    }

    // What could serve each role no configured sensor filled: built-in messages of that
    // role seen on the bus from any source address.
    let filled = |role: Role| {
        cfg.is_some_and(|c| {
            c.sensors
                .iter()
                .enumerate()
                .any(|(i, p)| p.role == role && sensors.per_sensor[i].frames > 0)
        })
    };
    let candidates = |role: Role| -> Vec<(String, u32, u8, u64)> {
        by_pgn
            .iter()
            .filter_map(|(&(pgn, sa), seen)| {
                let n = seen.frames;
                let k = MessageKind::of_pgn(pgn)?;
                role.builtin_messages()
                    .contains(&k)
                    .then(|| (k.name().to_string(), pgn, sa, n))
            })
            .collect()
    };
    let c = sensors.counters;
    let frames_29 = c.frames - c.remote - c.error_frames - standard_frames;
    match opts.format {
        DecodeFormat::Jsonl => {
            let pgns: Vec<_> = by_pgn
                .iter()
                .map(|(&(pgn, sa), seen)| {
                    serde_json::json!({
                        "pgn": pgn, "pgn_hex": format!("0x{pgn:04X}"), "sa": sa, "frames": seen.frames,
                        "rate_hz": seen.rate_hz(),
                        "message": pgn_name(cfg, pgn),
                        "decoded": MessageKind::of_pgn(pgn).is_some(),
                    })
                })
                .collect();
            let configured: Vec<_> = cfg
                .map(|c| {
                    c.sensors
                        .iter()
                        .enumerate()
                        .map(|(i, p)| {
                            let s = sensors.per_sensor[i];
                            serde_json::json!({
                                "name": p.name, "role": p.role.name(), "message": p.layout.name(),
                                "sa": p.source_address, "frames": s.frames, "found": s.frames > 0,
                                "rate_hz": by_pgn.get(&(p.layout.pgn(), p.source_address)).and_then(Seen::rate_hz),
                                "not_available": s.not_available, "too_short": s.missing,
                                "fom_rejected": s.fom_rejected,
                            })
                        })
                        .collect()
                })
                .unwrap_or_default();
            let roles: serde_json::Map<String, serde_json::Value> = Role::ALL
                .iter()
                .map(|&r| {
                    let cands: Vec<_> = candidates(r)
                        .into_iter()
                        .map(|(m, pgn, sa, n)| {
                            serde_json::json!({"message": m, "pgn": pgn, "sa": sa, "frames": n})
                        })
                        .collect();
                    (
                        r.name().to_string(),
                        serde_json::json!({"found": filled(r), "seen_on_the_bus": cands}),
                    )
                })
                .collect();
            let v = serde_json::json!({
                "source": source_name,
                "configuration": cfg_name,
                "lines": counts.lines, "frames": counts.frames, "comments": counts.comments,
                "blank": counts.blank, "bad": counts.bad, "untimed": counts.untimed,
                "time_span_s": first_t.map(|t0| (last_t - t0) as f64 * 1e-9),
                "frames_29bit": frames_29, "frames_11bit": standard_frames,
                "remote": c.remote, "error_frames": c.error_frames,
                "wrong_source": c.wrong_source,
                "pgns": pgns, "sensors": configured, "roles": roles,
            });
            writeln!(out, "{v}")?;
        }
        DecodeFormat::Table => {
            writeln!(
                out,
                "{source_name}: {} lines: {} frames, {} comments, {} blank, {} bad (skipped)",
                counts.lines, counts.frames, counts.comments, counts.blank, counts.bad
            )?;
            if counts.untimed > 0 {
                writeln!(
                    out,
                    "{} frames without timestamps (candump's display format; `candump -L` \
                     records them with theirs)",
                    counts.untimed
                )?;
            }
            if let Some(t0) = first_t {
                writeln!(out, "time span: {:.3} s", (last_t - t0) as f64 * 1e-9)?;
            }
            writeln!(
                out,
                "frames: {frames_29} 29-bit J1939/NMEA 2000, {standard_frames} 11-bit, {} \
                 remote, {} error",
                c.remote, c.error_frames
            )?;
            writeln!(out)?;
            writeln!(out, "  PGN     hex       SA     frames   rate Hz  message")?;
            for (&(pgn, sa), seen) in &by_pgn {
                writeln!(
                    out,
                    "  {pgn:<7} 0x{pgn:05X}  0x{sa:02X}  {:>7}  {:>8}  {}",
                    seen.frames,
                    rate_text(seen.rate_hz()),
                    pgn_name(cfg, pgn)
                )?;
            }
            writeln!(out)?;
            match cfg {
                None => writeln!(out, "no configuration: sensor roles not checked")?,
                Some(conf) => {
                    writeln!(
                        out,
                        "configured sensors ({}):",
                        cfg_name.unwrap_or("configuration")
                    )?;
                    for (i, p) in conf.sensors.iter().enumerate() {
                        let s = sensors.per_sensor[i];
                        let state = if s.frames == 0 { "MISSING" } else { "found" };
                        let rate = by_pgn
                            .get(&(p.layout.pgn(), p.source_address))
                            .and_then(Seen::rate_hz);
                        writeln!(
                            out,
                            "  {:<16} {:<13} {:<20} SA 0x{:02X}  {:>7} frames {:>8} Hz  {state}{}",
                            p.name,
                            p.role.name(),
                            p.layout.name(),
                            p.source_address,
                            s.frames,
                            rate_text(rate),
                            if s.not_available + s.missing + s.fom_rejected > 0 {
                                format!(
                                    " ({} not available, {} too short, {} FOM rejected)",
                                    s.not_available, s.missing, s.fom_rejected
                                )
                            } else {
                                String::new()
                            }
                        )?;
                    }
                    writeln!(
                        out,
                        "frames of configured PGNs from other source addresses (ignored): {}",
                        c.wrong_source
                    )?;
                    for role in Role::ALL {
                        if filled(role) {
                            continue;
                        }
                        let cands = candidates(role);
                        if cands.is_empty() {
                            continue;
                        }
                        let seen: Vec<String> = cands
                            .iter()
                            .map(|(m, _, sa, n)| format!("{m} from SA 0x{sa:02X} ({n} frames)"))
                            .collect();
                        let (m, _, sa, _) = &cands[0];
                        writeln!(
                            out,
                            "{}: no configured sensor seen, but on the bus: {} — to use it: \
                             [[sensor]] role = \"{}\", message = \"{m}\", source_address = 0x{sa:02X}",
                            role.name(),
                            seen.join(", "),
                            role.name()
                        )?;
                    }
                    if filled(Role::Inclination) {
                        writeln!(out, "slope sensor: found")?;
                    } else if candidates(Role::Inclination).is_empty() {
                        writeln!(
                            out,
                            "slope sensor: NONE — no inclination frames from the configured \
                             sensor and none on the bus; rollwatch would report FAULT (blind), \
                             never a margin"
                        )?;
                    } else {
                        writeln!(
                            out,
                            "slope sensor: NONE configured that sends — but one on the bus \
                             could serve (see above); as configured rollwatch would report \
                             FAULT (blind), never a margin"
                        )?;
                    }
                }
            }
        }
    }
    out.flush()?;
    Ok(missing)
}

pub(crate) fn decode_cmd(
    log: &str,
    config_path: Option<&Path>,
    format: DecodeFormatArg,
    summary: bool,
    si: bool,
) -> Result<(), Failure> {
    let (cfg, origin) = config_source::find(config_path, Fallback::BuiltIn)?;
    let input: Box<dyn std::io::BufRead> = if log == "-" {
        use std::io::IsTerminal;
        if std::io::stdin().is_terminal() {
            eprintln!(
                "rollwatch decode: reading a candump log from standard input (Ctrl-D ends it; \
                 `rollwatch decode FILE` decodes a file, `candump -L can0 | rollwatch decode` a \
                 live bus)"
            );
        }
        Box::new(std::io::BufReader::new(std::io::stdin()))
    } else {
        let f = std::fs::File::open(log).map_err(|e| {
            Failure::new(exit::NO_INPUT, format!("{log}: cannot open the log: {e}"))
        })?;
        Box::new(std::io::BufReader::with_capacity(1 << 16, f))
    };
    let name = if log == "-" { "stdin" } else { log };
    let opts = DecodeOptions {
        format: match format {
            DecodeFormatArg::Table => DecodeFormat::Table,
            DecodeFormatArg::Jsonl => DecodeFormat::Jsonl,
        },
        summary,
        si,
    };
    let cfg_name = origin.describe();
    match run(input, name, Some(&cfg), Some(&cfg_name), opts) {
        Ok(_) => Ok(()),
        // A closed pipe (`| head`) is not an error.
        Err(DecodeError::Io(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(DecodeError::Io(e)) => Err(Failure::new(1, format!("{name}: {e}"))),
        Err(DecodeError::NotALog(m)) => Err(Failure::new(exit::DATA_ERROR, m)),
    }
}
