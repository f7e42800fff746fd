//! What the cab page's stream carries, made from the daemon feed's verdicts: pure (the
//! verdicts and their instants in, JSON out), so its rules are unit-tested.
//!
//! - A status message at most every [`MIN_INTERVAL_NS`] (the page redraws no faster
//!   than a person reads), except that a change of level, or of believed to not
//!   believed, goes at once.
//! - The feed judges at least every poll even when nothing arrives, so a message goes
//!   at least every [`MIN_INTERVAL_NS`] plus a poll: the page's silence detector
//!   (`performance.now()`) hears a live server ten times a second and can call a
//!   silent one stale within its limit.
//! - Every message carries `server_ms`, the server's monotonic clock when it was
//!   judged: the page tracks the smallest (page time − server time) it has seen and
//!   so notices a message that arrives late (a Wi-Fi link that held it), not only one
//!   that does not arrive.

use rollwatch_core::status::StabilityStatus;
use rollwatch_ipc::feed::{Judged, Verdict};

/// At most one status message this often, ns (20 a second).
pub const MIN_INTERVAL_NS: i64 = 50_000_000;

/// The stream's JSON layout (`v` of every message); docs/web.md.
pub const STREAM_VERSION: u32 = 1;

/// The composer of one stream of status messages.
#[derive(Debug, Default)]
pub struct CabStream {
    /// The configuration's implements by envelope index, "none" first.
    implement_names: Vec<String>,
    last_sent_ns: Option<i64>,
    last_key: Option<(bool, &'static str)>,
    /// Verdicts not sent (superseded within the interval).
    pub coalesced: u64,
}

impl CabStream {
    /// A stream naming the implements as `implement_names` (by envelope index, "none"
    /// first: the configuration the daemon runs).
    pub fn new(implement_names: Vec<String>) -> CabStream {
        CabStream {
            implement_names,
            ..CabStream::default()
        }
    }

    /// The message to send for `j`, or `None` when one went less than
    /// [`MIN_INTERVAL_NS`] ago and nothing changed that cannot wait.
    pub fn on_verdict(&mut self, j: &Judged) -> Option<String> {
        let key = key_of(&j.verdict);
        let changed = self.last_key != Some(key);
        let due = self
            .last_sent_ns
            .is_none_or(|t| j.now_mono_ns.saturating_sub(t) >= MIN_INTERVAL_NS);
        if !(changed || due) {
            self.coalesced += 1;
            return None;
        }
        self.last_key = Some(key);
        self.last_sent_ns = Some(j.now_mono_ns);
        Some(message_json(j, &self.implement_names).to_string())
    }
}

/// Believed or not, and the level (or the reason's code).
fn key_of(v: &Verdict) -> (bool, &'static str) {
    match v {
        Verdict::Believed(s) => (true, s.level().name()),
        Verdict::NotBelieved { why, .. } => (false, why.code()),
    }
}

/// The implement's name as the daemon names it (the same configuration: the name's
/// id matches), else what it is.
fn implement_name(s: &StabilityStatus, names: &[String]) -> String {
    match names.get(usize::from(s.implement)) {
        Some(n) if rollwatch_core::status::implement_id(Some(n)) == s.implement_id => n.clone(),
        _ => format!(
            "implement {} (IMPLEMENT NOT IN THIS CONFIGURATION)",
            s.implement
        ),
    }
}

/// One message: the status as `rollwatch watch --json` prints it (a FAULT with its
/// reason when it is not believed), with `v`, `believed`, `server_ms`, `age_ms`, the
/// implement's name and the 72 sectors of the safe-heading ring (bit k: turning k·5°
/// clockwise would be WARNING or worse).
pub fn message_json(j: &Judged, implement_names: &[String]) -> serde_json::Value {
    let mut v = match &j.verdict {
        Verdict::Believed(s) => {
            let mut v = rollwatch_io::timeline::status_json(s);
            v["implement_name"] = implement_name(s, implement_names).into();
            v["unsafe_sectors"] = serde_json::json!(s.unsafe_sectors);
            v["age_ms"] = (j.now_mono_ns.saturating_sub(s.publish_mono_ns) / 1_000_000).into();
            v["believed"] = true.into();
            v
        }
        Verdict::NotBelieved { why, last } => {
            use rollwatch_ipc::guard::Distrust;
            let no_data = matches!(why, Distrust::Stale { .. } | Distrust::NoData);
            let age = last.map(|s| j.now_mono_ns.saturating_sub(s.publish_mono_ns) / 1_000_000);
            let mut v = rollwatch_io::timeline::fault_json(
                why.code(),
                &why.words(),
                no_data,
                last.as_ref(),
                age,
            );
            if matches!(why, Distrust::NoData) {
                v["waiting"] = true.into();
            }
            v["believed"] = false.into();
            v
        }
    };
    v["v"] = STREAM_VERSION.into();
    v["server_ms"] = (j.now_mono_ns as f64 / 1e6).into();
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollwatch_ipc::guard::Distrust;

    fn status(level: u8, publish_mono_ns: i64) -> StabilityStatus {
        let a = rollwatch_core::monitor::Monitor::blind_assessment();
        let mut s = StabilityStatus::from_assessment(
            &a,
            rollwatch_core::vehicle::ModelKind::B,
            0,
            0,
            0,
            0,
            0,
        );
        s.level = level;
        s.publish_mono_ns = publish_mono_ns;
        s
    }

    fn believed(level: u8, t_ns: i64) -> Judged {
        Judged {
            now_mono_ns: t_ns,
            verdict: Verdict::Believed(status(level, t_ns - 1_000_000)),
        }
    }

    #[test]
    fn twenty_a_second_and_a_change_of_level_at_once() {
        let mut c = CabStream::new(vec!["none".into()]);
        let mut sent = 0;
        // 100 statuses a second for a second, all OK: 20 messages.
        for i in 0..100 {
            if c.on_verdict(&believed(0, i * 10_000_000)).is_some() {
                sent += 1;
            }
        }
        assert_eq!(sent, 20);
        assert_eq!(c.coalesced, 80);
        // A change of level 10 ms after the last message goes at once.
        let danger = c.on_verdict(&believed(3, 1_000_000_000)).unwrap();
        let v: serde_json::Value = serde_json::from_str(&danger).unwrap();
        assert_eq!(v["level"], "DANGER");
        assert_eq!(v["believed"], true);
        assert_eq!(v["age_ms"], 1);
        assert_eq!(v["server_ms"], 1000.0);
    }

    #[test]
    fn a_status_not_believed_is_a_fault_with_its_reason_and_goes_at_once() {
        let mut c = CabStream::new(vec!["none".into()]);
        c.on_verdict(&believed(0, 0)).unwrap();
        let last = status(0, 0);
        let stale = Judged {
            now_mono_ns: 10_000_000,
            verdict: Verdict::NotBelieved {
                why: Distrust::Stale { age_ms: 1200 },
                last: Some(last),
            },
        };
        let m: serde_json::Value = serde_json::from_str(&c.on_verdict(&stale).unwrap()).unwrap();
        assert_eq!(m["level"], "FAULT");
        assert_eq!(m["believed"], false);
        assert_eq!(m["distrust"], "no_data");
        assert_eq!(m["reason"], "NO DATA FROM ROLLWATCHD (for 1200 ms)");
        assert_eq!(m["flags"][0], "NO DATA FROM ROLLWATCHD");
        // Never the last status's level dressed as fresh.
        assert_ne!(m["level"], "OK");
    }

    #[test]
    fn nothing_received_yet_says_waiting() {
        let mut c = CabStream::new(vec!["none".into()]);
        let j = Judged {
            now_mono_ns: 5,
            verdict: Verdict::NotBelieved {
                why: Distrust::NoData,
                last: None,
            },
        };
        let m: serde_json::Value = serde_json::from_str(&c.on_verdict(&j).unwrap()).unwrap();
        assert_eq!(m["level"], "FAULT");
        assert_eq!(m["waiting"], true);
        assert!(m.get("beta_deg").is_none());
    }
}
