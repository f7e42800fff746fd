//! The second hour of a new user (issue #30): their own scenarios, logs and scripts.
//! Each test is one of the findings, reproduced first.

use std::path::Path;
use std::process::{Command, Output};

use crate::common::rig;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// `rollwatch ARGS` in `dir`, with no configuration from the environment.
fn rollwatch_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .current_dir(dir)
        .env_remove("ROLLWATCH_CONFIG")
        .args(args)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// The scenarios made for a vehicle of their own (`[scenario] config`).
const OWN_VEHICLE: [&str; 2] = ["raise-full-sprayer", "draining-tank-contour"];

#[test]
fn a_scenario_made_for_its_own_vehicle_runs_by_name_from_an_empty_folder() {
    let empty = rig::test_dir("second-hour-empty");
    for name in OWN_VEHICLE {
        // `demo NAME`: it was "no built-in scenario" (exit 66).
        let o = rollwatch_in(&empty, &["demo", name, "--seconds", "2", "--json"]);
        let err = text(&o.stderr);
        assert!(o.status.success(), "demo {name}: {err}");
        assert!(
            err.contains("judged against config/examples/mounted-sprayer-tractor.toml (built in)"),
            "{err}"
        );
        let statuses: Vec<serde_json::Value> = text(&o.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert!(statuses.len() >= 3, "demo {name}: {statuses:?}");
        // Its implement: the vehicle's mounted sprayer ("none" is 0, the inline sprayer
        // 1, the implement file's mounted-sprayer 2).
        assert_eq!(statuses.last().unwrap()["implement"], 2, "{name}");
        // `simulate NAME` from the empty folder makes the committed log, byte for byte.
        let out = empty.join(format!("{name}.log"));
        let o = rollwatch_in(&empty, &["simulate", name, "--out", out.to_str().unwrap()]);
        assert!(o.status.success(), "simulate {name}: {}", text(&o.stderr));
        let committed = std::fs::read(Path::new(ROOT).join(format!("replay/{name}.log"))).unwrap();
        assert!(
            std::fs::read(&out).unwrap() == committed,
            "simulate {name} from an empty folder is not replay/{name}.log"
        );
    }
    // `demo replay/X.toml`: it was exit 1 (the implement not in the paper tractor).
    let o = rollwatch_in(
        Path::new(ROOT),
        &[
            "demo",
            "replay/raise-full-sprayer.toml",
            "--seconds",
            "2",
            "--json",
        ],
    );
    let err = text(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("judged against replay/../config/examples/mounted-sprayer-tractor.toml"),
        "{err}"
    );
}

#[test]
fn replay_judges_a_log_by_its_scenarios_vehicle_and_names_the_configuration() {
    // A log beside its scenario: that scenario's vehicle (it was exit 64: implement
    // "mounted-sprayer" is not in the configuration).
    let o = rollwatch_in(
        Path::new(ROOT),
        &[
            "replay",
            "replay/raise-full-sprayer.log",
            "--offline",
            "--out",
            "/dev/null",
        ],
    );
    let err = text(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(
            "judged against replay/../config/examples/mounted-sprayer-tractor.toml (the vehicle of replay/raise-full-sprayer.toml)"
        ),
        "{err}"
    );
    assert!(
        err.contains("implement mounted-sprayer (from replay/raise-full-sprayer.toml)"),
        "{err}"
    );
    assert!(err.contains("highest level DANGER"), "{err}");
    // The same log alone in a folder: the built-in paper tractor, said so.
    let d = rig::test_dir("second-hour-alone");
    std::fs::copy(
        Path::new(ROOT).join("replay/contour-15.log"),
        d.join("mine.log"),
    )
    .unwrap();
    let o = rollwatch_in(
        &d,
        &["replay", "mine.log", "--offline", "--out", "/dev/null"],
    );
    let err = text(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(
            "judged against the built-in paper tractor: implement none (the configuration's)"
        ),
        "{err}"
    );
    // --config: that file, named.
    let cfg = Path::new(ROOT).join("config/examples/mounted-sprayer-tractor.toml");
    let o = rollwatch_in(
        &d,
        &[
            "replay",
            "mine.log",
            "--offline",
            "--out",
            "/dev/null",
            "--config",
            cfg.to_str().unwrap(),
        ],
    );
    let err = text(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(&format!("judged against {}:", cfg.display())),
        "{err}"
    );
}

/// config/rollwatch.toml (the paper tractor) with its `[[sensor]]` tables taken out, or
/// all but the ones of `keep_roles`.
fn without_sensors(keep_roles: &[&str]) -> String {
    let text = std::fs::read_to_string(Path::new(ROOT).join("config/rollwatch.toml")).unwrap();
    let mut doc: toml::Table = text.parse().unwrap();
    if let Some(toml::Value::Array(sensors)) = doc.get_mut("sensor") {
        sensors.retain(|s| keep_roles.contains(&s["role"].as_str().unwrap_or("")));
        if sensors.is_empty() {
            doc.remove("sensor");
        }
    }
    toml::to_string(&doc).unwrap()
}

#[test]
fn check_config_refuses_a_vehicle_no_sensor_of_which_gives_the_slope() {
    let d = rig::test_dir("second-hour-sensors");
    // It was "ok", exit 0.
    for (keep, says) in [
        (&[][..], "the configuration has no [[sensor]] at all"),
        (&["heading", "speed"][..], "its sensors are"),
    ] {
        let f = d.join(format!("no-slope-{}.toml", keep.len()));
        std::fs::write(&f, without_sensors(keep)).unwrap();
        let o = rollwatch_in(&d, &["check-config", "--config", f.to_str().unwrap()]);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(78), "{keep:?}: {err}");
        assert!(err.contains("no slope sensor"), "{err}");
        assert!(err.contains(says), "{err}");
        assert!(err.contains(f.to_str().unwrap()), "names the file: {err}");
        assert!(!text(&o.stdout).contains(": ok"), "{}", text(&o.stdout));
    }
    // An inclinometer alone, or an IMU's accelerometer alone, is enough.
    for keep in [&["inclination"][..], &["acceleration", "angular_rate"][..]] {
        let f = d.join("one-sensor.toml");
        std::fs::write(&f, without_sensors(keep)).unwrap();
        let o = rollwatch_in(&d, &["check-config", "--config", f.to_str().unwrap()]);
        assert!(o.status.success(), "{keep:?}: {}", text(&o.stderr));
    }
}

#[test]
fn an_implement_with_a_bad_hitch_is_reported_for_its_hitch_not_as_an_unknown_active_implement() {
    let d = rig::test_dir("second-hour-hitch");
    let text0 = std::fs::read_to_string(
        Path::new(ROOT).join("config/examples/mounted-sprayer-tractor.toml"),
    )
    .unwrap();
    let implement =
        std::fs::read_to_string(Path::new(ROOT).join("config/implements/mounted-sprayer.toml"))
            .unwrap();
    std::fs::create_dir_all(d.join("implements")).unwrap();
    std::fs::create_dir_all(d.join("examples")).unwrap();
    std::fs::write(
        d.join("implements/mounted-sprayer.toml"),
        implement.replace("hitch = \"rear\"", "hitch = \"three-point\""),
    )
    .unwrap();
    let f = d.join("examples/tractor.toml");
    std::fs::write(&f, text0).unwrap();
    let o = rollwatch_in(&d, &["check-config", "--config", f.to_str().unwrap()]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(78), "{err}");
    assert!(err.contains("three-point"), "the cause: {err}");
    // It was reported first as "active_implement … no [[implement]] has this name".
    assert!(!err.contains("no [[implement]] has this name"), "{err}");
}

#[test]
fn what_is_meaningless_is_refused_as_a_usage_error_before_any_work() {
    let d = rig::test_dir("second-hour-usage");
    for (args, says) in [
        // It printed "generating…" and exited 1.
        (&["envelope", "--step", "0.7"][..], "divide 360"),
        (&["envelope", "--step", "0"][..], "divide 360"),
        (&["envelope", "--step", "x"][..], "not a number"),
        (
            &["envelope", "--cbor", "-", "--format", "csv"][..],
            "nowhere to go",
        ),
        (
            &[
                "replay",
                "replay/contour-15.log",
                "--offline",
                "--speed",
                "2",
            ][..],
            "are for --onto",
        ),
        (
            &["replay", "replay/contour-15.log", "--offline", "--loop"][..],
            "are for --onto",
        ),
        (&["watch", "--stale-ms", "0"][..], "stale limit"),
    ] {
        let o = rollwatch_in(Path::new(ROOT), args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(
            !err.contains("generating"),
            "{args:?} did work first: {err}"
        );
        assert!(o.stdout.is_empty(), "{args:?}: {}", text(&o.stdout));
    }
    // A step that divides 360 still works.
    let o = rollwatch_in(&d, &["envelope", "--step", "0.5", "--format", "csv"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
}

#[test]
fn simulate_does_not_complain_of_a_fill_rate_the_scenario_never_wrote() {
    let d = rig::test_dir("second-hour-fill-hz");
    // A hitch move on the paper tractor (which has a hitch sensor and no fill sensor):
    // it was "[state] fill_hz > 0 but the configuration has no fill_level sensor".
    let sc = std::fs::read_to_string(Path::new(ROOT).join("replay/contour-15.toml")).unwrap();
    let sc = format!(
        "{sc}\n[state]\nhitch_pct = 0.0\n[[state.move]]\nwhat = \"hitch\"\nat_s = 2.0\nto_pct = 100.0\nover_s = 2.0\n"
    );
    let f = d.join("hitch-move.toml");
    std::fs::write(&f, &sc).unwrap();
    let o = rollwatch_in(&d, &["simulate", f.to_str().unwrap(), "--out", "/dev/null"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    // Written, and no such sensor: still an error, naming the key.
    std::fs::write(
        &f,
        sc.replace("hitch_pct = 0.0", "hitch_pct = 0.0\nfill_hz = 2.0"),
    )
    .unwrap();
    let o = rollwatch_in(&d, &["simulate", f.to_str().unwrap(), "--out", "/dev/null"]);
    assert!(!o.status.success());
    assert!(text(&o.stderr).contains("fill_hz"), "{}", text(&o.stderr));
}

/// `rollwatch watch ARGS --config CFG` (or `rollwatch-display`), its exit status, stdout
/// and stderr.
fn client(bin: &str, cfg: &Path, args: &[&str]) -> (Option<i32>, String, String) {
    let mut c = Command::new(bin);
    if bin.ends_with("/rollwatch") {
        c.arg("watch");
    }
    let o = c.args(args).arg("--config").arg(cfg).output().unwrap();
    (o.status.code(), text(&o.stdout), text(&o.stderr))
}

#[test]
fn watch_once_is_a_health_check_with_the_statuses_of_the_readme() {
    let watch = env!("CARGO_BIN_EXE_rollwatch");
    let display = env!("CARGO_BIN_EXE_rollwatch-display");
    let d = rig::test_dir("second-hour-once");
    let prefix = rig::prefix("shonce");
    let cfg = rig::config(&d, &prefix, "", "");
    // --fail-on is for --once.
    let (st, _, err) = client(watch, &cfg, &["--fail-on", "danger"]);
    assert_eq!(st, Some(2), "{err}");
    assert!(err.contains("--once"), "{err}");
    // No daemon at all: 69.
    let (st, _, err) = client(watch, &cfg, &["--once", "--wait", "0.5"]);
    assert_eq!(st, Some(69), "{err}");
    // A daemon on a steady 5° slope: OK, 0 — the same line from both clients.
    let log = rig::steady_log(&d, "steady.log", 5.0, 90.0, 120.0);
    let mut dmn = crate::common::iox::Daemon::new(
        rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log.display())])
            .spawn()
            .unwrap(),
    );
    let (st, out, err) = client(watch, &cfg, &["--once", "--wait", "15"]);
    assert_eq!(st, Some(0), "{out}{err}");
    assert!(out.starts_with("OK "), "{out}");
    let (st, dout, err) = client(display, &cfg, &["--once"]);
    assert_eq!(st, Some(0), "{dout}{err}");
    // It printed one JSON object before; now the line `watch --once` prints.
    assert!(dout.starts_with("OK ") && dout.contains(" β "), "{dout}");
    assert_eq!(dout.lines().count(), 1, "{dout}");
    let (st, jout, err) = client(display, &cfg, &["--once", "--json"]);
    assert_eq!(st, Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(jout.trim()).unwrap();
    assert_eq!(v["level"], "OK", "{v}");
    let (st, _, err) = client(watch, &cfg, &["--once", "--fail-on", "caution"]);
    assert_eq!(st, Some(0), "{err}");
    // `rollwatch status` says the latency its --help promises, or why there is none (it
    // left the line out for a log played with its recorded times).
    let o = rig::rollwatch(&cfg, &["status"]).output().unwrap();
    let t = text(&o.stdout);
    assert!(o.status.success(), "{t}{}", text(&o.stderr));
    assert!(
        t.contains("frame → publish latency: none measured yet") && t.contains("--stamp-now"),
        "{t}"
    );
    // The daemon dies under its clients: 69 "no rollwatchd", as with none at all (it was
    // 1, "no data from rollwatchd yet").
    let _ = dmn.child().kill();
    let _ = dmn.child().wait();
    drop(dmn);
    for (bin, args) in [
        (watch, &["--once", "--wait", "2"][..]),
        (display, &["--once"][..]),
    ] {
        let (st, out, err) = client(bin, &cfg, args);
        assert_eq!(st, Some(69), "{bin}: {out}{err}");
        assert!(
            err.contains("is rollwatchd running") || err.contains("no rollwatchd"),
            "{bin}: {err}"
        );
        assert!(!out.starts_with("OK"), "{out}");
    }
    // A daemon whose CAN interface is missing publishes FAULT (CAN BUS DOWN): a failed
    // health check, 1 (it was 0).
    let dmn = crate::common::iox::Daemon::new(
        rig::rollwatchd(&cfg, &["--source", "can:rwnocan0"])
            .spawn()
            .unwrap(),
    );
    for (bin, args) in [
        (watch, &["--once", "--wait", "15"][..]),
        (display, &["--once"][..]),
    ] {
        let (st, out, err) = client(bin, &cfg, args);
        assert_eq!(st, Some(1), "{bin}: {out}{err}");
        assert!(out.starts_with("FAULT"), "{bin}: {out}");
        assert!(
            err.contains("CAN BUS DOWN") && err.contains("--fail-on fault"),
            "{bin}: {err}"
        );
        // Blind: no numbers ("β -°", "margin -0.0°" before).
        assert!(
            !out.contains(" β ") && !out.contains("margin"),
            "{bin}: {out}"
        );
    }
    let _ = dmn.stop();
    crate::common::iox::remove_shm(&prefix);
}

#[test]
fn envelope_of_a_stateful_implement_defaults_to_the_daemons_unknown_state_and_names_its_state() {
    let d = rig::test_dir("second-hour-env-state");
    std::fs::create_dir_all(d.join("implements")).unwrap();
    std::fs::copy(
        Path::new(ROOT).join("config/implements/mounted-sprayer.toml"),
        d.join("implements/mounted-sprayer.toml"),
    )
    .unwrap();
    std::fs::write(
        d.join("vehicle.toml"),
        std::fs::read_to_string(Path::new(ROOT).join("config/rollwatch.toml"))
            .unwrap()
            .replacen(
                "active_implement = \"none\"",
                "active_implement = \"mounted-sprayer\"\nimplement_files = [\"implements/mounted-sprayer.toml\"]",
                1,
            ),
    )
    .unwrap();
    // What rollwatchd judges by while the hitch and the fill are unknown.
    let cfg = rollwatch_io::config::load(&d.join("vehicle.toml")).unwrap();
    let fam = rollwatch_core::envelope::EnvelopeFamily::for_implement(
        &cfg,
        rollwatch_core::vehicle::ModelKind::B,
        "mounted-sprayer",
    )
    .unwrap();
    let daemon_min = fam.min_envelope().min_beta1().beta_deg;
    let o = rollwatch_in(
        &d,
        &["envelope", "--config", "vehicle.toml", "--format", "json"],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(&text(&o.stdout)).unwrap();
    // It was the lowered, empty state's 29.47° (the most favourable), while the daemon
    // uses the worst of every state.
    let shown = v["min_beta1_deg"].as_f64().unwrap();
    assert!(
        (shown - daemon_min).abs() < 1e-9,
        "{shown} vs the daemon's {daemon_min}: {v}"
    );
    assert_eq!(v["state"]["known"], false, "{v}");
    let (worst, best) = (
        v["state_range"]["worst_min_beta1_deg"].as_f64().unwrap(),
        v["state_range"]["best_min_beta1_deg"].as_f64().unwrap(),
    );
    assert!(
        worst < 23.0 && best > 29.0 && worst >= daemon_min - 1e-9,
        "{v}"
    );
    assert_eq!(v["state_range"]["best_state"]["hitch_pct"], 0.0, "{v}");
    // The table says it in words, with the range.
    let o = rollwatch_in(&d, &["envelope", "--config", "vehicle.toml"]);
    let t = text(&o.stdout);
    assert!(
        t.contains("state: unknown") && t.contains("the worst of"),
        "{t}"
    );
    assert!(
        t.contains("known, min β1 would be") && t.contains("hitch 0 %, fill 0 %"),
        "{t}"
    );
    // A plot of a given state says which in its title (it did not).
    let svg = d.join("full.svg");
    let o = rollwatch_in(
        &d,
        &[
            "envelope",
            "--config",
            "vehicle.toml",
            "--state",
            "hitch=100,fill=100",
            "--plot",
            svg.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let s = std::fs::read_to_string(&svg).unwrap();
    assert!(
        s.contains("hitch 100 %, fill 100 %"),
        "the title names no state"
    );
    let svg = d.join("unknown.svg");
    let o = rollwatch_in(
        &d,
        &[
            "envelope",
            "--config",
            "vehicle.toml",
            "--plot",
            svg.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        std::fs::read_to_string(&svg)
            .unwrap()
            .contains("state unknown")
    );
}

#[test]
fn envelope_says_what_a_second_lift_below_the_first_means() {
    // Model A with the body pivoted to its bump stop: β2 below β1 over part of σ
    // (docs/models.md, σ ≈ 30–60°).
    let d = rig::test_dir("second-hour-b2-below");
    let o = rollwatch_in(&d, &["envelope", "--model", "A", "--format", "json"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(&text(&o.stdout)).unwrap();
    let below = v["beta2_below_beta1_points"].as_u64().unwrap();
    assert!(below > 0, "{v}");
    let o = rollwatch_in(&d, &["envelope", "--model", "A"]);
    let t = text(&o.stdout);
    assert!(
        t.contains(&format!("β2 < β1 at {below} of 3601 σ points")) && t.contains("overturns"),
        "{t}"
    );
    // The count is the CSV's own (model B: a few tenths of a degree at σ ≈ ±40°).
    let o = rollwatch_in(&d, &["envelope", "--format", "csv"]);
    let csv_count = text(&o.stdout)
        .lines()
        .skip(1)
        .filter(|l| {
            let f: Vec<f64> = l.split(',').take(3).map(|x| x.parse().unwrap()).collect();
            f[2] < f[1] - 1e-9
        })
        .count();
    let o = rollwatch_in(&d, &["envelope", "--format", "json"]);
    let v: serde_json::Value = serde_json::from_str(&text(&o.stdout)).unwrap();
    assert_eq!(
        v["beta2_below_beta1_points"].as_u64().unwrap() as usize,
        csv_count
    );
    // Where it is nowhere so, nothing is said.
    let o = rollwatch_in(&d, &["envelope", "--model", "triangle"]);
    let t = text(&o.stdout);
    assert!(o.status.success() && !t.contains("β2 < β1"), "{t}");
}

#[test]
fn a_recording_of_a_log_keeps_each_frames_interface() {
    let d = rig::test_dir("second-hour-record-iface");
    let prefix = rig::prefix("shrec");
    let cfg = rig::config(&d, &prefix, "", "");
    // Half the frames on can3, half on can1 (a two-bus tractor).
    let log: String = (0..200)
        .map(|i| {
            let l = crate::common::ssi2_line(1_700_000_000.0 + i as f64 * 0.01, 8.0, 90.0);
            if i % 2 == 0 {
                l.replace(" can0 ", " can3 ")
            } else {
                l.replace(" can0 ", " can1 ")
            }
        })
        .collect();
    let log_path = d.join("drive.log");
    std::fs::write(&log_path, &log).unwrap();
    let rec = d.join("rec.log");
    let child = rig::rollwatchd_through_log(&cfg, &log_path, &["--record", rec.to_str().unwrap()])
        .spawn()
        .unwrap();
    let out = rig::wait_at_most(child, std::time::Duration::from_secs(30));
    assert!(out.status.success(), "{}", text(&out.stderr));
    let recorded = std::fs::read_to_string(&rec).unwrap();
    let ifaces: Vec<&str> = recorded
        .lines()
        .map(|l| l.split_whitespace().nth(1).unwrap())
        .collect();
    assert_eq!(ifaces.len(), 200);
    // It was "log" on every line: canplayer's can3=vcan0 mapping found nothing.
    for (i, iface) in ifaces.iter().enumerate() {
        assert_eq!(*iface, if i % 2 == 0 { "can3" } else { "can1" }, "line {i}");
    }
    crate::common::iox::remove_shm(&prefix);
}

#[test]
fn decode_summary_gives_each_pgn_and_sensor_its_rate() {
    let log = Path::new(ROOT).join("replay/contour-15.log");
    // The rate of the inclinometer (SSI2, PGN 61481) counted here from the log's lines.
    let lines = std::fs::read_to_string(&log).unwrap();
    let times: Vec<f64> = lines
        .lines()
        .filter(|l| {
            l.split_whitespace()
                .nth(2)
                .and_then(|f| f.split('#').next())
                .and_then(|id| u32::from_str_radix(id, 16).ok())
                .is_some_and(|id| (id >> 8) & 0x3FFFF == 61481)
        })
        .map(|l| l[1..l.find(')').unwrap()].parse().unwrap())
        .collect();
    let expected = (times.len() - 1) as f64 / (times[times.len() - 1] - times[0]);
    let o = rollwatch_in(
        Path::new(ROOT),
        &[
            "decode",
            log.to_str().unwrap(),
            "--summary",
            "--format",
            "jsonl",
        ],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(&text(&o.stdout)).unwrap();
    let ssi2 = v["pgns"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["pgn"] == 61481)
        .unwrap_or_else(|| panic!("no SSI2: {v}"));
    let rate = ssi2["rate_hz"].as_f64().unwrap();
    assert!(
        (rate - expected).abs() < 1e-6 * expected,
        "{rate} vs {expected}"
    );
    let incl = v["sensors"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["role"] == "inclination")
        .unwrap();
    assert!((incl["rate_hz"].as_f64().unwrap() - expected).abs() < 1e-6 * expected);
    // The table has the column (it had none).
    let o = rollwatch_in(
        Path::new(ROOT),
        &["decode", log.to_str().unwrap(), "--summary"],
    );
    let t = text(&o.stdout);
    assert!(t.contains("rate Hz"), "{t}");
    let row = t
        .lines()
        .find(|l| l.trim_start().starts_with("61481"))
        .unwrap();
    assert!(row.contains(&format!(" {expected:.0} ")), "{row}");
}

#[test]
fn a_client_reads_a_file_with_only_daemon_settings() {
    let d = rig::test_dir("second-hour-daemon-only");
    let f = d.join("client.toml");
    let prefix = rig::prefix("shcli");
    std::fs::write(&f, format!("[daemon]\niceoryx2_prefix = \"{prefix}\"\n")).unwrap();
    let fs = f.to_str().unwrap();
    // It was 78, "missing field `model`": now the client runs, and finds no daemon (69).
    for args in [
        &["watch", "--once", "--wait", "0.5", "--config", fs][..],
        &["status", "--config", fs][..],
        &["implement", "list", "--config", fs][..],
    ] {
        let o = rollwatch_in(&d, args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(69), "{args:?}: {err}");
        assert!(!err.contains("missing field"), "{args:?}: {err}");
    }
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatch-display"))
        .args(["--once", "--config", fs])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(69), "{}", text(&o.stderr));
    // A live daemon on that prefix is found through it.
    let cfg = rig::config(&d, &prefix, "", "");
    let log = rig::steady_log(&d, "steady.log", 5.0, 90.0, 60.0);
    let dmn = crate::common::iox::Daemon::new(
        rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log.display())])
            .spawn()
            .unwrap(),
    );
    let o = rollwatch_in(&d, &["watch", "--once", "--wait", "15", "--config", fs]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert!(text(&o.stdout).starts_with("OK"), "{}", text(&o.stdout));
    let _ = dmn.stop();
    crate::common::iox::remove_shm(&prefix);
    // Its settings are still checked, every key named.
    std::fs::write(&f, "[daemon]\niceoryx2_prefx = \"x_\"\n").unwrap();
    let o = rollwatch_in(&d, &["watch", "--once", "--config", fs]);
    assert_eq!(o.status.code(), Some(78));
    assert!(
        text(&o.stderr).contains("iceoryx2_prefx"),
        "{}",
        text(&o.stderr)
    );
    // A command that needs a vehicle still says so.
    std::fs::write(&f, format!("[daemon]\niceoryx2_prefix = \"{prefix}\"\n")).unwrap();
    let o = rollwatch_in(&d, &["envelope", "--config", fs]);
    assert_eq!(o.status.code(), Some(78), "{}", text(&o.stderr));
}

#[test]
fn watch_lines_are_for_scripts_stamped_named_and_trimmed() {
    let watch = env!("CARGO_BIN_EXE_rollwatch");
    let d = rig::test_dir("second-hour-watch-lines");
    let prefix = rig::prefix("shlines");
    let cfg = rig::Config::new(&d, &prefix)
        .active_implement("sprayer")
        .write();
    let log = rig::steady_log(&d, "steady.log", 6.0, 90.0, 60.0);
    let dmn = crate::common::iox::Daemon::new(
        rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log.display())])
            .spawn()
            .unwrap(),
    );
    let (st, out, err) = client(watch, &cfg, &["--once", "--wait", "15", "-t", "a"]);
    assert_eq!(st, Some(0), "{err}");
    let line = out.lines().next().unwrap();
    // "(1766650000.123456) OK       β 6.0° …": candump's stamp.
    let stamp = &line[1..line.find(')').unwrap()];
    let (secs, micros) = stamp.split_once('.').unwrap();
    assert!(secs.len() == 10 && micros.len() == 6, "{line}");
    let t: f64 = stamp.parse().unwrap();
    assert!((t - rig::now_s()).abs() < 30.0, "{line}");
    assert!(line[stamp.len() + 3..].starts_with("OK "), "{line}");
    // The implement by name (it was not there); no trailing space; no -0.0.
    assert!(line.contains("implement sprayer"), "{line}");
    assert_eq!(line, line.trim_end(), "trailing space: {line:?}");
    assert!(!line.contains("-0.0"), "{line}");
    let (_, out, _) = client(watch, &cfg, &["--once", "--wait", "15", "-t", "z"]);
    assert!(out.starts_with("(000.000000) OK"), "{out}");
    let (_, out, _) = client(watch, &cfg, &["--once", "--wait", "15", "-t", "A"]);
    assert!(out.starts_with("(20") && out.as_bytes()[5] == b'-', "{out}");
    // Several lines, -t d: each since the previous (the first 0).
    let o = Command::new(watch)
        .args(["watch", "--all", "-t", "d", "--config"])
        .arg(&cfg)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut o = crate::common::iox::Daemon::new(o);
    let lines: Vec<String> = {
        use std::io::BufRead as _;
        let r = std::io::BufReader::new(o.child().stdout.take().unwrap());
        r.lines().take(20).map(Result::unwrap).collect()
    };
    drop(o);
    assert!(lines[0].starts_with("(000.000000) "), "{lines:?}");
    let deltas: Vec<f64> = lines
        .iter()
        .map(|l| l[1..l.find(')').unwrap()].parse().unwrap())
        .collect();
    assert!(deltas[1..].iter().all(|&d| d < 1.0), "{deltas:?}");
    // -t is for text: JSON carries its own times.
    let (st, _, err) = client(watch, &cfg, &["--once", "--json", "-t", "a"]);
    assert_eq!(st, Some(2), "{err}");
    let _ = dmn.stop();
    crate::common::iox::remove_shm(&prefix);
}

#[test]
fn a_timeline_names_flags_and_implement_and_leaves_a_missing_age_empty() {
    let d = rig::test_dir("second-hour-timeline");
    let out = d.join("t.csv");
    let o = rollwatch_in(
        Path::new(ROOT),
        &[
            "replay",
            "replay/raise-full-sprayer.log",
            "--offline",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let csv = std::fs::read_to_string(&out).unwrap();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (flags, words, implement, age) = (
        col("flags"),
        col("flag_words"),
        col("implement_name"),
        col("data_age_ms"),
    );
    let mut with_words = 0;
    for row in rows {
        let f: Vec<&str> = row.split(',').collect();
        assert_eq!(f.len(), header.len(), "{row}");
        // It was 4294967295 where JSON has null.
        assert_ne!(f[age], "4294967295", "{row}");
        assert_eq!(f[implement], "mounted-sprayer", "{row}");
        let bits: u32 = f[flags].parse().unwrap();
        let expected = rollwatch_core::status::flag_words(bits).join(";");
        assert_eq!(f[words], expected, "{row}");
        with_words += usize::from(!expected.is_empty());
    }
    assert!(with_words > 0);
    // JSON lines name the implement too.
    let out = d.join("t.jsonl");
    let o = rollwatch_in(
        Path::new(ROOT),
        &[
            "replay",
            "replay/raise-full-sprayer.log",
            "--offline",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let first = std::fs::read_to_string(&out).unwrap();
    let v: serde_json::Value = serde_json::from_str(first.lines().next().unwrap()).unwrap();
    assert_eq!(v["implement_name"], "mounted-sprayer", "{v}");
}

#[test]
fn check_config_against_a_log_finds_each_sensor_with_its_rate() {
    let root = Path::new(ROOT);
    // The paper tractor's sensors against a drive with no IMU on the bus.
    let o = rollwatch_in(
        root,
        &[
            "check-config",
            "--config",
            "config/rollwatch.toml",
            "--against",
            "replay/dropout-slope.log",
        ],
    );
    let (out, err) = (text(&o.stdout), text(&o.stderr));
    assert_eq!(o.status.code(), Some(1), "{out}{err}");
    assert!(out.contains("config/rollwatch.toml: ok"), "{out}");
    assert!(out.contains("against replay/dropout-slope.log"), "{out}");
    let incl = out
        .lines()
        .find(|l| l.contains(" inclination ") && l.contains("found"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(incl.contains(" Hz"), "{incl}");
    assert!(out.contains("MISSING"), "{out}");
    assert!(
        err.contains("configured sensors that sent nothing"),
        "{err}"
    );
    // A vehicle whose every sensor is on the bus: 0. (The paper tractor without the
    // four sensors the simulated contour does not send.)
    let base = std::fs::read_to_string(root.join("config/rollwatch.toml")).unwrap();
    let mut parts = base.split("[[sensor]]");
    let mut kept = parts.next().unwrap().to_string();
    for p in parts {
        let absent = ["gnss-position", "gnss-fix", "wheel-speed", "rear-hitch"]
            .iter()
            .any(|n| p.contains(&format!("name = \"{n}\"")));
        if !absent {
            kept += "[[sensor]]";
            kept += p;
        }
    }
    let d = rig::test_dir("second-hour-against");
    let f = d.join("sent.toml");
    std::fs::write(&f, kept).unwrap();
    let o = rollwatch_in(
        root,
        &[
            "check-config",
            "--config",
            f.to_str().unwrap(),
            "--against",
            "replay/contour-15.log",
        ],
    );
    let out = text(&o.stdout);
    assert!(o.status.success(), "{out}{}", text(&o.stderr));
    assert!(!out.contains("MISSING") && out.contains("found"), "{out}");
    // A log that is not there: 66, named.
    let o = rollwatch_in(root, &["check-config", "--against", "nope.log"]);
    assert_eq!(o.status.code(), Some(66), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("nope.log"));
}

#[test]
fn a_typo_no_longer_hides_the_problems_after_it() {
    let d = rig::test_dir("second-hour-typo");
    let base = std::fs::read_to_string(Path::new(ROOT).join("config/rollwatch.toml")).unwrap();
    // A typo in [tractor], a key nobody knows in [tyres], and two real problems after them.
    let file_text = base
        .replacen("cg_height_m = 0.8", "cg_heigth_m = 0.8", 1)
        .replacen("[tyres]", "[tyres]\ncolour = \"red\"", 1)
        .replacen("source_address = 0x1C", "source_address = 0x1FF", 1)
        .replacen("cg_height_m = 0.6", "cg_height_m = -0.6", 1);
    let f = d.join("typo.toml");
    std::fs::write(&f, &file_text).unwrap();
    let o = rollwatch_in(&d, &["check-config", "--config", f.to_str().unwrap()]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(78), "{err}");
    let at = |needle: &str| {
        err.find(needle)
            .unwrap_or_else(|| panic!("no {needle:?} in:\n{err}"))
    };
    // Before: only the typo. Now every problem, the unknown keys first.
    let (typo, colour, height, addr) = (
        at("cg_heigth_m"),
        at("colour"),
        at("cg_height_m = -0.6"),
        at("source_address: 511"),
    );
    assert!(err.contains("did you mean `cg_height_m`"), "{err}");
    // The unknown keys first, then the rest in the file's order ([[implement]] is above
    // the [[sensor]]s).
    assert!(typo < colour && colour < height && height < addr, "{err}");
    // Each at its own line of the file.
    let line_of = |needle: &str| file_text.lines().position(|l| l.contains(needle)).unwrap() + 1;
    assert!(
        err.contains(&format!("typo.toml:{}:", line_of("cg_heigth_m"))),
        "{err}"
    );
    assert!(
        err.contains(&format!("typo.toml:{}:", line_of("0x1FF"))),
        "{err}"
    );
}

#[test]
fn check_config_says_using_the_same_way_for_every_source() {
    let d = rig::test_dir("second-hour-using");
    let f = Path::new(ROOT).join("config/rollwatch.toml");
    let flag = rollwatch_in(&d, &["check-config", "--config", f.to_str().unwrap()]);
    let env = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .current_dir(&d)
        .env("ROLLWATCH_CONFIG", &f)
        .arg("check-config")
        .output()
        .unwrap();
    let built_in = rollwatch_in(&d, &["check-config"]);
    for o in [flag, env, built_in] {
        let out = text(&o.stdout);
        assert!(o.status.success(), "{out}");
        assert!(out.starts_with("using "), "{out}");
    }
}

#[test]
fn calibrate_averages_through_vibration_and_refuses_a_moving_tractor() {
    let root = Path::new(ROOT);
    let cal = |log: &str, extra: &[&str]| {
        let mut args = vec!["calibrate", "level", "--log", log];
        args.extend_from_slice(extra);
        rollwatch_in(root, &args)
    };
    let shipped = "replay/level-field-work.log";
    // The window (22.5–24.5 s) is the tractor braking to its stop (9 km/h at
    // 22.0 s, 0 at 24.5 s): it was "imu-accel: readings spread 3.57°" — now refused for
    // what it is, by the speed.
    let o = cal(shipped, &["--window", "22.5:24.5"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the tractor moved") && err.contains("m/s"),
        "{err}"
    );
    // Its half second of standing: the engine shakes the readings by degrees; their mean
    // is not known well enough in 0.5 s, said with what to do.
    let o = cal(shipped, &["--window", "24.55:25.0"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("shake by ±") && err.contains("longer"),
        "{err}"
    );
    // Standing 20 s with the engine running (the simulator's vibration, as the shipped
    // drives have it): averaged through it, calibrated, the mounting the scenario has
    // (none) within what it says it knows.
    let d = rig::test_dir("second-hour-calibrate");
    let sc = d.join("standing.toml");
    std::fs::write(
        &sc,
        "[scenario]\nname = \"standing\"\n[terrain]\nslope_deg = 0.0\n[[path]]\nkind = \"stop\"\nduration_s = 20\n",
    )
    .unwrap();
    let log = d.join("standing.log");
    let o = rollwatch_in(
        root,
        &[
            "simulate",
            sc.to_str().unwrap(),
            "--out",
            log.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let o = cal(log.to_str().unwrap(), &["--window", "1:19"]);
    let (out, err) = (text(&o.stdout), text(&o.stderr));
    assert!(o.status.success(), "{out}{err}");
    let accel = out
        .lines()
        .find(|l| l.starts_with("imu-accel:"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        accel.contains("shaking ±") && accel.contains("the mean known to ±"),
        "{accel}"
    );
    let num = |after: &str| -> f64 {
        let i = accel.find(after).unwrap() + after.len();
        accel[i..]
            .split('°')
            .next()
            .unwrap()
            .trim()
            .parse()
            .unwrap()
    };
    let (roll, pitch, known) = (num("roll "), num("pitch "), num("known to ±"));
    assert!(num("shaking ±") > 1.0, "not vibrating: {accel}");
    assert!(
        roll.abs() <= known.max(0.05) && pitch.abs() <= known.max(0.05),
        "{accel}"
    );
    // One sensor alone, if asked.
    let o = cal(
        log.to_str().unwrap(),
        &["--window", "1:19", "--sensor", "imu-accel"],
    );
    let out = text(&o.stdout);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(out.lines().count(), 1, "{out}");
    assert!(out.starts_with("imu-accel:"), "{out}");
    let o = cal(
        log.to_str().unwrap(),
        &["--window", "1:19", "--sensor", "nope"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("these can be calibrated"),
        "{}",
        text(&o.stderr)
    );
}

/// Item 9: the daemon makes its status service before its envelope service; a client
/// that connected in between had no envelope for as long as that daemon ran (and a
/// display kept drawing the previous daemon's).
#[test]
fn a_client_connected_before_the_envelope_service_exists_gets_the_envelope() {
    use iceoryx2::prelude::*;
    let prefix = rig::prefix("shenvrace");
    let settings = rollwatch_core::daemon_settings::DaemonSettings {
        iceoryx2_prefix: Some(prefix.clone()),
        ..Default::default()
    };
    // "The daemon", halfway through its start: the status service and its event only.
    let daemon = crate::common::iox::node(&prefix);
    let status: ServiceName = settings.status_service.as_str().try_into().unwrap();
    let _status = daemon
        .service_builder(&status)
        .publish_subscribe::<rollwatch_ipc::services::StatusSample>()
        .create()
        .unwrap();
    let _event = daemon.service_builder(&status).event().create().unwrap();
    let client = crate::common::iox::node(&prefix);
    let mut conn = rollwatch_ipc::reader::connect(&client, &settings).expect("the status is there");
    assert!(conn.envelope.is_none());
    // Then the envelope, published.
    let en: ServiceName = settings.envelope_service.as_str().try_into().unwrap();
    let env_service = daemon
        .service_builder(&en)
        .publish_subscribe::<[u8]>()
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .max_publishers(1)
        .create()
        .unwrap();
    let publisher = env_service
        .publisher_builder()
        .initial_max_slice_len(3)
        .create()
        .unwrap();
    let sample = publisher.loan_slice_uninit(3).unwrap();
    sample.write_from_slice(&[7, 8, 9]).send().unwrap();
    assert!(conn.open_envelope_if_missing(&client, &settings));
    // The daemon hands its history to late joiners in its loop's chores.
    iceoryx2::port::update_connections::UpdateConnections::update_connections(&publisher).unwrap();
    let got = conn.envelope.as_ref().unwrap().receive().unwrap().unwrap();
    assert_eq!(got.payload(), &[7, 8, 9]);
    drop((got, conn, client, publisher, env_service, daemon));
    crate::common::iox::remove_shm(&prefix);
}

/// Item 9 end to end: the daemon restarted with another envelope (model A instead of
/// B) under a running client: the client's envelope follows within a second of the new
/// daemon's first believed status, and it never holds the old one with the new statuses.
#[test]
fn a_client_follows_the_envelope_of_a_restarted_daemon_within_a_second() {
    use rollwatch_ipc::feed::{DaemonFeed, Verdict};
    let d = rig::test_dir("second-hour-env-restart");
    let prefix = rig::prefix("shenvrs");
    let cfg_b = rig::config(&d, &prefix, "", "");
    let d_a = d.join("a");
    std::fs::create_dir_all(&d_a).unwrap();
    let cfg_a = rig::config(&d_a, &prefix, "model = \"A\"", "");
    let log = rig::steady_log(&d, "steady.log", 5.0, 90.0, 120.0);
    let start = |cfg: &Path| {
        crate::common::iox::Daemon::new(
            rig::rollwatchd(cfg, &["--source", &format!("log:{}", log.display())])
                .spawn()
                .unwrap(),
        )
    };
    let settings = rollwatch_io::config::load(&cfg_b).unwrap().daemon;
    crate::common::iox::rollwatchd_beside_this_test();
    let mut feed = DaemonFeed::new(
        crate::common::iox::node(&prefix),
        &settings,
        1000,
        rollwatch_io::clock::monotonic_ns,
    );
    let model_of = |feed: &DaemonFeed| {
        feed.envelope().map(|b| {
            rollwatch_core::envelope::Envelope::from_cbor(b)
                .unwrap()
                .meta
                .model
        })
    };
    // Polls until `until` holds or `limit` passes; the newest believed status's model.
    let run =
        |feed: &mut DaemonFeed, limit_s: f64, until: &dyn Fn(&DaemonFeed, Option<u8>) -> bool| {
            let end = std::time::Instant::now() + std::time::Duration::from_secs_f64(limit_s);
            let mut model = None;
            let mut out = Vec::new();
            while std::time::Instant::now() < end {
                out.clear();
                feed.poll(std::time::Duration::from_millis(20), &mut out);
                for j in &out {
                    if let Verdict::Believed(s) = j.verdict {
                        model = Some(s.model);
                    }
                }
                if until(feed, model) {
                    return Some(std::time::Instant::now());
                }
            }
            eprintln!(
                "timed out: model {model:?}, envelope {:?}, last verdict {:?}",
                model_of(feed),
                out.last().map(|j| &j.verdict)
            );
            None
        };
    let b = start(&cfg_b);
    run(&mut feed, 20.0, &|f, m| {
        m == Some(b'B') && model_of(f) == Some(rollwatch_core::vehicle::ModelKind::B)
    })
    .expect("daemon B and its envelope");
    let _ = b.stop();
    let a = start(&cfg_a);
    // The first believed status of the new daemon (model A) …
    let first_a = run(&mut feed, 20.0, &|_, m| m == Some(b'A')).expect("daemon A's statuses");
    // … and its envelope by a second later at most; never B's envelope with A's statuses.
    let held = model_of(&feed);
    assert_ne!(
        held,
        Some(rollwatch_core::vehicle::ModelKind::B),
        "the old daemon's envelope with the new one's statuses"
    );
    let got = run(&mut feed, 1.0, &|f, _| {
        model_of(f) == Some(rollwatch_core::vehicle::ModelKind::A)
    });
    assert!(
        got.is_some(),
        "no model A envelope within 1 s of its first status"
    );
    eprintln!(
        "the new envelope {:?} after the new daemon's first status",
        got.unwrap() - first_a
    );
    let _ = a.stop();
    crate::common::iox::remove_shm(&prefix);
}

/// Item 8: the charts' legend boxes sat on curves (envelope.svg's right panel near
/// σ = ±180°, the suspension chart). No point of a curve may lie inside a legend box.
#[test]
fn plot_legends_sit_where_no_curve_is() {
    let d = rig::test_dir("second-hour-legends");
    let attr = |tag: &str, name: &str| -> Option<f64> {
        let k = format!(" {name}=\"");
        let i = tag.find(&k)? + k.len();
        tag[i..].split('"').next()?.parse().ok()
    };
    for (args, file) in [
        (vec!["envelope", "--plot"], "envelope.svg"),
        (vec!["suspension", "--plot"], "suspension.svg"),
    ] {
        let path = d.join(file);
        let mut a = args.clone();
        a.push(path.to_str().unwrap());
        let o = rollwatch_in(Path::new(ROOT), &a);
        assert!(o.status.success(), "{a:?}: {}", text(&o.stderr));
        let svg = std::fs::read_to_string(&path).unwrap();
        let tags: Vec<&str> = svg.split('<').collect();
        // Legend boxes: the translucent white rectangles.
        let boxes: Vec<[f64; 4]> = tags
            .iter()
            .filter(|t| {
                t.starts_with("rect")
                    && t.contains("fill=\"#FFFFFF\"")
                    && t.contains("opacity=\"0.")
            })
            .filter_map(|t| {
                Some([
                    attr(t, "x")?,
                    attr(t, "y")?,
                    attr(t, "width")?,
                    attr(t, "height")?,
                ])
            })
            .collect();
        assert!(!boxes.is_empty(), "{file}: no legend box found");
        // Curves: coloured polylines of more than two points (a legend's samples have
        // two; the grid is grey, the axes black).
        let mut points = 0;
        for t in tags.iter().filter(|t| {
            t.starts_with("polyline")
                && !t.contains("stroke=\"#C8C8C8\"")
                && !t.contains("stroke=\"#000000\"")
        }) {
            let Some(i) = t.find("points=\"") else {
                continue;
            };
            let pts: Vec<(f64, f64)> = t[i + 8..]
                .split('"')
                .next()
                .unwrap()
                .split_whitespace()
                .filter_map(|p| {
                    let (x, y) = p.split_once(',')?;
                    Some((x.parse().ok()?, y.parse().ok()?))
                })
                .collect();
            if pts.len() <= 2 {
                continue;
            }
            for &(x, y) in &pts {
                points += 1;
                for b in &boxes {
                    assert!(
                        !(x > b[0] && x < b[0] + b[2] && y > b[1] && y < b[1] + b[3]),
                        "{file}: a curve's point ({x}, {y}) inside the legend box {b:?}"
                    );
                }
            }
        }
        assert!(points > 100, "{file}: {points} curve points");
    }
}

#[test]
fn replay_plots_a_log_with_its_levels_implement_and_flags_named() {
    let d = rig::test_dir("second-hour-replay-plot");
    let svg = d.join("turn.svg");
    let o = rollwatch_in(
        Path::new(ROOT),
        &[
            "replay",
            "replay/turn-uphill-22-sprayer.log",
            "--offline",
            "--out",
            "/dev/null",
            "--plot",
            svg.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let s = std::fs::read_to_string(&svg).unwrap();
    assert!(
        s.contains("Replay of replay/turn-uphill-22-sprayer.log"),
        "no title"
    );
    for w in [
        "DANGER",
        "implement sprayer",
        "β1 (first wheel lifts)",
        "margin to lift",
    ] {
        assert!(s.contains(w), "{w} not in the chart");
    }
    assert!(s.matches("<polyline").count() >= 4);
    let png = d.join("turn.png");
    let o = rollwatch_in(
        Path::new(ROOT),
        &[
            "replay",
            "replay/turn-uphill-22-sprayer.log",
            "--offline",
            "--out",
            "/dev/null",
            "--plot",
            png.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    // Refused before any work: a format it cannot write, a replay onto a bus.
    for args in [
        &[
            "replay",
            "replay/contour-15.log",
            "--offline",
            "--plot",
            "x.txt",
        ][..],
        &[
            "replay",
            "replay/contour-15.log",
            "--onto",
            "vcan0",
            "--plot",
            "x.svg",
        ][..],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
            .current_dir(ROOT)
            .args(args)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o.stderr));
        assert!(text(&o.stdout).is_empty());
    }
}

/// Item 8 as the operator sees it: rollwatch-display at 80×24 in tmux, the mounted
/// sprayer raised (hitch 100 %) with its tank sensor silent (fill unknown): the state
/// line whole ("hitch 100 % · fil" before), FILL UNKNOWN there (it was dropped), the
/// chart's sides whole ("uphil" before).
#[test]
fn the_display_at_80_by_24_in_tmux_cuts_nothing_and_drops_no_flag() {
    if !crate::display_tmux::have_tmux() {
        return;
    }
    let d = rig::test_dir("second-hour-tmux-80");
    for sub in ["config", "implements"] {
        std::fs::create_dir_all(d.join(sub)).unwrap();
    }
    std::fs::copy(
        Path::new(ROOT).join("config/implements/mounted-sprayer.toml"),
        d.join("implements/mounted-sprayer.toml"),
    )
    .unwrap();
    let prefix = rig::prefix("sh80");
    let cfg = d.join("config/vehicle.toml");
    std::fs::write(
        &cfg,
        format!(
            "{}\n[daemon]\niceoryx2_prefix = \"{prefix}\"\ncontrol_socket = \"{}\"\nheartbeat_ms = 100\n",
            std::fs::read_to_string(Path::new(ROOT).join("config/examples/mounted-sprayer-tractor.toml")).unwrap(),
            d.join("control.sock").display()
        ),
    )
    .unwrap();
    // The first 25 s of the drive (raised at 11 s), without the tank sensor's frames.
    let full =
        std::fs::read_to_string(Path::new(ROOT).join("replay/raise-full-sprayer.log")).unwrap();
    let t0: f64 = full[1..full.find(')').unwrap()].parse().unwrap();
    let log: String = full
        .lines()
        .filter(|l| {
            let t: f64 = l[1..l.find(')').unwrap()].parse().unwrap();
            let id = l
                .split_whitespace()
                .nth(2)
                .unwrap()
                .split('#')
                .next()
                .unwrap();
            let pgn = (u32::from_str_radix(id, 16).unwrap() >> 8) & 0x3FFFF;
            t - t0 < 25.0 && pgn != 0xFF01
        })
        .map(|l| format!("{l}\n"))
        .collect();
    let log_path = d.join("raised-no-tank.log");
    std::fs::write(&log_path, log).unwrap();
    let session = format!("rwsh80{}", std::process::id());
    crate::display_tmux::start_session(
        &session,
        80,
        24,
        &format!(
            "{} --config {} --stale-ms 1000",
            env!("CARGO_BIN_EXE_rollwatch-display"),
            cfg.display()
        ),
    );
    let dmn = crate::common::iox::Daemon::new(
        rig::rollwatchd(&cfg, &["--source", &format!("log:{}", log_path.display())])
            .spawn()
            .unwrap(),
    );
    // Up to 20 s for a screen of the raised sprayer.
    let end = std::time::Instant::now() + std::time::Duration::from_secs(20);
    let mut screen = String::new();
    while std::time::Instant::now() < end {
        screen = crate::display_tmux::capture(&session);
        if screen.contains("hitch 100 %") {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    let _ = Command::new("tmux")
        .args(["kill-session", "-t", &session])
        .status();
    let _ = dmn.stop();
    crate::common::iox::remove_shm(&prefix);
    assert!(screen.contains("hitch 100 % · fill ?"), "{screen}");
    assert!(screen.contains("FILL UNKNOWN"), "{screen}");
    assert!(screen.matches("uphill").count() >= 4, "{screen}");
    assert!(!screen.contains("from the s─"), "{screen}");
}
