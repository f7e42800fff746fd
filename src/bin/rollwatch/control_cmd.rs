//! `rollwatch implement list|set NAME` and `rollwatch status`: clients of rollwatchd's
//! control service.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rollwatch::control::{
    COMMAND_COUNTERS, COMMAND_LIST, COMMAND_SET_IMPLEMENT, ControlRequest, ControlResponse,
    RESULT_OK, RESULT_UNKNOWN_IMPLEMENT,
};
use rollwatch::vehicle::VehicleConfig;

pub fn request(
    cfg: &VehicleConfig,
    req: ControlRequest,
    wait_s: f64,
) -> Result<ControlResponse, String> {
    let ice = rollwatch::daemon::iceoryx2_config(&cfg.daemon)?;
    let node = NodeBuilder::new()
        .config(&ice)
        .create::<ipc::Service>()
        .map_err(|e| format!("iceoryx2 node: {e:?}"))?;
    let name: ServiceName = cfg
        .daemon
        .control_service
        .as_str()
        .try_into()
        .map_err(|e| format!("{e:?}"))?;
    let deadline = Instant::now() + Duration::from_secs_f64(wait_s);
    let service = loop {
        match node
            .service_builder(&name)
            .request_response::<ControlRequest, ControlResponse>()
            .open()
        {
            Ok(s) => break s,
            Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => {
                return Err(format!(
                    "no rollwatchd serves {} ({e:?})",
                    cfg.daemon.control_service
                ));
            }
        }
    };
    let client = service
        .client_builder()
        .create()
        .map_err(|e| format!("client: {e:?}"))?;
    let pending = client
        .send_copy(req)
        .map_err(|e| format!("request: {e:?}"))?;
    loop {
        if let Some(r) = pending.receive().map_err(|e| format!("response: {e:?}"))? {
            return Ok(*r);
        }
        if Instant::now() > deadline {
            return Err("rollwatchd did not answer".into());
        }
        if node.wait(Duration::from_millis(5)).is_err() {
            return Err("interrupted".into());
        }
    }
}

pub fn list(cfg: &VehicleConfig) -> Result<(), String> {
    let r = request(cfg, ControlRequest::new(COMMAND_LIST, ""), 3.0)?;
    for (i, n) in r.implement_names().iter().enumerate() {
        println!("{} {n}", if i as u32 == r.active { "*" } else { " " });
    }
    Ok(())
}

pub fn set(cfg: &VehicleConfig, name: &str) -> Result<(), String> {
    let r = request(cfg, ControlRequest::new(COMMAND_SET_IMPLEMENT, name), 3.0)?;
    match r.result {
        RESULT_OK => {
            println!("active implement: {name}");
            Ok(())
        }
        RESULT_UNKNOWN_IMPLEMENT => Err(format!(
            "rollwatchd knows no implement \"{name}\" (known: {})",
            r.implement_names().join(", ")
        )),
        other => Err(format!("rollwatchd refused the request (code {other})")),
    }
}

pub fn status(cfg: &VehicleConfig, json: bool) -> Result<(), String> {
    let r = request(cfg, ControlRequest::new(COMMAND_COUNTERS, ""), 3.0)?;
    let c = &r.counters;
    let names = r.implement_names();
    let active = names.get(r.active as usize).copied().unwrap_or("?");
    if json {
        let sensors: Vec<_> = (0..c.sensor_count as usize)
            .map(|i| serde_json::json!({"pgn": c.sensor_pgn[i], "sa": c.sensor_sa[i], "frames": c.sensor_frames[i]}))
            .collect();
        let v = serde_json::json!({
            "active_implement": active,
            "frames": c.frames, "used": c.used, "wrong_source": c.wrong_source,
            "unused_known": c.unused_known, "unrelated": c.unrelated, "remote": c.remote,
            "error_frames": c.error_frames, "degraded_fields": c.degraded_fields,
            "bad_log_lines": c.bad_log_lines, "bus_downs": c.bus_downs, "published": c.published,
            "latency_ns": {"p50": c.latency_p50_ns, "p99": c.latency_p99_ns, "p999": c.latency_p999_ns, "max": c.latency_max_ns, "samples": c.latency_samples},
            "sensors": sensors,
        });
        println!("{v}");
        return Ok(());
    }
    println!("active implement: {active}");
    println!(
        "frames {}: used {}, wrong source (ignored) {}, known but unconfigured {}, unrelated {}, remote {}, error frames {}",
        c.frames, c.used, c.wrong_source, c.unused_known, c.unrelated, c.remote, c.error_frames
    );
    println!(
        "degraded fields {}, bad log lines {}, bus losses {}, statuses published {}",
        c.degraded_fields, c.bad_log_lines, c.bus_downs, c.published
    );
    if c.latency_samples > 0 {
        println!(
            "frame → publish latency: p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs ({} samples)",
            c.latency_p50_ns as f64 / 1e3,
            c.latency_p99_ns as f64 / 1e3,
            c.latency_p999_ns as f64 / 1e3,
            c.latency_max_ns as f64 / 1e3,
            c.latency_samples
        );
    }
    for i in 0..c.sensor_count as usize {
        println!(
            "  PGN {:<6} SA 0x{:02X}  {} frames",
            c.sensor_pgn[i], c.sensor_sa[i], c.sensor_frames[i]
        );
    }
    Ok(())
}
