//! Mounting calibration of tilt sensors (inclinometers, accelerometers): finds the
//! residual roll and pitch of each sensor relative to the body after its axis mapping.
//!
//! - Level ground: standing still on level ground, the sensor's mean "up" vector u must
//!   map onto the body z axis; the mounting is the rotation that does so.
//! - Two positions (no level ground needed): stand still, turn 180° on the same spot
//!   (same wheel tracks), stand still again. The ground's tilt flips sign in the body
//!   frame, the sensor's offset does not, so the mounting maps u_a + u_b onto z, and the
//!   ground slope is half the angle between u_a and u_b.
//!
//! Yaw about z is not observable this way and is left at 0. Pure: fed readings, returns
//! angles. `rollwatch calibrate` is the guided front end.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;
use nalgebra::Vector3;

use crate::can::profile::Reading;
use crate::estimator::Estimator;

/// Accumulates one sensor's "up" direction while the tractor stands still.
#[derive(Debug, Clone, Copy, Default)]
pub struct UpAverager {
    sum: Vector3<f64>,
    pub samples: u64,
}

impl UpAverager {
    /// Adds a reading (in the sensor's axis-mapped frame, before mounting). Readings
    /// of other kinds, or with missing fields, are ignored and return false.
    pub fn add(&mut self, r: &Reading) -> bool {
        let u = match *r {
            Reading::Inclination {
                pitch_deg: Some(p),
                roll_deg: Some(rl),
                convention,
                ..
            } => Estimator::up_from_angles(p, rl, convention),
            Reading::SpecificForce {
                mps2: [Some(x), Some(y), Some(z)],
                ..
            } => {
                let v = Vector3::new(x, y, z);
                if v.norm() == 0.0 {
                    return false;
                }
                v.normalize()
            }
            _ => return false,
        };
        self.sum += u;
        self.samples += 1;
        true
    }

    /// The mean up vector, if any sample came.
    pub fn mean(&self) -> Option<Vector3<f64>> {
        (self.samples > 0 && self.sum.norm() > 0.0).then(|| self.sum.normalize())
    }

    /// RMS spread of the samples around their mean direction, degrees (from the mean
    /// resultant length R: 1 − R² is the mean squared chord): how much the readings
    /// shake — an engine's vibration, which averages out.
    pub fn spread_deg(&self) -> f64 {
        if self.samples == 0 {
            return f64::NAN;
        }
        let r = self.sum.norm() / self.samples as f64;
        (1.0 - r * r).max(0.0).sqrt().to_degrees()
    }

    /// How well the mean direction is known, degrees (95 %: twice the spread over √n):
    /// what a calibration through vibration is judged by, not the spread itself.
    pub fn mean_uncertainty_deg(&self) -> f64 {
        if self.samples == 0 {
            return f64::NAN;
        }
        2.0 * self.spread_deg() / (self.samples as f64).sqrt()
    }

    /// The angle between this one's mean and `other`'s, degrees (NaN if either is
    /// empty): the two halves of a window disagree when the tractor moved.
    pub fn angle_to_deg(&self, other: &UpAverager) -> f64 {
        match (self.mean(), other.mean()) {
            (Some(a), Some(b)) => a.angle(&b).to_degrees(),
            _ => f64::NAN,
        }
    }
}

/// Roll and pitch (deg) of the mounting rotation R (R = Ry(pitch)·Rx(roll)) that maps
/// the sensor's level-ground up vector `u` onto the body z axis.
pub fn mounting_for_up(u: &Vector3<f64>) -> [f64; 2] {
    let u = u.normalize();
    let pitch = (-u.x).clamp(-1.0, 1.0).asin();
    let roll = u.y.atan2(u.z);
    // + 0.0 turns −0.0 into 0.0 for printing.
    [roll.to_degrees() + 0.0, pitch.to_degrees() + 0.0]
}

/// The result of the two-position method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoPosition {
    /// Mounting roll and pitch, deg.
    pub mounting_deg: [f64; 2],
    /// The slope of the ground the tractor stood on, deg.
    pub ground_slope_deg: f64,
}

/// Two-position calibration from the mean up vectors before and after the 180° turn.
pub fn two_position(u_a: &Vector3<f64>, u_b: &Vector3<f64>) -> Option<TwoPosition> {
    let (a, b) = (u_a.normalize(), u_b.normalize());
    let mid = a + b;
    if mid.norm() < 1e-6 {
        return None;
    }
    Some(TwoPosition {
        mounting_deg: mounting_for_up(&mid),
        ground_slope_deg: (a.angle(&b) / 2.0).to_degrees(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn rot(roll: f64, pitch: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(roll.to_radians(), pitch.to_radians(), 0.0)
    }

    #[test]
    fn level_ground_finds_the_mounting() {
        let r = rot(1.7, -2.4);
        // The sensor sees R⁻¹·z on level ground.
        let u = r.inverse_transform_vector(&Vector3::z());
        let m = mounting_for_up(&u);
        assert!(
            (m[0] - 1.7).abs() < 1e-9 && (m[1] + 2.4).abs() < 1e-9,
            "{m:?}"
        );
    }

    #[test]
    fn two_positions_separate_mounting_from_ground_slope() {
        let mount = rot(1.0, 2.0);
        // Ground 6° slope, seen in the body frame as up_a; after 180° of yaw the body sees
        // it mirrored in x and y.
        let g = 6f64.to_radians();
        let body_a = Vector3::new(g.sin() * 0.6, g.sin() * 0.8, g.cos());
        let body_b = Vector3::new(-body_a.x, -body_a.y, body_a.z);
        let (ua, ub) = (
            mount.inverse_transform_vector(&body_a),
            mount.inverse_transform_vector(&body_b),
        );
        let t = two_position(&ua, &ub).unwrap();
        assert!((t.ground_slope_deg - 6.0).abs() < 1e-9, "{t:?}");
        // The found mounting maps both positions to mirror images about z.
        let found = rot(t.mounting_deg[0], t.mounting_deg[1]);
        let (fa, fb) = (found * ua, found * ub);
        assert!(
            (fa.z - fb.z).abs() < 1e-9 && (fa.x + fb.x).abs() < 1e-9 && (fa.y + fb.y).abs() < 1e-9
        );
        // Small-angle: the mounting is what was put in.
        assert!(
            (t.mounting_deg[0] - 1.0).abs() < 0.05 && (t.mounting_deg[1] - 2.0).abs() < 0.05,
            "{t:?}"
        );
    }
}
