//! How often a status goes out: at most `status_hz`, and at once when the level changes
//! (an office must see DANGER the moment the cab does, not up to half a second later).

/// The limiter, fed the monotonic clock.
#[derive(Debug, Clone)]
pub struct StatusLimiter {
    period_ns: i64,
    last: Option<(i64, String)>,
}

impl StatusLimiter {
    pub fn new(status_hz: f64) -> StatusLimiter {
        StatusLimiter {
            period_ns: (1e9 / status_hz.clamp(0.1, 50.0)) as i64,
            last: None,
        }
    }

    /// Whether a status of `level` at `now_ns` goes out; if so it counts as sent.
    pub fn due(&mut self, now_ns: i64, level: &str) -> bool {
        let due = match &self.last {
            None => true,
            Some((t, l)) => {
                l != level || now_ns.saturating_sub(*t) >= self.period_ns || now_ns < *t
            }
        };
        if due {
            self.last = Some((now_ns, level.to_string()));
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_a_second_and_at_once_on_a_change_of_level() {
        let mut l = StatusLimiter::new(2.0);
        let ms = 1_000_000;
        let sent: Vec<i64> = (0..100)
            .map(|i| i * 20 * ms)
            .filter(|&t| l.due(t, "OK"))
            .collect();
        assert_eq!(sent, [0, 500 * ms, 1000 * ms, 1500 * ms]);
        assert!(!l.due(1510 * ms, "OK"));
        assert!(l.due(1520 * ms, "DANGER"));
        assert!(!l.due(1540 * ms, "DANGER"));
        assert!(l.due(1560 * ms, "WARNING"));
        // A clock that went back never silences it.
        assert!(l.due(10 * ms, "WARNING"));
    }
}
