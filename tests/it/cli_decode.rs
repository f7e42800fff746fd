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
    // Typed: a number or null, and why not in "unavailable"; degrees by default.
    assert_eq!(
        lines[2]["signals"]["deviation_deg"],
        serde_json::Value::Null
    );
    assert_eq!(lines[2]["unavailable"]["deviation_deg"], "not available");
    assert!((lines[2]["signals"]["heading_deg"].as_f64().unwrap() - 132.6626).abs() < 1e-3);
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
        out.contains("heading_deg=132.6626") && out.contains("variation_deg=not available"),
        "{out}"
    );
    // SI on request.
    let o = decode(&["-", "--si"], Some(LOG));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(
        out.contains("heading_rad=2.3154") && out.contains("pitch_rad=0.0000"),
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
    assert!(
        // One frame each: no rate ("-" in the rate column).
        out.contains("61481   0x0F029  0xE2        1         -  SSI2"),
        "{out}"
    );
    assert!(
        out.contains(
            "61444   0x0F004  0x00        1         -  EEC1 electronic engine controller 1 (not decoded)"
        ),
        "{out}"
    );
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

/// What `candump can0` prints on a terminal (no timestamps) is read, and the output says
/// the frames had none.
#[test]
fn candumps_terminal_output_is_read_and_said_to_have_no_timestamps() {
    let text = "  can0  0CF029E2   [8]  00 00 7D 00 00 7D 00 05\n  can0  18FEF100   [8]  FF 00 FF FF FF FF FF FF\n";
    let o = decode(&["-", "--format", "jsonl"], Some(text));
    assert!(o.status.success());
    let out = String::from_utf8(o.stdout).unwrap();
    let v: serde_json::Value = serde_json::from_str(out.lines().next().unwrap()).unwrap();
    assert_eq!(v["message"], "SSI2");
    assert_eq!(v["t_ns"], serde_json::Value::Null);
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(err.contains("2 frames without timestamps"), "{err}");
    let o = decode(&["-"], Some(text));
    assert!(String::from_utf8(o.stdout).unwrap().starts_with("- can0"));
}

/// A file that is not a candump log (here random bytes) stops after a run of bad lines,
/// with a clear error and exit 65, instead of "0 frames, 80 568 bad lines".
#[test]
fn a_binary_file_stops_with_a_clear_error() {
    let f = std::env::temp_dir().join(format!("rw-decode-bin-{}", std::process::id()));
    let mut bytes = vec![0u8; 200_000];
    let mut x = 0x2545_F491_u32;
    for b in bytes.iter_mut() {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        *b = x as u8;
    }
    std::fs::write(&f, bytes).unwrap();
    let o = decode(&[f.to_str().unwrap()], None);
    assert_eq!(o.status.code(), Some(65));
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(err.contains("not a candump log"), "{err}");
}

/// The summary as one JSON object; on the NMEA 2000 recording it names what on the bus
/// could serve the roles the configuration's sensors do not fill.
#[test]
fn summary_in_json_and_what_on_the_bus_could_serve() {
    let log = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/real-logs/nmea2000-heading-attitude.candump.log"
    );
    if !std::path::Path::new(log).exists() {
        assert!(
            std::env::var("CI").is_err(),
            "shared/real-logs is needed in CI"
        );
        return;
    }
    let o = decode(&[log, "--summary", "--format", "jsonl"], None);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let incl = &v["roles"]["inclination"];
    assert_eq!(incl["found"], false);
    assert_eq!(incl["seen_on_the_bus"][0]["message"], "N2K_127257");
    assert_eq!(incl["seen_on_the_bus"][0]["sa"], 0xCC);
    let o = decode(&[log, "--summary"], None);
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(
        out.contains(
            "[[sensor]] role = \"inclination\", message = \"N2K_127257\", source_address = 0xCC"
        ),
        "{out}"
    );
}

/// `rollwatch decode` with a terminal on standard input says it reads standard input.
#[test]
fn decode_on_a_terminal_says_it_reads_standard_input() {
    let ok = Command::new("script").arg("--version").output().is_ok();
    if !ok {
        assert!(
            std::env::var("CI").is_err(),
            "script (util-linux) is needed in CI"
        );
        return;
    }
    let o = Command::new("script")
        .args(["-qec"])
        .arg(format!(
            "timeout 1 {} decode",
            env!("CARGO_BIN_EXE_rollwatch")
        ))
        .arg("/dev/null")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("reading a candump log from standard input"),
        "{out}"
    );
}
