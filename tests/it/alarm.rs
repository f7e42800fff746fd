//! The overturn alarm through the daemon (issue #27, item 4): the countdown, the
//! `[alarm] command` with the event on its standard input and its exit logged, and the
//! cancel — root and the admin group only (a second local user is denied, tested as one).

use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

use crate::common;
use common::iox::Daemon;
use common::rig;

/// A script that keeps its standard input and arguments in `d` and exits `code`.
fn help_script(d: &std::path::Path, code: i32) -> std::path::PathBuf {
    let p = d.join("call-for-help.sh");
    std::fs::write(
        &p,
        format!(
            "#!/bin/sh\ncat > '{d}/event.json.part' && mv '{d}/event.json.part' '{d}/event.json'\necho \"$@\" > '{d}/args'\nexit {code}\n",
            d = d.display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    p
}

/// The overturn scenario of replay/ through rollwatchd (as fast as it reads): the alarm
/// is raised 2 s (of the log's time) after OVERTURNED, the command gets the event with
/// the place, and its exit status 3 is logged as a failure.
#[test]
fn the_alarm_command_gets_the_event_after_the_countdown_and_its_exit_is_logged() {
    let d = rig::test_dir("alarm-cmd");
    let prefix = rig::prefix("alarmcmd");
    let script = help_script(&d, 3);
    let cfg = rig::config(
        &d,
        &prefix,
        "",
        &format!(
            "[alarm]\ncountdown_s = 2\ncommand = [\"{}\", \"--farm\", \"north field\"]\n",
            script.display()
        ),
    );
    let log =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("replay/overturn-side-slope.log");
    let child = rig::rollwatchd_through_log(&cfg, &log, &[])
        .spawn()
        .unwrap();
    let out = rig::wait_at_most(child, Duration::from_secs(60));
    common::iox::remove_shm(&prefix);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("OVERTURN ALARM RAISED"), "{err}");
    assert!(
        err.contains("alarm command failed") && err.contains("3"),
        "{err}"
    );
    let event: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("event.json")).unwrap()).unwrap();
    assert_eq!(event["event"], "overturn");
    let lat = event["position"]["latitude_deg"].as_f64().unwrap();
    let lon = event["position"]["longitude_deg"].as_f64().unwrap();
    // The scenario's origin, 44.35 N 11.35 E, some 45 m north of it.
    assert!(
        (lat - 44.35).abs() < 0.001 && (lon - 11.35).abs() < 0.001,
        "{event}"
    );
    assert!(
        event["position"]["age_ms"].as_u64().unwrap() < 1000,
        "{event}"
    );
    let flags = event["status"]["flags"].to_string();
    assert!(flags.contains("OVERTURNED"), "{event}");
    assert_eq!(event["status"]["alarm_state"], 2);
    assert_eq!(
        std::fs::read_to_string(d.join("args")).unwrap().trim(),
        "--farm north field"
    );
}

/// The newest status of `rollwatch watch --json --once`.
fn watch(cfg: &std::path::Path) -> serde_json::Value {
    let o = rig::rollwatch(cfg, &["watch", "--json", "--once", "--wait", "3"])
        .output()
        .unwrap();
    serde_json::from_str(
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .last()
            .unwrap_or("{}"),
    )
    .unwrap_or_default()
}

/// A tractor lying at 70°: OVERTURNED, the countdown in the status; another local user's
/// cancel is denied (exit 77), root's is taken (exit 0), the status says cancelled, and
/// the command never runs.
#[test]
fn the_countdown_is_cancelled_by_root_and_not_by_another_user() {
    let d = rig::test_dir("alarm-cancel");
    let prefix = rig::prefix("alarmcan");
    let script = help_script(&d, 0);
    let cfg = rig::config(
        &d,
        &prefix,
        "",
        &format!(
            "[alarm]\ncountdown_s = 6\ncommand = [\"{}\"]\n",
            script.display()
        ),
    );
    let log = rig::steady_log(&d, "lying.log", 70.0, 90.0, 20.0);
    let daemon = Daemon::new(
        rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log.display())])
            .spawn()
            .unwrap(),
    );
    // The countdown: OVERTURNED, counting, seconds left.
    let end = Instant::now() + Duration::from_secs(10);
    let counting = loop {
        let s = watch(&cfg);
        if s["alarm_state"] == 1 {
            break s;
        }
        assert!(Instant::now() < end, "no countdown: {s}");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(
        counting["flags"].to_string().contains("OVERTURNED"),
        "{counting}"
    );
    let left = counting["alarm_remaining_ms"].as_u64().unwrap();
    assert!(left > 0 && left <= 6000, "{counting}");
    if let Some(user) = rig::TestUser::new("alarm") {
        let o = user.sh(&format!(
            "'{}' alarm cancel --config '{}'",
            env!("CARGO_BIN_EXE_rollwatch"),
            cfg.display()
        ));
        assert_eq!(
            o.status.code(),
            Some(77),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(String::from_utf8_lossy(&o.stderr).contains("admin group"));
        assert_eq!(watch(&cfg)["alarm_state"], 1, "still counting");
    }
    let o = rig::rollwatch(&cfg, &["alarm", "cancel"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(watch(&cfg)["alarm_state"], 3);
    // Nothing more to cancel: refused (75).
    let o = rig::rollwatch(&cfg, &["alarm", "cancel"]).output().unwrap();
    assert_eq!(o.status.code(), Some(75));
    // Past the countdown: the command never ran.
    std::thread::sleep(Duration::from_millis(6500));
    assert!(
        !d.join("event.json").exists(),
        "the cancelled alarm called for help"
    );
    let out = daemon.stop();
    common::iox::remove_shm(&prefix);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("overturn alarm cancelled"), "{err}");
    assert!(!err.contains("OVERTURN ALARM RAISED"), "{err}");
    // The overturn's event holds the cancel as an input, and replays to the bit with it.
    let l = rollwatch_io::event_file::list(&d.join("state/events"));
    assert_eq!(l.len(), 1, "{l:?}");
    let ev = rollwatch_io::event_file::read(&l[0].path).unwrap();
    use rollwatch_core::recorder::record::{Input, Record};
    assert!(
        ev.records.iter().any(|r| matches!(
            r,
            Record::Input {
                input: Input::CancelAlarm,
                ..
            }
        )),
        "no cancel recorded"
    );
    let o = rig::rollwatch(&cfg, &["events", "replay", "1"])
        .output()
        .unwrap();
    let t = rig::output_text(&o);
    assert!(
        o.status.success() && t.contains("identical to the bit"),
        "{t}"
    );
    assert!(t.contains("1 inputs"), "{t}");
}
