//! Sensor profiles: which device (source address) provides which quantity, in which
//! message layout, with which axis mapping. Built from the configuration's `[[sensor]]`
//! and `[[can_layout]]` tables (see `config.rs`); turns a decoded payload into a
//! [`Reading`] in the body frame (ISO 8855: x forward, y left, z up).

use alloc::string::String;
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use super::message::{Message, MessageKind};
use super::nmea2000::{GnssMethod, HeadingReference};
use super::signal::{Fom, Signal, le_bits, sign_extend};

/// What a sensor provides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    Inclination,
    Acceleration,
    AngularRate,
    Heading,
    Speed,
    Hitch,
    /// The fill of an implement's tank or hopper, 0–100 % (a `[[can_layout]]`: tank
    /// level sensors are proprietary).
    FillLevel,
    /// Where the tractor is (GNSS): kept for the event recorder and the alarm, not used
    /// by the estimator.
    Position,
}

impl Role {
    pub const ALL: [Role; 8] = [
        Role::Inclination,
        Role::Acceleration,
        Role::AngularRate,
        Role::Heading,
        Role::Speed,
        Role::Hitch,
        Role::FillLevel,
        Role::Position,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Role::Inclination => "inclination",
            Role::Acceleration => "acceleration",
            Role::AngularRate => "angular_rate",
            Role::Heading => "heading",
            Role::Speed => "speed",
            Role::Hitch => "hitch",
            Role::FillLevel => "fill_level",
            Role::Position => "position",
        }
    }

    pub fn by_name(s: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == s)
    }

    /// The built-in messages that can serve this role.
    pub fn builtin_messages(self) -> &'static [MessageKind] {
        use MessageKind as M;
        match self {
            Role::Inclination => &[M::Ssi2, M::Ssi, M::Attitude],
            Role::Acceleration => &[M::Accs],
            Role::AngularRate => &[M::Ari, M::RateOfTurn],
            Role::Heading => &[M::VesselHeading, M::Vds, M::CogSog],
            Role::Speed => &[M::WheelSpeed, M::GroundSpeed, M::Ccvs1, M::Vds, M::CogSog],
            Role::Hitch => &[M::RearHitch, M::FrontHitch],
            Role::FillLevel => &[],
            Role::Position => &[M::PositionRapid, M::GnssPosition, M::VehiclePosition],
        }
    }

    /// The quantities a user-defined layout may provide for this role.
    pub fn quantities(self) -> &'static [Quantity] {
        use Quantity as Q;
        match self {
            Role::Inclination => &[Q::PitchDeg, Q::RollDeg],
            Role::Acceleration => &[Q::XMps2, Q::YMps2, Q::ZMps2],
            Role::AngularRate => &[Q::XDps, Q::YDps, Q::ZDps],
            Role::Heading => &[Q::HeadingDeg],
            Role::Speed => &[Q::SpeedMps],
            Role::Hitch => &[Q::PositionPct],
            Role::FillLevel => &[Q::FillPct],
            Role::Position => &[Q::LatitudeDeg, Q::LongitudeDeg],
        }
    }
}

/// A quantity of a user-defined layout, in the sensor's own axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    PitchDeg,
    RollDeg,
    XMps2,
    YMps2,
    ZMps2,
    XDps,
    YDps,
    ZDps,
    HeadingDeg,
    SpeedMps,
    PositionPct,
    FillPct,
    LatitudeDeg,
    LongitudeDeg,
}

impl Quantity {
    pub const ALL: [Quantity; 14] = [
        Quantity::PitchDeg,
        Quantity::RollDeg,
        Quantity::XMps2,
        Quantity::YMps2,
        Quantity::ZMps2,
        Quantity::XDps,
        Quantity::YDps,
        Quantity::ZDps,
        Quantity::HeadingDeg,
        Quantity::SpeedMps,
        Quantity::PositionPct,
        Quantity::FillPct,
        Quantity::LatitudeDeg,
        Quantity::LongitudeDeg,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Quantity::PitchDeg => "pitch_deg",
            Quantity::RollDeg => "roll_deg",
            Quantity::XMps2 => "x_mps2",
            Quantity::YMps2 => "y_mps2",
            Quantity::ZMps2 => "z_mps2",
            Quantity::XDps => "x_dps",
            Quantity::YDps => "y_dps",
            Quantity::ZDps => "z_dps",
            Quantity::HeadingDeg => "heading_deg",
            Quantity::SpeedMps => "speed_mps",
            Quantity::PositionPct => "position_pct",
            Quantity::FillPct => "fill_pct",
            Quantity::LatitudeDeg => "latitude_deg",
            Quantity::LongitudeDeg => "longitude_deg",
        }
    }

    pub fn by_name(s: &str) -> Option<Quantity> {
        Quantity::ALL.into_iter().find(|q| q.name() == s)
    }
}

/// How "not available" is marked in a user-defined field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NotAvailableRule {
    /// Unsigned fields: most significant byte 0xFF not available, 0xFE error,
    /// 0xFB–0xFD not a value (fields of 8 bits or more); 2-bit style all-ones for
    /// shorter fields.
    J1939,
    /// Most positive value not available, one less error.
    Nmea2000,
    /// Every raw value is a number.
    None,
}

/// One signal of a user-defined layout: little-endian bits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CustomSignal {
    pub quantity: Quantity,
    /// Bit 0 = least significant bit of byte 0.
    pub start_bit: u32,
    pub bit_length: u32,
    pub signed: bool,
    pub scale: f64,
    pub offset: f64,
    pub not_available: NotAvailableRule,
}

impl CustomSignal {
    /// Extracts and scales the signal.
    #[inline]
    pub fn decode(&self, data: &[u8]) -> Signal {
        let Some(raw) = le_bits(data, self.start_bit, self.bit_length) else {
            return Signal::Missing;
        };
        let bits = self.bit_length;
        let value = if self.signed {
            sign_extend(raw, bits) as f64
        } else {
            raw as f64
        };
        match self.not_available {
            NotAvailableRule::None => {}
            NotAvailableRule::J1939 if !self.signed => {
                if bits >= 8 {
                    let msb = (raw >> (bits - 8)) as u8;
                    match msb {
                        0xFF => return Signal::NotAvailable,
                        0xFE => return Signal::Error,
                        0xFB..=0xFD => return Signal::NotAvailable,
                        _ => {}
                    }
                } else {
                    let max = (1u64 << bits) - 1;
                    if raw == max {
                        return Signal::NotAvailable;
                    }
                    if bits == 2 && raw == 2 {
                        return Signal::Error;
                    }
                }
            }
            NotAvailableRule::J1939 | NotAvailableRule::Nmea2000 => {
                let max = if self.signed {
                    (1i128 << (bits - 1)) - 1
                } else {
                    (1i128 << bits) - 1
                };
                let v = if self.signed {
                    i128::from(sign_extend(raw, bits))
                } else {
                    i128::from(raw)
                };
                if v == max {
                    return Signal::NotAvailable;
                }
                if v == max - 1 {
                    return Signal::Error;
                }
            }
        }
        Signal::Value(value * self.scale + self.offset)
    }
}

/// A user-defined message layout (e.g. an inclinometer on Proprietary B).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CustomLayout {
    pub name: String,
    pub pgn: u32,
    pub signals: Vec<CustomSignal>,
}

/// The message layout a sensor speaks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Layout {
    Builtin(MessageKind),
    Custom(CustomLayout),
}

impl Layout {
    pub fn pgn(&self) -> u32 {
        match self {
            Layout::Builtin(k) => k.pgn(),
            Layout::Custom(c) => c.pgn,
        }
    }

    pub fn name(&self) -> &str {
        match self {
            Layout::Builtin(k) => k.name(),
            Layout::Custom(c) => &c.name,
        }
    }
}

/// A signed permutation from the sensor's axes to the body axes: sensor axis i is body
/// axis `to[i]` times `sign[i]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AxisMap {
    pub to: [usize; 3],
    pub sign: [f64; 3],
}

impl AxisMap {
    pub const IDENTITY: AxisMap = AxisMap {
        to: [0, 1, 2],
        sign: [1.0, 1.0, 1.0],
    };
    /// NMEA 2000 and SAE J670 sensors: x forward, y right, z down.
    pub const X_FORWARD_Y_RIGHT_Z_DOWN: AxisMap = AxisMap {
        to: [0, 1, 2],
        sign: [1.0, -1.0, -1.0],
    };

    /// Parses `["+x", "-y", "+z"]` (sensor X, Y, Z → body axes); `None` unless it is a
    /// signed permutation.
    pub fn parse(axes: &[String]) -> Option<AxisMap> {
        if axes.len() != 3 {
            return None;
        }
        let mut to = [0usize; 3];
        let mut sign = [0f64; 3];
        for (i, a) in axes.iter().enumerate() {
            let a = a.trim();
            let (s, axis) = match a.as_bytes() {
                [b'+', c] => (1.0, *c),
                [b'-', c] => (-1.0, *c),
                [c] => (1.0, *c),
                _ => return None,
            };
            to[i] = match axis {
                b'x' | b'X' => 0,
                b'y' | b'Y' => 1,
                b'z' | b'Z' => 2,
                _ => return None,
            };
            sign[i] = s;
        }
        let mut seen = [false; 3];
        for &t in &to {
            if seen[t] {
                return None;
            }
            seen[t] = true;
        }
        Some(AxisMap { to, sign })
    }

    /// Determinant of the mapping: −1 for a left-handed sensor.
    pub fn determinant(&self) -> f64 {
        let parity = match self.to {
            [0, 1, 2] | [1, 2, 0] | [2, 0, 1] => 1.0,
            _ => -1.0,
        };
        parity * self.sign[0] * self.sign[1] * self.sign[2]
    }

    /// A vector (force, acceleration) from sensor to body axes.
    #[inline]
    pub fn vector(&self, v: [Option<f64>; 3]) -> [Option<f64>; 3] {
        let mut out = [None; 3];
        for i in 0..3 {
            out[self.to[i]] = v[i].map(|x| x * self.sign[i]);
        }
        out
    }

    /// An axial vector (angular rate, tilt angles about the axes): like a vector, times
    /// the determinant.
    #[inline]
    pub fn axial(&self, v: [Option<f64>; 3]) -> [Option<f64>; 3] {
        let d = self.determinant();
        self.vector(v).map(|c| c.map(|x| x * d))
    }
}

/// How an inclinometer reports its two angles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleConvention {
    /// Euler angles: pitch, then roll about the pitched x axis.
    Euler,
    /// Two independent tilts, each of one axis against the horizontal.
    PerAxis,
}

/// What an inclinometer's angles describe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InclinationReference {
    /// Gravity alone: the sensor compensates its own accelerations (gyro-aided).
    Gravity,
    /// The specific force: a pendulum or plain accelerometer sensor, which in a turn
    /// tilts toward the outside like a plumb line.
    SpecificForce,
}

/// One configured sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorProfile {
    pub name: String,
    pub role: Role,
    pub source_address: u8,
    pub layout: Layout,
    pub axes: AxisMap,
    pub angle_convention: AngleConvention,
    /// Residual mounting misalignment after the axis mapping: roll, pitch, yaw (deg,
    /// applied as R = Rz(yaw)·Ry(pitch)·Rx(roll), sensor → body). Found by
    /// `rollwatch calibrate`.
    pub mounting_rpy_deg: [f64; 3],
    pub inclination_reference: InclinationReference,
}

impl SensorProfile {
    /// A hitch sensor of the front hitch (FHS); every other hitch sensor reads the rear.
    pub fn is_front_hitch(&self) -> bool {
        matches!(self.layout, Layout::Builtin(MessageKind::FrontHitch))
    }
}

/// A sensor's reading in the body frame, with validity. `None` fields were not
/// available, in error, missing from the frame, or flagged unusable by their FOM.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "reading", rename_all = "snake_case")]
pub enum Reading {
    Inclination {
        /// Rotation about body y (positive: nose down, ISO 8855).
        pitch_deg: Option<f64>,
        /// Rotation about body x (positive: right side down).
        roll_deg: Option<f64>,
        convention: AngleConvention,
        degraded: bool,
    },
    SpecificForce {
        /// Body x, y, z, m/s².
        mps2: [Option<f64>; 3],
        degraded: bool,
    },
    AngularRate {
        /// About body x, y, z, deg/s.
        dps: [Option<f64>; 3],
        degraded: bool,
    },
    Heading {
        /// Clockwise from north, degrees.
        deg: Option<f64>,
        magnetic: Option<bool>,
    },
    Speed {
        /// Ground or wheel speed, m/s (never negative; see `forward`).
        mps: Option<f64>,
        forward: Option<bool>,
    },
    Hitch {
        /// 0 % fully lowered, 100 % fully raised.
        position_pct: Option<f64>,
        in_work: Option<bool>,
        /// The front hitch (FHS); else the rear one (RHS, and every `[[can_layout]]`).
        front: bool,
    },
    FillLevel {
        /// 0 % empty, 100 % full.
        pct: Option<f64>,
    },
    Position {
        /// WGS 84, north positive; `None` with no fix or out of range.
        latitude_deg: Option<f64>,
        /// East positive.
        longitude_deg: Option<f64>,
        /// How the fix was made, when the message says (129029); `None` for the
        /// messages that do not.
        method: Option<GnssMethod>,
    },
}

/// Tally of what a reading had to drop.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadingQuality {
    /// Fields marked not available or error by the sender.
    pub not_available: u8,
    /// Fields the frame was too short for.
    pub missing: u8,
    /// Fields dropped because their FOM said error / not available.
    pub fom_rejected: u8,
}

struct Gate {
    q: ReadingQuality,
    degraded: bool,
}

impl Gate {
    fn new() -> Gate {
        Gate {
            q: ReadingQuality::default(),
            degraded: false,
        }
    }

    /// The value of a signal if it and its FOM allow.
    fn take(&mut self, s: Signal, fom: Option<Fom>) -> Option<f64> {
        match s {
            Signal::Value(v) => match fom {
                Some(f) if !f.usable() => {
                    self.q.fom_rejected += 1;
                    None
                }
                Some(Fom::Degraded) => {
                    self.degraded = true;
                    Some(v)
                }
                _ => Some(v),
            },
            Signal::NotAvailable | Signal::Error => {
                self.q.not_available += 1;
                None
            }
            Signal::Missing => {
                self.q.missing += 1;
                None
            }
        }
    }
}

impl SensorProfile {
    /// Turns one payload of this sensor's layout into a body-frame reading.
    pub fn read(&self, payload: &[u8]) -> (Option<Reading>, ReadingQuality) {
        let mut g = Gate::new();
        let r = match &self.layout {
            Layout::Builtin(kind) => self.read_builtin(kind.decode(payload), &mut g),
            Layout::Custom(layout) => self.read_custom(layout, payload, &mut g),
        };
        (r, g.q)
    }

    fn read_builtin(&self, m: Message, g: &mut Gate) -> Option<Reading> {
        let ax = &self.axes;
        Some(match (self.role, m) {
            (Role::Inclination, Message::Ssi2(s)) => self.inclination(
                g.take(s.pitch_deg, s.pitch_fom),
                g.take(s.roll_deg, s.roll_fom),
                g,
            ),
            (Role::Inclination, Message::Ssi(s)) => self.inclination(
                g.take(s.pitch_deg, s.pitch_fom),
                g.take(s.roll_deg, s.roll_fom),
                g,
            ),
            (Role::Inclination, Message::Attitude(a)) => self.inclination(
                g.take(a.pitch_rad, None).map(f64::to_degrees),
                g.take(a.roll_rad, None).map(f64::to_degrees),
                g,
            ),
            (Role::Acceleration, Message::Accs(a)) => {
                let sensor = [
                    g.take(a.longitudinal_mps2, a.longitudinal_fom),
                    g.take(a.lateral_mps2, a.lateral_fom),
                    g.take(a.vertical_mps2, a.vertical_fom),
                ];
                Reading::SpecificForce {
                    mps2: ax.vector(sensor),
                    degraded: g.degraded,
                }
            }
            (Role::AngularRate, Message::Ari(a)) => {
                // ARI: pitch rate about y, roll rate about x, yaw rate about z.
                let sensor = [
                    g.take(a.roll_rate_dps, a.roll_rate_fom),
                    g.take(a.pitch_rate_dps, a.pitch_rate_fom),
                    g.take(a.yaw_rate_dps, a.yaw_rate_fom),
                ];
                Reading::AngularRate {
                    dps: ax.axial(sensor),
                    degraded: g.degraded,
                }
            }
            (Role::AngularRate, Message::RateOfTurn(r)) => Reading::AngularRate {
                dps: ax.axial([None, None, g.take(r.rate_rps, None).map(f64::to_degrees)]),
                degraded: false,
            },
            (Role::Heading, Message::VesselHeading(h)) => Reading::Heading {
                deg: g.take(h.heading_rad, None).map(f64::to_degrees),
                magnetic: reference_is_magnetic(h.reference),
            },
            (Role::Heading, Message::Vds(v)) => Reading::Heading {
                deg: g.take(v.bearing_deg, None),
                magnetic: Some(false),
            },
            (Role::Heading, Message::CogSog(c)) => Reading::Heading {
                deg: g.take(c.cog_rad, None).map(f64::to_degrees),
                magnetic: reference_is_magnetic(c.cog_reference),
            },
            (Role::Speed, Message::WheelSpeed(s) | Message::GroundSpeed(s)) => Reading::Speed {
                mps: g.take(s.speed_mps, None),
                forward: s.direction.and_then(|d| match d {
                    super::j1939::Direction::Forward => Some(true),
                    super::j1939::Direction::Reverse => Some(false),
                    _ => None,
                }),
            },
            (Role::Speed, Message::Ccvs1(c)) => Reading::Speed {
                mps: g.take(c.wheel_speed_mps, None),
                forward: None,
            },
            (Role::Speed, Message::Vds(v)) => Reading::Speed {
                mps: g.take(v.speed_mps, None),
                forward: None,
            },
            (Role::Speed, Message::CogSog(c)) => Reading::Speed {
                mps: g.take(c.sog_mps, None),
                forward: None,
            },
            (Role::Hitch, Message::RearHitch(h) | Message::FrontHitch(h)) => Reading::Hitch {
                position_pct: g.take(h.position_pct, None),
                in_work: h.in_work.and_then(|s| match s {
                    super::signal::State2::On => Some(true),
                    super::signal::State2::Off => Some(false),
                    _ => None,
                }),
                front: matches!(m, Message::FrontHitch(_)),
            },
            (Role::Position, Message::PositionRapid(p)) => {
                let (lat, lon) = (g.take(p.latitude_deg, None), g.take(p.longitude_deg, None));
                position(g, lat, lon, None)
            }
            (Role::Position, Message::VehiclePosition(p)) => {
                let (lat, lon) = (g.take(p.latitude_deg, None), g.take(p.longitude_deg, None));
                position(g, lat, lon, None)
            }
            (Role::Position, Message::GnssPosition(p)) => {
                let (lat, lon) = (g.take(p.latitude_deg, None), g.take(p.longitude_deg, None));
                position(g, lat, lon, p.method)
            }
            // Configuration validation pairs roles with compatible messages.
            _ => return None,
        })
    }

    fn inclination(&self, pitch: Option<f64>, roll: Option<f64>, g: &Gate) -> Reading {
        // (roll about x, pitch about y) as an axial vector.
        let body = self.axes.axial([roll, pitch, None]);
        Reading::Inclination {
            pitch_deg: body[1],
            roll_deg: body[0],
            convention: self.angle_convention,
            degraded: g.degraded,
        }
    }

    fn read_custom(&self, layout: &CustomLayout, payload: &[u8], g: &mut Gate) -> Option<Reading> {
        let mut get = |q: Quantity| -> Option<f64> {
            layout
                .signals
                .iter()
                .find(|s| s.quantity == q)
                .and_then(|s| g.take(s.decode(payload), None))
        };
        Some(match self.role {
            Role::Inclination => {
                let (p, r) = (get(Quantity::PitchDeg), get(Quantity::RollDeg));
                let body = self.axes.axial([r, p, None]);
                Reading::Inclination {
                    pitch_deg: body[1],
                    roll_deg: body[0],
                    convention: self.angle_convention,
                    degraded: false,
                }
            }
            Role::Acceleration => Reading::SpecificForce {
                mps2: self.axes.vector([
                    get(Quantity::XMps2),
                    get(Quantity::YMps2),
                    get(Quantity::ZMps2),
                ]),
                degraded: false,
            },
            Role::AngularRate => Reading::AngularRate {
                dps: self.axes.axial([
                    get(Quantity::XDps),
                    get(Quantity::YDps),
                    get(Quantity::ZDps),
                ]),
                degraded: false,
            },
            Role::Heading => Reading::Heading {
                deg: get(Quantity::HeadingDeg),
                magnetic: None,
            },
            Role::Speed => Reading::Speed {
                mps: get(Quantity::SpeedMps),
                forward: None,
            },
            Role::Hitch => Reading::Hitch {
                position_pct: get(Quantity::PositionPct),
                in_work: None,
                front: false,
            },
            Role::FillLevel => Reading::FillLevel {
                pct: get(Quantity::FillPct),
            },
            Role::Position => {
                let (lat, lon) = (get(Quantity::LatitudeDeg), get(Quantity::LongitudeDeg));
                position(g, lat, lon, None)
            }
        })
    }
}

/// A position reading: both coordinates or neither, each in its range, and only from a
/// fix when the message says how it was made (no fix, dead reckoning: not a place).
fn position(
    g: &mut Gate,
    lat: Option<f64>,
    lon: Option<f64>,
    method: Option<GnssMethod>,
) -> Reading {
    let mut in_range = |v: Option<f64>, limit: f64| match v {
        Some(x) if x.abs() > limit => {
            g.q.not_available += 1;
            None
        }
        v => v,
    };
    let (lat, lon) = (in_range(lat, 90.0), in_range(lon, 180.0));
    let fix = method.is_none_or(GnssMethod::is_fix);
    if !fix {
        g.q.not_available += 1;
    }
    let usable = fix && lat.is_some() && lon.is_some();
    Reading::Position {
        latitude_deg: lat.filter(|_| usable),
        longitude_deg: lon.filter(|_| usable),
        method,
    }
}

fn reference_is_magnetic(r: Option<HeadingReference>) -> Option<bool> {
    match r? {
        HeadingReference::True => Some(false),
        HeadingReference::Magnetic => Some(true),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_map_parses_signed_permutations_only() {
        let m = AxisMap::parse(&["+x".into(), "-y".into(), "-z".into()]).unwrap();
        assert_eq!(m, AxisMap::X_FORWARD_Y_RIGHT_Z_DOWN);
        assert_eq!(m.determinant(), 1.0);
        assert!(AxisMap::parse(&["+x".into(), "+x".into(), "+z".into()]).is_none());
        assert!(AxisMap::parse(&["+x".into(), "+y".into()]).is_none());
        assert!(AxisMap::parse(&["+x".into(), "+y".into(), "+w".into()]).is_none());
        let left = AxisMap::parse(&["+x".into(), "-y".into(), "+z".into()]).unwrap();
        assert_eq!(left.determinant(), -1.0);
        let swap = AxisMap::parse(&["y".into(), "x".into(), "-z".into()]).unwrap();
        assert_eq!(swap.determinant(), 1.0);
    }

    #[test]
    fn j670_sensor_pitch_nose_up_becomes_iso_pitch_nose_down_negative() {
        // SAE J670 (z down): positive pitch = nose up. ISO 8855 (z up): positive pitch
        // about +y (left) = nose down. So +5° J670 pitch is −5° body pitch; roll keeps
        // its sign (right side down in both).
        let m = AxisMap::X_FORWARD_Y_RIGHT_Z_DOWN;
        let b = m.axial([Some(3.0), Some(5.0), None]);
        assert_eq!(b, [Some(3.0), Some(-5.0), None]);
    }

    #[test]
    fn custom_signal_not_available_rules() {
        let s = CustomSignal {
            quantity: Quantity::PitchDeg,
            start_bit: 0,
            bit_length: 16,
            signed: true,
            scale: 0.01,
            offset: 0.0,
            not_available: NotAvailableRule::Nmea2000,
        };
        assert_eq!(s.decode(&[0x10, 0x27]), Signal::Value(100.0));
        assert_eq!(s.decode(&[0xF0, 0xD8]), Signal::Value(-100.0));
        assert_eq!(s.decode(&[0xFF, 0x7F]), Signal::NotAvailable);
        assert_eq!(s.decode(&[0xFF]), Signal::Missing);
        let u = CustomSignal {
            signed: false,
            not_available: NotAvailableRule::J1939,
            ..s
        };
        assert_eq!(u.decode(&[0x00, 0xFF]), Signal::NotAvailable);
        assert_eq!(u.decode(&[0x00, 0xFE]), Signal::Error);
        let none = CustomSignal {
            not_available: NotAvailableRule::None,
            ..u
        };
        assert_eq!(none.decode(&[0xFF, 0xFF]), Signal::Value(655.35));
    }
}
