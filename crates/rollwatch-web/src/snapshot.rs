//! What the reader threads hand to the HTTP side through `watch` channels: the newest
//! message of each kind, numbered, so a stream knows what it has not sent (a slow page
//! skips to the newest: a page shows the present, not a queue of the past).

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use tokio::sync::watch;

/// What the stream's clients are sent: the newest message of each kind, numbered so a
/// client knows what it has not seen (a slow client skips to the newest: a page shows
/// the present, not a queue of the past).
#[derive(Debug, Clone, Default)]
pub struct CabSnapshot {
    pub status: Option<Arc<str>>,
    pub status_seq: u64,
    pub envelope: Option<Arc<str>>,
    pub envelope_seq: u64,
}

/// The office snapshot for the HTTP side.
#[derive(Debug, Clone, Default)]
pub struct OfficeSnapshot {
    pub json: Option<Arc<str>>,
    pub seq: u64,
}

/// Each tractor's cab stream, by name (a page of a tractor not heard yet is told so).
pub type TractorStreams = Arc<Mutex<BTreeMap<String, watch::Receiver<CabSnapshot>>>>;
