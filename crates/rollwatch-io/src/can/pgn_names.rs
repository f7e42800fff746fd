//! Names of the common PGNs rollwatch does not decode, so that a bus summary says what
//! is there ("EEC1 electronic engine controller 1") instead of a bare number. J1939-71/
//! -81/-21, ISO 11783 and NMEA 2000; the proprietary ranges by range.

/// (PGN, acronym, what it is).
const NAMES: &[(u32, &str, &str)] = &[
    (0, "TSC1", "torque/speed control 1"),
    (51968, "TC", "ISOBUS task controller to client"),
    (58880, "VT", "ISOBUS virtual terminal to ECU"),
    (59136, "VT", "ISOBUS ECU to virtual terminal"),
    (59392, "ACKM", "acknowledgement"),
    (59904, "RQST", "request"),
    (60160, "TP.DT", "transport protocol, data"),
    (60416, "TP.CM", "transport protocol, connection management"),
    (60928, "AC", "address claimed"),
    (61184, "PropA", "proprietary A"),
    (61440, "ERC1", "electronic retarder controller 1"),
    (61441, "EBC1", "electronic brake controller 1"),
    (61442, "ETC1", "electronic transmission controller 1"),
    (61443, "EEC2", "electronic engine controller 2"),
    (61444, "EEC1", "electronic engine controller 1"),
    (61445, "ETC2", "electronic transmission controller 2"),
    (65088, "LD", "ISOBUS lighting data"),
    (65089, "LC", "ISOBUS lighting command"),
    (65091, "PTO", "ISOBUS rear (primary) PTO output shaft"),
    (65092, "PTO", "ISOBUS front (secondary) PTO output shaft"),
    (65095, "MP", "ISOBUS maintain power"),
    (65226, "DM1", "active diagnostic trouble codes"),
    (65227, "DM2", "previously active diagnostic trouble codes"),
    (65247, "EEC3", "electronic engine controller 3"),
    (65248, "VD", "vehicle distance"),
    (65253, "HOURS", "engine hours, revolutions"),
    (65254, "TD", "time/date"),
    (65257, "LFC", "fuel consumption (liquid)"),
    (65259, "CI", "component identification"),
    (65260, "VI", "vehicle identification"),
    (65262, "ET1", "engine temperature 1"),
    (65263, "EFL/P1", "engine fluid level/pressure 1"),
    (65266, "LFE1", "fuel economy (liquid)"),
    (65269, "AMB", "ambient conditions"),
    (65270, "IC1", "inlet/exhaust conditions 1"),
    (65271, "VEP1", "vehicle electrical power 1"),
    (65272, "TRF1", "transmission fluids 1"),
    (65276, "DD", "dash display"),
    (65279, "WFI", "water in fuel indicator"),
    (126208, "N2K", "NMEA 2000 group function"),
    (126464, "N2K", "NMEA 2000 PGN list"),
    (126992, "N2K", "NMEA 2000 system time"),
    (126993, "N2K", "NMEA 2000 heartbeat"),
    (126996, "N2K", "NMEA 2000 product information"),
    (127245, "N2K", "NMEA 2000 rudder"),
    (127258, "N2K", "NMEA 2000 magnetic variation"),
    (128259, "N2K", "NMEA 2000 speed, water referenced"),
    (129025, "N2K", "NMEA 2000 position, rapid update"),
    (129029, "N2K", "NMEA 2000 GNSS position data"),
    (129539, "N2K", "NMEA 2000 GNSS DOPs"),
    (129540, "N2K", "NMEA 2000 GNSS satellites in view"),
    (130306, "N2K", "NMEA 2000 wind data"),
    (130311, "N2K", "NMEA 2000 environmental parameters"),
    (130312, "N2K", "NMEA 2000 temperature"),
];

/// "ACRONYM what it is" for a PGN rollwatch does not decode, if it is a common one.
pub fn describe(pgn: u32) -> Option<String> {
    if let Some((_, a, d)) = NAMES.iter().find(|(p, _, _)| *p == pgn) {
        return Some(format!("{a} {d}"));
    }
    match pgn {
        65280..=65535 => Some("PropB proprietary B".into()),
        126720 => Some("N2K proprietary (fast packet)".into()),
        130816..=131071 => Some("N2K proprietary (fast packet)".into()),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn common_pgns_and_proprietary_ranges_have_names() {
        assert_eq!(super::describe(60928).unwrap(), "AC address claimed");
        assert_eq!(
            super::describe(61444).unwrap(),
            "EEC1 electronic engine controller 1"
        );
        assert!(super::describe(65300).unwrap().starts_with("PropB"));
        assert!(super::describe(130916).unwrap().contains("proprietary"));
        assert_eq!(super::describe(12345), None);
    }
}
