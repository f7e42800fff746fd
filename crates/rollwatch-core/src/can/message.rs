//! The built-in messages by PGN, as one enum, and their fields listed by name for tools
//! (`rollwatch decode`). Decoding allocates nothing.

use serde::Serialize;

use super::j1939::{self, J1939Id};
use super::nmea2000;
use super::signal::{Fom, Signal, State2};

/// A decoded built-in message.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "message", rename_all = "snake_case")]
pub enum Message {
    Ssi2(j1939::Ssi2),
    Ssi(j1939::Ssi),
    Ari(j1939::Ari),
    Accs(j1939::Accs),
    Vds(j1939::Vds),
    WheelSpeed(j1939::IsoSpeed),
    GroundSpeed(j1939::IsoSpeed),
    Ccvs1(j1939::Ccvs1),
    RearHitch(j1939::Hitch),
    FrontHitch(j1939::Hitch),
    VesselHeading(nmea2000::VesselHeading),
    RateOfTurn(nmea2000::RateOfTurn),
    Attitude(nmea2000::Attitude),
    CogSog(nmea2000::CogSog),
    VehiclePosition(j1939::VehiclePosition),
    PositionRapid(nmea2000::PositionRapid),
    GnssPosition(nmea2000::GnssPosition),
}

/// Which built-in message a PGN carries, without decoding it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
pub enum MessageKind {
    Ssi2,
    Ssi,
    Ari,
    Accs,
    Vds,
    WheelSpeed,
    GroundSpeed,
    Ccvs1,
    RearHitch,
    FrontHitch,
    VesselHeading,
    RateOfTurn,
    Attitude,
    CogSog,
    VehiclePosition,
    PositionRapid,
    /// A fast packet: [`MessageKind::decode`] takes the whole message, gathered by
    /// [`super::fast_packet::FastPacket`].
    GnssPosition,
}

impl MessageKind {
    pub const ALL: [MessageKind; 17] = [
        MessageKind::Ssi2,
        MessageKind::Ssi,
        MessageKind::Ari,
        MessageKind::Accs,
        MessageKind::Vds,
        MessageKind::WheelSpeed,
        MessageKind::GroundSpeed,
        MessageKind::Ccvs1,
        MessageKind::RearHitch,
        MessageKind::FrontHitch,
        MessageKind::VesselHeading,
        MessageKind::RateOfTurn,
        MessageKind::Attitude,
        MessageKind::CogSog,
        MessageKind::VehiclePosition,
        MessageKind::PositionRapid,
        MessageKind::GnssPosition,
    ];

    /// The built-in message of a PGN.
    #[inline]
    pub fn of_pgn(pgn: u32) -> Option<MessageKind> {
        Some(match pgn {
            j1939::PGN_SSI2 => MessageKind::Ssi2,
            j1939::PGN_SSI => MessageKind::Ssi,
            j1939::PGN_ARI => MessageKind::Ari,
            j1939::PGN_ACCS => MessageKind::Accs,
            j1939::PGN_VDS => MessageKind::Vds,
            j1939::PGN_WHEEL_SPEED => MessageKind::WheelSpeed,
            j1939::PGN_GROUND_SPEED => MessageKind::GroundSpeed,
            j1939::PGN_CCVS1 => MessageKind::Ccvs1,
            j1939::PGN_REAR_HITCH => MessageKind::RearHitch,
            j1939::PGN_FRONT_HITCH => MessageKind::FrontHitch,
            nmea2000::PGN_VESSEL_HEADING => MessageKind::VesselHeading,
            nmea2000::PGN_RATE_OF_TURN => MessageKind::RateOfTurn,
            nmea2000::PGN_ATTITUDE => MessageKind::Attitude,
            nmea2000::PGN_COG_SOG_RAPID => MessageKind::CogSog,
            j1939::PGN_VEHICLE_POSITION => MessageKind::VehiclePosition,
            nmea2000::PGN_POSITION_RAPID => MessageKind::PositionRapid,
            nmea2000::PGN_GNSS_POSITION => MessageKind::GnssPosition,
            _ => return None,
        })
    }

    pub fn pgn(self) -> u32 {
        match self {
            MessageKind::Ssi2 => j1939::PGN_SSI2,
            MessageKind::Ssi => j1939::PGN_SSI,
            MessageKind::Ari => j1939::PGN_ARI,
            MessageKind::Accs => j1939::PGN_ACCS,
            MessageKind::Vds => j1939::PGN_VDS,
            MessageKind::WheelSpeed => j1939::PGN_WHEEL_SPEED,
            MessageKind::GroundSpeed => j1939::PGN_GROUND_SPEED,
            MessageKind::Ccvs1 => j1939::PGN_CCVS1,
            MessageKind::RearHitch => j1939::PGN_REAR_HITCH,
            MessageKind::FrontHitch => j1939::PGN_FRONT_HITCH,
            MessageKind::VesselHeading => nmea2000::PGN_VESSEL_HEADING,
            MessageKind::RateOfTurn => nmea2000::PGN_RATE_OF_TURN,
            MessageKind::Attitude => nmea2000::PGN_ATTITUDE,
            MessageKind::CogSog => nmea2000::PGN_COG_SOG_RAPID,
            MessageKind::VehiclePosition => j1939::PGN_VEHICLE_POSITION,
            MessageKind::PositionRapid => nmea2000::PGN_POSITION_RAPID,
            MessageKind::GnssPosition => nmea2000::PGN_GNSS_POSITION,
        }
    }

    /// The name used in configurations and tool output.
    pub fn name(self) -> &'static str {
        match self {
            MessageKind::Ssi2 => "SSI2",
            MessageKind::Ssi => "SSI",
            MessageKind::Ari => "ARI",
            MessageKind::Accs => "ACCS",
            MessageKind::Vds => "VDS",
            MessageKind::WheelSpeed => "WBSD",
            MessageKind::GroundSpeed => "GBSD",
            MessageKind::Ccvs1 => "CCVS1",
            MessageKind::RearHitch => "RHS",
            MessageKind::FrontHitch => "FHS",
            MessageKind::VesselHeading => "N2K_127250",
            MessageKind::RateOfTurn => "N2K_127251",
            MessageKind::Attitude => "N2K_127257",
            MessageKind::CogSog => "N2K_129026",
            MessageKind::VehiclePosition => "VP",
            MessageKind::PositionRapid => "N2K_129025",
            MessageKind::GnssPosition => "N2K_129029",
        }
    }

    /// Looks a message up by its configuration name (case-insensitive) or its PGN.
    pub fn by_name(name: &str) -> Option<MessageKind> {
        MessageKind::ALL.into_iter().find(|k| {
            k.name().eq_ignore_ascii_case(name) || name.parse::<u32>().ok() == Some(k.pgn())
        })
    }

    /// A message of more than one frame (NMEA 2000 fast packet).
    pub fn is_fast_packet(self) -> bool {
        matches!(self, MessageKind::GnssPosition)
    }

    /// Decodes a payload of this message.
    #[inline]
    pub fn decode(self, d: &[u8]) -> Message {
        match self {
            MessageKind::Ssi2 => Message::Ssi2(j1939::decode_ssi2(d)),
            MessageKind::Ssi => Message::Ssi(j1939::decode_ssi(d)),
            MessageKind::Ari => Message::Ari(j1939::decode_ari(d)),
            MessageKind::Accs => Message::Accs(j1939::decode_accs(d)),
            MessageKind::Vds => Message::Vds(j1939::decode_vds(d)),
            MessageKind::WheelSpeed => Message::WheelSpeed(j1939::decode_iso_speed(d)),
            MessageKind::GroundSpeed => Message::GroundSpeed(j1939::decode_iso_speed(d)),
            MessageKind::Ccvs1 => Message::Ccvs1(j1939::decode_ccvs1(d)),
            MessageKind::RearHitch => Message::RearHitch(j1939::decode_hitch(d)),
            MessageKind::FrontHitch => Message::FrontHitch(j1939::decode_hitch(d)),
            MessageKind::VesselHeading => {
                Message::VesselHeading(nmea2000::decode_vessel_heading(d))
            }
            MessageKind::RateOfTurn => Message::RateOfTurn(nmea2000::decode_rate_of_turn(d)),
            MessageKind::Attitude => Message::Attitude(nmea2000::decode_attitude(d)),
            MessageKind::CogSog => Message::CogSog(nmea2000::decode_cog_sog(d)),
            MessageKind::VehiclePosition => {
                Message::VehiclePosition(j1939::decode_vehicle_position(d))
            }
            MessageKind::PositionRapid => {
                Message::PositionRapid(nmea2000::decode_position_rapid(d))
            }
            MessageKind::GnssPosition => Message::GnssPosition(nmea2000::decode_gnss_position(d)),
        }
    }
}

/// Decodes a 29-bit frame if its PGN is a built-in message.
#[inline]
pub fn decode(id: &J1939Id, payload: &[u8]) -> Option<Message> {
    MessageKind::of_pgn(id.pgn).map(|k| k.decode(payload))
}

/// A field's value as a tool shows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FieldValue {
    Number(Signal),
    /// A status word (FOM, direction, reference …); `None` if the frame is too short.
    Word(Option<&'static str>),
    /// Raw bits carried uninterpreted.
    Raw(Option<u8>),
}

/// A named field of a decoded message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Field {
    pub name: &'static str,
    pub value: FieldValue,
}

fn num(name: &'static str, s: Signal) -> Field {
    Field {
        name,
        value: FieldValue::Number(s),
    }
}

fn fom(name: &'static str, f: Option<Fom>) -> Field {
    Field {
        name,
        value: FieldValue::Word(f.map(|f| match f {
            Fom::Functional => "functional",
            Fom::Degraded => "degraded",
            Fom::Error => "error",
            Fom::NotAvailable => "not available",
        })),
    }
}

fn word<T: Serialize>(name: &'static str, v: Option<T>, f: fn(T) -> &'static str) -> Field {
    Field {
        name,
        value: FieldValue::Word(v.map(f)),
    }
}

fn raw(name: &'static str, v: Option<u8>) -> Field {
    Field {
        name,
        value: FieldValue::Raw(v),
    }
}

fn state(s: State2) -> &'static str {
    match s {
        State2::Off => "off",
        State2::On => "on",
        State2::Error => "error",
        State2::NotAvailable => "not available",
    }
}

fn reference(r: nmea2000::HeadingReference) -> &'static str {
    match r {
        nmea2000::HeadingReference::True => "true north",
        nmea2000::HeadingReference::Magnetic => "magnetic",
        nmea2000::HeadingReference::Error => "error",
        nmea2000::HeadingReference::NotAvailable => "not available",
    }
}

fn direction(d: j1939::Direction) -> &'static str {
    match d {
        j1939::Direction::Reverse => "reverse",
        j1939::Direction::Forward => "forward",
        j1939::Direction::Error => "error",
        j1939::Direction::NotAvailable => "not available",
    }
}

impl Message {
    pub fn kind(&self) -> MessageKind {
        match self {
            Message::Ssi2(_) => MessageKind::Ssi2,
            Message::Ssi(_) => MessageKind::Ssi,
            Message::Ari(_) => MessageKind::Ari,
            Message::Accs(_) => MessageKind::Accs,
            Message::Vds(_) => MessageKind::Vds,
            Message::WheelSpeed(_) => MessageKind::WheelSpeed,
            Message::GroundSpeed(_) => MessageKind::GroundSpeed,
            Message::Ccvs1(_) => MessageKind::Ccvs1,
            Message::RearHitch(_) => MessageKind::RearHitch,
            Message::FrontHitch(_) => MessageKind::FrontHitch,
            Message::VesselHeading(_) => MessageKind::VesselHeading,
            Message::RateOfTurn(_) => MessageKind::RateOfTurn,
            Message::Attitude(_) => MessageKind::Attitude,
            Message::CogSog(_) => MessageKind::CogSog,
            Message::VehiclePosition(_) => MessageKind::VehiclePosition,
            Message::PositionRapid(_) => MessageKind::PositionRapid,
            Message::GnssPosition(_) => MessageKind::GnssPosition,
        }
    }

    /// Every field by name, in frame order, for display.
    pub fn fields(&self) -> heapless::Vec<Field, 10> {
        let mut v = heapless::Vec::new();
        let mut push = |f: Field| {
            let _ = v.push(f);
        };
        match self {
            Message::Ssi2(m) => {
                push(num("pitch_deg", m.pitch_deg));
                push(num("roll_deg", m.roll_deg));
                push(raw("pitch_compensation_raw", m.pitch_compensation_raw));
                push(fom("pitch_fom", m.pitch_fom));
                push(raw("roll_compensation_raw", m.roll_compensation_raw));
                push(fom("roll_fom", m.roll_fom));
                push(num("latency_ms", m.latency_ms));
            }
            Message::Ssi(m) => {
                push(num("pitch_deg", m.pitch_deg));
                push(num("roll_deg", m.roll_deg));
                push(num("pitch_rate_dps", m.pitch_rate_dps));
                push(fom("pitch_fom", m.pitch_fom));
                push(fom("roll_fom", m.roll_fom));
                push(fom("pitch_rate_fom", m.pitch_rate_fom));
                push(raw("compensation_raw", m.compensation_raw));
                push(num("latency_ms", m.latency_ms));
            }
            Message::Ari(m) => {
                push(num("pitch_rate_dps", m.pitch_rate_dps));
                push(num("roll_rate_dps", m.roll_rate_dps));
                push(num("yaw_rate_dps", m.yaw_rate_dps));
                push(fom("pitch_rate_fom", m.pitch_rate_fom));
                push(fom("roll_rate_fom", m.roll_rate_fom));
                push(fom("yaw_rate_fom", m.yaw_rate_fom));
                push(num("latency_ms", m.latency_ms));
            }
            Message::Accs(m) => {
                push(num("lateral_mps2", m.lateral_mps2));
                push(num("longitudinal_mps2", m.longitudinal_mps2));
                push(num("vertical_mps2", m.vertical_mps2));
                push(fom("lateral_fom", m.lateral_fom));
                push(fom("longitudinal_fom", m.longitudinal_fom));
                push(fom("vertical_fom", m.vertical_fom));
                push(num("latency_ms", m.latency_ms));
            }
            Message::Vds(m) => {
                push(num("bearing_deg", m.bearing_deg));
                push(num("speed_mps", m.speed_mps));
                push(num("pitch_deg", m.pitch_deg));
                push(num("altitude_m", m.altitude_m));
            }
            Message::WheelSpeed(m) | Message::GroundSpeed(m) => {
                push(num("speed_mps", m.speed_mps));
                push(num("distance_m", m.distance_m));
                push(word("direction", m.direction, direction));
            }
            Message::Ccvs1(m) => push(num("wheel_speed_mps", m.wheel_speed_mps)),
            Message::RearHitch(m) | Message::FrontHitch(m) => {
                push(num("position_pct", m.position_pct));
                push(word("in_work", m.in_work, state));
            }
            Message::VesselHeading(m) => {
                push(raw("sid", m.sid));
                push(num("heading_rad", m.heading_rad));
                push(num("deviation_rad", m.deviation_rad));
                push(num("variation_rad", m.variation_rad));
                push(word("reference", m.reference, reference));
            }
            Message::RateOfTurn(m) => {
                push(raw("sid", m.sid));
                push(num("rate_rps", m.rate_rps));
            }
            Message::Attitude(m) => {
                push(raw("sid", m.sid));
                push(num("yaw_rad", m.yaw_rad));
                push(num("pitch_rad", m.pitch_rad));
                push(num("roll_rad", m.roll_rad));
            }
            Message::CogSog(m) => {
                push(raw("sid", m.sid));
                push(word("cog_reference", m.cog_reference, reference));
                push(num("cog_rad", m.cog_rad));
                push(num("sog_mps", m.sog_mps));
            }
            Message::VehiclePosition(m) => {
                push(num("latitude_deg", m.latitude_deg));
                push(num("longitude_deg", m.longitude_deg));
            }
            Message::PositionRapid(m) => {
                push(num("latitude_deg", m.latitude_deg));
                push(num("longitude_deg", m.longitude_deg));
            }
            Message::GnssPosition(m) => {
                push(raw("sid", m.sid));
                push(num("date_days", m.date_days));
                push(num("time_s", m.time_s));
                push(num("latitude_deg", m.latitude_deg));
                push(num("longitude_deg", m.longitude_deg));
                push(num("altitude_m", m.altitude_m));
                push(word("method", m.method, nmea2000::GnssMethod::name));
                push(raw("satellites", m.satellites));
                push(num("hdop", m.hdop));
            }
        }
        v
    }
}
