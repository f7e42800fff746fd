//! The stability triangle (Gibson et al., 1971, as the paper compares it in Figure 12):
//! the tractor is one rigid body on three supports, the two rear contact points and the
//! front axle pivot; it tips when the line of gravity through the CG leaves the triangle.
//! The mass of the front axle is neglected, so the whole mass sits on the body.

use nalgebra::{Matrix3, Vector3};

use super::{Chassis, LimitModel, Margin, Orientation, Tilt, Wheel};

#[derive(Debug, Clone, Copy)]
pub struct TriangleModel {
    pub chassis: Chassis,
}

impl TriangleModel {
    pub fn new(chassis: Chassis) -> TriangleModel {
        TriangleModel { chassis }
    }

    /// Loads on (pivot, rear-left, rear-right), N. For parallel (vertical) forces the
    /// support loads are the weight times the barycentric coordinates of the point where
    /// the line of gravity through the CG meets the support plane.
    pub fn support_loads(&self, beta_rad: f64, o: &Orientation) -> [f64; 3] {
        let c = &self.chassis;
        let tilt = Tilt::new(beta_rad, o);
        let (y3, y4) = (c.rear_half_track_m, -c.rear_half_track_m);
        let pivot = Vector3::new(c.wheelbase_m, 0.0, c.pivot_height_m);
        let rl = Vector3::new(0.0, y3, 0.0);
        let rr = Vector3::new(0.0, y4, 0.0);
        let cg = Vector3::new(c.b_m, c.cg_y_m, c.cg_height_m);
        // cg + λ ĝ = α pivot + β rl + γ rr with α + β + γ = 1:
        // (pivot − rr) α + (rl − rr) β − ĝ λ = cg − rr.
        let dir = tilt.g.normalize();
        let m = Matrix3::from_columns(&[pivot - rr, rl - rr, -dir]);
        let Some(sol) = m.lu().solve(&(cg - rr)) else {
            return [f64::NAN; 3];
        };
        let w = c.weight_n();
        [w * sol.x, w * sol.y, w * (1.0 - sol.x - sol.y)]
    }
}

impl LimitModel for TriangleModel {
    type Scratch = ();

    fn first_margin(&self, beta_rad: f64, o: &Orientation, _: &mut ()) -> Margin {
        let [front, rl, rr] = self.support_loads(beta_rad, o);
        // The pivot is both front wheels at once: report it as the front pair.
        Margin::of(
            [front / 2.0, front / 2.0, rl, rr],
            self.chassis.weight_n(),
            None,
        )
    }

    fn second_margin(&self, beta_rad: f64, o: &Orientation, _: Wheel, s: &mut ()) -> Margin {
        self.first_margin(beta_rad, o, s)
    }

    fn has_second_limit(&self) -> bool {
        false
    }
}
