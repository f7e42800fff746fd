//! The core's one notion of time: [`Timestamp`], a point of the frames' time base. The
//! core never reads a clock; every timestamp comes in with a frame or with
//! `Pipeline::handle_timeout(now)`, so a replay of a log is the drive it recorded.

use core::ops::{Add, Sub};
use core::time::Duration;

/// A point of the frames' time base, nanoseconds since the Unix epoch: the kernel's
/// receive stamp on live CAN, the recorded time in a log, a paced replay's log time.
/// Arithmetic saturates (a corrupt stamp never wraps into the past).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Default,
    serde::Serialize,
    serde::Deserialize,
)]
pub struct Timestamp(i64);

impl Timestamp {
    pub const fn from_ns(t_ns: i64) -> Timestamp {
        Timestamp(t_ns)
    }

    pub const fn as_ns(self) -> i64 {
        self.0
    }

    /// How long from `earlier` to this; zero when `earlier` is not earlier.
    pub fn saturating_duration_since(self, earlier: Timestamp) -> Duration {
        Duration::from_nanos(self.0.saturating_sub(earlier.0).max(0) as u64)
    }
}

fn ns(d: Duration) -> i64 {
    i64::try_from(d.as_nanos()).unwrap_or(i64::MAX)
}

impl Add<Duration> for Timestamp {
    type Output = Timestamp;
    fn add(self, d: Duration) -> Timestamp {
        Timestamp(self.0.saturating_add(ns(d)))
    }
}

impl Sub<Duration> for Timestamp {
    type Output = Timestamp;
    fn sub(self, d: Duration) -> Timestamp {
        Timestamp(self.0.saturating_sub(ns(d)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arithmetic_saturates_and_durations_are_never_negative() {
        let t = Timestamp::from_ns(1_000);
        assert_eq!((t + Duration::from_nanos(5)).as_ns(), 1_005);
        assert_eq!((t - Duration::from_nanos(5)).as_ns(), 995);
        assert_eq!(
            (Timestamp::from_ns(i64::MAX) + Duration::MAX).as_ns(),
            i64::MAX
        );
        assert_eq!(
            (Timestamp::from_ns(i64::MIN) - Duration::MAX).as_ns(),
            i64::MIN
        );
        assert_eq!(
            t.saturating_duration_since(Timestamp::from_ns(400)),
            Duration::from_nanos(600)
        );
        assert_eq!(
            Timestamp::from_ns(400).saturating_duration_since(t),
            Duration::ZERO
        );
    }
}
