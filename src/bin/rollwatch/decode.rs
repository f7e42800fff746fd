//! `rollwatch decode`: a candump log (or stdin) as named signals with units, and a
//! summary of what is on the bus and which configured sensors were found.

use std::collections::BTreeMap;
use std::io::{BufRead, Write};

use rollwatch::can::candump::{LogReader, Record};
use rollwatch::can::input::SensorInput;
use rollwatch::can::j1939::J1939Id;
use rollwatch::can::message::{FieldValue, MessageKind};
use rollwatch::can::profile::Layout;
use rollwatch::can::signal::Signal;
use rollwatch::vehicle::VehicleConfig;

/// How bad lines are shown at most (the rest are counted).
const BAD_LINES_SHOWN: usize = 20;

#[derive(Clone, Copy, PartialEq, Eq)]
pub enum DecodeFormat {
    Table,
    Jsonl,
}

fn json_signal(s: Signal) -> serde_json::Value {
    match s {
        Signal::Value(v) => serde_json::json!(v),
        other => serde_json::json!(other.describe()),
    }
}

fn text_signal(s: Signal) -> String {
    match s {
        Signal::Value(v) => format!("{v:.4}"),
        other => other.describe().to_string(),
    }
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

#[derive(Default)]
struct PgnStats {
    frames: u64,
}

pub fn run(
    input: Box<dyn BufRead>,
    source_name: &str,
    cfg: Option<&VehicleConfig>,
    cfg_name: Option<&str>,
    format: DecodeFormat,
    summary: bool,
) -> std::io::Result<()> {
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut reader = LogReader::new(input);
    let mut sensors = SensorInput::new(cfg.map_or(&[][..], |c| &c.sensors[..]));
    let mut by_pgn: BTreeMap<(u32, u8), PgnStats> = BTreeMap::new();
    let mut standard_frames = 0u64;
    let mut shown_bad = 0usize;
    let mut first_t: Option<i64> = None;
    let mut last_t = 0i64;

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
                continue;
            }
        };
        let f = lf.frame;
        first_t.get_or_insert(f.t_ns);
        last_t = f.t_ns;
        let _ = sensors.handle_frame(&f);
        if f.kind != rollwatch::can::frame::FrameKind::Data {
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
            .frames += 1;
        if summary {
            continue;
        }
        let Some(d) = decode_one(cfg, &id, f.payload()) else {
            continue;
        };
        match format {
            DecodeFormat::Jsonl => {
                let mut signals = serde_json::Map::new();
                for (name, v) in &d.fields {
                    let jv = match v {
                        FieldValue::Number(s) => json_signal(*s),
                        FieldValue::Word(w) => {
                            serde_json::json!(w.unwrap_or("missing (frame too short)"))
                        }
                        FieldValue::Raw(r) => r
                            .map_or(serde_json::json!("missing (frame too short)"), |b| {
                                serde_json::json!(b)
                            }),
                    };
                    signals.insert(name.clone(), jv);
                }
                let obj = serde_json::json!({
                    "t_ns": f.t_ns,
                    "iface": lf.iface.as_str(),
                    "pgn": id.pgn,
                    "sa": id.source_address,
                    "message": d.name,
                    "sensor": d.sensor,
                    "signals": signals,
                });
                writeln!(out, "{obj}")?;
            }
            DecodeFormat::Table => {
                let fields: Vec<String> = d
                    .fields
                    .iter()
                    .map(|(n, v)| match v {
                        FieldValue::Number(s) => format!("{n}={}", text_signal(*s)),
                        FieldValue::Word(w) => format!("{n}={}", w.unwrap_or("missing")),
                        FieldValue::Raw(r) => {
                            format!("{n}={}", r.map_or("missing".to_string(), |b| b.to_string()))
                        }
                    })
                    .collect();
                writeln!(
                    out,
                    "{}.{:06} {} {:>6} 0x{:02X} {:<10} {}{}",
                    f.t_ns.div_euclid(1_000_000_000),
                    f.t_ns.rem_euclid(1_000_000_000) / 1000,
                    lf.iface,
                    id.pgn,
                    id.source_address,
                    d.name,
                    d.sensor
                        .as_deref()
                        .map(|s| format!("[{s}] "))
                        .unwrap_or_default(),
                    fields.join(" ")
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
    if summary {
        writeln!(
            out,
            "{source_name}: {} lines: {} frames, {} comments, {} blank, {} bad (skipped)",
            counts.lines, counts.frames, counts.comments, counts.blank, counts.bad
        )?;
        if let Some(t0) = first_t {
            writeln!(out, "time span: {:.3} s", (last_t - t0) as f64 * 1e-9)?;
        }
        let c = sensors.counters;
        writeln!(
            out,
            "frames: {} 29-bit J1939/NMEA 2000, {} 11-bit, {} remote, {} error",
            c.frames - c.remote - c.error_frames - standard_frames,
            standard_frames,
            c.remote,
            c.error_frames
        )?;
        writeln!(out)?;
        writeln!(out, "  PGN      SA     frames  message")?;
        for ((pgn, sa), s) in &by_pgn {
            let name = MessageKind::of_pgn(*pgn)
                .map(|k| k.name().to_string())
                .or_else(|| {
                    cfg.and_then(|c| c.layouts.iter().find(|l| l.pgn == *pgn))
                        .map(|l| l.name.clone())
                })
                .unwrap_or_else(|| "-".to_string());
            writeln!(out, "  {pgn:<7}  0x{sa:02X}  {:>7}  {name}", s.frames)?;
        }
        writeln!(out)?;
        match cfg {
            None => writeln!(out, "no configuration: sensor roles not checked")?,
            Some(c) => {
                writeln!(
                    out,
                    "configured sensors ({}):",
                    cfg_name.unwrap_or("configuration")
                )?;
                for (i, p) in c.sensors.iter().enumerate() {
                    let s = sensors.per_sensor[i];
                    let state = if s.frames == 0 { "MISSING" } else { "found" };
                    writeln!(
                        out,
                        "  {:<16} {:<13} {:<20} SA 0x{:02X}  {:>7} frames  {state}{}",
                        p.name,
                        p.role.name(),
                        p.layout.name(),
                        p.source_address,
                        s.frames,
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
                    sensors.counters.wrong_source
                )?;
                let has_incl = c.sensors.iter().enumerate().any(|(i, p)| {
                    p.role == rollwatch::can::profile::Role::Inclination
                        && sensors.per_sensor[i].frames > 0
                });
                if has_incl {
                    writeln!(out, "slope sensor: found")?;
                } else {
                    writeln!(
                        out,
                        "slope sensor: NONE — no inclination frames from the configured sensor; rollwatch would report FAULT (blind), never a margin"
                    )?;
                }
            }
        }
    }
    out.flush()
}
