//! A relaying client's reading of the daemon: the connection (`reader`), the guard's
//! checks (`guard`) and what a client that forwards statuses elsewhere (the fleet's
//! bridge, the web server) must add, in one place so they judge alike:
//!
//! - every sample received is judged, but a sample a newer one followed is judged at
//!   its own publication instant: it was fresh when it was superseded, so a client
//!   that was held up drains its backlog without calling it stale;
//! - a gap that is only samples this client missed (its subscriber's buffer overflowed
//!   while it was held up) is passed over, counted, unless it lasts
//!   [`GAPS_PASSED_OVER`] samples in a row — then it is the daemon's stream that is
//!   wrong, and it is said;
//! - when nothing arrives, the newest is judged now (stale, or no data): silence is
//!   reported, never hidden;
//! - a restarted daemon is found again (its services opened once ours went quiet).
//!
//! The clock is passed in (`clock`: CLOCK_MONOTONIC in ns), so this crate reads none.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use crate::daemon_settings::DaemonSettings;
use crate::guard::{Distrust, Guard};
use crate::reader::Connection;
use crate::status::StabilityStatus;

/// Samples in a row a gap may be passed over before it counts as the daemon's FAULT.
pub const GAPS_PASSED_OVER: u32 = 16;

/// What the guard made of the stream at one instant.
#[derive(Debug, Clone, Copy)]
pub enum Verdict {
    /// This status may be believed.
    Believed(StabilityStatus),
    /// Nothing may be: why, and the newest status received (for its last values).
    NotBelieved {
        why: Distrust,
        last: Option<StabilityStatus>,
    },
}

/// A verdict and the monotonic instant it holds for.
#[derive(Debug, Clone, Copy)]
pub struct Judged {
    pub now_mono_ns: i64,
    pub verdict: Verdict,
}

/// The daemon's status stream as a relaying client reads it.
pub struct DaemonFeed {
    node: Node<ipc::Service>,
    daemon: DaemonSettings,
    stale_ms: u64,
    clock: fn() -> i64,
    conn: Option<Connection>,
    guard: Guard,
    last_try: Option<Instant>,
    gaps_in_a_row: u32,
    envelope: Option<Vec<u8>>,
    envelope_new: bool,
    /// Daemon samples this client missed (gaps passed over).
    pub samples_missed: u64,
    batch: Vec<(u128, StabilityStatus)>,
}

impl DaemonFeed {
    /// A feed of the daemon `daemon` names, read through `node`.
    pub fn new(
        node: Node<ipc::Service>,
        daemon: &DaemonSettings,
        stale_ms: u64,
        clock: fn() -> i64,
    ) -> DaemonFeed {
        DaemonFeed {
            node,
            daemon: daemon.clone(),
            stale_ms,
            clock,
            conn: None,
            guard: Guard::with_stale_ms(stale_ms).requiring_identity(),
            last_try: None,
            gaps_in_a_row: 0,
            envelope: None,
            envelope_new: false,
            samples_missed: 0,
            batch: Vec::with_capacity(64),
        }
    }

    /// Waits up to `wait` for statuses and appends to `out` a verdict for each one
    /// received (gaps passed over excepted), or one verdict for now when none came.
    /// `false` once the node is gone (a signal, or iceoryx2 torn down): stop then.
    pub fn poll(&mut self, wait: Duration, out: &mut Vec<Judged>) -> bool {
        let due = self
            .last_try
            .is_none_or(|t| t.elapsed() >= Duration::from_millis(500));
        if self.conn.is_none() && due {
            self.last_try = Some(Instant::now());
            self.conn = crate::reader::connect(&self.node, &self.daemon);
            if let Some(c) = &self.conn {
                // A new connection may be a new daemon: its envelope, not the last one's.
                self.envelope = None;
                self.guard = Guard::with_stale_ms(self.stale_ms).requiring_identity();
                self.guard
                    .connected(c.service.static_config().max_publishers());
            }
        }
        self.batch.clear();
        let mut lost = false;
        if let Some(c) = self.conn.as_mut() {
            c.open_envelope_if_missing(&self.node, &self.daemon);
        }
        if let Some(c) = &self.conn {
            let _ = c.listener.timed_wait(|_| {}, wait);
            loop {
                match c.status.receive() {
                    Ok(Some(s)) => self.batch.push((s.header().publisher_id().value(), **s)),
                    Ok(None) => break,
                    Err(_) => {
                        lost = true;
                        break;
                    }
                }
            }
            let n = self.batch.len();
            for (i, (from, s)) in self.batch.iter().enumerate() {
                if !self.guard.knows_publisher(*from, s.daemon_pid) {
                    self.guard
                        .publisher_is(*from, crate::services::status_publisher(&c.service, *from));
                }
                self.guard.receive(*from, s);
                let now = if i + 1 < n {
                    s.publish_mono_ns
                } else {
                    (self.clock)()
                };
                if gap_only(&self.guard, now, &mut self.gaps_in_a_row) {
                    self.samples_missed += 1;
                    continue;
                }
                out.push(self.judged(now));
            }
            if let Some(env) = &c.envelope {
                while let Ok(Some(blob)) = env.receive() {
                    self.envelope = Some(blob.payload().to_vec());
                    self.envelope_new = true;
                }
            }
        } else {
            std::thread::sleep(wait);
        }
        let now = (self.clock)();
        let received = !self.batch.is_empty();
        if !received && !gap_only(&self.guard, now, &mut self.gaps_in_a_row) {
            out.push(self.judged(now));
        }
        let retry_due = self
            .last_try
            .is_none_or(|t| t.elapsed() >= Duration::from_secs(1));
        if lost || (self.conn.is_some() && self.guard.judge(now).is_err() && !received && retry_due)
        {
            self.conn = None;
        }
        self.node.wait(Duration::ZERO).is_ok()
    }

    fn judged(&self, now_mono_ns: i64) -> Judged {
        let verdict = match self.guard.judge(now_mono_ns) {
            Ok(s) => Verdict::Believed(*s),
            Err(why) => Verdict::NotBelieved {
                why,
                last: self.guard.newest().copied(),
            },
        };
        Judged {
            now_mono_ns,
            verdict,
        }
    }

    /// The newest drawn envelope the daemon published (its CBOR), if any.
    pub fn envelope(&self) -> Option<&[u8]> {
        self.envelope.as_deref()
    }

    /// The envelope if a new one came since the last call.
    pub fn new_envelope(&mut self) -> Option<&[u8]> {
        if std::mem::take(&mut self.envelope_new) {
            self.envelope.as_deref()
        } else {
            None
        }
    }

    /// The guard (its counters).
    pub fn guard(&self) -> &Guard {
        &self.guard
    }
}

/// Whether the judgement now is only a gap in the sequence — samples this client missed
/// (the daemon publishes a status per frame; a subscriber's buffer is 16): passed over
/// rather than reported as a FAULT, unless it lasts.
fn gap_only(guard: &Guard, now_mono_ns: i64, in_a_row: &mut u32) -> bool {
    if matches!(guard.judge(now_mono_ns), Err(Distrust::Gap { .. })) {
        *in_a_row += 1;
        *in_a_row <= GAPS_PASSED_OVER
    } else {
        *in_a_row = 0;
        false
    }
}
