//! Position (issue #27, item 1): the GNSS receiver's place — 129025 rapid, 129029 with
//! its fix (a fast packet), J1939 VP — through the input stage, the status, `decode`,
//! `simulate` and the timelines. The last known place is kept with its age when the fix
//! is lost.

use std::process::Command;

use rollwatch_core::can::encode;
use rollwatch_core::can::input::SensorInput;
use rollwatch_core::can::profile::Reading;

use crate::common;

fn dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("rollwatch-position-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn rollwatch(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .unwrap()
}

/// 129029 is gathered whole from its seven frames; a frame lost drops the message
/// (counted), never a half-read place; every frame lands in one bucket.
#[test]
fn a_gnss_fix_is_gathered_whole_and_a_lost_frame_drops_it_counted() {
    let cfg = common::paper_config();
    let fix = cfg
        .sensors
        .iter()
        .position(|s| s.name == "gnss-fix")
        .unwrap();
    let mut input = SensorInput::new(&cfg.sensors);
    let frames = encode::gnss_position(0x1C, 47.5, 8.25, 4, 1.7e9, 1, 1_000);
    assert_eq!(frames.len(), 7);
    let mut got = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        let ms = input.handle_frame(f);
        assert_eq!(ms.is_empty(), i < 6, "frame {i}");
        got.extend(ms);
    }
    assert_eq!(got.len(), 1);
    assert_eq!(usize::from(got[0].sensor), fix);
    let Reading::Position {
        latitude_deg: Some(lat),
        longitude_deg: Some(lon),
        method: Some(m),
    } = got[0].reading
    else {
        panic!("{:?}", got[0].reading)
    };
    assert!((lat - 47.5).abs() < 1e-12 && (lon - 8.25).abs() < 1e-12);
    assert_eq!(m, rollwatch_core::can::nmea2000::GnssMethod::RtkFixed);
    // The next one with its fourth frame lost: nothing comes of it, and it is counted.
    let frames = encode::gnss_position(0x1C, 10.0, 10.0, 4, 1.7e9, 2, 2_000);
    for (i, f) in frames.iter().enumerate() {
        if i != 3 {
            assert!(input.handle_frame(f).is_empty(), "frame {i}");
        }
    }
    let c = input.counters;
    assert_eq!(c.fast_packet_dropped, 1);
    assert_eq!(c.used, 1);
    // The first message's six frames before its last, and all six of the broken one.
    assert_eq!(c.fast_packet_parts, 6 + 6);
    assert_eq!(c.bucket_total(), c.frames);
    // A receiver without a fix says so: no place, the method kept.
    let frames = encode::gnss_position(0x1C, 10.0, 10.0, 0, 1.7e9, 3, 3_000);
    let ms: Vec<_> = frames.iter().flat_map(|f| input.handle_frame(f)).collect();
    assert!(matches!(
        ms[..],
        [rollwatch_core::can::input::Measurement {
            reading: Reading::Position {
                latitude_deg: None,
                longitude_deg: None,
                method: Some(rollwatch_core::can::nmea2000::GnssMethod::NoFix)
            },
            ..
        }]
    ));
}

/// The three messages serve the role; another message is refused naming them; a
/// receiver may give both 129025 and 129029 (two position sensors).
#[test]
fn the_position_role_takes_its_three_messages_and_names_them_when_given_another() {
    let base = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/rollwatch.toml"),
    )
    .unwrap();
    let with = |extra: &str| {
        rollwatch_io::config::parse(
            &format!("{base}\n[[sensor]]\nrole = \"position\"\nsource_address = 0x30\n{extra}\n"),
            std::path::Path::new("rollwatch.toml"),
        )
    };
    let cfg = with("message = \"VP\"").unwrap();
    let vp = cfg
        .sensors
        .iter()
        .position(|s| s.source_address == 0x30)
        .unwrap();
    let mut input = SensorInput::new(&cfg.sensors);
    let ms = input.handle_frame(&encode::vehicle_position(0x30, -33.86, 151.21, 5));
    assert_eq!(ms.len(), 1);
    assert_eq!(usize::from(ms[0].sensor), vp);
    let err = with("message = \"SSI2\"").unwrap_err().to_string();
    for name in ["position", "N2K_129025", "N2K_129029", "VP"] {
        assert!(err.contains(name), "{err}");
    }
    // Out of range: not a place (a VP's offset allows −210° … +219°).
    let ms = input.handle_frame(&encode::vehicle_position(0x30, 95.0, 10.0, 6));
    assert!(matches!(
        ms[0].reading,
        Reading::Position {
            latitude_deg: None,
            ..
        }
    ));
}

const SCENARIO: &str = r#"
[scenario]
name = "north-on-a-field"
origin = { latitude_deg = 52.0, longitude_deg = 5.0 }

[terrain]
slope_deg = 8.0
aspect_deg = 90.0

[[path]]
kind = "straight"
duration_s = 30
speed_mps = 2.0
heading_deg = 0.0

[[fault]]
kind = "dropout"
sensor = "position"
from_s = 12.0
to_s = 20.0
"#;

/// A simulated drive north from an origin, through `simulate`, `decode` and the offline
/// replay: the statuses carry the place within centimetres of the truth, its age, and
/// the fix method; while the receiver is silent the last place stays and ages.
#[test]
fn a_drive_from_an_origin_carries_its_place_and_age_through_the_replay() {
    let d = dir("drive");
    let sc = d.join("north.toml");
    std::fs::write(&sc, SCENARIO).unwrap();
    let log = d.join("north.log");
    let o = rollwatch(&[
        "simulate",
        sc.to_str().unwrap(),
        "--out",
        log.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // decode shows the fast packet once, whole, with its place and method.
    let o = rollwatch(&["decode", log.to_str().unwrap(), "--format", "jsonl"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let fixes: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v.to_string().contains("N2K_129029"))
        .collect();
    // One a second, none in the 8 s dropout: 30 − 8 = 22.
    assert!((21..=23).contains(&fixes.len()), "{} fixes", fixes.len());
    let first = fixes[0].to_string();
    assert!(
        first.contains("simulated") && first.contains("52."),
        "{first}"
    );

    let out = d.join("north.jsonl");
    let o = rollwatch(&[
        "replay",
        log.to_str().unwrap(),
        "--offline",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows: Vec<serde_json::Value> = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let t0 = rows[0]["frame_t_ns"].as_i64().unwrap() as f64 / 1e9;
    // The metres north of the origin per degree of latitude at 52° (WGS 84).
    let m_per_deg = 111_267.0;
    let mut checked = 0;
    let mut max_age_in_gap = 0u64;
    for r in &rows {
        let t = r["frame_t_ns"].as_i64().unwrap() as f64 / 1e9 - t0;
        let lat = r["latitude_deg"].as_f64();
        let age = r["position_age_ms"].as_u64();
        if t < 0.09 {
            continue;
        }
        let (Some(lat), Some(age)) = (lat, age) else {
            panic!("no place at {t:.2} s: {r}")
        };
        assert!(
            (r["longitude_deg"].as_f64().unwrap() - 5.0).abs() < 1e-7,
            "{r}"
        );
        let fix_t = t - age as f64 / 1000.0;
        // North at 2 m/s after the speed ramps up: compare with the place at the fix's
        // own time, which the truth of a straight drive gives.
        if (3.0..12.0).contains(&fix_t) || (21.0..29.0).contains(&fix_t) {
            let north_m = (lat - 52.0) * m_per_deg;
            let truth_m = sim_north_m(fix_t);
            assert!(
                (north_m - truth_m).abs() < 0.3,
                "{t:.2} s: {north_m:.2} vs {truth_m:.2} m"
            );
            checked += 1;
        }
        if (12.2..20.0).contains(&t) {
            max_age_in_gap = max_age_in_gap.max(age);
        } else if !(11.9..=20.5).contains(&t) {
            assert!(age <= 150, "{t:.2} s: age {age} ms");
        }
        assert_eq!(r["position_method"].as_u64(), Some(8), "simulated fix: {r}");
    }
    assert!(checked > 1000, "{checked}");
    // 8 s silent: the last place stays, aged up to 8 s.
    assert!(
        (7_500..=8_100).contains(&max_age_in_gap),
        "{max_age_in_gap} ms"
    );

    // The CSV timeline has the columns too.
    let csv = d.join("north.csv");
    let o = rollwatch(&[
        "replay",
        log.to_str().unwrap(),
        "--offline",
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let last: Vec<&str> = text.lines().last().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let lat: f64 = last[col("latitude_deg")].parse().unwrap();
    assert!(
        (lat - 52.0 - sim_north_m(30.0) / m_per_deg).abs() < 1e-5,
        "{lat}"
    );
    assert!(last[col("position_age_ms")].parse::<u32>().unwrap() < 150);
}

/// The truth's metres north of a straight drive at 2 m/s from standing, at the scenario's
/// default acceleration (`accel_mps2`, 1 m/s²): the same integration as the simulator.
fn sim_north_m(t_s: f64) -> f64 {
    let ramp = 2.0;
    if t_s < ramp {
        0.5 * t_s * t_s
    } else {
        0.5 * ramp * ramp + 2.0 * (t_s - ramp)
    }
}
