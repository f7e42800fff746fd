//! The event recorder's thread: the loop hands every frame it takes and every status it
//! publishes to a wait-free single-producer queue (`rtrb`, fixed at start: a push is a
//! copy and two atomics, no lock, no allocation, no system call); this thread keeps the
//! ring, decides the events and writes their files
//! (`rollwatch_io::event_file::EventRecorder`). The loop never waits for the disk: a full
//! queue drops the record, counted.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use rollwatch_core::pipeline::PipelineState;
use rollwatch_core::recorder::record::{Input, Record};
use rollwatch_io::event_file::{EventMeta, EventRecorder, RecorderSettings};

/// Records the queue holds (256 bytes each, 2 MiB): ~13 s of the default sensor set's
/// frames and statuses, ~1.3 s at a ×10 replay — room for an event's opening (the ring's
/// minute written and fsynced) while the loop goes on. (1024 dropped 403 records at ×10
/// on this machine, tests/it/recorder.rs; 8192 none.)
const QUEUE_RECORDS: usize = 8 * 1024;
/// Pipeline states the second queue holds (one a second of the frames' time; 11 kB
/// each): 8 s of slack live, 0.8 s
/// at a ×10 replay, while the thread opens an event (2 dropped one at ×10 in
/// tests/it/recorder.rs).
const QUEUE_STATES: usize = 8;
/// The time of the states that only touch the queue at start.
const TOUCH_T_NS: i64 = i64::MIN;
/// How often the thread looks at the queue (few wake-ups: it shares the cores with the
/// loop; the queue holds far more than a poll's worth).
const POLL_EVERY: Duration = Duration::from_millis(20);

/// What the loop hands over. Unboxed on purpose: the queue's slots are allocated once;
/// a box per record would allocate on the frame path.
#[allow(clippy::large_enum_variant)]
pub(crate) enum Item {
    Record(Record),
    /// The pipeline's state after the status of this time: the next one in the states'
    /// queue (kept apart: a state is ~100 times a record's size).
    State(i64),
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
    states: rtrb::Producer<PipelineState>,
    pub(crate) shared: Arc<Shared>,
    /// Records dropped because the queue was full (the thread fell behind).
    pub(crate) dropped: u64,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl EventWriter {
    /// Starts the thread (its ring allocated here, at start-up).
    /// `touch`: a state to write the states' queue with at start (its pages the
    /// process's before the first frame; dropped by the thread).
    pub(crate) fn start(
        settings: RecorderSettings,
        meta: EventMeta,
        touch: &PipelineState,
    ) -> std::io::Result<EventWriter> {
        let (queue, mut rx) = rtrb::RingBuffer::<Item>::new(QUEUE_RECORDS);
        let (states, mut states_rx) = rtrb::RingBuffer::<PipelineState>::new(QUEUE_STATES);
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
                            Item::State(t_ns) => {
                                // Pushed before its marker: there.
                                if let Some(s) = states_rx.pop().ok().filter(|_| t_ns != TOUCH_T_NS) {
                                    recorder.handle(&Record::State {
                                        t_ns,
                                        cbor: s.to_cbor(),
                                    });
                                }
                            }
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
            states,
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
        // And the states' queue (the thread drops these).
        let mut touched = 0;
        while touched < QUEUE_STATES && std::time::Instant::now() < end {
            if w.queue.slots() > 0 && w.states.push(touch.clone()).is_ok() {
                let _ = w.queue.push(Item::State(TOUCH_T_NS));
                touched += 1;
            } else {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        // And taken by the thread again before the first status (its first state would
        // find the queue full).
        while w.states.slots() < QUEUE_STATES && std::time::Instant::now() < end {
            std::thread::sleep(Duration::from_millis(1));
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

    /// The pipeline's state after the status of `t_ns`; never waits (dropped, counted,
    /// when either queue is full).
    pub(crate) fn push_state(&mut self, t_ns: i64, s: PipelineState) {
        // Room for the marker first: a state without one would be taken for the next.
        if self.queue.slots() == 0 || self.states.push(s).is_err() {
            self.dropped += 1;
            return;
        }
        let _ = self.queue.push(Item::State(t_ns));
    }

    /// What the pipeline was told that is not a frame.
    pub(crate) fn input(&mut self, t_ns: i64, input: Input) {
        self.push(Record::Input { t_ns, input });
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
