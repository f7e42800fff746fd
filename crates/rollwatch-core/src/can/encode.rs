//! Encoders of the built-in messages (the decoders' inverses), for the scenario
//! generator and tests. Values are rounded to the field's resolution and clamped to its
//! valid range.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;
use alloc::vec;
use alloc::vec::Vec;

use super::frame::Frame;

fn j1939_raw(v: f64, scale: f64, offset: f64, max_raw: u32) -> u32 {
    (((v - offset) / scale).round().max(0.0) as u64).min(u64::from(max_raw)) as u32
}

fn id(priority: u32, pgn: u32, sa: u8) -> u32 {
    (priority << 26) | (pgn << 8) | u32::from(sa)
}

fn le(v: u32, n: usize) -> impl Iterator<Item = u8> {
    (0..n).map(move |i| (v >> (8 * i)) as u8)
}

/// SSI2 (61481): pitch and roll (deg), both FOMs (2-bit), latency 0.5 ms units.
pub fn ssi2(sa: u8, pitch_deg: f64, roll_deg: f64, fom: u8, t_ns: i64) -> Frame {
    let s = 1.0 / 32768.0;
    let mut d: Vec<u8> = le(j1939_raw(pitch_deg, s, -250.0, 0xFA_FFFF), 3).collect();
    d.extend(le(j1939_raw(roll_deg, s, -250.0, 0xFA_FFFF), 3));
    d.push(((fom & 3) << 2) | ((fom & 3) << 6));
    d.push(2);
    Frame::data(id(3, 61481, sa), true, &d, t_ns).expect("valid frame")
}

/// ARI (61482): pitch, roll, yaw rate (deg/s).
pub fn ari(sa: u8, pitch_dps: f64, roll_dps: f64, yaw_dps: f64, t_ns: i64) -> Frame {
    let s = 1.0 / 128.0;
    let mut d: Vec<u8> = Vec::with_capacity(8);
    for v in [pitch_dps, roll_dps, yaw_dps] {
        d.extend(le(j1939_raw(v, s, -250.0, 0xFAFF), 2));
    }
    d.extend([0, 2]);
    Frame::data(id(3, 61482, sa), true, &d, t_ns).expect("valid frame")
}

/// ACCS (61485): lateral (y), longitudinal (x), vertical (z), m/s².
pub fn accs(sa: u8, x_mps2: f64, y_mps2: f64, z_mps2: f64, t_ns: i64) -> Frame {
    let mut d: Vec<u8> = Vec::with_capacity(8);
    for v in [y_mps2, x_mps2, z_mps2] {
        d.extend(le(j1939_raw(v, 0.01, -320.0, 0xFAFF), 2));
    }
    d.extend([0, 2]);
    Frame::data(id(3, 61485, sa), true, &d, t_ns).expect("valid frame")
}

/// ISOBUS ground-based speed (65097), m/s, forward.
pub fn ground_speed(sa: u8, speed_mps: f64, t_ns: i64) -> Frame {
    let mut d: Vec<u8> = le(j1939_raw(speed_mps.abs(), 0.001, 0.0, 0xFAFF), 2).collect();
    d.extend([0xFF, 0xFF, 0xFF, 0xFF, 0xFF]);
    d.push(if speed_mps >= 0.0 { 0xFD } else { 0xFC });
    Frame::data(id(3, 65097, sa), true, &d, t_ns).expect("valid frame")
}

/// NMEA 2000 127250 vessel heading (deg, true).
pub fn vessel_heading(sa: u8, heading_deg: f64, t_ns: i64) -> Frame {
    let raw = (crate::math::rem_euclid(heading_deg, 360.0).to_radians() / 1e-4).round() as u32;
    let mut d = vec![0xFF];
    d.extend(le(raw.min(0xFFFD), 2));
    d.extend([0xFF, 0x7F, 0xFF, 0x7F, 0xFC]);
    Frame::data(id(2, 127250, sa), true, &d, t_ns).expect("valid frame")
}

/// ISOBUS rear (65093) or front (65094) hitch status: position 0–100 % (0.4 %/bit), in
/// work below 50 %; `None`: position "not available".
pub fn hitch(sa: u8, front: bool, position_pct: Option<f64>, t_ns: i64) -> Frame {
    let pgn = if front { 65094 } else { 65093 };
    let (raw, in_work) = match position_pct {
        Some(p) => (
            j1939_raw(p.clamp(0.0, 100.0), 0.4, 0.0, 250) as u8,
            p < 50.0,
        ),
        None => (0xFF, false),
    };
    // Byte 2: bits 7–8 in work (01) or out of work (00), the rest not available.
    let d = [
        raw,
        0x3F | (u8::from(in_work) << 6),
        0xFF,
        0xFF,
        0xFF,
        0xFF,
        0xFF,
        0xFF,
    ];
    Frame::data(id(3, pgn, sa), true, &d, t_ns).expect("valid frame")
}

/// A frame of a user-defined layout (`[[can_layout]]`) from `sa`: each value given is
/// scaled into its signal (rounded, clamped to the field, little-endian bits); every other
/// bit is 1, as a J1939 sender fills what it does not send. Priority 6.
pub fn custom(
    layout: &super::profile::CustomLayout,
    sa: u8,
    values: &[(super::profile::Quantity, f64)],
    t_ns: i64,
) -> Frame {
    let mut d = [0xFFu8; 8];
    for sig in &layout.signals {
        let Some(&(_, v)) = values.iter().find(|(q, _)| *q == sig.quantity) else {
            continue;
        };
        let bits = sig.bit_length.min(64);
        let raw = ((v - sig.offset) / sig.scale).round();
        let field = if sig.signed {
            let half = 2f64.powi(bits as i32 - 1);
            (raw.clamp(-half, half - 1.0) as i64 as u64) & (u64::MAX >> (64 - bits))
        } else {
            raw.clamp(0.0, 2f64.powi(bits as i32) - 1.0) as u64
        };
        for b in 0..bits {
            let at = sig.start_bit + b;
            let (byte, bit) = ((at / 8) as usize, at % 8);
            if byte < d.len() {
                d[byte] = (d[byte] & !(1 << bit)) | ((((field >> b) & 1) as u8) << bit);
            }
        }
    }
    Frame::data(id(6, layout.pgn, sa), true, &d, t_ns).expect("valid frame")
}

/// NMEA 2000 129025 position, rapid update (deg, WGS 84).
pub fn position_rapid(sa: u8, latitude_deg: f64, longitude_deg: f64, t_ns: i64) -> Frame {
    let raw = |deg: f64| ((deg / 1e-7).round() as i64).clamp(-0x7FFF_FFFD, 0x7FFF_FFFD) as i32;
    let mut d = Vec::with_capacity(8);
    d.extend(raw(latitude_deg).to_le_bytes());
    d.extend(raw(longitude_deg).to_le_bytes());
    Frame::data(id(2, 129025, sa), true, &d, t_ns).expect("valid frame")
}

/// J1939 65267 vehicle position (deg, 1e-7 offset −210).
pub fn vehicle_position(sa: u8, latitude_deg: f64, longitude_deg: f64, t_ns: i64) -> Frame {
    let mut d: Vec<u8> = le(j1939_raw(latitude_deg, 1e-7, -210.0, 0xFAFF_FFFF), 4).collect();
    d.extend(le(j1939_raw(longitude_deg, 1e-7, -210.0, 0xFAFF_FFFF), 4));
    Frame::data(id(6, 65267, sa), true, &d, t_ns).expect("valid frame")
}

/// NMEA 2000 129029 GNSS position data as the frames of its fast packet (43 bytes, no
/// reference stations): `method` the 4-bit fix method (1 GNSS … 8 simulated), `seq` the
/// fast-packet sequence (0–7), `unix_s` the fix's time.
pub fn gnss_position(
    sa: u8,
    latitude_deg: f64,
    longitude_deg: f64,
    method: u8,
    unix_s: f64,
    seq: u8,
    t_ns: i64,
) -> Vec<Frame> {
    let mut m = Vec::with_capacity(43);
    m.push(0xFF); // SID
    let days = (unix_s / 86_400.0).floor();
    m.extend(le(days.clamp(0.0, 65_532.0) as u32, 2));
    m.extend(le(((unix_s - days * 86_400.0) / 1e-4).round() as u32, 4));
    let raw64 = |deg: f64| ((deg / 1e-16).round() as i64).to_le_bytes();
    m.extend(raw64(latitude_deg));
    m.extend(raw64(longitude_deg));
    m.extend(i64::MAX.to_le_bytes()); // altitude not available
    m.push(((method & 0x0F) << 4) | 0x02); // GNSS type 2: GPS+GLONASS
    m.push(0xFC); // integrity: no checking
    m.push(12); // satellites
    m.extend(80i16.to_le_bytes()); // HDOP 0.8
    m.extend(0x7FFFi16.to_le_bytes()); // PDOP not available
    m.extend(0x7FFF_FFFFi32.to_le_bytes()); // geoidal separation not available
    m.push(0); // reference stations
    let mut out = Vec::new();
    super::fast_packet::split(&m, seq, |d| {
        out.push(Frame::data(id(3, 129029, sa), true, &d, t_ns).expect("valid frame"));
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::j1939::J1939Id;
    use crate::can::message::{Message, decode};

    fn dec(f: &Frame) -> Message {
        decode(&J1939Id::from_raw(f.id), f.payload()).unwrap()
    }

    #[test]
    fn encoders_invert_the_decoders() {
        let Message::Ssi2(m) = dec(&ssi2(0xE2, 3.25, -12.5, 1, 0)) else {
            panic!()
        };
        assert!((m.pitch_deg.value().unwrap() - 3.25).abs() < 1e-4);
        assert!((m.roll_deg.value().unwrap() + 12.5).abs() < 1e-4);
        assert_eq!(m.pitch_fom, Some(crate::can::signal::Fom::Degraded));
        let Message::Ari(m) = dec(&ari(0xE2, 0.0, 1.0, -17.2, 0)) else {
            panic!()
        };
        assert!((m.yaw_rate_dps.value().unwrap() + 17.2).abs() < 0.01);
        let Message::Accs(m) = dec(&accs(0xE2, 0.5, -1.5, 9.81, 0)) else {
            panic!()
        };
        assert!((m.longitudinal_mps2.value().unwrap() - 0.5).abs() < 0.006);
        assert!((m.lateral_mps2.value().unwrap() + 1.5).abs() < 0.006);
        let Message::GroundSpeed(m) = dec(&ground_speed(0xF0, 2.5, 0)) else {
            panic!()
        };
        assert!((m.speed_mps.value().unwrap() - 2.5).abs() < 1e-9);
        let Message::VesselHeading(m) = dec(&vessel_heading(0x1C, 270.0, 0)) else {
            panic!()
        };
        assert!((m.heading_rad.value().unwrap().to_degrees() - 270.0).abs() < 0.01);
        let Message::PositionRapid(m) = dec(&position_rapid(0x1C, 52.0123456, -4.5, 0)) else {
            panic!()
        };
        assert!((m.latitude_deg.value().unwrap() - 52.012_345_6).abs() < 1e-7);
        assert!((m.longitude_deg.value().unwrap() + 4.5).abs() < 1e-7);
        let Message::VehiclePosition(m) = dec(&vehicle_position(0x1C, -33.9, 151.2, 0)) else {
            panic!()
        };
        assert!((m.latitude_deg.value().unwrap() + 33.9).abs() < 1e-6);
        assert!((m.longitude_deg.value().unwrap() - 151.2).abs() < 1e-6);
        let frames = gnss_position(0x1C, 48.123_456_789, 11.5, 4, 1.7e9, 2, 0);
        assert_eq!(frames.len(), 7);
        let mut fp = crate::can::fast_packet::FastPacket::default();
        let whole = frames.iter().filter(|f| fp.push(f.payload())).count();
        assert_eq!(whole, 1);
        let g = crate::can::nmea2000::decode_gnss_position(fp.message());
        assert!((g.latitude_deg.value().unwrap() - 48.123_456_789).abs() < 1e-9);
        assert_eq!(g.method, Some(crate::can::nmea2000::GnssMethod::RtkFixed));
    }
}
