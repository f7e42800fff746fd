//! rollwatchd end to end on this host (no CAN needed): a candump log source, a
//! subscriber in this process on an isolated iceoryx2 prefix; values equal the offline
//! pipeline exactly; a missing CAN interface gives FAULT "bus down"; SIGTERM exits 0 and
//! leaves no shared memory behind.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::iox::{node, remove_shm, shm_files, status_subscriber};
use iceoryx2::prelude::*;
use rollwatch_core::pipeline::Pipeline;
use rollwatch_core::status::{StabilityStatus, daemon_flags};
use rollwatch_io::can::candump::{LogReader, Record};

use common::rig;

/// The default configuration, isolated (own iceoryx2 prefix, control socket, state).
fn config(d: &Path, prefix: &str) -> PathBuf {
    rig::config(d, prefix, "", "")
}

/// SSI2 frames at 100 Hz on a slope rising from 5° to 26° at σ = 90°, 3 s.
fn slope_log(d: &Path) -> PathBuf {
    let log: String = (0..300)
        .map(|i| {
            common::ssi2_line(
                1_700_000_000.0 + i as f64 * 0.01,
                5.0 + 21.0 * i as f64 / 300.0,
                90.0,
            )
        })
        .collect();
    let p = d.join("slope.log");
    std::fs::write(&p, log).unwrap();
    p
}

fn daemon(cfg: &Path, source: &str, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
        .arg("--config")
        .arg(cfg)
        .args(["--source", source, "--log-level", "warn"])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn offline(cfg: &Path, log: &Path) -> Vec<StabilityStatus> {
    let cfg = rollwatch_io::config::load(cfg).unwrap();
    let envs = rollwatch_core::envelope::implement_envelopes(&cfg, cfg.model).unwrap();
    let mut p = Pipeline::new(&cfg, cfg.model, envs, 0);
    let mut r = LogReader::new(std::io::BufReader::new(std::fs::File::open(log).unwrap()));
    let mut out = vec![];
    while let Some(rec) = r.next_record() {
        if let Ok(Record::Frame(lf)) = rec.unwrap() {
            if let Some(o) = p.handle_frame(&lf.frame) {
                out.push(o.status);
            }
        }
    }
    out
}

fn same_values(a: &StabilityStatus, b: &StabilityStatus) -> bool {
    let bits = |s: &StabilityStatus| s.values().map(f64::to_bits);
    a.level == b.level
        && a.frame_t_ns == b.frame_t_ns
        && a.flags == b.flags
        && a.unsafe_sectors == b.unsafe_sectors
        && bits(a) == bits(b)
}

/// Every received frame status equals the offline one with the same frame time, bit for
/// bit. Returns how many were compared.
fn assert_each_equals_offline(frames: &[StabilityStatus], want: &[StabilityStatus]) -> usize {
    for s in frames {
        let w = want
            .iter()
            .find(|w| w.frame_t_ns == s.frame_t_ns)
            .expect("an offline status for each frame");
        assert!(same_values(s, w), "live {s:?}\noffline {w:?}");
    }
    frames.len()
}

#[test]
fn daemon_on_a_log_publishes_what_the_offline_pipeline_computes() {
    let d = rig::test_dir("log");
    let prefix = format!("rwt{}a_", std::process::id());
    let cfg = config(&d, &prefix);
    let log = slope_log(&d);
    let frames = run_to_end(&cfg, &log, &[], &prefix);
    let want = offline(&cfg, &log);
    assert!(
        frames.len() >= want.len() - 20,
        "received {} of {} statuses",
        frames.len(),
        want.len()
    );
    let matched = assert_each_equals_offline(&frames, &want);
    println!("{matched} live statuses equal the offline computation bit for bit");
    // The level rises as the slope does.
    let levels: Vec<u8> = frames.iter().map(|s| s.level).collect();
    assert_eq!(levels.first(), Some(&0));
    // Rising 7°/s, the time to limit brings DANGER before the ratio alone would.
    assert!(levels.contains(&1) && levels.contains(&3), "{levels:?}");
    assert!(levels.windows(2).all(|w| w[1] >= w[0]), "{levels:?}");
    assert!(frames.windows(2).all(|w| w[1].sequence > w[0].sequence));
    assert!(
        frames
            .iter()
            .all(|s| s.version == rollwatch_core::status::STATUS_VERSION && s.model == b'B')
    );
    remove_shm(&prefix);
}

#[test]
fn missing_interface_is_fault_bus_down_and_sigterm_exits_cleanly() {
    let d = rig::test_dir("busdown");
    let prefix = format!("rwt{}b_", std::process::id());
    let cfg = config(&d, &prefix);
    let node = node(&prefix);
    let child = daemon(&cfg, "can:rwnone0", &[]);
    let sub = status_subscriber(&node);
    let end = Instant::now() + Duration::from_secs(10);
    let mut seen = None;
    while seen.is_none() && Instant::now() < end {
        if let Some(s) = sub.receive().unwrap() {
            seen = Some(*s);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let s = seen.expect("a status while the bus is down");
    assert_eq!(s.level, 4, "FAULT");
    assert!(s.flags & daemon_flags::BUS_DOWN != 0);
    assert!(s.margin1_deg.is_nan() && s.beta_deg.is_nan());
    drop(sub);
    drop(node);
    // SIGTERM: exit 0, and nothing of ours left in shared memory.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    // iceoryx2 keeps exactly one global management segment per prefix
    // (`…_node.0_10_0.global_mgmt`, shared by all nodes, reused by the next); no node,
    // service or port file may remain.
    let left: Vec<_> = shm_files(&prefix)
        .into_iter()
        .filter(|f| !f.ends_with(".global_mgmt"))
        .collect();
    assert!(left.is_empty(), "stale files: {left:?}");
    assert!(shm_files(&prefix).len() <= 1);
    remove_shm(&prefix);
}

#[test]
fn invalid_configuration_exits_78_naming_the_key() {
    let d = rig::test_dir("badcfg");
    let p = d.join("bad.toml");
    std::fs::write(
        &p,
        include_str!("../../config/rollwatch.toml").replacen(
            "mass_kg = 3000.0",
            "mass_kg = -1.0",
            1,
        ),
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
        .arg("--config")
        .arg(&p)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(78));
    assert!(String::from_utf8_lossy(&o.stderr).contains("[tractor] mass_kg = -1: must be > 0"));
}

/// 20 s of a steady 12° slope at 100 Hz.
fn steady_log(d: &Path) -> PathBuf {
    rig::steady_log(d, "steady.log", 12.0, 90.0, 20.0)
}

fn receive_some(
    sub: &iceoryx2::port::subscriber::Subscriber<
        ipc::Service,
        rollwatch_ipc::services::StatusSample,
        (),
    >,
    n: usize,
    within: Duration,
) -> Vec<StabilityStatus> {
    let end = Instant::now() + within;
    let mut got = vec![];
    while got.len() < n && Instant::now() < end {
        while let Some(s) = sub.receive().unwrap() {
            got.push(s.0);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    got
}

#[test]
fn daemon_sigkill_and_restart_the_subscriber_resumes() {
    let d = rig::test_dir("kill");
    let prefix = format!("rwt{}d_", std::process::id());
    let cfg = config(&d, &prefix);
    let log = steady_log(&d);
    let node = node(&prefix);
    let mut first = daemon(&cfg, &format!("log:{}", log.display()), &[]);
    let sub = status_subscriber(&node);
    assert!(receive_some(&sub, 20, Duration::from_secs(10)).len() >= 20);
    first.kill().unwrap();
    first.wait().unwrap();
    // The same subscriber, untouched, receives from the restarted daemon.
    let mut second = daemon(&cfg, &format!("log:{}", log.display()), &[]);
    let got = receive_some(&sub, 20, Duration::from_secs(15));
    assert!(
        got.len() >= 20,
        "after the restart only {} samples",
        got.len()
    );
    assert!(got.iter().all(|s| s.level == 0));
    unsafe { libc::kill(second.id() as i32, libc::SIGTERM) };
    assert!(second.wait().unwrap().success());
    drop(sub);
    drop(node);
    remove_shm(&prefix);
}

#[test]
fn subscriber_process_killed_and_restarted_leaves_the_daemon_unaffected() {
    let d = rig::test_dir("subkill");
    let prefix = format!("rwt{}e_", std::process::id());
    let cfg = config(&d, &prefix);
    let log = steady_log(&d);
    let mut dmn = daemon(&cfg, &format!("log:{}", log.display()), &[]);
    let watch = |once: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_rollwatch"));
        c.arg("watch")
            .arg("--config")
            .arg(&cfg)
            .arg("--json")
            .args(["--all", "--wait", "15"]);
        if once {
            c.arg("--once");
        }
        c
    };
    let mut w = watch(false).stdout(Stdio::piped()).spawn().unwrap();
    {
        use std::io::BufRead as _;
        let mut lines = std::io::BufReader::new(w.stdout.take().unwrap()).lines();
        for _ in 0..10 {
            let l = lines.next().expect("a status line").unwrap();
            let v: serde_json::Value = serde_json::from_str(&l).unwrap();
            assert_eq!(v["level"], "OK");
        }
    }
    w.kill().unwrap();
    w.wait().unwrap();
    assert!(
        dmn.try_wait().unwrap().is_none(),
        "the daemon died with its subscriber"
    );
    // A new subscriber gets the current status at once.
    let o = watch(true).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap();
    assert_eq!(v["level"], "OK");
    // The body stands at 12°; the ground's slope is that less the tyre roll.
    let (ground, _) = common::ground_beta_deg(12.0, 90.0);
    assert!((v["beta_deg"].as_f64().unwrap() - ground).abs() < 0.01);
    unsafe { libc::kill(dmn.id() as i32, libc::SIGTERM) };
    assert!(dmn.wait().unwrap().success());
    remove_shm(&prefix);
}

#[test]
fn control_service_lists_switches_implements_and_reports_counters() {
    let d = rig::test_dir("control");
    let prefix = format!("rwt{}f_", std::process::id());
    let cfg = config(&d, &prefix);
    let log = steady_log(&d);
    let mut dmn = daemon(&cfg, &format!("log:{}", log.display()), &[]);
    let cli = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_rollwatch"))
            .args(args)
            .arg("--config")
            .arg(&cfg)
            .output()
            .unwrap()
    };
    let o = cli(&["implement", "list"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout), "* none\n  sprayer\n");
    let o = cli(&["implement", "set", "sprayer"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        String::from_utf8_lossy(&cli(&["implement", "list"]).stdout),
        "  none\n* sprayer\n"
    );
    let o = cli(&["implement", "set", "plough"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no implement \"plough\""));
    // Statuses now carry the sprayer envelope (index 1): on 12° at σ = 90° its β1 differs.
    let w = cli(&["watch", "--json", "--once"]);
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&w.stdout).trim()).unwrap();
    assert_eq!(v["implement"], 1);
    let o = cli(&["status", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap();
    assert!(v["frames"].as_u64().unwrap() > 0 && v["used"] == v["frames"]);
    assert_eq!(v["active_implement"], "sprayer");
    assert_eq!(v["sensors"][0]["pgn"], 61481);
    assert!(v["sensors"][0]["frames"].as_u64().unwrap() > 0);
    unsafe { libc::kill(dmn.id() as i32, libc::SIGTERM) };
    assert!(dmn.wait().unwrap().success());
    remove_shm(&prefix);
}

#[test]
fn realtime_required_but_impossible_refuses_to_start() {
    let d = rig::test_dir("rt");
    let prefix = format!("rwt{}g_", std::process::id());
    let cfg = config(&d, &prefix);
    let mut text = std::fs::read_to_string(&cfg).unwrap();
    text.push_str("\n[realtime]\ncpu = 1000\nrequired = true\n");
    std::fs::write(&cfg, text).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
        .arg("--config")
        .arg(&cfg)
        .args(["--source", "can:rwnone0"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("[realtime] required but not permitted") && err.contains("CPU affinity 1000"),
        "{err}"
    );
}

#[test]
fn realtime_best_effort_starts_with_a_warning_or_applied() {
    let d = rig::test_dir("rt2");
    let prefix = format!("rwt{}h_", std::process::id());
    let cfg = config(&d, &prefix);
    let mut text = std::fs::read_to_string(&cfg).unwrap();
    text.push_str("\n[realtime]\npriority = 10\ncpu = 0\nmlockall = true\n");
    std::fs::write(&cfg, text).unwrap();
    let log = steady_log(&d);
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
        .arg("--config")
        .arg(&cfg)
        .args([
            "--source",
            &format!("log:{}", log.display()),
            "--speed",
            "0",
            "--exit-at-end",
            "--log-level",
            "info",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("real-time settings applied") || err.contains("[realtime] not applied"),
        "{err}"
    );
    remove_shm(&prefix);
}

#[test]
fn python_subscriber_with_the_official_bindings_receives_the_status() {
    // Needs `pip install iceoryx2==0.10.0` (.ci/run installs it).
    let probe = Command::new("python3")
        .args(["-c", "import iceoryx2"])
        .output();
    if !probe.map(|o| o.status.success()).unwrap_or(false) {
        if std::env::var("CI").is_ok() {
            panic!("python3 with iceoryx2==0.10.0 is required in CI");
        }
        eprintln!("SKIPPED: python3 -m pip install iceoryx2==0.10.0 to run this test");
        return;
    }
    let d = rig::test_dir("py");
    let prefix = format!("rwt{}i_", std::process::id());
    let cfg = config(&d, &prefix);
    let log = steady_log(&d);
    let mut dmn = daemon(&cfg, &format!("log:{}", log.display()), &[]);
    // Wait for the service, then let Python subscribe.
    let n = node(&prefix);
    drop(status_subscriber(&n));
    let o = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/include/python/rollwatch_status.py"
        ))
        .args(["--prefix", &prefix, "--count", "5"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 5, "{out}");
    // The body stands at 12°: the ground's β, and the tyre roll taken out of it.
    let (ground, roll) = common::ground_beta_deg(12.0, 90.0);
    assert!(
        lines
            .iter()
            .all(|l| l.contains(&format!(" OK beta={ground:.3}"))
                && l.ends_with(&format!(
                    "hitch=nan% fill=nan% tyre_roll={roll:.2} version={}",
                    rollwatch_core::status::STATUS_VERSION
                ))),
        "{out}"
    );
    unsafe { libc::kill(dmn.id() as i32, libc::SIGTERM) };
    assert!(dmn.wait().unwrap().success());
    drop(n);
    remove_shm(&prefix);
}

/// Runs rollwatchd on `log` until it exits at the log's end; every status it published
/// for a frame (heartbeats left out).
fn run_to_end(cfg: &Path, log: &Path, extra: &[&str], prefix: &str) -> Vec<StabilityStatus> {
    let node = node(prefix);
    let mut args = vec!["--speed", "1", "--exit-at-end"];
    args.extend_from_slice(extra);
    let mut child = daemon(cfg, &format!("log:{}", log.display()), &args);
    let sub = status_subscriber(&node);
    let mut got = vec![];
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        while let Some(s) = sub.receive().unwrap() {
            got.push(s.0);
        }
        if let Some(st) = child.try_wait().unwrap() {
            while let Some(s) = sub.receive().unwrap() {
                got.push(s.0);
            }
            assert!(
                st.success(),
                "rollwatchd failed: {}",
                String::from_utf8_lossy(&child.wait_with_output().unwrap().stderr)
            );
            break;
        }
        assert!(Instant::now() < end, "timeout");
        std::thread::sleep(Duration::from_millis(5));
    }
    got.retain(|s| s.flags & daemon_flags::HEARTBEAT == 0);
    got
}

#[test]
fn unrelated_frames_of_a_paced_replay_change_nothing_and_do_not_hold_it() {
    // The slope log with engine traffic (EEC1 from SA 0x00, a spoofed SSI2 from SA 0x33)
    // between its frames, and 30 s more of engine traffic after its last frame.
    let d = rig::test_dir("filtered");
    let prefix = format!("rwt{}u_", std::process::id());
    let cfg = config(&d, &prefix);
    let mut log = String::new();
    for i in 0..300 {
        let t = 1_700_000_000.0 + i as f64 * 0.01;
        log += &common::ssi2_line(t, 5.0 + 21.0 * i as f64 / 300.0, 90.0);
        log += &format!("({:.6}) can0 0CF00400#F07D7D000000F07D\n", t + 0.004);
        if i % 50 == 0 {
            let spoof = common::ssi2_text(40.0, 90.0).replacen("E2#", "33#", 1);
            log += &format!("({:.6}) can0 {spoof}\n", t + 0.006);
        }
    }
    for i in 0..3000 {
        let t = 1_700_000_003.0 + i as f64 * 0.01;
        log += &format!("({t:.6}) can0 18FEEE00#7D7D7D7D7D7D7D7D\n");
    }
    let path = d.join("busy.log");
    std::fs::write(&path, log).unwrap();
    let started = Instant::now();
    let frames = run_to_end(&cfg, &path, &[], &prefix);
    let took = started.elapsed();
    let want = offline(&cfg, &path);
    assert_eq!(
        want.len(),
        300,
        "the offline pipeline uses the SSI2 frames only"
    );
    assert!(frames.len() >= 280, "received {} statuses", frames.len());
    assert_each_equals_offline(&frames, &want);
    // 3 s of sensor frames, then 30 s of frames no filter accepts: handed over at once,
    // the replay ends with its last sensor frame, not 30 s later.
    assert!(
        took < Duration::from_secs(15),
        "the replay took {took:?}: unrelated frames were paced"
    );
    remove_shm(&prefix);
}

#[test]
fn stamp_now_replays_a_log_as_if_received_now() {
    let d = rig::test_dir("stamp");
    let prefix = format!("rwt{}s_", std::process::id());
    let cfg = config(&d, &prefix);
    let log = slope_log(&d);
    let before_ns = rollwatch_io::clock::wall_ns();
    let frames = run_to_end(&cfg, &log, &["--stamp-now"], &prefix);
    let after_ns = rollwatch_io::clock::wall_ns();
    assert!(frames.len() >= 280, "received {} statuses", frames.len());
    // The log is from 2023; every status carries the moment its frame was handed over.
    assert!(
        frames
            .iter()
            .all(|s| s.frame_t_ns > before_ns && s.frame_t_ns < after_ns),
        "frame times outside the run"
    );
    assert!(frames.iter().all(|s| s.publish_t_ns >= s.frame_t_ns));
    // Paced at the recorded 10 ms: 300 frames span about 3 s of the present.
    let span_s = (frames.last().unwrap().frame_t_ns - frames[0].frame_t_ns) as f64 * 1e-9;
    assert!(
        (2.5..4.5).contains(&span_s),
        "statuses span {span_s:.2} s of wall clock"
    );
    // The estimate is the recorded run's: the level still rises to DANGER.
    let levels: Vec<u8> = frames.iter().map(|s| s.level).collect();
    assert_eq!(levels.first(), Some(&0));
    assert_eq!(levels.last(), Some(&3), "{levels:?}");
    remove_shm(&prefix);
}

#[test]
fn stamp_now_refuses_an_unpaced_file() {
    let d = rig::test_dir("stamp0");
    let cfg = config(&d, &format!("rwt{}z_", std::process::id()));
    let log = slope_log(&d);
    let out = Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
        .arg("--config")
        .arg(&cfg)
        .arg("--source")
        .arg(format!("log:{}", log.display()))
        .args(["--speed", "0", "--stamp-now"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--stamp-now") && err.contains("slope.log"),
        "{err}"
    );
}
