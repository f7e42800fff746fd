//! NMEA 2000 single-frame messages from GNSS compasses and attitude sensors. Little
//! endian; the most positive value of a field is "not available", one less "out of
//! range" (see [`super::signal::n2k_signed`]).
//!
//! Frame convention of 127257 (Attitude), stated because other decoders confuse it:
//! yaw, pitch and roll are in radians as sent, in the sender's frame (NMEA: x forward,
//! y starboard = right, z down; positive pitch bow up, positive roll starboard down).
//! rollwatch does not reinterpret them here; the sensor profile's axis mapping turns
//! them into the body frame.

use serde::Serialize;

use super::signal::{Signal, bits2, n2k_signed, n2k_unsigned};

pub const PGN_VESSEL_HEADING: u32 = 127_250;
pub const PGN_RATE_OF_TURN: u32 = 127_251;
pub const PGN_ATTITUDE: u32 = 127_257;
pub const PGN_COG_SOG_RAPID: u32 = 129_026;

/// Heading reference (2 bits).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingReference {
    True,
    Magnetic,
    Error,
    NotAvailable,
}

impl HeadingReference {
    fn from_bits(b: u8) -> HeadingReference {
        match b & 0b11 {
            0 => HeadingReference::True,
            1 => HeadingReference::Magnetic,
            2 => HeadingReference::Error,
            _ => HeadingReference::NotAvailable,
        }
    }
}

/// 127250 Vessel Heading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VesselHeading {
    pub sid: Option<u8>,
    /// 1e-4 rad, unsigned.
    pub heading_rad: Signal,
    /// 1e-4 rad, signed.
    pub deviation_rad: Signal,
    pub variation_rad: Signal,
    pub reference: Option<HeadingReference>,
}

pub fn decode_vessel_heading(d: &[u8]) -> VesselHeading {
    VesselHeading {
        sid: d.first().copied(),
        heading_rad: n2k_unsigned(d, 1, 2, 1e-4),
        deviation_rad: n2k_signed(d, 3, 2, 1e-4),
        variation_rad: n2k_signed(d, 5, 2, 1e-4),
        reference: bits2(d, 7, 0).map(HeadingReference::from_bits),
    }
}

/// 127251 Rate of Turn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RateOfTurn {
    pub sid: Option<u8>,
    /// 3.125e-8 rad/s, signed 32 bit.
    pub rate_rps: Signal,
}

pub fn decode_rate_of_turn(d: &[u8]) -> RateOfTurn {
    RateOfTurn {
        sid: d.first().copied(),
        rate_rps: n2k_signed(d, 1, 4, 3.125e-8),
    }
}

/// 127257 Attitude.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Attitude {
    pub sid: Option<u8>,
    /// 1e-4 rad, signed.
    pub yaw_rad: Signal,
    pub pitch_rad: Signal,
    pub roll_rad: Signal,
}

pub fn decode_attitude(d: &[u8]) -> Attitude {
    Attitude {
        sid: d.first().copied(),
        yaw_rad: n2k_signed(d, 1, 2, 1e-4),
        pitch_rad: n2k_signed(d, 3, 2, 1e-4),
        roll_rad: n2k_signed(d, 5, 2, 1e-4),
    }
}

/// 129026 COG & SOG, Rapid Update.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CogSog {
    pub sid: Option<u8>,
    pub cog_reference: Option<HeadingReference>,
    /// 1e-4 rad, unsigned.
    pub cog_rad: Signal,
    /// 0.01 m/s, unsigned.
    pub sog_mps: Signal,
}

pub fn decode_cog_sog(d: &[u8]) -> CogSog {
    CogSog {
        sid: d.first().copied(),
        cog_reference: bits2(d, 1, 0).map(HeadingReference::from_bits),
        cog_rad: n2k_unsigned(d, 2, 2, 1e-4),
        sog_mps: n2k_unsigned(d, 4, 2, 0.01),
    }
}

pub const PGN_POSITION_RAPID: u32 = 129_025;
pub const PGN_GNSS_POSITION: u32 = 129_029;

/// 129025 Position, Rapid Update (single frame, typically 10 Hz).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PositionRapid {
    /// 1e-7 deg, signed 32 bit, north positive.
    pub latitude_deg: Signal,
    /// 1e-7 deg, signed 32 bit, east positive.
    pub longitude_deg: Signal,
}

pub fn decode_position_rapid(d: &[u8]) -> PositionRapid {
    PositionRapid {
        latitude_deg: n2k_signed(d, 0, 4, 1e-7),
        longitude_deg: n2k_signed(d, 4, 4, 1e-7),
    }
}

/// How a GNSS fix was obtained (129029 "method", 4 bits).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GnssMethod {
    NoFix,
    Gnss,
    Dgnss,
    PreciseGnss,
    RtkFixed,
    RtkFloat,
    /// Dead reckoning: the receiver's estimate without satellites.
    Estimated,
    Manual,
    Simulated,
    Error,
    NotAvailable,
}

impl GnssMethod {
    pub fn from_bits(b: u8) -> GnssMethod {
        match b & 0x0F {
            0 => GnssMethod::NoFix,
            1 => GnssMethod::Gnss,
            2 => GnssMethod::Dgnss,
            3 => GnssMethod::PreciseGnss,
            4 => GnssMethod::RtkFixed,
            5 => GnssMethod::RtkFloat,
            6 => GnssMethod::Estimated,
            7 => GnssMethod::Manual,
            8 => GnssMethod::Simulated,
            14 => GnssMethod::Error,
            _ => GnssMethod::NotAvailable,
        }
    }

    /// A fix a position may be taken from: satellites (plain to RTK) or a simulator.
    /// Dead reckoning, a manual entry, no fix, error: not a measured position.
    pub fn is_fix(self) -> bool {
        matches!(
            self,
            GnssMethod::Gnss
                | GnssMethod::Dgnss
                | GnssMethod::PreciseGnss
                | GnssMethod::RtkFixed
                | GnssMethod::RtkFloat
                | GnssMethod::Simulated
        )
    }

    pub fn name(self) -> &'static str {
        match self {
            GnssMethod::NoFix => "no fix",
            GnssMethod::Gnss => "GNSS fix",
            GnssMethod::Dgnss => "DGNSS fix",
            GnssMethod::PreciseGnss => "precise GNSS",
            GnssMethod::RtkFixed => "RTK fixed",
            GnssMethod::RtkFloat => "RTK float",
            GnssMethod::Estimated => "estimated (dead reckoning)",
            GnssMethod::Manual => "manual input",
            GnssMethod::Simulated => "simulated",
            GnssMethod::Error => "error",
            GnssMethod::NotAvailable => "not available",
        }
    }
}

/// 129029 GNSS Position Data: a fast packet of 43 bytes and more (the reference
/// stations that follow are not read).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GnssPosition {
    pub sid: Option<u8>,
    /// Days since 1970-01-01.
    pub date_days: Signal,
    /// Seconds since midnight (UTC), 1e-4 s.
    pub time_s: Signal,
    /// 1e-16 deg, signed 64 bit.
    pub latitude_deg: Signal,
    pub longitude_deg: Signal,
    /// 1e-6 m, signed 64 bit.
    pub altitude_m: Signal,
    pub method: Option<GnssMethod>,
    /// Satellites used.
    pub satellites: Option<u8>,
    /// 0.01, signed 16 bit.
    pub hdop: Signal,
}

/// A signed 64-bit NMEA 2000 field (most positive not available, one less error).
fn n2k_signed64(d: &[u8], at: usize, scale: f64) -> Signal {
    let Some(b) = d.get(at..at + 8) else {
        return Signal::Missing;
    };
    let mut raw = [0u8; 8];
    raw.copy_from_slice(b);
    match i64::from_le_bytes(raw) {
        i64::MAX => Signal::NotAvailable,
        v if v == i64::MAX - 1 => Signal::Error,
        v => Signal::Value(v as f64 * scale),
    }
}

pub fn decode_gnss_position(d: &[u8]) -> GnssPosition {
    GnssPosition {
        sid: d.first().copied(),
        date_days: n2k_unsigned(d, 1, 2, 1.0),
        time_s: n2k_unsigned(d, 3, 4, 1e-4),
        latitude_deg: n2k_signed64(d, 7, 1e-16),
        longitude_deg: n2k_signed64(d, 15, 1e-16),
        altitude_m: n2k_signed64(d, 23, 1e-6),
        method: d.get(31).map(|b| GnssMethod::from_bits(b >> 4)),
        satellites: d.get(33).copied().filter(|&n| n != 0xFF),
        hdop: n2k_signed(d, 34, 2, 0.01),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A receiver's 129029 as published with canboat's test vectors (a DGNSS fix, 18
    /// satellites, HDOP 0.65 at 39.0700875 N, 76.4640319 W).
    const GNSS_POSITION: [u8; 43] = [
        0x9b, 0x77, 0x43, 0x36, 0xf6, 0x1c, 0x20, 0x00, 0x2e, 0xcf, 0x33, 0x60, 0x0c, 0x6c, 0x05,
        0xff, 0x49, 0x10, 0x5d, 0xae, 0x73, 0x63, 0xf5, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
        0x7f, 0x23, 0xfc, 0x12, 0x41, 0x00, 0xff, 0x7f, 0xff, 0xff, 0xff, 0x7f, 0x00,
    ];

    #[test]
    fn a_receivers_gnss_position_decodes_to_its_published_fields() {
        let g = decode_gnss_position(&GNSS_POSITION);
        let lat = g.latitude_deg.value().unwrap();
        let lon = g.longitude_deg.value().unwrap();
        assert!((lat - 39.070_087_5).abs() < 1e-7, "{lat}");
        assert!((lon + 76.464_031_9).abs() < 1e-7, "{lon}");
        assert_eq!(g.altitude_m, Signal::NotAvailable);
        assert_eq!(g.method, Some(GnssMethod::Dgnss));
        assert_eq!(g.satellites, Some(18));
        assert!((g.hdop.value().unwrap() - 0.65).abs() < 1e-9);
        // 2017-04-15 is day 17271; 14:57:56.895.
        assert_eq!(g.date_days.value(), Some(17_271.0));
        assert!((g.time_s.value().unwrap() - (14.0 * 3600.0 + 57.0 * 60.0 + 56.895)).abs() < 1e-3);
        // Cut short: the position fields are missing, not zero.
        let short = decode_gnss_position(&GNSS_POSITION[..20]);
        assert_eq!(short.longitude_deg, Signal::Missing);
        assert_eq!(short.method, None);
    }

    #[test]
    fn a_rapid_position_is_read_and_its_not_available_marker_is_not_a_place() {
        let lat = (52.123_456_7e7f64).round() as i32;
        let lon = (-1.5e7f64) as i32;
        let mut d = [0u8; 8];
        d[..4].copy_from_slice(&lat.to_le_bytes());
        d[4..].copy_from_slice(&lon.to_le_bytes());
        let p = decode_position_rapid(&d);
        assert!((p.latitude_deg.value().unwrap() - 52.123_456_7).abs() < 1e-7);
        assert!((p.longitude_deg.value().unwrap() + 1.5).abs() < 1e-7);
        d[..4].copy_from_slice(&i32::MAX.to_le_bytes());
        assert_eq!(decode_position_rapid(&d).latitude_deg, Signal::NotAvailable);
    }
}
