//! The thread that reads the local daemon (`rollwatch_ipc::feed`: the client's trust
//! rules) and hands the cab stream's newest messages to the HTTP side through a
//! `watch` channel: the web side never touches iceoryx2, and a slow page never slows
//! the reading.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use rollwatch_core::envelope::Envelope;
use rollwatch_ipc::feed::{DaemonFeed, Judged};
use tokio::sync::watch;

use crate::cab_stream::CabStream;
use crate::snapshot::CabSnapshot;

/// How long one poll waits for the daemon.
const POLL: Duration = Duration::from_millis(50);

/// What the reader counted (logged at the end).
#[derive(Debug, Default, Clone, Copy)]
pub struct ReaderCounters {
    /// Messages replaced by a newer one of the same poll before a page could read them.
    pub superseded: u64,
    /// Verdicts not sent within the 50 ms interval (the newest one is).
    pub coalesced: u64,
    pub samples_missed: u64,
    pub bad_envelopes: u64,
}

/// Reads until `stop` (or the node is gone); returns what it counted.
pub fn run(
    mut feed: DaemonFeed,
    implement_names: Vec<String>,
    tx: watch::Sender<CabSnapshot>,
    stop: Arc<AtomicBool>,
) -> ReaderCounters {
    let mut cab = CabStream::new(implement_names.clone());
    let mut judged: Vec<Judged> = Vec::with_capacity(64);
    let mut c = ReaderCounters::default();
    while !stop.load(Ordering::Relaxed) {
        judged.clear();
        let alive = feed.poll(POLL, &mut judged);
        let mut newest: Option<String> = None;
        for j in &judged {
            if let Some(m) = cab.on_verdict(j) {
                if newest.replace(m).is_some() {
                    c.superseded += 1;
                }
            }
        }
        if let Some(blob) = feed.new_envelope() {
            match Envelope::from_cbor(blob) {
                Ok(e) => {
                    let json: Arc<str> = crate::envelope_json::envelope_json(&e, &implement_names)
                        .to_string()
                        .into();
                    tx.send_modify(|s| {
                        s.envelope = Some(json);
                        s.envelope_seq += 1;
                    });
                }
                Err(e) => {
                    c.bad_envelopes += 1;
                    tracing::warn!("an envelope from the daemon that does not decode: {e}");
                }
            }
        }
        if let Some(m) = newest {
            tx.send_modify(|s| {
                s.status = Some(m.into());
                s.status_seq += 1;
            });
        }
        if !alive {
            break;
        }
    }
    c.coalesced = cab.coalesced;
    c.samples_missed = feed.samples_missed;
    c
}
