//! The pipeline's heartbeat schedule (`poll_timeout` / `handle_timeout`), the one the daemon
//! and the offline replay both follow: due a heartbeat after the last status, in the
//! frames' time base; a clock stepped back or ahead never silences it nor makes a burst.

use crate::common;

use rollwatch_core::can::frame::Frame;
use rollwatch_core::pipeline::Pipeline;
use rollwatch_core::status::daemon_flags::HEARTBEAT;
use rollwatch_core::time::Timestamp;
use rollwatch_io::replay::pipeline_for;
use std::time::Duration;

/// `ms` milliseconds after the epoch.
fn at(ms: u64) -> Timestamp {
    Timestamp::from_ns(0) + Duration::from_millis(ms)
}

/// The paper tractor's pipeline with a 100 ms heartbeat.
fn pipeline() -> (Pipeline, Duration) {
    let mut cfg = common::paper_config();
    cfg.daemon.heartbeat_ms = 100;
    (
        pipeline_for(&cfg, None).unwrap(),
        Duration::from_millis(100),
    )
}

/// A frame no sensor accepts: it makes no status.
fn unrelated(t: Timestamp) -> Frame {
    Frame::data(0x1234_5678, true, &[0; 8], t.as_ns()).unwrap()
}

#[test]
fn the_first_timeout_starts_the_schedule_and_a_heartbeat_follows_each_period() {
    let (mut p, hb) = pipeline();
    assert_eq!(p.poll_timeout(), None, "no schedule before time is known");
    let t0 = at(5_000);
    assert!(
        p.handle_timeout(t0).is_none(),
        "the first call only starts it"
    );
    assert_eq!(p.poll_timeout(), Some(t0 + hb));
    assert!(
        p.handle_timeout(t0 + hb - Duration::from_nanos(1))
            .is_none(),
        "not yet due"
    );
    let o = p.handle_timeout(t0 + hb).expect("due: a heartbeat");
    assert_ne!(o.status.flags & HEARTBEAT, 0);
    assert_eq!(
        p.poll_timeout(),
        Some(t0 + 2 * hb),
        "next one a period later"
    );
}

#[test]
fn a_frame_that_makes_no_status_starts_the_schedule_from_its_time() {
    let (mut p, hb) = pipeline();
    let t0 = at(7_000);
    assert!(p.handle_frame(&unrelated(t0)).is_none());
    assert_eq!(p.poll_timeout(), Some(t0 + hb));
    // More such frames do not push the heartbeat back.
    assert!(p.handle_frame(&unrelated(t0 + hb / 2)).is_none());
    assert_eq!(p.poll_timeout(), Some(t0 + hb));
}

#[test]
fn a_clock_stepped_back_gets_a_heartbeat_at_once_not_silence() {
    let (mut p, hb) = pipeline();
    let t0 = at(1_000_000_000);
    p.handle_timeout(t0);
    p.handle_timeout(t0 + hb).unwrap();
    // Back an hour: waiting for t0 + 2 hb would be an hour of silence.
    let back = t0 - Duration::from_secs(3_600);
    assert!(p.handle_timeout(back).is_some(), "a heartbeat at once");
    assert_eq!(
        p.poll_timeout(),
        Some(back + hb),
        "the schedule from then on"
    );
    // A small jitter back (within two heartbeats) is not a step.
    let (mut q, _) = pipeline();
    q.handle_timeout(t0);
    q.handle_timeout(t0 + hb).unwrap();
    assert!(q.handle_timeout(t0 + hb / 2).is_none());
}

#[test]
fn a_clock_stepped_ahead_gets_one_heartbeat_not_a_burst() {
    let (mut p, hb) = pipeline();
    let t0 = at(1_000);
    p.handle_timeout(t0);
    let ahead = t0 + Duration::from_secs(3_600);
    assert!(p.handle_timeout(ahead).is_some());
    assert!(
        p.handle_timeout(ahead).is_none(),
        "one, not one per missed period"
    );
    assert_eq!(p.poll_timeout(), Some(ahead + hb));
}
