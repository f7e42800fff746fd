//! What rollwatchd survives, on this host (no CAN needed): the daemon reads a live pipe
//! (`--source log:-`, as `candump -L can0 | rollwatchd --source log:-` would feed it)
//! and a subscriber in this process watches what it publishes. Each test is one row of
//! README's "What it survives" table (tests/survives_matrix.rs keeps the two in step);
//! the rows that need a bus run in the vcan VM (tests/vcan.rs).

mod common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{ChildStdin, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use common::iox::{Daemon, StatusSubscriber, node, remove_shm, shm_left, status_subscriber};
use rollwatch::status::StabilityStatus;

const FAULT: u8 = 4;

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rollwatch-robust-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn config(d: &Path, prefix: &str, extra: &str) -> PathBuf {
    let text = format!(
        "{}\n[daemon]\niceoryx2_prefix = \"{prefix}\"\ncache_dir = \"{}\"\nheartbeat_ms = 50\n",
        include_str!("../config/rollwatch.toml").replacen("model = \"B\"", extra, 1),
        d.join("cache").display()
    );
    let p = d.join("rollwatch.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn daemon_on_pipe(cfg: &Path) -> (Daemon, ChildStdin) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
        .arg("--config")
        .arg(cfg)
        .args(["--source", "log:-", "--speed", "0", "--log-level", "warn"])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdin = child.stdin.take().unwrap();
    (Daemon::new(child), stdin)
}

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// Everything that arrives within `d`, with its arrival time.
fn drain(sub: &StatusSubscriber, d: Duration, out: &mut Vec<(Instant, StabilityStatus)>) {
    let end = Instant::now() + d;
    while Instant::now() < end {
        while let Some(s) = sub.receive().unwrap() {
            out.push((Instant::now(), *s));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Every value a status carries is physical, or NaN where the daemon does not know.
fn assert_physical(s: &StabilityStatus) {
    if let Err(e) = s.check_physical() {
        panic!("unphysical status: {e}: {s:?}");
    }
}

#[test]
fn survives_inclinometer_silent_mid_slope_fault_within_timeout_never_stale_ok() {
    let d = dir("silent");
    let prefix = format!("rwr{}s_", std::process::id());
    let cfg = config(&d, &prefix, "model = \"B\"");
    let node = node(&prefix);
    let (child, mut stdin) = daemon_on_pipe(&cfg);
    let sub = status_subscriber(&node);
    let mut got = vec![];
    let send = |stdin: &mut ChildStdin, seconds: f64, got: &mut Vec<(Instant, StabilityStatus)>| {
        let end = Instant::now() + Duration::from_secs_f64(seconds);
        while Instant::now() < end {
            stdin
                .write_all(common::ssi2_line(now_s(), 18.0, 90.0).as_bytes())
                .unwrap();
            stdin.flush().unwrap();
            drain(&sub, Duration::from_millis(10), got);
        }
    };
    // 18° side slope, then the inclinometer goes silent with the pipe still open.
    send(&mut stdin, 1.5, &mut got);
    let silent_from = Instant::now();
    drain(&sub, Duration::from_millis(1500), &mut got);
    let resumed = Instant::now();
    send(&mut stdin, 1.0, &mut got);
    drain(&sub, Duration::from_millis(100), &mut got);

    let before: Vec<_> = got.iter().filter(|(t, _)| *t < silent_from).collect();
    assert!(before.len() > 50);
    assert!(
        before.iter().rev().take(20).all(|(_, s)| s.level < FAULT),
        "a live slope is not FAULT"
    );
    // FAULT within the 500 ms timeout + one heartbeat + scheduling.
    let first_fault = got
        .iter()
        .find(|(t, s)| *t >= silent_from && s.level == FAULT)
        .expect("FAULT while the inclinometer is silent");
    let after_ms = (first_fault.0 - silent_from).as_secs_f64() * 1e3;
    println!("silent inclinometer → FAULT after {after_ms:.0} ms");
    assert!(after_ms <= 700.0, "{after_ms} ms");
    // Never a stale OK: once FAULT, FAULT until the frames return; heartbeats keep
    // coming so the subscriber sees it.
    let during: Vec<_> = got
        .iter()
        .filter(|(t, _)| *t >= first_fault.0 && *t < resumed)
        .collect();
    assert!(
        during.len() >= 10,
        "heartbeats while blind: {}",
        during.len()
    );
    assert!(during.iter().all(|(_, s)| s.level == FAULT));
    for (_, s) in &got {
        assert_physical(s);
    }
    // Recovery without restart.
    let after: Vec<_> = got.iter().filter(|(t, _)| *t >= resumed).collect();
    assert!(
        after.iter().rev().take(20).all(|(_, s)| s.level < FAULT),
        "recovered"
    );
    drop(stdin);
    let out = child.stop();
    assert!(out.status.success());
    drop(sub);
    drop(node);
    remove_shm(&prefix);
}

/// Bad input of every kind on the live pipe: no crash, every kind counted where
/// `rollwatch status` shows it, every status physical.
#[test]
fn survives_bad_frames_spoofing_and_clock_jumps_counted_outputs_physical() {
    let d = dir("bad");
    let prefix = format!("rwr{}b_", std::process::id());
    let cfg = config(&d, &prefix, "model = \"B\"");
    let node = node(&prefix);
    let (child, mut stdin) = daemon_on_pipe(&cfg);
    let sub = status_subscriber(&node);
    let t0 = now_s();
    let mut lines: Vec<String> = vec![];
    let mut t = t0;
    let mut push = |text: &str, dt: f64, lines: &mut Vec<String>| {
        t += dt;
        lines.push(format!("({t:.6}) can0 {text}\n"));
    };
    let good = common::ssi2_text(15.0, 60.0);
    for _ in 0..50 {
        push(&good, 0.01, &mut lines);
    }
    for _ in 0..10 {
        push("0CF029E2#00007D00", 0.01, &mut lines); // wrong DLC: 4 bytes
        push("0CF029E2#FFFFFFFFFFFFFFFF", 0.01, &mut lines); // not available
        push("0CF029E2#FEFFFFFEFFFF00FF", 0.01, &mut lines); // error indicators
        push("0CF029E2#00007DFAFFFF0005", 0.01, &mut lines); // roll out of range
        push("0CF029E3#00007D00007D0005", 0.01, &mut lines); // spoof: SA 0xE3
        push("0CF02DE2#0000000000000005", 0.01, &mut lines); // ACCS of −320 m/s² each axis
        push("0CF02DE2#007D007D007D0005", 0.0, &mut lines); // ACCS all zero: no gravity
        push("0CF029E2#R", 0.01, &mut lines); // remote frame
        push("20000040#0000000000000000", 0.01, &mut lines); // error frame (bus-off class)
        push(&good, 0.0, &mut lines); // duplicated timestamp
        push(&good, -0.05, &mut lines); // out of order
        push(&good, -3600.0, &mut lines); // realtime clock an hour back
        push(&good, 3600.0, &mut lines); // and forward again
        lines.push("garbage that is not a candump line\n".to_string());
        lines.push("(1700000000.000000) can0 123##0011\n".to_string()); // CAN FD
    }
    for _ in 0..50 {
        push(&good, 0.01, &mut lines);
    }
    let frames = lines
        .iter()
        .filter(|l| l.starts_with('(') && !l.contains("##"))
        .count();
    // Paced so that this subscriber (16 deep) sees every status.
    let mut got = vec![];
    for l in &lines {
        stdin.write_all(l.as_bytes()).unwrap();
        stdin.flush().unwrap();
        drain(&sub, Duration::from_millis(2), &mut got);
    }
    drain(&sub, Duration::from_millis(300), &mut got);
    for (_, s) in &got {
        assert_physical(s);
    }
    let status = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .arg("status")
        .arg("--config")
        .arg(&cfg)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&status.stdout).unwrap();
    println!("counters after bad input: {v}");
    assert_eq!(
        v["frames"].as_u64().unwrap(),
        frames as u64,
        "every frame counted"
    );
    assert_eq!(v["wrong_source"].as_u64().unwrap(), 10, "spoofed SA");
    assert_eq!(v["remote"].as_u64().unwrap(), 10);
    assert_eq!(v["error_frames"].as_u64().unwrap(), 10);
    assert_eq!(
        v["bad_log_lines"].as_u64().unwrap(),
        20,
        "garbage and CAN FD lines"
    );
    let c = |k: &str| v[k].as_u64().unwrap();
    assert_eq!(
        c("used")
            + c("wrong_source")
            + c("unused_known")
            + c("unrelated")
            + c("remote")
            + c("error_frames"),
        frames as u64,
        "each frame in exactly one counter"
    );
    assert!(
        c("published") >= 100,
        "statuses published: {}",
        c("published")
    );
    assert!(
        got.len() as u64 >= c("published") * 9 / 10,
        "seen {} of {} statuses",
        got.len(),
        c("published")
    );
    drop(stdin);
    let out = child.stop();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    drop(sub);
    drop(node);
    remove_shm(&prefix);
}

#[test]
fn survives_sigterm_during_envelope_generation_clean_exit_no_shared_memory() {
    let d = dir("startup");
    let prefix = format!("rwr{}t_", std::process::id());
    // Model C, cold cache: generating two envelopes takes ~200 ms.
    let cfg = config(&d, &prefix, "model = \"C\"");
    let started = Instant::now();
    let daemon = Daemon::new(
        Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
            .arg("--config")
            .arg(&cfg)
            .args(["--source", "log:-", "--log-level", "info"])
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_millis(40));
    let out = daemon.stop();
    let err = String::from_utf8_lossy(&out.stderr);
    println!("exited {:?} after {:?}", out.status, started.elapsed());
    assert!(out.status.success(), "{err}");
    assert!(err.contains("stop requested during start-up"), "{err}");
    assert!(shm_left(&prefix).is_empty(), "{:?}", shm_left(&prefix));
    remove_shm(&prefix);
}

/// The cache cannot be written (the disk is full): the daemon says so and runs on the
/// envelope it generated; nothing half-written is left to be trusted later.
#[test]
fn survives_disk_full_when_writing_the_envelope_cache() {
    let d = dir("full");
    let prefix = format!("rwr{}f_", std::process::id());
    let cfg_path = config(&d, &prefix, "model = \"B\"");
    let cfg = rollwatch::config::load(&cfg_path).unwrap();
    let cache = d.join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    let mut names = vec![];
    for imp in std::iter::once(None).chain(cfg.implements.iter().map(|i| Some(i.name.clone()))) {
        let req = rollwatch::envelope::EnvelopeRequest {
            model: cfg.model,
            implement: imp,
            ..Default::default()
        };
        let hash = rollwatch::envelope::Envelope::expected_input_hash(&cfg, &req).unwrap();
        let hex: String = hash.iter().map(|b| format!("{b:02x}")).collect();
        // Every write of the cache file's temporary goes to /dev/full: ENOSPC.
        std::os::unix::fs::symlink("/dev/full", cache.join(format!("envelope-{hex}.cbor.tmp")))
            .unwrap();
        names.push(format!("envelope-{hex}.cbor"));
    }
    let node = node(&prefix);
    let (child, mut stdin) = daemon_on_pipe(&cfg_path);
    let sub = status_subscriber(&node);
    let mut got = vec![];
    for i in 0..50 {
        stdin
            .write_all(common::ssi2_line(now_s() + i as f64 * 1e-3, 12.0, 90.0).as_bytes())
            .unwrap();
    }
    stdin.flush().unwrap();
    drain(&sub, Duration::from_millis(500), &mut got);
    assert!(!got.is_empty(), "the daemon runs without its cache");
    // Its limits are the real envelope's.
    let env = rollwatch::envelope::Envelope::generate(&cfg, &Default::default()).unwrap();
    let s = got.last().unwrap().1;
    assert!(
        (s.beta1_deg - env.limits_at(s.sigma_eff_deg).beta1_deg).abs() < 1e-6
            || s.beta1_deg.is_nan()
    );
    drop(stdin);
    let out = child.stop();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("could not cache the envelope"), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    for n in names {
        assert!(
            !cache.join(&n).exists(),
            "no cache file from a failed write"
        );
    }
    drop(sub);
    drop(node);
    remove_shm(&prefix);
}

/// A directory where the configuration should be: a clear error and exit 78, before
/// anything is shared.
#[test]
fn survives_unreadable_configuration_file() {
    let d = dir("unreadable");
    let out = Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
        .arg("--config")
        .arg(&d)
        .args(["--source", "log:-"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&d.display().to_string()) && err.contains("cannot read"),
        "{err}"
    );
}
