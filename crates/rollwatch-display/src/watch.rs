//! `rollwatch watch`: subscribe to rollwatchd's status and print it, a line or a JSON
//! object — on every change of level and otherwise at most four a second (`--all`: every
//! sample; `--once`: the current status, then exit — for scripts and health checks: 0,
//! 1 at or above `--fail-on` (FAULT by default) or not believed, 69 when no rollwatchd
//! publishes). Every sample passes the client's checks (`rollwatch_ipc::guard`: fresh on the
//! monotonic clock, one publisher, contiguous): one that fails prints as FAULT with the
//! reason, and while nothing fresh arrives a FAULT line "no data from rollwatchd for N ms"
//! is printed every second. Blocks on the iceoryx2 event service; never busy-polls.

use std::io::Write;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rollwatch_core::monitor::Level;
use rollwatch_core::status::StabilityStatus;
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::clock::monotonic_ns;
use rollwatch_ipc::guard::{Distrust, Guard};
use rollwatch_ipc::services::{ClientError, ServiceError};

/// A status as `watch` prints it: the level, then (unless blind) the numbers, the
/// implement by name, the flags in words; no trailing space, no "-0.0".
fn line(s: &StabilityStatus, implements: &[String]) -> String {
    let f = |v: f64, p: usize| {
        // What rounds to zero is zero: "margin -0.0°" read as a negative margin.
        let half = 0.5 * 10f64.powi(-(p as i32));
        let v = if v.abs() < half { 0.0 } else { v };
        format!("{v:.p$}")
    };
    let level = s.level();
    let mut out = format!("{:<8}", level.name());
    if !level.is_blind() {
        out += &format!(
            " β {}° ({} %) σ {}°  β_eff {}°  margin {}°  ratio {}  time to limit {}",
            f(s.beta_deg, 1),
            f(s.beta_deg.to_radians().tan() * 100.0, 0),
            f(s.sigma_deg, 0),
            f(s.beta_eff_deg, 1),
            f(s.margin1_deg, 1),
            f(s.ratio, 2),
            rollwatch_core::status::time_to_limit_words(s.time_to_limit_s),
        );
    }
    out += &format!("  implement {}", implement_name(s, implements));
    let flags = rollwatch_core::status::flag_words(s.flags).join(", ");
    if !flags.is_empty() {
        out += "  ";
        out += &flags;
    }
    out.trim_end().to_string()
}

/// The implement of a status by name: this configuration's at its index when the
/// status's id says it is the same one, else its index and why no name.
fn implement_name(s: &StabilityStatus, implements: &[String]) -> String {
    let i = usize::from(s.implement);
    let name = if i == 0 {
        Some("none")
    } else {
        implements.get(i - 1).map(String::as_str)
    };
    match name {
        Some(n) if rollwatch_core::status::implement_id(Some(n)) == s.implement_id => n.into(),
        _ => format!("#{i} (not in this configuration)"),
    }
}

/// How `watch` stamps its text lines (`-t`, as candump): absolute, with the date,
/// since the first line, or since the previous one. A believed status is stamped with
/// its publication, anything else when it is printed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stamp {
    Absolute,
    Date,
    Zero,
    Delta,
}

/// `-t a|A|z|d`, candump's letters.
pub fn parse_stamp(s: &str) -> Result<Stamp, String> {
    match s {
        "a" => Ok(Stamp::Absolute),
        "A" => Ok(Stamp::Date),
        "z" => Ok(Stamp::Zero),
        "d" => Ok(Stamp::Delta),
        _ => Err(format!(
            "{s:?}: a (absolute), A (with the date), z (since the first line) or d (since the previous line), as candump's -t"
        )),
    }
}

/// The stamp before each line, and what it needs to remember.
struct Stamper {
    stamp: Stamp,
    first_mono_ns: Option<i64>,
    last_mono_ns: Option<i64>,
}

impl Stamper {
    fn prefix(&mut self, wall_ns: i64, mono_ns: i64) -> String {
        let secs = |ns: i64| {
            format!(
                "{}.{:06}",
                ns.div_euclid(1_000_000_000),
                ns.rem_euclid(1_000_000_000) / 1000
            )
        };
        let since = |from: Option<i64>| (mono_ns - from.unwrap_or(mono_ns)).max(0);
        let text = match self.stamp {
            Stamp::Absolute => secs(wall_ns),
            Stamp::Date => format!(
                "{}.{:06}",
                rollwatch_io::clock::utc_text(wall_ns),
                wall_ns.rem_euclid(1_000_000_000) / 1000
            ),
            Stamp::Zero => {
                let d = since(self.first_mono_ns);
                format!("{:03}.{:06}", d / 1_000_000_000, d % 1_000_000_000 / 1000)
            }
            Stamp::Delta => {
                let d = since(self.last_mono_ns);
                format!("{:03}.{:06}", d / 1_000_000_000, d % 1_000_000_000 / 1000)
            }
        };
        self.first_mono_ns.get_or_insert(mono_ns);
        self.last_mono_ns = Some(mono_ns);
        format!("({text}) ")
    }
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

/// The level at or above which `--once` fails (exit 1): a health check. SETTLING ranks
/// with FAULT — both are blind, neither protects.
pub fn parse_fail_on(s: &str) -> Result<Level, String> {
    match s.to_ascii_lowercase().as_str() {
        "caution" => Ok(Level::Caution),
        "warning" => Ok(Level::Warning),
        "danger" => Ok(Level::Danger),
        "fault" => Ok(Level::Fault),
        _ => Err(format!(
            "{s:?}: expected caution, warning, danger or fault (SETTLING counts as fault)"
        )),
    }
}

/// Whether `level` is at or above `fail_on` (blind levels rank highest).
fn fails(level: Level, fail_on: Level) -> bool {
    let rank = |l: Level| if l.is_blind() { 4 } else { l as u8 };
    rank(level) >= rank(fail_on)
}

/// What `--once` ends with for a status that is not believed: the daemon silent or
/// gone is "no daemon" (69, as with no service at all); anything else, a failure (1).
fn once_error(d: &Distrust) -> ClientError {
    match d {
        Distrust::NoData | Distrust::Stale { .. } => {
            ClientError::NoDaemon(format!("{}: is rollwatchd running?", d.words()))
        }
        _ => ClientError::Failed(format!(
            "rollwatchd's status is not believed: {}",
            d.words()
        )),
    }
}

/// What `watch` prints, and how often.
#[derive(Clone, Copy)]
pub struct WatchOptions {
    pub json: bool,
    /// The current status, then exit: 0 below `fail_on`, 1 at or above it.
    pub once: bool,
    /// With `once`: the level that fails the check (default FAULT).
    pub fail_on: Level,
    /// Every sample, not only changes of level and four a second.
    pub all: bool,
    /// How long to wait for the daemon, s.
    pub wait_s: f64,
    pub stale_ms: u64,
    /// `-t`: a stamp before each text line.
    pub stamp: Option<Stamp>,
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
        fail_on,
        all,
        wait_s,
        stale_ms,
        stamp,
    } = opts;
    let implements: Vec<String> = cfg.implements.iter().map(|i| i.name.clone()).collect();
    let mut stamper = stamp.map(|stamp| Stamper {
        stamp,
        first_mono_ns: None,
        last_mono_ns: None,
    });
    // The stamp of a line (nothing without -t, or with --json: the object has its times).
    let mut stamped = |wall_ns: i64, mono_ns: i64, text: String| match stamper.as_mut() {
        Some(st) if !as_json => st.prefix(wall_ns, mono_ns) + &text,
        _ => text,
    };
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
                Ok(s) => stamped(s.publish_t_ns, s.publish_mono_ns, line(s, &implements)),
                Err(d) if as_json => distrust_json(&d, Some(&s), guard.age_ms(now)),
                Err(d) => stamped(
                    rollwatch_io::clock::wall_ns(),
                    now,
                    distrust_line(&d, service),
                ),
            };
            if writeln!(out, "{text}").and_then(|_| out.flush()).is_err() {
                return Ok(());
            }
            if once {
                return match guard.judge(now) {
                    Ok(s) if fails(s.level(), fail_on) => Err(ClientError::Failed(format!(
                        "rollwatchd's status is {}{}: at or above --fail-on {}",
                        s.level().name(),
                        match rollwatch_core::status::flag_words(s.flags).join(", ") {
                            w if w.is_empty() => String::new(),
                            w => format!(" ({w})"),
                        },
                        fail_on.name().to_ascii_lowercase()
                    ))),
                    Ok(_) => Ok(()),
                    Err(d) => Err(once_error(&d)),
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
                        stamped(
                            rollwatch_io::clock::wall_ns(),
                            now,
                            distrust_line(&d, service),
                        )
                    };
                    if writeln!(out, "{text}").and_then(|_| out.flush()).is_err() {
                        return Ok(());
                    }
                    last_silence_line = Some(Instant::now());
                    if once {
                        return Err(once_error(&d));
                    }
                }
            }
        }
        if once && started.elapsed().as_secs_f64() > wait_s {
            return Err(ClientError::NoDaemon(format!(
                "rollwatchd published nothing on {service} within {wait_s} s: is it running?"
            )));
        }
        let _ = listener.timed_wait(|_| {}, Duration::from_millis(200));
        if node.wait(Duration::ZERO).is_err() || stopped() {
            return Ok(());
        }
    }
}
