//! The input stage with the default sensor profiles: frames from the configured source
//! addresses become body-frame measurements; the same PGNs from other addresses are
//! counted and ignored; FOM, not-available and axis mapping are honoured; user-defined
//! layouts decode without code changes; configuration mistakes are named.

use std::path::Path;

use rollwatch_core::can::input::SensorInput;
use rollwatch_core::can::profile::{AngleConvention, Reading};
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::can::candump::parse_frame;
use rollwatch_io::config::parse;

const DEFAULT: &str = include_str!("../../config/rollwatch.toml");

fn cfg(text: &str) -> VehicleConfig {
    parse(text, Path::new("test.toml")).unwrap()
}

fn readings(input: &mut SensorInput, frame: &str) -> Vec<Reading> {
    let f = parse_frame(frame.as_bytes(), 42).unwrap();
    input.handle_frame(&f).iter().map(|m| m.reading).collect()
}

#[test]
fn configured_inclinometer_becomes_an_inclination_reading() {
    let c = cfg(DEFAULT);
    let mut input = SensorInput::new(&c.sensors);
    // Pitch +1°, roll −2°: raw = (angle + 250) · 32768.
    let pitch = ((1.0 + 250.0) * 32768.0) as u32;
    let roll = ((-2.0 + 250.0) * 32768.0) as u32;
    let frame = format!(
        "0CF029E2#{:02X}{:02X}{:02X}{:02X}{:02X}{:02X}0005",
        pitch & 0xFF,
        (pitch >> 8) & 0xFF,
        pitch >> 16,
        roll & 0xFF,
        (roll >> 8) & 0xFF,
        roll >> 16
    );
    let r = readings(&mut input, &frame);
    assert_eq!(
        r,
        [Reading::Inclination {
            pitch_deg: Some(1.0),
            roll_deg: Some(-2.0),
            convention: AngleConvention::Euler,
            degraded: false
        }]
    );
    assert_eq!(input.counters.used, 1);
    assert_eq!(input.per_sensor[0].frames, 1);
    assert_eq!(input.per_sensor[0].last_t_ns, 42);
}

#[test]
fn same_pgn_from_another_source_address_is_counted_and_ignored() {
    let c = cfg(DEFAULT);
    let mut input = SensorInput::new(&c.sensors);
    // A spoofed SSI2 from SA 0x80.
    assert!(readings(&mut input, "0CF02980#00007D00007D0005").is_empty());
    assert_eq!(input.counters.wrong_source, 1);
    assert_eq!(input.counters.used, 0);
    assert_eq!(input.per_sensor[0].frames, 0);
}

#[test]
fn unrelated_and_unconfigured_frames_are_counted() {
    let c = cfg(DEFAULT);
    let mut input = SensorInput::new(&c.sensors);
    readings(&mut input, "0CF00400#F0FF000000FFFFFF"); // EEC1: not ours
    readings(&mut input, "123#0011"); // 11-bit
    readings(&mut input, "18FEF100#FF0000000000FFFF"); // CCVS1: built-in, not configured
    readings(&mut input, "123#R");
    let k = input.counters;
    assert_eq!(
        (k.unrelated, k.unused_known, k.remote, k.frames),
        (2, 1, 1, 4)
    );
}

#[test]
fn accelerometer_byte_order_is_lateral_first() {
    let c = cfg(DEFAULT);
    let mut input = SensorInput::new(&c.sensors);
    // lateral +1.00, longitudinal −0.50, vertical +9.81 m/s².
    let raw = |v: f64| ((v + 320.0) / 0.01).round() as u16;
    let (y, x, z) = (raw(1.0), raw(-0.5), raw(9.81));
    let frame = format!(
        "0CF02DE2#{:02X}{:02X}{:02X}{:02X}{:02X}{:02X}00",
        y & 0xFF,
        y >> 8,
        x & 0xFF,
        x >> 8,
        z & 0xFF,
        z >> 8
    );
    let r = readings(&mut input, &frame);
    let [
        Reading::SpecificForce {
            mps2,
            degraded: false,
        },
    ] = r[..]
    else {
        panic!("{r:?}")
    };
    let close = |a: Option<f64>, b: f64| assert!((a.unwrap() - b).abs() < 1e-9, "{a:?} vs {b}");
    close(mps2[0], -0.5);
    close(mps2[1], 1.0);
    close(mps2[2], 9.81);
}

#[test]
fn fom_error_drops_the_value_and_degraded_is_flagged() {
    let c = cfg(DEFAULT);
    let mut input = SensorInput::new(&c.sensors);
    // Pitch FOM error (bits 3-4 = 10), roll FOM degraded (bits 7-8 = 01).
    let r = readings(&mut input, "0CF029E2#00007D00007D4805");
    let [
        Reading::Inclination {
            pitch_deg,
            roll_deg,
            degraded,
            ..
        },
    ] = r[..]
    else {
        panic!("{r:?}")
    };
    assert_eq!(pitch_deg, None);
    assert_eq!(roll_deg, Some(0.0));
    assert!(degraded);
    assert_eq!(input.per_sensor[0].fom_rejected, 1);
}

#[test]
fn not_available_angles_never_become_numbers() {
    let c = cfg(DEFAULT);
    let mut input = SensorInput::new(&c.sensors);
    let r = readings(&mut input, "0CF029E2#FFFFFFFEFFFFFFFF");
    let [
        Reading::Inclination {
            pitch_deg: None,
            roll_deg: None,
            ..
        },
    ] = r[..]
    else {
        panic!("{r:?}")
    };
    assert_eq!(input.per_sensor[0].not_available, 2);
    assert_eq!(input.counters.degraded_fields, 1);
}

#[test]
fn sae_j670_mounted_sensor_is_mapped_into_the_body_frame() {
    let text = DEFAULT.replacen(
        "angle_convention = \"euler\"",
        "angle_convention = \"per_axis\"\naxes = [\"+x\", \"-y\", \"-z\"]",
        1,
    );
    let c = cfg(&text);
    let mut input = SensorInput::new(&c.sensors);
    // Sensor (J670): pitch +1° (nose up), roll −2°.
    let pitch = ((1.0 + 250.0) * 32768.0) as u32;
    let roll = ((-2.0 + 250.0) * 32768.0) as u32;
    let frame = format!(
        "0CF029E2#{:02X}{:02X}{:02X}{:02X}{:02X}{:02X}0005",
        pitch & 0xFF,
        (pitch >> 8) & 0xFF,
        pitch >> 16,
        roll & 0xFF,
        (roll >> 8) & 0xFF,
        roll >> 16
    );
    let r = readings(&mut input, &frame);
    assert_eq!(
        r,
        [Reading::Inclination {
            pitch_deg: Some(-1.0),
            roll_deg: Some(-2.0),
            convention: AngleConvention::PerAxis,
            degraded: false
        }]
    );
}

#[test]
fn proprietary_layout_works_without_code_changes() {
    let text = DEFAULT.replacen("message = \"SSI2\"", "message = \"propb-inclinometer\"", 1);
    let c = cfg(&text);
    let mut input = SensorInput::new(&c.sensors);
    // PGN 65280 from 0xE2: pitch 12.34° (1234 = 0x04D2), roll −5.00° (−500 = 0xFE0C).
    let r = readings(&mut input, "18FF00E2#D2040CFE");
    let [
        Reading::Inclination {
            pitch_deg,
            roll_deg,
            ..
        },
    ] = r[..]
    else {
        panic!("{r:?}")
    };
    assert!((pitch_deg.unwrap() - 12.34).abs() < 1e-9);
    assert!((roll_deg.unwrap() + 5.0).abs() < 1e-9);
    // Signed field at its most positive value: not available.
    let r = readings(&mut input, "18FF00E2#FF7F0CFE");
    let [
        Reading::Inclination {
            pitch_deg: None, ..
        },
    ] = r[..]
    else {
        panic!("{r:?}")
    };
}

#[test]
fn vds_feeds_heading_and_speed_sensors_at_once() {
    let text = DEFAULT
        .replacen("message = \"N2K_127250\"", "message = \"VDS\"", 1)
        .replacen("source_address = 0x1C", "source_address = 0xF0", 1)
        .replacen("message = \"GBSD\"", "message = \"VDS\"", 1);
    let c = cfg(&text);
    let mut input = SensorInput::new(&c.sensors);
    // bearing 90° (0x2D00), speed 36 km/h = 10 m/s (0x2400).
    let r = readings(&mut input, "18FEE8F0#002D0024FFFFFFFF");
    assert_eq!(r.len(), 2, "{r:?}");
    assert!(matches!(r[0], Reading::Heading { deg: Some(d), .. } if (d - 90.0).abs() < 1e-9));
    assert!(matches!(r[1], Reading::Speed { mps: Some(v), .. } if (v - 10.0).abs() < 1e-9));
}

#[test]
fn kernel_filters_cover_exactly_the_configured_sensors() {
    let c = cfg(DEFAULT);
    let input = SensorInput::new(&c.sensors);
    let filters = input.can_filters();
    let passes = |id: u32| filters.iter().any(|&(f, m)| id & m == f & m);
    assert!(passes(0x0CF0_29E2)); // SSI2 from the inclinometer
    assert!(passes(0x18F0_29E2)); // any priority
    assert!(!passes(0x0CF0_2980)); // other source
    assert!(!passes(0x0CF0_0400)); // EEC1
    assert!(passes(0x09F1_121C)); // 127250 from the GNSS
    // ARI and ACCS share a source with SSI2 but have their own filters.
    assert!(passes(0x0CF0_2AE2) && passes(0x0CF0_2DE2));
}

fn err(text: &str) -> String {
    parse(text, Path::new("test.toml")).unwrap_err().to_string()
}

#[test]
fn sensor_configuration_errors_are_named() {
    let e = err(&DEFAULT.replacen("source_address = 0xE2", "source_address = 300", 1));
    assert!(
        e.contains("[sensor] source_address: 300: must be a J1939 source address 0..=253"),
        "{e}"
    );
    assert!(
        err(&DEFAULT.replacen("message = \"SSI2\"", "message = \"ACCS\"", 1))
            .contains("cannot serve the inclination role")
    );
    assert!(
        err(&DEFAULT.replacen("message = \"SSI2\"", "message = \"nope\"", 1))
            .contains("no built-in message")
    );
    assert!(
        err(&DEFAULT.replacen("role = \"inclination\"", "role = \"slope\"", 1))
            .contains("unknown role")
    );
    assert!(
        err(&DEFAULT.replacen(
            "angle_convention = \"euler\"",
            "axes = [\"+x\", \"+x\", \"+z\"]",
            1
        ))
        .contains("signed permutation")
    );
    assert!(
        err(&DEFAULT.replacen("role = \"angular_rate\"", "role = \"inclination\"", 1))
            .contains("cannot serve")
    );
    assert!(err(&DEFAULT.replacen("pgn = 65280", "pgn = 61185", 1)).contains("PDU1"));
    assert!(
        err(&DEFAULT.replacen("quantity = \"pitch_deg\"", "quantity = \"yaw_deg\"", 1))
            .contains("unknown quantity")
    );
    assert!(err(&DEFAULT.replacen("bit_length = 16", "bit_length = 60", 1)).contains("1..32 bits"));
    // A second inclinometer.
    let two = format!(
        "{DEFAULT}\n[[sensor]]\nrole = \"inclination\"\nsource_address = 0x80\nmessage = \"SSI\"\n"
    );
    assert!(err(&two).contains("a second inclination sensor"));
}

#[test]
fn tyres_too_soft_for_the_mass_are_refused() {
    let e = err(&DEFAULT.replacen(
        "rear_vertical_n_per_m = 260000.0",
        "rear_vertical_n_per_m = 20000.0",
        1,
    ));
    assert!(e.contains("[tyres]") && e.contains("too low"), "{e}");
}
