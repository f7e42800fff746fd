//! No heap allocation on the per-frame path after start-up: frame → input stage →
//! estimator → monitor, counted by a global allocator armed on this thread only.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

use rollwatch_core::can::input::SensorInput;
use rollwatch_core::envelope::{Envelope, EnvelopeRequest};
use rollwatch_core::estimator::{Estimator, EstimatorConfig};
use rollwatch_core::monitor::{Monitor, MonitorConfig};
use rollwatch_io::can::candump::parse_frame;

#[test]
fn per_frame_path_allocates_nothing() {
    let cfg = rollwatch_io::config::load(std::path::Path::new("config/rollwatch.toml")).unwrap();
    let env = Envelope::generate(
        &cfg,
        &EnvelopeRequest {
            step_deg: 1.0,
            ..EnvelopeRequest::default()
        },
    )
    .unwrap();
    let mut input = SensorInput::new(&cfg.sensors);
    let mut est = Estimator::new(EstimatorConfig::default(), &cfg.sensors);
    let mut mon = Monitor::new(MonitorConfig::default(), vec![env.into()], 0);
    let frames: Vec<_> = [
        "0CF029E2#00807D00807D0005", // SSI2
        "0CF02AE2#007D007D407D0005", // ARI
        "0CF02DE2#107D007DD5800005", // ACCS
        "18FE49F0#D007000000000001", // GBSD 2 m/s
        "09F1121C#FF725AFF7FFF7FFD", // heading
        "0CF02980#00007D00007D0005", // spoofed SSI2
        "0CF00400#F0FF000000FFFFFF", // unrelated
    ]
    .iter()
    .map(|s| parse_frame(s.as_bytes(), 0).unwrap())
    .collect();
    let mut run = |n: usize, t0: i64| {
        for i in 0..n {
            let mut f = frames[i % frames.len()];
            let t = t0 + i as i64 * 2_000_000;
            f.t_ns = t;
            for m in input.handle_frame(&f) {
                est.handle_measurement(&m);
            }
            let e = est.estimate(t);
            std::hint::black_box(mon.handle_estimate(&e, t));
        }
    };
    run(1000, 0); // warm up (start-up work may allocate)
    ARMED.with(|a| a.set(true));
    run(20_000, 2_000_000_000);
    ARMED.with(|a| a.set(false));
    let n = COUNT.with(|c| c.get());
    assert_eq!(n, 0, "{n} allocations on the per-frame path");
    // The harness itself counts: one deliberate allocation is seen.
    ARMED.with(|a| a.set(true));
    std::hint::black_box(Vec::<u8>::with_capacity(16));
    ARMED.with(|a| a.set(false));
    assert_eq!(
        COUNT.with(|c| c.get()),
        1,
        "the counting allocator missed an allocation"
    );
}

/// The same with the whole core (frame → status) and a stateful implement whose hitch
/// and tank fill arrive among the frames: the family's lookup, the state flags and the
/// safe-heading ring at the live state allocate nothing either.
#[test]
fn per_frame_path_with_a_stateful_implement_allocates_nothing() {
    let cfg = rollwatch_io::config::load(std::path::Path::new(
        "config/examples/mounted-sprayer-tractor.toml",
    ))
    .unwrap();
    let mut p = rollwatch_io::replay::pipeline_for(&cfg, Some("mounted-sprayer")).unwrap();
    let frames: Vec<_> = [
        "0CF029E2#00807D00807D0005", // SSI2
        "0CF02AE2#007D007D407D0005", // ARI
        "0CF02DE2#107D007DD5800005", // ACCS
        "18FE49F0#D007000000000001", // GBSD 2 m/s
        "0CFE45F0#7D3FFFFFFFFFFFFF", // RHS 50 %
        "18FF0180#C8FFFFFFFFFFFFFF", // tank 80 %
        "0CF029E2#00807D00807D0005", // SSI2
        "0CFE45F0#FF3FFFFFFFFFFFFF", // RHS not available
        "09F1121C#FF725AFF7FFF7FFD", // heading
    ]
    .iter()
    .map(|s| parse_frame(s.as_bytes(), 0).unwrap())
    .collect();
    let mut run = |n: usize, t0: i64| {
        let mut states = 0u32;
        for i in 0..n {
            let mut f = frames[i % frames.len()];
            f.t_ns = t0 + i as i64 * 2_000_000;
            if let Some(o) = p.handle_frame(&f) {
                states |= o.status.flags;
                std::hint::black_box(o);
            }
            p.after_publish();
        }
        states
    };
    run(1000, 0);
    ARMED.with(|a| a.set(true));
    let seen = run(20_000, 2_000_000_000);
    ARMED.with(|a| a.set(false));
    let n = COUNT.with(|c| c.get());
    assert_eq!(n, 0, "{n} allocations on the per-frame path");
    // Both the known and the unknown hitch were judged.
    assert_ne!(seen & rollwatch_core::estimator::flags::HITCH_UNKNOWN, 0);
}

/// The event recorder on the per-record path — the ring, the triggers, and the open
/// event's file (buffered writes) — after start-up: nothing allocated per frame or
/// status, with no event open and while one is being written. (Opening an event
/// allocates: its name, header and pre-window, once per event, on the recorder's thread.)
#[test]
fn the_event_recorder_allocates_nothing_per_record() {
    use rollwatch_core::recorder::record::Record;
    use rollwatch_io::event_file::{EventMeta, EventRecorder, RecorderSettings};
    let cfg = rollwatch_io::config::load(std::path::Path::new("config/rollwatch.toml")).unwrap();
    let mut p = rollwatch_io::replay::pipeline_for(&cfg, None).unwrap();
    let dir = std::env::temp_dir().join(format!("rw-noalloc-ev-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut rec = EventRecorder::new(
        RecorderSettings::of(&cfg.daemon.recorder, dir.clone()),
        EventMeta::of(&cfg, &p),
    );
    // SSI2 on 10° (OK) or 30° across the slope (DANGER), made before the count (the
    // encoder allocates; the daemon's frames come from the socket).
    let ok = rollwatch_core::can::encode::ssi2(0xE2, 0.0, -10.0, 0, 0);
    let danger = rollwatch_core::can::encode::ssi2(0xE2, 0.0, -30.0, 0, 0);
    let mut run = |rec: &mut EventRecorder, n: usize, t0: i64, beta: f64| {
        for i in 0..n {
            let t = t0 + i as i64 * 10_000_000;
            let mut f = if beta > 20.0 { danger } else { ok };
            f.t_ns = t;
            rec.handle(&Record::Frame(f));
            if let Some(o) = p.handle_frame(&f) {
                rec.handle(&Record::Status {
                    t_ns: t,
                    status: o.status,
                });
            }
        }
    };
    run(&mut rec, 1000, 0, 10.0); // warm up: the ring fills
    ARMED.with(|a| a.set(true));
    run(&mut rec, 10_000, 10_000_000_000, 10.0);
    ARMED.with(|a| a.set(false));
    let quiet = COUNT.with(|c| c.replace(0));
    assert!(!rec.is_open());
    run(&mut rec, 100, 110_000_000_000, 30.0); // DANGER: an event opens (allocates)
    assert!(rec.is_open(), "the DANGER opened an event");
    ARMED.with(|a| a.set(true));
    run(&mut rec, 2_000, 111_000_000_000, 30.0);
    ARMED.with(|a| a.set(false));
    let open = COUNT.with(|c| c.replace(0));
    rec.finish();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(
        (quiet, open),
        (0, 0),
        "allocations per record: no event, event open"
    );
}

/// The loop's part of keeping the pipeline's state for `rollwatch events replay`: the
/// state clock and the snapshot (a copy; its CBOR is made on the recorder's thread)
/// allocate nothing, with a stateful implement and every sensor in use.
#[test]
fn taking_the_pipeline_state_allocates_nothing() {
    use rollwatch_core::recorder::state_clock::StateClock;
    let cfg = rollwatch_io::config::load(std::path::Path::new(
        "config/examples/mounted-sprayer-tractor.toml",
    ))
    .unwrap();
    let mut p = rollwatch_io::replay::pipeline_for(&cfg, Some("mounted-sprayer")).unwrap();
    let ok = rollwatch_core::can::encode::ssi2(0xE2, 0.0, -10.0, 0, 0);
    let mut clock = StateClock::default();
    let mut run = |p: &mut rollwatch_core::pipeline::Pipeline, n: usize, t0: i64| {
        let mut states = 0;
        for i in 0..n {
            let t = t0 + i as i64 * 10_000_000;
            let mut f = ok;
            f.t_ns = t;
            if let Some(o) = p.handle_frame(&f) {
                if clock.due(o.t_ns) {
                    std::hint::black_box(p.snapshot());
                    states += 1;
                }
            }
        }
        states
    };
    run(&mut p, 1000, 0);
    ARMED.with(|a| a.set(true));
    let states = run(&mut p, 10_000, 10_000_000_000);
    ARMED.with(|a| a.set(false));
    let n = COUNT.with(|c| c.replace(0));
    assert_eq!(states, 100);
    assert_eq!(n, 0, "{n} allocations taking {states} states");
}
