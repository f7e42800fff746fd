//! Model B (paper section 4): pivoting front axle, tyres that deflect vertically
//! (k_f, k_r) and laterally (k_fL, k_rL). The vertical deflection rolls the body by ρ_r
//! and the front axle by ρ_f; the lateral deflection moves every contact patch uphill
//! relative to its rim, narrowing the downhill track.
//!
//! Each equilibrium reduces to a monotone 1-D root in a roll angle, solved in a narrow
//! bracket (the residual turns back beyond about 0.25 rad, where false roots lie).

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;
use alloc::format;
use alloc::string::String;

use super::limit::root_near;
use super::{Chassis, LimitModel, Margin, Orientation, Tilt, TyreStiffness, Wheel};

/// Roll angles are searched in ±this (rad): wide enough for any tyre that holds a
/// tractor, narrow enough to exclude the residual's false roots.
const ROLL_BRACKET_RAD: f64 = 0.2;
const ROLL_XTOL_RAD: f64 = 1e-13;
const ROLL_FIRST_STEP_RAD: f64 = 2e-4;

#[derive(Debug, Clone, Copy)]
pub struct CompliantModel {
    pub chassis: Chassis,
    pub tyres: TyreStiffness,
}

/// Warm starts of the roll-angle solves, carried from one evaluation to the next.
#[derive(Debug, Clone, Copy, Default)]
pub struct RollWarmStart {
    pub rear_rad: f64,
    pub front_rad: f64,
    pub three_wheel_front_rad: f64,
}

/// Where the tilted body's CG is for a body roll ρ_r (eqs. 17, 18).
#[derive(Debug, Clone, Copy)]
struct BodyPose {
    /// h: CG height.
    h: f64,
    /// y: CG lateral position.
    y: f64,
}

/// The solved four-wheel state, for inspection and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FourWheelState {
    pub loads_n: [f64; 4],
    pub body_roll_rad: f64,
    pub front_axle_roll_rad: f64,
}

impl CompliantModel {
    pub fn new(chassis: Chassis, tyres: TyreStiffness) -> CompliantModel {
        CompliantModel { chassis, tyres }
    }

    fn pose(&self, rho_r: f64) -> BodyPose {
        let (h, y) = self.chassis.rolled_cg(rho_r);
        BodyPose { h, y }
    }

    /// Lateral contact positions of an axle (half track `t`, width `w`, lateral
    /// stiffness `kl`) carrying `left`/`right` normal loads, rolled by `rho` about a roll
    /// centre at `hc` (eqs. 19–21, 24–25, with the patch deflecting uphill: +F_y/k_L).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn axle_contacts(
        t: f64,
        w: f64,
        kl: f64,
        hc: f64,
        rho: f64,
        left: f64,
        right: f64,
        tilt: &Tilt,
        o: &Orientation,
    ) -> (f64, f64) {
        let (y_left0, y_right0) = Chassis::contact_y(t, w, o);
        let k = tilt.lateral_ratio;
        let (s, c) = rho.sin_cos();
        (
            (y_left0 + k * left / kl) * c + hc * s,
            (y_right0 + k * right / kl) * c + hc * s,
        )
    }

    /// Rear axle equilibrium for a trial body roll: eqs. (28)–(30). Returns the residual
    /// of (29) (body moment about the pivot axis) and the rear loads.
    fn rear_residual(&self, rho_r: f64, tilt: &Tilt, o: &Orientation) -> (f64, f64, f64) {
        let c = &self.chassis;
        let (m, g, k) = (c.mass_kg, tilt.g, tilt.lateral_ratio);
        let (hf, hr, tr) = (c.pivot_height_m, c.rear_roll_centre_m, c.rear_half_track_m);
        let pose = self.pose(rho_r);
        let sum = -m * (g.x * pose.h + g.z * c.a_m) / c.wheelbase_m; // (28)
        let (s, co) = rho_r.sin_cos();
        let diff = -2.0 * self.tyres.rear_vertical * tr * s; // (30)
        let (f3, f4) = ((sum + diff) / 2.0, (sum - diff) / 2.0);
        let (y3, y4) = Self::axle_contacts(
            tr,
            c.rear_tyre_width_m,
            self.tyres.rear_lateral,
            hr,
            rho_r,
            f3,
            f4,
            tilt,
            o,
        );
        let (h_rl, h_rr) = (hr * co - tr * s, hr * co + tr * s); // (26), (27)
        let residual = f3 * (y3 + k * (hf - hr + h_rl))
            + f4 * (y4 + k * (hf - hr + h_rr))
            + m * (g.z * pose.y - g.y * (pose.h - hf));
        (residual, f3, f4)
    }

    /// Front axle equilibrium for a trial axle roll with front load `sum`: eqs. (32),
    /// (33). Returns the residual of (32) and the front loads.
    fn front_residual(
        &self,
        rho_f: f64,
        sum: f64,
        tilt: &Tilt,
        o: &Orientation,
    ) -> (f64, f64, f64) {
        let c = &self.chassis;
        let k = tilt.lateral_ratio;
        let (hf, tf) = (c.pivot_height_m, c.front_half_track_m);
        let (s, co) = rho_f.sin_cos();
        let diff = -2.0 * self.tyres.front_vertical * tf * s; // (33)
        let (f1, f2) = ((sum + diff) / 2.0, (sum - diff) / 2.0);
        let (y1, y2) = self.front_contacts(rho_f, f1, f2, tilt, o);
        let (h_fl, h_fr) = (hf * co - tf * s, hf * co + tf * s); // (22), (23)
        let residual = f1 * (y1 + k * h_fl) + f2 * (y2 + k * h_fr);
        (residual, f1, f2)
    }

    fn front_contacts(
        &self,
        rho_f: f64,
        f1: f64,
        f2: f64,
        tilt: &Tilt,
        o: &Orientation,
    ) -> (f64, f64) {
        let c = &self.chassis;
        Self::axle_contacts(
            c.front_half_track_m,
            c.front_tyre_width_m,
            self.tyres.front_lateral,
            c.pivot_height_m,
            rho_f,
            f1,
            f2,
            tilt,
            o,
        )
    }

    /// Four wheels down: the rear problem first (unknown ρ_r), then the front (ρ_f).
    pub fn four_wheel_state(
        &self,
        beta_rad: f64,
        o: &Orientation,
        warm: &mut RollWarmStart,
    ) -> Option<FourWheelState> {
        let c = &self.chassis;
        let tilt = Tilt::new(beta_rad, o);
        let rho_r = root_near(
            |r| self.rear_residual(r, &tilt, o).0,
            warm.rear_rad,
            ROLL_FIRST_STEP_RAD,
            -ROLL_BRACKET_RAD,
            ROLL_BRACKET_RAD,
            ROLL_XTOL_RAD,
        )?;
        let (_, f3, f4) = self.rear_residual(rho_r, &tilt, o);
        let h = self.pose(rho_r).h;
        let front = c.mass_kg * (tilt.g.x * h - tilt.g.z * c.b_m) / c.wheelbase_m; // (31)
        let rho_f = root_near(
            |r| self.front_residual(r, front, &tilt, o).0,
            warm.front_rad,
            ROLL_FIRST_STEP_RAD,
            -ROLL_BRACKET_RAD,
            ROLL_BRACKET_RAD,
            ROLL_XTOL_RAD,
        )?;
        let (_, f1, f2) = self.front_residual(rho_f, front, &tilt, o);
        warm.rear_rad = rho_r;
        warm.front_rad = rho_f;
        Some(FourWheelState {
            loads_n: [f1, f2, f3, f4],
            body_roll_rad: rho_r,
            front_axle_roll_rad: rho_f,
        })
    }

    /// Whole-vehicle roll balance with `lifted` in the air and the body on the bump stop
    /// (ρ_r = ρ_f + ρ_piv, eq. 34) for a trial front axle roll. Returns the residual and
    /// the loads.
    fn three_wheel_residual(
        &self,
        rho_f: f64,
        lifted: Wheel,
        tilt: &Tilt,
        o: &Orientation,
    ) -> (f64, [f64; 4]) {
        let c = &self.chassis;
        let (m, g, p) = (c.mass_kg, tilt.g, c.wheelbase_m);
        // The body rolls toward the wheel still down.
        let piv = if lifted == Wheel::RearLeft {
            c.pivot_stop_rad
        } else {
            -c.pivot_stop_rad
        };
        let rho_r = rho_f + piv;
        let pose = self.pose(rho_r);
        let rear = -m * (g.x * pose.h + g.z * c.a_m) / p; // (28) with one rear load 0
        let front = m * (g.x * pose.h - g.z * c.b_m) / p; // (31)
        let diff = -2.0 * self.tyres.front_vertical * c.front_half_track_m * rho_f.sin(); // (33)
        let (f1, f2) = ((front + diff) / 2.0, (front - diff) / 2.0);
        let (y1, y2) = self.front_contacts(rho_f, f1, f2, tilt, o);
        let (left, right) = if lifted == Wheel::RearLeft {
            (0.0, rear)
        } else {
            (rear, 0.0)
        };
        let (y3, y4) = Self::axle_contacts(
            c.rear_half_track_m,
            c.rear_tyre_width_m,
            self.tyres.rear_lateral,
            c.pivot_height_m,
            rho_r,
            left,
            right,
            tilt,
            o,
        );
        let residual =
            f1 * y1 + f2 * y2 + left * y3 + right * y4 + m * (g.z * pose.y - g.y * pose.h);
        (residual, [f1, f2, left, right])
    }

    /// One rear wheel lifted, body at the bump stop (section 4.2).
    pub fn three_wheel_loads(
        &self,
        beta_rad: f64,
        o: &Orientation,
        lifted: Wheel,
        warm: &mut RollWarmStart,
    ) -> Option<[f64; 4]> {
        let tilt = Tilt::new(beta_rad, o);
        let rho_f = root_near(
            |r| self.three_wheel_residual(r, lifted, &tilt, o).0,
            warm.three_wheel_front_rad,
            ROLL_FIRST_STEP_RAD,
            -ROLL_BRACKET_RAD,
            ROLL_BRACKET_RAD,
            ROLL_XTOL_RAD,
        )?;
        warm.three_wheel_front_rad = rho_f;
        Some(self.three_wheel_residual(rho_f, lifted, &tilt, o).1)
    }
}

impl CompliantModel {
    /// Can the tractor stand on these tyres at all? On a nearly level plane (1°, every
    /// 15° of σ) the four-wheel equilibrium must exist with every wheel loaded, and no
    /// tyre may be squashed by more than `MAX_STATIC_DEFLECTION_M`. Tyres too soft for the
    /// mass make the model meaningless (no roll equilibrium near level ground), so the
    /// configuration is refused rather than given a made-up envelope.
    pub fn level_ground_check(&self) -> Result<(), String> {
        const MAX_STATIC_DEFLECTION_M: f64 = 0.15;
        let c = &self.chassis;
        let w = c.weight_n();
        let front_axle = w * c.b_m / c.wheelbase_m;
        let rear_axle = w - front_axle;
        let defl = (front_axle / 2.0 / self.tyres.front_vertical)
            .max(rear_axle / 2.0 / self.tyres.rear_vertical);
        if defl > MAX_STATIC_DEFLECTION_M {
            return Err(format!(
                "the tyres would deflect {:.0} mm under the static load (more than {:.0} mm): the vertical stiffnesses are too low for this mass",
                defl * 1e3,
                MAX_STATIC_DEFLECTION_M * 1e3
            ));
        }
        let mut warm = RollWarmStart::default();
        match super::first_sigma_without_loaded_stance(|beta, o| {
            self.four_wheel_state(beta, o, &mut warm).map(|s| s.loads_n)
        }) {
            Some(sigma_deg) => Err(format!(
                "on a 1° slope at σ = {sigma_deg}° the tractor has no roll equilibrium on its tyres: the vertical stiffnesses are too low for this mass and CG height"
            )),
            None => Ok(()),
        }
    }
}

impl LimitModel for CompliantModel {
    type Scratch = RollWarmStart;

    fn first_margin(&self, beta_rad: f64, o: &Orientation, warm: &mut RollWarmStart) -> Margin {
        match self.four_wheel_state(beta_rad, o, warm) {
            Some(s) => Margin::of(s.loads_n, self.chassis.weight_n(), None),
            None => Margin::none([f64::NAN; 4]),
        }
    }

    fn second_margin(
        &self,
        beta_rad: f64,
        o: &Orientation,
        lifted: Wheel,
        warm: &mut RollWarmStart,
    ) -> Margin {
        match self.three_wheel_loads(beta_rad, o, lifted, warm) {
            Some(loads) => Margin::of(loads, self.chassis.weight_n(), Some(lifted)),
            None => Margin::none([f64::NAN; 4]),
        }
    }
}
