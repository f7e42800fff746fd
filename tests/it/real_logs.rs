//! The real recordings in shared/real-logs (a John Deere tractor's J1939 bus, an NMEA
//! 2000 bus) parse with zero errors, round-trip through the candump writer unchanged,
//! and decode to what is known to be in them. Skipped, with a message, where shared/ is
//! absent.

use crate::common;

use std::io::BufRead;
use std::path::{Path, PathBuf};

use rollwatch_core::can::input::SensorInput;
use rollwatch_core::can::j1939::J1939Id;
use rollwatch_core::can::message::{Message, MessageKind, decode};
use rollwatch_core::can::profile::Role;
use rollwatch_io::can::candump::{LogReader, Record, format_frame, parse_line};

const LOGS: [&str; 3] = [
    "john-deere-idle-10s.candump.log",
    "john-deere-in-gear-20s.candump.log",
    "nmea2000-heading-attitude.candump.log",
];

fn logs_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/real-logs");
    if dir.join(LOGS[0]).exists() {
        Some(dir)
    } else {
        eprintln!(
            "SKIPPED: {} not found; the real-log tests need the shared/ folder beside the repository",
            dir.display()
        );
        None
    }
}

fn frames(path: &Path) -> Vec<rollwatch_io::can::candump::LogFrame> {
    let f = std::fs::File::open(path).unwrap();
    let mut r = LogReader::new(std::io::BufReader::new(f));
    let mut out = Vec::new();
    while let Some(rec) = r.next_record() {
        match rec.unwrap() {
            Ok(Record::Frame(lf)) => out.push(lf),
            Ok(_) => {}
            Err(e) => panic!("{}: {e}", path.display()),
        }
    }
    assert_eq!(r.counts.bad, 0);
    out
}

#[test]
fn real_logs_parse_with_zero_errors() {
    let Some(dir) = logs_dir() else { return };
    for name in LOGS {
        let n = frames(&dir.join(name)).len();
        println!("{name}: {n} frames, 0 bad lines");
        assert!(n > 1000, "{name}: only {n} frames");
    }
}

#[test]
fn candump_round_trip_is_identical_for_every_line() {
    let Some(dir) = logs_dir() else { return };
    for name in LOGS {
        let text = std::fs::read_to_string(dir.join(name)).unwrap();
        let mut written = String::new();
        for (i, line) in text.lines().enumerate() {
            let rec = parse_line(line).unwrap_or_else(|e| panic!("{name}:{}: {e}", i + 1));
            let mut out = String::new();
            match &rec {
                Record::Frame(f) => format_frame(&mut out, f).unwrap(),
                Record::Comment(c) => out.push_str(c),
                Record::Blank => {}
            }
            // The written line is the input line, and reads back to the same record.
            assert_eq!(out, line, "{name}:{}", i + 1);
            assert_eq!(parse_line(&out).unwrap(), rec, "{name}:{}", i + 1);
            written.push_str(&out);
            written.push('\n');
        }
        // read → write → read over the whole file, through the writer API.
        let mut bytes = Vec::new();
        let mut r = LogReader::new(written.as_bytes());
        while let Some(rec) = r.next_record() {
            rollwatch_io::can::candump::write_record(&mut bytes, &rec.unwrap().unwrap()).unwrap();
        }
        assert_eq!(String::from_utf8(bytes).unwrap(), written, "{name}");
    }
}

#[test]
fn nmea2000_log_decodes_heading_attitude_and_speed() {
    let Some(dir) = logs_dir() else { return };
    let fr = frames(&dir.join(LOGS[2]));
    let mut headings = vec![];
    let mut first = None;
    let mut kinds = std::collections::BTreeSet::new();
    for lf in &fr {
        let id = J1939Id::from_raw(lf.frame.id);
        let Some(m) = decode(&id, lf.frame.payload()) else {
            continue;
        };
        kinds.insert(m.kind().name());
        if let Message::VesselHeading(h) = m {
            first.get_or_insert(h);
            if let Some(v) = h.heading_rad.value() {
                headings.push(v);
            }
        }
    }
    let first = first.expect("a 127250 frame");
    assert!((first.heading_rad.value().unwrap() - 2.3154).abs() < 1e-9);
    assert_eq!(
        first.reference,
        Some(rollwatch_core::can::nmea2000::HeadingReference::Magnetic)
    );
    let (lo, hi) = headings
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &h| (a.min(h), b.max(h)));
    println!(
        "127250: {} headings, {lo:.4}..{hi:.4} rad; messages seen: {kinds:?}",
        headings.len()
    );
    for k in ["N2K_127250", "N2K_127251", "N2K_127257", "N2K_129026"] {
        assert!(kinds.contains(k), "{k} not decoded");
    }
}

#[test]
fn tractor_logs_have_no_slope_sensor() {
    let Some(dir) = logs_dir() else { return };
    let cfg = common::paper_config();
    for name in &LOGS[..2] {
        let fr = frames(&dir.join(name));
        let mut input = SensorInput::new(&cfg.sensors);
        for lf in &fr {
            for m in input.handle_frame(&lf.frame) {
                assert!(!matches!(
                    m.reading,
                    rollwatch_core::can::profile::Reading::Inclination { .. }
                ));
            }
        }
        let slope_pgns =
            [MessageKind::Ssi2, MessageKind::Ssi, MessageKind::Attitude].map(|k| k.pgn());
        let any_slope = fr
            .iter()
            .any(|lf| slope_pgns.contains(&J1939Id::from_raw(lf.frame.id).pgn));
        assert!(!any_slope, "{name}: a slope PGN is present");
        let incl = cfg
            .sensors
            .iter()
            .position(|s| s.role == Role::Inclination)
            .unwrap();
        assert_eq!(input.per_sensor[incl].frames, 0);
        let c = input.counters;
        println!(
            "{name}: {} frames, {} used, {} wrong source (ignored), {} known but unconfigured, {} unrelated",
            c.frames, c.used, c.wrong_source, c.unused_known, c.unrelated
        );
        assert_eq!(c.frames, fr.len() as u64);
        assert_eq!(c.bucket_total(), c.frames);
        // The John Deere ECU (SA 0x47) sends ground speed; our profile expects 0xF0.
        assert!(c.wrong_source > 0);
    }
}

#[test]
fn reader_handles_missing_final_newline() {
    let Some(dir) = logs_dir() else { return };
    let text = std::fs::read(dir.join(LOGS[2])).unwrap();
    assert_ne!(
        text.last(),
        Some(&b'\n'),
        "fixture changed: last line has a newline now"
    );
    let n = std::io::BufReader::new(&text[..]).lines().count();
    let mut r = LogReader::new(&text[..]);
    while r.next_record().is_some() {}
    assert_eq!(r.counts.lines as usize, n);
}
