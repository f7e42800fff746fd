//! `rollwatch watch`: subscribe to rollwatchd's status and print it, a line or a JSON
//! object per sample (`--once`: the current status, then exit — for scripts and health
//! checks). Blocks on the iceoryx2 event service; never busy-polls.

use std::io::Write;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rollwatch::estimator::flags as ef;
use rollwatch::status::{StabilityStatus, daemon_flags};
use rollwatch::vehicle::VehicleConfig;

/// Flag bits in words.
pub fn flag_words(flags: u32) -> Vec<&'static str> {
    let names: [(u32, &str); 11] = [
        (ef::STALE_INCLINATION, "NO INCLINOMETER DATA"),
        (ef::STALE_IMU, "NO IMU DATA"),
        (ef::NO_TERRAIN, "BLIND"),
        (ef::NO_HEADING, "NO HEADING"),
        (ef::NO_SPEED, "NO SPEED"),
        (ef::NO_YAW_RATE, "NO YAW RATE"),
        (ef::DEGRADED, "SENSOR DEGRADED"),
        (ef::SIGMA_UNDEFINED, "LEVEL GROUND"),
        (ef::ACCEL_REJECTED, "ACCELEROMETER REJECTED"),
        (daemon_flags::BUS_DOWN, "CAN BUS DOWN"),
        (daemon_flags::HEARTBEAT, "HEARTBEAT"),
    ];
    names
        .iter()
        .filter(|(b, _)| flags & b != 0)
        .map(|(_, n)| *n)
        .collect()
}

fn num(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

pub fn json(s: &StabilityStatus) -> serde_json::Value {
    serde_json::json!({
        "sequence": s.sequence,
        "level": s.level().name(),
        "frame_t_ns": s.frame_t_ns,
        "publish_t_ns": s.publish_t_ns,
        "beta_deg": num(s.beta_deg),
        "slope_pct": num(s.beta_deg.to_radians().tan() * 100.0),
        "sigma_deg": num(s.sigma_deg),
        "beta_eff_deg": num(s.beta_eff_deg),
        "sigma_eff_deg": num(s.sigma_eff_deg),
        "beta1_deg": num(s.beta1_deg),
        "beta2_deg": num(s.beta2_deg),
        "margin1_deg": num(s.margin1_deg),
        "margin2_deg": num(s.margin2_deg),
        "ratio": num(s.ratio),
        "time_to_limit_s": num(s.time_to_limit_s),
        "heading_deg": num(s.heading_deg),
        "aspect_deg": num(s.aspect_deg),
        "speed_mps": num(s.speed_mps),
        "yaw_rate_dps": num(s.yaw_rate_dps),
        "data_age_ms": if s.data_age_ms == u32::MAX { serde_json::Value::Null } else { serde_json::json!(s.data_age_ms) },
        "implement": s.implement,
        "model": (s.model as char).to_string(),
        "flags": flag_words(s.flags),
    })
}

fn line(s: &StabilityStatus) -> String {
    let f = |v: f64, p: usize| {
        if v.is_finite() {
            format!("{v:.p$}")
        } else {
            "-".into()
        }
    };
    format!(
        "{:<8} β {}° ({} %) σ {}°  β_eff {}°  margin {}°  ratio {}  time to limit {} s  {}",
        s.level().name(),
        f(s.beta_deg, 1),
        f(s.beta_deg.to_radians().tan() * 100.0, 0),
        f(s.sigma_deg, 0),
        f(s.beta_eff_deg, 1),
        f(s.margin1_deg, 1),
        f(s.ratio, 2),
        f(s.time_to_limit_s, 1),
        flag_words(s.flags).join(", ")
    )
}

pub fn run(cfg: &VehicleConfig, as_json: bool, once: bool, wait_s: f64) -> Result<(), String> {
    run_until(cfg, as_json, once, wait_s, None)
}

/// As [`run`]; with `stop`, the caller handles signals and says when to end.
pub fn run_until(
    cfg: &VehicleConfig,
    as_json: bool,
    once: bool,
    wait_s: f64,
    stop: Option<&dyn Fn() -> bool>,
) -> Result<(), String> {
    let ice = rollwatch::daemon::iceoryx2_config(&cfg.daemon)?;
    let mode = if stop.is_some() {
        SignalHandlingMode::Disabled
    } else {
        SignalHandlingMode::HandleTerminationRequests
    };
    let stopped = || stop.is_some_and(|f| f());
    let node = NodeBuilder::new()
        .config(&ice)
        .signal_handling_mode(mode)
        .create::<ipc::Service>()
        .map_err(|e| format!("iceoryx2 node: {e:?}"))?;
    let name: ServiceName = cfg
        .daemon
        .status_service
        .as_str()
        .try_into()
        .map_err(|e| format!("{e:?}"))?;
    let deadline = Instant::now() + Duration::from_secs_f64(wait_s);
    let mut said = false;
    let (status, event) = loop {
        let s = node
            .service_builder(&name)
            .publish_subscribe::<StabilityStatus>()
            .open();
        let e = node.service_builder(&name).event().open();
        if let (Ok(s), Ok(e)) = (s, e) {
            break (s, e);
        }
        if Instant::now() > deadline {
            return Err(format!(
                "no rollwatchd is publishing {} (waited {wait_s} s)",
                cfg.daemon.status_service
            ));
        }
        if !said && !as_json {
            eprintln!("waiting for rollwatchd …");
            said = true;
        }
        if node.wait(Duration::from_millis(200)).is_err() || stopped() {
            return Ok(());
        }
    };
    let sub = status
        .subscriber_builder()
        .create()
        .map_err(|e| format!("subscriber: {e:?}"))?;
    let listener = event
        .listener_builder()
        .create()
        .map_err(|e| format!("listener: {e:?}"))?;
    let out = std::io::stdout();
    let mut out = out.lock();
    let started = Instant::now();
    loop {
        while let Some(s) = sub.receive().map_err(|e| format!("receive: {e:?}"))? {
            let text = if as_json {
                json(&s).to_string()
            } else {
                line(&s)
            };
            if writeln!(out, "{text}").and_then(|_| out.flush()).is_err() {
                return Ok(());
            }
            if once {
                return Ok(());
            }
        }
        if once && started.elapsed().as_secs_f64() > wait_s {
            return Err("rollwatchd published nothing".into());
        }
        let _ = listener.timed_wait(|_| {}, Duration::from_millis(200));
        if node.wait(Duration::ZERO).is_err() || stopped() {
            return Ok(());
        }
    }
}
