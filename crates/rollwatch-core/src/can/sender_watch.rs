//! Two senders at one sensor's address. J1939 has no authentication: a node that sends a
//! sensor's PGN from the sensor's source address is, to the input stage, that sensor. A
//! second sender shows in what the frames do together: more frames than the sensor
//! sends (the rate), or readings that jump back and forth faster than any tractor moves
//! (two value streams interleaved). Either, seen repeatedly, puts the sensor in
//! conflict: its frames are not used (it is as good as silent: FAULT where it was the
//! slope's source), and the statuses say so, until it has been quiet of anomalies for a
//! while. Plain state fed with readings and their times; no allocation, no clock.

use super::profile::{AngleConvention, Reading};

/// Frames a sensor's rate is learned from before anomalies are judged.
const LEARN_FRAMES: u32 = 20;
/// The learned interval follows each window that passed the rate test, by this weight;
/// a window that failed it (or a conflict) teaches nothing, so a doubled rate is never
/// learned as the sensor's.
const LEARN_WEIGHT: f64 = 0.2;
/// A second of frames more than this times the learned rate, plus two, is an anomaly.
const RATE_FACTOR: f64 = 1.6;
const WINDOW_NS: i64 = 1_000_000_000;
/// Anomaly points within this long that make a conflict (a jump counts one, a second
/// at too high a rate two), and how long it lasts after the last.
const ANOMALIES: u8 = 3;
const ANOMALY_SPAN_NS: i64 = 2_000_000_000;
pub const CONFLICT_HOLD_NS: i64 = 5_000_000_000;

/// What a reading is as one or two numbers, for the jump test, and the largest change
/// per second a real sensor on a tractor shows (beyond it the readings interleave two
/// senders): the tilt of an inclinometer (500 °/s), a hitch or fill (400 %/s), a speed
/// (50 m/s²).
fn value_and_limit(r: &Reading) -> Option<([f64; 2], f64)> {
    match *r {
        Reading::Inclination {
            pitch_deg: Some(p),
            roll_deg: Some(q),
            convention: AngleConvention::Euler | AngleConvention::PerAxis,
            ..
        } => Some(([p, q], 500.0)),
        Reading::Hitch {
            position_pct: Some(h),
            ..
        } => Some(([h, 0.0], 400.0)),
        Reading::FillLevel { pct: Some(f) } => Some(([f, 0.0], 400.0)),
        Reading::Speed { mps: Some(v), .. } => Some(([v, 0.0], 50.0)),
        _ => None,
    }
}

/// One sensor's watch.
#[derive(Debug, Clone, Copy, Default, serde::Serialize, serde::Deserialize)]
pub struct SenderWatch {
    frames: u32,
    last_t_ns: Option<i64>,
    /// The learned interval between frames, ns.
    interval_ns: f64,
    window_start_ns: i64,
    window_frames: u32,
    /// The first frame's time of the window and the last: its mean interval.
    window_first_ns: i64,
    last_value: Option<(i64, [f64; 2])>,
    /// Anomalies since `first_anomaly_ns`.
    anomalies: u8,
    first_anomaly_ns: i64,
    last_anomaly_ns: i64,
    in_conflict: bool,
    /// Conflicts begun, and frames not used because of them.
    pub conflicts: u64,
    pub dropped: u64,
}

impl SenderWatch {
    /// A reading of this sensor at `t_ns`; whether it may be used (not in conflict).
    pub fn handle(&mut self, t_ns: i64, reading: &Reading) -> bool {
        self.frames = self.frames.saturating_add(1);
        let last = self.last_t_ns.replace(t_ns);
        // The rate: whole windows of a second, each judged against the interval learned
        // from the windows before it.
        if t_ns.saturating_sub(self.window_start_ns) >= WINDOW_NS || t_ns < self.window_start_ns {
            let n = self.window_frames;
            let mean = (n > 1).then(|| {
                last.unwrap_or(self.window_first_ns)
                    .saturating_sub(self.window_first_ns) as f64
                    / f64::from(n - 1)
            });
            let mut passed = true;
            if self.frames > LEARN_FRAMES && self.interval_ns > 0.0 {
                let expected = WINDOW_NS as f64 / self.interval_ns;
                let elapsed = t_ns
                    .saturating_sub(self.window_start_ns)
                    .clamp(0, 2 * WINDOW_NS) as f64;
                let allowed = RATE_FACTOR * expected * elapsed / WINDOW_NS as f64 + 2.0;
                if f64::from(n) > allowed {
                    passed = false;
                    self.anomaly(t_ns, 2);
                }
            }
            if let (Some(m), true, false) = (mean, passed, self.in_conflict) {
                if m > 0.0 {
                    self.interval_ns = if self.interval_ns == 0.0 {
                        m
                    } else {
                        self.interval_ns + LEARN_WEIGHT * (m - self.interval_ns)
                    };
                }
            }
            self.window_start_ns = t_ns;
            self.window_first_ns = t_ns;
            self.window_frames = 0;
        }
        self.window_frames += 1;
        // The jumps.
        if let Some((v, limit)) = value_and_limit(reading) {
            if let Some((t0, v0)) = self.last_value {
                let dt_s = (t_ns.saturating_sub(t0) as f64 * 1e-9).max(1e-4);
                let change = (v[0] - v0[0]).abs().max((v[1] - v0[1]).abs());
                if change > limit * dt_s && change > limit * 0.01 {
                    self.anomaly(t_ns, 1);
                }
            }
            self.last_value = Some((t_ns, v));
        }
        if self.in_conflict && t_ns.saturating_sub(self.last_anomaly_ns) > CONFLICT_HOLD_NS {
            self.in_conflict = false;
            self.anomalies = 0;
        }
        if self.in_conflict {
            self.dropped += 1;
        }
        !self.in_conflict
    }

    fn anomaly(&mut self, t_ns: i64, points: u8) {
        if self.anomalies == 0 || t_ns.saturating_sub(self.first_anomaly_ns) > ANOMALY_SPAN_NS {
            self.anomalies = 0;
            self.first_anomaly_ns = t_ns;
        }
        self.anomalies = self.anomalies.saturating_add(points);
        self.last_anomaly_ns = t_ns;
        if self.anomalies >= ANOMALIES && !self.in_conflict {
            self.in_conflict = true;
            self.conflicts += 1;
        }
    }

    /// In conflict at `now_ns` (the hold counts from the last anomaly).
    pub fn in_conflict(&self, now_ns: i64) -> bool {
        self.in_conflict && now_ns.saturating_sub(self.last_anomaly_ns) <= CONFLICT_HOLD_NS
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn incl(beta: f64) -> Reading {
        Reading::Inclination {
            pitch_deg: Some(0.0),
            roll_deg: Some(beta),
            convention: AngleConvention::Euler,
            degraded: false,
        }
    }

    #[test]
    fn one_sender_is_never_in_conflict_and_two_interleaved_are() {
        let mut w = SenderWatch::default();
        // 10 s of one inclinometer at 100 Hz on a slope that steepens (a real drive).
        for k in 0..1000 {
            let t = k * 10_000_000;
            assert!(w.handle(t, &incl(20.0 + k as f64 * 0.01)));
        }
        assert_eq!(w.conflicts, 0);
        // A second sender at the same address saying level ground, frame for frame.
        let mut t_conflict = None;
        for k in 1000..1300 {
            let t = k * 10_000_000;
            w.handle(t, &incl(30.0));
            if !w.handle(t + 3_000_000, &incl(0.0)) && t_conflict.is_none() {
                t_conflict = Some(t);
            }
        }
        let t = t_conflict.expect("a conflict");
        assert!(t - 10_000_000_000 < 200_000_000, "late: {t}");
        assert_eq!(w.conflicts, 1);
        // The second sender gone: used again once the hold is over.
        let mut back = None;
        for k in 1300..2200 {
            let t = k * 10_000_000;
            if w.handle(t, &incl(30.0)) && back.is_none() {
                back = Some(t);
            }
        }
        let back = back.expect("back");
        assert!(
            back - 13_000_000_000 <= CONFLICT_HOLD_NS + 1_100_000_000,
            "{back}"
        );
    }

    #[test]
    fn a_second_sender_with_the_same_values_shows_in_the_rate() {
        let mut w = SenderWatch::default();
        for k in 0..300 {
            w.handle(k * 10_000_000, &incl(10.0));
        }
        assert_eq!(w.conflicts, 0);
        for k in 300..700 {
            w.handle(k * 10_000_000, &incl(10.0));
            w.handle(k * 10_000_000 + 5_000_000, &incl(10.0));
        }
        assert_eq!(w.conflicts, 1);
    }
}
