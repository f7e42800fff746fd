//! `rollwatch envelope` and `rollwatch check-config` as a user runs them.

use std::path::PathBuf;
use std::process::{Command, Output};

fn rollwatch(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("rollwatch runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rollwatch-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn table_summarises_minima_and_key_orientations() {
    let o = rollwatch(&["envelope"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("model B"), "{out}");
    assert!(out.contains("min β1  26.97°"), "{out}");
    assert!(out.contains("min β2  32.4"), "{out}");
    for sigma in ["-135", "-90", "-45", "+0", "+45", "+90", "+135", "+180"] {
        assert!(
            out.lines().any(|l| l.trim_start().starts_with(sigma)),
            "σ {sigma} row missing:\n{out}"
        );
    }
    // Progress goes to stderr, not into the data.
    assert!(stderr(&o).contains("3601 σ points"));
}

#[test]
fn csv_has_header_and_one_row_per_grid_point() {
    let o = rollwatch(&[
        "envelope", "--format", "csv", "--step", "0.5", "--model", "A",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    let mut lines = out.lines();
    assert_eq!(
        lines.next(),
        Some("sigma_deg,beta1_deg,beta2_deg,first_wheel")
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 721);
    assert!(rows[0].starts_with("-180.0,"));
    assert!(
        rows[360].starts_with("0.0,") && rows[360].ends_with(",front_pair"),
        "{}",
        rows[360]
    );
    assert!(rows.last().unwrap().starts_with("180.0,"));
    for r in &rows {
        let f: Vec<&str> = r.split(',').collect();
        assert_eq!(f.len(), 4);
        let b1: f64 = f[1].parse().unwrap();
        assert!(b1 > 0.0 && b1 < 90.0);
    }
}

#[test]
fn json_carries_the_documented_fields() {
    let o = rollwatch(&["envelope", "--format", "json", "--implement", "sprayer"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["model"], "B");
    assert_eq!(v["implement"], "sprayer");
    assert_eq!(v["step_deg"], 0.1);
    let b1 = v["min_beta1_deg"].as_f64().unwrap();
    assert!((b1 - 15.0).abs() < 0.3, "{b1}");
    for k in [
        "min_beta1_sigma_deg",
        "min_beta2_deg",
        "min_beta2_sigma_deg",
    ] {
        assert!(v[k].is_number(), "{k}");
    }
}

#[test]
fn svg_plot_is_a_valid_svg_with_title_and_legend() {
    let path = tmp("envelope.svg");
    let o = rollwatch(&["envelope", "--plot", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&path).unwrap();
    let doc = roxmltree::Document::parse(&text).expect("well-formed SVG");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    assert!(
        doc.descendants()
            .filter(|n| n.has_tag_name("polyline") || n.has_tag_name("path"))
            .count()
            > 4
    );
    let texts: String = doc
        .descendants()
        .filter_map(|n| n.text())
        .collect::<Vec<_>>()
        .join(" ");
    for want in [
        "Rollover envelope",
        "model B",
        "β1: first wheel lifts",
        "β2: second wheel lifts",
        "slope angle β (deg)",
        "wheel lifts (min ",
    ] {
        assert!(texts.contains(want), "SVG lacks {want:?}");
    }
}

#[test]
fn png_plot_decodes_to_the_chart_size() {
    let path = tmp("envelope.png");
    let o = rollwatch(&["envelope", "--model", "A", "--plot", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = image::open(&path).expect("valid PNG").to_rgb8();
    assert_eq!(img.dimensions(), (1500, 760));
    // Both curve colours are present: the chart is not blank.
    let has = |r: u8, g: u8, b: u8| img.pixels().any(|p| p.0 == [r, g, b]);
    assert!(has(200, 30, 30) && has(20, 70, 190));
}

#[test]
fn cbor_file_decodes_to_the_same_envelope() {
    let path = tmp("envelope.cbor");
    let o = rollwatch(&[
        "envelope",
        "--step",
        "1",
        "--format",
        "json",
        "--cbor",
        path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = rollwatch_core::envelope::Envelope::from_cbor(&std::fs::read(&path).unwrap()).unwrap();
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["min_beta1_deg"].as_f64().unwrap(), e.min_beta1().beta_deg);
    assert_eq!(v["input_hash"], e.input_hash_hex());
}

#[test]
fn bad_config_exits_78_with_the_place() {
    let path = tmp("bad.toml");
    let text = include_str!("../../config/rollwatch.toml").replacen(
        "cg_height_m = 0.8",
        "cg_height_m = -0.8",
        1,
    );
    std::fs::write(&path, text).unwrap();
    let o = rollwatch(&["envelope", "--config", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(78));
    let err = stderr(&o);
    assert!(
        err.contains("bad.toml:") && err.contains("[tractor] cg_height_m = -0.8: must be > 0"),
        "{err}"
    );
    assert!(stdout(&o).is_empty());
}

#[test]
fn unknown_implement_and_bad_plot_name_are_clear_errors() {
    let o = rollwatch(&["envelope", "--implement", "plough"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--implement plough") && stderr(&o).contains("sprayer"));
    let o = rollwatch(&["envelope", "--step", "1", "--plot", "/tmp/x.jpg"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains(".svg or .png"));
}

#[test]
fn model_c_envelope_from_the_default_config() {
    let o = rollwatch(&["envelope", "--model", "C", "--step", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("model C (suspended front axle)"), "{out}");
    assert!(out.contains("min β1  34.7"), "{out}");
}

#[test]
fn check_config_describes_the_vehicle() {
    let o = rollwatch(&["check-config"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains(": ok") && out.contains("sprayer") && out.contains("3600 kg"),
        "{out}"
    );
}

#[test]
fn suspension_command_tabulates_and_draws_the_roll_characteristic() {
    let path = tmp("suspension.png");
    let o = rollwatch(&["suspension", "--plot", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    // Table A1 at the paper tractor's static front load: 13377 N, 23.63 bar, 4.7e5 N·m/rad.
    assert!(
        out.contains("static              13377  23.63 bar"),
        "{out}"
    );
    assert!(out.contains("466.5"), "{out}");
    assert!(out.contains("static+sprayer"), "{out}");
    let img = image::open(&path).expect("valid PNG").to_rgb8();
    assert_eq!(img.dimensions(), (1000, 700));
    let o = rollwatch(&["suspension", "--plot", "/tmp/x.jpg"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains(".svg or .png"));
}

/// A vehicle file that lists the mounted sprayer from its implement file, active.
fn sprayer_vehicle() -> PathBuf {
    let dir = tmp("sprayer");
    std::fs::create_dir_all(dir.join("implements")).unwrap();
    std::fs::write(
        dir.join("implements/mounted-sprayer.toml"),
        include_str!("../../config/implements/mounted-sprayer.toml"),
    )
    .unwrap();
    let text = include_str!("../../config/rollwatch.toml").replacen(
        "active_implement = \"none\"",
        "active_implement = \"mounted-sprayer\"\nimplement_files = [\"implements/mounted-sprayer.toml\"]",
        1,
    );
    let path = dir.join("vehicle.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn envelope_of_a_state_is_a_direct_solve_of_that_state() {
    let cfg = sprayer_vehicle();
    let c = cfg.to_str().unwrap();
    let json = |state: &str| -> serde_json::Value {
        let o = rollwatch(&[
            "envelope", "--config", c, "--state", state, "--format", "json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_str(&stdout(&o)).unwrap()
    };
    let full = json("hitch=100,fill=100");
    assert_eq!(full["state"]["hitch_pct"], 100.0);
    assert_eq!(full["state"]["fill_pct"], 100.0);
    let lowered = json("hitch=0");
    assert_eq!(lowered["state"]["fill_pct"], 0.0);
    let (a, b) = (
        full["min_beta1_deg"].as_f64().unwrap(),
        lowered["min_beta1_deg"].as_f64().unwrap(),
    );
    assert!(
        (a - 22.90).abs() < 0.01 && (b - 29.47).abs() < 0.01,
        "{a} {b}"
    );
    // The table says the state and the mass at it.
    let o = rollwatch(&["envelope", "--config", c, "--state", "hitch=100,fill=100"]);
    let out = stdout(&o);
    assert!(
        out.contains("state: hitch 100 %, fill 100 %") && out.contains("4000 kg"),
        "{out}"
    );
    // Bad states: exit 2, saying what is wrong.
    for (state, why) in [
        ("hitch=120", "percentage 0–100"),
        ("tilt=3", "`hitch` and `fill`"),
        ("hitch", "expected hitch=PERCENT"),
    ] {
        let o = rollwatch(&["envelope", "--config", c, "--state", state]);
        assert_eq!(o.status.code(), Some(2), "{state}");
        assert!(stderr(&o).contains(why), "{state}: {}", stderr(&o));
    }
    let o = rollwatch(&[
        "envelope",
        "--config",
        c,
        "--implement",
        "sprayer",
        "--state",
        "hitch=10",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("has no hitch and no payload"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn family_table_csv_and_chart_show_what_the_state_costs() {
    let cfg = sprayer_vehicle();
    let c = cfg.to_str().unwrap();
    let o = rollwatch(&["envelope", "--config", c, "--family"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("hitch \\ fill"), "{out}");
    assert!(
        out.contains("lowered and empty: 29.47°")
            && out.contains("22.90°")
            && out.contains("6.6° of slope lost"),
        "{out}"
    );
    let o = rollwatch(&["envelope", "--config", c, "--family", "--format", "csv"]);
    let csv = stdout(&o);
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(
        rows[0],
        "hitch_pct,fill_pct,min_beta1_deg,min_beta1_sigma_deg,min_beta2_deg"
    );
    assert_eq!(rows.len(), 1 + 6 * 5);
    assert!(
        rows[1].starts_with("0.0,0.0,29.47") && rows[30].starts_with("100.0,100.0,22.89"),
        "{csv}"
    );
    let chart = tmp("family.svg");
    let o = rollwatch(&[
        "envelope",
        "--config",
        c,
        "--family",
        "--plot",
        chart.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let svg = std::fs::read_to_string(&chart).unwrap();
    assert!(
        svg.contains("payload 100 % full") && svg.contains("hitch position"),
        "chart"
    );
}
