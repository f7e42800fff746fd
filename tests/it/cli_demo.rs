//! `rollwatch demo`, README command number one: rollwatchd on a recorded scenario with the
//! status display, no CAN needed.

use std::process::Command;

#[test]
fn demo_runs_the_daemon_on_a_scenario_and_shows_the_status() {
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["demo", "turn-uphill-22-sprayer", "--seconds", "3", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let statuses: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // As `rollwatch watch` prints: on a change of level and four a second.
    assert!(
        (6..=30).contains(&statuses.len()),
        "{} statuses in 3 s",
        statuses.len()
    );
    // On the 22° slope with the sprayer, contouring: CAUTION, with a real margin.
    let last = statuses.last().unwrap();
    assert_eq!(last["level"], "CAUTION");
    // The ground's 22°, read up to a fifth of the body's tyre roll (2.6° here) high: the
    // correction takes out the roll of tyres 25 % stiffer than configured, never more.
    let beta = last["beta_deg"].as_f64().unwrap();
    assert!((21.9..=22.8).contains(&beta), "β {beta}");
    assert!(last["margin1_deg"].as_f64().unwrap() > 5.0);
    assert_eq!(last["implement"], 1);
}

#[test]
fn demo_names_the_scenarios_when_one_is_unknown() {
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["demo", "no-such", "--seconds", "1"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("contour-15") && err.contains("fast-turn-flat"),
        "{err}"
    );
}
