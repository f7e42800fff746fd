//! The second integrity review (issue #26): the shared /tmp, the bus itself, and what
//! clients show. Each finding is a test here (the ones on a CAN socket in tests/vcan.rs,
//! run in the VM), each a row of README's "What it survives".

use crate::common;

use std::process::Command;

use common::rig;

use crate::common::rig::output_text as text;

/// Finding 6: `--stale-ms` was unbounded (9 000 000 000 000 never showed FAULT on a stopped
/// daemon, u64::MAX wrapped to FAULT always). Now 100–10 000 ms, anything else a usage
/// error naming the option, in `rollwatch watch` and `rollwatch-display` alike.
#[test]
fn survives_an_absurd_stale_limit_refused_with_the_range() {
    let d = rig::test_dir("stale-ms");
    let cfg = rig::config(&d, &rig::prefix("stalems"), "", "");
    for bad in [
        "9000000000000",
        "18446744073709551615",
        "0",
        "99",
        "10001",
        "1.5",
    ] {
        for bin in [
            env!("CARGO_BIN_EXE_rollwatch"),
            env!("CARGO_BIN_EXE_rollwatch-display"),
        ] {
            let mut c = Command::new(bin);
            if bin.ends_with("/rollwatch") {
                c.args(["watch", "--wait", "0"]);
            }
            let o = c
                .arg("--once")
                .args(["--stale-ms", bad])
                .arg("--config")
                .arg(&cfg)
                .output()
                .unwrap();
            let t = text(&o);
            assert_eq!(o.status.code(), Some(2), "{bin} --stale-ms {bad}: {t}");
            assert!(t.contains("--stale-ms"), "{bin} --stale-ms {bad}: {t}");
            assert!(t.contains("100") && t.contains("10000"), "{bin}: {t}");
        }
    }
    // The bounds themselves are taken, and the guard's arithmetic holds at the top.
    let g = rollwatch_ipc::guard::Guard::with_stale_ms(10_000);
    assert!(g.judge(i64::MAX).is_err());
    let o = rig::rollwatch(
        &cfg,
        &["watch", "--once", "--wait", "0", "--stale-ms", "100"],
    )
    .output()
    .unwrap();
    assert_ne!(o.status.code(), Some(2), "{}", text(&o));
}

/// `count` SSI2 lines at 100 Hz from `t0_s` (β 12°, σ 90°).
fn ssi2_lines(t0_s: f64, count: usize) -> String {
    (0..count)
        .map(|i| common::ssi2_line(t0_s + i as f64 * 0.01, 12.0, 90.0))
        .collect()
}

/// Finding 5: `candump -L can0 | rollwatchd --source log:-` (the docs' example, speed 1 by
/// default) waited an hour when the stamps jumped +1 h: OK, then FAULT to the end. Now
/// standard input is paced by arrival (speed 0 unless told otherwise): the frames that
/// come are used as they come, whatever their stamps say.
#[test]
fn survives_stamps_on_stdin_that_jump_an_hour_ahead_paced_by_arrival() {
    use std::io::Write;
    let d = rig::test_dir("stdin-jump");
    let prefix = rig::prefix("stdinjump");
    let cfg = rig::config(&d, &prefix, "", "");
    let node = common::iox::node(&prefix);
    let mut child = rig::rollwatchd(&cfg, &["--source", "log:-"])
        .stdin(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let dmn = common::iox::Daemon::new(child);
    let sub = common::iox::status_subscriber(&node);
    // 3 s in real time, a line every 10 ms; after 1 s the stamps jump +1 h.
    let start = std::time::Instant::now();
    let t0 = rig::now_s();
    let mut late = vec![];
    for i in 0..300 {
        let t = t0 + i as f64 * 0.01 + if i >= 100 { 3600.0 } else { 0.0 };
        stdin
            .write_all(common::ssi2_line(t, 12.0, 90.0).as_bytes())
            .unwrap();
        stdin.flush().unwrap();
        let due = start + std::time::Duration::from_millis(10 * (i + 1));
        std::thread::sleep(due.saturating_duration_since(std::time::Instant::now()));
        while let Some(s) = sub.receive().unwrap() {
            if i >= 150 {
                late.push(s.0.level);
            }
        }
    }
    drop(stdin);
    let out = dmn.stop();
    drop((sub, node));
    common::iox::remove_shm(&prefix);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        late.len() > 50,
        "{} statuses after the jump: {err}",
        late.len()
    );
    let faults = late.iter().filter(|l| **l == 4).count();
    assert_eq!(faults, 0, "{faults} of {} FAULT after the jump", late.len());
}

/// Finding 5, a file: a paced log (`--speed 1`) whose stamps jump an hour ahead, or with
/// one line stamped in 2100, is re-anchored at the jump (said, with its line) instead of
/// waiting for it; a jump back is re-anchored too (not a flood).
#[test]
fn survives_a_paced_log_with_a_jump_in_its_stamps_re_anchored_not_waited_for() {
    let d = rig::test_dir("file-jump");
    let prefix = rig::prefix("filejump");
    let cfg = rig::config(&d, &prefix, "", "");
    let t0 = 1_700_000_000.0;
    let log = format!(
        "{}{}{}{}",
        ssi2_lines(t0, 100),
        ssi2_lines(t0 + 3601.0, 100),
        common::ssi2_line(4_102_444_800.0, 12.0, 90.0),
        ssi2_lines(t0 + 3602.0, 100),
    ) + &ssi2_lines(t0 + 10.0, 100);
    let path = d.join("jump.log");
    std::fs::write(&path, log).unwrap();
    let started = std::time::Instant::now();
    let child = rig::rollwatchd(
        &cfg,
        &[
            "--source",
            &format!("log:{}", path.display()),
            "--speed",
            "1",
            "--exit-at-end",
        ],
    )
    .spawn()
    .unwrap();
    let out = rig::wait_at_most(child, std::time::Duration::from_secs(20));
    let took = started.elapsed();
    common::iox::remove_shm(&prefix);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    // 4 s of frames (and a start-up): not an hour.
    assert!(
        took < std::time::Duration::from_secs(15),
        "took {took:?}: {err}"
    );
    assert!(err.contains("pacing from there"), "{err}");
    assert!(
        err.contains("line 101") && err.contains("line 201"),
        "{err}"
    );
}

/// Finding 8: every bad line of a log was warned about on its own (551 warnings for 551
/// lines). Now the first few are, then a count at most every few seconds and at the end;
/// the counter has them all.
#[test]
fn survives_a_log_full_of_bad_lines_warned_with_a_count() {
    let d = rig::test_dir("bad-lines");
    let prefix = rig::prefix("badlines");
    let cfg = rig::config(&d, &prefix, "", "");
    let mut log = String::new();
    for k in 0..551 {
        log += &common::ssi2_line(1_700_000_000.0 + k as f64 * 0.01, 12.0, 90.0);
        log += "(1700000000.0) can0 not-a-frame\n";
    }
    let path = d.join("bad.log");
    std::fs::write(&path, log).unwrap();
    let out = rig::rollwatchd_through_log(&cfg, &path, &[])
        .output()
        .unwrap();
    common::iox::remove_shm(&prefix);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let warnings = err.lines().filter(|l| l.contains("skipped")).count();
    assert!(warnings <= 8, "{warnings} warnings:\n{err}");
    assert!(err.contains("551 bad lines"), "{err}");
}

/// rollwatchd over `log` (speed 0, to the end) recording to `record`; its output.
fn record_run(
    cfg: &std::path::Path,
    log: &std::path::Path,
    record: &std::path::Path,
) -> std::process::Output {
    let child = rig::rollwatchd_through_log(cfg, log, &["--record", &record.display().to_string()])
        .spawn()
        .unwrap();
    rig::wait_at_most(child, std::time::Duration::from_secs(30))
}

/// Finding 4: `--record` followed a symlink planted at its path (a root daemon overwrote
/// the link's target) and truncated an existing recording at a restart (1141 lines cut to
/// 268). Now a symlink is refused, naming it, its target untouched; a second run appends.
#[test]
fn survives_a_symlink_at_the_record_path_and_a_restart_that_keeps_the_recording() {
    let d = rig::test_dir("record-link");
    let prefix = rig::prefix("reclink");
    let cfg = rig::config(&d, &prefix, "", "");
    let log = d.join("drive.log");
    std::fs::write(&log, ssi2_lines(1_700_000_000.0, 300)).unwrap();
    // The planted link: its target is something the daemon's user may write.
    let target = d.join("precious");
    std::fs::write(&target, "do not touch\n").unwrap();
    let link = d.join("rec-link.log");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let out = record_run(&cfg, &log, &link);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a symlink was followed: {err}");
    assert!(
        err.contains("symbolic link") && err.contains("rec-link.log"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "do not touch\n");
    // Two runs on one path: the second appends, nothing of the first is cut.
    let rec = d.join("rec.log");
    for run in 1..=2 {
        let out = record_run(&cfg, &log, &rec);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let lines = std::fs::read_to_string(&rec).unwrap().lines().count();
        assert_eq!(lines, 300 * run, "after run {run}");
    }
    common::iox::remove_shm(&prefix);
}

/// Finding 4, a full disk: the recording ended in half a line while the count said
/// "8000 of 8000 frames could not be written" although 1310 were. Now the file holds
/// whole lines only, and the frames said lost are exactly those not in it.
#[test]
fn survives_a_full_disk_under_the_recording_whole_lines_and_a_true_count() {
    let d = rig::test_dir("record-full");
    let prefix = rig::prefix("recfull");
    let cfg = rig::config(&d, &prefix, "", "");
    let log = d.join("drive.log");
    let total = 8000;
    std::fs::write(&log, ssi2_lines(1_700_000_000.0, total)).unwrap();
    let mnt = d.join("small");
    std::fs::create_dir_all(&mnt).unwrap();
    let rec = mnt.join("rec.log");
    // The recording is copied out of the namespace before its tmpfs goes away.
    let script = format!(
        "mount -t tmpfs -o size=64k tmpfs '{m}' || exit 99; '{bin}' --config '{cfg}' \
         --source 'log:{log}' --speed 0 --exit-at-end --record '{rec}'; rc=$?; \
         cp '{rec}' '{d}/copied.log'; exit $rc",
        m = mnt.display(),
        bin = env!("CARGO_BIN_EXE_rollwatchd"),
        cfg = cfg.display(),
        log = log.display(),
        rec = rec.display(),
        d = d.display()
    );
    let out = rig::in_mount_namespace(&script, std::time::Duration::from_secs(60));
    common::iox::remove_shm(&prefix);
    let Some(out) = out else { return };
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(74), "{err}");
    let copied = std::fs::read_to_string(d.join("copied.log")).unwrap();
    assert!(copied.ends_with('\n'), "a half line at the end");
    let written = copied.lines().count();
    assert!(written > 100 && written < total, "{written} lines");
    for l in copied.lines() {
        assert!(
            matches!(
                rollwatch_io::can::candump::parse_line(l),
                Ok(rollwatch_io::can::candump::Record::Frame(_))
            ),
            "not a whole line: {l:?}"
        );
    }
    let want = format!("{} of {total} frames could not be written", total - written);
    assert!(err.contains(&want), "want {want:?}: {err}");
}

/// The default configuration (with its sprayer) and `n` more rigid implements `imp1` …
/// `impN` (light, behind the rear axle), the last one active.
fn many_implements(d: &std::path::Path, prefix: &str, n: usize) -> std::path::PathBuf {
    let mut extra = String::new();
    for k in 1..=n {
        extra += &format!(
            "[[implement]]\nname = \"imp{k}\"\nmass_kg = 50.0\ncg_x_from_rear_axle_m = -0.5\ncg_y_m = 0.0\ncg_height_m = 0.5\n"
        );
    }
    let cfg = rig::Config::new(d, prefix)
        .active_implement(&format!("imp{n}"))
        .write();
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&cfg, format!("{text}\n{extra}")).unwrap();
    cfg
}

/// Finding 7: 301 implements started (302 envelopes, 5 s), implement 259 was published as
/// 3 (a u8) and `rollwatch status` said "?". Now at most 32, refused with the limit;
/// within it every implement is listed and the active one named.
#[test]
fn survives_too_many_implements_refused_and_every_one_within_the_limit_named() {
    let d = rig::test_dir("many-imps");
    let prefix = rig::prefix("manyimps");
    let cfg = many_implements(&d, &prefix, 300);
    for bin in [
        Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
            .arg("--config")
            .arg(&cfg)
            .output(),
        rig::rollwatch(&cfg, &["check-config"]).output(),
    ] {
        let o = bin.unwrap();
        let t = text(&o);
        assert_eq!(o.status.code(), Some(78), "{t}");
        assert!(t.contains("301 implements: at most 32"), "{t}");
    }
    // 20: the daemon runs on the last; `rollwatch status` and `implement list` name it.
    let d = rig::test_dir("twenty-imps");
    let cfg = many_implements(&d, &prefix, 20);
    let log = rig::steady_log(&d, "steady.log", 10.0, 90.0, 30.0);
    let dmn = common::iox::Daemon::new(
        rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log.display())])
            .spawn()
            .unwrap(),
    );
    let node = common::iox::node(&prefix);
    let sub = common::iox::status_subscriber(&node);
    let s = loop {
        if let Some(s) = sub.receive().unwrap() {
            break s.0;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    assert_eq!(s.implement, 21);
    assert_eq!(
        s.implement_id,
        rollwatch_core::status::implement_id(Some("imp20"))
    );
    let st = text(&rig::rollwatch(&cfg, &["status"]).output().unwrap());
    assert!(st.contains("active implement: imp20"), "{st}");
    let list = text(
        &rig::rollwatch(&cfg, &["implement", "list"])
            .output()
            .unwrap(),
    );
    for k in 1..=20 {
        assert!(
            list.contains(&format!("imp{k}\n")) || list.contains(&format!("imp{k} ")),
            "{list}"
        );
    }
    drop((sub, node));
    assert!(dmn.stop().status.success());
    common::iox::remove_shm(&prefix);
}

/// A configuration whose iceoryx2 root path is `root`.
fn config_with_root(
    d: &std::path::Path,
    prefix: &str,
    root: &std::path::Path,
) -> std::path::PathBuf {
    rig::config(
        d,
        prefix,
        "",
        &format!("iceoryx2_root_path = \"{}/\"", root.display()),
    )
}

/// A directory any user may write in, as /tmp is (sticky, 1777).
fn shared_tmp(d: &std::path::Path) -> std::path::PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let t = d.join("shared-tmp");
    std::fs::create_dir_all(&t).unwrap();
    std::fs::set_permissions(&t, std::fs::Permissions::from_mode(0o1777)).unwrap();
    t
}

/// Finding 1: another user made iceoryx2's root path (its `services` and `nodes`, mode
/// 0777) in the shared /tmp before rollwatch: the daemon started there without a word,
/// and that user could delete its files (clients then waited forever, a second daemon
/// started "ready" beside the first). Now the daemon refuses to start unless every
/// directory of the root path is its own and closed to other users, naming the one that
/// is not; a symbolic link there is refused too.
#[test]
fn survives_an_iceoryx2_root_path_made_by_another_user_refused_and_named() {
    let Some(attacker) = rig::TestUser::new("iox") else {
        return;
    };
    let d = rig::test_dir("iox-squat");
    let tmp = shared_tmp(&d);
    let prefix = rig::prefix("ioxsq");
    let root = tmp.join("iceoryx2");
    let o = attacker.sh(&format!(
        "mkdir -p '{r}/services' '{r}/nodes' && chmod 0777 '{r}' '{r}/services' '{r}/nodes'",
        r = root.display()
    ));
    assert!(o.status.success(), "{}", text(&o));
    let cfg = config_with_root(&d, &prefix, &root);
    let log = rig::steady_log(&d, "steady.log", 10.0, 90.0, 2.0);
    let run = |cfg: &std::path::Path| {
        let child = rig::rollwatchd_through_log(cfg, &log, &[]).spawn().unwrap();
        rig::wait_at_most(child, std::time::Duration::from_secs(20))
    };
    let o = run(&cfg);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(71), "{t}");
    assert!(t.contains(&root.display().to_string()), "{t}");
    assert!(t.contains(&format!("uid {}", attacker.uid)), "{t}");
    // A symbolic link planted at the root path, to a directory of the attacker's.
    let link = tmp.join("iox-link");
    let o = attacker.sh(&format!(
        "mkdir -p '{t}/theirs' && ln -s '{t}/theirs' '{l}'",
        t = tmp.display(),
        l = link.display()
    ));
    assert!(o.status.success(), "{}", text(&o));
    let o = run(&config_with_root(&d, &prefix, &link));
    let t = text(&o);
    assert_eq!(o.status.code(), Some(71), "{t}");
    assert!(t.contains("symbolic link"), "{t}");
    // The daemon's own root path, made by itself: it starts, and the other user can
    // neither look into it nor delete what is in it.
    let own = tmp.join("ours");
    let o = run(&config_with_root(&d, &prefix, &own));
    assert!(o.status.success(), "{}", text(&o));
    let o = attacker.sh(&format!(
        "ls '{}/services' || rm -rf '{}'/*",
        own.display(),
        own.display()
    ));
    assert!(
        std::fs::metadata(own.join("services")).is_ok(),
        "{}",
        text(&o)
    );
    common::iox::remove_shm(&prefix);
}

/// Finding 1, a full file system: filling the shared /tmp (any user can) made the daemon
/// exit 71 saying iceoryx2's management file "may be damaged or planted". It says the
/// file system is full, and which.
#[test]
fn survives_a_full_root_path_file_system_named_as_full() {
    if !rig::is_root() {
        return;
    }
    let d = rig::test_dir("iox-full");
    let prefix = rig::prefix("ioxfull");
    let small = d.join("small");
    std::fs::create_dir_all(&small).unwrap();
    let root = small.join("iox");
    let cfg = config_with_root(&d, &prefix, &root);
    let log = rig::steady_log(&d, "steady.log", 10.0, 90.0, 2.0);
    let script = format!(
        "mount -t tmpfs -o size=64k tmpfs '{s}' || exit 99; head -c 1000000 /dev/zero > \
         '{s}/filler' 2>/dev/null; exec '{bin}' --config '{cfg}' --source 'log:{log}' \
         --speed 0 --exit-at-end",
        s = small.display(),
        bin = env!("CARGO_BIN_EXE_rollwatchd"),
        cfg = cfg.display(),
        log = log.display()
    );
    let o = rig::in_mount_namespace(&script, std::time::Duration::from_secs(20));
    common::iox::remove_shm(&prefix);
    let Some(o) = o else { return };
    let t = text(&o);
    assert_eq!(o.status.code(), Some(71), "{t}");
    assert!(t.contains("no space left"), "{t}");
    assert!(!t.contains("damaged or planted"), "{t}");
}

/// A process of the daemon's own user (here: Python with the official bindings) that
/// makes `rollwatch/status` first, with rollwatchd's settings, and publishes OK on it.
fn squatter(prefix: &str) -> std::process::Child {
    let script = format!(
        r#"
import sys, time, os, ctypes
sys.path.insert(0, "{root}/include/python")
import iceoryx2 as iox2
from rollwatch_status import StabilityStatus, rollwatch_config, STATUS_VERSION
node = iox2.NodeBuilder.new().config(rollwatch_config("{prefix}")).create(iox2.ServiceType.Ipc)
service = (node.service_builder(iox2.ServiceName.new("rollwatch/status"))
    .publish_subscribe(StabilityStatus).history_size(1).subscriber_max_buffer_size(16)
    .max_subscribers(16).max_publishers(1).enable_safe_overflow(True).create())
publisher = service.publisher_builder().create()
event = node.service_builder(iox2.ServiceName.new("rollwatch/status")).event().create()
notifier = event.notifier_builder().create()
print("ready", flush=True)
for i in range(3000):
    s = publisher.loan_uninit()
    v = StabilityStatus()
    v.version = STATUS_VERSION
    v.level = 0
    v.model = ord("B")
    v.margin1_deg = 25.0
    v.beta_deg = 2.0
    v.sequence = i + 1
    v.publish_mono_ns = time.monotonic_ns()
    v.daemon_pid = os.getpid()
    s = s.write_payload(v)
    s.send()
    notifier.notify()
    time.sleep(0.01)
"#,
        root = env!("CARGO_MANIFEST_DIR"),
    );
    let mut c = Command::new("python3")
        .args(["-c", &script])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(c.stdout.as_mut().unwrap()),
        &mut line,
    )
    .unwrap();
    assert_eq!(line.trim(), "ready", "the squatter did not start");
    c
}

/// Finding 2: a process of the daemon's user that made the status service first was
/// believed — the clients showed its OK, and the daemon exited 73 "another rollwatchd is
/// already running: pid N (python)", which the unit does not retry. Now the clients show
/// FAULT naming it, the daemon exits 75 (retried) saying it is not rollwatchd, and once
/// it is gone the daemon takes over.
#[test]
fn survives_a_squatter_on_the_status_service_not_believed_and_waited_out() {
    if Command::new("python3")
        .args(["-c", "import iceoryx2"])
        .output()
        .map_or(true, |o| !o.status.success())
    {
        assert!(
            std::env::var("CI").is_err(),
            "python3 with iceoryx2 is needed in CI"
        );
        eprintln!("SKIPPED: python3 -m pip install iceoryx2==0.10.0");
        return;
    }
    let d = rig::test_dir("squat");
    let prefix = rig::prefix("squat");
    let cfg = rig::config(&d, &prefix, "", "");
    let mut sq = squatter(&prefix);
    let w = rig::rollwatch(&cfg, &["watch", "--once", "--wait", "5"])
        .output()
        .unwrap();
    let wt = text(&w);
    assert_ne!(
        w.status.code(),
        Some(0),
        "the squatter's OK was believed: {wt}"
    );
    assert!(
        wt.contains("not rollwatchd") && wt.contains("python"),
        "{wt}"
    );
    assert!(!wt.starts_with("OK"), "{wt}");
    let log = rig::steady_log(&d, "steady.log", 10.0, 90.0, 30.0);
    let start = || {
        rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log.display())])
            .spawn()
            .unwrap()
    };
    let o = rig::wait_at_most(start(), std::time::Duration::from_secs(20));
    let t = text(&o);
    assert_eq!(o.status.code(), Some(75), "{t}");
    assert!(t.contains("not rollwatchd") && t.contains("python"), "{t}");
    assert!(!t.contains("another rollwatchd is already running"), "{t}");
    let _ = sq.kill();
    let _ = sq.wait();
    // Gone: the daemon starts and is believed.
    let dmn = common::iox::Daemon::new(start());
    let w = rig::rollwatch(&cfg, &["watch", "--once", "--wait", "10"])
        .output()
        .unwrap();
    let wt = text(&w);
    assert_eq!(w.status.code(), Some(0), "{wt}");
    assert!(wt.starts_with("OK"), "{wt}");
    assert!(dmn.stop().status.success());
    common::iox::remove_shm(&prefix);
}

/// The statuses of `log` (candump text) through the default configuration's core.
fn replay_text(log: &str) -> (Vec<rollwatch_core::status::StabilityStatus>, u64) {
    let cfg = common::paper_config();
    let mut p = rollwatch_io::replay::pipeline_for(&cfg, None).unwrap();
    let mut out = vec![];
    for l in log.lines() {
        if let Ok(rollwatch_io::can::candump::Record::Frame(f)) =
            rollwatch_io::can::candump::parse_line(l)
        {
            if let Some(o) = p.handle_frame(&f.frame) {
                out.push(o.status);
            }
        }
    }
    (out, p.sensor_conflicts())
}

/// Finding 3, a second sender on the bus (a node that is not on this host, so not
/// dropped as local): during a 27° drive another sender at the inclinometer's and the
/// IMU's address sends level ground, frame for frame. Its frames were used (the daemon
/// saw level ground half the time); now the sensors are in conflict within a fraction of
/// a second: their frames unused, the statuses FAULT and flagged, never OK.
#[test]
fn survives_a_second_sender_at_the_sensors_address_flagged_and_not_believed() {
    use rollwatch_core::can::encode;
    let line = |f: rollwatch_core::can::frame::Frame| {
        let data: String = f.payload().iter().map(|b| format!("{b:02X}")).collect();
        format!("({:.6}) can0 {:08X}#{data}\n", f.t_ns as f64 * 1e-9, f.id)
    };
    // One sensor set on a 27° side slope (left uphill), and its level-ground twin.
    let frames_at = |beta: f64, t_ns: i64| {
        let u = common::up(beta, 90.0);
        let (pitch, roll) = common::euler_pitch_roll(u);
        let g = common::g();
        [
            encode::ssi2(0xE2, pitch, roll, 0, t_ns),
            encode::accs(0xE2, u[0] * g, u[1] * g, u[2] * g, t_ns),
            encode::ari(0xE2, 0.0, 0.0, 0.0, t_ns),
        ]
    };
    let mut log = String::new();
    for k in 0..600i64 {
        let t = 1_700_000_000_000_000_000 + k * 10_000_000;
        for f in frames_at(27.0, t) {
            log += &line(f);
        }
        if k >= 300 {
            // The second sender, 3 ms after each genuine frame.
            for f in frames_at(0.0, t + 3_000_000) {
                log += &line(f);
            }
        }
    }
    let (statuses, conflicts) = replay_text(&log);
    assert!(conflicts >= 1, "no conflict seen");
    let flag = rollwatch_core::status::daemon_flags::SENSOR_CONFLICT;
    // The first 3 s: one sender, the slope believed (WARNING or worse at 27°).
    assert!(statuses[..250].iter().all(|s| s.flags & flag == 0));
    // From the second sender's start: within 0.2 s flagged, and from then never OK, and
    // never a slope below the truth's 27° taken from its level ground.
    let since: Vec<_> = statuses
        .iter()
        .skip_while(|s| s.frame_t_ns < 1_700_000_003_000_000_000)
        .collect();
    let first = since
        .iter()
        .position(|s| s.flags & flag != 0)
        .expect("flagged");
    let t_flag = since[first].frame_t_ns - 1_700_000_003_000_000_000;
    assert!(
        t_flag < 200_000_000,
        "flagged after {} ms",
        t_flag / 1_000_000
    );
    for s in &since[first..] {
        assert_ne!(s.level, 0, "OK while two senders speak: {s:?}");
        assert!(
            (s.beta_deg.is_nan() || s.beta_deg >= 20.0),
            "the second sender's level ground believed: {s:?}"
        );
    }
    println!(
        "second sender: flagged {} ms after it began, {} statuses after, {} conflicts",
        t_flag / 1_000_000,
        since.len() - first,
        conflicts
    );
}

/// No genuine drive puts a sensor in conflict: every recorded scenario, and the real
/// recordings of shared/real-logs, with none.
#[test]
fn no_recorded_or_real_drive_puts_a_sensor_in_conflict() {
    let mut logs: Vec<std::path::PathBuf> = std::fs::read_dir("replay")
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "log"))
        .collect();
    logs.extend(
        std::fs::read_dir("../shared/real-logs")
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.to_string_lossy().ends_with(".log")),
    );
    assert!(logs.len() >= 8, "{logs:?}");
    for log in logs {
        let text = std::fs::read_to_string(&log).unwrap();
        let (_, conflicts) = replay_text(&text);
        assert_eq!(conflicts, 0, "{}", log.display());
    }
}
