//! The office's side, without I/O: what it knows of every tractor, fed the statuses,
//! journal entries, journal replies and liveliness changes that arrived, and the
//! monotonic clock. It says what to ask for (the journal entries it is missing), what
//! to raise (an overturn; a tractor gone while in DANGER) and what to show.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use crate::wire::{Happening, JournalEntry, JournalReply, TractorStatus};

/// A tractor whose last status is older than this shows offline even while its
/// liveliness token is held (a link that delivers nothing).
pub const SILENT_OFFLINE_NS: i64 = 5_000_000_000;
/// Incidents kept for the screen and `--json` (the black boxes keep the rest).
pub const INCIDENTS_KEPT: usize = 1000;

/// One tractor as the office knows it.
#[derive(Debug, Clone, Default)]
pub struct TractorView {
    pub name: String,
    pub status: Option<TractorStatus>,
    /// When the last status arrived (monotonic ns).
    pub seen_mono_ns: Option<i64>,
    /// Its liveliness token is held.
    pub alive: bool,
    /// The journal's boot and the newest sequence taken from it.
    pub boot: Option<u64>,
    pub have_seq: u64,
    /// Entries the bridge no longer held when asked (its bound, or a restart of it).
    pub entries_lost: u64,
    /// A journal query is out (asked at that time).
    pub asking_since_ns: Option<i64>,
}

impl TractorView {
    pub fn online(&self, now_mono_ns: i64) -> bool {
        self.alive
            && self
                .seen_mono_ns
                .is_some_and(|t| now_mono_ns.saturating_sub(t) < SILENT_OFFLINE_NS)
    }

    pub fn level(&self) -> &str {
        self.status.as_ref().map_or("-", |s| s.level.as_str())
    }
}

/// What needs the office's attention until someone acknowledges it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Alarm {
    /// Numbered from 1 in this office's run.
    pub id: u64,
    pub tractor: String,
    /// `overturn`, `offline_in_danger`.
    pub kind: String,
    pub t_unix_ms: i64,
    pub latitude_deg: Option<f64>,
    pub longitude_deg: Option<f64>,
    pub words: String,
    pub acknowledged: bool,
}

/// A journal entry as the office shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct Incident {
    pub tractor: String,
    pub entry: JournalEntry,
}

/// What the office should do after an input.
#[derive(Debug, Clone, PartialEq)]
pub enum Notice {
    /// Ask `tractor`'s journal for the entries from `since` on.
    Ask { tractor: String, since: u64 },
    /// A new journal entry (in order, once).
    Incident(Incident),
    /// Raise it (the screen, `--on-alarm`).
    Alarm(Alarm),
    /// Entries lost to the bridge's bound (or its restart): say so.
    Lost { tractor: String, count: u64 },
}

/// Everything the office knows.
#[derive(Debug, Default)]
pub struct FleetView {
    pub tractors: BTreeMap<String, TractorView>,
    pub incidents: VecDeque<Incident>,
    pub alarms: Vec<Alarm>,
    next_alarm: u64,
    /// Overturns already raised (tractor, boot, seq of the entry) so a journal read
    /// again raises nothing twice.
    raised: BTreeSet<(String, u64, u64)>,
}

/// A query not answered in this long is asked again.
const ASK_AGAIN_NS: i64 = 3_000_000_000;

impl FleetView {
    fn tractor(&mut self, name: &str) -> &mut TractorView {
        self.tractors
            .entry(name.to_string())
            .or_insert_with(|| TractorView {
                name: name.to_string(),
                ..TractorView::default()
            })
    }

    /// A status arrived.
    pub fn on_status(&mut self, name: &str, s: TractorStatus, now_mono_ns: i64) -> Vec<Notice> {
        let t = self.tractor(name);
        t.seen_mono_ns = Some(now_mono_ns);
        // A status is also a sign of life: the token's Put may come later.
        t.alive = true;
        let journal_seq = s.journal_seq;
        let boot = s.boot;
        t.status = Some(s);
        self.new_boot(name, boot);
        self.ask_if_behind(name, journal_seq, now_mono_ns)
    }

    /// A new run of the tractor's bridge restarts its journal at 1.
    fn new_boot(&mut self, name: &str, boot: u64) {
        let t = self.tractor(name);
        if t.boot != Some(boot) {
            t.boot = Some(boot);
            t.have_seq = 0;
            t.asking_since_ns = None;
        }
    }

    fn ask_if_behind(&mut self, name: &str, newest: u64, now_mono_ns: i64) -> Vec<Notice> {
        let t = self.tractor(name);
        let asked_long_ago = t
            .asking_since_ns
            .is_none_or(|a| now_mono_ns.saturating_sub(a) >= ASK_AGAIN_NS);
        if newest > t.have_seq && asked_long_ago {
            t.asking_since_ns = Some(now_mono_ns);
            return vec![Notice::Ask {
                tractor: name.to_string(),
                since: t.have_seq + 1,
            }];
        }
        Vec::new()
    }

    /// A journal entry arrived live. One of a run the office has not seen a status of
    /// yet is not taken (it is asked for once that status comes): the statuses say
    /// which run of the bridge is current.
    pub fn on_entry(&mut self, name: &str, e: JournalEntry, now_mono_ns: i64) -> Vec<Notice> {
        let mut out = Vec::new();
        let t = self.tractor(name);
        if t.boot != Some(e.boot) || e.seq <= t.have_seq {
            return out;
        }
        if e.seq > t.have_seq + 1 {
            // A gap: the reply brings this one too.
            let newest = e.seq;
            out.extend(self.ask_if_behind(name, newest, now_mono_ns));
            return out;
        }
        out.extend(self.take(name, e));
        out
    }

    /// The reply to a journal query.
    pub fn on_reply(&mut self, name: &str, r: JournalReply, now_mono_ns: i64) -> Vec<Notice> {
        let mut out = Vec::new();
        let t = self.tractor(name);
        t.asking_since_ns = None;
        if t.boot != Some(r.boot) {
            return out;
        }
        if r.first_held > t.have_seq + 1 {
            let count = r.first_held - t.have_seq - 1;
            t.entries_lost += count;
            t.have_seq = r.first_held - 1;
            out.push(Notice::Lost {
                tractor: name.to_string(),
                count,
            });
        }
        for e in r.entries {
            if e.seq == self.tractor(name).have_seq + 1 {
                out.extend(self.take(name, e));
            }
        }
        // A bounded reply: ask for the rest.
        out.extend(self.ask_if_behind(name, r.newest_seq, now_mono_ns));
        out
    }

    fn take(&mut self, name: &str, e: JournalEntry) -> Vec<Notice> {
        let mut out = Vec::new();
        let t = self.tractor(name);
        t.have_seq = e.seq;
        let boot = e.boot;
        if let Happening::Alarm {
            state,
            latitude_deg,
            longitude_deg,
        } = &e.what
            && (state == "counting" || state == "raised")
            && self.raised.insert((name.to_string(), boot, e.seq))
        {
            let words = if state == "counting" {
                format!("{name} OVERTURNED: the cab's countdown to call for help has started")
            } else {
                format!("{name} OVERTURNED: help called (the operator did not cancel)")
            };
            out.push(Notice::Alarm(self.raise(
                name,
                "overturn",
                e.t_unix_ms,
                *latitude_deg,
                *longitude_deg,
                words,
            )));
        }
        let i = Incident {
            tractor: name.to_string(),
            entry: e,
        };
        if self.incidents.len() == INCIDENTS_KEPT {
            self.incidents.pop_front();
        }
        self.incidents.push_back(i.clone());
        out.insert(0, Notice::Incident(i));
        out
    }

    fn raise(
        &mut self,
        name: &str,
        kind: &str,
        t_unix_ms: i64,
        latitude_deg: Option<f64>,
        longitude_deg: Option<f64>,
        words: String,
    ) -> Alarm {
        self.next_alarm += 1;
        let a = Alarm {
            id: self.next_alarm,
            tractor: name.to_string(),
            kind: kind.to_string(),
            t_unix_ms,
            latitude_deg,
            longitude_deg,
            words,
            acknowledged: false,
        };
        self.alarms.push(a.clone());
        a
    }

    /// Its liveliness token appeared (`true`) or went (`false`).
    pub fn on_alive(&mut self, name: &str, alive: bool, now_unix_ms: i64) -> Vec<Notice> {
        let t = self.tractor(name);
        let was = t.alive;
        t.alive = alive;
        let mut out = Vec::new();
        if alive && !was {
            // Back: whatever it journaled meanwhile is asked for at its next status.
            t.asking_since_ns = None;
        }
        if !alive && was {
            let danger = t.status.as_ref().is_some_and(|s| s.level == "DANGER");
            if danger {
                let (lat, lon) = t
                    .status
                    .as_ref()
                    .map_or((None, None), |s| (s.latitude_deg, s.longitude_deg));
                out.push(Notice::Alarm(self.raise(
                    name,
                    "offline_in_danger",
                    now_unix_ms,
                    lat,
                    lon,
                    format!("{name} went offline while in DANGER"),
                )));
            }
        }
        out
    }

    /// The oldest alarm not acknowledged.
    pub fn open_alarm(&self) -> Option<&Alarm> {
        self.alarms.iter().find(|a| !a.acknowledged)
    }

    /// Acknowledges the oldest open alarm.
    pub fn acknowledge(&mut self) -> Option<Alarm> {
        let a = self.alarms.iter_mut().find(|a| !a.acknowledged)?;
        a.acknowledged = true;
        Some(a.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::WIRE_VERSION;

    fn entry(boot: u64, seq: u64, what: Happening) -> JournalEntry {
        JournalEntry {
            v: WIRE_VERSION,
            boot,
            seq,
            t_unix_ms: seq as i64,
            what,
        }
    }

    fn level(to: &str) -> Happening {
        Happening::Level {
            from: "OK".into(),
            to: to.into(),
            margin_deg: None,
            beta_deg: None,
            latitude_deg: None,
            longitude_deg: None,
            distrust: None,
        }
    }

    fn overturn() -> Happening {
        Happening::Alarm {
            state: "counting".into(),
            latitude_deg: Some(44.0),
            longitude_deg: Some(7.0),
        }
    }

    fn status(boot: u64, level: &str, journal_seq: u64) -> TractorStatus {
        TractorStatus {
            v: WIRE_VERSION,
            boot,
            journal_seq,
            t_unix_ms: 0,
            level: level.into(),
            distrust: None,
            margin_deg: Some(0.5),
            beta_deg: None,
            sigma_deg: None,
            slope_pct: None,
            speed_mps: None,
            implement: None,
            hitch_pct: None,
            fill_pct: None,
            latitude_deg: None,
            longitude_deg: None,
            flags: vec![],
            alarm: "idle".into(),
        }
    }

    #[test]
    fn a_gap_is_asked_for_and_filled_once_without_duplicates() {
        let mut f = FleetView::default();
        // An entry of a run no status has named yet is not taken.
        assert!(f.on_entry("t1", entry(1, 1, overturn()), 0).is_empty());
        assert!(f.on_status("t1", status(1, "OK", 0), 0).is_empty());
        let n = f.on_entry("t1", entry(1, 1, level("WARNING")), 0);
        assert!(matches!(&n[..], [Notice::Incident(_)]));
        // 2 and 3 were lost on the link: 4 arrives.
        let n = f.on_entry("t1", entry(1, 4, level("DANGER")), 1);
        assert_eq!(
            n,
            [Notice::Ask {
                tractor: "t1".into(),
                since: 2
            }]
        );
        // Asked once until answered (or 3 s passed).
        assert!(f.on_entry("t1", entry(1, 5, overturn()), 2).is_empty());
        let reply = JournalReply {
            v: WIRE_VERSION,
            boot: 1,
            first_held: 1,
            newest_seq: 5,
            entries: (1..=5)
                .map(|s| entry(1, s, if s == 5 { overturn() } else { level("DANGER") }))
                .collect(),
        };
        let n = f.on_reply("t1", reply.clone(), 3);
        let incidents = n
            .iter()
            .filter(|n| matches!(n, Notice::Incident(_)))
            .count();
        let alarms = n.iter().filter(|n| matches!(n, Notice::Alarm(_))).count();
        assert_eq!((incidents, alarms), (4, 1));
        // The same reply again, and a live duplicate: nothing new.
        assert!(f.on_reply("t1", reply, 4).is_empty());
        assert!(f.on_entry("t1", entry(1, 5, overturn()), 5).is_empty());
        assert_eq!(f.incidents.len(), 5);
        assert_eq!(f.open_alarm().unwrap().kind, "overturn");
        f.acknowledge();
        assert!(f.open_alarm().is_none());
    }

    #[test]
    fn what_the_bridge_no_longer_held_is_counted_and_a_new_boot_starts_again() {
        let mut f = FleetView::default();
        f.on_status("t1", status(1, "OK", 10), 0);
        let reply = JournalReply {
            v: WIRE_VERSION,
            boot: 1,
            first_held: 10,
            newest_seq: 10,
            entries: vec![entry(1, 10, level("CAUTION"))],
        };
        let n = f.on_reply("t1", reply, 0);
        assert_eq!(
            n[0],
            Notice::Lost {
                tractor: "t1".into(),
                count: 9
            }
        );
        assert_eq!(f.tractors["t1"].have_seq, 10);
        // The bridge restarted: its entry 1 is new (once its status names the run).
        f.on_status("t1", status(2, "OK", 0), 1);
        let n = f.on_entry("t1", entry(2, 1, level("OK")), 1);
        assert!(matches!(&n[..], [Notice::Incident(_)]));
    }

    #[test]
    fn offline_in_danger_raises_and_silence_shows_offline() {
        let mut f = FleetView::default();
        let s = status(1, "DANGER", 0);
        assert!(f.on_status("t1", s, 0).is_empty());
        assert!(f.tractors["t1"].online(1));
        assert!(!f.tractors["t1"].online(SILENT_OFFLINE_NS));
        let n = f.on_alive("t1", false, 99);
        assert!(matches!(&n[..], [Notice::Alarm(a)] if a.kind == "offline_in_danger"));
        assert!(!f.tractors["t1"].online(1));
    }
}
