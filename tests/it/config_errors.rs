//! Invalid configurations each give an error that names the file, the line, the key and
//! the reason. The default configuration is the paper's tractor.

use std::path::Path;

use rollwatch_core::vehicle::ModelKind;
use rollwatch_io::config::{ConfigError, parse};

const DEFAULT: &str = include_str!("../../config/rollwatch.toml");

fn with(from: &str, to: &str) -> String {
    assert!(
        DEFAULT.contains(from),
        "test setup: {from:?} not in the default config"
    );
    DEFAULT.replacen(from, to, 1)
}

fn error(text: &str) -> ConfigError {
    parse(text, Path::new("test.toml")).expect_err("configuration should be refused")
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn default_configuration_is_the_paper_tractor() {
    let cfg = parse(DEFAULT, Path::new("config/rollwatch.toml")).unwrap();
    assert_eq!(cfg.model, ModelKind::B);
    assert_eq!(cfg.tractor.mass_kg, 3000.0);
    assert_eq!(cfg.tractor.wheelbase_m, 2.2);
    assert_eq!(cfg.tractor.front_half_track_m, 0.7);
    assert_eq!(cfg.tractor.rear_half_track_m, 0.6);
    assert_eq!(cfg.tyres.as_ref().unwrap().rear_lateral_n_per_m, 170_000.0);
    assert_eq!(cfg.implements.len(), 1);
    assert_eq!(cfg.active_implement, None);
}

#[test]
fn negative_mass_names_the_key_and_line() {
    let text = with("mass_kg = 3000.0", "mass_kg = -3000.0");
    let e = error(&text);
    assert_eq!(e.key, "tractor.mass_kg");
    assert_eq!(e.line, line_of(&text, "mass_kg = -3000.0"));
    let msg = e.to_string();
    assert!(msg.starts_with(&format!("test.toml:{}:", e.line)), "{msg}");
    assert!(
        msg.contains("[tractor] mass_kg = -3000: must be > 0"),
        "{msg}"
    );
}

#[test]
fn zero_track_is_refused() {
    let e = error(&with("rear_half_track_m = 0.6", "rear_half_track_m = 0.0"));
    assert_eq!(e.key, "tractor.rear_half_track_m");
    assert!(e.to_string().contains("must be > 0"), "{e}");
}

#[test]
fn unknown_key_is_an_error_with_a_suggestion() {
    let text = with("cg_height_m = 0.8", "cg_heigth_m = 0.8");
    let e = error(&text);
    let msg = e.to_string();
    assert!(msg.contains("unknown field `cg_heigth_m`"), "{msg}");
    assert!(msg.contains("did you mean `cg_height_m`?"), "{msg}");
    assert_eq!(e.line, line_of(&text, "cg_heigth_m"));
}

#[test]
fn unknown_top_level_key_is_an_error() {
    let e = error(&format!("modle = \"B\"\n{DEFAULT}"));
    assert!(e.to_string().contains("unknown field `modle`"), "{e}");
}

#[test]
fn cg_outside_the_wheelbase_without_implement_is_refused() {
    let e = error(&with(
        "cg_x_from_rear_axle_m = 1.0",
        "cg_x_from_rear_axle_m = 2.5",
    ));
    assert_eq!(e.key, "tractor.cg_x_from_rear_axle_m");
    assert!(e.to_string().contains("inside the wheelbase"), "{e}");
}

#[test]
fn cg_outside_the_track_is_refused() {
    let e = error(&with("cg_y_m = 0.0", "cg_y_m = 0.65"));
    assert_eq!(e.key, "tractor.cg_y_m");
    assert!(e.to_string().contains("inside the rear track"), "{e}");
}

#[test]
fn implement_that_tips_the_tractor_on_level_ground_is_refused() {
    let e = error(&with("mass_kg = 600.0", "mass_kg = 6000.0"));
    assert_eq!(e.key, "implement");
    assert!(e.to_string().contains("outside the wheelbase"), "{e}");
}

#[test]
fn malformed_toml_gives_line_and_column() {
    let text = with("wheelbase_m = 2.2", "wheelbase_m = = 2.2");
    let e = error(&text);
    assert_eq!(e.line, line_of(&text, "wheelbase_m = = 2.2"));
    assert!(e.column > 0);
}

#[test]
fn wrong_type_names_the_place() {
    let text = with("wheelbase_m = 2.2", "wheelbase_m = \"long\"");
    let e = error(&text);
    assert_eq!(e.line, line_of(&text, "wheelbase_m = \"long\""));
    assert!(e.to_string().contains("invalid type"), "{e}");
}

#[test]
fn missing_key_is_named() {
    let e = error(&with("pivot_height_m = 0.45", ""));
    assert!(
        e.to_string().contains("missing field `pivot_height_m`"),
        "{e}"
    );
}

#[test]
fn non_finite_values_are_refused() {
    let e = error(&with("cg_height_m = 0.8", "cg_height_m = nan"));
    assert_eq!(e.key, "tractor.cg_height_m");
    assert!(e.to_string().contains("finite"), "{e}");
}

#[test]
fn unknown_active_implement_lists_the_known_ones() {
    let e = error(&with(
        "active_implement = \"none\"",
        "active_implement = \"plough\"",
    ));
    assert_eq!(e.key, "active_implement");
    assert!(e.to_string().contains("\"sprayer\""), "{e}");
}

#[test]
fn unknown_model_is_refused() {
    let e = error(&with("model = \"B\"", "model = \"D\""));
    assert_eq!(e.key, "model");
}

#[test]
fn model_b_without_tyres_is_refused() {
    let start = DEFAULT.find("[tyres]").unwrap();
    let end = DEFAULT.find("# Table 3").unwrap();
    let text = format!("{}{}", &DEFAULT[..start], &DEFAULT[end..]);
    let e = error(&text);
    assert!(e.to_string().contains("[tyres]"), "{e}");
}

#[test]
fn tyre_stiffness_must_be_positive() {
    let e = error(&with(
        "front_lateral_n_per_m = 160000.0",
        "front_lateral_n_per_m = -1.0",
    ));
    assert_eq!(e.key, "tyres.front_lateral_n_per_m");
}

#[test]
fn duplicate_implement_names_are_refused() {
    let text = format!(
        "{DEFAULT}\n[[implement]]\nname = \"sprayer\"\nmass_kg = 100.0\ncg_x_from_rear_axle_m = -1.0\ncg_y_m = 0.0\ncg_height_m = 0.7\n"
    );
    let e = error(&text);
    assert!(e.to_string().contains("two implements"), "{e}");
}

#[test]
fn unreadable_file_is_a_clear_error() {
    let e = rollwatch_io::config::load(Path::new("/nonexistent/rollwatch.toml")).unwrap_err();
    assert!(
        e.to_string()
            .contains("/nonexistent/rollwatch.toml: cannot read"),
        "{e}"
    );
}

#[test]
fn default_configuration_carries_table_a1_for_model_c() {
    let cfg = parse(DEFAULT, Path::new("config/rollwatch.toml")).unwrap();
    let s = cfg.suspension.expect("[suspension]");
    assert_eq!(s.roll_centre_height_m, 0.244);
    assert_eq!(s.tank_volume_m3, 0.5e-3);
    assert_eq!(s.tank_precharge_pa, 5.0e5);
    assert_eq!(s.piston_area_m2, 3.85e-3);
    assert_eq!(s.rod_area_m2, 2.83e-3);
    assert_eq!(s.gas_exponent, 1.4);
}

#[test]
fn rod_area_must_be_below_the_piston_area() {
    let text = with("rod_area_m2 = 2.83e-3", "rod_area_m2 = 4.0e-3");
    let e = error(&text);
    assert_eq!(e.key, "suspension.rod_area_m2");
    assert_eq!(e.line, line_of(&text, "rod_area_m2 = 4.0e-3"));
    assert!(e.to_string().contains("must be < piston_area_m2"), "{e}");
}

#[test]
fn suspension_volumes_and_pressures_must_be_positive() {
    let e = error(&with("tank_volume_m3 = 0.5e-3", "tank_volume_m3 = -0.5e-3"));
    assert_eq!(e.key, "suspension.tank_volume_m3");
    assert!(e.to_string().contains("must be > 0"), "{e}");
    let e = error(&with(
        "tank_precharge_pa = 5.0e5",
        "tank_precharge_pa = 0.0",
    ));
    assert_eq!(e.key, "suspension.tank_precharge_pa");
    let e = error(&with("gas_exponent = 1.4", "gas_exponent = 2.5"));
    assert_eq!(e.key, "suspension.gas_exponent");
}

#[test]
fn suspension_heave_reading_is_checked() {
    let e = error(&with(
        "actuator_lever_arm_m = 0.7",
        "actuator_lever_arm_m = 0.7\nheave = \"locked\"",
    ));
    assert_eq!(e.key, "suspension.heave");
    assert!(e.to_string().contains("\"free\" or \"blocked\""), "{e}");
}

#[test]
fn suspension_track_must_be_the_tractors() {
    let e = error(&with(
        "[suspension]",
        "[suspension]\nfront_half_track_m = 0.8",
    ));
    assert_eq!(e.key, "suspension.front_half_track_m");
    assert!(
        e.to_string()
            .contains("must equal [tractor] front_half_track_m"),
        "{e}"
    );
}

#[test]
fn a_tank_too_small_for_the_load_is_refused() {
    let e = error(&with("tank_volume_m3 = 0.5e-3", "tank_volume_m3 = 0.02e-3"));
    assert_eq!(e.key, "suspension");
    assert!(e.to_string().contains("lock after"), "{e}");
}

#[test]
fn model_c_without_suspension_is_refused() {
    let start = DEFAULT.find("# Model C only").unwrap();
    let end = DEFAULT.find("# Table 3").unwrap();
    let text = format!("{}{}", &DEFAULT[..start], &DEFAULT[end..]).replacen(
        "model = \"B\"",
        "model = \"C\"",
        1,
    );
    let e = error(&text);
    assert_eq!(e.key, "model");
    assert!(e.to_string().contains("[suspension]"), "{e}");
}

/// Every problem of a file is reported, each with its place — not only the first — and
/// one bad value does not cause reports about the values that depend on it.
#[test]
fn every_problem_of_a_file_is_reported_at_once() {
    let text = with("mass_kg = 3000.0", "mass_kg = -3000.0")
        .replacen("cg_height_m = 0.8", "cg_height_m = 80.0", 1)
        .replacen("mass_kg = 600.0", "mass_kg = 0.0", 1)
        .replacen("role = \"heading\"", "role = \"compass\"", 1)
        + "\n[daemon]\nheartbeat_ms = 1\n";
    let e = error(&text);
    let all: Vec<String> = e.all().map(|x| x.to_string()).collect();
    println!("{e}");
    assert_eq!(all.len(), 5, "{all:#?}");
    assert!(
        all[0].contains("[tractor] mass_kg = -3000: must be > 0"),
        "{}",
        all[0]
    );
    assert!(all[1].contains("[tractor] cg_height_m = 80"), "{}", all[1]);
    // In the order of the file.
    let lines: Vec<usize> = e.all().map(|x| x.line).collect();
    assert!(lines.windows(2).all(|w| w[0] <= w[1]), "{lines:?}");
    assert!(
        all.iter().any(|m| m.contains("[implement] mass_kg = 0")),
        "{all:#?}"
    );
    assert!(
        all.iter().any(|m| m.contains("\"compass\": unknown role")),
        "{all:#?}"
    );
    assert!(all.iter().any(|m| m.contains("heartbeat_ms")), "{all:#?}");
    // Printed as the binaries print it: one "error: " line each.
    assert_eq!(format!("error: {e}").matches("error: ").count(), 5);
    // A bad wheelbase does not also report the centre of gravity checked against it.
    let e = error(&with("wheelbase_m = 2.2", "wheelbase_m = -2.2"));
    assert_eq!(e.all().count(), 1, "{e}");
}

#[test]
fn the_tyre_roll_correction_is_on_by_default_and_can_be_turned_off() {
    let on = parse(DEFAULT, Path::new("t.toml")).unwrap();
    assert!(on.estimator.tyre_roll_correction);
    let off = parse(
        &with(
            "tyre_roll_correction = true",
            "tyre_roll_correction = false",
        ),
        Path::new("t.toml"),
    )
    .unwrap();
    assert!(!off.estimator.tyre_roll_correction);
    // Absent: on.
    let absent = with(
        "[estimator]\ntyre_roll_correction = true\nattitude_filter = \"mahony\"        # the IMU's filter; \"eskf\": the Kalman filter it was measured against\ntyre_stiffness_tolerance_pct = 25",
        "",
    );
    assert!(
        parse(&absent, Path::new("t.toml"))
            .unwrap()
            .estimator
            .tyre_roll_correction
    );
    // A misspelt key is refused where it is, as everywhere.
    let text = with("tyre_roll_correction = true", "tyre_roll_corection = true");
    let e = error(&text);
    assert!(
        e.to_string()
            .contains("unknown field `tyre_roll_corection`"),
        "{e}"
    );
    assert_eq!(e.line, line_of(&text, "tyre_roll_corection = true"));
    // The status says what was taken out, and NaN when nothing was.
    let roll = |cfg: &rollwatch_core::vehicle::VehicleConfig| {
        rollwatch_core::tyre_roll::TyreRoll::for_envelope(cfg, 0).is_some()
    };
    assert!(roll(&on) && !roll(&off));
}

#[test]
fn the_attitude_filter_is_one_of_two_and_a_wrong_one_is_located() {
    use rollwatch_core::vehicle::AttitudeFilter;
    let cfg = parse(DEFAULT, Path::new("t.toml")).unwrap();
    assert_eq!(cfg.estimator.attitude_filter, AttitudeFilter::Mahony);
    let eskf = with("attitude_filter = \"mahony\"", "attitude_filter = \"eskf\"");
    let cfg = parse(&eskf, Path::new("t.toml")).unwrap();
    assert_eq!(cfg.estimator.attitude_filter, AttitudeFilter::Eskf);
    let text = with(
        "attitude_filter = \"mahony\"",
        "attitude_filter = \"kalman\"",
    );
    let e = error(&text);
    assert_eq!(e.key, "estimator.attitude_filter");
    assert_eq!(e.line, line_of(&text, "attitude_filter = \"kalman\""));
    assert!(
        e.to_string().contains("must be \"mahony\" or \"eskf\""),
        "{e}"
    );
}

#[test]
fn the_tyre_stiffness_tolerance_is_25_percent_by_default_and_a_bad_one_is_located() {
    let cfg = parse(DEFAULT, Path::new("t.toml")).unwrap();
    assert_eq!(cfg.estimator.tyre_stiffness_tolerance_pct, 25.0);
    let absent = with("tyre_stiffness_tolerance_pct = 25", "");
    assert_eq!(
        parse(&absent, Path::new("t.toml"))
            .unwrap()
            .estimator
            .tyre_stiffness_tolerance_pct,
        25.0
    );
    let ten = with(
        "tyre_stiffness_tolerance_pct = 25",
        "tyre_stiffness_tolerance_pct = 10",
    );
    let cfg10 = parse(&ten, Path::new("t.toml")).unwrap();
    assert_eq!(cfg10.estimator.tyre_stiffness_tolerance_pct, 10.0);
    // Less tolerance, more roll taken out: the roll of stiffer tyres is smaller.
    let roll = |c: &rollwatch_core::vehicle::VehicleConfig| {
        rollwatch_core::tyre_roll::TyreRoll::for_envelope(c, 0)
            .unwrap()
            .roll_for_load_deg(&nalgebra::Vector3::new(0.0, 3.0, 9.3), 0.0, 0.0)
            .abs()
    };
    assert!(roll(&cfg10) > roll(&cfg), "{} {}", roll(&cfg10), roll(&cfg));
    let text = with(
        "tyre_stiffness_tolerance_pct = 25",
        "tyre_stiffness_tolerance_pct = 300",
    );
    let e = error(&text);
    assert_eq!(e.key, "estimator.tyre_stiffness_tolerance_pct");
    assert_eq!(e.line, line_of(&text, "tyre_stiffness_tolerance_pct = 300"));
    assert!(e.to_string().contains("must be 0..=200"), "{e}");
}

/// Every (key, text on its line, words) of `expected` is one of the errors of `text`.
fn each_at_its_line(text: &str, expected: &[(&str, &str, &str)]) {
    let got: Vec<(String, usize, String)> = error(text)
        .all()
        .map(|e| (e.key.clone(), e.line, e.to_string()))
        .collect();
    for (key, needle, says) in expected {
        let line = line_of(text, needle);
        assert!(
            got.iter()
                .any(|(k, l, m)| k == key && *l == line && m.contains(says)),
            "{key} at line {line} saying {says:?}: {got:?}"
        );
    }
}

/// `[recorder]` numbers out of range: each one an error at its line, all at once.
#[test]
fn recorder_settings_out_of_range_are_each_named_at_their_line() {
    let text = format!(
        "{DEFAULT}\n[recorder]\npre_s = 0.5\npost_s = 601.0\nmax_bytes = 10\nmax_events = 0\n"
    );
    each_at_its_line(
        &text,
        &[
            ("recorder.pre_s", "pre_s = 0.5", "0.5: must be 1..=600 s"),
            (
                "recorder.post_s",
                "post_s = 601.0",
                "601: must be 0..=600 s",
            ),
            (
                "recorder.max_bytes",
                "max_bytes = 10",
                "10: must be 1000000..=1000000000000 bytes",
            ),
            (
                "recorder.max_events",
                "max_events = 0",
                "0: must be 1..=1000000 events",
            ),
        ],
    );
}

/// `[fleet]`: names that would be Zenoh wildcards, a mode, endpoints, the rate and the
/// TLS files that go together — each an error at its line, all at once.
#[test]
fn fleet_settings_are_checked_each_at_its_line() {
    let text = format!(
        "{DEFAULT}\n[fleet]\nfleet = \"north/*\"\ntractor = \"t$1\"\nmode = \"mesh\"\nendpoints = [\"udp/1.2.3.4:7447\", \"tls/office.example:7447\"]\nstatus_hz = 100.0\ntls_cert = \"t1.pem\"\n"
    );
    each_at_its_line(
        &text,
        &[
            ("fleet.fleet", "fleet = \"north/*\"", "'/' is not allowed"),
            ("fleet.tractor", "tractor = \"t$1\"", "'$' is not allowed"),
            ("fleet.mode", "mode = \"mesh\"", "must be \"client\""),
            (
                "fleet.endpoints",
                "endpoints = [",
                "must be tcp/HOST:PORT or tls/HOST:PORT",
            ),
            (
                "fleet.status_hz",
                "status_hz = 100.0",
                "100: must be 0.1..=50 Hz",
            ),
            (
                "fleet.tls_root_ca",
                "fleet = \"north/*\"",
                "needs tls_root_ca",
            ),
            (
                "fleet.tls_cert",
                "fleet = \"north/*\"",
                "tls_cert and tls_key go together",
            ),
        ],
    );
    // A good table, its TLS files beside the configuration.
    let ok = rollwatch_io::config::parse(
        &format!(
            "{DEFAULT}\n[fleet]\nfleet = \"north-farm\"\ntractor = \"deere_2\"\nendpoints = [\"tls/office.example:7447\"]\ntls_root_ca = \"fleet/ca.pem\"\n"
        ),
        std::path::Path::new("/etc/rollwatch/rollwatch.toml"),
    )
    .unwrap();
    let f = &ok.daemon.fleet;
    assert!(f.configured && f.status_hz == 2.0);
    assert_eq!(
        f.tls_root_ca.as_deref(),
        Some(std::path::Path::new("/etc/rollwatch/fleet/ca.pem"))
    );
}
