//! When an event opens and closes: the triggers (DANGER entered, FAULT while moving, an
//! overturn, an operator's mark) seen in the statuses, and `post_s` after the last one.
//! Triggers during an event extend it: one event, all its triggers listed.

use crate::monitor::Level;
use crate::status::{StabilityStatus, daemon_flags};

use super::record::{Trigger, TriggerKind};

/// Moving: the last known speed at or above this (FAULT while moving).
pub const MOVING_MPS: f64 = 0.5;
/// A speed older than this is not "the last known" one.
const SPEED_FRESH_NS: i64 = 2_000_000_000;

/// What a step did to the event.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Step {
    None,
    /// An event opens with this trigger (its pre-window is what the ring holds).
    Open(Trigger),
    /// A trigger during the open event.
    Extend(Trigger),
    /// The open event ends (`post_s` after its last trigger).
    Close,
}

/// The trigger rules and the open event's end.
#[derive(Debug, Clone)]
pub struct EventTracker {
    post_ns: i64,
    last_level: Option<Level>,
    overturned: bool,
    /// (time, speed) of the last status with a speed.
    speed: Option<(i64, f64)>,
    /// The open event's end, when open.
    closes_at_ns: Option<i64>,
}

impl EventTracker {
    pub fn new(post_ns: i64) -> EventTracker {
        EventTracker {
            post_ns,
            last_level: None,
            overturned: false,
            speed: None,
            closes_at_ns: None,
        }
    }

    pub fn is_open(&self) -> bool {
        self.closes_at_ns.is_some()
    }

    /// One published status at `t_ns`: its trigger, if any (the first that applies, in
    /// the order overturn, DANGER, FAULT while moving), else the close when due.
    pub fn handle_status(&mut self, t_ns: i64, s: &StabilityStatus) -> Step {
        let level = s.level();
        let overturned = s.flags & daemon_flags::OVERTURNED != 0;
        let moving = self
            .speed
            .is_some_and(|(t, v)| t_ns.saturating_sub(t) <= SPEED_FRESH_NS && v >= MOVING_MPS);
        let kind = if overturned && !self.overturned {
            Some(TriggerKind::Overturn)
        } else if level == Level::Danger && self.last_level != Some(Level::Danger) {
            Some(TriggerKind::Danger)
        } else if level == Level::Fault && self.last_level != Some(Level::Fault) && moving {
            Some(TriggerKind::FaultWhileMoving)
        } else {
            None
        };
        self.overturned = overturned;
        self.last_level = Some(level);
        if s.speed_mps.is_finite() {
            self.speed = Some((t_ns, s.speed_mps));
        }
        match kind {
            Some(k) => self.trigger(Trigger::new(k, t_ns, "")),
            None => self.poll(t_ns),
        }
    }

    /// The operator's mark at `t_ns`.
    pub fn mark(&mut self, t_ns: i64, text: &str) -> Step {
        self.trigger(Trigger::new(TriggerKind::Mark, t_ns, text))
    }

    fn trigger(&mut self, t: Trigger) -> Step {
        let open = self.is_open();
        self.closes_at_ns = Some(t.t_ns.saturating_add(self.post_ns));
        if open { Step::Extend(t) } else { Step::Open(t) }
    }

    /// Time has come to `t_ns`: the close, if due.
    pub fn poll(&mut self, t_ns: i64) -> Step {
        match self.closes_at_ns {
            Some(end) if t_ns >= end => {
                self.closes_at_ns = None;
                Step::Close
            }
            _ => Step::None,
        }
    }

    /// A replayed log starts again: no event spans the wrap.
    pub fn restart(&mut self) -> Step {
        let was_open = self.is_open();
        *self = EventTracker::new(self.post_ns);
        if was_open { Step::Close } else { Step::None }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    fn status(level: Level, speed: f64, flags: u32) -> StabilityStatus {
        let mut a = crate::monitor::Monitor::blind_assessment();
        a.level = level;
        a.speed_mps = speed;
        a.flags = flags;
        StabilityStatus::from_assessment(&a, crate::vehicle::ModelKind::B, 0, 0, 0, 0, 0)
    }

    #[test]
    fn triggers_open_extend_and_post_s_after_the_last_closes() {
        let mut e = EventTracker::new(30 * S);
        assert_eq!(e.handle_status(0, &status(Level::Ok, 2.0, 0)), Step::None);
        let Step::Open(t) = e.handle_status(S, &status(Level::Danger, 2.0, 0)) else {
            panic!()
        };
        assert_eq!((t.kind, t.t_ns), (TriggerKind::Danger, S));
        // Still DANGER: no new trigger.
        assert_eq!(
            e.handle_status(2 * S, &status(Level::Danger, 2.0, 0)),
            Step::None
        );
        // FAULT while moving 20 s later extends it.
        e.handle_status(20 * S, &status(Level::Ok, 2.0, 0));
        let Step::Extend(t) = e.handle_status(21 * S, &status(Level::Fault, f64::NAN, 0)) else {
            panic!()
        };
        assert_eq!(t.kind, TriggerKind::FaultWhileMoving);
        assert_eq!(
            e.handle_status(50 * S, &status(Level::Fault, f64::NAN, 0)),
            Step::None
        );
        assert_eq!(e.poll(51 * S), Step::Close);
        assert!(!e.is_open());
        // FAULT standing still: not a trigger.
        e.handle_status(60 * S, &status(Level::Ok, 0.0, 0));
        assert_eq!(
            e.handle_status(61 * S, &status(Level::Fault, f64::NAN, 0)),
            Step::None
        );
        // An overturn, then a mark.
        let flags = daemon_flags::OVERTURNED;
        let Step::Open(t) = e.handle_status(70 * S, &status(Level::Danger, 0.0, flags)) else {
            panic!()
        };
        assert_eq!(t.kind, TriggerKind::Overturn);
        let Step::Extend(t) = e.mark(71 * S, "on its side") else {
            panic!()
        };
        assert_eq!(t.text.as_str(), "on its side");
        assert_eq!(e.restart(), Step::Close);
        assert_eq!(e.restart(), Step::None);
    }
}
