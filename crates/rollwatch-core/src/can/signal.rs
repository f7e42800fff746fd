//! Raw field extraction with the two families' not-available rules. A not-available,
//! error or missing (frame too short) field never becomes a number: it is a
//! [`Signal`] variant of its own.

use serde::Serialize;

/// One decoded quantity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Signal {
    /// A valid value in the unit of the field's name.
    Value(f64),
    /// The sender says it does not have this value.
    NotAvailable,
    /// The sender says this value is in error (J1939 0xFE…, NMEA 2000 max − 1).
    Error,
    /// The frame is too short to hold the field.
    Missing,
}

impl Signal {
    /// The value, if there is one.
    #[inline]
    pub fn value(self) -> Option<f64> {
        match self {
            Signal::Value(v) => Some(v),
            _ => None,
        }
    }

    /// A short word for a non-value, for tables and JSON.
    pub fn describe(self) -> &'static str {
        match self {
            Signal::Value(_) => "value",
            Signal::NotAvailable => "not available",
            Signal::Error => "error",
            Signal::Missing => "missing (frame too short)",
        }
    }
}

/// A 2-bit figure of merit (SAE J1939-71): how much the sender trusts a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Fom {
    Functional,
    /// Usable, but reported.
    Degraded,
    /// Not to be used.
    Error,
    /// Not to be used.
    NotAvailable,
}

impl Fom {
    #[inline]
    pub fn from_bits(b: u8) -> Fom {
        match b & 0b11 {
            0 => Fom::Functional,
            1 => Fom::Degraded,
            2 => Fom::Error,
            _ => Fom::NotAvailable,
        }
    }

    /// May the value it qualifies be used?
    #[inline]
    pub fn usable(self) -> bool {
        matches!(self, Fom::Functional | Fom::Degraded)
    }
}

/// A J1939 2-bit status: 00/01 are values, 10 error, 11 not available.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum State2 {
    Off,
    On,
    Error,
    NotAvailable,
}

impl State2 {
    #[inline]
    pub fn from_bits(b: u8) -> State2 {
        match b & 0b11 {
            0 => State2::Off,
            1 => State2::On,
            2 => State2::Error,
            _ => State2::NotAvailable,
        }
    }
}

/// Little-endian unsigned integer of `len` bytes at `at`, if the frame holds it.
#[inline]
pub fn le_uint(data: &[u8], at: usize, len: usize) -> Option<u32> {
    let bytes = data.get(at..at + len)?;
    Some(
        bytes
            .iter()
            .rev()
            .fold(0u32, |acc, &b| (acc << 8) | u32::from(b)),
    )
}

/// A J1939 field of 1–4 whole bytes: the most significant byte 0xFF is not available,
/// 0xFE error; 0xFB (parameter-specific) and anything above 0xFA… is not a value either.
#[inline]
pub fn j1939(data: &[u8], at: usize, len: usize, scale: f64, offset: f64) -> Signal {
    let Some(raw) = le_uint(data, at, len) else {
        return Signal::Missing;
    };
    let msb = (raw >> (8 * (len - 1))) as u8;
    match msb {
        0xFF => Signal::NotAvailable,
        0xFE => Signal::Error,
        0xFB..=0xFD => Signal::NotAvailable,
        _ => Signal::Value(f64::from(raw) * scale + offset),
    }
}

/// A J1939 2-bit field at byte `at`, bits `shift..shift+2` (bit 0 = least significant).
#[inline]
pub fn bits2(data: &[u8], at: usize, shift: u8) -> Option<u8> {
    data.get(at).map(|b| (b >> shift) & 0b11)
}

/// An NMEA 2000 unsigned field: all ones is not available, all ones − 1 is out of range.
#[inline]
pub fn n2k_unsigned(data: &[u8], at: usize, len: usize, scale: f64) -> Signal {
    let Some(raw) = le_uint(data, at, len) else {
        return Signal::Missing;
    };
    let max = if len == 4 {
        u32::MAX
    } else {
        (1u32 << (8 * len)) - 1
    };
    if raw == max {
        Signal::NotAvailable
    } else if raw == max - 1 {
        Signal::Error
    } else {
        Signal::Value(f64::from(raw) * scale)
    }
}

/// An NMEA 2000 signed field: the most positive value is not available, one less is out
/// of range. All ones (−1) is a valid negative number.
#[inline]
pub fn n2k_signed(data: &[u8], at: usize, len: usize, scale: f64) -> Signal {
    let Some(raw) = le_uint(data, at, len) else {
        return Signal::Missing;
    };
    let bits = 8 * len as u32;
    let max = (1i64 << (bits - 1)) - 1;
    let v = sign_extend(u64::from(raw), bits);
    if v == max {
        Signal::NotAvailable
    } else if v == max - 1 {
        Signal::Error
    } else {
        Signal::Value(v as f64 * scale)
    }
}

/// Sign-extends the low `bits` of `raw`.
#[inline]
pub fn sign_extend(raw: u64, bits: u32) -> i64 {
    let shift = 64 - bits;
    ((raw << shift) as i64) >> shift
}

/// Little-endian bit field `bit_len` long starting at absolute bit `start_bit` (bit 0 =
/// least significant bit of byte 0), for user-defined layouts. `None` if the frame is
/// too short.
#[inline]
pub fn le_bits(data: &[u8], start_bit: u32, bit_len: u32) -> Option<u64> {
    let end_bit = start_bit + bit_len;
    let last_byte = end_bit.div_ceil(8) as usize;
    if bit_len == 0 || bit_len > 64 || last_byte > data.len() {
        return None;
    }
    let first_byte = (start_bit / 8) as usize;
    let mut acc: u128 = 0;
    for (i, &b) in data[first_byte..last_byte].iter().enumerate() {
        acc |= u128::from(b) << (8 * i);
    }
    let shifted = acc >> (start_bit % 8);
    let mask = if bit_len == 64 {
        u128::from(u64::MAX)
    } else {
        (1u128 << bit_len) - 1
    };
    Some((shifted & mask) as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn j1939_rules_on_the_most_significant_byte() {
        assert_eq!(j1939(&[0x00, 0x7D], 0, 2, 1.0, 0.0), Signal::Value(32000.0));
        assert_eq!(j1939(&[0x00, 0xFF], 0, 2, 1.0, 0.0), Signal::NotAvailable);
        assert_eq!(j1939(&[0x12, 0xFE], 0, 2, 1.0, 0.0), Signal::Error);
        assert_eq!(j1939(&[0xFF, 0xFA], 0, 2, 1.0, 0.0), Signal::Value(64255.0));
        assert_eq!(j1939(&[0x00, 0xFB], 0, 2, 1.0, 0.0), Signal::NotAvailable);
        assert_eq!(j1939(&[0x00], 0, 2, 1.0, 0.0), Signal::Missing);
    }

    #[test]
    fn nmea2000_rules_on_the_whole_field() {
        assert_eq!(n2k_unsigned(&[0xFF, 0xFF], 0, 2, 1.0), Signal::NotAvailable);
        assert_eq!(n2k_unsigned(&[0xFE, 0xFF], 0, 2, 1.0), Signal::Error);
        assert_eq!(n2k_signed(&[0xFF, 0x7F], 0, 2, 1.0), Signal::NotAvailable);
        assert_eq!(n2k_signed(&[0xFE, 0x7F], 0, 2, 1.0), Signal::Error);
        // All ones in a signed field is −1, a value.
        assert_eq!(n2k_signed(&[0xFF, 0xFF], 0, 2, 1.0), Signal::Value(-1.0));
        assert_eq!(
            n2k_signed(&[0x00, 0x80], 0, 2, 1.0),
            Signal::Value(-32768.0)
        );
        assert_eq!(
            n2k_signed(&[0xFF, 0xFF, 0xFF, 0x7F], 0, 4, 1.0),
            Signal::NotAvailable
        );
        assert_eq!(
            n2k_unsigned(&[0xFF, 0xFF, 0xFF, 0xFF], 0, 4, 1.0),
            Signal::NotAvailable
        );
    }

    #[test]
    fn bit_fields_cross_byte_boundaries() {
        let d = [0b1010_0000, 0b0000_0101];
        assert_eq!(le_bits(&d, 5, 6), Some(0b101_101));
        assert_eq!(le_bits(&d, 0, 16), Some(0x05A0));
        assert_eq!(le_bits(&d, 9, 8), None);
        assert_eq!(le_bits(&[0xFF; 8], 0, 64), Some(u64::MAX));
    }

    #[test]
    fn fom_and_state_bits() {
        assert_eq!(Fom::from_bits(0), Fom::Functional);
        assert!(Fom::from_bits(1).usable());
        assert!(!Fom::from_bits(2).usable());
        assert_eq!(Fom::from_bits(3), Fom::NotAvailable);
        assert_eq!(State2::from_bits(2), State2::Error);
    }
}
