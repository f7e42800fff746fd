//! A new user's first hour, as they live it: the binaries installed and run from an empty
//! folder, a looping demo, pipes and `-`, decoding what `candump` prints, replay
//! summaries that say what happened, the same exit status for the same situation.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::iox::{Daemon, node, remove_shm, status_subscriber};
use common::rig;

/// The three binaries copied into `dir/bin`, as `cargo install` leaves them.
fn installed(dir: &Path) -> PathBuf {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    for (name, exe) in [
        ("rollwatch", env!("CARGO_BIN_EXE_rollwatch")),
        ("rollwatchd", env!("CARGO_BIN_EXE_rollwatchd")),
        ("rollwatch-display", env!("CARGO_BIN_EXE_rollwatch-display")),
    ] {
        std::fs::copy(exe, bin.join(name)).unwrap();
    }
    bin
}

/// `bin/NAME ARGS` run in `cwd` with no ROLLWATCH_CONFIG.
fn run_in(cwd: &Path, bin: &Path, name: &str, args: &[&str]) -> std::process::Output {
    Command::new(bin.join(name))
        .args(args)
        .current_dir(cwd)
        .env_remove("ROLLWATCH_CONFIG")
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

use crate::common::rig::output_text as text;

/// Installed and run from an empty folder: every command that needs only a vehicle uses
/// the built-in paper tractor (and says so), the demo runs its built-in scenarios, and
/// the daemon refuses to run without a configuration of its own.
#[test]
fn installed_binaries_work_from_an_empty_folder() {
    let d = rig::test_dir("installed");
    let bin = installed(&d);
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let system = Path::new(rollwatch_io::config_source::SYSTEM_CONFIG).exists();

    let o = run_in(&empty, &bin, "rollwatch", &["check-config"]);
    assert!(o.status.success(), "{}", text(&o));
    if system {
        eprintln!(
            "note: {} exists here; it is the one used",
            rollwatch_io::config_source::SYSTEM_CONFIG
        );
    } else {
        assert!(
            text(&o).contains("using the built-in paper tractor"),
            "{}",
            text(&o)
        );
    }
    let mine = d.join("mine.toml");
    std::fs::write(&mine, rollwatch_io::config_source::BUILT_IN).unwrap();
    let o = Command::new(bin.join("rollwatch"))
        .arg("check-config")
        .current_dir(&empty)
        .env("ROLLWATCH_CONFIG", &mine)
        .output()
        .unwrap();
    assert!(
        text(&o).contains(&format!("using {} ($ROLLWATCH_CONFIG)", mine.display())),
        "{}",
        text(&o)
    );

    let o = run_in(&empty, &bin, "rollwatch", &["envelope"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("min β1"), "{}", text(&o));

    let o = run_in(
        &empty,
        &bin,
        "rollwatch",
        &["simulate", "contour-15", "--out", "-"],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        o.stdout,
        std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/replay/contour-15.log"
        ))
        .unwrap(),
        "the built-in scenario makes the committed log"
    );

    let o = run_in(
        &empty,
        &bin,
        "rollwatch",
        &["demo", "contour-15", "--seconds", "3", "--json"],
    );
    assert!(o.status.success(), "{}", text(&o));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // On a change of level and otherwise four a second.
    assert!(
        (6..=20).contains(&lines.len()),
        "{} status lines",
        lines.len()
    );
    assert!(lines.iter().any(|v| v["level"] == "OK"), "{}", text(&o));
    assert_eq!(
        std::fs::read_dir(&empty).unwrap().count(),
        0,
        "nothing left in the folder"
    );

    if !system {
        let o = run_in(&empty, &bin, "rollwatchd", &["--source", "log:-"]);
        assert_eq!(o.status.code(), Some(78), "{}", text(&o));
        assert!(text(&o).contains("no configuration"), "{}", text(&o));
    }
}

/// `--loop` on contour-15 (15° side slope, OK throughout): the jump from the log's end
/// (2 m/s) to its start (standing) was read as a hard brake — β_eff 28.6°, CAUTION for 40 s
/// beside a 12.3° margin. Now the estimator and the monitor restart with the log.
#[test]
fn a_looping_log_restarts_cleanly_without_an_invented_brake() {
    let d = rig::test_dir("loop");
    let prefix = rig::prefix("l");
    let cfg = rig::config(&d, &prefix, "", "");
    let log = format!("log:{}/replay/contour-15.log", env!("CARGO_MANIFEST_DIR"));
    // Ten times real time: 60 s of scenario, two and a half loops.
    let daemon = Daemon::new(
        rig::rollwatchd(&cfg, &["--source", &log, "--loop", "--speed", "10"])
            .spawn()
            .unwrap(),
    );
    let node = node(&prefix);
    let sub = status_subscriber(&node);
    let end = std::time::Instant::now() + Duration::from_secs(6);
    let mut got = vec![];
    while std::time::Instant::now() < end {
        while let Some(s) = sub.receive().unwrap() {
            got.push(*s);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let out = daemon.stop();
    let err = String::from_utf8_lossy(&out.stderr);
    let live: Vec<_> = got.iter().filter(|s| s.level < 4).collect();
    let max_beta_eff = live.iter().map(|s| s.beta_eff_deg).fold(0.0, f64::max);
    let raised = live.iter().filter(|s| s.level > 0).count();
    println!(
        "{} statuses ({} live), max β_eff {max_beta_eff:.2}°, {raised} above OK",
        got.len(),
        live.len()
    );
    assert!(live.len() > 5000, "{} statuses", live.len());
    // One pass offline: all OK, β_eff at most 16.14°.
    assert!(max_beta_eff < 16.7, "β_eff {max_beta_eff}° at a wrap");
    assert_eq!(
        raised, 0,
        "a level above OK on a drive that is OK throughout"
    );
    drop(sub);
    drop(node);
    remove_shm(&prefix);
    assert!(err.is_empty() || !err.contains("ERROR"), "{err}");
}

fn rollwatch(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("ROLLWATCH_CONFIG")
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

/// The summary of an offline replay says what happened: the scenario's implement (the
/// sprayer, from the scenario file beside the log) and its levels; a log on which the
/// monitor was blind throughout says so instead of "highest level OK".
#[test]
fn offline_replay_summaries_say_what_happened() {
    let o = rollwatch(&[
        "replay",
        "replay/turn-uphill-22-sprayer.log",
        "--offline",
        "--out",
        "/dev/null",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("implement sprayer (from replay/turn-uphill-22-sprayer.toml)"),
        "{err}"
    );
    assert!(err.contains("highest level DANGER"), "{err}");
    let o = rollwatch(&[
        "replay",
        "replay/turn-uphill-22-sprayer.log",
        "--offline",
        "--out",
        "/dev/null",
        "--implement",
        "none",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("implement none (--implement)"));
    let jd = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/real-logs/john-deere-idle-10s.candump.log"
    );
    if Path::new(jd).exists() {
        let o = rollwatch(&["replay", jd, "--offline", "--out", "/dev/null"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("every status FAULT (403)"), "{err}");
        assert!(!err.contains("highest level OK"), "{err}");
    }
}

/// `-` is standard output wherever a file is written, a name without an extension takes
/// --format, and a reader that closes the pipe early ends the output quietly.
#[test]
fn dash_is_standard_output_and_a_closed_pipe_ends_quietly() {
    let o = rollwatch(&["envelope", "--cbor", "-"]);
    assert!(o.status.success());
    rollwatch_core::envelope::Envelope::from_cbor(&o.stdout).expect("the blob on stdout");
    let o = rollwatch(&[
        "replay",
        "replay/contour-15.log",
        "--offline",
        "--out",
        "-",
        "--format",
        "jsonl",
    ]);
    assert!(o.status.success());
    let first = String::from_utf8_lossy(&o.stdout)
        .lines()
        .next()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).is_ok());
    assert_eq!(first, Some(true));
    let o = rollwatch(&[
        "replay",
        "replay/contour-15.log",
        "--offline",
        "--out",
        "/dev/null",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    for args in [
        &["replay", "replay/contour-15.log", "--offline"][..],
        &["simulate", "contour-15", "--out", "-"][..],
        &["decode", "replay/contour-15.log"][..],
    ] {
        let mut c = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut two = [0u8; 64];
        std::io::Read::read_exact(c.stdout.as_mut().unwrap(), &mut two).unwrap();
        drop(c.stdout.take());
        let o = c.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{args:?}: {:?} {err}", o.status);
        assert!(!err.contains("error"), "{args:?}: {err}");
    }
}

/// `rollwatch watch` prints on a change of level and otherwise four lines a second
/// (`--all`: every sample, ~100 a second here); `rollwatch status` names the configured
/// sensors and flags one that sent nothing.
#[test]
fn watch_is_readable_and_status_names_the_sensors() {
    let d = rig::test_dir("watchrate");
    let prefix = rig::prefix("r");
    let cfg = rig::config(&d, &prefix, "", "");
    let log = rig::steady_log(&d, "steady.log", 12.0, 90.0, 30.0);
    let daemon = Daemon::new(
        rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log.display())])
            .spawn()
            .unwrap(),
    );
    let node = node(&prefix);
    let _sub = status_subscriber(&node);
    let count = |extra: &[&str]| {
        let mut c = rig::rollwatch(&cfg, &["watch", "--wait", "10"]);
        c.args(extra).stdout(Stdio::piped()).stderr(Stdio::null());
        let mut child = c.spawn().unwrap();
        std::thread::sleep(Duration::from_secs(2));
        let _ = child.kill();
        let out = child.wait_with_output().unwrap();
        String::from_utf8_lossy(&out.stdout).lines().count()
    };
    let quiet = count(&[]);
    let all = count(&["--all"]);
    println!("2 s of watch: {quiet} lines, --all {all}");
    assert!((2..=12).contains(&quiet), "{quiet} lines in 2 s");
    assert!(all > 100, "{all} lines with --all");
    let o = rig::rollwatch(&cfg, &["status"]).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("inclinometer") && out.contains("inclination"),
        "{out}"
    );
    assert!(
        out.lines()
            .any(|l| l.contains("imu-rate") && l.contains("NO FRAMES")),
        "{out}"
    );
    assert!(daemon.stop().status.success());
    remove_shm(&prefix);
}

/// `rollwatch calibrate level --can IFACE` checks the interface before it asks the
/// operator to do anything.
#[test]
fn calibrate_checks_the_interface_before_asking_anything() {
    let o = rollwatch(&["calibrate", "level", "--can", "nosuchcan0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("nosuchcan0: no such CAN interface"), "{err}");
    assert!(!err.contains("press Enter"), "{err}");
}

/// Every option and argument of every command has a one-line description in `-h`.
#[test]
fn every_option_of_every_command_has_a_description() {
    let help = |bin: &str, args: &[&str]| {
        let o = Command::new(bin).args(args).arg("-h").output().unwrap();
        assert!(o.status.success(), "{bin} {args:?} -h");
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let top = help(env!("CARGO_BIN_EXE_rollwatch"), &[]);
    let subcommands: Vec<String> = top
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| !l.is_empty())
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|c| c != "help")
        .collect();
    assert!(subcommands.len() >= 11, "{subcommands:?}");
    let mut pages = vec![
        (env!("CARGO_BIN_EXE_rollwatchd"), vec![]),
        (env!("CARGO_BIN_EXE_rollwatch-display"), vec![]),
        (env!("CARGO_BIN_EXE_rollwatch-fleet"), vec![]),
        (env!("CARGO_BIN_EXE_rollwatch"), vec!["implement", "list"]),
        (env!("CARGO_BIN_EXE_rollwatch"), vec!["implement", "set"]),
    ];
    for c in &subcommands {
        pages.push((env!("CARGO_BIN_EXE_rollwatch"), vec![c.as_str()]));
    }
    let mut checked = 0;
    for (bin, args) in pages {
        let page = help(bin, &args);
        let mut section = false;
        for l in page.lines() {
            if l.starts_with("Options:") || l.starts_with("Arguments:") {
                section = true;
                continue;
            }
            if l.trim().is_empty() || !l.starts_with(' ') {
                section = false;
                continue;
            }
            if !section {
                continue;
            }
            // "  -x, --flag <VALUE>   what it does": the flag, then two spaces and words.
            let body = l.trim_start();
            let described = body
                .split_once("  ")
                .is_some_and(|(_, rest)| !rest.trim().is_empty());
            assert!(described, "{bin} {args:?}: no description: {l:?}");
            checked += 1;
        }
    }
    assert!(checked > 60, "{checked} options checked");
}

/// The same situation gets the same exit status everywhere (a missing input is 66), and
/// messages name files and things, not internal types.
#[test]
fn the_same_situation_gets_the_same_exit_status_and_plain_words() {
    let missing = "/nonexistent/input.log";
    for args in [
        vec!["replay", missing, "--offline"],
        vec!["replay", missing, "--onto", "vcan0"],
        vec!["decode", missing],
        vec![
            "simulate",
            "/nonexistent/scenario.toml",
            "--out",
            "/dev/null",
        ],
        vec!["demo", "/nonexistent/scenario.toml"],
        vec!["calibrate", "level", "--log", missing, "--window", "1:2"],
    ] {
        let o = rollwatch(&args);
        assert_eq!(o.status.code(), Some(66), "{args:?}: {}", text(&o));
        assert!(text(&o).contains("/nonexistent/"), "{args:?}: {}", text(&o));
    }
    let d = rig::test_dir("exits");
    let cfg = rig::config(&d, &rig::prefix("x"), "", "");
    let o = rig::rollwatchd(&cfg, &["--source", &format!("log:{missing}")])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(66), "{}", text(&o));
    let o = rollwatch(&["envelope", "--plot", "/nonexistent/dir/e.svg"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o)
            .contains("/nonexistent/dir/e.svg: cannot write the chart: no folder /nonexistent/dir"),
        "{}",
        text(&o)
    );
    // No daemon: said in words.
    let o = rig::rollwatch(&cfg, &["status"]).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("no rollwatchd answers"), "{}", text(&o));
    assert!(!text(&o).contains("DoesNotExist"), "{}", text(&o));
    // The daemon's start line names its source plainly.
    let log = rig::steady_log(&d, "s.log", 5.0, 0.0, 1.0);
    let o = rig::rollwatchd_through_log(&cfg, &log, &["--log-level", "info"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!(
            "source=log:{}, as fast as it reads",
            log.display()
        )),
        "{err}"
    );
    assert!(!err.contains("Log {"), "{err}");
}

/// A scenario file that is there but does not parse is invalid input (65), not a missing
/// one (66): the status comes from the error's type, not from which command saw it.
#[test]
fn an_invalid_scenario_is_a_data_error_and_a_missing_one_no_input() {
    let d = rig::test_dir("bad-scenario");
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "bogus = 1\n").unwrap();
    let bad = bad.to_str().unwrap();
    let out = d.join("o.log");
    let out = out.to_str().unwrap();
    for args in [
        vec!["simulate", bad, "--out", out],
        vec!["demo", bad, "--seconds", "1"],
    ] {
        let o = rollwatch(&args);
        assert_eq!(o.status.code(), Some(65), "{args:?}: {}", text(&o));
        assert!(
            text(&o).contains("bad.toml") && text(&o).contains("bogus"),
            "{args:?}: {}",
            text(&o)
        );
    }
    let o = rollwatch(&["simulate", "no-such-scenario", "--out", out]);
    assert_eq!(o.status.code(), Some(66), "{}", text(&o));
    assert!(text(&o).contains("built in: contour-15"), "{}", text(&o));
}

/// An implement the configuration does not have is the same situation in every command
/// that takes one: exit 64 (as `implement set` gives it), the known ones named.
#[test]
fn an_unknown_implement_is_exit_64_everywhere_with_the_known_ones_named() {
    let log = format!("{}/replay/contour-15.log", env!("CARGO_MANIFEST_DIR"));
    let out = rig::test_dir("no-such-implement").join("t.csv");
    for args in [
        vec!["envelope", "--implement", "nope"],
        vec![
            "replay",
            &log,
            "--offline",
            "--out",
            out.to_str().unwrap(),
            "--implement",
            "nope",
        ],
    ] {
        let o = rollwatch(&args);
        assert_eq!(o.status.code(), Some(64), "{args:?}: {}", text(&o));
        assert!(
            text(&o).contains(
                "implement \"nope\" is not in the configuration (known: sprayer; or none)"
            ),
            "{args:?}: {}",
            text(&o)
        );
    }
}

/// No daemon is the same situation for every client that needs one: exit 69 (as
/// `implement set` gives it when nothing listens on the control socket), said in words.
#[test]
fn no_daemon_is_exit_69_for_every_client() {
    let d = rig::test_dir("no-daemon");
    let cfg = rig::config(&d, &rig::prefix("nodaemon"), "", "");
    for args in [
        vec!["status"],
        vec!["implement", "list"],
        vec!["watch", "--once"],
    ] {
        let o = rig::rollwatch(&cfg, &args).output().unwrap();
        assert_eq!(o.status.code(), Some(69), "{args:?}: {}", text(&o));
        assert!(text(&o).contains("no rollwatchd"), "{args:?}: {}", text(&o));
    }
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatch-display"))
        .args(["--config", cfg.to_str().unwrap(), "--once"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(69), "display --once: {}", text(&o));
    assert!(text(&o).contains("no rollwatchd"), "{}", text(&o));
}
