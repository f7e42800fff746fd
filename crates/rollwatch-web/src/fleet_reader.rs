//! The thread that reads the fleet (`rollwatch-web --fleet`): the office's own link
//! (`rollwatch_fleet::office_run::Office`, the same code as `rollwatch fleet`) turned
//! every [`TURN`], the office snapshot and every tractor's cab message handed to the
//! HTTP side through `watch` channels, and each tractor's current envelope asked from
//! its bridge (`envelope`) when it is first heard and when its implement changes.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rollwatch_core::envelope::Envelope;
use rollwatch_fleet::keys::TractorKeys;
use rollwatch_fleet::office_run::{Inputs, Office, Out};
use rollwatch_io::clock::monotonic_ns;
use tokio::sync::watch;
use zenoh::Wait;

use crate::snapshot::{CabSnapshot, OfficeSnapshot, TractorStreams};

/// How often the office takes what arrived.
const TURN: Duration = Duration::from_millis(20);
/// Every tractor's cab message at least this often (the cab page's silence detector
/// hears a live office server ten times a second).
const CAB_EVERY: Duration = Duration::from_millis(100);
/// The office snapshot at least this often, and at once on an incident, an alarm or a
/// tractor going offline or online.
const OFFICE_EVERY: Duration = Duration::from_millis(250);
/// An envelope not had (or not for the tractor's implement) is asked again this often.
const ENVELOPE_AGAIN: Duration = Duration::from_secs(2);

/// One tractor's cab side.
struct Cab {
    tx: watch::Sender<CabSnapshot>,
    /// The implement the envelope shown is for (`Some(None)`: the bare tractor).
    envelope_for: Option<Option<String>>,
    asked: Option<(
        Instant,
        zenoh::handlers::FifoChannelHandler<zenoh::query::Reply>,
    )>,
    asked_at: Option<Instant>,
}

/// What the reader counted (logged at the end).
#[derive(Debug, Default, Clone, Copy)]
pub struct FleetCounters {
    pub statuses: u64,
    pub envelopes: u64,
    pub bad_envelopes: u64,
}

/// What the reader needs.
pub struct FleetReader {
    pub session: zenoh::Session,
    pub inputs: Inputs,
    pub fleet: String,
    /// A tractor's status older than this is not believed (ms).
    pub stale_ms: u64,
    /// This run of the server (alarms are numbered in it).
    pub run: u64,
}

impl FleetReader {
    /// Reads until `stop`; returns what it counted.
    pub fn run(
        self,
        office_tx: watch::Sender<OfficeSnapshot>,
        streams: TractorStreams,
        stop: Arc<AtomicBool>,
    ) -> FleetCounters {
        let mut office = Office::new(&self.fleet);
        let mut cabs: BTreeMap<String, Cab> = BTreeMap::new();
        let mut c = FleetCounters::default();
        // Both due at the first turn.
        let mut cab_sent: Option<Instant> = None;
        let mut office_sent: Option<Instant> = None;
        while !stop.load(Ordering::Relaxed) {
            let outs = office.turn(&self.session, &self.inputs);
            let now_ns = monotonic_ns();
            let mut news = false;
            let mut statuses = false;
            for o in &outs {
                match o {
                    Out::Status(..) => {
                        statuses = true;
                        c.statuses += 1;
                    }
                    Out::Notice(_) | Out::Link(..) => news = true,
                }
            }
            for (name, t) in &office.view.tractors {
                let cab = cabs.entry(name.clone()).or_insert_with(|| {
                    let (tx, rx) = watch::channel(CabSnapshot::default());
                    if let Ok(mut m) = streams.lock() {
                        m.insert(name.clone(), rx);
                    }
                    Cab {
                        tx,
                        envelope_for: None,
                        asked: None,
                        asked_at: None,
                    }
                });
                if let Some(s) = &t.status {
                    self.envelope(name, cab, s.implement.clone(), &mut c);
                }
            }
            if statuses || cab_sent.is_none_or(|t| t.elapsed() >= CAB_EVERY) {
                cab_sent = Some(Instant::now());
                for (name, t) in &office.view.tractors {
                    if let Some(cab) = cabs.get(name) {
                        let m: Arc<str> =
                            crate::office_json::tractor_cab_json(t, now_ns, self.stale_ms)
                                .to_string()
                                .into();
                        cab.tx.send_modify(|s| {
                            s.status = Some(m);
                            s.status_seq += 1;
                        });
                    }
                }
            }
            if news || office_sent.is_none_or(|t| t.elapsed() >= OFFICE_EVERY) {
                office_sent = Some(Instant::now());
                let v = crate::office_json::office_json(
                    &office.view,
                    &self.fleet,
                    self.run,
                    now_ns,
                    self.stale_ms,
                );
                let json: Arc<str> = v.to_string().into();
                office_tx.send_modify(|s| {
                    s.json = Some(json);
                    s.seq += 1;
                });
            }
            std::thread::sleep(TURN);
        }
        c
    }

    /// Asks `name`'s bridge for its envelope when the one shown is not for
    /// `implement` (at most every [`ENVELOPE_AGAIN`]), and takes the answer when it
    /// came: what it is for is read from the envelope itself.
    fn envelope(
        &self,
        name: &str,
        cab: &mut Cab,
        implement: Option<String>,
        c: &mut FleetCounters,
    ) {
        if let Some((at, rx)) = cab.asked.take() {
            match rx.try_recv() {
                Ok(Some(reply)) => match reply.result() {
                    Ok(sample) => match Envelope::from_cbor(&sample.payload().to_bytes()) {
                        Ok(e) => {
                            let json: Arc<str> = crate::envelope_json::envelope_json(&e, &[])
                                .to_string()
                                .into();
                            cab.tx.send_modify(|s| {
                                s.envelope = Some(json);
                                s.envelope_seq += 1;
                            });
                            cab.envelope_for = Some(e.meta.implement.clone());
                            c.envelopes += 1;
                        }
                        Err(e) => {
                            c.bad_envelopes += 1;
                            tracing::warn!(tractor = name, "an envelope that does not decode: {e}");
                        }
                    },
                    Err(e) => tracing::debug!(tractor = name, "no envelope: {e:?}"),
                },
                Ok(None) if at.elapsed() < Duration::from_secs(3) => {
                    cab.asked = Some((at, rx));
                }
                // Not answered in time, or answered with nothing: asked again later.
                _ => {}
            }
            return;
        }
        if cab.envelope_for.as_ref() == Some(&implement)
            || cab.asked_at.is_some_and(|a| a.elapsed() < ENVELOPE_AGAIN)
        {
            return;
        }
        let key = TractorKeys::new(&self.fleet, name).envelope();
        if let Ok(rx) = self.session.get(key).timeout(Duration::from_secs(3)).wait() {
            cab.asked = Some((Instant::now(), rx));
        }
        cab.asked_at = Some(Instant::now());
    }
}
