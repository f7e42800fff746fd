//! The `[[can_layout]]` and `[[sensor]]` tables: message layouts and the sensors on the
//! bus, each checked against the others (ids, addresses, kinds, axes).

use toml::Spanned;

use rollwatch_core::can::input::MAX_SENSORS;
use rollwatch_core::can::message::MessageKind;
use rollwatch_core::can::profile::{
    AngleConvention, AxisMap, CustomLayout, CustomSignal, InclinationReference, Layout,
    NotAvailableRule, Quantity, Role, SensorProfile,
};

use super::check::check_name;
use super::error::{ConfigError, Locator};
use super::raw::*;

pub(super) fn validate_layouts(
    raw: &[Spanned<RawLayout>],
    locate: &Locator<'_>,
) -> Result<Vec<CustomLayout>, ConfigError> {
    let mut out: Vec<CustomLayout> = Vec::new();
    let mut errors = Vec::new();
    for l in raw {
        let one = (|| -> Result<CustomLayout, ConfigError> {
            let l = l.get_ref();
            let name = l.name.get_ref().trim().to_string();
            check_name(locate, l.name.span(), "can_layout.name", &name)?;
            if name.is_empty() || MessageKind::by_name(&name).is_some() {
                return Err(locate.at(
                    l.name.span(),
                    "can_layout.name",
                    format!("\"{name}\": must be non-empty and not the name of a built-in message"),
                ));
            }
            if out.iter().any(|o| o.name == name) {
                return Err(locate.at(
                    l.name.span(),
                    "can_layout.name",
                    format!("\"{name}\": two layouts have this name"),
                ));
            }
            let pgn = *l.pgn.get_ref();
            let pf = (pgn >> 8) & 0xFF;
            if !(0..=0x3FFFF).contains(&pgn) || (pf < 240 && pgn & 0xFF != 0) {
                return Err(locate.at(
                    l.pgn.span(),
                    "can_layout.pgn",
                    format!("{pgn}: not a J1939 PGN (0..=262143; a PDU1 PGN, PF < 240, has 0 in its low byte)"),
                ));
            }
            if l.signal.is_empty() {
                return Err(locate.at(
                    l.name.span(),
                    "can_layout.signal",
                    format!("\"{name}\": a layout needs at least one [[can_layout.signal]]"),
                ));
            }
            let mut signals = Vec::new();
            for sig in &l.signal {
                let sig = sig.get_ref();
                let quantity = Quantity::by_name(sig.quantity.get_ref()).ok_or_else(|| {
                    let known: Vec<_> = Quantity::ALL.iter().map(|q| q.name()).collect();
                    locate.at(
                        sig.quantity.span(),
                        "can_layout.signal.quantity",
                        format!(
                            "\"{}\": unknown quantity (known: {})",
                            sig.quantity.get_ref(),
                            known.join(", ")
                        ),
                    )
                })?;
                let byte = *sig.byte_offset.get_ref();
                let bit = sig.bit_offset.as_ref().map_or(0, |b| *b.get_ref());
                let len = *sig.bit_length.get_ref();
                if !(0..8).contains(&byte) || !(0..8).contains(&bit) {
                    return Err(locate.at(
                        sig.byte_offset.span(),
                        "can_layout.signal.byte_offset",
                        "byte_offset must be 0..7 and bit_offset 0..7".into(),
                    ));
                }
                if !(1..=32).contains(&len) || byte * 8 + bit + len > 64 {
                    return Err(locate.at(
                        sig.bit_length.span(),
                        "can_layout.signal.bit_length",
                        format!("{len}: must be 1..32 bits and end inside the 8 data bytes"),
                    ));
                }
                let scale = *sig.scale.get_ref();
                if !scale.is_finite() || scale == 0.0 {
                    return Err(locate.at(
                        sig.scale.span(),
                        "can_layout.signal.scale",
                        format!("{scale}: must be finite and non-zero"),
                    ));
                }
                let offset = sig.offset.as_ref().map_or(0.0, |o| *o.get_ref());
                if !offset.is_finite() {
                    return Err(locate.at(
                        sig.byte_offset.span(),
                        "can_layout.signal.offset",
                        "must be finite".into(),
                    ));
                }
                let not_available = match sig.not_available.as_ref().map(|n| n.get_ref().as_str()) {
                    None if sig.signed => NotAvailableRule::Nmea2000,
                    None => NotAvailableRule::J1939,
                    Some("j1939") => NotAvailableRule::J1939,
                    Some("nmea2000") => NotAvailableRule::Nmea2000,
                    Some("none") => NotAvailableRule::None,
                    Some(other) => {
                        return Err(locate.at(
                            sig.not_available.as_ref().unwrap().span(),
                            "can_layout.signal.not_available",
                            format!("\"{other}\": must be \"j1939\", \"nmea2000\" or \"none\""),
                        ));
                    }
                };
                signals.push(CustomSignal {
                    quantity,
                    start_bit: (byte * 8 + bit) as u32,
                    bit_length: len as u32,
                    signed: sig.signed,
                    scale,
                    offset,
                    not_available,
                });
            }
            Ok(CustomLayout {
                name,
                pgn: pgn as u32,
                signals,
            })
        })();
        match one {
            Ok(x) => out.push(x),
            Err(e) => errors.push(e),
        }
    }
    ConfigError::combine(errors)?;
    Ok(out)
}

pub(super) fn validate_sensors(
    raw: &[Spanned<RawSensor>],
    layouts: &[CustomLayout],
    locate: &Locator<'_>,
) -> Result<Vec<SensorProfile>, ConfigError> {
    if raw.len() > MAX_SENSORS {
        return Err(locate.at(
            raw[MAX_SENSORS].span(),
            "sensor",
            format!("at most {MAX_SENSORS} sensors"),
        ));
    }
    let mut out: Vec<SensorProfile> = Vec::new();
    let mut errors = Vec::new();
    for (i, s) in raw.iter().enumerate() {
        let one = (|| -> Result<SensorProfile, ConfigError> {
            let s = s.get_ref();
            let role = Role::by_name(s.role.get_ref()).ok_or_else(|| {
                let known: Vec<_> = Role::ALL.iter().map(|r| r.name()).collect();
                locate.at(
                    s.role.span(),
                    "sensor.role",
                    format!(
                        "\"{}\": unknown role (known: {})",
                        s.role.get_ref(),
                        known.join(", ")
                    ),
                )
            })?;
            let sa = *s.source_address.get_ref();
            if !(0..=253).contains(&sa) {
                return Err(locate.at(
                    s.source_address.span(),
                    "sensor.source_address",
                    format!("{sa}: must be a J1939 source address 0..=253 (0x00..0xFD; 254 is the null address, 255 global)"),
                ));
            }
            let wanted = s.message.get_ref().as_str();
            let layout = if let Some(kind) = MessageKind::by_name(wanted) {
                if !role.builtin_messages().contains(&kind) {
                    let ok: Vec<_> = role.builtin_messages().iter().map(|m| m.name()).collect();
                    return Err(locate.at(
                        s.message.span(),
                        "sensor.message",
                        if ok.is_empty() {
                            format!("\"{wanted}\" cannot serve the {} role: no built-in message can (the senders are proprietary); describe it with a [[can_layout]]", role.name())
                        } else {
                            format!("\"{wanted}\" cannot serve the {} role (built-in messages that can: {}; or a [[can_layout]])", role.name(), ok.join(", "))
                        },
                    ));
                }
                Layout::Builtin(kind)
            } else if let Some(custom) = layouts.iter().find(|l| l.name == wanted) {
                if let Some(bad) = custom
                    .signals
                    .iter()
                    .find(|sig| !role.quantities().contains(&sig.quantity))
                {
                    return Err(locate.at(
                        s.message.span(),
                        "sensor.message",
                        format!(
                            "layout \"{wanted}\" has a {} signal, which the {} role does not use",
                            bad.quantity.name(),
                            role.name()
                        ),
                    ));
                }
                Layout::Custom(custom.clone())
            } else {
                let mut known: Vec<String> = MessageKind::ALL
                    .iter()
                    .map(|m| m.name().to_string())
                    .collect();
                known.extend(layouts.iter().map(|l| l.name.clone()));
                return Err(locate.at(
                    s.message.span(),
                    "sensor.message",
                    format!(
                        "\"{wanted}\": no built-in message or [[can_layout]] has this name (known: {})",
                        known.join(", ")
                    ),
                ));
            };
            let axes = match &s.axes {
                None if matches!(layout, Layout::Builtin(k) if k.pgn() >= 0x1F000) => AxisMap::X_FORWARD_Y_RIGHT_Z_DOWN,
                None => AxisMap::IDENTITY,
                Some(a) => AxisMap::parse(a.get_ref()).ok_or_else(|| {
                    locate.at(
                        a.span(),
                        "sensor.axes",
                        format!("{:?}: must name the body axis of sensor X, Y, Z as a signed permutation, e.g. [\"+x\", \"-y\", \"-z\"]", a.get_ref()),
                    )
                })?,
            };
            let angle_convention = match s.angle_convention.as_ref().map(|c| c.get_ref().as_str()) {
                None | Some("euler") => AngleConvention::Euler,
                Some("per_axis") => AngleConvention::PerAxis,
                Some(other) => {
                    return Err(locate.at(
                        s.angle_convention.as_ref().unwrap().span(),
                        "sensor.angle_convention",
                        format!("\"{other}\": must be \"euler\" or \"per_axis\""),
                    ));
                }
            };
            let mounting_rpy_deg = match &s.mounting_rpy_deg {
                None => [0.0; 3],
                Some(m) => match m.get_ref().as_slice() {
                    [r, p, y] if [r, p, y].iter().all(|v| v.is_finite() && v.abs() <= 180.0) => {
                        [*r, *p, *y]
                    }
                    _ => {
                        return Err(locate.at(
                            m.span(),
                            "sensor.mounting_rpy_deg",
                            format!(
                                "{:?}: must be [roll, pitch, yaw] in degrees, each within ±180",
                                m.get_ref()
                            ),
                        ));
                    }
                },
            };
            let inclination_reference = match s
                .inclination_reference
                .as_ref()
                .map(|c| c.get_ref().as_str())
            {
                None | Some("gravity") => InclinationReference::Gravity,
                Some("specific_force") => InclinationReference::SpecificForce,
                Some(other) => {
                    return Err(locate.at(
                        s.inclination_reference.as_ref().unwrap().span(),
                        "sensor.inclination_reference",
                        format!("\"{other}\": must be \"gravity\" (compensated sensor) or \"specific_force\" (pendulum / accelerometer type)"),
                    ));
                }
            };
            if let Some(n) = &s.name {
                check_name(locate, n.span(), "sensor.name", n.get_ref())?;
            }
            let name = s.name.as_ref().map_or_else(
                || format!("{}-{}", role.name(), i + 1),
                |n| n.get_ref().clone(),
            );
            if out.iter().any(|o| o.name == name) {
                return Err(locate.at(
                    s.role.span(),
                    "sensor.name",
                    format!("\"{name}\": two sensors have this name"),
                ));
            }
            let profile = SensorProfile {
                name,
                role,
                source_address: sa as u8,
                layout,
                axes,
                angle_convention,
                mounting_rpy_deg,
                inclination_reference,
            };
            if out.iter().any(|o| {
                o.role == profile.role
                    && o.layout.pgn() == profile.layout.pgn()
                    && o.source_address == profile.source_address
            }) {
                return Err(locate.at(
                    s.role.span(),
                    "sensor",
                    format!(
                        "the {} sensor at source address {sa} on PGN {} is configured twice",
                        role.name(),
                        profile.layout.pgn()
                    ),
                ));
            }
            // Speed and position may have several sources (a receiver's 129025 and its
            // 129029); the hitch one per hitch (RHS, FHS).
            let second = |o: &SensorProfile| match role {
                Role::Speed | Role::Position => false,
                Role::Hitch => o.role == role && o.is_front_hitch() == profile.is_front_hitch(),
                _ => o.role == role,
            };
            if out.iter().any(second) {
                return Err(locate.at(
                    s.role.span(),
                    "sensor.role",
                    format!("a second {} sensor: only speed and position may have several sources (for speed the first listed is preferred; for position the newest), and the hitch one per hitch (RHS, FHS)", role.name()),
                ));
            }
            Ok(profile)
        })();
        match one {
            Ok(x) => out.push(x),
            Err(e) => errors.push(e),
        }
    }
    ConfigError::combine(errors)?;
    Ok(out)
}
