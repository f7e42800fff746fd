//! SAE J1939 / ISO 11783 (ISOBUS): identifier parsing and the decoders of the messages
//! slope sensors, IMUs and the tractor ECU send. Pure functions over the payload bytes;
//! every field is a [`Signal`] (or an `Option` for status bits), so a short frame loses
//! only the fields it does not hold.

use serde::Serialize;

use super::signal::{Fom, Signal, State2, bits2, j1939};

/// A parsed 29-bit J1939 identifier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct J1939Id {
    pub priority: u8,
    /// Parameter group number; for PDU1 (PF < 240) without the destination byte.
    pub pgn: u32,
    pub source_address: u8,
    /// PDU1 destination address; `None` for PDU2 (broadcast by definition).
    pub destination: Option<u8>,
}

impl J1939Id {
    /// Parses a 29-bit identifier (flags already stripped).
    #[inline]
    pub fn from_raw(id: u32) -> J1939Id {
        let pf = ((id >> 16) & 0xFF) as u8;
        let ps = ((id >> 8) & 0xFF) as u8;
        let raw_pgn = (id >> 8) & 0x3FFFF;
        let (pgn, destination) = if pf < 240 {
            (raw_pgn & 0x3FF00, Some(ps))
        } else {
            (raw_pgn, None)
        };
        J1939Id {
            priority: ((id >> 26) & 0x7) as u8,
            pgn,
            source_address: (id & 0xFF) as u8,
            destination,
        }
    }
}

pub const PGN_SSI: u32 = 61459;
pub const PGN_SSI2: u32 = 61481;
pub const PGN_ARI: u32 = 61482;
pub const PGN_ACCS: u32 = 61485;
pub const PGN_REAR_HITCH: u32 = 65093;
pub const PGN_FRONT_HITCH: u32 = 65094;
pub const PGN_WHEEL_SPEED: u32 = 65096;
pub const PGN_GROUND_SPEED: u32 = 65097;
pub const PGN_VDS: u32 = 65256;
pub const PGN_CCVS1: u32 = 65265;
/// Vehicle Position (VP), 0xFEF3.
pub const PGN_VEHICLE_POSITION: u32 = 65267;

/// SSI2, Slope Sensor Information 2 (PGN 61481, ~10 ms): extended-range pitch and roll.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ssi2 {
    /// SPN 4976, 1/32768 deg, offset −250 deg.
    pub pitch_deg: Signal,
    /// SPN 4977.
    pub roll_deg: Signal,
    /// SPN 4978: vendor-specific meaning; carried raw, never interpreted by default.
    pub pitch_compensation_raw: Option<u8>,
    pub pitch_fom: Option<Fom>,
    /// SPN 4980, raw.
    pub roll_compensation_raw: Option<u8>,
    pub roll_fom: Option<Fom>,
    /// SPN 4982, 0.5 ms.
    pub latency_ms: Signal,
}

pub fn decode_ssi2(d: &[u8]) -> Ssi2 {
    let scale = 1.0 / 32768.0;
    Ssi2 {
        pitch_deg: j1939(d, 0, 3, scale, -250.0),
        roll_deg: j1939(d, 3, 3, scale, -250.0),
        pitch_compensation_raw: bits2(d, 6, 0),
        pitch_fom: bits2(d, 6, 2).map(Fom::from_bits),
        roll_compensation_raw: bits2(d, 6, 4),
        roll_fom: bits2(d, 6, 6).map(Fom::from_bits),
        latency_ms: j1939(d, 7, 1, 0.5, 0.0),
    }
}

/// SSI, Slope Sensor Information (PGN 61459): ±64° pitch and roll and pitch rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ssi {
    /// 0.002 deg, offset −64 deg.
    pub pitch_deg: Signal,
    pub roll_deg: Signal,
    /// 0.002 deg/s, offset −64.
    pub pitch_rate_dps: Signal,
    pub pitch_fom: Option<Fom>,
    pub roll_fom: Option<Fom>,
    pub pitch_rate_fom: Option<Fom>,
    /// Byte 7 bits 7–8, raw.
    pub compensation_raw: Option<u8>,
    pub latency_ms: Signal,
}

pub fn decode_ssi(d: &[u8]) -> Ssi {
    Ssi {
        pitch_deg: j1939(d, 0, 2, 0.002, -64.0),
        roll_deg: j1939(d, 2, 2, 0.002, -64.0),
        pitch_rate_dps: j1939(d, 4, 2, 0.002, -64.0),
        pitch_fom: bits2(d, 6, 0).map(Fom::from_bits),
        roll_fom: bits2(d, 6, 2).map(Fom::from_bits),
        pitch_rate_fom: bits2(d, 6, 4).map(Fom::from_bits),
        compensation_raw: bits2(d, 6, 6),
        latency_ms: j1939(d, 7, 1, 0.5, 0.0),
    }
}

/// ARI, Angular Rate Information (PGN 61482).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ari {
    /// 1/128 deg/s, offset −250.
    pub pitch_rate_dps: Signal,
    pub roll_rate_dps: Signal,
    pub yaw_rate_dps: Signal,
    pub pitch_rate_fom: Option<Fom>,
    pub roll_rate_fom: Option<Fom>,
    pub yaw_rate_fom: Option<Fom>,
    pub latency_ms: Signal,
}

pub fn decode_ari(d: &[u8]) -> Ari {
    let s = 1.0 / 128.0;
    Ari {
        pitch_rate_dps: j1939(d, 0, 2, s, -250.0),
        roll_rate_dps: j1939(d, 2, 2, s, -250.0),
        yaw_rate_dps: j1939(d, 4, 2, s, -250.0),
        pitch_rate_fom: bits2(d, 6, 0).map(Fom::from_bits),
        roll_rate_fom: bits2(d, 6, 2).map(Fom::from_bits),
        yaw_rate_fom: bits2(d, 6, 4).map(Fom::from_bits),
        latency_ms: j1939(d, 7, 1, 0.5, 0.0),
    }
}

/// ACCS, Acceleration Sensor (PGN 61485). Byte order: lateral first.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Accs {
    /// Y, 0.01 m/s², offset −320.
    pub lateral_mps2: Signal,
    /// X.
    pub longitudinal_mps2: Signal,
    /// Z.
    pub vertical_mps2: Signal,
    pub lateral_fom: Option<Fom>,
    pub longitudinal_fom: Option<Fom>,
    pub vertical_fom: Option<Fom>,
    /// Some senders use DLC 7 and leave this out.
    pub latency_ms: Signal,
}

pub fn decode_accs(d: &[u8]) -> Accs {
    Accs {
        lateral_mps2: j1939(d, 0, 2, 0.01, -320.0),
        longitudinal_mps2: j1939(d, 2, 2, 0.01, -320.0),
        vertical_mps2: j1939(d, 4, 2, 0.01, -320.0),
        lateral_fom: bits2(d, 6, 0).map(Fom::from_bits),
        longitudinal_fom: bits2(d, 6, 2).map(Fom::from_bits),
        vertical_fom: bits2(d, 6, 4).map(Fom::from_bits),
        latency_ms: j1939(d, 7, 1, 0.5, 0.0),
    }
}

/// VDS, Vehicle Direction/Speed (PGN 65256).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vds {
    /// Compass bearing, 1/128 deg.
    pub bearing_deg: Signal,
    /// Navigation-based speed, 1/256 km/h, here in m/s.
    pub speed_mps: Signal,
    /// 1/128 deg, offset −200.
    pub pitch_deg: Signal,
    /// 0.125 m, offset −2500.
    pub altitude_m: Signal,
}

pub fn decode_vds(d: &[u8]) -> Vds {
    Vds {
        bearing_deg: j1939(d, 0, 2, 1.0 / 128.0, 0.0),
        speed_mps: j1939(d, 2, 2, 1.0 / 256.0 / 3.6, 0.0),
        pitch_deg: j1939(d, 4, 2, 1.0 / 128.0, -200.0),
        altitude_m: j1939(d, 6, 2, 0.125, -2500.0),
    }
}

/// Direction of travel of ISOBUS speed messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    Reverse,
    Forward,
    Error,
    NotAvailable,
}

/// ISOBUS wheel-based (65096) or ground-based (65097) speed and distance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IsoSpeed {
    /// 0.001 m/s.
    pub speed_mps: Signal,
    /// 0.001 m.
    pub distance_m: Signal,
    pub direction: Option<Direction>,
}

pub fn decode_iso_speed(d: &[u8]) -> IsoSpeed {
    IsoSpeed {
        speed_mps: j1939(d, 0, 2, 0.001, 0.0),
        distance_m: j1939(d, 2, 4, 0.001, 0.0),
        direction: bits2(d, 7, 0).map(|b| match State2::from_bits(b) {
            State2::Off => Direction::Reverse,
            State2::On => Direction::Forward,
            State2::Error => Direction::Error,
            State2::NotAvailable => Direction::NotAvailable,
        }),
    }
}

/// CCVS1, Cruise Control/Vehicle Speed 1 (PGN 65265): wheel-based vehicle speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ccvs1 {
    /// Bytes 2–3, 1/256 km/h, here in m/s.
    pub wheel_speed_mps: Signal,
}

pub fn decode_ccvs1(d: &[u8]) -> Ccvs1 {
    Ccvs1 {
        wheel_speed_mps: j1939(d, 1, 2, 1.0 / 256.0 / 3.6, 0.0),
    }
}

/// ISOBUS rear (65093) or front (65094) hitch status.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Hitch {
    /// 0.4 %, 0 = fully down, 100 = fully up.
    pub position_pct: Signal,
    /// Byte 2 bits 7–8: Off = out of work, On = in work.
    pub in_work: Option<State2>,
}

pub fn decode_hitch(d: &[u8]) -> Hitch {
    Hitch {
        position_pct: j1939(d, 0, 1, 0.4, 0.0),
        in_work: bits2(d, 1, 6).map(State2::from_bits),
    }
}

/// 65267 Vehicle Position (VP): SPN 584 latitude, 585 longitude.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VehiclePosition {
    /// 1e-7 deg, offset −210, unsigned 32 bit.
    pub latitude_deg: Signal,
    pub longitude_deg: Signal,
}

pub fn decode_vehicle_position(d: &[u8]) -> VehiclePosition {
    VehiclePosition {
        latitude_deg: j1939(d, 0, 4, 1e-7, -210.0),
        longitude_deg: j1939(d, 4, 4, 1e-7, -210.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_vehicle_position_is_offset_by_210_degrees_and_ff_is_not_available() {
        let raw = |deg: f64| (((deg + 210.0) * 1e7).round() as u32).to_le_bytes();
        let mut d = [0u8; 8];
        d[..4].copy_from_slice(&raw(-33.865_143_2));
        d[4..].copy_from_slice(&raw(151.209_900_0));
        let p = decode_vehicle_position(&d);
        assert!((p.latitude_deg.value().unwrap() + 33.865_143_2).abs() < 1e-7);
        assert!((p.longitude_deg.value().unwrap() - 151.2099).abs() < 1e-7);
        d[4..].copy_from_slice(&[0xFF; 4]);
        assert_eq!(
            decode_vehicle_position(&d).longitude_deg,
            Signal::NotAvailable
        );
        assert_eq!(
            decode_vehicle_position(&d[..6]).longitude_deg,
            Signal::Missing
        );
    }

    #[test]
    fn pdu1_drops_the_destination_pdu2_keeps_the_group_extension() {
        // 0x18EAFF00: request (PF 0xEA < 240) to global from SA 0.
        let id = J1939Id::from_raw(0x18EA_FF00);
        assert_eq!(id.pgn, 0xEA00);
        assert_eq!(id.destination, Some(0xFF));
        assert_eq!(id.priority, 6);
        let id = J1939Id::from_raw(0x0CF0_29E2);
        assert_eq!(id.pgn, PGN_SSI2);
        assert_eq!(id.destination, None);
        assert_eq!(id.source_address, 0xE2);
        assert_eq!(id.priority, 3);
        // Data page bit: NMEA 2000 127250 = 0x1F112.
        assert_eq!(J1939Id::from_raw(0x09F1_12CC).pgn, 127_250);
    }
}
