//! The static rollover models of Previati, Gobbi and Mastinu (2014), read as in
//! `shared/design/paper-reading.md`.
//!
//! Every model answers two questions for a tractor standing on a plane of slope β with
//! orientation σ: how much load is left on the least-loaded wheel with all four wheels
//! down ([`LimitModel::first_margin`]), and with one rear wheel already lifted
//! ([`LimitModel::second_margin`]). The limit angles β1(σ) and β2(σ) are the slopes at
//! which those margins cross zero; [`limit`] finds them robustly and [`crate::envelope`]
//! tabulates them over σ.
//!
//! Internally everything is SI with angles in radians.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;

pub mod compliant;
pub mod limit;
pub mod rigid;
pub mod suspended;
pub mod suspension;
pub mod triangle;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::vehicle::{GRAVITY_MPS2, MassProperties, Tractor, Tyres};

/// A wheel, numbered as in the paper: 1 front-left, 2 front-right, 3 rear-left,
/// 4 rear-right.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Wheel {
    FrontLeft = 0,
    FrontRight = 1,
    RearLeft = 2,
    RearRight = 3,
}

impl Wheel {
    pub const ALL: [Wheel; 4] = [
        Wheel::FrontLeft,
        Wheel::FrontRight,
        Wheel::RearLeft,
        Wheel::RearRight,
    ];

    pub fn index(self) -> usize {
        self as usize
    }
}

/// What leaves the ground first when β reaches β1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FirstLift {
    /// Both front wheels together (the pivoting axle cannot hold one of them alone):
    /// the tractor tips backwards about the rear axle (the paper's zone I). No
    /// three-wheel state exists, so β2 = β1.
    FrontPair,
    FrontLeft,
    FrontRight,
    RearLeft,
    RearRight,
    /// Both rear wheels together: the tractor pitches forward over the front axle, as it
    /// does with its front straight downhill (σ = 180°). No three-wheel state: β2 = β1.
    RearPair,
}

impl FirstLift {
    pub fn label(self) -> &'static str {
        match self {
            FirstLift::FrontPair => "front_pair",
            FirstLift::FrontLeft => "front_left",
            FirstLift::FrontRight => "front_right",
            FirstLift::RearLeft => "rear_left",
            FirstLift::RearRight => "rear_right",
            FirstLift::RearPair => "rear_pair",
        }
    }

    /// A front wheel (or the front pair) lifts first; else a rear one.
    pub fn is_front(self) -> bool {
        matches!(
            self,
            FirstLift::FrontPair | FirstLift::FrontLeft | FirstLift::FrontRight
        )
    }

    /// The rear wheel that is off the ground in the three-wheel state, if any.
    pub fn lifted_rear(self) -> Option<Wheel> {
        match self {
            FirstLift::RearLeft => Some(Wheel::RearLeft),
            FirstLift::RearRight => Some(Wheel::RearRight),
            _ => None,
        }
    }
}

/// Orientation of the tractor on the slope: σ with its sine and cosine, and the side
/// toward which the tyre contact points shift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orientation {
    pub sigma_rad: f64,
    pub sin_sigma: f64,
    pub cos_sigma: f64,
    /// s = sign(sin σ): +1 when the left side is uphill (contact points move right,
    /// toward −y), −1 when the right side is, 0 exactly at σ = 0 and ±180°.
    pub side: f64,
}

impl Orientation {
    pub fn new(sigma_rad: f64) -> Orientation {
        // sin(π) is 1.2e-16, not 0: decide the side on the wrapped σ itself.
        let wrapped = wrap_pi(sigma_rad);
        let side = if wrapped == 0.0 || wrapped == core::f64::consts::PI {
            0.0
        } else {
            wrapped.signum()
        };
        Orientation::with_side(sigma_rad, side)
    }

    /// The orientation with the contact side forced, for one-sided limits at the jumps
    /// (σ → 0⁺ is `with_side(0.0, 1.0)`).
    pub fn with_side(sigma_rad: f64, side: f64) -> Orientation {
        let (sin_sigma, cos_sigma) = sigma_rad.sin_cos();
        Orientation {
            sigma_rad,
            sin_sigma,
            cos_sigma,
            side,
        }
    }
}

/// The level-ground check both compliant models make before they generate anything: on a
/// 1° slope, every 15° of σ, a four-wheel equilibrium must exist with every wheel loaded.
/// `loads_n(o)` is the model's four-wheel solve at that orientation (`None`: no
/// equilibrium). Returns the first σ, in degrees, where it fails.
pub(crate) fn first_sigma_without_loaded_stance(
    mut loads_n: impl FnMut(f64, &Orientation) -> Option<[f64; 4]>,
) -> Option<i32> {
    (-12..=12).map(|k| k * 15).find(|&sigma_deg| {
        let o = Orientation::new(f64::from(sigma_deg).to_radians());
        !loads_n(1f64.to_radians(), &o).is_some_and(|l| l.iter().all(|&f| f > 0.0))
    })
}

/// Wraps an angle into (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    use core::f64::consts::PI;
    let mut x = a % (2.0 * PI);
    if x <= -PI {
        x += 2.0 * PI;
    } else if x > PI {
        x -= 2.0 * PI;
    }
    x
}

/// The slope state a model is evaluated at: gravity in the plane frame and the ratio of
/// lateral to normal contact force.
#[derive(Debug, Clone, Copy)]
pub struct Tilt {
    /// Gravity in the plane frame, m/s² (paper eq. 5 with the components in the right
    /// order): g·(sin β cos σ, sin β sin σ, cos β), g = −9.81.
    pub g: Vector3<f64>,
    /// F_iy / F_iz = tan β sin σ (eq. 4): the contact forces are vertical.
    pub lateral_ratio: f64,
}

impl Tilt {
    pub fn new(beta_rad: f64, o: &Orientation) -> Tilt {
        let (sb, cb) = beta_rad.sin_cos();
        let g = -GRAVITY_MPS2;
        Tilt {
            g: Vector3::new(g * sb * o.cos_sigma, g * sb * o.sin_sigma, g * cb),
            lateral_ratio: sb / cb * o.sin_sigma,
        }
    }
}

/// The geometry every model shares, in the paper's symbols, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chassis {
    /// m: tilted mass (tractor + implement).
    pub mass_kg: f64,
    /// p = a + b.
    pub wheelbase_m: f64,
    /// a: front axle to CG.
    pub a_m: f64,
    /// b: rear axle to CG.
    pub b_m: f64,
    /// y_G.
    pub cg_y_m: f64,
    /// h_G.
    pub cg_height_m: f64,
    /// h_f: front pivot (roll centre) height.
    pub pivot_height_m: f64,
    /// h_r: rear roll centre height.
    pub rear_roll_centre_m: f64,
    /// t_f, t_r: half tracks.
    pub front_half_track_m: f64,
    pub rear_half_track_m: f64,
    /// w_f, w_r: tyre widths.
    pub front_tyre_width_m: f64,
    pub rear_tyre_width_m: f64,
    /// Body-to-front-axle roll at the bump stop.
    pub pivot_stop_rad: f64,
}

impl Chassis {
    pub fn new(tractor: &Tractor, mass: &MassProperties) -> Chassis {
        Chassis {
            mass_kg: mass.mass_kg,
            wheelbase_m: tractor.wheelbase_m,
            a_m: tractor.wheelbase_m - mass.cg_x_m,
            b_m: mass.cg_x_m,
            cg_y_m: mass.cg_y_m,
            cg_height_m: mass.cg_height_m,
            pivot_height_m: tractor.pivot_height_m,
            rear_roll_centre_m: tractor.rear_roll_centre_height_m,
            front_half_track_m: tractor.front_half_track_m,
            rear_half_track_m: tractor.rear_half_track_m,
            front_tyre_width_m: tractor.front_tyre_width_m,
            rear_tyre_width_m: tractor.rear_tyre_width_m,
            pivot_stop_rad: tractor.pivot_stop_deg.to_radians(),
        }
    }

    /// Weight m·|g|, the scale of every margin.
    pub fn weight_n(&self) -> f64 {
        self.mass_kg * GRAVITY_MPS2
    }

    /// h_0 (eq. 1): height of the roll axis (front pivot to rear roll centre) under the CG.
    pub fn roll_axis_height_at_cg_m(&self) -> f64 {
        (self.rear_roll_centre_m - self.pivot_height_m) / self.wheelbase_m * self.a_m
            + self.pivot_height_m
    }

    /// Height and lateral position (h, y) of the CG when the body rolls by `rho_rad` about
    /// the roll axis (eqs. 17, 18): it turns about the axis height h_0 under the CG.
    pub fn rolled_cg(&self, rho_rad: f64) -> (f64, f64) {
        let h0 = self.roll_axis_height_at_cg_m();
        let (s, co) = rho_rad.sin_cos();
        (
            (self.cg_height_m - h0) * co + h0 + self.cg_y_m * s,
            -(self.cg_height_m - h0) * s + self.cg_y_m * co,
        )
    }

    /// Lateral positions (y) of the left and right contact points of an axle with half
    /// track `t` and tyre width `w`: each moves w/6 from the patch centre toward downhill.
    pub fn contact_y(t: f64, w: f64, o: &Orientation) -> (f64, f64) {
        let shift = o.side * w / 6.0;
        (t - shift, -t - shift)
    }
}

/// Tyre stiffnesses in the paper's symbols.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TyreStiffness {
    /// k_f, k_fL, k_r, k_rL (N/m per tyre).
    pub front_vertical: f64,
    pub front_lateral: f64,
    pub rear_vertical: f64,
    pub rear_lateral: f64,
}

impl From<&Tyres> for TyreStiffness {
    fn from(t: &Tyres) -> Self {
        TyreStiffness {
            front_vertical: t.front_vertical_n_per_m,
            front_lateral: t.front_lateral_n_per_m,
            rear_vertical: t.rear_vertical_n_per_m,
            rear_lateral: t.rear_lateral_n_per_m,
        }
    }
}

/// The smallest of a set of wheel loads, normalised by the weight, and whose it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margin {
    /// min F_iz / (m |g|); NaN when the model has no equilibrium at this slope.
    pub value: f64,
    pub wheel: Wheel,
    /// The loads themselves, N (0 for a lifted wheel).
    pub loads_n: [f64; 4],
}

impl Margin {
    /// The margin of these loads, ignoring `skip` (the wheel already in the air).
    pub fn of(loads_n: [f64; 4], weight_n: f64, skip: Option<Wheel>) -> Margin {
        let mut best = Wheel::FrontLeft;
        let mut min = f64::INFINITY;
        for w in Wheel::ALL {
            if Some(w) == skip {
                continue;
            }
            let f = loads_n[w.index()];
            if f.is_nan() {
                return Margin::none(loads_n);
            }
            if f < min {
                min = f;
                best = w;
            }
        }
        Margin {
            value: min / weight_n,
            wheel: best,
            loads_n,
        }
    }

    /// No equilibrium: the search treats this as "already tipped" (conservative).
    pub fn none(loads_n: [f64; 4]) -> Margin {
        Margin {
            value: f64::NAN,
            wheel: Wheel::FrontLeft,
            loads_n,
        }
    }
}

/// A static rollover model: wheel-load margins as functions of the slope.
pub trait LimitModel: Sync {
    /// Reusable per-thread state (warm starts of inner solves). Plain data, no heap.
    type Scratch: Default + Clone + Send;

    /// All four wheels down: the least-loaded wheel's share of the weight.
    fn first_margin(&self, beta_rad: f64, o: &Orientation, scratch: &mut Self::Scratch) -> Margin;

    /// One rear wheel (`lifted`) in the air: the least-loaded remaining wheel's share.
    fn second_margin(
        &self,
        beta_rad: f64,
        o: &Orientation,
        lifted: Wheel,
        scratch: &mut Self::Scratch,
    ) -> Margin;

    /// False for models with a single limit (the stability triangle): β2 = β1.
    fn has_second_limit(&self) -> bool {
        true
    }

    /// True when the three-wheel state exists only once the first wheel is up, so β2 is
    /// sought above β1 (model C). Model A's pivoting body can stand on three wheels
    /// below β1 — its dangerous zone, β2 < β1 — so the default searches from β = 0.
    fn second_limit_above_first(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    #[test]
    fn wrap_pi_lands_in_half_open_interval() {
        assert_eq!(wrap_pi(PI), PI);
        assert_eq!(wrap_pi(-PI), PI);
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap_pi(0.0), 0.0);
    }

    #[test]
    fn contact_side_is_zero_only_at_0_and_180() {
        assert_eq!(Orientation::new(0.0).side, 0.0);
        assert_eq!(Orientation::new(PI).side, 0.0);
        assert_eq!(Orientation::new(-PI).side, 0.0);
        assert_eq!(Orientation::new(0.1).side, 1.0);
        assert_eq!(Orientation::new(-0.1).side, -1.0);
        assert_eq!(Orientation::new(PI - 1e-9).side, 1.0);
    }

    #[test]
    fn gravity_points_downhill_and_backwards_when_front_is_uphill() {
        let t = Tilt::new(20f64.to_radians(), &Orientation::new(0.0));
        assert!(t.g.x < 0.0 && t.g.y.abs() < 1e-12 && t.g.z < 0.0);
        assert!((t.g.norm() - GRAVITY_MPS2).abs() < 1e-12);
        // Left side uphill: gravity pulls toward −y (right).
        let t = Tilt::new(20f64.to_radians(), &Orientation::new(PI / 2.0));
        assert!(t.g.y < 0.0);
    }
}
