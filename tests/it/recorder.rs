//! The event recorder (issue #27, items 2, 3, 5, 6): the minute before every trigger and
//! `post_s` after its last, one file per event, read back by `rollwatch events`; through
//! the offline replay and the daemon; killed at random mid-event, on a full disk, a
//! read-only directory and beside a corrupt file.

use std::path::{Path, PathBuf};
use std::time::Duration;

use rollwatch_core::recorder::record::Record;
use rollwatch_io::event_file;

use crate::common;
use common::rig;

/// SSI2 at 100 Hz from `t0_s`: `ok_s` seconds on 10° (OK), then `danger_s` on 30° across
/// the slope (past β1 27.3°: DANGER).
fn ok_then_danger(d: &Path, name: &str, t0_s: f64, ok_s: f64, danger_s: f64) -> PathBuf {
    let mut log = String::new();
    let n = ((ok_s + danger_s) * 100.0) as usize;
    for i in 0..n {
        let t = i as f64 * 0.01;
        let beta = if t < ok_s { 10.0 } else { 30.0 };
        log += &common::ssi2_line(t0_s + t, beta, 90.0);
    }
    let p = d.join(name);
    std::fs::write(&p, log).unwrap();
    p
}

fn rollwatch(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .unwrap()
}

use crate::common::rig::output_text as text;

/// 70 s of OK then DANGER, through `replay --offline --events`: one event, locked, from
/// exactly 60 s before the trigger to the log's end; `events list`, `show`, `export`
/// (statuses as JSON lines, frames as a candump log, which unlocks it).
#[test]
fn the_offline_replay_writes_the_minute_before_a_danger_and_the_tools_read_it() {
    let d = rig::test_dir("rec-offline");
    let t0 = 1_700_000_000.0;
    let log = ok_then_danger(&d, "drive.log", t0, 70.0, 20.0);
    let events = d.join("events");
    let o = rollwatch(&[
        "replay",
        log.to_str().unwrap(),
        "--offline",
        "--out",
        d.join("t.csv").to_str().unwrap(),
        "--events",
        events.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("1 events"), "{}", text(&o));
    let l = event_file::list(&events);
    assert_eq!(l.len(), 1, "{l:?}");
    assert!(l[0].locked);
    let ev = event_file::read(&l[0].path).unwrap();
    assert_eq!(ev.trailing_bytes, 0);
    assert_eq!(ev.header["opened_by"], "danger");
    assert_eq!(ev.header["pre_held_s"], 60.0);
    assert_eq!(
        ev.header["meta"]["model"].as_str().map(|m| !m.is_empty()),
        Some(true)
    );
    let first = ev.records.first().unwrap().t_ns() as f64 / 1e9 - t0;
    let trigger = ev
        .records
        .iter()
        .find_map(|r| match r {
            Record::Trigger(t) => Some(t.t_ns as f64 / 1e9 - t0),
            _ => None,
        })
        .unwrap();
    assert!((trigger - 70.0).abs() < 0.05, "trigger at {trigger}");
    assert!(
        (first - (trigger - 60.0)).abs() < 0.011,
        "first record {first}, trigger {trigger}"
    );
    let frames = ev
        .records
        .iter()
        .filter(|r| matches!(r, Record::Frame(_)))
        .count();
    // 100 Hz from 10 s to 90 s.
    assert!((7_990..=8_010).contains(&frames), "{frames}");

    let dir = events.to_str().unwrap();
    let o = rollwatch(&["events", "--dir", dir, "list"]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("danger +60.0 s") && t.contains("locked"), "{t}");
    let o = rollwatch(&["events", "--dir", dir, "show", "1"]);
    assert!(
        text(&o).contains("\"opened_by\": \"danger\""),
        "{}",
        text(&o)
    );
    let o = rollwatch(&["events", "--dir", dir, "export", "1", "--format", "candump"]);
    assert!(o.status.success(), "{}", text(&o));
    let exported = String::from_utf8_lossy(&o.stdout);
    assert_eq!(exported.lines().count(), frames);
    // The frames exported are the log's from 10 s on, byte for byte in candump's form.
    let original = std::fs::read_to_string(&log).unwrap();
    let tail: Vec<&str> = original
        .lines()
        .skip(original.lines().count() - frames)
        .collect();
    let got: Vec<&str> = exported.lines().collect();
    assert_eq!(got, tail);
    assert!(text(&o).contains("unlocked"));
    assert!(!event_file::list(&events)[0].locked);
    let o = rollwatch(&["events", "--dir", dir, "export", "1", "--format", "jsonl"]);
    let rows: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(rows.iter().any(|r| r["level"] == "DANGER"));
    assert!(
        rows.iter()
            .all(|r| r["t_ns"].as_i64().unwrap() as f64 / 1e9 - t0 >= first - 1e-6)
    );
    // The investigator's picture: a chart with its trigger.
    let svg = d.join("event1.svg");
    let o = rollwatch(&[
        "events",
        "--dir",
        dir,
        "plot",
        "1",
        "--out",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let chart = std::fs::read_to_string(&svg).unwrap();
    assert!(
        chart.contains("danger") && chart.contains("margin to lift"),
        "the chart"
    );
    let o = rollwatch(&["events", "--dir", dir, "plot", "1", "--out", "x.txt"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    // A corrupt file beside it: named, the others still listed.
    std::fs::write(events.join("000009-0-mark.rwev"), b"not an event").unwrap();
    let o = rollwatch(&["events", "--dir", dir, "list"]);
    assert!(o.status.success());
    let t = text(&o);
    assert!(
        t.contains("unreadable")
            && t.contains("not a rollwatch event file")
            && t.contains("danger"),
        "{t}"
    );
}

/// The daemon (paced ×10): `rollwatch mark` opens an event (its note kept), a DANGER
/// later another; `rollwatch status` reports the recorder.
#[test]
fn the_daemon_records_a_mark_and_a_danger_as_two_events() {
    let d = rig::test_dir("rec-daemon");
    let prefix = rig::prefix("recdmn");
    let cfg = rig::config(&d, &prefix, "", "[recorder]\npost_s = 10\n");
    let log = ok_then_danger(&d, "drive.log", rig::now_s(), 60.0, 10.0);
    let daemon = common::iox::Daemon::new(
        rig::rollwatchd(
            &cfg,
            &[
                "--source",
                &format!("log:{}", log.display()),
                "--speed",
                "10",
            ],
        )
        .spawn()
        .unwrap(),
    );
    std::thread::sleep(Duration::from_millis(1500));
    let o = rig::rollwatch(&cfg, &["mark", "ditch", "at", "the", "headland"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let o = rig::rollwatch(&cfg, &["status", "--json"])
        .output()
        .unwrap();
    let st: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // 60 s × 112 KiB/s.
    assert_eq!(
        st["recorder"]["ring_bytes"].as_u64(),
        Some(6_881_280),
        "{st}"
    );
    std::thread::sleep(Duration::from_millis(6000));
    let o = rig::rollwatch(&cfg, &["status", "--json"])
        .output()
        .unwrap();
    let st: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(st["recorder"]["records_dropped"], 0, "{st}");
    assert_eq!(st["recorder"]["write_errors"], 0, "{st}");
    let out = daemon.stop();
    common::iox::remove_shm(&prefix);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("event recorder on"), "{err}");
    let l = event_file::list(&d.join("state/events"));
    assert_eq!(l.len(), 2, "{l:?}\n{err}");
    let mark = event_file::read(&l[0].path).unwrap();
    assert_eq!(mark.header["opened_by"], "mark");
    assert!(
        mark.records
            .iter()
            .any(|r| matches!(r, Record::Trigger(t) if t.text.as_str() == "ditch at the headland"))
    );
    assert!(!l[0].locked && l[1].locked);
    assert_eq!(
        event_file::read(&l[1].path).unwrap().header["opened_by"],
        "danger"
    );
    // Both replay through the core to the bit, heartbeats included (item 6).
    for id in ["1", "2"] {
        let o = rig::rollwatch(&cfg, &["events", "replay", id])
            .output()
            .unwrap();
        assert!(o.status.success(), "event {id}: {}", text(&o));
        assert!(text(&o).contains("identical to the bit"), "{}", text(&o));
        println!("{}", text(&o));
    }
}

/// SIGKILL at random points of an event, 100 times: every event file reads, up to its
/// last whole record; a torn record is never accepted (the reader stops before it).
#[test]
fn survives_sigkill_mid_event_every_file_reads_to_its_last_whole_record() {
    let d = rig::test_dir("rec-kill");
    let prefix = rig::prefix("reckill");
    let cfg = rig::config(&d, &prefix, "", "[recorder]\npre_s = 5\n");
    // DANGER from the first second: the event opens at once and is being written.
    let log = ok_then_danger(&d, "drive.log", rig::now_s(), 0.0, 120.0);
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let (mut files, mut records, mut cut) = (0, 0, 0);
    for run in 0..100 {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        let kill_after_ms = 700 + seed % 1300;
        let mut child = rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log.display())])
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(kill_after_ms));
        child.kill().unwrap();
        child.wait().unwrap();
        for e in event_file::list(&d.join("state/events")) {
            let ev = event_file::read(&e.path)
                .unwrap_or_else(|why| panic!("run {run} (killed at {kill_after_ms} ms): {why}"));
            // Whole records only: every one decodes, times never go back.
            assert!(
                ev.records
                    .windows(2)
                    .all(|w| w[1].t_ns() >= w[0].t_ns() || matches!(w[1], Record::Trigger(_)))
            );
            files += 1;
            records += ev.records.len();
            cut += usize::from(ev.trailing_bytes > 0);
            std::fs::remove_file(&e.path).unwrap();
            let _ = event_file::unlock(&e.path);
        }
    }
    common::iox::remove_shm(&prefix);
    println!(
        "100 kills: {files} event files read, {records} records, {cut} cut mid-record (the cut part refused)"
    );
    assert!(files >= 80, "{files} files");
}

/// A full disk and a read-only directory under the state directory: the write errors
/// are counted and warned, the daemon goes on to the end (exit 0), and what was written
/// reads up to its last whole record.
#[test]
fn survives_a_full_disk_and_a_read_only_event_directory_counted_and_goes_on() {
    let d = rig::test_dir("rec-full");
    let prefix = rig::prefix("recfull");
    let small = d.join("small");
    std::fs::create_dir_all(&small).unwrap();
    for (tag, mount) in [
        ("full", "mount -t tmpfs -o size=96k tmpfs '{s}' || exit 99"),
        (
            "ro",
            "mount -t tmpfs -o size=1m tmpfs '{s}' || exit 99; mkdir -p '{s}/events'; mount -o remount,ro '{s}' || exit 99",
        ),
    ] {
        let cfg = rig::Config::new(&d, &format!("{prefix}{tag}"))
            .no_state_dir()
            .daemon_extra(&format!(
                "[recorder]\ndir = \"{}/events\"\n",
                small.display()
            ))
            .write();
        // Paced ×20 (as fast as it reads, the recorder's queue drops most of the minute,
        // counted, and what is left may fit the small disk).
        let log = ok_then_danger(&d, "drive.log", 1_700_000_000.0, 65.0, 5.0);
        let script = format!(
            "{m}; '{bin}' --config '{cfg}' --source 'log:{log}' --speed 20 --exit-at-end; rc=$?; \
             cp -r '{s}/events' '{d}/copied-{tag}' 2>/dev/null; exit $rc",
            m = mount.replace("{s}", &small.display().to_string()),
            bin = env!("CARGO_BIN_EXE_rollwatchd"),
            cfg = cfg.display(),
            log = log.display(),
            s = small.display(),
            d = d.display(),
        );
        let out = rig::in_mount_namespace(&script, Duration::from_secs(60));
        common::iox::remove_shm(&format!("{prefix}{tag}"));
        let Some(out) = out else { return };
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{tag}: {err}");
        assert!(
            err.contains("event recorder: a write failed"),
            "{tag}: {err}"
        );
        for e in event_file::list(&d.join(format!("copied-{tag}"))) {
            let ev = event_file::read(&e.path).unwrap();
            assert!(!ev.records.is_empty() || ev.trailing_bytes > 0);
        }
    }
}
