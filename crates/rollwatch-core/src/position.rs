//! Where the tractor is: the newest GNSS position from the `position` sensors, kept with
//! its time so a status says how old it is. The last known place is kept when the fix is
//! lost (a receiver under an overturned cab says nothing more): a rescuer wants the last
//! place with its age, not nothing. Not used by the estimator.

use crate::can::input::Measurement;
use crate::can::nmea2000::GnssMethod;
use crate::can::profile::Reading;

/// `position_method` in a status when no 129029 has said how the fix is made.
pub const METHOD_NOT_AVAILABLE: u8 = 15;

/// The newest position and how it was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PositionTrack {
    /// (latitude, longitude, receive time) of the newest usable position.
    last: Option<(f64, f64, i64)>,
    /// The fix method of the newest 129029, as its 4-bit code.
    method: Option<u8>,
}

/// What a status carries of the position at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionNow {
    /// NaN when no position has been received.
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Since the newest position, ms (u32::MAX when none).
    pub age_ms: u32,
    /// NMEA 2000 method code of the newest 129029 (0 no fix, 1 GNSS, 2 DGNSS, 4 RTK
    /// fixed, 5 RTK float, 6 estimated …), [`METHOD_NOT_AVAILABLE`] if none came.
    pub method: u8,
}

fn method_code(m: GnssMethod) -> u8 {
    match m {
        GnssMethod::NoFix => 0,
        GnssMethod::Gnss => 1,
        GnssMethod::Dgnss => 2,
        GnssMethod::PreciseGnss => 3,
        GnssMethod::RtkFixed => 4,
        GnssMethod::RtkFloat => 5,
        GnssMethod::Estimated => 6,
        GnssMethod::Manual => 7,
        GnssMethod::Simulated => 8,
        GnssMethod::Error => 14,
        GnssMethod::NotAvailable => METHOD_NOT_AVAILABLE,
    }
}

impl PositionTrack {
    /// Takes a measurement if it is a position (others are ignored).
    pub fn handle(&mut self, m: &Measurement) {
        let Reading::Position {
            latitude_deg,
            longitude_deg,
            method,
        } = m.reading
        else {
            return;
        };
        if let Some(mth) = method {
            self.method = Some(method_code(mth));
        }
        if let (Some(lat), Some(lon)) = (latitude_deg, longitude_deg) {
            // Out of order (an older frame after a newer one): the newer place stays.
            if self.last.is_none_or(|(_, _, t)| m.t_ns >= t) {
                self.last = Some((lat, lon, m.t_ns));
            }
        }
    }

    /// The position as of `now_ns`.
    pub fn at(&self, now_ns: i64) -> PositionNow {
        let method = self.method.unwrap_or(METHOD_NOT_AVAILABLE);
        match self.last {
            Some((lat, lon, t)) => {
                let age_ns = now_ns.saturating_sub(t).max(0);
                PositionNow {
                    latitude_deg: lat,
                    longitude_deg: lon,
                    age_ms: u32::try_from(age_ns / 1_000_000).unwrap_or(u32::MAX),
                    method,
                }
            }
            None => PositionNow {
                latitude_deg: f64::NAN,
                longitude_deg: f64::NAN,
                age_ms: u32::MAX,
                method,
            },
        }
    }

    /// A replayed log starts again: its positions are of another time.
    pub fn restart(&mut self) {
        *self = PositionTrack::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pos(t_ns: i64, lat: Option<f64>, method: Option<GnssMethod>) -> Measurement {
        Measurement {
            t_ns,
            sensor: 0,
            reading: Reading::Position {
                latitude_deg: lat,
                longitude_deg: lat.map(|l| -l),
                method,
            },
        }
    }

    #[test]
    fn the_last_place_is_kept_with_its_age_when_the_fix_is_lost() {
        let mut p = PositionTrack::default();
        let none = p.at(5);
        assert!(none.latitude_deg.is_nan() && none.longitude_deg.is_nan());
        assert_eq!((none.age_ms, none.method), (u32::MAX, METHOD_NOT_AVAILABLE));
        p.handle(&pos(1_000_000_000, Some(48.5), Some(GnssMethod::RtkFixed)));
        let now = p.at(1_250_000_000);
        assert_eq!((now.latitude_deg, now.longitude_deg), (48.5, -48.5));
        assert_eq!((now.age_ms, now.method), (250, 4));
        // The receiver loses its fix: the place stays, older, and the method says so.
        p.handle(&pos(2_000_000_000, None, Some(GnssMethod::NoFix)));
        let lost = p.at(61_000_000_000);
        assert_eq!(lost.latitude_deg, 48.5);
        assert_eq!((lost.age_ms, lost.method), (60_000, 0));
        // An older frame after a newer one does not move it back.
        p.handle(&pos(500_000_000, Some(10.0), None));
        assert_eq!(p.at(61_000_000_000).latitude_deg, 48.5);
        // A clock behind the fix: age 0, not negative.
        assert_eq!(p.at(0).age_ms, 0);
        p.restart();
        assert!(p.at(0).latitude_deg.is_nan());
    }
}
