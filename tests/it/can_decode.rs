//! Decoders against golden frames from vendor manuals (shared/design/can-signals.md) and
//! hand-computed vectors at the ends of each range; every not-available / error pattern
//! yields "not available" / "error", never a number; short frames lose only the fields
//! they do not hold.

use rollwatch_core::can::j1939::{self, Direction, J1939Id};
use rollwatch_core::can::message::{Message, decode};
use rollwatch_core::can::nmea2000::{self, HeadingReference};
use rollwatch_core::can::signal::{Fom, Signal, State2};
use rollwatch_io::can::candump::parse_frame;

/// Decodes `ID#DATA` as a built-in message.
fn msg(text: &str) -> Message {
    let f = parse_frame(text.as_bytes(), 0).unwrap();
    decode(&J1939Id::from_raw(f.id), f.payload()).expect("a built-in PGN")
}

fn v(s: Signal) -> f64 {
    s.value()
        .unwrap_or_else(|| panic!("expected a value, got {s:?}"))
}

fn close(got: Signal, want: f64) {
    let g = v(got);
    assert!(
        (g - want).abs() < 1e-9 * want.abs().max(1.0),
        "got {g}, want {want}"
    );
}

// --- golden frames -------------------------------------------------------------------

#[test]
fn golden_ssi2_level_sensor() {
    let Message::Ssi2(m) = msg("0CF029E2#00007D00007D0005") else {
        panic!()
    };
    close(m.pitch_deg, 0.0);
    close(m.roll_deg, 0.0);
    assert_eq!(m.pitch_compensation_raw, Some(0));
    assert_eq!(m.roll_compensation_raw, Some(0));
    assert_eq!(m.pitch_fom, Some(Fom::Functional));
    assert_eq!(m.roll_fom, Some(Fom::Functional));
    close(m.latency_ms, 2.5);
}

#[test]
fn golden_ari_zero_rates() {
    let Message::Ari(m) = msg("0CF02AE2#007D007D007D0005") else {
        panic!()
    };
    close(m.pitch_rate_dps, 0.0);
    close(m.roll_rate_dps, 0.0);
    close(m.yaw_rate_dps, 0.0);
    close(m.latency_ms, 2.5);
}

#[test]
fn golden_accs_one_g_up() {
    let Message::Accs(m) = msg("0CF02DE2#007D007DD5800005") else {
        panic!()
    };
    close(m.lateral_mps2, 0.0);
    close(m.longitudinal_mps2, 0.0);
    close(m.vertical_mps2, 9.81);
}

#[test]
fn golden_vessel_heading_magnetic() {
    let Message::VesselHeading(m) = msg("09F112CC#FF725AFF7FFF7FFD") else {
        panic!()
    };
    close(m.heading_rad, 2.3154);
    assert_eq!(m.deviation_rad, Signal::NotAvailable);
    assert_eq!(m.variation_rad, Signal::NotAvailable);
    assert_eq!(m.reference, Some(HeadingReference::Magnetic));
}

// --- range ends and not-available patterns, message by message -----------------------

#[test]
fn ssi2_range_ends_and_status_bits() {
    let m = j1939::decode_ssi2(&[0, 0, 0, 0xFF, 0xFF, 0xFA, 0b01_10_11_01, 0xFA]);
    close(m.pitch_deg, -250.0);
    close(m.roll_deg, 0xFA_FFFF as f64 / 32768.0 - 250.0);
    assert_eq!(m.pitch_compensation_raw, Some(0b01));
    assert_eq!(m.pitch_fom, Some(Fom::NotAvailable));
    assert_eq!(m.roll_compensation_raw, Some(0b10));
    assert_eq!(m.roll_fom, Some(Fom::Degraded));
    close(m.latency_ms, 125.0);
    let m = j1939::decode_ssi2(&[0, 0, 0xFF, 0, 0, 0xFE, 0b10_00_10_00, 0xFF]);
    assert_eq!(m.pitch_deg, Signal::NotAvailable);
    assert_eq!(m.roll_deg, Signal::Error);
    assert_eq!(m.pitch_fom, Some(Fom::Error));
    assert_eq!(m.latency_ms, Signal::NotAvailable);
}

#[test]
fn ssi_range_ends() {
    let m = j1939::decode_ssi(&[0, 0, 0xFF, 0xFA, 0x00, 0x7D, 0, 0]);
    close(m.pitch_deg, -64.0);
    close(m.roll_deg, 0xFAFF as f64 * 0.002 - 64.0);
    close(m.pitch_rate_dps, 0.0);
    let m = j1939::decode_ssi(&[0, 0xFF, 0, 0xFE, 0, 0xFB, 0xFF, 0xFF]);
    assert_eq!(m.pitch_deg, Signal::NotAvailable);
    assert_eq!(m.roll_deg, Signal::Error);
    assert_eq!(m.pitch_rate_dps, Signal::NotAvailable);
    assert_eq!(m.pitch_fom, Some(Fom::NotAvailable));
}

#[test]
fn ari_range_ends() {
    let m = j1939::decode_ari(&[0, 0, 0xFF, 0xFA, 0x80, 0x7D, 0b00_01_00, 0]);
    close(m.pitch_rate_dps, -250.0);
    close(m.roll_rate_dps, 0xFAFF as f64 / 128.0 - 250.0);
    close(m.yaw_rate_dps, 1.0);
    assert_eq!(m.roll_rate_fom, Some(Fom::Degraded));
    let m = j1939::decode_ari(&[0, 0xFF, 0, 0xFE, 0, 0xFF, 0xFF, 0xFF]);
    assert_eq!(m.pitch_rate_dps, Signal::NotAvailable);
    assert_eq!(m.roll_rate_dps, Signal::Error);
    assert_eq!(m.yaw_rate_dps, Signal::NotAvailable);
}

#[test]
fn accs_range_ends_and_dlc_7() {
    let m = j1939::decode_accs(&[0, 0, 0xFF, 0xFA, 0x00, 0xFF, 0]);
    close(m.lateral_mps2, -320.0);
    close(m.longitudinal_mps2, 0xFAFF as f64 * 0.01 - 320.0);
    assert_eq!(m.vertical_mps2, Signal::NotAvailable);
    // DLC 7: everything but the latency.
    assert_eq!(m.latency_ms, Signal::Missing);
    assert_eq!(m.lateral_fom, Some(Fom::Functional));
}

#[test]
fn vds_range_ends() {
    let m = j1939::decode_vds(&[0xFF, 0xFA, 0xFF, 0xFA, 0, 0, 0xFF, 0xFF]);
    close(m.bearing_deg, 0xFAFF as f64 / 128.0);
    close(m.speed_mps, 0xFAFF as f64 / 256.0 / 3.6);
    close(m.pitch_deg, -200.0);
    assert_eq!(m.altitude_m, Signal::NotAvailable);
}

#[test]
fn iso_speed_range_ends_and_direction() {
    let m = j1939::decode_iso_speed(&[0xFF, 0xFA, 0xFF, 0xFF, 0xFF, 0xFA, 0xFF, 0b01]);
    close(m.speed_mps, 64.255);
    close(m.distance_m, 0xFAFF_FFFFu32 as f64 * 0.001);
    assert_eq!(m.direction, Some(Direction::Forward));
    let m = j1939::decode_iso_speed(&[0xFF, 0xFF, 0, 0, 0, 0xFE, 0xFF, 0b00]);
    assert_eq!(m.speed_mps, Signal::NotAvailable);
    assert_eq!(m.distance_m, Signal::Error);
    assert_eq!(m.direction, Some(Direction::Reverse));
    let m = j1939::decode_iso_speed(&[0, 0, 0, 0, 0, 0, 0, 0b11]);
    assert_eq!(m.direction, Some(Direction::NotAvailable));
    let m = j1939::decode_iso_speed(&[0, 0, 0, 0, 0, 0, 0, 0b10]);
    assert_eq!(m.direction, Some(Direction::Error));
}

#[test]
fn ccvs1_range_ends() {
    let m = j1939::decode_ccvs1(&[0xFF, 0xFF, 0xFA, 0xFF]);
    close(m.wheel_speed_mps, 0xFAFF as f64 / 256.0 / 3.6);
    let m = j1939::decode_ccvs1(&[0xFF, 0x00, 0xFF]);
    assert_eq!(m.wheel_speed_mps, Signal::NotAvailable);
    let m = j1939::decode_ccvs1(&[0xFF, 0x00, 0xFE]);
    assert_eq!(m.wheel_speed_mps, Signal::Error);
}

#[test]
fn hitch_range_ends() {
    let m = j1939::decode_hitch(&[0xFA, 0b01_000000]);
    close(m.position_pct, 100.0);
    assert_eq!(m.in_work, Some(State2::On));
    let m = j1939::decode_hitch(&[0xFF, 0b11_000000]);
    assert_eq!(m.position_pct, Signal::NotAvailable);
    assert_eq!(m.in_work, Some(State2::NotAvailable));
    let m = j1939::decode_hitch(&[0xFE]);
    assert_eq!(m.position_pct, Signal::Error);
    assert_eq!(m.in_work, None);
}

#[test]
fn vessel_heading_range_ends() {
    let m = nmea2000::decode_vessel_heading(&[1, 0xFD, 0xFF, 0x00, 0x80, 0xFE, 0x7F, 0xFC]);
    close(m.heading_rad, 6.5533);
    close(m.deviation_rad, -3.2768);
    assert_eq!(m.variation_rad, Signal::Error);
    assert_eq!(m.reference, Some(HeadingReference::True));
    let m = nmea2000::decode_vessel_heading(&[1, 0xFF, 0xFF, 0xFE, 0xFF, 0xFF, 0xFF, 0xFF]);
    assert_eq!(m.heading_rad, Signal::NotAvailable);
    // 0xFFFE as signed is −2: a value, not "error".
    close(m.deviation_rad, -2e-4);
    assert_eq!(m.reference, Some(HeadingReference::NotAvailable));
}

#[test]
fn rate_of_turn_range_ends() {
    let m = nmea2000::decode_rate_of_turn(&[0, 0x00, 0x00, 0x00, 0x80]);
    close(m.rate_rps, -2147483648.0 * 3.125e-8);
    let m = nmea2000::decode_rate_of_turn(&[0, 0xFF, 0xFF, 0xFF, 0x7F]);
    assert_eq!(m.rate_rps, Signal::NotAvailable);
    let m = nmea2000::decode_rate_of_turn(&[0, 0xFE, 0xFF, 0xFF, 0x7F]);
    assert_eq!(m.rate_rps, Signal::Error);
    let m = nmea2000::decode_rate_of_turn(&[0, 0xFF, 0xFF, 0xFF, 0xFF]);
    close(m.rate_rps, -3.125e-8);
}

#[test]
fn attitude_range_ends() {
    let m = nmea2000::decode_attitude(&[0, 0x00, 0x80, 0xFD, 0x7F, 0xFF, 0x7F]);
    close(m.yaw_rad, -3.2768);
    close(m.pitch_rad, 3.2765);
    assert_eq!(m.roll_rad, Signal::NotAvailable);
}

#[test]
fn cog_sog_range_ends() {
    let m = nmea2000::decode_cog_sog(&[0, 0xFD, 0xFD, 0xFF, 0xFD, 0xFF, 0xFF, 0xFF]);
    assert_eq!(m.cog_reference, Some(HeadingReference::Magnetic));
    close(m.cog_rad, 6.5533);
    close(m.sog_mps, 655.33);
    let m = nmea2000::decode_cog_sog(&[0, 0xFC, 0xFF, 0xFF, 0xFE, 0xFF]);
    assert_eq!(m.cog_rad, Signal::NotAvailable);
    assert_eq!(m.sog_mps, Signal::Error);
}

#[test]
fn short_frames_lose_only_the_fields_they_lack() {
    let m = j1939::decode_ssi2(&[0x00, 0x00, 0x7D, 0x00]);
    close(m.pitch_deg, 0.0);
    assert_eq!(m.roll_deg, Signal::Missing);
    assert_eq!(m.pitch_fom, None);
    assert_eq!(m.latency_ms, Signal::Missing);
    let m = j1939::decode_ari(&[]);
    assert_eq!(m.pitch_rate_dps, Signal::Missing);
    let m = nmea2000::decode_vessel_heading(&[0]);
    assert_eq!(m.heading_rad, Signal::Missing);
    assert_eq!(m.reference, None);
}

#[test]
fn pgn_is_matched_whatever_the_priority_and_source() {
    // Same PGN at priority 6 from SA 0x80: still SSI2.
    assert!(matches!(msg("18F02980#00007D00007D0005"), Message::Ssi2(_)));
}
