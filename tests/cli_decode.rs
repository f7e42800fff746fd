//! `rollwatch decode` as a user runs it: a log file or stdin, table or JSON lines, and
//! the summary of what is on the bus.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn decode(args: &[&str], stdin: Option<&str>) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .arg("decode")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut sin = child.stdin.take().unwrap();
    if let Some(text) = stdin {
        sin.write_all(text.as_bytes()).unwrap();
    }
    drop(sin);
    child.wait_with_output().unwrap()
}

const LOG: &str = "# a test log\n\
(1700000000.000100) can0 0CF029E2#00007D00007D0005\n\
(1700000000.000200) can0 0CF02980#00007D00007D0005\n\
this line is broken\n\
(1700000000.000300) can0 09F112CC#FF725AFF7FFF7FFD\n\
(1700000000.000400) can0 0CF00400#F0FF000000FFFFFF\n";

#[test]
fn jsonl_from_stdin_has_names_units_and_not_available() {
    let o = decode(&["-", "--format", "jsonl"], Some(LOG));
    assert!(o.status.success());
    let out = String::from_utf8(o.stdout).unwrap();
    let lines: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "{out}");
    assert_eq!(lines[0]["message"], "SSI2");
    assert_eq!(lines[0]["pgn"], 61481);
    assert_eq!(lines[0]["sa"], 0xE2);
    assert_eq!(lines[0]["sensor"], "inclinometer");
    assert_eq!(lines[0]["t_ns"], 1_700_000_000_000_100_000i64);
    assert_eq!(lines[0]["signals"]["pitch_deg"], 0.0);
    assert_eq!(lines[0]["signals"]["pitch_fom"], "functional");
    // The spoofed SSI2 is decoded (it is on the bus) but belongs to no sensor.
    assert_eq!(lines[1]["sensor"], serde_json::Value::Null);
    assert_eq!(lines[2]["signals"]["deviation_rad"], "not available");
    assert_eq!(lines[2]["signals"]["reference"], "magnetic");
    // The broken line is reported with its number and skipped.
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(err.contains("stdin:4: skipped"), "{err}");
}

#[test]
fn table_names_each_signal() {
    let o = decode(&["-"], Some(LOG));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(
        out.contains("SSI2") && out.contains("[inclinometer]") && out.contains("pitch_deg=0.0000"),
        "{out}"
    );
    assert!(
        out.contains("heading_rad=2.3154") && out.contains("variation_rad=not available"),
        "{out}"
    );
}

#[test]
fn summary_lists_pgns_sensors_and_what_is_missing() {
    let o = decode(&["-", "--summary"], Some(LOG));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(
        out.contains("6 lines: 4 frames, 1 comments, 0 blank, 1 bad"),
        "{out}"
    );
    assert!(out.contains("61481    0xE2        1  SSI2"), "{out}");
    assert!(
        out.contains("inclinometer") && out.contains("found"),
        "{out}"
    );
    assert!(out.contains("imu-rate") && out.contains("MISSING"), "{out}");
    // The spoofed SSI2 and the heading from 0xCC (the GNSS is configured at 0x1C).
    assert!(out.contains("other source addresses (ignored): 2"), "{out}");
    assert!(out.contains("slope sensor: found"), "{out}");
}

#[test]
fn missing_log_file_is_a_clear_error() {
    let o = decode(&["/nonexistent.log"], None);
    assert!(!o.status.success());
    assert!(
        String::from_utf8(o.stderr)
            .unwrap()
            .contains("/nonexistent.log: cannot open the log")
    );
}
