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
