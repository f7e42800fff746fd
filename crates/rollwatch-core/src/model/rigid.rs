//! Model A (paper section 3): rigid tyres, a body (with rear axle) and a front axle joined
//! by a longitudinal pivot at height h_f. The rear roll centre is at the ground (h_r = 0)
//! whatever the configuration says, as the paper does for rigid tyres.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;

use super::{Chassis, LimitModel, Margin, Orientation, Tilt, Wheel};

/// Body roll relative to the front axle in the three-wheel state (section 3.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PivotCase {
    /// The body has rolled onto the bump stop, toward the downhill side: the dangerous
    /// case and the default.
    Stop,
    /// No pivot angle: the body stays square to the front axle.
    Zero,
}

#[derive(Debug, Clone, Copy)]
pub struct RigidModel {
    pub chassis: Chassis,
    pub pivot: PivotCase,
}

impl RigidModel {
    pub fn new(mut chassis: Chassis, pivot: PivotCase) -> RigidModel {
        chassis.rear_roll_centre_m = 0.0;
        RigidModel { chassis, pivot }
    }

    /// Four wheels down: eqs. (6)–(9), with the gravity lever arm of (9) taken about the
    /// pivot axis, (h_G − h_f).
    pub fn four_wheel_loads(&self, beta_rad: f64, o: &Orientation) -> [f64; 4] {
        let c = &self.chassis;
        let t = Tilt::new(beta_rad, o);
        let (m, g, k, p) = (c.mass_kg, t.g, t.lateral_ratio, c.wheelbase_m);
        let hf = c.pivot_height_m;

        // (6) about the rear contact line, (8) about the front one.
        let front = m * (g.x * c.cg_height_m - g.z * c.b_m) / p;
        let rear = -m * (g.x * c.cg_height_m + g.z * c.a_m) / p;

        // (7): the front axle alone about its pivot; F_iy = k F_iz acts h_f below it.
        let (y1, y2) = Chassis::contact_y(c.front_half_track_m, c.front_tyre_width_m, o);
        let f1 = front * -(y2 + k * hf) / (y1 - y2);

        // (9): the body about the pivot axis.
        let (y3, y4) = Chassis::contact_y(c.rear_half_track_m, c.rear_tyre_width_m, o);
        let gravity = m * (g.z * c.cg_y_m - g.y * (c.cg_height_m - hf));
        let (c3, c4) = (y3 + k * hf, y4 + k * hf);
        let f3 = (-gravity - c4 * rear) / (c3 - c4);

        [f1, front - f1, f3, rear - f3]
    }

    /// One rear wheel lifted: eqs. (10)–(15), and the whole-vehicle roll balance about a
    /// ground-level axis in place of the misprinted (16).
    pub fn three_wheel_loads(&self, beta_rad: f64, o: &Orientation, lifted: Wheel) -> [f64; 4] {
        let c = &self.chassis;
        let t = Tilt::new(beta_rad, o);
        let (m, g, p) = (c.mass_kg, t.g, c.wheelbase_m);
        let hf = c.pivot_height_m;

        // The body rolls toward the side of the wheel still down (positive ρ moves the
        // CG toward −y, i.e. when the left wheel is up).
        let rho = match (self.pivot, lifted) {
            (PivotCase::Zero, _) => 0.0,
            (PivotCase::Stop, Wheel::RearLeft) => c.pivot_stop_rad,
            (PivotCase::Stop, _) => -c.pivot_stop_rad,
        };
        let (sr, cr) = rho.sin_cos();
        let h0 = c.roll_axis_height_at_cg_m();
        let h = (c.cg_height_m - h0) * cr + h0 + c.cg_y_m * sr; // (10)
        let y = -(c.cg_height_m - h0) * sr + c.cg_y_m * cr; // (11)

        // (12)/(13): the rear track turns with the body about the pivot height.
        let shift = o.side * c.rear_tyre_width_m / 6.0;
        let y_rear = match lifted {
            Wheel::RearLeft => -(c.rear_half_track_m * cr - hf * sr) - shift,
            _ => c.rear_half_track_m * cr + hf * sr - shift,
        };

        let front = m * (g.x * h - g.z * c.b_m) / p; // (14)
        let rear = -m * (g.x * h + g.z * c.a_m) / p; // (15)

        let (y1, y2) = Chassis::contact_y(c.front_half_track_m, c.front_tyre_width_m, o);
        // Σ y_i F_iz + m g_z y − m g_y h = 0, with F1 + F2 = front.
        let f1 = (-m * (g.z * y - g.y * h) - y_rear * rear - y2 * front) / (y1 - y2);

        let mut loads = [f1, front - f1, rear, rear];
        loads[lifted.index()] = 0.0;
        loads
    }
}

impl LimitModel for RigidModel {
    type Scratch = ();

    fn first_margin(&self, beta_rad: f64, o: &Orientation, _: &mut ()) -> Margin {
        Margin::of(
            self.four_wheel_loads(beta_rad, o),
            self.chassis.weight_n(),
            None,
        )
    }

    fn second_margin(&self, beta_rad: f64, o: &Orientation, lifted: Wheel, _: &mut ()) -> Margin {
        Margin::of(
            self.three_wheel_loads(beta_rad, o, lifted),
            self.chassis.weight_n(),
            Some(lifted),
        )
    }
}
