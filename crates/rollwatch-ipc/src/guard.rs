//! What a client must check before it believes a status: that it is fresh on the
//! monotonic clock, that it comes from the one publisher rollwatchd allows, and that no
//! sample went missing or was slipped in. Pure (times and publisher ids passed in), so
//! the display, `rollwatch watch` and the tests apply the same rules; the Python example
//! and the C header's documentation spell out the same ones.
//!
//! - **Fresh**: age = the client's CLOCK_MONOTONIC − the status's `publish_mono_ns`. Older
//!   than the stale limit, or negative beyond a millisecond (another clock: not this
//!   host's daemon, or a forged sample), is not fresh. The wall clock is never used: it
//!   can be stepped by hours, either way.
//! - **One publisher**: rollwatchd creates its status service for one publisher. A
//!   service that admits more was not made by rollwatchd; samples from two publishers
//!   interleaved means one of them is foreign. A new publisher after the old one went
//!   quiet is a restarted daemon (the service allows one at a time).
//! - **Contiguous**: every sample's `sequence` is the previous one's + 1 (per publisher;
//!   the first sample after connecting or after a restart may be any). A jump or a repeat
//!   is a gap: that sample is not trusted, the next contiguous one is.
//! - **rollwatchd** (when the guard requires it, as rollwatch's clients do): the one
//!   publisher's process is rollwatchd and the samples name it (`daemon_pid`,
//!   `daemon_start_ticks`); `crate::process` finds out, the guard is told
//!   ([`Guard::publisher_is`]).

use crate::status::{STATUS_VERSION, StabilityStatus};

/// How far in the future (on the monotonic clock) a sample may seem to be: the daemon
/// stamps before it sends and the client reads after it receives, so on one host the age
/// is never negative; this allows for nothing but the two reads' granularity.
pub const FUTURE_TOLERANCE_NS: i64 = 1_000_000;

/// The stale limits a client may be given, ms: below 100 ms a healthy daemon's heartbeat
/// (50–100 ms) would read as a fault; above 10 s a stopped daemon would be shown as
/// fresh for longer than anyone would drive on it.
pub const STALE_MS_RANGE: core::ops::RangeInclusive<u64> = 100..=10_000;

/// `--stale-ms`: a whole number of ms within [`STALE_MS_RANGE`], or why not.
pub fn parse_stale_ms(s: &str) -> Result<u64, String> {
    let (lo, hi) = (STALE_MS_RANGE.start(), STALE_MS_RANGE.end());
    match s.trim().parse::<u64>() {
        Ok(v) if STALE_MS_RANGE.contains(&v) => Ok(v),
        _ => Err(format!(
            "{s:?}: the stale limit must be {lo} to {hi} ms (a whole number)"
        )),
    }
}

/// Why a client does not believe what it last received (or has nothing to believe).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Distrust {
    /// Nothing received yet.
    NoData,
    /// The newest sample is older than the stale limit (ms).
    Stale { age_ms: i64 },
    /// The newest sample is stamped in the future of this host's monotonic clock (ms).
    FromAnotherClock { ahead_ms: i64 },
    /// The service admits several publishers, or two have interleaved.
    ForeignPublisher,
    /// The newest sample did not follow its predecessor.
    Gap { expected: u64, got: u64 },
    /// A layout version this client does not read.
    WrongVersion { found: u32 },
    /// The one publisher is not rollwatchd (its pid; 0: not found), or the samples name
    /// another process than the one that publishes them.
    NotRollwatchd { pid: i32 },
}

impl Distrust {
    /// The words a display or a log line shows.
    pub fn words(&self) -> String {
        match *self {
            Distrust::NoData => "NO DATA FROM ROLLWATCHD".into(),
            Distrust::Stale { age_ms } => {
                format!("NO DATA FROM ROLLWATCHD (for {age_ms} ms)")
            }
            Distrust::FromAnotherClock { ahead_ms } => {
                format!("CLOCK MISMATCH (status {ahead_ms} ms in the future)")
            }
            Distrust::ForeignPublisher => "FOREIGN PUBLISHER".into(),
            Distrust::Gap { expected, got } => {
                format!("STATUS GAP (expected {expected}, got {got})")
            }
            Distrust::WrongVersion { found } => {
                format!("STATUS VERSION {found} (this client reads {STATUS_VERSION})")
            }
            Distrust::NotRollwatchd { pid } => {
                format!("FOREIGN PUBLISHER (pid {pid} is not rollwatchd)")
            }
        }
    }

    /// A short machine name (`rollwatch watch --json`).
    pub fn code(&self) -> &'static str {
        match self {
            Distrust::NoData | Distrust::Stale { .. } => "no_data",
            Distrust::FromAnotherClock { .. } => "clock_mismatch",
            Distrust::ForeignPublisher => "foreign_publisher",
            Distrust::Gap { .. } => "gap",
            Distrust::WrongVersion { .. } => "wrong_version",
            Distrust::NotRollwatchd { .. } => "not_rollwatchd",
        }
    }
}

/// What a client found of a publisher's process: rollwatchd with its pid and start
/// ticks, or (`Err`) the pid of something else (0: not found).
pub type PublisherIdentity = Result<(i32, u64), i32>;

/// The client's view of one status stream.
#[derive(Debug, Clone)]
pub struct Guard {
    stale_ns: i64,
    /// The publisher of the newest sample, and the one before it changed.
    publisher: Option<u128>,
    previous_publisher: Option<u128>,
    newest: Option<StabilityStatus>,
    /// The service admits several publishers, or two interleaved: latched until the
    /// next connection.
    foreign: bool,
    /// The newest sample broke the sequence.
    gap: Option<(u64, u64)>,
    pub gaps: u64,
    pub publisher_changes: u64,
    /// Whether the publisher must be shown to be rollwatchd, and what was found of one:
    /// (publisher id, its pid and start ticks when it is rollwatchd, else its pid).
    require_identity: bool,
    identity: Option<(u128, PublisherIdentity)>,
}

impl Guard {
    /// A guard with a stale limit in ms (saturating: any u64 is safe).
    pub fn with_stale_ms(stale_ms: u64) -> Guard {
        let ns = i64::try_from(stale_ms)
            .ok()
            .and_then(|ms| ms.checked_mul(1_000_000))
            .unwrap_or(i64::MAX);
        Guard::new(ns)
    }

    pub fn new(stale_ns: i64) -> Guard {
        Guard {
            stale_ns,
            publisher: None,
            previous_publisher: None,
            newest: None,
            foreign: false,
            gap: None,
            gaps: 0,
            publisher_changes: 0,
            require_identity: false,
            identity: None,
        }
    }

    /// A guard that believes a sample only from a publisher shown to be rollwatchd
    /// ([`Guard::publisher_is`]): what rollwatch's own clients use.
    pub fn requiring_identity(mut self) -> Guard {
        self.require_identity = true;
        self
    }

    /// What the client found of publisher `from`: rollwatchd with this pid and start
    /// time, or (`Err`) the pid of something else.
    pub fn publisher_is(&mut self, from: u128, found: PublisherIdentity) {
        self.identity = Some((from, found));
    }

    /// Publisher `from` has been looked up, for samples that name `pid` (else the client
    /// should look it up again).
    pub fn knows_publisher(&self, from: u128, pid: u32) -> bool {
        match self.identity {
            Some((p, Ok((known, _)))) => p == from && known as u32 == pid,
            Some((p, Err(_))) => p == from,
            None => false,
        }
    }

    /// A (new) connection to a status service that admits `max_publishers`: rollwatchd
    /// creates it for exactly one. Keeps the newest sample (its age still counts).
    pub fn connected(&mut self, max_publishers: usize) {
        self.foreign = max_publishers != 1;
        self.gap = None;
    }

    /// One sample received from publisher `from`.
    pub fn receive(&mut self, from: u128, s: &StabilityStatus) {
        match self.publisher {
            Some(p) if p != from => {
                if self.previous_publisher == Some(from) {
                    // Back to a publisher we had left: two are alive.
                    self.foreign = true;
                }
                self.previous_publisher = Some(p);
                self.publisher = Some(from);
                self.publisher_changes += 1;
                self.gap = None;
            }
            Some(_) => {
                let expected = self
                    .newest
                    .map_or(s.sequence, |n| n.sequence.wrapping_add(1));
                self.gap = (s.sequence != expected).then_some((expected, s.sequence));
                if self.gap.is_some() {
                    self.gaps += 1;
                }
            }
            None => {
                self.publisher = Some(from);
                self.gap = None;
            }
        }
        self.newest = Some(*s);
    }

    /// The newest sample, believed or not.
    pub fn newest(&self) -> Option<&StabilityStatus> {
        self.newest.as_ref()
    }

    /// The newest sample if it may be believed at `now_mono_ns`, else why not.
    pub fn judge(&self, now_mono_ns: i64) -> Result<&StabilityStatus, Distrust> {
        let Some(s) = &self.newest else {
            return Err(Distrust::NoData);
        };
        if s.version != STATUS_VERSION {
            return Err(Distrust::WrongVersion { found: s.version });
        }
        if self.foreign {
            return Err(Distrust::ForeignPublisher);
        }
        let age_ns = now_mono_ns.saturating_sub(s.publish_mono_ns);
        if age_ns < -FUTURE_TOLERANCE_NS {
            return Err(Distrust::FromAnotherClock {
                ahead_ms: -age_ns / 1_000_000,
            });
        }
        if age_ns > self.stale_ns {
            return Err(Distrust::Stale {
                age_ms: age_ns / 1_000_000,
            });
        }
        if let Some((expected, got)) = self.gap {
            return Err(Distrust::Gap { expected, got });
        }
        if self.require_identity {
            let named = (s.daemon_pid as i32, s.daemon_start_ticks);
            match self.identity {
                Some((p, Ok(found))) if Some(p) == self.publisher && found == named => {}
                Some((p, Err(pid))) if Some(p) == self.publisher => {
                    return Err(Distrust::NotRollwatchd { pid });
                }
                _ => {
                    return Err(Distrust::NotRollwatchd {
                        pid: s.daemon_pid as i32,
                    });
                }
            }
        }
        Ok(s)
    }

    /// Age of the newest sample at `now_mono_ns`, ms (`None`: nothing received).
    pub fn age_ms(&self, now_mono_ns: i64) -> Option<i64> {
        self.newest
            .map(|s| now_mono_ns.saturating_sub(s.publish_mono_ns) / 1_000_000)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::monitor::Monitor;
    use crate::vehicle::ModelKind;

    const MS: i64 = 1_000_000;

    fn sample(seq: u64, mono: i64) -> StabilityStatus {
        let mut s = StabilityStatus::from_assessment(
            &Monitor::blind_assessment(),
            ModelKind::B,
            0,
            0,
            seq,
            0,
            0,
        );
        s.level = 0;
        s.publish_mono_ns = mono;
        s
    }

    #[test]
    fn fresh_contiguous_samples_from_one_publisher_are_believed() {
        let mut g = Guard::new(1000 * MS);
        g.connected(1);
        assert_eq!(g.judge(0), Err(Distrust::NoData));
        for k in 0..10 {
            g.receive(7, &sample(100 + k, k as i64 * 10 * MS));
            assert!(g.judge(k as i64 * 10 * MS + MS).is_ok());
        }
    }

    #[test]
    fn age_is_monotonic_stale_and_future_samples_are_not_believed() {
        let mut g = Guard::new(1000 * MS);
        g.connected(1);
        g.receive(7, &sample(1, 5_000 * MS));
        assert!(g.judge(5_999 * MS).is_ok());
        assert_eq!(g.judge(6_001 * MS), Err(Distrust::Stale { age_ms: 1001 }));
        // A sample from another clock (or a forgery) stamped ahead of ours.
        assert_eq!(
            g.judge(4_000 * MS),
            Err(Distrust::FromAnotherClock { ahead_ms: 1000 })
        );
    }

    #[test]
    fn a_jump_or_a_repeat_is_a_gap_until_the_next_contiguous_sample() {
        let mut g = Guard::new(1000 * MS);
        g.connected(1);
        g.receive(7, &sample(1, 0));
        g.receive(7, &sample(2, 0));
        g.receive(7, &sample(5, 0));
        assert_eq!(
            g.judge(0),
            Err(Distrust::Gap {
                expected: 3,
                got: 5
            })
        );
        g.receive(7, &sample(6, 0));
        assert!(g.judge(0).is_ok());
        g.receive(7, &sample(6, 0));
        assert_eq!(
            g.judge(0),
            Err(Distrust::Gap {
                expected: 7,
                got: 6
            })
        );
        assert_eq!(g.gaps, 2);
    }

    #[test]
    fn a_service_for_several_publishers_or_interleaved_publishers_are_foreign() {
        let mut g = Guard::new(1000 * MS);
        g.connected(2);
        g.receive(7, &sample(1, 0));
        assert_eq!(g.judge(0), Err(Distrust::ForeignPublisher));

        let mut g = Guard::new(1000 * MS);
        g.connected(1);
        g.receive(7, &sample(1, 0));
        g.receive(8, &sample(50, 0)); // a restarted daemon: believed
        assert!(g.judge(0).is_ok());
        g.receive(8, &sample(51, 0));
        g.receive(7, &sample(2, 0)); // the first one again: two are alive
        assert_eq!(g.judge(0), Err(Distrust::ForeignPublisher));
        g.receive(8, &sample(52, 0));
        assert_eq!(g.judge(0), Err(Distrust::ForeignPublisher), "latched");
        g.connected(1);
        g.receive(8, &sample(53, 0));
        assert!(g.judge(0).is_ok(), "until the next connection");
    }

    #[test]
    fn a_sample_of_another_layout_version_is_not_believed() {
        let mut g = Guard::new(1000 * MS);
        g.connected(1);
        let mut s = sample(1, 0);
        s.version = 1;
        g.receive(7, &s);
        assert_eq!(g.judge(0), Err(Distrust::WrongVersion { found: 1 }));
    }
}

#[cfg(test)]
mod identity_tests {
    use super::*;
    use crate::monitor::Monitor;
    use crate::vehicle::ModelKind;

    fn sample(seq: u64, pid: u32, start: u64) -> StabilityStatus {
        let mut s = StabilityStatus::from_assessment(
            &Monitor::blind_assessment(),
            ModelKind::B,
            0,
            0,
            seq,
            0,
            0,
        );
        s.level = 0;
        s.daemon_pid = pid;
        s.daemon_start_ticks = start;
        s
    }

    #[test]
    fn a_guard_requiring_identity_believes_only_rollwatchd_named_by_its_samples() {
        let mut g = Guard::new(1_000_000_000).requiring_identity();
        g.connected(1);
        g.receive(7, &sample(1, 100, 555));
        // Not looked up yet: not believed.
        assert_eq!(g.judge(0), Err(Distrust::NotRollwatchd { pid: 100 }));
        assert!(!g.knows_publisher(7, 100));
        // Found to be something else.
        g.publisher_is(7, Err(100));
        assert_eq!(g.judge(0), Err(Distrust::NotRollwatchd { pid: 100 }));
        // Found to be rollwatchd, and the samples name it: believed.
        g.publisher_is(7, Ok((100, 555)));
        assert!(g.knows_publisher(7, 100));
        assert!(g.judge(0).is_ok());
        // Samples that name another process than the publisher's: not believed.
        g.receive(7, &sample(2, 101, 555));
        assert_eq!(g.judge(0), Err(Distrust::NotRollwatchd { pid: 101 }));
        g.receive(7, &sample(3, 100, 556));
        assert_eq!(g.judge(0), Err(Distrust::NotRollwatchd { pid: 100 }));
        // A guard that does not require it ignores all this.
        let mut plain = Guard::new(1_000_000_000);
        plain.connected(1);
        plain.receive(7, &sample(1, 0, 0));
        assert!(plain.judge(0).is_ok());
    }
}
