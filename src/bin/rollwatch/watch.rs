//! `rollwatch watch`: subscribe to rollwatchd's status and print it, a line or a JSON
//! object per sample (`--once`: the current status, then exit — for scripts and health
//! checks). Blocks on the iceoryx2 event service; never busy-polls.

use std::io::Write;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rollwatch::status::StabilityStatus;
use rollwatch::vehicle::VehicleConfig;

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
        rollwatch::status::flag_words(s.flags).join(", ")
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
                s.to_json().to_string()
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
