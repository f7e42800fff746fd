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
