//! `rollwatch implement list|set NAME` and `rollwatch status`: clients of rollwatchd's
//! read-only control service (iceoryx2) and, for `set`, of its control socket, where the
//! daemon checks who asks (root or the admin group).

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::exit;
use rollwatch_ipc::control::{COMMAND_COUNTERS, COMMAND_LIST, ControlRequest, ControlResponse};
use rollwatch_ipc::services::{ClientError, ServiceError};
use rollwatchd::control_socket::{self, ClientError as SocketError};

pub fn request(
    cfg: &VehicleConfig,
    req: ControlRequest,
    wait_s: f64,
) -> Result<ControlResponse, ClientError> {
    let ice = rollwatch_ipc::services::iceoryx2_config(&cfg.daemon)?;
    let node = rollwatch_ipc::services::client_node(&ice, SignalHandlingMode::default())?;
    let service = cfg.daemon.control_service.as_str();
    let name: ServiceName = service
        .try_into()
        .map_err(|e| ServiceError::Settings(format!("service {service:?}: {e:?}")))?;
    let deadline = Instant::now() + Duration::from_secs_f64(wait_s);
    let service = loop {
        match node
            .service_builder(&name)
            .request_response::<ControlRequest, ControlResponse>()
            .open()
        {
            Ok(s) => break s,
            Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(50)),
            Err(_) => {
                return Err(ClientError::NoDaemon(format!(
                    "no rollwatchd answers on {} (is it running, with this configuration's \
                     [daemon] iceoryx2_prefix? waited {wait_s} s)",
                    cfg.daemon.control_service
                )));
            }
        }
    };
    let client = service
        .client_builder()
        .create()
        .map_err(|e| ServiceError::Ipc(format!("client: {e:?}")))?;
    let pending = client
        .send_copy(req)
        .map_err(|e| ServiceError::Ipc(format!("request: {e:?}")))?;
    loop {
        if let Some(r) = pending
            .receive()
            .map_err(|e| ServiceError::Ipc(format!("response: {e:?}")))?
        {
            return Ok(*r);
        }
        if Instant::now() > deadline {
            return Err(ClientError::Failed("rollwatchd did not answer".into()));
        }
        if node.wait(Duration::from_millis(5)).is_err() {
            return Err(ClientError::Failed("interrupted".into()));
        }
    }
}

pub fn list(cfg: &VehicleConfig) -> Result<(), ClientError> {
    let r = request(cfg, ControlRequest::new(COMMAND_LIST, ""), 3.0)?;
    for (i, n) in r.implement_names().iter().enumerate() {
        println!("{} {n}", if i as u32 == r.active { "*" } else { " " });
    }
    Ok(())
}

/// Asks rollwatchd, on its control socket, to switch to `name`.
pub fn set(cfg: &VehicleConfig, name: &str) -> Result<(), (u8, String)> {
    let answer = request_line(
        cfg,
        &format!("set {name}"),
        "implement switching is disabled",
    )?;
    let (word, rest) = answer.split_once(' ').unwrap_or((answer.as_str(), ""));
    match word {
        "ok" => {
            println!("active implement: {rest}");
            Ok(())
        }
        "denied" => Err((
            exit::NO_PERMISSION,
            format!("rollwatchd denied the switch: {rest}"),
        )),
        "refused" => Err((
            exit::TEMPORARY,
            format!("rollwatchd refused the switch: {rest}"),
        )),
        "unknown" => Err((
            exit::NO_SUCH_IMPLEMENT,
            format!("rollwatchd knows no implement \"{name}\" {rest}"),
        )),
        _ => Err((1, format!("rollwatchd: {answer}"))),
    }
}

/// One line to the control socket and its answer; `disabled` says what cannot be done
/// when the configuration has no socket. A daemon not running is exit 69.
fn request_line(cfg: &VehicleConfig, line: &str, disabled: &str) -> Result<String, (u8, String)> {
    let Some(path) = &cfg.daemon.control_socket else {
        return Err((
            exit::UNAVAILABLE,
            format!("{disabled}: [daemon] control_socket is empty"),
        ));
    };
    control_socket::request(path, line, Duration::from_secs(3)).map_err(|e| match e {
        SocketError::NotRunning(m) => (exit::UNAVAILABLE, m),
        SocketError::Io(m) => (1, m),
    })
}

/// One request on rollwatchd's control socket whose answer is `ok …`, `denied …` or
/// `refused …`: `done` printed on ok; denied exit 77, refused 75, no daemon 69. `what`
/// names the request in the error when the socket is disabled.
fn ask(cfg: &VehicleConfig, line: &str, what: &str, done: &str) -> Result<(), (u8, String)> {
    let answer = request_line(cfg, line, &format!("cannot {what}"))?;
    let (word, rest) = answer.split_once(' ').unwrap_or((answer.as_str(), ""));
    match word {
        "ok" => {
            println!("{done}");
            Ok(())
        }
        "denied" => Err((exit::NO_PERMISSION, format!("rollwatchd denied it: {rest}"))),
        "refused" => Err((exit::TEMPORARY, format!("rollwatchd: {rest}"))),
        _ => Err((1, format!("rollwatchd: {answer}"))),
    }
}

/// Asks rollwatchd to mark this moment for the event recorder.
pub fn mark(cfg: &VehicleConfig, text: &str) -> Result<(), (u8, String)> {
    let line = format!("mark {}", text.replace(['\n', '\r'], " "));
    ask(
        cfg,
        line.trim_end(),
        "mark",
        "marked: the event recorder keeps the minute before and what follows",
    )
}

/// Asks rollwatchd to cancel the overturn alarm.
pub fn cancel_alarm(cfg: &VehicleConfig) -> Result<(), (u8, String)> {
    ask(
        cfg,
        "alarm cancel",
        "cancel the alarm from here",
        "the call for help is cancelled",
    )
}

pub fn status(cfg: &VehicleConfig, json: bool) -> Result<(), ClientError> {
    let r = request(cfg, ControlRequest::new(COMMAND_COUNTERS, ""), 3.0)?;
    let c = &r.counters;
    let names = r.implement_names();
    let active = names.get(r.active as usize).copied().unwrap_or("?");
    if json {
        let sensors: Vec<_> = (0..c.sensor_count as usize)
            .map(|i| {
                let (name, role, message) = sensor_of(cfg, c.sensor_pgn[i], c.sensor_sa[i], i);
                serde_json::json!({
                    "name": name, "role": role, "message": message,
                    "pgn": c.sensor_pgn[i], "sa": c.sensor_sa[i], "frames": c.sensor_frames[i],
                })
            })
            .collect();
        let v = serde_json::json!({
            "active_implement": active,
            "frames": c.frames, "used": c.used, "wrong_source": c.wrong_source,
            "unused_known": c.unused_known, "unrelated": c.unrelated, "remote": c.remote,
            "error_frames": c.error_frames, "degraded_fields": c.degraded_fields,
            "bad_log_lines": c.bad_log_lines, "local_frames_dropped": c.local_frames,
            "conflict": c.conflict_frames, "sensor_conflicts": c.sensor_conflicts,
            "fast_packet_parts": c.fast_packet_parts, "fast_packet_dropped": c.fast_packet_dropped,
            "alarms_raised": c.alarms_raised, "alarm_cancels": c.alarm_cancels,
            "alarm_cancels_refused": c.alarm_cancels_refused,
            "recorder": (c.recorder_on == 1).then(|| serde_json::json!({
                "events_written": c.events_written, "write_errors": c.event_write_errors,
                "events_lost": c.events_lost, "events_deleted": c.events_deleted,
                "records_dropped": c.event_records_dropped, "ring_bytes": c.event_ring_bytes,
                "pre_window_short": c.events_pre_window_short,
                "over_budget": c.events_over_budget == 1,
            })),
            "bus_downs": c.bus_downs, "published": c.published,
            "switches": c.switches, "switches_denied": c.switches_denied,
            "switches_refused": c.switches_refused, "control_dropped": c.control_dropped,
            "last_switch": (c.last_switch_unix_s > 0).then(|| serde_json::json!({
                "uid": c.last_switch_uid, "pid": c.last_switch_pid, "unix_s": c.last_switch_unix_s,
            })),
            "record_lost_frames": c.record_lost_frames,
            "latency_ns": {"p50": c.latency_p50_ns, "p99": c.latency_p99_ns, "p999": c.latency_p999_ns, "max": c.latency_max_ns, "samples": c.latency_samples},
            "sensors": sensors,
        });
        println!("{v}");
        return Ok(());
    }
    println!("active implement: {active}");
    println!(
        "frames {}: used {}, wrong source (ignored) {}, known but unconfigured {}, unrelated {}, remote {}, error frames {}, a sensor in conflict (two senders) {}, parts of a fast packet {} ({} messages dropped unfinished)",
        c.frames,
        c.used,
        c.wrong_source,
        c.unused_known,
        c.unrelated,
        c.remote,
        c.error_frames,
        c.conflict_frames,
        c.fast_packet_parts,
        c.fast_packet_dropped
    );
    println!(
        "degraded fields {}, bad log lines {}, frames from this host dropped {}, bus losses {}, statuses published {}",
        c.degraded_fields, c.bad_log_lines, c.local_frames, c.bus_downs, c.published
    );
    println!(
        "overturn alarms raised {}, cancelled {}, cancels refused {}",
        c.alarms_raised, c.alarm_cancels, c.alarm_cancels_refused
    );
    if c.recorder_on == 1 {
        println!(
            "event recorder: {} events written, ring {:.1} MB, {} deleted to make room, {} write errors, {} events lost, {} records dropped, {} with less than pre_s before",
            c.events_written,
            c.event_ring_bytes as f64 / 1e6,
            c.events_deleted,
            c.event_write_errors,
            c.events_lost,
            c.event_records_dropped,
            c.events_pre_window_short
        );
        if c.event_write_errors > 0 || c.events_lost > 0 {
            println!(
                "WARNING: the event recorder could not write (a full disk or a read-only directory?): see the journal"
            );
        }
        if c.events_over_budget == 1 {
            println!(
                "WARNING: locked events (DANGER, overturn) alone exceed [recorder] max_bytes/max_events: export them (`rollwatch events export`)"
            );
        }
    } else {
        println!("event recorder: off");
    }
    println!(
        "implement switches {}, denied {}, refused {}, control connections dropped {}",
        c.switches, c.switches_denied, c.switches_refused, c.control_dropped
    );
    if c.last_switch_unix_s > 0 {
        println!(
            "last switch by uid {} (pid {}) at {} s since the epoch",
            c.last_switch_uid, c.last_switch_pid, c.last_switch_unix_s
        );
    }
    if c.record_lost_frames > 0 {
        println!(
            "RECORDING INCOMPLETE: {} frames could not be written",
            c.record_lost_frames
        );
    }
    if c.latency_samples > 0 {
        println!(
            "frame → publish latency: p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs ({} samples)",
            c.latency_p50_ns as f64 / 1e3,
            c.latency_p99_ns as f64 / 1e3,
            c.latency_p999_ns as f64 / 1e3,
            c.latency_max_ns as f64 / 1e3,
            c.latency_samples
        );
    } else {
        // Said, not left out: --help promises the latency.
        println!(
            "frame → publish latency: none measured yet (only frames stamped on reception are timed: a CAN socket, or a log with --stamp-now; a log played with its recorded times is not)"
        );
    }
    println!("sensors:");
    for i in 0..c.sensor_count as usize {
        let (name, role, message) = sensor_of(cfg, c.sensor_pgn[i], c.sensor_sa[i], i);
        println!(
            "  {:<16} {:<13} {:<12} PGN {:<6} SA 0x{:02X}  {:>9} frames{}",
            name.unwrap_or("?"),
            role.unwrap_or("?"),
            message.unwrap_or("?"),
            c.sensor_pgn[i],
            c.sensor_sa[i],
            c.sensor_frames[i],
            if c.sensor_frames[i] == 0 {
                "  NO FRAMES: is it on the bus, at this address?"
            } else {
                ""
            }
        );
    }
    Ok(())
}

/// The configured sensor the daemon reports as its `i`-th (name, role, message), when
/// this configuration has it at the same PGN and address.
fn sensor_of(
    cfg: &VehicleConfig,
    pgn: u32,
    sa: u8,
    i: usize,
) -> (Option<&str>, Option<&str>, Option<&str>) {
    match cfg.sensors.get(i) {
        Some(s) if s.layout.pgn() == pgn && s.source_address == sa => (
            Some(s.name.as_str()),
            Some(s.role.name()),
            Some(s.layout.name()),
        ),
        _ => (None, None, None),
    }
}
