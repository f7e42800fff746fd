//! Real SocketCAN tests on vcan: kernel filters, receive timestamps, silence, and the
//! interface disappearing and coming back. They need vcan0 (and root for `ip link`):
//! run them with `bash ../shared/tools/vcan-vm.sh -- target/debug/deps/vcan-<hash>
//! --test-threads=1` (CI does), or natively where the kernel has vcan. Without vcan they
//! print SKIPPED and how to run them; with ROLLWATCH_REQUIRE_VCAN=1 (CI's VM run) a
//! missing vcan is a failure, never a silent pass.

mod common;

/// What every configuration of these tests adds to `[daemon]`: the frames are sent from
/// this host (a vcan has no other), which rollwatchd drops unless told to take them.
const LOCAL: &str = "accept_local_frames = true";

use std::process::Command;
use std::time::{Duration, Instant, SystemTime};

use rollwatch_core::can::frame::Frame;
use rollwatch_core::can::input::SensorInput;
use rollwatch_io::can::candump::parse_frame;
use rollwatch_io::can::socket::{CanSender, CanSource, SocketConfig, SocketEvent, interface_up};
use rollwatch_io::clock::system_time_ns;

fn have_vcan(iface: &str) -> bool {
    if interface_up(iface) == Some(true) {
        return true;
    }
    if std::env::var("ROLLWATCH_REQUIRE_VCAN").as_deref() == Ok("1") {
        panic!("ROLLWATCH_REQUIRE_VCAN=1 but {iface} is not up");
    }
    eprintln!(
        "SKIPPED: no {iface} on this kernel. Run: cargo test --no-run --test vcan && \
         bash ../shared/tools/vcan-vm.sh -- $(ls -t target/debug/deps/vcan-* | grep -v '\\.d$' | head -1) --test-threads=1"
    );
    false
}

fn frame(text: &str) -> Frame {
    parse_frame(text.as_bytes(), 0).unwrap()
}

/// Polls until `n` frames arrived or `within` passed.
fn collect(src: &mut CanSource, n: usize, within: Duration) -> Vec<Frame> {
    let end = Instant::now() + within;
    let mut out = vec![];
    while out.len() < n && Instant::now() < end {
        if let SocketEvent::Frame(f) = src.poll() {
            out.push(f);
        }
    }
    out
}

fn default_filters() -> Vec<(u32, u32)> {
    let cfg = rollwatch_io::config::load(std::path::Path::new("config/rollwatch.toml")).unwrap();
    SensorInput::new(&cfg.sensors).can_filters().to_vec()
}

fn ip(args: &str) {
    let ok = Command::new("ip")
        .args(args.split(' '))
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(ok, "ip {args} failed (root needed)");
}

#[test]
fn kernel_filters_deliver_only_the_configured_frames() {
    if !have_vcan("vcan0") {
        return;
    }
    let mut cfg = SocketConfig::new("vcan0");
    // The test sends on this host: take its frames.
    cfg.accept_local_frames = true;
    cfg.filters = default_filters();
    let mut src = CanSource::new(cfg);
    assert!(src.is_up());
    let tx = CanSender::open("vcan0").unwrap();
    for f in [
        "0CF02980#00007D00007D0005", // SSI2 from another source: filtered out
        "0CF00400#F0FF000000FFFFFF", // EEC1: filtered out
        "123#0011",                  // 11-bit: filtered out
        "0CF029E2#00007D00007D0005", // SSI2 from the inclinometer: delivered
        "18F02AE2#007D007D007D0005", // ARI at another priority: delivered
    ] {
        tx.send(&frame(f)).unwrap();
    }
    let got = collect(&mut src, 3, Duration::from_millis(500));
    let ids: Vec<u32> = got.iter().map(|f| f.id).collect();
    assert_eq!(ids, [0x0CF0_29E2, 0x18F0_2AE2]);
    assert_eq!(
        got[0].payload(),
        frame("0CF029E2#00007D00007D0005").payload()
    );
}

#[test]
fn receive_timestamps_are_monotone_and_close_to_send_time() {
    if !have_vcan("vcan0") {
        return;
    }
    let mut cfg = SocketConfig::new("vcan0");
    // The test sends on this host: take its frames.
    cfg.accept_local_frames = true;
    cfg.filters = vec![(0x18FF_0042, 0x03FF_FFFF)];
    let mut src = CanSource::new(cfg);
    let tx = CanSender::open("vcan0").unwrap();
    let mut sent = vec![];
    let mut got = vec![];
    for i in 0..40u8 {
        let t = system_time_ns(SystemTime::now());
        tx.send(&Frame::data(0x18FF_0042, true, &[i], 0).unwrap())
            .unwrap();
        sent.push(t);
        got.extend(collect(&mut src, 1, Duration::from_millis(200)));
        std::thread::sleep(Duration::from_millis(2));
    }
    assert_eq!(got.len(), 40);
    let mut worst_ns = 0i64;
    for (i, f) in got.iter().enumerate() {
        assert_eq!(f.payload(), &[i as u8]);
        let age = f.t_ns - sent[i];
        worst_ns = worst_ns.max(age.abs());
        assert!(
            age.abs() < 50_000_000,
            "frame {i}: receive stamp {age} ns from send"
        );
        if i > 0 {
            assert!(f.t_ns > got[i - 1].t_ns, "not monotone at {i}");
        }
    }
    println!(
        "40 frames, kernel stamp within {:.3} ms of the send",
        worst_ns as f64 / 1e6
    );
    assert_eq!(src.counters.missing_timestamps, 0);
}

#[test]
fn silence_is_reported_as_timeouts() {
    if !have_vcan("vcan0") {
        return;
    }
    let mut cfg = SocketConfig::new("vcan0");
    // The test sends on this host: take its frames.
    cfg.accept_local_frames = true;
    cfg.filters = vec![(0x18FF_0099, 0x03FF_FFFF)];
    cfg.read_timeout = Duration::from_millis(50);
    let mut src = CanSource::new(cfg);
    let t0 = Instant::now();
    assert_eq!(src.poll(), SocketEvent::Timeout);
    assert!(t0.elapsed() < Duration::from_secs(2));
}

#[test]
fn missing_interface_is_not_fatal_and_recovers_when_it_appears() {
    if !have_vcan("vcan0") {
        return;
    }
    let name = "rwtest0";
    let _ = Command::new("ip")
        .args(["link", "del", name])
        .stderr(std::process::Stdio::null())
        .status();
    let mut cfg = SocketConfig::new(name);
    // The test sends on this host: take its frames.
    cfg.accept_local_frames = true;
    cfg.read_timeout = Duration::from_millis(50);
    cfg.backoff_min = Duration::from_millis(20);
    cfg.backoff_max = Duration::from_millis(100);
    let mut src = CanSource::new(cfg);
    assert!(!src.is_up());
    assert_eq!(src.poll(), SocketEvent::Timeout);

    ip(&format!("link add {name} type vcan"));
    ip(&format!("link set {name} up"));
    let end = Instant::now() + Duration::from_secs(3);
    let mut up = false;
    while Instant::now() < end && !up {
        up = src.poll() == SocketEvent::Up;
    }
    assert!(up, "the source did not report the interface coming up");

    // Deleting it mid-stream: reported as down, never a panic or an exit.
    let tx = CanSender::open(name).unwrap();
    tx.send(&frame("18FF0042#01")).unwrap();
    assert!(matches!(src.poll(), SocketEvent::Frame(_)));
    drop(tx);
    ip(&format!("link del {name}"));
    let end = Instant::now() + Duration::from_secs(3);
    let mut down = false;
    while Instant::now() < end && !down {
        down = matches!(src.poll(), SocketEvent::Down { .. });
    }
    assert!(down, "deleting the interface was not reported");
    assert!(!src.is_up());

    // Re-created: back up without restarting anything, and frames flow again.
    ip(&format!("link add {name} type vcan"));
    ip(&format!("link set {name} up"));
    let end = Instant::now() + Duration::from_secs(3);
    let mut up = false;
    while Instant::now() < end && !up {
        up = src.poll() == SocketEvent::Up;
    }
    assert!(up, "the source did not reopen the re-created interface");
    let tx = CanSender::open(name).unwrap();
    tx.send(&frame("18FF0042#02")).unwrap();
    let got = collect(&mut src, 1, Duration::from_millis(500));
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].payload(), &[2]);
    assert!(src.counters.downs >= 1 && src.counters.reopens >= 2);
    ip(&format!("link del {name}"));
}

#[test]
fn interface_set_down_is_reported_and_recovers() {
    if !have_vcan("vcan0") {
        return;
    }
    let name = "rwtest1";
    let _ = Command::new("ip")
        .args(["link", "del", name])
        .stderr(std::process::Stdio::null())
        .status();
    ip(&format!("link add {name} type vcan"));
    ip(&format!("link set {name} up"));
    let mut cfg = SocketConfig::new(name);
    // The test sends on this host: take its frames.
    cfg.accept_local_frames = true;
    cfg.read_timeout = Duration::from_millis(50);
    cfg.backoff_min = Duration::from_millis(20);
    cfg.backoff_max = Duration::from_millis(100);
    let mut src = CanSource::new(cfg);
    assert!(src.is_up());
    ip(&format!("link set {name} down"));
    let end = Instant::now() + Duration::from_secs(3);
    let mut down = false;
    while Instant::now() < end && !down {
        down = matches!(src.poll(), SocketEvent::Down { .. });
    }
    assert!(down, "link down was not reported");
    ip(&format!("link set {name} up"));
    let end = Instant::now() + Duration::from_secs(3);
    let mut up = false;
    while Instant::now() < end && !up {
        up = src.poll() == SocketEvent::Up;
    }
    assert!(up);
    ip(&format!("link del {name}"));
}

#[test]
fn candump_from_can_utils_reads_what_we_send() {
    // can-utils' candump records our frames in the format our parser reads.
    if !have_vcan("vcan1") {
        return;
    }
    let Ok(child) = Command::new("candump")
        .args(["-L", "-n", "2", "vcan1"])
        .stdout(std::process::Stdio::piped())
        .spawn()
    else {
        eprintln!("SKIPPED: candump (can-utils) not installed");
        return;
    };
    std::thread::sleep(Duration::from_millis(300));
    let tx = CanSender::open("vcan1").unwrap();
    tx.send(&frame("0CF029E2#00007D00007D0005")).unwrap();
    tx.send(&frame("123#R")).unwrap();
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    let recs: Vec<_> = text
        .lines()
        .map(|l| rollwatch_io::can::candump::parse_line(l).unwrap())
        .collect();
    assert_eq!(recs.len(), 2, "{text}");
    let rollwatch_io::can::candump::Record::Frame(f) = &recs[0] else {
        panic!()
    };
    assert_eq!((f.iface.as_str(), f.frame.id), ("vcan1", 0x0CF0_29E2));
}

#[test]
fn canplayer_replays_a_log_we_wrote() {
    // Our writer's output is what can-utils' canplayer reads: write a log, play it onto
    // vcan1 and receive every frame in order.
    if !have_vcan("vcan1") {
        return;
    }
    let mut text = Vec::new();
    let frames: Vec<Frame> = (0..5u8)
        .map(|i| {
            Frame::data(
                0x18FF_0042,
                true,
                &[i, 0xAA],
                1_700_000_000_000_000_000 + i64::from(i) * 10_000_000,
            )
            .unwrap()
        })
        .collect();
    for f in &frames {
        let lf = rollwatch_io::can::candump::LogFrame {
            iface: "vcan1".try_into().unwrap(),
            frame: *f,
        };
        rollwatch_io::can::candump::write_frame(&mut text, &lf).unwrap();
    }
    let path = std::env::temp_dir().join(format!("rollwatch-canplayer-{}.log", std::process::id()));
    std::fs::write(&path, &text).unwrap();
    let mut cfg = SocketConfig::new("vcan1");
    // The test sends on this host: take its frames.
    cfg.accept_local_frames = true;
    cfg.filters = vec![(0x18FF_0042, 0x03FF_FFFF)];
    let mut src = CanSource::new(cfg);
    let Ok(status) = Command::new("canplayer").arg("-I").arg(&path).status() else {
        eprintln!("SKIPPED: canplayer (can-utils) not installed");
        return;
    };
    assert!(
        status.success(),
        "canplayer refused our log:\n{}",
        String::from_utf8_lossy(&text)
    );
    let got = collect(&mut src, 5, Duration::from_secs(2));
    let payloads: Vec<Vec<u8>> = got.iter().map(|f| f.payload().to_vec()).collect();
    assert_eq!(
        payloads,
        (0..5u8).map(|i| vec![i, 0xAA]).collect::<Vec<_>>()
    );
    let _ = std::fs::remove_file(&path);
}

#[test]
fn live_level_calibration_on_vcan() {
    // The operator presses Enter; rollwatch measures 1 s of SSI2 + ACCS from the bus.
    if !have_vcan("vcan0") {
        return;
    }
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let s2 = stop.clone();
    let sender = std::thread::spawn(move || {
        let tx = CanSender::open("vcan0").unwrap();
        // Level ground seen by a sensor whose mounting (sensor → body) is a −2° roll:
        // it reads roll −2°.
        let roll = ((-2.0 + 250.0) * 32768.0) as u32;
        let ssi2 = format!(
            "0CF029E2#00007D{:02X}{:02X}{:02X}0005",
            roll & 0xFF,
            (roll >> 8) & 0xFF,
            roll >> 16
        );
        let (y, z) = (
            ((-9.81 * 2f64.to_radians().sin() + 320.0) / 0.01).round() as u16,
            ((9.81 * 2f64.to_radians().cos() + 320.0) / 0.01).round() as u16,
        );
        let accs = format!(
            "0CF02DE2#{:02X}{:02X}007D{:02X}{:02X}0005",
            y & 0xFF,
            y >> 8,
            z & 0xFF,
            z >> 8
        );
        while !s2.load(std::sync::atomic::Ordering::Relaxed) {
            tx.send(&frame(&ssi2)).unwrap();
            tx.send(&frame(&accs)).unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
    });
    // The default configuration, taking the frames this test sends from this host.
    let d = std::env::temp_dir().join(format!("rollwatch-vcal-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let cal_cfg = crate::common::rig::Config::new(&d, "rwvcal_")
        .daemon_extra(LOCAL)
        .write();
    let mut child = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "calibrate",
            "level",
            "--can",
            "vcan0",
            "--seconds",
            "1",
            "--config",
        ])
        .arg(&cal_cfg)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write as _;
    child.stdin.take().unwrap().write_all(b"\n").unwrap();
    let out = child.wait_with_output().unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    sender.join().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("inclinometer: mounting roll -2.000°, pitch +0.000°"),
        "{text}"
    );
    assert!(text.contains("imu-accel: mounting roll -1.9"), "{text}");
}

// ---------------------------------------------------------------------------------------
// rollwatchd on a real (virtual) bus.

mod daemon_on_vcan {
    use super::*;
    use rollwatch_core::status::{StabilityStatus, daemon_flags};

    fn isolated_config(tag: &str) -> (std::path::PathBuf, String) {
        let d = std::env::temp_dir().join(format!("rollwatch-vd-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let prefix = format!("rwv{}{tag}_", std::process::id());
        let p = crate::common::rig::Config::new(&d, &prefix)
            .heartbeat_ms(50)
            .no_state_dir()
            .daemon_extra(LOCAL)
            .write();
        (p, prefix)
    }

    use crate::common::iox::{node, status_subscriber};

    fn start(
        cfg: &std::path::Path,
        iface: &str,
        record: Option<&std::path::Path>,
    ) -> std::process::Child {
        let mut c = Command::new(env!("CARGO_BIN_EXE_rollwatchd"));
        c.arg("--config").arg(cfg).args([
            "--source",
            &format!("can:{iface}"),
            "--log-level",
            "warn",
        ]);
        if let Some(r) = record {
            c.arg("--record").arg(r);
        }
        c.stderr(std::process::Stdio::inherit()).spawn().unwrap()
    }

    fn ssi2(beta: f64) -> String {
        crate::common::ssi2_text(beta, 90.0)
    }

    fn term(child: std::process::Child) {
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "rollwatchd exit {:?}", out.status);
    }

    /// Issue #26, finding 3: any local user's raw CAN socket could put frames on the bus
    /// the daemon reads (15 363 level-ground frames at SA 0xE2 during a 27° drive, used).
    /// Through a vxcan pair the sensors' frames arrive as from the wire; an unprivileged
    /// user's frames sent on the daemon's own end are flagged by the kernel as sent on
    /// this host (MSG_DONTROUTE): dropped, counted, never believed. A second sender
    /// through the tunnel (on the wire, as another node would be) puts the sensor in
    /// conflict: flagged, FAULT, never its level ground.
    #[test]
    fn frames_sent_on_this_host_are_dropped_and_a_second_sender_on_the_wire_is_flagged() {
        if !have_vcan("vcan0") {
            return;
        }
        let Some(attacker) = crate::common::rig::TestUser::new("can") else {
            return;
        };
        let (far, near) = ("rwvxa", "rwvxb");
        let _ = Command::new("ip")
            .args(["link", "del", far])
            .stderr(std::process::Stdio::null())
            .status();
        ip(&format!("link add {far} type vxcan peer name {near}"));
        ip(&format!("link set {far} up"));
        ip(&format!("link set {near} up"));
        // The default: local frames not taken.
        let d = std::env::temp_dir().join(format!("rollwatch-vd-local-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let prefix = format!("rwv{}local_", std::process::id());
        let cfg = crate::common::rig::Config::new(&d, &prefix)
            .heartbeat_ms(50)
            .no_state_dir()
            .write();
        let daemon = start(&cfg, near, None);
        let node = node(&prefix);
        let sub = status_subscriber(&node);
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let second = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (s1, s2) = (stop.clone(), second.clone());
        let sensors = std::thread::spawn(move || {
            let tx = CanSender::open(far).unwrap();
            while !s1.load(std::sync::atomic::Ordering::Relaxed) {
                tx.send(&frame(&ssi2(27.0))).unwrap();
                if s2.load(std::sync::atomic::Ordering::Relaxed) {
                    tx.send(&frame(&ssi2(0.0))).unwrap();
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        });
        wait_for_status(
            &sub,
            None,
            &|s| (2..4).contains(&s.level),
            "WARNING or DANGER on the 27° slope from the far end",
        );
        // The attacker, unprivileged, sends level ground on the daemon's own end; every
        // status meanwhile is read.
        let level = ssi2(0.0);
        let mut sh = Command::new("sh");
        sh.args([
            "-c",
            &format!("for i in $(seq 100); do cansend {near} {level} || exit 1; sleep 0.01; done"),
        ]);
        crate::common::rig::as_user(&mut sh, attacker.uid, attacker.gid, &[]);
        let mut sh = sh.stderr(std::process::Stdio::piped()).spawn().unwrap();
        let mut during = vec![];
        let status = loop {
            while let Some(s) = sub.receive().unwrap() {
                during.push(*s);
            }
            if let Some(st) = sh.try_wait().unwrap() {
                break st;
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        assert!(status.success(), "cansend as {}", attacker.name);
        assert!(!during.is_empty());
        assert!(
            during
                .iter()
                .all(|s| s.level != 0 && (s.beta_deg.is_nan() || s.beta_deg >= 20.0)),
            "the local sender was believed"
        );
        let v = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
            .args(["status", "--json", "--config"])
            .arg(&cfg)
            .output()
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&v.stdout).unwrap();
        let dropped = v["local_frames_dropped"].as_u64().unwrap();
        println!("local frames dropped: {dropped}");
        assert_eq!(dropped, 100, "every frame of the local sender dropped: {v}");
        // A second sender through the tunnel: in conflict, flagged.
        second.store(true, std::sync::atomic::Ordering::Relaxed);
        let s = wait_for_status(
            &sub,
            None,
            &|s| s.flags & daemon_flags::SENSOR_CONFLICT != 0,
            "SENSOR_CONFLICT",
        );
        assert_ne!(s.level, 0);
        std::thread::sleep(Duration::from_millis(500));
        let mut after = vec![];
        while let Some(s) = sub.receive().unwrap() {
            after.push(*s);
        }
        assert!(
            after
                .iter()
                .all(|s| s.level != 0 && (s.beta_deg.is_nan() || s.beta_deg >= 20.0)),
            "the second sender was believed"
        );
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        sensors.join().unwrap();
        term(daemon);
        let _ = Command::new("ip").args(["link", "del", far]).status();
        drop((sub, node));
        crate::common::iox::remove_shm(&prefix);
    }

    #[test]
    fn canplayer_log_through_rollwatchd_equals_offline_replay_of_its_recording() {
        if !have_vcan("vcan0") {
            return;
        }
        let (cfg, prefix) = isolated_config("a");
        let dir = cfg.parent().unwrap().to_path_buf();
        let mut log = String::new();
        for i in 0..200 {
            let t = 1_700_000_000.0 + i as f64 * 0.01;
            log.push_str(&format!(
                "({t:.6}) can0 {}\n",
                ssi2(5.0 + 20.0 * i as f64 / 200.0)
            ));
        }
        let log_path = dir.join("slope.log");
        std::fs::write(&log_path, log).unwrap();
        let rec = dir.join("recorded.log");
        let node = node(&prefix);
        let daemon = start(&cfg, "vcan0", Some(&rec));
        let sub = status_subscriber(&node);
        std::thread::sleep(Duration::from_millis(300));
        // Play while draining: the subscriber buffer holds 16 samples.
        let mut player = Command::new("canplayer")
            .arg("-I")
            .arg(&log_path)
            .arg("vcan0=can0")
            .spawn()
            .unwrap();
        let mut got = vec![];
        let mut end = Instant::now() + Duration::from_secs(30);
        let mut played = false;
        while Instant::now() < end {
            while let Some(s) = sub.receive().unwrap() {
                got.push(s.0);
            }
            if !played && player.try_wait().unwrap().is_some() {
                played = true;
                end = Instant::now() + Duration::from_millis(500);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(played && player.wait().unwrap().success());
        term(daemon);
        let frames: Vec<StabilityStatus> = got
            .into_iter()
            .filter(|s| s.flags & daemon_flags::HEARTBEAT == 0)
            .collect();
        // Offline: the same core over the daemon's own recording (kernel timestamps).
        let c = rollwatch_io::config::load(&cfg).unwrap();
        let envs = rollwatch_core::envelope::implement_envelopes(&c, c.model).unwrap();
        let mut p = rollwatch_core::pipeline::Pipeline::new(&c, c.model, envs, 0);
        let text = std::fs::read_to_string(&rec).unwrap();
        let mut want = vec![];
        for line in text.lines() {
            if let rollwatch_io::can::candump::Record::Frame(lf) =
                rollwatch_io::can::candump::parse_line(line).unwrap()
            {
                if let Some(o) = p.handle_frame(&lf.frame) {
                    want.push(o.status);
                }
            }
        }
        assert_eq!(want.len(), 200, "all 200 frames recorded and used");
        assert!(
            frames.len() >= 190,
            "received {} frame statuses",
            frames.len()
        );
        for s in &frames {
            let w = want
                .iter()
                .find(|w| w.frame_t_ns == s.frame_t_ns)
                .expect("offline status");
            assert_eq!(
                (
                    s.level,
                    s.beta_deg.to_bits(),
                    s.margin1_deg.to_bits(),
                    s.ratio.to_bits()
                ),
                (
                    w.level,
                    w.beta_deg.to_bits(),
                    w.margin1_deg.to_bits(),
                    w.ratio.to_bits()
                )
            );
        }
        assert!(
            frames.iter().any(|s| s.level >= 2),
            "the slope reached WARNING"
        );
        println!(
            "{} live statuses over vcan equal the offline replay of the recording",
            frames.len()
        );
    }

    #[test]
    fn interface_removed_and_recreated_gives_fault_then_recovery() {
        if !have_vcan("vcan0") {
            return;
        }
        let iface = "rwd0";
        fresh_vcan(iface);
        let (cfg, prefix) = isolated_config("b");
        let node = node(&prefix);
        let daemon = start(&cfg, iface, None);
        let sub = status_subscriber(&node);
        let tx = CanSender::open(iface).unwrap();
        let wait_for =
            |pred: &dyn Fn(&StabilityStatus) -> bool, what: &str, tx: Option<&CanSender>| {
                wait_for_status(&sub, tx, pred, what)
            };
        let ok = wait_for(&|s| s.level == 0, "OK on a 10° slope", Some(&tx));
        assert_eq!(ok.flags & daemon_flags::BUS_DOWN, 0);
        drop(tx);
        ip(&format!("link del {iface}"));
        let down = wait_for(&|s| s.flags & daemon_flags::BUS_DOWN != 0, "BUS_DOWN", None);
        assert_eq!(down.level, 4);
        ip(&format!("link add {iface} type vcan"));
        ip(&format!("link set {iface} up"));
        std::thread::sleep(Duration::from_millis(500));
        let tx = CanSender::open(iface).unwrap();
        let back = wait_for(
            &|s| s.level == 0 && s.flags & daemon_flags::BUS_DOWN == 0,
            "recovery",
            Some(&tx),
        );
        assert!(back.beta_deg.is_finite());
        term(daemon);
        ip(&format!("link del {iface}"));
    }

    /// A new, up vcan interface `iface` (deleted first if a failed run left it).
    fn fresh_vcan(iface: &str) {
        let _ = Command::new("ip")
            .args(["link", "del", iface])
            .stderr(std::process::Stdio::null())
            .status();
        ip(&format!("link add {iface} type vcan"));
        ip(&format!("link set {iface} up"));
    }

    /// The first status `pred` accepts within 5 s; with `tx`, an SSI2 frame of a 10° slope
    /// is sent every 20 ms meanwhile.
    fn wait_for_status(
        sub: &crate::common::iox::StatusSubscriber,
        tx: Option<&CanSender>,
        pred: &dyn Fn(&StabilityStatus) -> bool,
        what: &str,
    ) -> StabilityStatus {
        let end = Instant::now() + Duration::from_secs(5);
        loop {
            if let Some(t) = tx {
                let _ = t.send(&frame(&ssi2(10.0)));
            }
            while let Some(s) = sub.receive().unwrap() {
                if pred(&s) {
                    return s.0;
                }
            }
            assert!(Instant::now() < end, "timed out waiting for {what}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Writes one error frame (CAN_ERR_FLAG | class) on `iface`, as a controller reports
    /// bus-off: the kernel loops it back on vcan like any frame.
    fn send_error_frame(iface: &str, class: u32) {
        #[repr(C)]
        struct CanFrame {
            id: u32,
            len: u8,
            _pad: [u8; 3],
            data: [u8; 8],
        }
        unsafe {
            let fd = libc::socket(libc::PF_CAN, libc::SOCK_RAW, libc::CAN_RAW);
            assert!(fd >= 0);
            let name = std::ffi::CString::new(iface).unwrap();
            let mut addr: libc::sockaddr_can = std::mem::zeroed();
            addr.can_family = libc::AF_CAN as u16;
            addr.can_ifindex = libc::if_nametoindex(name.as_ptr()) as i32;
            assert_eq!(
                libc::bind(
                    fd,
                    (&addr as *const libc::sockaddr_can).cast(),
                    std::mem::size_of::<libc::sockaddr_can>() as u32
                ),
                0
            );
            let f = CanFrame {
                id: 0x2000_0000 | class,
                len: 8,
                _pad: [0; 3],
                data: [0; 8],
            };
            let n = libc::write(
                fd,
                (&f as *const CanFrame).cast(),
                std::mem::size_of::<CanFrame>(),
            );
            assert_eq!(
                n as usize,
                std::mem::size_of::<CanFrame>(),
                "error frame sent"
            );
            libc::close(fd);
        }
    }

    /// The monitor only listens: on a bus where rollwatchd runs (and is asked to switch
    /// its implement), every frame another socket sees is one this test sent.
    #[test]
    fn the_daemon_never_transmits_on_the_bus() {
        if !have_vcan("vcan0") {
            return;
        }
        let iface = "vcantx";
        fresh_vcan(iface);
        let (cfg, prefix) = isolated_config("tx");
        let daemon = start(&cfg, iface, None);
        let node = node(&prefix);
        let sub = status_subscriber(&node);
        let mut monitor = CanSource::new(SocketConfig {
            accept_local_frames: true,
            ..SocketConfig::new(iface)
        });
        let tx = CanSender::open(iface).unwrap();
        let texts = [
            ssi2(12.0),
            "0CF02DE2#007D007D007D0005".to_string(), // ACCS
            "18FEF147#FF00FFFFFFFFFFFF".to_string(), // unrelated
            "0CF029E2#R".to_string(),                // remote
        ];
        let mut sent = 0;
        for i in 0..200 {
            tx.send(&frame(&texts[i % texts.len()])).unwrap();
            sent += 1;
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
            .args(["implement", "set", "sprayer", "--config"])
            .arg(&cfg)
            .output()
            .unwrap();
        let seen = collect(&mut monitor, sent + 1, Duration::from_secs(2));
        assert_eq!(seen.len(), sent, "frames on the bus: only the test's");
        let mut got = 0;
        while sub.receive().unwrap().is_some() {
            got += 1;
        }
        assert!(got > 0, "the daemon ran");
        term(daemon);
        ip(&format!("link del {iface}"));
    }

    /// SCHED_FIFO and mlockall from the limits alone (as the unit gives them:
    /// LimitRTPRIO=90, LimitMEMLOCK=infinity) for a user without any capability.
    #[test]
    fn realtime_from_the_limits_alone_without_any_capability() {
        if !have_vcan("vcan0") {
            return;
        }
        let (cfg, prefix) = isolated_config("rt");
        let mut text = std::fs::read_to_string(&cfg).unwrap();
        let d = cfg.parent().unwrap();
        let iox = d.join("iox");
        std::fs::create_dir_all(&iox).unwrap();
        // The daemon's user's own, closed to others (rollwatch refuses any other).
        std::fs::set_permissions(&iox, std::os::unix::fs::PermissionsExt::from_mode(0o700))
            .unwrap();
        text = text.replace(
            "[daemon]\n",
            &format!("[daemon]\niceoryx2_root_path = \"{}/\"\n", iox.display()),
        );
        text.push_str("\n[realtime]\npriority = 50\nmlockall = true\nrequired = true\n");
        std::fs::write(&cfg, text).unwrap();
        let chown = Command::new("chown")
            .args(["-R", "65534:65534"])
            .arg(d)
            .status()
            .unwrap();
        assert!(chown.success());
        let mut c = Command::new("prlimit");
        c.args(["--rtprio=90", "--memlock=unlimited", "setpriv"])
            .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .args(["--inh-caps=-all", "--bounding-set=-all"])
            .arg(env!("CARGO_BIN_EXE_rollwatchd"))
            .arg("--config")
            .arg(&cfg)
            .args(["--source", "can:vcan0", "--log-level", "info"])
            .stderr(std::process::Stdio::piped());
        let child = c.spawn().unwrap();
        let pid = child.id();
        std::thread::sleep(Duration::from_secs(3));
        // prlimit execs setpriv execs rollwatchd: the same pid.
        let sched = std::fs::read_to_string(format!("/proc/{pid}/sched")).unwrap_or_default();
        let caps = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        unsafe { libc::kill(pid as i32, libc::SIGTERM) };
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        println!("{err}");
        assert!(out.status.success(), "{err}");
        assert!(err.contains("real-time settings applied"), "{err}");
        let policy = sched
            .lines()
            .find(|l| l.starts_with("policy"))
            .unwrap_or_default()
            .to_string();
        assert!(policy.ends_with(" 1"), "SCHED_FIFO: {policy}");
        assert!(
            caps.lines()
                .any(|l| l.starts_with("CapEff:") && l.ends_with("0000000000000000")),
            "no effective capability: {caps}"
        );
        let _ = prefix;
    }

    /// What rollwatch-vcan@.service runs (ip link add … type vcan) needs CAP_NET_ADMIN and
    /// nothing else: as an unprivileged user with that one capability it works, without
    /// it it does not.
    #[test]
    fn the_vcan_unit_needs_cap_net_admin_only() {
        if !have_vcan("vcan0") {
            return;
        }
        let run = |caps: &str| {
            Command::new("setpriv")
                .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
                .arg(format!("--inh-caps=-all{caps}"))
                .arg(format!("--ambient-caps=-all{caps}"))
                .arg(format!("--bounding-set=-all{caps}"))
                .args(["ip", "link", "add", "dev", "vcanunit", "type", "vcan"])
                .status()
                .unwrap()
                .success()
        };
        assert!(!run(""), "no capability: refused");
        assert!(run(",+net_admin"), "CAP_NET_ADMIN: the link is made");
        ip("link del vcanunit");
    }

    /// Error frames that are not bus-off (a controller's error-passive report, a
    /// protocol violation) are counted by `rollwatch status` as in a replay of the same
    /// traffic — they used to vanish on live CAN (`Event::Idle`), 0 error frames shown —
    /// and recorded in the black box; the level and the statuses go on.
    #[test]
    fn error_frames_are_counted_and_recorded_on_live_can() {
        if !have_vcan("vcan0") {
            return;
        }
        let iface = "rwerr";
        fresh_vcan(iface);
        let (cfg, prefix) = isolated_config("err");
        let rec = cfg.with_file_name("black-box.log");
        let node = node(&prefix);
        let daemon = start(&cfg, iface, Some(&rec));
        let sub = status_subscriber(&node);
        let tx = CanSender::open(iface).unwrap();
        wait_for_status(&sub, Some(&tx), &|s| s.level == 0, "OK on a 10° slope");
        send_error_frame(iface, 0x04); // CAN_ERR_CRTL
        send_error_frame(iface, 0x08); // CAN_ERR_PROT
        send_error_frame(iface, 0x80); // CAN_ERR_BUSERROR
        let after = wait_for_status(&sub, Some(&tx), &|s| s.level == 0, "OK after the errors");
        assert_eq!(after.flags & daemon_flags::BUS_DOWN, 0);
        let o = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
            .arg("status")
            .arg("--json")
            .arg("--config")
            .arg(&cfg)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["error_frames"], 3, "{v}");
        term(daemon);
        let text = std::fs::read_to_string(&rec).unwrap();
        for id in ["20000004#", "20000008#", "20000080#"] {
            assert!(text.contains(id), "{id} not in the black box:\n{text}");
        }
        ip(&format!("link del {iface}"));
    }

    /// A bus that carries only error frames (the sensors silent, the controller
    /// reporting protocol errors every 2 ms): the heartbeats go on and turn FAULT when the
    /// inclinometer is stale — frames that make no status never hold a heartbeat back.
    #[test]
    fn heartbeats_go_on_through_a_flood_of_error_frames() {
        if !have_vcan("vcan0") {
            return;
        }
        let iface = "rwflood";
        fresh_vcan(iface);
        let (cfg, prefix) = isolated_config("flood");
        let node = node(&prefix);
        let daemon = start(&cfg, iface, None);
        let sub = status_subscriber(&node);
        let tx = CanSender::open(iface).unwrap();
        wait_for_status(&sub, Some(&tx), &|s| s.level == 0, "OK on a 10° slope");
        let end = Instant::now() + Duration::from_secs(2);
        let mut got = vec![];
        while Instant::now() < end {
            send_error_frame(iface, 0x08); // CAN_ERR_PROT
            while let Some(s) = sub.receive().unwrap() {
                got.push(*s);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let heartbeats = got
            .iter()
            .filter(|s| s.flags & daemon_flags::HEARTBEAT != 0)
            .count();
        println!(
            "{} statuses in 2 s of error frames, {heartbeats} heartbeats",
            got.len()
        );
        // 50 ms heartbeats: 40 in 2 s.
        assert!(heartbeats >= 30, "{heartbeats} heartbeats in 2 s");
        assert!(
            got.last().is_some_and(|s| s.level == 4),
            "FAULT once the inclinometer is stale: {:?}",
            got.last().map(|s| s.level)
        );
        term(daemon);
        ip(&format!("link del {iface}"));
    }

    #[test]
    fn bus_off_error_frame_gives_fault_bus_down_then_recovery_on_traffic() {
        if !have_vcan("vcan0") {
            return;
        }
        let iface = "rwd1";
        fresh_vcan(iface);
        let (cfg, prefix) = isolated_config("o");
        let node = node(&prefix);
        let daemon = start(&cfg, iface, None);
        let sub = status_subscriber(&node);
        let tx = CanSender::open(iface).unwrap();
        let wait_for = |pred: &dyn Fn(&StabilityStatus) -> bool, what: &str, send: bool| {
            wait_for_status(&sub, send.then_some(&tx), pred, what)
        };
        wait_for(&|s| s.level == 0, "OK on a 10° slope", true);
        send_error_frame(iface, 0x40); // CAN_ERR_BUSOFF
        let down = wait_for(
            &|s| s.flags & daemon_flags::BUS_DOWN != 0,
            "BUS_DOWN",
            false,
        );
        assert_eq!(down.level, 4);
        assert!(down.margin1_deg.is_nan());
        // The controller recovers and traffic flows again: no restart needed.
        send_error_frame(iface, 0x100); // CAN_ERR_RESTARTED
        let back = wait_for(
            &|s| s.level == 0 && s.flags & daemon_flags::BUS_DOWN == 0,
            "recovery",
            true,
        );
        assert!(back.beta_deg.is_finite());
        term(daemon);
        ip(&format!("link del {iface}"));
    }

    /// Issue #27's acceptance on a real bus: a tractor on a 20° side slope tips — its
    /// tilt rising at 35°/s through β2 (32.4°) to lie on its side — and the daemon says
    /// OVERTURNED within 1 s of the tilt passing β2 + 5°; the alarm command runs after the
    /// countdown (3 s here) with the event; the event file holds the `pre_s` (10 s here;
    /// 60 s by default, checked offline in tests/it/recorder.rs) before its DANGER.
    #[test]
    fn an_overturn_on_vcan_is_detected_within_a_second_alarmed_and_recorded() {
        if !have_vcan("vcan0") {
            return;
        }
        let d = std::env::temp_dir().join(format!("rollwatch-vd-ot-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let prefix = format!("rwv{}ot_", std::process::id());
        let script = d.join("help.sh");
        std::fs::write(
            &script,
            format!(
                "#!/bin/sh\ncat > '{0}/event.part' && mv '{0}/event.part' '{0}/event.json'\n",
                d.display()
            ),
        )
        .unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
        let cfg = crate::common::rig::Config::new(&d, &prefix)
            .heartbeat_ms(50)
            .daemon_extra(&format!(
                "{LOCAL}\n[alarm]\ncountdown_s = 3\ncommand = [\"{}\"]\n[recorder]\npre_s = 10\npost_s = 5\n",
                script.display()
            ))
            .write();
        let daemon = start(&cfg, "vcan0", None);
        let node = node(&prefix);
        let sub = status_subscriber(&node);
        let tx = CanSender::open("vcan0").unwrap();
        // 12 s standing on 20°, then the tip, then lying there.
        let t0 = Instant::now();
        let mut tip_at = None;
        let mut overturned_at = None;
        let mut k = 0u64;
        while t0.elapsed() < Duration::from_secs(25) {
            let t = t0.elapsed().as_secs_f64();
            let beta = if t < 12.0 {
                20.0
            } else {
                (20.0 + 35.0 * (t - 12.0)).min(90.0)
            };
            if beta >= 32.45 + 5.0 && tip_at.is_none() {
                tip_at = Some(Instant::now());
            }
            tx.send(&frame(&crate::common::ssi2_text(beta, 90.0)))
                .unwrap();
            k += 1;
            while let Some(s) = sub.receive().unwrap() {
                if overturned_at.is_none() && s.flags & daemon_flags::OVERTURNED != 0 {
                    overturned_at = Some(Instant::now());
                }
            }
            if d.join("event.json").exists() && t > 20.0 {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let tip_at = tip_at.expect("the tilt passed β2 + 5°");
        let at = overturned_at.expect("OVERTURNED");
        let after = at.duration_since(tip_at).as_secs_f64();
        println!("{k} frames; OVERTURNED {after:.2} s after the tilt passed β2 + 5°");
        assert!(
            at >= tip_at && after <= 1.0,
            "OVERTURNED {after:.2} s after"
        );
        let event: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.join("event.json")).expect("the alarm command ran"),
        )
        .unwrap();
        assert_eq!(event["event"], "overturn");
        term(daemon);
        let l = rollwatch_io::event_file::list(&d.join("state/events"));
        assert_eq!(l.len(), 1, "{l:?}");
        let ev = rollwatch_io::event_file::read(&l[0].path).unwrap();
        assert_eq!(ev.header["opened_by"], "danger");
        let held = ev.header["pre_held_s"].as_f64().unwrap();
        assert!((9.9..=10.0).contains(&held), "pre_held_s {held}");
        use rollwatch_core::recorder::record::{Record, TriggerKind};
        assert!(
            ev.records
                .iter()
                .any(|r| matches!(r, Record::Trigger(t) if t.kind == TriggerKind::Overturn))
        );
        assert!(l[0].locked);
        // Frames stamped on reception from the socket, heartbeats judged at the loop's
        // "now": the event replays through the core to the bit.
        let o = crate::common::rig::rollwatch(&cfg, &["events", "replay", "1"])
            .output()
            .unwrap();
        let t = crate::common::rig::output_text(&o);
        println!("{t}");
        assert!(
            o.status.success() && t.contains("identical to the bit"),
            "{t}"
        );
        drop((sub, node));
        crate::common::iox::remove_shm(&prefix);
    }
}

mod replay_on_vcan {
    use super::*;

    #[test]
    fn replay_onto_vcan_keeps_the_recorded_timing() {
        if !have_vcan("vcan1") {
            return;
        }
        let log = concat!(env!("CARGO_MANIFEST_DIR"), "/replay/dropout-slope.log");
        let n_frames = std::fs::read_to_string(log).unwrap().lines().count();
        let mut cfg = SocketConfig::new("vcan1");
        // The test sends on this host: take its frames.
        cfg.accept_local_frames = true;
        cfg.read_timeout = Duration::from_millis(50);
        let mut src = CanSource::new(cfg);
        let child = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
            .args(["replay", log, "--onto", "vcan1", "--speed", "4"])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let got = collect(&mut src, n_frames, Duration::from_secs(20));
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        assert_eq!(got.len(), n_frames, "{err}");
        // 12 s of log at speed 4: about 3 s on the bus.
        let span = (got.last().unwrap().t_ns - got[0].t_ns) as f64 * 1e-9;
        assert!((span - 3.0).abs() < 0.3, "span {span} s");
        assert!(err.contains("timing error"), "{err}");
        println!("{err}");
    }

    /// A rollwatchd for a scenario on a bus of its own (`rwsc<i>`), its status service
    /// up: started before any player, so no daemon starts while replays load the
    /// emulated VM (a daemon of the second three once took longer than 30 s to appear
    /// with three players running, CI 2026-12-25).
    struct ScenarioBus {
        name: &'static str,
        iface: String,
        prefix: String,
        daemon: crate::common::iox::Daemon,
    }

    impl ScenarioBus {
        fn start(name: &'static str, i: usize) -> ScenarioBus {
            let iface = format!("rwsc{i}");
            let _ = Command::new("ip")
                .args(["link", "del", &iface])
                .stderr(std::process::Stdio::null())
                .status();
            super::ip(&format!("link add {iface} type vcan"));
            super::ip(&format!("link set {iface} up"));
            let (cfg, prefix) = super::daemon_on_vcan_config(name);
            let mut daemon = crate::common::iox::Daemon::new(
                Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
                    .arg("--config")
                    .arg(&cfg)
                    .args(["--source", &format!("can:{iface}"), "--log-level", "error"])
                    .spawn()
                    .unwrap(),
            );
            let node = crate::common::iox::node(&prefix);
            drop(crate::common::iox::status_subscriber_of(&node, &mut daemon));
            ScenarioBus {
                name,
                iface,
                prefix,
                daemon,
            }
        }

        /// The buses' scenarios replayed onto them at once, in real time: for each, the
        /// levels its daemon published, and how late its player sent its worst frame (ms;
        /// the player's own report). One loop reads every daemon, every 5 ms (a thread
        /// per bus polling each millisecond was load enough to make the emulated VM's
        /// players late).
        fn play_all(buses: &[ScenarioBus]) -> Vec<(Vec<(f64, u8)>, f64)> {
            let nodes: Vec<_> = buses
                .iter()
                .map(|b| crate::common::iox::node(&b.prefix))
                .collect();
            let subs: Vec<_> = nodes
                .iter()
                .map(crate::common::iox::status_subscriber)
                .collect();
            let mut players: Vec<_> = buses
                .iter()
                .map(|b| {
                    let log = format!("{}/replay/{}.log", env!("CARGO_MANIFEST_DIR"), b.name);
                    Some(
                        Command::new(env!("CARGO_BIN_EXE_rollwatch"))
                            .args(["replay", &log, "--onto", &b.iface])
                            .stderr(std::process::Stdio::piped())
                            .spawn()
                            .unwrap(),
                    )
                })
                .collect();
            let t0 = Instant::now();
            let mut levels = vec![Vec::new(); buses.len()];
            let mut reports = vec![String::new(); buses.len()];
            let mut end = Instant::now() + Duration::from_secs(60);
            let mut running = buses.len();
            while Instant::now() < end {
                for (sub, out) in subs.iter().zip(levels.iter_mut()) {
                    while let Some(s) = sub.receive().unwrap() {
                        out.push((t0.elapsed().as_secs_f64(), s.level));
                    }
                }
                for (player, report) in players.iter_mut().zip(reports.iter_mut()) {
                    if player
                        .as_mut()
                        .is_some_and(|p| p.try_wait().unwrap().is_some())
                    {
                        let out = player.take().unwrap().wait_with_output().unwrap();
                        *report = String::from_utf8_lossy(&out.stderr).to_string();
                        running -= 1;
                        if running == 0 {
                            end = Instant::now() + Duration::from_millis(300);
                        }
                    }
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            for p in players.iter_mut().flatten() {
                let _ = p.kill();
            }
            buses
                .iter()
                .zip(levels.into_iter().zip(reports))
                .map(|(b, (out, report))| {
                    eprint!("{}: {report}", b.name);
                    // "timing error: mean M µs, max X µs (at T s of the log)"
                    let late_ms = report
                        .split("max ")
                        .nth(1)
                        .and_then(|r| r.split(' ').next())
                        .and_then(|x| x.parse::<f64>().ok())
                        .map_or(f64::INFINITY, |us| us / 1000.0);
                    (out, late_ms)
                })
                .collect()
        }

        fn stop(self) {
            let _ = self.daemon.stop();
            super::ip(&format!("link del {}", self.iface));
            crate::common::iox::remove_shm(&self.prefix);
        }
    }

    /// A player later than this did not emulate the bus the scenario describes (a burst
    /// of late speed frames is a hard brake to any reader): that run is made again alone.
    const PLAYER_LATE_MS: f64 = 50.0;

    /// One scenario alone on a bus of its own.
    fn scenario_on_own_bus(name: &'static str, i: usize) -> (Vec<(f64, u8)>, f64) {
        let bus = ScenarioBus::start(name, i);
        let st = ScenarioBus::play_all(std::slice::from_ref(&bus)).remove(0);
        bus.stop();
        st
    }

    #[derive(serde::Deserialize, Default)]
    #[allow(dead_code)]
    struct Expect {
        max_level: Option<String>,
        must_reach: Option<String>,
        fault_window: Option<[f64; 2]>,
        lead_s: Option<f64>,
        no_fault_after_s: Option<f64>,
        recovered_by_s: Option<f64>,
        max_terrain_beta_deg: Option<f64>,
    }

    #[test]
    fn scenarios_through_rollwatchd_on_vcan_meet_their_outcomes() {
        if !have_vcan("vcan0") {
            return;
        }
        const LEVELS: [&str; 5] = ["OK", "CAUTION", "WARNING", "DANGER", "FAULT"];
        let lv = |n: &str| LEVELS.iter().position(|l| *l == n).unwrap() as u8;
        // Three at a time, each on a bus of its own (real time: ~50 s rather than ~2 min
        // one after the other); each daemon sees only its scenario's frames. (Six at once
        // made the emulated VM's senders late by up to 80 ms, and once a burst of late
        // speed frames read as braking: contour-15 DANGER in CI, 2026-12-18.)
        let names: [&'static str; 6] = [
            "level-field-work",
            "contour-15",
            "turn-uphill-22-sprayer",
            "downhill-25",
            "dropout-slope",
            "fast-turn-flat",
        ];
        let mut results = Vec::new();
        for (group, chunk) in names.chunks(3).enumerate() {
            // The three daemons up first, then the three players.
            let buses: Vec<_> = chunk
                .iter()
                .enumerate()
                .map(|(k, &name)| ScenarioBus::start(name, group * 3 + k))
                .collect();
            let runs = ScenarioBus::play_all(&buses);
            buses.into_iter().for_each(ScenarioBus::stop);
            results.extend(runs);
        }
        // A run whose player fell behind the log (the emulated VM's senders starved: up
        // to 133 ms once, with three at a time, 2026-12-18) tested the emulator, not the
        // daemon: made again alone, at most twice; still late is a failure that says so.
        let results: Vec<Vec<(f64, u8)>> = names
            .iter()
            .zip(results)
            .enumerate()
            .map(|(i, (&name, (st, late_ms)))| {
                let (mut st, mut late_ms) = (st, late_ms);
                for attempt in 0..2 {
                    if late_ms <= PLAYER_LATE_MS {
                        break;
                    }
                    println!("{name}: the player was {late_ms:.1} ms late: again, alone ({})", attempt + 1);
                    (st, late_ms) = scenario_on_own_bus(name, 10 + i);
                }
                assert!(
                    late_ms <= PLAYER_LATE_MS,
                    "{name}: the player could not keep to the log's timing (max {late_ms:.1} ms late) in three runs"
                );
                st
            })
            .collect();
        for (name, st) in names.into_iter().zip(results) {
            let path = format!("{}/replay/{name}.expect.toml", env!("CARGO_MANIFEST_DIR"));
            let e: Expect = toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
            assert!(st.len() > 500, "{name}: {} statuses", st.len());
            // Ignore the start-up second (sensors not yet fresh), as the offline test does.
            let t_first = st.iter().find(|s| s.1 != 4).map(|s| s.0).unwrap_or(0.0);
            let body: Vec<_> = st.iter().filter(|s| s.0 > t_first + 1.0).collect();
            if let Some(m) = &e.max_level {
                let worst = body
                    .iter()
                    .map(|s| s.1)
                    .filter(|&l| l < 4)
                    .max()
                    .unwrap_or(0);
                assert!(
                    worst <= lv(m),
                    "{name} on vcan: reached {} (max {m})",
                    LEVELS[worst as usize]
                );
            }
            if let Some(r) = &e.must_reach {
                assert!(
                    st.iter().any(|s| s.1 >= lv(r) && s.1 < 4),
                    "{name} on vcan: never {r}"
                );
            }
            if e.fault_window.is_some() {
                let first = body
                    .iter()
                    .position(|s| s.1 == 4)
                    .unwrap_or_else(|| panic!("{name} on vcan: no FAULT"));
                assert!(
                    body[first..].iter().any(|s| s.1 != 4),
                    "{name} on vcan: no recovery"
                );
            } else {
                // The final statuses after the replay ends go stale: not part of the run.
                let running: Vec<_> = body.iter().rev().skip_while(|s| s.1 == 4).collect();
                assert!(
                    running.iter().all(|s| s.1 != 4),
                    "{name} on vcan: FAULT during the run"
                );
            }
            println!(
                "{name}: {} statuses over vcan, outcome as expected",
                st.len()
            );
        }
    }
}

fn daemon_on_vcan_config(tag: &str) -> (std::path::PathBuf, String) {
    let d = std::env::temp_dir().join(format!("rollwatch-vs-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let prefix = format!("rws{}{}_", std::process::id(), tag.len());
    let implement = if tag.contains("sprayer") {
        "sprayer"
    } else {
        "none"
    };
    let p = crate::common::rig::Config::new(&d, &prefix)
        .active_implement(implement)
        .heartbeat_ms(100)
        .no_state_dir()
        .daemon_extra(LOCAL)
        .write();
    (p, prefix)
}
