//! `rollwatch fleet`, the office's adapter around [`FleetView`]: subscribes to every
//! tractor's status, journal and liveliness, asks the journals for what it missed,
//! and shows it — full screen, or JSON lines for scripts — and runs `--on-alarm` with
//! each alarm as JSON on its standard input.

use std::io::Write;
use std::time::{Duration, Instant};

use zenoh::Wait;
use zenoh::sample::SampleKind;

use rollwatch_io::clock::{monotonic_ns, wall_ns};

use crate::keys::{self, TractorKeys};
use crate::link::{self, LinkError, TlsFiles};
use crate::office::{FleetView, Notice};
use crate::wire::{self, JournalEntry, JournalReply, TractorStatus};

/// What the office shows, and how.
#[derive(Debug, Clone)]
pub struct OfficeOptions {
    pub fleet: String,
    pub mode: rollwatch_core::daemon_settings::FleetMode,
    pub endpoints: Vec<String>,
    pub tls: TlsFiles,
    /// JSON lines on standard output instead of the screen.
    pub json: bool,
    /// A shell command run for every alarm, the alarm as JSON on its standard input.
    pub on_alarm: Option<String>,
    /// Stop after this long (tests, scripts); `None`: until q / a signal.
    pub for_s: Option<f64>,
}

type Sub<T> = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<T>>;

/// The office's subscriptions.
pub struct Inputs {
    status: Sub<zenoh::sample::Sample>,
    journal: Sub<zenoh::sample::Sample>,
    alive: Sub<zenoh::sample::Sample>,
}

/// The office's Zenoh session (named here so a screen needs no zenoh of its own).
pub type Session = zenoh::Session;

/// A way to show the office other than JSON lines (`rollwatch fleet`'s terminal).
pub type Screen = fn(&OfficeOptions, &Session, &Inputs) -> Result<(), LinkError>;

/// Runs the office until the user quits, `for_s` passes, or SIGINT/SIGTERM: JSON lines
/// with `opts.json`, else `screen`.
pub fn run(opts: &OfficeOptions, screen: Screen) -> Result<(), LinkError> {
    rollwatch_io::stop_signal::install_signal_handlers();
    let started = Instant::now();
    let Some((session, inputs)) = connect(opts, || opts.running(started))? else {
        return Ok(());
    };
    let result = if opts.json {
        run_json(opts, &session, &inputs)
    } else {
        screen(opts, &session, &inputs)
    };
    let _ = session.close().wait();
    result
}

/// Opens the office's session and its subscriptions, waiting for a router not up yet
/// while `running()` (`Ok(None)`: stopped first). A configuration Zenoh refuses is
/// said at once. Used by `rollwatch fleet` and by `rollwatch-web --fleet`.
pub fn connect(
    opts: &OfficeOptions,
    running: impl Fn() -> bool,
) -> Result<Option<(zenoh::Session, Inputs)>, LinkError> {
    let cfg = link::connecting(opts.mode, &opts.endpoints, &opts.tls);
    opts.tls.check()?;
    if !opts.endpoints.iter().all(|e| e.starts_with("tls/")) || opts.tls.cert.is_none() {
        eprintln!(
            "warning: no mutual TLS to the router: whoever reaches it can publish as any \
             tractor, and this office cannot tell (docs/fleet.md, Security)"
        );
    }
    link::check(&cfg)?;
    let started = Instant::now();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let opened = link::open_in_background(cfg, Duration::from_millis(500), stop.clone());
    let mut said = false;
    let session = loop {
        match opened.recv_timeout(Duration::from_millis(100)) {
            Ok(s) => break s,
            Err(_) if !running() => {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
                return Ok(None);
            }
            Err(_) if !said && started.elapsed() >= Duration::from_secs(1) => {
                eprintln!(
                    "waiting for the fleet's router ({}) …",
                    opts.endpoints.join(", ")
                );
                said = true;
            }
            Err(_) => {}
        }
    };
    let e = |what: &str, err: zenoh::Error| LinkError(format!("{what}: {err}"));
    let inputs = Inputs {
        status: session
            .declare_subscriber(keys::every(&opts.fleet, "status"))
            .wait()
            .map_err(|x| e("status subscriber", x))?,
        journal: session
            .declare_subscriber(keys::every(&opts.fleet, "journal"))
            .wait()
            .map_err(|x| e("journal subscriber", x))?,
        alive: session
            .liveliness()
            .declare_subscriber(keys::every(&opts.fleet, "alive"))
            .history(true)
            .wait()
            .map_err(|x| e("liveliness subscriber", x))?,
    };
    Ok(Some((session, inputs)))
}

/// The office's state and its pending journal queries: [`FleetView`] fed from the
/// subscriptions by [`Office::turn`].
pub struct Office {
    pub view: FleetView,
    fleet: String,
    asks: Vec<(
        String,
        Instant,
        zenoh::handlers::FifoChannelHandler<zenoh::query::Reply>,
    )>,
    online: std::collections::BTreeMap<String, bool>,
}

/// What happened in one turn, for the JSON lines and the alarm command.
pub enum Out {
    Status(String, TractorStatus),
    Notice(Notice),
    Link(String, bool),
}

impl OfficeOptions {
    /// Until a signal, or `--for` has passed since `started`.
    pub fn running(&self, started: Instant) -> bool {
        !rollwatch_io::stop_signal::stop_requested()
            && self
                .for_s
                .is_none_or(|s| started.elapsed().as_secs_f64() < s)
    }
}

impl Office {
    pub fn new(fleet: &str) -> Office {
        Office {
            view: FleetView::default(),
            fleet: fleet.to_string(),
            asks: Vec::new(),
            online: Default::default(),
        }
    }

    /// Takes everything that arrived; what to report.
    pub fn turn(&mut self, session: &zenoh::Session, inputs: &Inputs) -> Vec<Out> {
        let now = monotonic_ns();
        let mut notices = Vec::new();
        let mut out = Vec::new();
        while let Ok(Some(s)) = inputs.alive.try_recv() {
            if let Some(t) = keys::tractor_of(&self.fleet, s.key_expr().as_str()) {
                let alive = s.kind() == SampleKind::Put;
                notices.extend(self.view.on_alive(t, alive, wall_ns() / 1_000_000));
            }
        }
        while let Ok(Some(s)) = inputs.journal.try_recv() {
            let Some(t) = keys::tractor_of(&self.fleet, s.key_expr().as_str()) else {
                continue;
            };
            match wire::decode::<JournalEntry>(&s.payload().to_bytes()) {
                Ok(e) => notices.extend(self.view.on_entry(t, e, now)),
                Err(err) => tracing::warn!(tractor = t, "journal entry not taken: {err}"),
            }
        }
        while let Ok(Some(s)) = inputs.status.try_recv() {
            let Some(t) = keys::tractor_of(&self.fleet, s.key_expr().as_str()) else {
                continue;
            };
            match wire::decode::<TractorStatus>(&s.payload().to_bytes()) {
                Ok(st) => {
                    out.push(Out::Status(t.to_string(), st.clone()));
                    notices.extend(self.view.on_status(t, st, now));
                }
                Err(err) => tracing::warn!(tractor = t, "status not taken: {err}"),
            }
        }
        // Replies to earlier questions.
        let mut still = Vec::new();
        for (t, asked, rx) in std::mem::take(&mut self.asks) {
            let mut done = false;
            loop {
                match rx.try_recv() {
                    Ok(Some(r)) => {
                        if let Ok(sample) = r.result()
                            && let Ok(reply) =
                                wire::decode::<JournalReply>(&sample.payload().to_bytes())
                        {
                            notices.extend(self.view.on_reply(&t, reply, now));
                        }
                    }
                    Ok(None) => break,
                    Err(_) => {
                        done = true;
                        break;
                    }
                }
            }
            if !done && asked.elapsed() < Duration::from_secs(5) {
                still.push((t, asked, rx));
            }
        }
        self.asks = still;
        for n in notices {
            if let Notice::Ask { tractor, since } = &n {
                let key = format!(
                    "{}?since={since}",
                    TractorKeys::new(&self.fleet, tractor).journal()
                );
                if let Ok(rx) = session.get(key).timeout(Duration::from_secs(3)).wait() {
                    self.asks.push((tractor.clone(), Instant::now(), rx));
                }
                continue;
            }
            out.push(Out::Notice(n));
        }
        for (name, t) in &self.view.tractors {
            let online = t.online(now);
            // A change, or a tractor first seen online (one first seen offline is
            // only a token that arrived before its first status).
            let before = self.online.insert(name.clone(), online);
            if before.map_or(online, |b| b != online) {
                out.push(Out::Link(name.clone(), online));
            }
        }
        out
    }
}

/// A journal entry as `--json` prints it (and the office's web page shows it).
pub fn incident_json(i: &crate::office::Incident) -> serde_json::Value {
    let mut v = serde_json::to_value(&i.entry).unwrap_or_default();
    v["type"] = "incident".into();
    v["tractor"] = i.tractor.as_str().into();
    v["words"] = crate::office_words::happening_words(&i.entry.what).into();
    v
}

/// An alarm as `--json` prints it and `--on-alarm` reads it.
pub fn alarm_json(a: &crate::office::Alarm) -> serde_json::Value {
    let mut v = serde_json::to_value(a).unwrap_or_default();
    v["type"] = "alarm".into();
    v
}

/// Runs `cmd` with the alarm as JSON on its standard input (not waited for).
pub fn run_alarm_command(cmd: &str, a: &crate::office::Alarm) {
    let child = std::process::Command::new("sh")
        .args(["-c", cmd])
        .stdin(std::process::Stdio::piped())
        .spawn();
    match child {
        Ok(mut c) => {
            if let Some(mut stdin) = c.stdin.take() {
                let _ = writeln!(stdin, "{}", alarm_json(a));
            }
            // Reaped on a thread of its own: a slow gateway holds nothing back.
            std::thread::spawn(move || c.wait());
        }
        Err(e) => tracing::error!("--on-alarm {cmd:?}: {e}"),
    }
}

fn json_line(o: &Out) -> serde_json::Value {
    match o {
        Out::Status(t, s) => {
            let mut v = serde_json::to_value(s).unwrap_or_default();
            v["type"] = "status".into();
            v["tractor"] = t.as_str().into();
            v
        }
        Out::Link(t, online) => serde_json::json!({
            "type": if *online { "online" } else { "offline" },
            "tractor": t,
        }),
        Out::Notice(Notice::Alarm(a)) => alarm_json(a),
        Out::Notice(Notice::Incident(i)) => incident_json(i),
        Out::Notice(Notice::Lost { tractor, count }) => serde_json::json!({
            "type": "lost", "tractor": tractor, "count": count,
            "words": format!("{count} journal entries of {tractor} were no longer held by its bridge"),
        }),
        Out::Notice(Notice::Ask { .. }) => serde_json::Value::Null,
    }
}

fn run_json(
    opts: &OfficeOptions,
    session: &zenoh::Session,
    inputs: &Inputs,
) -> Result<(), LinkError> {
    let mut office = Office::new(&opts.fleet);
    let started = Instant::now();
    let out = std::io::stdout();
    while opts.running(started) {
        for o in office.turn(session, inputs) {
            if let (Out::Notice(Notice::Alarm(a)), Some(cmd)) = (&o, &opts.on_alarm) {
                run_alarm_command(cmd, a);
            }
            let mut out = out.lock();
            if writeln!(out, "{}", json_line(&o))
                .and_then(|_| out.flush())
                .is_err()
            {
                return Ok(());
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}
