//! The tractor's side, without I/O: fed the daemon's statuses as the client checks judged
//! them and the black box's files as listed, it says which status goes out now and what
//! enters the journal. The adapter (`run_bridge`) does the iceoryx2, the files and Zenoh.

use std::collections::BTreeMap;

use rollwatch_core::status::StabilityStatus;

use crate::journal::{JOURNAL_CAPACITY, Journal};
use crate::limiter::StatusLimiter;
use crate::wire::{Happening, JournalEntry, TractorStatus, WIRE_VERSION};

/// A status as the client's checks found it.
#[derive(Debug, Clone, Copy)]
pub enum Seen<'a> {
    Believed(&'a StabilityStatus),
    /// Not believed, or nothing fresh: the words say why; `last` is the newest sample.
    NotBelieved {
        why: &'a str,
        last: Option<&'a StabilityStatus>,
    },
}

/// One event file of the black box, as the adapter listed it.
#[derive(Debug, Clone, PartialEq)]
pub struct EventSeen {
    pub id: u64,
    pub trigger: String,
    pub bytes: u64,
    pub locked: bool,
}

/// Scans an event's size must stay the same before it counts as closed (the adapter
/// scans once a second) — unless a newer event exists, which closes it at once.
const STABLE_SCANS: u32 = 3;
/// Events already on the disk when the bridge starts that it announces (the newest);
/// the others are in the `events` listing.
const ANNOUNCED_AT_START: usize = 16;

/// The bridge's state.
#[derive(Debug)]
pub struct Bridge {
    limiter: StatusLimiter,
    journal: Journal,
    /// The last level as sent (FAULT when not believed).
    level: Option<String>,
    alarm_state: u8,
    /// Implement ids and names of the configuration.
    implements: Vec<(u32, String)>,
    /// Event files seen but not yet announced: id → (bytes, scans unchanged).
    pending: BTreeMap<u64, (u64, u32)>,
    /// The newest event id announced (or passed over at start).
    announced_up_to: u64,
    scanned: bool,
}

impl Bridge {
    pub fn new(boot: u64, status_hz: f64, implement_names: &[String]) -> Bridge {
        Bridge::with_journal(
            Journal::new(boot, JOURNAL_CAPACITY),
            status_hz,
            implement_names,
        )
    }

    /// With a journal read back from the disk (`journal_file`): its run goes on.
    pub fn with_journal(journal: Journal, status_hz: f64, implement_names: &[String]) -> Bridge {
        Bridge {
            limiter: StatusLimiter::new(status_hz),
            journal,
            level: None,
            alarm_state: 0,
            implements: implement_names
                .iter()
                .map(|n| (rollwatch_core::status::implement_id(Some(n)), n.clone()))
                .collect(),
            pending: BTreeMap::new(),
            announced_up_to: 0,
            scanned: false,
        }
    }

    pub fn journal(&self) -> &Journal {
        &self.journal
    }

    /// A status judged: the journal entries it makes (oldest first) and the status to
    /// send now, if one is due.
    pub fn on_status(
        &mut self,
        seen: Seen<'_>,
        now_mono_ns: i64,
        now_unix_ms: i64,
    ) -> (Vec<JournalEntry>, Option<TractorStatus>) {
        let status = self.status_of(seen, now_unix_ms);
        let mut entries = Vec::new();
        if self.level.as_deref() != Some(status.level.as_str()) {
            let from = self.level.replace(status.level.clone());
            entries.push(self.journal.push(
                now_unix_ms,
                Happening::Level {
                    from: from.unwrap_or_else(|| "START".into()),
                    to: status.level.clone(),
                    margin_deg: status.margin_deg,
                    beta_deg: status.beta_deg,
                    latitude_deg: status.latitude_deg,
                    longitude_deg: status.longitude_deg,
                    distrust: status.distrust.clone(),
                },
            ));
        }
        if let Seen::Believed(s) = seen
            && s.alarm_state != self.alarm_state
        {
            self.alarm_state = s.alarm_state;
            entries.push(self.journal.push(
                now_unix_ms,
                Happening::Alarm {
                    state: status.alarm.clone(),
                    latitude_deg: status.latitude_deg,
                    longitude_deg: status.longitude_deg,
                },
            ));
        }
        let mut status = status;
        status.journal_seq = self.journal.newest_seq();
        let due = self.limiter.due(now_mono_ns, &status.level);
        (entries, due.then_some(status))
    }

    fn status_of(&self, seen: Seen<'_>, now_unix_ms: i64) -> TractorStatus {
        let (s, distrust) = match seen {
            Seen::Believed(s) => (Some(s), None),
            Seen::NotBelieved { why, last } => (last, Some(why.to_string())),
        };
        let finite = |v: f64| v.is_finite().then_some(v);
        let believed = distrust.is_none();
        // Values of a status not believed are not sent as if they were the tractor's.
        let value =
            |f: fn(&StabilityStatus) -> f64| s.filter(|_| believed).and_then(|s| finite(f(s)));
        let located = s.is_some_and(|s| s.position_age_ms != u32::MAX);
        TractorStatus {
            v: WIRE_VERSION,
            boot: self.journal.boot(),
            journal_seq: self.journal.newest_seq(),
            t_unix_ms: now_unix_ms,
            level: match (s, believed) {
                (Some(s), true) => s.level().name().to_string(),
                _ => "FAULT".to_string(),
            },
            distrust,
            margin_deg: value(|s| s.margin1_deg),
            beta_deg: value(|s| s.beta_deg),
            sigma_deg: value(|s| s.sigma_deg),
            slope_pct: value(|s| s.beta_deg.to_radians().tan() * 100.0),
            speed_mps: value(|s| s.speed_mps),
            implement: s.and_then(|s| self.implement_name(s)),
            hitch_pct: value(|s| s.hitch_pct),
            fill_pct: value(|s| s.fill_pct),
            // The last known position stays useful when the status is not believed
            // (where to look for the tractor).
            latitude_deg: s.filter(|_| located).and_then(|s| finite(s.latitude_deg)),
            longitude_deg: s.filter(|_| located).and_then(|s| finite(s.longitude_deg)),
            flags: s.map_or_else(Vec::new, |s| {
                rollwatch_core::status::flag_word_iter(s.flags)
                    .map(str::to_string)
                    .collect()
            }),
            alarm: alarm_name(s.map_or(0, |s| s.alarm_state)).to_string(),
        }
    }

    fn implement_name(&self, s: &StabilityStatus) -> Option<String> {
        if s.implement_id == rollwatch_core::status::implement_id(None) {
            return None;
        }
        Some(
            self.implements
                .iter()
                .find(|(id, _)| *id == s.implement_id)
                .map_or_else(
                    || "(not in this configuration)".to_string(),
                    |(_, n)| n.clone(),
                ),
        )
    }

    /// The black box's files as listed now (by id): the entries for events that closed.
    pub fn on_events(&mut self, listed: &[EventSeen], now_unix_ms: i64) -> Vec<JournalEntry> {
        if !self.scanned {
            self.scanned = true;
            let skip = listed.len().saturating_sub(ANNOUNCED_AT_START);
            if let Some(e) = listed.get(skip.wrapping_sub(1)) {
                self.announced_up_to = e.id;
            }
        }
        let newest = listed.last().map_or(0, |e| e.id);
        let mut out = Vec::new();
        let after = self.announced_up_to;
        for e in listed.iter().filter(|e| e.id > after) {
            let (bytes, stable) = self.pending.entry(e.id).or_insert((e.bytes, 0));
            if *bytes == e.bytes {
                *stable += 1;
            } else {
                *bytes = e.bytes;
                *stable = 0;
            }
            let closed = e.id < newest || *stable >= STABLE_SCANS;
            if !closed {
                break;
            }
            self.pending.remove(&e.id);
            self.announced_up_to = e.id;
            out.push(self.journal.push(
                now_unix_ms,
                Happening::Event {
                    id: e.id,
                    trigger: e.trigger.clone(),
                    bytes: e.bytes,
                },
            ));
        }
        // Files removed to make room are forgotten.
        self.pending
            .retain(|id, _| listed.iter().any(|e| e.id == *id));
        out
    }
}

/// The alarm's state by its number in the status.
pub fn alarm_name(state: u8) -> &'static str {
    use rollwatch_core::alarm::AlarmState as A;
    [A::Idle, A::Counting, A::Raised, A::Cancelled]
        .into_iter()
        .find(|a| *a as u8 == state)
        .map_or("unknown", |a| a.name())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(level: u8, alarm: u8) -> StabilityStatus {
        let mut s: StabilityStatus = unsafe { core::mem::zeroed() };
        s.version = rollwatch_core::status::STATUS_VERSION;
        s.level = level;
        s.alarm_state = alarm;
        s.margin1_deg = 12.5;
        s.position_age_ms = u32::MAX;
        s.implement_id = rollwatch_core::status::implement_id(None);
        s
    }

    #[test]
    fn levels_and_alarms_enter_the_journal_and_a_change_goes_out_at_once() {
        let mut b = Bridge::new(5, 2.0, &[]);
        let ms = 1_000_000;
        let ok = status(0, 0);
        let (e, s) = b.on_status(Seen::Believed(&ok), 0, 1000);
        assert_eq!(e.len(), 1);
        assert_eq!(s.unwrap().level, "OK");
        let (e, s) = b.on_status(Seen::Believed(&ok), 100 * ms, 1100);
        assert!(e.is_empty() && s.is_none());
        let danger = status(rollwatch_core::monitor::Level::Danger as u8, 1);
        let (e, s) = b.on_status(Seen::Believed(&danger), 120 * ms, 1120);
        assert_eq!(e.len(), 2, "{e:?}");
        assert!(
            matches!(&e[0].what, Happening::Level { from, to, .. } if from == "OK" && to == "DANGER")
        );
        assert!(matches!(&e[1].what, Happening::Alarm { state, .. } if state == "counting"));
        let s = s.unwrap();
        assert_eq!((s.journal_seq, s.margin_deg), (3, Some(12.5)));
        // The daemon goes quiet: FAULT, its values not sent, the reason is.
        let (e, s) = b.on_status(
            Seen::NotBelieved {
                why: "no data from rollwatchd for 600 ms",
                last: Some(&danger),
            },
            900 * ms,
            1900,
        );
        assert!(
            matches!(&e[0].what, Happening::Level { to, distrust: Some(_), .. } if to == "FAULT")
        );
        let s = s.unwrap();
        assert_eq!((s.level.as_str(), s.margin_deg), ("FAULT", None));
        assert_eq!(b.journal().since(1).entries.len(), 4);
    }

    fn ev(id: u64, bytes: u64) -> EventSeen {
        EventSeen {
            id,
            trigger: "danger".into(),
            bytes,
            locked: true,
        }
    }

    #[test]
    fn an_event_is_announced_once_closed() {
        let mut b = Bridge::new(1, 2.0, &[]);
        let old: Vec<EventSeen> = (1..=20).map(|i| ev(i, 100)).collect();
        let first = b.on_events(&old, 0);
        let ids: Vec<u64> = first
            .iter()
            .map(|e| match e.what {
                Happening::Event { id, .. } => id,
                _ => 0,
            })
            .collect();
        // The newest 16 at start, the last of them only once it stops growing.
        assert_eq!(ids, (5..=19).collect::<Vec<_>>());
        let mut listed = old.clone();
        listed.push(ev(21, 10));
        let e = b.on_events(&listed, 1);
        assert_eq!(e.len(), 1, "20 closed by 21");
        listed[20].bytes = 20;
        assert!(b.on_events(&listed, 2).is_empty());
        for _ in 0..2 {
            assert!(b.on_events(&listed, 3).is_empty());
        }
        assert_eq!(b.on_events(&listed, 4).len(), 1, "unchanged for 3 scans");
        assert!(b.on_events(&listed, 5).is_empty(), "once");
    }
}
