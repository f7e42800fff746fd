//! What the office page's stream carries, made from the office's [`FleetView`]: pure
//! (the view and the monotonic clock in, JSON out), so its rules are unit-tested.
//!
//! - The office snapshot: every tractor (its last status, whether it is current, how
//!   long ago it was heard), the newest incidents (an event's entry carries the link to
//!   its plot), and the alarms of this run (each page acknowledges for itself: the
//!   server is read-only).
//! - A tractor's cab message, in the cab stream's layout, so the cab page shows a
//!   tractor heard through the fleet as it shows the local daemon — with the office's
//!   freshness rule: a status older than the limit, or from a tractor offline, is not
//!   believed ("no status from t-7 for 4.0 s").

use rollwatch_fleet::office::{FleetView, TractorView};
use rollwatch_fleet::wire::Happening;

/// The layout of both messages (`v`); docs/web.md.
pub const OFFICE_VERSION: u32 = 1;
/// Incidents in one snapshot, newest first (the journal and `rollwatch fleet --json`
/// keep the rest).
pub const INCIDENTS_SENT: usize = 50;
/// Alarms in one snapshot, newest last.
pub const ALARMS_SENT: usize = 50;
/// The daemon's overturned flag, as the cab page reads it (`StabilityStatus::flags`).
const OVERTURNED_BIT: u64 = 1 << 19;

/// The levels a tractor's status may be believed with.
fn believable(level: &str) -> bool {
    matches!(level, "OK" | "CAUTION" | "WARNING" | "DANGER" | "SETTLING")
}

/// Seconds in words with one decimal.
fn secs(ms: i64) -> String {
    format!("{:.1} s", ms as f64 / 1000.0)
}

/// Whether `t` is current: heard within `stale_ms` and online. `Err`: why not.
fn current(t: &TractorView, now_mono_ns: i64, stale_ms: u64) -> Result<i64, String> {
    let Some(seen) = t.seen_mono_ns else {
        return Err(format!("no status from {} yet", t.name));
    };
    let age_ms = now_mono_ns.saturating_sub(seen) / 1_000_000;
    if !t.alive {
        return Err(format!(
            "{} is offline (its link to the office is down; last heard {} ago)",
            t.name,
            secs(age_ms)
        ));
    }
    if age_ms > stale_ms as i64 {
        return Err(format!("no status from {} for {}", t.name, secs(age_ms)));
    }
    Ok(age_ms)
}

/// One tractor's card.
fn tractor_json(t: &TractorView, now_mono_ns: i64, stale_ms: u64) -> serde_json::Value {
    let now = current(t, now_mono_ns, stale_ms);
    let mut v = match &t.status {
        Some(s) => serde_json::to_value(s).unwrap_or_default(),
        None => serde_json::json!({ "level": null }),
    };
    v["name"] = t.name.as_str().into();
    v["online"] = t.online(now_mono_ns).into();
    v["current"] = now.is_ok().into();
    if let Err(why) = &now {
        v["not_current"] = why.as_str().into();
    }
    v["last_seen_ms"] = t
        .seen_mono_ns
        .map(|s| now_mono_ns.saturating_sub(s) / 1_000_000)
        .into();
    v["entries_lost"] = t.entries_lost.into();
    v
}

/// The office snapshot: `run` tells one run of the server from the next (alarms are
/// numbered from 1 in each run, and a page keys its acknowledgements by both).
pub fn office_json(
    view: &FleetView,
    fleet: &str,
    run: u64,
    now_mono_ns: i64,
    stale_ms: u64,
) -> serde_json::Value {
    let tractors: Vec<_> = view
        .tractors
        .values()
        .map(|t| tractor_json(t, now_mono_ns, stale_ms))
        .collect();
    let incidents: Vec<_> = view
        .incidents
        .iter()
        .rev()
        .take(INCIDENTS_SENT)
        .map(|i| {
            let mut v = rollwatch_fleet::office_run::incident_json(i);
            if let Happening::Event { id, .. } = &i.entry.what {
                v["plot"] = format!("/event/{}/{id}", i.tractor).into();
            }
            v
        })
        .collect();
    let skip = view.alarms.len().saturating_sub(ALARMS_SENT);
    let alarms: Vec<_> = view.alarms[skip..]
        .iter()
        .map(rollwatch_fleet::office_run::alarm_json)
        .collect();
    serde_json::json!({
        "v": OFFICE_VERSION,
        "fleet": fleet,
        "run": run,
        "server_ms": now_mono_ns as f64 / 1e6,
        "stale_ms": stale_ms,
        "tractors": tractors,
        "incidents": incidents,
        "alarms": alarms,
    })
}

/// The overturn alarm's state as the daemon numbers it (the cab page's `alarm_state`).
fn alarm_state(words: &str) -> u8 {
    match words {
        "counting" => 1,
        "raised" => 2,
        "cancelled" => 3,
        _ => 0,
    }
}

/// Tractor `t`'s message for its cab page, in the cab stream's layout
/// (`cab_stream::message_json`): believed only when current and the tractor's own
/// level is one to believe.
pub fn tractor_cab_json(t: &TractorView, now_mono_ns: i64, stale_ms: u64) -> serde_json::Value {
    let heard = current(t, now_mono_ns, stale_ms).and_then(|age_ms| {
        let s = t.status.as_ref();
        s.map(|s| (age_ms, s))
            .ok_or_else(|| format!("no status from {} yet", t.name))
    });
    let mut v = match heard {
        Ok((age_ms, s)) if believable(&s.level) && s.distrust.is_none() => {
            let overturned = s.flags.iter().any(|f| f == "OVERTURNED");
            serde_json::json!({
                "believed": true,
                "level": s.level,
                "margin1_deg": s.margin_deg,
                "beta_deg": s.beta_deg,
                "sigma_deg": s.sigma_deg,
                "slope_pct": s.slope_pct,
                "speed_mps": s.speed_mps,
                "implement_name": s.implement,
                "hitch_pct": s.hitch_pct,
                "fill_pct": s.fill_pct,
                "latitude_deg": s.latitude_deg,
                "longitude_deg": s.longitude_deg,
                "flags": s.flags,
                "flag_bits": if overturned { OVERTURNED_BIT } else { 0 },
                "alarm_state": alarm_state(&s.alarm),
                "age_ms": age_ms,
                // A new status of the tractor is a new sequence for the page's count.
                "sequence": s.t_unix_ms,
            })
        }
        Ok((age_ms, s)) => serde_json::json!({
            "believed": false,
            "level": "FAULT",
            "reason": match &s.distrust {
                Some(d) => format!("{}: {d}", t.name),
                None => format!("rollwatchd on {} reports {}", t.name, s.level),
            },
            "flags": s.flags,
            "age_ms": age_ms,
        }),
        Err(why) => serde_json::json!({
            "believed": false,
            "level": "FAULT",
            "reason": why,
            "waiting": t.seen_mono_ns.is_none(),
        }),
    };
    v["v"] = crate::cab_stream::STREAM_VERSION.into();
    v["via_office"] = true.into();
    v["tractor"] = t.name.as_str().into();
    v["server_ms"] = (now_mono_ns as f64 / 1e6).into();
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollwatch_fleet::wire::{JournalEntry, TractorStatus, WIRE_VERSION};

    const S: i64 = 1_000_000_000;

    fn status(level: &str) -> TractorStatus {
        TractorStatus {
            v: WIRE_VERSION,
            boot: 1,
            journal_seq: 0,
            t_unix_ms: 1000,
            level: level.into(),
            distrust: None,
            margin_deg: Some(4.5),
            beta_deg: Some(12.0),
            sigma_deg: Some(90.0),
            slope_pct: Some(21.3),
            speed_mps: Some(2.0),
            implement: Some("sprayer".into()),
            hitch_pct: None,
            fill_pct: Some(80.0),
            latitude_deg: Some(44.35),
            longitude_deg: Some(11.35),
            flags: vec![],
            alarm: "idle".into(),
        }
    }

    #[test]
    fn a_current_status_is_believed_and_a_silent_or_offline_tractor_is_not() {
        let mut f = FleetView::default();
        f.on_status("t-7", status("WARNING"), 10 * S);
        let t = &f.tractors["t-7"];
        let m = tractor_cab_json(t, 10 * S + S / 2, 3000);
        assert_eq!(
            (m["believed"].as_bool(), m["level"].as_str()),
            (Some(true), Some("WARNING"))
        );
        assert_eq!(m["margin1_deg"], 4.5);
        assert_eq!(m["implement_name"], "sprayer");
        assert_eq!(m["age_ms"], 500);
        // 3.2 s later without a status: not believed, and said why.
        let m = tractor_cab_json(t, 13 * S + S / 5, 3000);
        assert_eq!(m["believed"], false);
        assert_eq!(m["level"], "FAULT");
        assert_eq!(m["reason"], "no status from t-7 for 3.2 s");
        assert!(m.get("margin1_deg").is_none(), "{m}");
        // Its token gone: offline, at once.
        f.on_alive("t-7", false, 0);
        let m = tractor_cab_json(&f.tractors["t-7"], 10 * S + S / 2, 3000);
        assert_eq!(m["believed"], false);
        assert!(m["reason"].as_str().unwrap().contains("offline"), "{m}");
    }

    #[test]
    fn the_tractors_own_fault_and_distrust_are_not_believed() {
        let mut f = FleetView::default();
        let mut s = status("FAULT");
        s.distrust = Some("the daemon's status is 2.0 s old".into());
        f.on_status("a", s, 0);
        let m = tractor_cab_json(&f.tractors["a"], 0, 3000);
        assert_eq!(m["believed"], false);
        assert_eq!(m["reason"], "a: the daemon's status is 2.0 s old");
        f.on_status("b", status("FAULT"), 0);
        let m = tractor_cab_json(&f.tractors["b"], 0, 3000);
        assert_eq!(m["reason"], "rollwatchd on b reports FAULT");
    }

    #[test]
    fn an_overturned_tractor_shows_the_flag_and_the_alarm_state() {
        let mut f = FleetView::default();
        let mut s = status("DANGER");
        s.flags = vec!["OVERTURNED".into()];
        s.alarm = "counting".into();
        f.on_status("a", s, 0);
        let m = tractor_cab_json(&f.tractors["a"], 0, 3000);
        assert_eq!(m["flag_bits"], OVERTURNED_BIT);
        assert_eq!(m["alarm_state"], 1);
    }

    #[test]
    fn the_snapshot_lists_tractors_incidents_newest_first_with_plot_links_and_alarms() {
        let mut f = FleetView::default();
        let mut s = status("OK");
        s.journal_seq = 2;
        f.on_status("t-1", s, 0);
        let entry = |seq, what| JournalEntry {
            v: WIRE_VERSION,
            boot: 1,
            seq,
            t_unix_ms: 0,
            what,
        };
        f.on_entry(
            "t-1",
            entry(
                1,
                Happening::Alarm {
                    state: "counting".into(),
                    latitude_deg: Some(44.35),
                    longitude_deg: Some(11.35),
                },
            ),
            0,
        );
        f.on_entry(
            "t-1",
            entry(
                2,
                Happening::Event {
                    id: 7,
                    trigger: "overturn".into(),
                    bytes: 100,
                },
            ),
            0,
        );
        let v = office_json(&f, "farm", 99, 6 * S, 3000);
        assert_eq!(v["tractors"][0]["name"], "t-1");
        assert_eq!(v["tractors"][0]["current"], false);
        assert_eq!(v["tractors"][0]["online"], false);
        assert_eq!(v["tractors"][0]["last_seen_ms"], 6000);
        assert_eq!(v["incidents"][0]["plot"], "/event/t-1/7");
        assert!(v["incidents"][1].get("plot").is_none());
        assert_eq!(v["alarms"][0]["kind"], "overturn");
        assert_eq!(v["alarms"][0]["latitude_deg"], 44.35);
        assert_eq!(v["run"], 99);
    }
}
