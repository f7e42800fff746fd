//! The office's words for what it shows (the terminal screen, `--json`, the web
//! page): how long ago, where, and what a journal entry tells.

use crate::wire::Happening;

/// "12 s ago", "3 min ago".
pub fn ago(ns: i64) -> String {
    let s = ns / 1_000_000_000;
    match s {
        i64::MIN..=0 => "now".into(),
        1..=119 => format!("{s} s ago"),
        120..=7199 => format!("{} min ago", s / 60),
        _ => format!("{} h ago", s / 3600),
    }
}

/// A position as "45.07012 N 7.68683 E".
pub fn position(lat: Option<f64>, lon: Option<f64>) -> String {
    match (lat, lon) {
        (Some(a), Some(o)) => format!(
            "{:.5} {} {:.5} {}",
            a.abs(),
            if a >= 0.0 { 'N' } else { 'S' },
            o.abs(),
            if o >= 0.0 { 'E' } else { 'W' }
        ),
        _ => "-".into(),
    }
}

/// A journal entry in words.
pub fn happening_words(h: &Happening) -> String {
    match h {
        Happening::Level {
            from,
            to,
            margin_deg,
            distrust,
            ..
        } => {
            let mut w = format!("{from} -> {to}");
            if let Some(m) = margin_deg {
                w.push_str(&format!(", margin {m:.1}°"));
            }
            if let Some(d) = distrust {
                w.push_str(&format!(" ({d})"));
            }
            w
        }
        Happening::Alarm {
            state,
            latitude_deg,
            longitude_deg,
        } => format!(
            "overturn alarm {state} at {}",
            position(*latitude_deg, *longitude_deg)
        ),
        Happening::Event { id, trigger, bytes } => {
            format!(
                "black box: event {id} ({trigger}, {} kB) closed",
                bytes / 1000
            )
        }
    }
}
