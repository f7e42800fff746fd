//! What rollwatchd survives, on this host (no CAN needed): the daemon reads a live pipe
//! (`--source log:-`, as `candump -L can0 | rollwatchd --source log:-` would feed it)
//! and a subscriber in this process watches what it publishes. Each test is one row of
//! README's "What it survives" table (tests/it/survives_matrix.rs keeps the two in step);
//! the rows that need a bus run in the vcan VM (tests/vcan.rs).

use crate::common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{ChildStdin, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use common::iox::{Daemon, StatusSubscriber, node, remove_shm, shm_left, status_subscriber};
use rollwatch_core::status::StabilityStatus;

const FAULT: u8 = 4;

/// The default configuration with `extra` for its model line, isolated on `prefix`, with
/// no state directory (some tests add their own `state_dir`).
fn config(d: &Path, prefix: &str, extra: &str) -> PathBuf {
    common::rig::Config::new(d, prefix)
        .replace("model = \"B\"", extra)
        .heartbeat_ms(50)
        .no_state_dir()
        .write()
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
            out.push((Instant::now(), s.0));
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
    let d = common::rig::test_dir("silent");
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
    let d = common::rig::test_dir("bad");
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
            + c("error_frames")
            + c("conflict")
            + c("fast_packet_parts"),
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
    let d = common::rig::test_dir("startup");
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

/// The disk is full when an implement switch is to be stored: the switch is refused
/// (with the reason), the active implement stays, the daemon runs on. The daemon runs in
/// a mount namespace of its own whose state directory is a full 16 kB tmpfs.
#[test]
fn survives_disk_full_when_storing_the_implement_choice() {
    let d = common::rig::test_dir("full");
    let prefix = format!("rwr{}f_", std::process::id());
    let state = d.join("state");
    std::fs::create_dir_all(&state).unwrap();
    let cfg = config(&d, &prefix, "model = \"B\"");
    let mut text = std::fs::read_to_string(&cfg).unwrap();
    text.push_str(&format!("state_dir = \"{}\"\n", state.display()));
    std::fs::write(&cfg, text).unwrap();
    let script = format!(
        "mount -t tmpfs -o size=16k tmpfs '{s}' || exit 99; head -c 65536 /dev/zero > \
         '{s}/filler' 2>/dev/null; exec '{bin}' --config '{cfg}' --source log:- --speed 0 \
         --log-level info",
        s = state.display(),
        bin = env!("CARGO_BIN_EXE_rollwatchd"),
        cfg = cfg.display()
    );
    let mut child = Command::new("unshare")
        .args(["--mount", "sh", "-c", &script])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    if let Some(st) = child.try_wait().unwrap() {
        assert!(
            std::env::var("CI").is_err(),
            "a mount namespace with a tmpfs is needed in CI: {st:?}"
        );
        eprintln!("SKIPPED: no mount namespace here ({st:?})");
        return;
    }
    let mut stdin = child.stdin.take().unwrap();
    let child = Daemon::new(child);
    let node = node(&prefix);
    let sub = status_subscriber(&node);
    let mut got = vec![];
    let feed = |stdin: &mut ChildStdin, got: &mut Vec<(Instant, StabilityStatus)>| {
        for i in 0..30 {
            stdin
                .write_all(common::ssi2_line(now_s() + i as f64 * 1e-3, 12.0, 90.0).as_bytes())
                .unwrap();
        }
        stdin.flush().unwrap();
        drain(&sub, Duration::from_millis(300), got);
    };
    feed(&mut stdin, &mut got);
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .args(["implement", "set", "sprayer", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stderr);
    println!("{:?}: {said}", o.status);
    assert_eq!(o.status.code(), Some(75), "{said}");
    assert!(
        said.contains("cannot store the choice") && said.contains("No space left on device"),
        "{said}"
    );
    got.clear();
    feed(&mut stdin, &mut got);
    assert!(!got.is_empty(), "the daemon runs on");
    assert!(
        got.iter().all(|(_, s)| s.implement == 0),
        "the implement stays"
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

/// A directory where the configuration should be: a clear error and exit 78, before
/// anything is shared.
#[test]
fn survives_unreadable_configuration_file() {
    let d = common::rig::test_dir("unreadable");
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

/// `rollwatch status --json` of the daemon on `cfg`.
fn counters(cfg: &Path) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .arg("status")
        .arg("--config")
        .arg(cfg)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The writer of `--source log:-` stalls in the middle of a line: heartbeats go on (the
/// inclinometer ages into FAULT), control requests are answered, and the line, once
/// finished, is read whole.
#[test]
fn survives_a_partial_line_on_stdin_heartbeats_and_control_go_on() {
    let d = common::rig::test_dir("partial");
    let prefix = format!("rwr{}p_", std::process::id());
    let cfg = config(&d, &prefix, "model = \"B\"");
    let node = node(&prefix);
    let (child, mut stdin) = daemon_on_pipe(&cfg);
    let sub = status_subscriber(&node);
    let mut got = vec![];
    for i in 0..50 {
        stdin
            .write_all(common::ssi2_line(now_s() + i as f64 * 1e-3, 12.0, 90.0).as_bytes())
            .unwrap();
    }
    stdin.flush().unwrap();
    drain(&sub, Duration::from_millis(300), &mut got);
    let line = common::ssi2_line(now_s(), 12.0, 90.0);
    let (head, tail) = line.split_at(20);
    stdin.write_all(head.as_bytes()).unwrap();
    stdin.flush().unwrap();
    let stalled = Instant::now();
    let mut during = vec![];
    drain(&sub, Duration::from_millis(800), &mut during);
    let asked = Instant::now();
    let v = counters(&cfg);
    let answered_ms = asked.elapsed().as_secs_f64() * 1e3;
    drain(&sub, Duration::from_millis(700), &mut during);
    println!(
        "stalled mid-line {:?}: {} statuses, status answered in {answered_ms:.0} ms",
        stalled.elapsed(),
        during.len()
    );
    assert!(
        during.len() >= 15,
        "heartbeats while stalled: {}",
        during.len()
    );
    assert!(
        during.iter().any(|(_, s)| s.level == FAULT),
        "the silent inclinometer turns FAULT"
    );
    assert!(v["frames"].as_u64().unwrap() >= 50);
    let before = v["used"].as_u64().unwrap();
    stdin.write_all(tail.as_bytes()).unwrap();
    stdin.flush().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let v = counters(&cfg);
    assert_eq!(
        v["used"].as_u64().unwrap(),
        before + 1,
        "the finished line is a frame"
    );
    assert_eq!(v["bad_log_lines"].as_u64().unwrap(), 0);
    drop(stdin);
    assert!(child.stop().status.success());
    drop(sub);
    drop(node);
    remove_shm(&prefix);
}

/// Replay speeds that cannot work are a usage error naming --speed, never a panic.
#[test]
fn survives_absurd_replay_speeds_with_a_usage_error_not_a_panic() {
    let d = common::rig::test_dir("speed");
    let cfg = config(&d, &format!("rwr{}v_", std::process::id()), "model = \"B\"");
    let log = d.join("one.log");
    std::fs::write(&log, common::ssi2_line(1_700_000_000.0, 5.0, 0.0)).unwrap();
    for speed in ["1e-300", "1e300", "-1", "NaN", "inf"] {
        let o = Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
            .arg("--config")
            .arg(&cfg)
            .arg("--source")
            .arg(format!("log:{}", log.display()))
            .arg(format!("--speed={speed}"))
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--speed {speed}: {err}");
        assert!(err.contains("--speed"), "--speed {speed}: {err}");
    }
}

/// A `--record` file that cannot be written (/dev/full): the daemon runs, warns, counts
/// the frames it lost, and its exit status says the recording is incomplete (74).
#[test]
fn survives_a_recorder_that_cannot_write_warns_counts_and_fails_the_exit_status() {
    let d = common::rig::test_dir("record");
    let cfg = config(&d, &format!("rwr{}r_", std::process::id()), "model = \"B\"");
    let log = d.join("slope.log");
    let text: String = (0..500)
        .map(|i| common::ssi2_line(1_700_000_000.0 + i as f64 * 0.01, 10.0, 90.0))
        .collect();
    std::fs::write(&log, text).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
        .arg("--config")
        .arg(&cfg)
        .arg("--source")
        .arg(format!("log:{}", log.display()))
        .args(["--speed", "0", "--exit-at-end", "--record", "/dev/full"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    println!("{:?}: {err}", o.status);
    assert_eq!(o.status.code(), Some(74), "{err}");
    assert!(
        err.contains("/dev/full") && err.contains("No space left on device"),
        "{err}"
    );
    assert!(
        err.contains("500 of 500 frames could not be written"),
        "{err}"
    );
}

/// Configuration files that are not configurations: a FIFO (would block for ever), a
/// symlink to /dev/zero (never ends), a 200 MB file, names of absurd length. Each is
/// refused at once with the reason, exit 78.
#[test]
fn survives_hostile_configuration_files_fifo_device_huge_and_long_names() {
    let d = common::rig::test_dir("hostile");
    let fifo = d.join("fifo.toml");
    let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
    let zero = d.join("zero.toml");
    std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
    let huge = d.join("huge.toml");
    std::fs::File::create(&huge)
        .unwrap()
        .set_len(200 << 20)
        .unwrap();
    let base = include_str!("../../config/rollwatch.toml");
    let long_name = d.join("long-name.toml");
    std::fs::write(
        &long_name,
        base.replacen(
            "name = \"Paper tractor",
            &format!("name = \"{}", "x".repeat(500_000)),
            1,
        ),
    )
    .unwrap();
    let long_implement = d.join("long-implement.toml");
    std::fs::write(
        &long_implement,
        base.replacen(
            "name = \"sprayer\"",
            &format!("name = \"{}\"", "s".repeat(48)),
            1,
        ),
    )
    .unwrap();
    for (file, why) in [
        (&fifo, "not a regular file (a FIFO)"),
        (&zero, "not a regular file (a device)"),
        (&huge, "larger than the 1048576 bytes"),
        (&long_name, "a name has at most 128"),
        (&long_implement, "an implement name has at most 47 bytes"),
    ] {
        let started = Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
            .arg("--config")
            .arg(file)
            .args(["--source", "log:-"])
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(78), "{}: {err}", file.display());
        assert!(err.contains(why), "{}: {err}", file.display());
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "{}",
            file.display()
        );
    }
}

/// Peak resident memory of a process, kB.
fn peak_rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap()
}

/// A 300 MB candump "line" on the live pipe: read through in bounded memory, counted as
/// one bad line; the frames after it are used.
#[test]
fn survives_a_300_mb_candump_line_in_bounded_memory_counted_as_bad() {
    let d = common::rig::test_dir("longline");
    let prefix = format!("rwr{}l_", std::process::id());
    let cfg = config(&d, &prefix, "model = \"B\"");
    let node = node(&prefix);
    let (child, mut stdin) = daemon_on_pipe(&cfg);
    let _sub = status_subscriber(&node);
    let chunk = vec![b'A'; 1 << 20];
    for _ in 0..300 {
        stdin.write_all(&chunk).unwrap();
    }
    stdin.write_all(b"\n").unwrap();
    for i in 0..20 {
        stdin
            .write_all(common::ssi2_line(now_s() + i as f64 * 1e-3, 12.0, 90.0).as_bytes())
            .unwrap();
    }
    stdin.flush().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let v = counters(&cfg);
    let peak = peak_rss_kb(child.id());
    println!("after a 300 MB line: peak RSS {peak} kB, counters {v}");
    assert_eq!(v["bad_log_lines"].as_u64(), Some(1));
    assert_eq!(v["used"].as_u64(), Some(20));
    assert!(peak < 64 * 1024, "peak RSS {peak} kB");
    drop(stdin);
    assert!(child.stop().status.success());
    remove_shm(&prefix);
}

/// The operator display started without a terminal (a service with no TTY, a pipe): a
/// clear error, not a panic.
#[test]
fn survives_the_display_started_without_a_terminal_with_a_clear_error() {
    let d = common::rig::test_dir("notty");
    let cfg = config(&d, &format!("rwr{}n_", std::process::id()), "model = \"B\"");
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatch-display"))
        .arg("--config")
        .arg(&cfg)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("needs a terminal") && err.contains("--json"),
        "{err}"
    );
}

/// The daemon's log written into a pipe or a file has no colour codes.
#[test]
fn survives_the_daemon_logging_into_a_pipe_without_colour_codes() {
    let d = common::rig::test_dir("ansi");
    let cfg = config(&d, &format!("rwr{}c_", std::process::id()), "model = \"B\"");
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
        .arg("--config")
        .arg(&cfg)
        .args([
            "--source",
            "log:/nonexistent/bus.log",
            "--log-level",
            "info",
        ])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("/nonexistent/bus.log"), "{err}");
    assert!(!err.contains('\u{1b}'), "colour codes in a pipe: {err:?}");
}
