//! When the recorder keeps the pipeline's state: once a second of the frames' time, after
//! a status — the same instants live and in an offline replay, so their event files match.

/// A state every this long (a replay starts at most this far into an event's window).
pub const STATE_EVERY_NS: i64 = 1_000_000_000;

/// The schedule.
#[derive(Debug, Clone, Copy, Default)]
pub struct StateClock {
    next_ns: Option<i64>,
}

impl StateClock {
    /// A status was made at `t_ns`: is a state due after it? The first status's is; a
    /// clock stepped back by more than two periods starts the schedule again.
    pub fn due(&mut self, t_ns: i64) -> bool {
        let due = self
            .next_ns
            .is_none_or(|next| t_ns >= next || t_ns < next.saturating_sub(3 * STATE_EVERY_NS));
        if due {
            self.next_ns = Some(t_ns.saturating_add(STATE_EVERY_NS));
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_a_second_and_again_after_a_clock_stepped_back() {
        let mut c = StateClock::default();
        let ms = 1_000_000;
        let due: alloc::vec::Vec<i64> = (0..3000)
            .map(|k| k * 10 * ms)
            .filter(|&t| c.due(t))
            .collect();
        assert_eq!(due.len(), 30);
        assert!(due.windows(2).all(|w| w[1] - w[0] == STATE_EVERY_NS));
        // Back 10 s: at once, then a second on.
        assert!(c.due(20_000 * ms));
        assert!(!c.due(20_500 * ms));
        assert!(c.due(21_000 * ms));
    }
}
