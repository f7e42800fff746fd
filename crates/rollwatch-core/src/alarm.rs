//! The overturn alarm's countdown, as quad-bike crash alarms do it: an overturn starts a
//! countdown the operator can cancel ("calling for help in 30 s — press a to cancel");
//! when it runs out the alarm is raised once. Plain type fed with the overturn flag and
//! time; what raising does (a command, the fleet link) is the daemon's.

/// Where the alarm stands; its number is the status's `alarm_state`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum AlarmState {
    /// No overturn.
    Idle = 0,
    /// Overturned: raised when the countdown ends unless cancelled.
    Counting = 1,
    /// Raised (help called).
    Raised = 2,
    /// The operator cancelled it; it starts again only after a new overturn.
    Cancelled = 3,
}

impl AlarmState {
    pub fn name(self) -> &'static str {
        match self {
            AlarmState::Idle => "idle",
            AlarmState::Counting => "counting",
            AlarmState::Raised => "raised",
            AlarmState::Cancelled => "cancelled",
        }
    }
}

/// The countdown.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Alarm {
    countdown_ns: i64,
    state: AlarmState,
    /// When the countdown ends (Counting).
    raise_at_ns: i64,
}

impl Alarm {
    pub const fn new(countdown_ns: i64) -> Alarm {
        Alarm {
            countdown_ns,
            state: AlarmState::Idle,
            raise_at_ns: 0,
        }
    }

    /// One step at `t_ns` with the overturn flag. True exactly once: when the alarm is
    /// raised.
    pub fn handle(&mut self, t_ns: i64, overturned: bool) -> bool {
        match (self.state, overturned) {
            (_, false) => {
                self.state = AlarmState::Idle;
                false
            }
            (AlarmState::Idle, true) => {
                self.state = AlarmState::Counting;
                self.raise_at_ns = t_ns.saturating_add(self.countdown_ns);
                // A countdown of zero raises at once.
                self.handle(t_ns, true)
            }
            (AlarmState::Counting, true) if t_ns >= self.raise_at_ns => {
                self.state = AlarmState::Raised;
                true
            }
            _ => false,
        }
    }

    /// The operator cancels: true if there was a countdown or a raised alarm to cancel.
    pub fn cancel(&mut self) -> bool {
        match self.state {
            AlarmState::Counting | AlarmState::Raised => {
                self.state = AlarmState::Cancelled;
                true
            }
            _ => false,
        }
    }

    pub fn state(&self) -> AlarmState {
        self.state
    }

    /// Of the countdown, at `t_ns` (0 unless counting).
    pub fn remaining_ms(&self, t_ns: i64) -> u32 {
        if self.state != AlarmState::Counting {
            return 0;
        }
        let ns = self
            .raise_at_ns
            .saturating_sub(t_ns)
            .clamp(0, i64::MAX - 1_000_000);
        u32::try_from((ns + 999_999) / 1_000_000).unwrap_or(u32::MAX)
    }

    pub fn restart(&mut self) {
        *self = Alarm::new(self.countdown_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    #[test]
    fn an_overturn_counts_down_and_raises_once_unless_cancelled() {
        let mut a = Alarm::new(30 * S);
        assert!(!a.handle(0, false));
        assert!(!a.handle(S, true));
        assert_eq!(a.state(), AlarmState::Counting);
        assert_eq!(a.remaining_ms(S), 30_000);
        assert_eq!(a.remaining_ms(11 * S), 20_000);
        assert!(!a.handle(30 * S, true));
        assert!(a.handle(31 * S, true));
        assert_eq!(a.state(), AlarmState::Raised);
        assert!(!a.handle(40 * S, true), "raised once");
        // Cancelled while counting: never raised, until a new overturn.
        let mut a = Alarm::new(30 * S);
        a.handle(0, true);
        assert!(a.cancel());
        assert!(!a.handle(60 * S, true));
        assert_eq!(a.state(), AlarmState::Cancelled);
        assert!(!a.cancel());
        a.handle(61 * S, false);
        a.handle(62 * S, true);
        assert_eq!(a.state(), AlarmState::Counting);
        // No countdown: raised at once.
        assert!(Alarm::new(0).handle(5, true));
    }
}
