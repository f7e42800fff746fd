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
