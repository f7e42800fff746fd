//! Trust at rollwatch's boundaries: no client shows an OK that this daemon did not just
//! compute. Each test is an attack or an accident tried as a local user would try it —
//! a stepped clock, a killed daemon, a second daemon, a foreign publisher, a planted
//! envelope, a damaged iceoryx2 file — and one row of README's "What it survives" table
//! (tests/it/survives_matrix.rs keeps the two in step).

use crate::common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::iox::{Daemon, node, remove_shm, status_subscriber};
use common::rig;
use rollwatch_core::status::StabilityStatus;

/// Lines of a child's stdout as they arrive, with their arrival time.
fn lines_of(child: &mut std::process::Child) -> mpsc::Receiver<(Instant, String)> {
    let out = child.stdout.take().expect("stdout piped");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for l in BufReader::new(out).lines() {
            let Ok(l) = l else { break };
            if tx.send((Instant::now(), l)).is_err() {
                break;
            }
        }
    });
    rx
}

fn collect_for(rx: &mpsc::Receiver<(Instant, String)>, d: Duration) -> Vec<(Instant, String)> {
    let end = Instant::now() + d;
    let mut got = vec![];
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        match rx.recv_timeout(left) {
            Ok(l) => got.push(l),
            Err(mpsc::RecvTimeoutError::Timeout) => break,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    got
}

/// `rollwatch watch` keeps no stale OK: once rollwatchd is gone (SIGKILL) it prints FAULT
/// lines, again and again while the silence lasts — with its wall clock stepped back two
/// hours after the kill (libfaketime), as a GNSS or NTP correction would.
#[test]
fn survives_daemon_killed_and_clock_stepped_back_watch_prints_fault_not_a_stale_ok() {
    let Some(lib) = rig::libfaketime() else {
        return;
    };
    let d = rig::test_dir("watch");
    let prefix = rig::prefix("w");
    let cfg = rig::config(&d, &prefix, "", "");
    let log = rig::steady_log(&d, "steady.log", 12.0, 90.0, 20.0);
    let offset = d.join("faketime");
    std::fs::write(&offset, "+0\n").unwrap();
    let mut daemon = Daemon::new(
        rig::rollwatchd(
            &cfg,
            &["--source", &format!("log:{}", log.display()), "--loop"],
        )
        .spawn()
        .unwrap(),
    );
    let mut watch = rig::rollwatch(&cfg, &["watch", "--all", "--wait", "20"]);
    rig::with_faketime(&mut watch, lib, &offset);
    let mut watch = watch.stdout(Stdio::piped()).spawn().unwrap();
    let rx = lines_of(&mut watch);
    let first = rx
        .recv_timeout(Duration::from_secs(20))
        .expect("a first status line");
    let first: Vec<_> = std::iter::once(first)
        .chain(collect_for(&rx, Duration::from_secs(1)))
        .collect();
    assert!(
        first.iter().filter(|(_, l)| l.starts_with("OK")).count() >= 20,
        "live OK lines first: {first:?}"
    );
    unsafe { libc::kill(daemon.id() as i32, libc::SIGKILL) };
    daemon.child().wait().unwrap();
    let killed = Instant::now();
    std::fs::write(&offset, "-2h\n").unwrap();
    let after = collect_for(&rx, Duration::from_millis(3500));
    let _ = watch.kill();
    let _ = watch.wait();
    let faults: Vec<_> = after
        .iter()
        .filter(|(_, l)| l.starts_with("FAULT") && l.contains("no data from rollwatchd for"))
        .collect();
    println!("after the kill: {after:?}");
    assert!(
        faults.len() >= 2,
        "FAULT lines repeated while stale: {after:?}"
    );
    let first_fault_ms = (faults[0].0 - killed).as_secs_f64() * 1e3;
    assert!(
        first_fault_ms < 1000.0 + 700.0,
        "first FAULT line {first_fault_ms:.0} ms after the kill"
    );
    // Nothing but FAULT once the last in-flight sample is out.
    for (t, l) in &after {
        if *t > killed + Duration::from_millis(200) {
            assert!(l.starts_with("FAULT"), "after the kill: {l}");
        }
    }
    remove_shm(&prefix);
}

/// Statuses received within `d`, with the publisher each came from.
fn receive_from(sub: &common::iox::StatusSubscriber, d: Duration) -> Vec<(u128, StabilityStatus)> {
    let end = Instant::now() + d;
    let mut got = vec![];
    while Instant::now() < end {
        while let Some(s) = sub.receive().unwrap() {
            got.push((s.header().publisher_id().value(), s.0));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    got
}

/// A second rollwatchd on the same iceoryx2 prefix refuses to start (exit 73, naming the
/// first) instead of publishing a second stream beside it; the first runs on untouched.
#[test]
fn survives_a_second_daemon_refuses_to_start_and_the_first_keeps_publishing() {
    let d = rig::test_dir("second");
    let prefix = rig::prefix("s");
    let cfg = rig::config(&d, &prefix, "", "");
    let root = env!("CARGO_MANIFEST_DIR");
    let first = Daemon::new(
        rig::rollwatchd(
            &cfg,
            &[
                "--source",
                &format!("log:{root}/replay/contour-15.log"),
                "--loop",
            ],
        )
        .spawn()
        .unwrap(),
    );
    let node = node(&prefix);
    let sub = status_subscriber(&node);
    assert!(receive_from(&sub, Duration::from_secs(2)).len() > 50);
    let second = rig::rollwatchd(
        &cfg,
        &[
            "--source",
            &format!("log:{root}/replay/downhill-25.log"),
            "--loop",
        ],
    )
    .spawn()
    .unwrap();
    let mut second = Daemon::new(second);
    let started = Instant::now();
    let mut during = vec![];
    let status = loop {
        during.extend(receive_from(&sub, Duration::from_millis(50)));
        if let Some(st) = second.child().try_wait().unwrap() {
            break st;
        }
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the second daemon is still running"
        );
    };
    let mut err = String::new();
    std::io::Read::read_to_string(second.child().stderr.as_mut().unwrap(), &mut err).unwrap();
    println!("second daemon: {status:?}: {err}");
    assert_eq!(status.code(), Some(73), "{err}");
    assert!(
        err.contains("already running") && err.contains(&format!("pid {}", first.id())),
        "{err}"
    );
    during.extend(receive_from(&sub, Duration::from_secs(1)));
    let publishers: std::collections::BTreeSet<_> = during.iter().map(|(p, _)| *p).collect();
    assert_eq!(publishers.len(), 1, "one publisher only");
    assert!(
        during
            .iter()
            .all(|(_, s)| s.beta_deg.is_nan() || (s.beta_deg - 15.0).abs() < 2.0),
        "only the first daemon's 15° scenario"
    );
    assert!(during.len() > 50, "the first daemon keeps publishing");
    let out = first.stop();
    assert!(out.status.success());
    drop(sub);
    drop(node);
    remove_shm(&prefix);
}

/// Another process of the daemon's user tries to publish OK on the status service with
/// the official Python bindings: it cannot get a publisher, and subscribers see the
/// daemon's samples only.
#[test]
fn survives_a_foreign_python_publisher_cannot_publish_on_the_status_service() {
    let d = rig::test_dir("pyforeign");
    let prefix = rig::prefix("p");
    let cfg = rig::config(&d, &prefix, "", "");
    let log = rig::steady_log(&d, "danger.log", 30.0, 90.0, 20.0);
    let daemon = Daemon::new(
        rig::rollwatchd(
            &cfg,
            &["--source", &format!("log:{}", log.display()), "--loop"],
        )
        .spawn()
        .unwrap(),
    );
    let node = node(&prefix);
    let sub = status_subscriber(&node);
    assert!(!receive_from(&sub, Duration::from_millis(500)).is_empty());
    let script = format!(
        r#"
import sys, ctypes
sys.path.insert(0, "{root}/include/python")
import iceoryx2 as iox2
from rollwatch_status import StabilityStatus, rollwatch_config
config = rollwatch_config("{prefix}")
node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
service = node.service_builder(iox2.ServiceName.new("rollwatch/status")).publish_subscribe(StabilityStatus).open()
try:
    publisher = service.publisher_builder().create()
except Exception as e:
    print("refused:", type(e).__name__, e)
    sys.exit(0)
sent = 0
for i in range(200):
    s = publisher.loan_uninit()
    v = StabilityStatus()
    v.version = 2
    v.level = 0
    v.margin1_deg = 25.0
    v.sequence = 10**9 + i
    s = s.write_payload(v)
    s.send()
    sent += 1
print("published", sent)
"#,
        root = env!("CARGO_MANIFEST_DIR"),
    );
    let py = Command::new("python3")
        .args(["-c", &script])
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&py.stdout).to_string() + &String::from_utf8_lossy(&py.stderr);
    println!("python: {text}");
    assert!(py.status.success(), "{text}");
    assert!(
        text.contains("refused:"),
        "a second publisher was created: {text}"
    );
    let got = receive_from(&sub, Duration::from_millis(500));
    let publishers: std::collections::BTreeSet<_> = got.iter().map(|(p, _)| *p).collect();
    assert_eq!(publishers.len(), 1);
    assert!(
        got.iter().all(|(_, s)| s.level >= 3),
        "the daemon's DANGER only"
    );
    let out = daemon.stop();
    assert!(out.status.success());
    drop(sub);
    drop(node);
    remove_shm(&prefix);
}

/// rollwatchd's iceoryx2 management file damaged by another user (it is world-writable
/// in a shared /dev/shm): the daemon cannot start, and says which file blocks it and who
/// owns it.
#[test]
fn survives_a_damaged_iceoryx2_management_file_the_daemon_names_it_and_its_owner() {
    let d = rig::test_dir("mgmt");
    let prefix = rig::prefix("m");
    let cfg = rig::config(&d, &prefix, "", "");
    // The file exists once a node of this prefix has run.
    drop(node(&prefix));
    let mgmt: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy().to_string();
            n.starts_with(&prefix) && n.ends_with(".global_mgmt")
        })
        .collect();
    assert_eq!(mgmt.len(), 1, "{mgmt:?}");
    let file = &mgmt[0];
    // Another user (uid 65534) overwrites it, as its mode 0666 allows.
    std::fs::write(file, [0xA5u8; 16]).unwrap();
    std::os::unix::fs::chown(file, Some(65534), Some(65534)).unwrap();
    let out = rig::rollwatchd(&cfg, &["--source", "log:-"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    println!("{:?}: {err}", out.status);
    assert!(!out.status.success());
    assert_ne!(out.status.code(), Some(101), "no panic: {err}");
    assert!(
        err.contains(&file.display().to_string()),
        "names the file: {err}"
    );
    assert!(err.contains("uid 65534"), "names its owner: {err}");
    assert!(err.contains("0666"), "names its mode: {err}");
    remove_shm(&prefix);
}

/// The sprayer's envelope cached on disk with every limit raised 60 % and its checksum
/// recomputed: the daemon never uses it; its limits are the solver's.
#[test]
fn survives_a_planted_envelope_cache_limits_come_from_the_solver() {
    let d = rig::test_dir("planted");
    let prefix = rig::prefix("c");
    let cache = d.join("cache");
    let cfg_path = rig::config(
        &d,
        &prefix,
        "model = \"B\"\nactive_implement = \"sprayer\"",
        &format!("cache_dir = \"{}\"", cache.display()),
    );
    let text =
        std::fs::read_to_string(&cfg_path)
            .unwrap()
            .replacen("active_implement = \"none\"", "", 1);
    std::fs::write(&cfg_path, text).unwrap();
    let cfg = rollwatch_io::config::load(&cfg_path).unwrap();
    let req = rollwatch_core::envelope::EnvelopeRequest {
        model: cfg.model,
        implement: Some("sprayer".into()),
        ..Default::default()
    };
    let honest = rollwatch_core::envelope::Envelope::generate(&cfg, &req).unwrap();
    let planted = raised_blob(&honest.to_cbor(), 1.6);
    let forged =
        rollwatch_core::envelope::Envelope::from_cbor(&planted).expect("a well-formed blob");
    assert!(forged.limits_at(90.0).beta1_deg > honest.limits_at(90.0).beta1_deg + 10.0);
    std::fs::create_dir_all(&cache).unwrap();
    std::fs::write(
        cache.join(format!("envelope-{}.cbor", honest.input_hash_hex())),
        &planted,
    )
    .unwrap();
    let log = rig::steady_log(&d, "side.log", 20.0, 90.0, 20.0);
    let daemon = Daemon::new(
        rig::rollwatchd(&cfg_path, &["--source", &format!("log:{}", log.display())])
            .spawn()
            .unwrap(),
    );
    let node = node(&prefix);
    let sub = status_subscriber(&node);
    let got = receive_from(&sub, Duration::from_secs(1));
    let live: Vec<_> = got
        .iter()
        .filter(|(_, s)| s.beta1_deg.is_finite())
        .collect();
    assert!(live.len() > 20);
    for (_, s) in live {
        assert_eq!(s.implement, 1, "the sprayer");
        let want = honest.limits_at(s.sigma_eff_deg).beta1_deg;
        assert!(
            (s.beta1_deg - want).abs() < 1e-9,
            "β1 {} at σ_eff {}: the solver says {want}",
            s.beta1_deg,
            s.sigma_eff_deg
        );
    }
    let out = daemon.stop();
    assert!(out.status.success());
    drop(sub);
    drop(node);
    remove_shm(&prefix);
}

/// `blob` with every limit multiplied by `factor` (kept below 90°) and its body checksum
/// recomputed: what someone who can write the cache directory can plant.
fn raised_blob(blob: &[u8], factor: f64) -> Vec<u8> {
    use ciborium::Value;
    use sha2::Digest;
    let mut file: Value = ciborium::from_reader(blob).unwrap();
    let entries = file.as_map_mut().unwrap();
    let body_bytes = entries
        .iter()
        .find(|(k, _)| k.as_text() == Some("body"))
        .unwrap()
        .1
        .as_bytes()
        .unwrap()
        .clone();
    let mut body: Value = ciborium::from_reader(body_bytes.as_slice()).unwrap();
    for (k, v) in body.as_map_mut().unwrap() {
        if matches!(k.as_text(), Some("beta1_deg" | "beta2_deg")) {
            for x in v.as_array_mut().unwrap() {
                let f = x.as_float().unwrap();
                *x = Value::Float((f * factor).min(89.0));
            }
        }
    }
    let mut new_body = vec![];
    ciborium::into_writer(&body, &mut new_body).unwrap();
    let sum = sha2::Sha256::digest(&new_body).to_vec();
    for (k, v) in entries.iter_mut() {
        match k.as_text() {
            Some("body") => *v = Value::Bytes(new_body.clone()),
            Some("body_sha256") => *v = Value::Bytes(sum.clone()),
            _ => {}
        }
    }
    let mut out = vec![];
    ciborium::into_writer(&file, &mut out).unwrap();
    out
}

/// What `rollwatch implement set NAME` (as `uid`, `gid`, `groups`) answered.
fn set_implement(
    cfg: &std::path::Path,
    name: &str,
    user: Option<(u32, u32, &[u32])>,
) -> std::process::Output {
    let mut c = rig::rollwatch(cfg, &["implement", "set", name]);
    if let Some((uid, gid, groups)) = user {
        rig::as_user(&mut c, uid, gid, groups);
    }
    c.output().unwrap()
}

use crate::common::rig::output_text as text;

/// The newest status that arrives within `d`.
fn newest(sub: &common::iox::StatusSubscriber, d: Duration) -> StabilityStatus {
    receive_from(sub, d).last().expect("a status").1
}

/// The newest `implement` that `rollwatch watch --json` printed within `d`.
fn watched_implement(rx: &mpsc::Receiver<(Instant, String)>, d: Duration) -> u64 {
    let lines = collect_for(rx, d);
    let last = lines.last().expect("status lines");
    let v: serde_json::Value = serde_json::from_str(&last.1).unwrap();
    v["implement"].as_u64().expect("an implement")
}

/// The daemon runs as an ordinary user (nobody), like rollwatchd under its unit; so do
/// the display and every other client of its shared memory (iceoryx2's files are the
/// owner's only). A process of that user that is not in the admin group cannot switch
/// the implement (on the sprayer scenario a switch to "none" turned 317 of 1023 DANGER
/// statuses into OK); a member can, logged with its uid and pid; a no-op and a second
/// switch within a second are refused; the counters say so.
#[test]
fn survives_the_daemons_own_user_cannot_loosen_the_limits_only_the_admin_group_switches() {
    if !rig::is_root() {
        return;
    }
    const NOBODY: u32 = 65534;
    const USERS: u32 = 100;
    let d = rig::test_dir("auth");
    let prefix = rig::prefix("a");
    let iox = d.join("iox");
    std::fs::create_dir_all(&iox).unwrap();
    // The daemon's user's own, closed to others (rollwatch refuses any other).
    std::fs::set_permissions(&iox, std::os::unix::fs::PermissionsExt::from_mode(0o700)).unwrap();
    let cfg = rig::config(
        &d,
        &prefix,
        "model = \"B\"",
        &format!(
            "admin_group = \"users\"\niceoryx2_root_path = \"{}/\"",
            iox.display()
        ),
    );
    let text_cfg = std::fs::read_to_string(&cfg).unwrap().replacen(
        "active_implement = \"none\"",
        "active_implement = \"sprayer\"",
        1,
    );
    std::fs::write(&cfg, text_cfg).unwrap();
    let log = rig::steady_log(&d, "steady.log", 12.0, 90.0, 30.0);
    rig::chown_tree(&d, NOBODY, NOBODY);
    let mut daemon = rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log.display())]);
    rig::as_user(&mut daemon, NOBODY, NOBODY, &[]);
    let daemon = Daemon::new(daemon.spawn().unwrap());
    let mut watch = rig::rollwatch(&cfg, &["watch", "--json", "--all", "--wait", "20"]);
    rig::as_user(&mut watch, NOBODY, NOBODY, &[]);
    let mut watch = watch.stdout(Stdio::piped()).spawn().unwrap();
    let rx = lines_of(&mut watch);
    rx.recv_timeout(Duration::from_secs(20))
        .expect("a status line");
    assert_eq!(
        watched_implement(&rx, Duration::from_millis(300)),
        1,
        "the sprayer"
    );

    // The daemon's own user, not an admin: denied, nothing changes.
    let o = set_implement(&cfg, "none", Some((NOBODY, NOBODY, &[])));
    println!("non-admin: {:?} {}", o.status, text(&o));
    assert_eq!(o.status.code(), Some(77), "{}", text(&o));
    assert!(
        text(&o).contains("denied") && text(&o).contains("uid 65534"),
        "{}",
        text(&o)
    );
    assert_eq!(watched_implement(&rx, Duration::from_millis(300)), 1);

    // A member of the admin group: switched.
    let o = set_implement(&cfg, "none", Some((NOBODY, NOBODY, &[USERS])));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(watched_implement(&rx, Duration::from_millis(300)), 0);
    // A no-op, and another switch within the second: refused.
    let o = set_implement(&cfg, "none", Some((NOBODY, NOBODY, &[USERS])));
    assert_eq!(o.status.code(), Some(75), "{}", text(&o));
    assert!(text(&o).contains("already active"), "{}", text(&o));
    let o = set_implement(&cfg, "sprayer", Some((NOBODY, NOBODY, &[USERS])));
    assert_eq!(o.status.code(), Some(75), "{}", text(&o));
    assert!(text(&o).contains("too soon"), "{}", text(&o));
    let o = set_implement(&cfg, "plough", None);
    assert_eq!(o.status.code(), Some(64), "{}", text(&o));

    let mut st = rig::rollwatch(&cfg, &["status", "--json"]);
    rig::as_user(&mut st, NOBODY, NOBODY, &[]);
    let st = st.output().unwrap();
    let v: serde_json::Value =
        serde_json::from_slice(&st.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&st)));
    assert_eq!(v["switches"], 1);
    assert_eq!(v["switches_denied"], 1);
    assert_eq!(v["switches_refused"], 3);
    assert_eq!(v["last_switch"]["uid"], NOBODY);
    let _ = watch.kill();
    let _ = watch.wait();
    let out = daemon.stop();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    assert!(
        log.contains("active implement switched") && log.contains("uid=65534"),
        "{log}"
    );
    assert!(log.contains("implement switch denied"), "{log}");
    remove_shm(&prefix);
}

/// `implement set sprayer`, then a restart: the daemon comes back with the sprayer (the
/// choice was stored atomically in its state directory) and the switch was announced on
/// the event service. A stored choice the configuration no longer knows is not used.
#[test]
fn survives_a_restart_the_implement_choice_is_kept() {
    let d = rig::test_dir("persist");
    let prefix = rig::prefix("k");
    let cfg = rig::config(&d, &prefix, "", "");
    let log = rig::steady_log(&d, "steady.log", 12.0, 90.0, 30.0);
    let start = || {
        Daemon::new(
            rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log.display())])
                .spawn()
                .unwrap(),
        )
    };
    let daemon = start();
    let node = node(&prefix);
    let sub = status_subscriber(&node);
    let event = node
        .service_builder(&"rollwatch/status".try_into().unwrap())
        .event()
        .open()
        .unwrap()
        .listener_builder()
        .create()
        .unwrap();
    assert_eq!(newest(&sub, Duration::from_millis(500)).implement, 0);
    event.try_wait(|_| {}).unwrap();
    let o = set_implement(&cfg, "sprayer", None);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(newest(&sub, Duration::from_millis(300)).implement, 1);
    let mut ids = vec![];
    event.try_wait(|a| ids.push(a.id.as_value())).unwrap();
    assert!(
        ids.contains(&rollwatch_ipc::services::event_id::IMPLEMENT_SWITCHED),
        "the switch is announced: {ids:?}"
    );
    let stored = std::fs::read_to_string(d.join("state/active-implement.toml")).unwrap();
    assert!(
        stored.contains("active_implement = \"sprayer\""),
        "{stored}"
    );
    assert!(daemon.stop().status.success());
    receive_from(&sub, Duration::from_millis(100));

    let daemon = start();
    let s = receive_from(&sub, Duration::from_secs(2));
    let after: Vec<_> = s.iter().filter(|(_, s)| s.beta1_deg.is_finite()).collect();
    assert!(!after.is_empty(), "the restarted daemon publishes");
    assert!(
        after.iter().all(|(_, s)| s.implement == 1),
        "restarted with the sprayer"
    );
    let out = daemon.stop();
    assert!(String::from_utf8_lossy(&out.stderr).contains("active implement restored"));
    receive_from(&sub, Duration::from_millis(100));

    // A choice the configuration does not know (renamed since): the configuration's.
    std::fs::write(
        d.join("state/active-implement.toml"),
        "active_implement = \"plough\"\nswitched_by_uid = 0\nswitched_by_pid = 1\n\
         switched_at_unix_s = 0\n",
    )
    .unwrap();
    let daemon = start();
    let s = receive_from(&sub, Duration::from_secs(2));
    assert!(s.iter().any(|(_, s)| s.beta1_deg.is_finite()));
    assert!(s.iter().all(|(_, s)| s.implement == 0));
    let out = daemon.stop();
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("stored implement not used"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    drop(sub);
    drop(node);
    remove_shm(&prefix);
}

/// Four clients hammer the control socket for 5 s — connect, send a switch, hang up, as
/// fast as they can — and one more asks and waits for each answer, while the daemon
/// publishes: at most one switch a second is made, every other request is refused or
/// closed (and counted), and the status stream keeps its rhythm.
#[test]
fn survives_a_flood_of_switch_requests_rate_limited_and_the_statuses_keep_coming() {
    let d = rig::test_dir("flood");
    let prefix = rig::prefix("f");
    let cfg = rig::config(&d, &prefix, "", "");
    let log = rig::steady_log(&d, "steady.log", 12.0, 90.0, 30.0);
    let daemon = Daemon::new(
        rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log.display())])
            .spawn()
            .unwrap(),
    );
    let node = node(&prefix);
    let sub = status_subscriber(&node);
    assert!(!receive_from(&sub, Duration::from_millis(300)).is_empty());
    let sock = d.join("control.sock");
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let hammers: Vec<_> = (0..4)
        .map(|k| {
            let (sock, stop) = (sock.clone(), stop.clone());
            std::thread::spawn(move || {
                use std::io::Write as _;
                let mut sent = 0u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    let name = if (sent + k) % 2 == 0 {
                        "none"
                    } else {
                        "sprayer"
                    };
                    if let Ok(mut c) = std::os::unix::net::UnixStream::connect(&sock) {
                        let _ = c.write_all(format!("set {name}\n").as_bytes());
                        sent += 1;
                    }
                }
                sent
            })
        })
        .collect();
    let flooders: Vec<_> = (0..1)
        .map(|k| {
            let (sock, stop) = (sock.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut answers = std::collections::BTreeMap::<String, u64>::new();
                let mut i = 0u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    let name = if (i + k) % 2 == 0 { "none" } else { "sprayer" };
                    let a = rollwatchd::control_socket::request(
                        &sock,
                        &format!("set {name}"),
                        Duration::from_secs(1),
                    );
                    let word = match a {
                        Ok(a) => a.split(' ').next().unwrap_or("").to_string(),
                        Err(e) => format!("no answer: {e:?}"),
                    };
                    *answers.entry(word).or_default() += 1;
                    i += 1;
                }
                answers
            })
        })
        .collect();
    let t0 = Instant::now();
    let mut got = vec![];
    let mut cpu0 = None;
    while t0.elapsed() < Duration::from_secs(5) {
        if cpu0.is_none() {
            cpu0 = Some(cpu_ticks(daemon.id()));
        }
        while let Some(s) = sub.receive().unwrap() {
            // The daemon's own send time (CLOCK_MONOTONIC): a gap is the daemon's, not
            // this busy test process's scheduling.
            got.push((s.publish_mono_ns, s.sequence));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let cpu_s = (cpu_ticks(daemon.id()) - cpu0.unwrap()) as f64 / 100.0;
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let hammered: u64 = hammers.into_iter().map(|h| h.join().unwrap()).sum();
    let mut answers = std::collections::BTreeMap::<String, u64>::new();
    for f in flooders {
        for (k, v) in f.join().unwrap() {
            *answers.entry(k).or_default() += v;
        }
    }
    let max_gap_ms = got
        .windows(2)
        .map(|w| (w[1].0 - w[0].0) as f64 * 1e-6)
        .fold(0.0, f64::max);
    let total: u64 = answers.values().sum::<u64>() + hammered;
    println!(
        "flood: {total} requests in 5 s ({hammered} not waiting for an answer; the waiting \
         client's answers {answers:?}); {} statuses, largest gap {max_gap_ms:.1} ms; daemon \
         CPU {:.0} %",
        got.len(),
        cpu_s / 5.0 * 100.0
    );
    assert!(total > 5000, "a flood: {total} requests");
    let answered: u64 = answers
        .iter()
        .filter(|(k, _)| !k.starts_with("no answer"))
        .map(|(_, v)| v)
        .sum();
    assert!(answered > 0, "the waiting client is answered: {answers:?}");
    // 100 frames a second go on: the loop is never held by the control socket.
    assert!(got.len() > 400, "{} statuses in 5 s", got.len());
    assert!(max_gap_ms < 250.0, "largest gap {max_gap_ms:.1} ms");
    let st = rig::rollwatch(&cfg, &["status", "--json"])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    let switches = v["switches"].as_u64().unwrap();
    assert!(
        (1..=6).contains(&switches),
        "one switch a second at most: {switches}"
    );
    let counted = v["switches_refused"].as_u64().unwrap() + v["control_dropped"].as_u64().unwrap();
    assert!(counted > 0, "refusals counted: {v}");
    assert!(daemon.stop().status.success());
    drop(sub);
    drop(node);
    remove_shm(&prefix);
}

/// utime + stime of a process, clock ticks.
fn cpu_ticks(pid: u32) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let after = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = after.split(' ').collect();
    f[11].parse::<u64>().unwrap() + f[12].parse::<u64>().unwrap()
}

/// A status service rollwatchd did not make: published by `publishers` publishers, each
/// sending its own contiguous stream of `levels`, stamped now.
struct Squatter {
    _node: iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    publishers: Vec<
        iceoryx2::port::publisher::Publisher<
            iceoryx2::prelude::ipc::Service,
            rollwatch_ipc::services::StatusSample,
            (),
        >,
    >,
    notifier: iceoryx2::port::notifier::Notifier<iceoryx2::prelude::ipc::Service>,
    sequence: Vec<u64>,
}

impl Squatter {
    fn new(prefix: &str, publishers: usize) -> Squatter {
        let node = node(prefix);
        let name: iceoryx2::prelude::ServiceName = "rollwatch/status".try_into().unwrap();
        let service = node
            .service_builder(&name)
            .publish_subscribe::<rollwatch_ipc::services::StatusSample>()
            .history_size(1)
            .subscriber_max_buffer_size(16)
            .max_publishers(publishers)
            .create()
            .unwrap();
        let notifier = node
            .service_builder(&name)
            .event()
            .create()
            .unwrap()
            .notifier_builder()
            .create()
            .unwrap();
        let publishers = (0..publishers)
            .map(|_| service.publisher_builder().create().unwrap())
            .collect();
        Squatter {
            _node: node,
            publishers,
            notifier,
            sequence: vec![0; 2],
        }
    }

    /// Publisher `k` sends a status of `level` with the next sequence number + `skip`.
    fn send(&mut self, k: usize, level: u8, skip: u64) {
        use iceoryx2::prelude::EventId;
        let mut a = rollwatch_core::monitor::Monitor::blind_assessment();
        a.level = match level {
            0 => rollwatch_core::monitor::Level::Ok,
            _ => rollwatch_core::monitor::Level::Danger,
        };
        a.margin1_deg = if level == 0 { 25.0 } else { -1.7 };
        self.sequence[k] += 1 + skip;
        let mut s = StabilityStatus::from_assessment(
            &a,
            rollwatch_core::vehicle::ModelKind::B,
            0,
            0,
            self.sequence[k],
            rollwatch_io::clock::wall_ns(),
            rollwatch_io::clock::wall_ns(),
        );
        s.publish_mono_ns = rollwatch_io::clock::monotonic_ns();
        self.publishers[k]
            .send_copy(rollwatch_ipc::services::StatusSample(s))
            .unwrap();
        let _ = self.notifier.notify_with_custom_event_id(EventId::new(0));
    }
}

/// JSON lines `rollwatch watch --json` prints while `feed` runs for about `ms`.
fn watch_json_while(
    cfg: &std::path::Path,
    ms: u64,
    mut feed: impl FnMut(u64),
) -> Vec<serde_json::Value> {
    let mut w = rig::rollwatch(cfg, &["watch", "--json", "--all", "--wait", "10"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let rx = lines_of(&mut w);
    std::thread::sleep(Duration::from_millis(300));
    for i in 0..ms / 10 {
        feed(i);
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(100));
    let _ = w.kill();
    let _ = w.wait();
    collect_for(&rx, Duration::from_millis(200))
        .into_iter()
        .map(|(_, l)| serde_json::from_str(&l).unwrap())
        .collect()
}

/// A status service made by someone else for two publishers (the Python publisher of the
/// issue, sending OK during a real DANGER): every client shows FAULT "foreign
/// publisher", never the OK.
#[test]
fn survives_a_foreign_status_service_with_two_publishers_clients_show_fault() {
    let d = rig::test_dir("squat");
    let prefix = rig::prefix("q");
    let cfg = rig::config(&d, &prefix, "", "");
    let mut sq = Squatter::new(&prefix, 2);
    let lines = watch_json_while(&cfg, 1500, |_| {
        sq.send(0, 3, 0);
        sq.send(1, 0, 0);
    });
    println!("{} lines, first {:?}", lines.len(), lines.first());
    assert!(lines.len() > 50, "{} lines", lines.len());
    for v in &lines {
        assert_eq!(v["level"], "FAULT", "{v}");
        assert_eq!(v["distrust"], "foreign_publisher", "{v}");
    }
    // And rollwatchd itself will not start beside it.
    let o = rig::rollwatchd(&cfg, &["--source", "log:-"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(73), "{err}");
    assert!(err.contains("another program made it"), "{err}");
    drop(sq);
    remove_shm(&prefix);
}

/// One publisher whose sequence jumps (samples lost, or slipped in): the sample after the
/// jump is shown as FAULT "gap", the next contiguous one is not a gap any more. (This
/// publisher is the test, not rollwatchd, so `watch` believes none of its samples: the
/// others are FAULT "not rollwatchd"; believing the next contiguous sample of a real
/// daemon is the guard's, tested in `rollwatch-ipc` and the display's view.)
#[test]
fn survives_a_gap_in_the_status_sequence_is_shown_as_fault() {
    let d = rig::test_dir("gap");
    let prefix = rig::prefix("g");
    let cfg = rig::config(&d, &prefix, "", "");
    let mut sq = Squatter::new(&prefix, 1);
    let lines = watch_json_while(&cfg, 1000, |i| sq.send(0, 0, if i == 50 { 4 } else { 0 }));
    let gaps: Vec<_> = lines.iter().filter(|v| v["distrust"] == "gap").collect();
    println!("{} lines, gaps {gaps:?}", lines.len());
    assert_eq!(gaps.len(), 1, "one gap");
    assert_eq!(gaps[0]["level"], "FAULT");
    let at = lines.iter().position(|v| v["distrust"] == "gap").unwrap();
    assert!(
        lines[at + 1..]
            .iter()
            .all(|v| v["level"] == "FAULT" && v["distrust"] == "not_rollwatchd"),
        "after the gap, contiguous again (and still not rollwatchd)"
    );
    assert!(
        lines[..at]
            .iter()
            .filter(|v| v["distrust"] == "not_rollwatchd")
            .count()
            > 20
    );
    drop(sq);
    remove_shm(&prefix);
}

/// What the systemd units do (BindPaths=/run/rollwatch-ipc:/dev/shm in the daemon's and
/// the display's unit), done with unshare: another user damages the iceoryx2 management
/// file in the host's /dev/shm, yet a daemon and a client in rollwatch's own /dev/shm
/// run on, unreachable; the same daemon started on the host's /dev/shm cannot start.
#[test]
fn survives_a_damaged_host_shm_with_rollwatchs_own_shm_as_the_units_give_it() {
    if !rig::is_root() {
        return;
    }
    let d = rig::test_dir("ownshm");
    let prefix = rig::prefix("o");
    let cfg = rig::config(&d, &prefix, "", "");
    let log = rig::steady_log(&d, "steady.log", 12.0, 90.0, 30.0);
    let ipc = d.join("ipc");
    std::fs::create_dir_all(&ipc).unwrap();
    std::fs::set_permissions(&ipc, std::os::unix::fs::PermissionsExt::from_mode(0o700)).unwrap();
    // The attack on the host's /dev/shm.
    drop(node(&prefix));
    for f in rollwatch_ipc::services::management_files(std::path::Path::new("/dev/shm"), &prefix) {
        std::fs::write(&f, [0x5Au8; 16]).unwrap();
    }
    let host = rig::rollwatchd(&cfg, &["--source", "log:-"])
        .output()
        .unwrap();
    assert_eq!(host.status.code(), Some(71), "{}", text(&host));
    // rollwatch's own /dev/shm.
    let script = format!(
        "mount --bind '{ipc}' /dev/shm || exit 99; exec '{bin}' --config '{cfg}' --source \
         'log:{log}'",
        ipc = ipc.display(),
        bin = env!("CARGO_BIN_EXE_rollwatchd"),
        cfg = cfg.display(),
        log = log.display()
    );
    let mut c = Command::new("unshare");
    c.args(["--mount", "sh", "-c", &script])
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let daemon = Daemon::new(c.spawn().unwrap());
    std::thread::sleep(Duration::from_millis(500));
    let watch = Command::new("nsenter")
        .arg("--mount")
        .arg(format!("--target={}", daemon.id()))
        .arg(env!("CARGO_BIN_EXE_rollwatch"))
        .args(["watch", "--json", "--once", "--wait", "10", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    println!("{}", text(&watch));
    assert!(watch.status.success(), "{}", text(&watch));
    let v: serde_json::Value = serde_json::from_slice(&watch.stdout).unwrap();
    assert_eq!(v["level"], "OK");
    assert!(
        std::fs::read_dir(&ipc).unwrap().count() > 3,
        "rollwatch's files are in its own directory"
    );
    let out = daemon.stop();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    remove_shm(&prefix);
}
