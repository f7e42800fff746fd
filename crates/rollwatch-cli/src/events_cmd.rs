//! `rollwatch events list | show ID | export ID`: the event recorder's files as an
//! investigator reads them (docs/recorder.md). Reading needs the directory's permission
//! (root or the daemon's user); exporting unlocks a DANGER or overturn event, so it may
//! make room for newer ones.

use std::io::Write;
use std::path::{Path, PathBuf};

use rollwatch_core::recorder::record::Record;
use rollwatch_io::event_file::{self, EventFile, Listed};
use rollwatch_io::exit;

use crate::Failure;
use crate::args::{EventsAction, ExportFormat};

/// Where the events are: `--dir`, else `[recorder] dir`, else `events` in the state
/// directory (`[daemon] state_dir`, $STATE_DIRECTORY), else systemd's default.
fn events_dir(dir: Option<&Path>, config: Option<&Path>) -> Result<PathBuf, Failure> {
    if let Some(d) = dir {
        return Ok(d.to_path_buf());
    }
    let cfg = crate::load_config(config)?;
    Ok(
        event_file::events_dir(&cfg.daemon, event_file::daemon_state_directory())
            .unwrap_or_else(|| PathBuf::from("/var/lib/rollwatch/events")),
    )
}

pub fn run(action: EventsAction, dir: Option<&Path>, config: Option<&Path>) -> Result<(), Failure> {
    let dir = events_dir(dir, config)?;
    if let Err(e) = std::fs::read_dir(&dir) {
        return Err(Failure::new(
            if e.kind() == std::io::ErrorKind::PermissionDenied {
                exit::NO_PERMISSION
            } else {
                exit::NO_INPUT
            },
            format!(
                "{}: {e} (event files are read by root and the daemon's user)",
                dir.display()
            ),
        ));
    }
    match action {
        EventsAction::List => list(&dir),
        EventsAction::Show { id } => show(&find(&dir, id)?),
        EventsAction::Export { id, format, out } => {
            export(&find(&dir, id)?, format, out.as_deref())
        }
        EventsAction::Plot { id, out } => plot(&find(&dir, id)?, &out),
        EventsAction::Replay { id } => replay(&find(&dir, id)?, config),
    }
}

fn find(dir: &Path, id: u64) -> Result<Listed, Failure> {
    event_file::list(dir)
        .into_iter()
        .find(|e| e.id == id)
        .ok_or_else(|| Failure::new(exit::NO_INPUT, format!("{}: no event {id}", dir.display())))
}

/// Triggers as "danger 12.3 s, overturn 31.0 s" (times from the event's first record).
fn summary(ev: &EventFile) -> (String, f64, usize, usize) {
    let t0 = ev.records.first().map_or(0, Record::t_ns);
    let t1 = ev.records.last().map_or(0, Record::t_ns);
    let triggers: Vec<String> = ev
        .records
        .iter()
        .filter_map(|r| match r {
            Record::Trigger(t) => Some(if t.text.is_empty() {
                format!("{} +{:.1} s", t.kind.name(), (t.t_ns - t0) as f64 / 1e9)
            } else {
                format!(
                    "{} \"{}\" +{:.1} s",
                    t.kind.name(),
                    t.text,
                    (t.t_ns - t0) as f64 / 1e9
                )
            }),
            _ => None,
        })
        .collect();
    let frames = ev
        .records
        .iter()
        .filter(|r| matches!(r, Record::Frame(_)))
        .count();
    let statuses = ev
        .records
        .iter()
        .filter(|r| matches!(r, Record::Status { .. }))
        .count();
    (
        triggers.join(", "),
        (t1 - t0) as f64 / 1e9,
        frames,
        statuses,
    )
}

fn list(dir: &Path) -> Result<(), Failure> {
    let events = event_file::list(dir);
    if events.is_empty() {
        println!("no events in {}", dir.display());
        return Ok(());
    }
    let mut unreadable = 0;
    println!("  id  opened (UTC)          span      records  size      lock    triggers");
    for e in &events {
        match event_file::read(&e.path) {
            Ok(ev) => {
                let (triggers, span, frames, statuses) = summary(&ev);
                let opened = ev.header["opened_t_ns"].as_i64().unwrap_or(0);
                println!(
                    "{:>4}  {}  {:>6.1} s  {:>7}  {:>6.1} MB  {:<6}  {}{}",
                    e.id,
                    rollwatch_io::clock::utc_text(opened),
                    span,
                    frames + statuses,
                    e.bytes as f64 / 1e6,
                    if e.locked { "locked" } else { "" },
                    triggers,
                    if ev.trailing_bytes > 0 {
                        format!(
                            " (cut: {} bytes after its last whole record)",
                            ev.trailing_bytes
                        )
                    } else {
                        String::new()
                    }
                );
            }
            Err(why) => {
                unreadable += 1;
                println!("{:>4}  unreadable: {why}", e.id);
            }
        }
    }
    if unreadable > 0 {
        eprintln!("rollwatch: {unreadable} event files could not be read (named above)");
    }
    Ok(())
}

fn read(e: &Listed) -> Result<EventFile, Failure> {
    event_file::read(&e.path).map_err(|why| Failure::new(exit::DATA_ERROR, why))
}

fn show(e: &Listed) -> Result<(), Failure> {
    let ev = read(e)?;
    let (triggers, span, frames, statuses) = summary(&ev);
    let mut h = ev.header.clone();
    if let Some(o) = h.as_object_mut() {
        o.remove("status_layout");
    }
    println!("event {} ({})", e.id, e.path.display());
    println!("{}", serde_json::to_string_pretty(&h).unwrap_or_default());
    println!("triggers: {triggers}");
    println!(
        "span {span:.1} s: {frames} frames, {statuses} statuses; {} bytes",
        e.bytes
    );
    let t0 = ev.records.first().map_or(0, Record::t_ns);
    let mut states = ev
        .records
        .iter()
        .filter(|r| matches!(r, Record::State { .. }));
    match states.next() {
        Some(first) => println!(
            "pipeline states: {} (`rollwatch events replay {}` starts at +{:.1} s)",
            1 + states.count(),
            e.id,
            (first.t_ns() - t0) as f64 / 1e9
        ),
        None => println!("pipeline states: none (not replayable)"),
    }
    if let Some(Record::Status { status: s, .. }) = ev
        .records
        .iter()
        .rev()
        .find(|r| matches!(r, Record::Status { .. }))
    {
        if s.latitude_deg.is_finite() {
            println!(
                "last position: {:.7} {:.7} ({} ms old)",
                s.latitude_deg, s.longitude_deg, s.position_age_ms
            );
        }
    }
    if e.locked {
        println!("locked (a DANGER or an overturn): kept until exported");
    }
    if ev.trailing_bytes > 0 {
        println!(
            "cut: {} bytes after its last whole record were not read (a power loss or a kill mid-write)",
            ev.trailing_bytes
        );
    }
    Ok(())
}

fn plot(e: &Listed, out: &Path) -> Result<(), Failure> {
    crate::plot::chart_format(out).map_err(|err| Failure::new(exit::USAGE, err.0))?;
    let ev = read(e)?;
    let series = rollwatch_io::event_file::EventSeries::of(e.id, &ev);
    crate::plot::write_event_chart(&series, out).map_err(|err| Failure::new(1, err.0))?;
    eprintln!("rollwatch: event {} → {}", e.id, out.display());
    Ok(())
}

/// `events replay ID`: the event's records through a pipeline of the configuration, as
/// the daemon built it (every implement's envelope).
fn replay(e: &Listed, config: Option<&Path>) -> Result<(), Failure> {
    use rollwatch_core::pipeline::Pipeline;
    use rollwatch_core::recorder::reproduce::reproduce;
    let ev = read(e)?;
    let cfg = crate::load_config(config)?;
    let envelopes = rollwatch_core::envelope::implement_envelopes(&cfg, cfg.model)
        .map_err(|err| Failure::new(exit::CONFIG, err.to_string()))?;
    let mut pipeline = Pipeline::new(&cfg, cfg.model, envelopes, 0);
    let ours = rollwatch_io::event_file::EventMeta::of(&cfg, &pipeline);
    let meta = &ev.header["meta"];
    let theirs = meta["config_sha256"].as_str().unwrap_or("?");
    if theirs != ours.config_sha256 {
        return Err(Failure::new(
            exit::CONFIG,
            format!(
                "event {}: recorded with configuration {theirs}, this is {} (replay it with the configuration that recorded it: --config FILE)",
                e.id, ours.config_sha256
            ),
        ));
    }
    let version = meta["version"].as_str().unwrap_or("?");
    if version != ours.version {
        eprintln!(
            "rollwatch: event {} was recorded by rollwatch {version}, this is {}: the same statuses are expected only from the same build",
            e.id, ours.version
        );
    }
    match reproduce(&mut pipeline, &ev.records) {
        Ok(r) => {
            let t0 = ev.records.first().map_or(0, Record::t_ns);
            println!(
                "event {}: {} statuses from +{:.1} s identical to the bit ({} frames, {} inputs, {} later states identical; {} statuses before the first state not replayed)",
                e.id,
                r.statuses,
                (r.from_t_ns - t0) as f64 / 1e9,
                r.frames,
                r.inputs,
                r.states,
                r.statuses_before
            );
            Ok(())
        }
        Err(d) => Err(Failure::new(
            exit::FAILED,
            format!("event {}: not reproduced: {d}", e.id),
        )),
    }
}

fn export(e: &Listed, format: ExportFormat, out: Option<&Path>) -> Result<(), Failure> {
    let ev = read(e)?;
    let mut text: Vec<u8> = Vec::new();
    match format {
        ExportFormat::Jsonl | ExportFormat::Csv => {
            let f = if format == ExportFormat::Csv {
                rollwatch_io::timeline::TimelineFormat::Csv
            } else {
                rollwatch_io::timeline::TimelineFormat::Jsonl
            };
            let mut w = rollwatch_io::timeline::TimelineWriter::new(&mut text, f);
            for r in &ev.records {
                if let Record::Status { t_ns, status } = r {
                    w.write(status, *t_ns).map_err(|e| e.to_string())?;
                }
            }
            w.finish().map_err(|e| e.to_string())?;
        }
        ExportFormat::Candump => {
            let iface: rollwatch_io::can::candump::IfaceName =
                "can0".try_into().expect("short name");
            for r in &ev.records {
                if let Record::Frame(f) = r {
                    rollwatch_io::can::candump::write_frame(
                        &mut text,
                        &rollwatch_io::can::candump::LogFrame {
                            iface: iface.clone(),
                            frame: *f,
                        },
                    )
                    .map_err(|e| e.to_string())?;
                }
            }
        }
    }
    match out {
        Some(p) => std::fs::write(p, &text).map_err(|e| format!("{}: {e}", p.display()))?,
        None => {
            let mut o = std::io::stdout().lock();
            match o.write_all(&text).and_then(|()| o.flush()) {
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
                r => r.map_err(|e| e.to_string())?,
            }
        }
    }
    if e.locked {
        event_file::unlock(&e.path).map_err(|err| {
            Failure::new(
                exit::NO_PERMISSION,
                format!("exported, but not unlocked: {}: {err}", e.path.display()),
            )
        })?;
        eprintln!(
            "rollwatch: event {} exported and unlocked (it may now make room for newer ones)",
            e.id
        );
    }
    Ok(())
}
