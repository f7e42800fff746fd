//! `rollwatch watch`: subscribe to rollwatchd's status and print it, a line or a JSON
//! object — on every change of level and otherwise at most four a second (`--all`: every
//! sample; `--once`: the current status, then exit — for scripts and health checks). Every sample passes the client's checks (`rollwatch_ipc::guard`: fresh on the
//! monotonic clock, one publisher, contiguous): one that fails prints as FAULT with the
//! reason, and while nothing fresh arrives a FAULT line "no data from rollwatchd for N ms"
//! is printed every second. Blocks on the iceoryx2 event service; never busy-polls.

use std::io::Write;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rollwatch_core::status::StabilityStatus;
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::clock::monotonic_ns;
use rollwatch_ipc::guard::{Distrust, Guard};
use rollwatch_ipc::services::{ClientError, ServiceError};

fn line(s: &StabilityStatus) -> String {
    let f = |v: f64, p: usize| {
        if v.is_finite() {
            format!("{v:.p$}")
        } else {
            "-".into()
        }
    };
    format!(
        "{:<8} β {}° ({} %) σ {}°  β_eff {}°  margin {}°  ratio {}  time to limit {}  {}",
        s.level().name(),
        f(s.beta_deg, 1),
        f(s.beta_deg.to_radians().tan() * 100.0, 0),
        f(s.sigma_deg, 0),
        f(s.beta_eff_deg, 1),
        f(s.margin1_deg, 1),
        f(s.ratio, 2),
        rollwatch_core::status::time_to_limit_words(s.time_to_limit_s),
        rollwatch_core::status::flag_words(s.flags).join(", ")
    )
}

/// The FAULT line for a status that is not believed (or missing).
fn distrust_line(d: &Distrust, service: &str) -> String {
    let why = match *d {
        Distrust::NoData => "no data from rollwatchd yet".to_string(),
        Distrust::Stale { age_ms } => format!("no data from rollwatchd for {age_ms} ms"),
        Distrust::FromAnotherClock { ahead_ms } => format!(
            "status stamped {ahead_ms} ms ahead of this host's monotonic clock: not this \
             host's rollwatchd, not believed"
        ),
        Distrust::ForeignPublisher => {
            format!("foreign publisher on {service}: not rollwatchd's stream, not believed")
        }
        Distrust::Gap { expected, got } => {
            format!("gap in the status sequence (expected {expected}, got {got}): not believed")
        }
        Distrust::WrongVersion { found } => format!(
            "status layout version {found}, this client reads {}: not believed",
            rollwatch_core::status::STATUS_VERSION
        ),
        Distrust::NotRollwatchd { pid } => format!(
            "foreign publisher on {service}: {} is not rollwatchd, not believed",
            rollwatch_ipc::process::ProcessInfo::of(pid)
                .map_or_else(|| format!("pid {pid}"), |p| p.describe())
        ),
    };
    format!("{:<8} {why}", "FAULT")
}

fn distrust_json(d: &Distrust, s: Option<&StabilityStatus>, age_ms: Option<i64>) -> String {
    let no_data = matches!(d, Distrust::Stale { .. } | Distrust::NoData);
    rollwatch_io::timeline::fault_json(d.code(), &d.words(), no_data, s, age_ms).to_string()
}

/// What `watch` prints, and how often.
#[derive(Clone, Copy)]
pub struct WatchOptions {
    pub json: bool,
    /// The current status, then exit.
    pub once: bool,
    /// Every sample, not only changes of level and four a second.
    pub all: bool,
    /// How long to wait for the daemon, s.
    pub wait_s: f64,
    pub stale_ms: u64,
}

/// Between two lines of the same level, at least this (unless `--all`).
const QUIET_EVERY: Duration = Duration::from_millis(250);

pub fn run(cfg: &VehicleConfig, opts: WatchOptions) -> Result<(), ClientError> {
    run_until(cfg, opts, None)
}

/// As [`run`]; with `stop`, the caller handles signals and says when to end.
pub fn run_until(
    cfg: &VehicleConfig,
    opts: WatchOptions,
    stop: Option<&dyn Fn() -> bool>,
) -> Result<(), ClientError> {
    let WatchOptions {
        json: as_json,
        once,
        all,
        wait_s,
        stale_ms,
    } = opts;
    let ice = rollwatch_ipc::services::iceoryx2_config(&cfg.daemon)?;
    let mode = if stop.is_some() {
        SignalHandlingMode::Disabled
    } else {
        SignalHandlingMode::HandleTerminationRequests
    };
    let stopped = || stop.is_some_and(|f| f());
    let node = rollwatch_ipc::services::client_node(&ice, mode)?;
    let service = cfg.daemon.status_service.as_str();
    let name: ServiceName = service
        .try_into()
        .map_err(|e| ServiceError::Settings(format!("service {service:?}: {e:?}")))?;
    let deadline = Instant::now() + Duration::from_secs_f64(wait_s);
    let mut said = false;
    let (status, event) = loop {
        let s = node
            .service_builder(&name)
            .publish_subscribe::<rollwatch_ipc::services::StatusSample>()
            .open();
        let e = node.service_builder(&name).event().open();
        if let (Ok(s), Ok(e)) = (s, e) {
            break (s, e);
        }
        if Instant::now() > deadline {
            return Err(ClientError::NoDaemon(format!(
                "no rollwatchd is publishing {service} (waited {wait_s} s)"
            )));
        }
        if !said && !as_json {
            eprintln!("waiting for rollwatchd …");
            said = true;
        }
        // A relative sleep, then iceoryx2's termination check without waiting.
        std::thread::sleep(Duration::from_millis(200));
        if node.wait(Duration::ZERO).is_err() || stopped() {
            return Ok(());
        }
    };
    let mut guard = Guard::with_stale_ms(stale_ms).requiring_identity();
    guard.connected(status.static_config().max_publishers());
    let sub = status
        .subscriber_builder()
        .create()
        .map_err(|e| ServiceError::Ipc(format!("subscriber: {e:?}")))?;
    let listener = event
        .listener_builder()
        .create()
        .map_err(|e| ServiceError::Ipc(format!("listener: {e:?}")))?;
    let out = std::io::stdout();
    let mut out = out.lock();
    let started = Instant::now();
    // When the last FAULT line for silence was printed.
    let mut last_silence_line: Option<Instant> = None;
    // The last line printed: when, and its level (or why it was not believed).
    let mut last_line: Option<(Instant, String)> = None;
    loop {
        let mut received = false;
        while let Some(s) = sub
            .receive()
            .map_err(|e| ServiceError::Ipc(format!("receive: {e:?}")))?
        {
            received = true;
            let from = s.header().publisher_id().value();
            if !guard.knows_publisher(from, s.daemon_pid) {
                guard.publisher_is(
                    from,
                    rollwatch_ipc::services::status_publisher(&status, from),
                );
            }
            guard.receive(from, &s);
            let now = monotonic_ns();
            let kind = match guard.judge(now) {
                Ok(s) => s.level().name().to_string(),
                Err(d) => d.code().to_string(),
            };
            let due = all
                || once
                || last_line
                    .as_ref()
                    .is_none_or(|(t, k)| *k != kind || t.elapsed() >= QUIET_EVERY);
            if !due {
                continue;
            }
            last_line = Some((Instant::now(), kind));
            let text = match guard.judge(now) {
                Ok(s) if as_json => rollwatch_io::timeline::status_json(s).to_string(),
                Ok(s) => line(s),
                Err(d) if as_json => distrust_json(&d, Some(&s), guard.age_ms(now)),
                Err(d) => distrust_line(&d, service),
            };
            if writeln!(out, "{text}").and_then(|_| out.flush()).is_err() {
                return Ok(());
            }
            if once {
                return match guard.judge(now) {
                    Ok(_) => Ok(()),
                    Err(d) => Err(ClientError::Failed(format!(
                        "rollwatchd's status is not believed: {}",
                        d.words()
                    ))),
                };
            }
            last_silence_line = None;
        }
        // Nothing fresh: say so, once a second while it lasts.
        let now = monotonic_ns();
        if !received {
            if let Err(d @ (Distrust::Stale { .. } | Distrust::NoData)) = guard.judge(now) {
                let due = last_silence_line.is_none_or(|t| t.elapsed() >= Duration::from_secs(1));
                let waited = started.elapsed() >= Duration::from_millis(stale_ms);
                if due && waited {
                    let text = if as_json {
                        distrust_json(&d, None, guard.age_ms(now))
                    } else {
                        distrust_line(&d, service)
                    };
                    if writeln!(out, "{text}").and_then(|_| out.flush()).is_err() {
                        return Ok(());
                    }
                    last_silence_line = Some(Instant::now());
                    if once {
                        return Err(ClientError::Failed(format!(
                            "rollwatchd's status is not believed: {}",
                            d.words()
                        )));
                    }
                }
            }
        }
        if once && started.elapsed().as_secs_f64() > wait_s {
            return Err(ClientError::Failed("rollwatchd published nothing".into()));
        }
        let _ = listener.timed_wait(|_| {}, Duration::from_millis(200));
        if node.wait(Duration::ZERO).is_err() || stopped() {
            return Ok(());
        }
    }
}
