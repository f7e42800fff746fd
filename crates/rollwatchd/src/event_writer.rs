//! The event recorder's thread: the loop hands every frame it takes and every status it
//! publishes to a wait-free single-producer queue (`rtrb`, fixed at start: a push is a
//! copy and two atomics, no lock, no allocation, no system call); this thread keeps the
//! ring, decides the events and writes their files
//! (`rollwatch_io::event_file::EventRecorder`). The loop never waits for the disk: a full
//! queue drops the record, counted.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use rollwatch_core::recorder::record::Record;
use rollwatch_io::event_file::{EventMeta, EventRecorder, RecorderSettings};

/// Records the queue holds (256 bytes each, 2 MiB): ~13 s of the default sensor set's
/// frames and statuses, ~1.3 s at a ×10 replay — room for an event's opening (the ring's
/// minute written and fsynced) while the loop goes on. (1024 dropped 403 records at ×10
/// on this machine, tests/it/recorder.rs; 8192 none.)
const QUEUE_RECORDS: usize = 8 * 1024;
/// How often the thread looks at the queue (few wake-ups: it shares the cores with the
/// loop; the queue holds far more than a poll's worth).
const POLL_EVERY: Duration = Duration::from_millis(20);

/// What the loop hands over. Unboxed on purpose: the queue's slots are allocated once;
/// a box per record would allocate on the frame path.
#[allow(clippy::large_enum_variant)]
pub(crate) enum Item {
    Record(Record),
    /// A replayed log starts again: the open event ends (no event spans the wrap).
    Restart,
}

/// What the thread reports (read by `rollwatch status`).
#[derive(Debug, Default)]
pub(crate) struct Shared {
    pub(crate) events_written: AtomicU64,
    pub(crate) write_errors: AtomicU64,
    pub(crate) events_lost: AtomicU64,
    pub(crate) events_deleted: AtomicU64,
    pub(crate) pre_window_short: AtomicU64,
    pub(crate) ring_bytes: AtomicU64,
    pub(crate) over_budget: AtomicBool,
    pub(crate) stop: AtomicBool,
}

/// The loop's end of it.
pub(crate) struct EventWriter {
    queue: rtrb::Producer<Item>,
    pub(crate) shared: Arc<Shared>,
    /// Records dropped because the queue was full (the thread fell behind).
    pub(crate) dropped: u64,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl EventWriter {
    /// Starts the thread (its ring allocated here, at start-up).
    pub(crate) fn start(
        settings: RecorderSettings,
        meta: EventMeta,
    ) -> std::io::Result<EventWriter> {
        let (queue, mut rx) = rtrb::RingBuffer::<Item>::new(QUEUE_RECORDS);
        let shared = Arc::new(Shared::default());
        let mut recorder = EventRecorder::new(settings, meta);
        shared
            .ring_bytes
            .store(recorder.ring_bytes() as u64, Ordering::Relaxed);
        let sh = shared.clone();
        let thread = std::thread::Builder::new()
            .name("event-writer".into())
            .spawn(move || {
                let mut last_errors = 0;
                loop {
                    let stopping = sh.stop.load(Ordering::Acquire);
                    while let Ok(item) = rx.pop() {
                        match item {
                            Item::Record(r) => recorder.handle(&r),
                            Item::Restart => recorder.finish(),
                        }
                    }
                    if stopping {
                        recorder.finish();
                    }
                    let c = &recorder.counters;
                    sh.events_written.store(c.events_written, Ordering::Relaxed);
                    sh.write_errors.store(c.write_errors, Ordering::Relaxed);
                    sh.events_lost.store(c.events_lost, Ordering::Relaxed);
                    sh.events_deleted.store(c.events_deleted, Ordering::Relaxed);
                    sh.pre_window_short
                        .store(c.pre_window_short, Ordering::Relaxed);
                    sh.over_budget.store(c.over_budget, Ordering::Relaxed);
                    if c.write_errors > last_errors {
                        last_errors = c.write_errors;
                        tracing::warn!(
                            errors = c.write_errors,
                            error = c.last_error.as_deref().unwrap_or(""),
                            "event recorder: a write failed (the event is kept up to its last whole record)"
                        );
                    }
                    if stopping {
                        return;
                    }
                    std::thread::sleep(POLL_EVERY);
                }
            })?;
        let mut w = EventWriter {
            queue,
            shared,
            dropped: 0,
            thread: Some(thread),
        };
        // Every slot of the queue written once now, so its pages are the process's
        // before the first frame (a first touch on the frame path is a page fault).
        let mut touched = 0;
        let end = std::time::Instant::now() + Duration::from_secs(5);
        while touched < QUEUE_RECORDS && std::time::Instant::now() < end {
            if w.queue.push(Item::Restart).is_ok() {
                touched += 1;
            } else {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        Ok(w)
    }

    /// Hands a record over; never waits.
    #[inline]
    pub(crate) fn push(&mut self, r: Record) {
        if self.queue.push(Item::Record(r)).is_err() {
            self.dropped += 1;
        }
    }

    /// The log starts again.
    pub(crate) fn restart(&mut self) {
        if self.queue.push(Item::Restart).is_err() {
            self.dropped += 1;
        }
    }

    /// Ends the open event and waits for the thread.
    pub(crate) fn stop(mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
