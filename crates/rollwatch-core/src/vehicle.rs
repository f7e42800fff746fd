//! The vehicle: tractor, tyres and implements as the user configured them, and the
//! combined rigid body (tractor + active implement) that the rollover models consume.
//!
//! Everything here is validated already (by the loader, `rollwatch_io::config`); the
//! structs are plain data in SI units with the unit in every field name. Frame of the
//! paper: origin mid rear axle at ground level, x forward, y to the LEFT, z up.

use alloc::string::String;
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

/// Standard gravity, m/s².
pub const GRAVITY_MPS2: f64 = 9.81;

/// Which of the paper's static models computes the envelope.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ModelKind {
    /// Model A: rigid tyres, pivoting front axle (paper section 3).
    A,
    /// Model B: deformable tyres, pivoting front axle (paper section 4).
    B,
    /// Model C: suspended front axle (paper section 5).
    C,
    /// The stability triangle of Gibson et al. (1971), as compared in the paper's Figure 12.
    Triangle,
}

impl ModelKind {
    /// Short name used on the command line, in file names and in the envelope blob.
    pub fn label(self) -> &'static str {
        match self {
            ModelKind::A => "A",
            ModelKind::B => "B",
            ModelKind::C => "C",
            ModelKind::Triangle => "triangle",
        }
    }
}

/// The tractor without implement (paper Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tractor {
    pub mass_kg: f64,
    /// p: rear axle to front axle.
    pub wheelbase_m: f64,
    /// t_f: half of the front track, at the tyre mid-plane.
    pub front_half_track_m: f64,
    /// t_r: half of the rear track, at the tyre mid-plane.
    pub rear_half_track_m: f64,
    /// b: rear axle to centre of gravity, forward positive.
    pub cg_x_from_rear_axle_m: f64,
    /// y_G: lateral CG offset, left positive.
    pub cg_y_m: f64,
    /// h_G: CG height above the ground.
    pub cg_height_m: f64,
    /// h_f: height of the front axle pivot (its roll centre).
    pub pivot_height_m: f64,
    /// Largest roll of the body relative to the front axle, at the bump stop.
    pub pivot_stop_deg: f64,
    /// h_r: rear roll centre height from tyre deformation (0 for rigid tyres; model A
    /// always uses 0 as the paper does).
    pub rear_roll_centre_height_m: f64,
    pub front_tyre_width_m: f64,
    pub rear_tyre_width_m: f64,
}

/// Tyre stiffnesses (paper Table 2), per tyre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tyres {
    pub front_vertical_n_per_m: f64,
    pub front_lateral_n_per_m: f64,
    pub rear_vertical_n_per_m: f64,
    pub rear_lateral_n_per_m: f64,
}

/// The hydro-pneumatic front suspension of model C (paper Appendix, Table A1): two
/// double-acting actuators, cross-connected so that each gas tank is fed by one
/// actuator's bore chamber and the other's annulus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Suspension {
    /// h_f of model C: the fixed roll centre of the suspended front axle.
    pub roll_centre_height_m: f64,
    /// V_initial: gas volume of each tank at the precharge pressure (tank empty of oil).
    pub tank_volume_m3: f64,
    /// P_initial.
    pub tank_precharge_pa: f64,
    /// A_p.
    pub piston_area_m2: f64,
    /// A_r (< A_p): the annulus is A_p − A_r.
    pub rod_area_m2: f64,
    /// k: isentropic exponent of the gas (1.4 for nitrogen).
    pub gas_exponent: f64,
    /// Lateral distance from the centre line to each actuator's line of action; the
    /// actuators are taken vertical, so a body roll ρ strokes them by ± this × sin ρ.
    /// Figure A1 is not in the paper: the default puts them at the wheels (t_f).
    pub actuator_lever_arm_m: f64,
    /// How the body heaves as it rolls: the reading of eq. (A2), see
    /// [`Heave`].
    pub heave: Heave,
    /// End of the actuators' stroke, as a roll of the body relative to the front wheels;
    /// the axle is rigid in roll past it. Not in the paper: the default is the pivoting
    /// axle's bump stop of Table 1 (8°).
    pub roll_stop_deg: f64,
}

/// An implement rigidly attached to the tractor body (paper Table 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Implement {
    pub name: String,
    pub mass_kg: f64,
    pub cg_x_from_rear_axle_m: f64,
    pub cg_y_m: f64,
    pub cg_height_m: f64,
}

/// A whole, validated vehicle configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleConfig {
    /// Free text shown in plots and summaries.
    pub name: String,
    pub model: ModelKind,
    pub tractor: Tractor,
    /// Required by models B and C; model A and the triangle ignore it.
    pub tyres: Option<Tyres>,
    /// Required by model C; the other models ignore it.
    pub suspension: Option<Suspension>,
    pub implements: Vec<Implement>,
    /// Name of the implement in use, `None` for the bare tractor.
    pub active_implement: Option<String>,
    /// The CAN sensors (`[[sensor]]`), in configuration order.
    pub sensors: Vec<crate::can::profile::SensorProfile>,
    /// User-defined message layouts (`[[can_layout]]`).
    pub layouts: Vec<crate::can::profile::CustomLayout>,
    /// `[daemon]` settings (defaults when absent).
    #[serde(skip)]
    pub daemon: crate::daemon_settings::DaemonSettings,
}

impl VehicleConfig {
    /// Looks up an implement by name.
    pub fn implement(&self, name: &str) -> Option<&Implement> {
        self.implements.iter().find(|i| i.name == name)
    }

    /// The implement named by `active_implement`, if any.
    pub fn active(&self) -> Option<&Implement> {
        self.active_implement
            .as_deref()
            .and_then(|name| self.implement(name))
    }
}

/// Mass and centre of gravity of the rigid body the models tilt: tractor plus the
/// attached implement. Computed, never configured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MassProperties {
    pub mass_kg: f64,
    /// b: rear axle to combined CG.
    pub cg_x_m: f64,
    pub cg_y_m: f64,
    pub cg_height_m: f64,
}

impl MassProperties {
    /// Combined mass and CG of the tractor and (optionally) one implement.
    pub fn combine(tractor: &Tractor, implement: Option<&Implement>) -> MassProperties {
        let Some(imp) = implement else {
            return MassProperties {
                mass_kg: tractor.mass_kg,
                cg_x_m: tractor.cg_x_from_rear_axle_m,
                cg_y_m: tractor.cg_y_m,
                cg_height_m: tractor.cg_height_m,
            };
        };
        let m = tractor.mass_kg + imp.mass_kg;
        let avg = |t: f64, i: f64| (tractor.mass_kg * t + imp.mass_kg * i) / m;
        MassProperties {
            mass_kg: m,
            cg_x_m: avg(tractor.cg_x_from_rear_axle_m, imp.cg_x_from_rear_axle_m),
            cg_y_m: avg(tractor.cg_y_m, imp.cg_y_m),
            cg_height_m: avg(tractor.cg_height_m, imp.cg_height_m),
        }
    }

    /// Static wheel loads on level ground (N), wheels 1..4 = FL, FR, RL, RR, with the
    /// contact points at the tyre mid-planes. All positive iff the CG is inside the
    /// support rectangle: the check behind "CG outside the tractor".
    pub fn level_ground_loads_n(&self, tractor: &Tractor) -> [f64; 4] {
        let w = self.mass_kg * GRAVITY_MPS2;
        let p = tractor.wheelbase_m;
        let front = w * self.cg_x_m / p;
        let rear = w - front;
        // The pivoting front axle carries no roll moment: its load splits evenly, and
        // the rear axle alone holds the lateral offset of the CG.
        let rear_left = rear / 2.0 + w * self.cg_y_m / (2.0 * tractor.rear_half_track_m);
        [front / 2.0, front / 2.0, rear_left, rear - rear_left]
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The paper's tractor (Table 1), for the core's unit tests.
    pub(crate) fn paper_tractor() -> Tractor {
        Tractor {
            mass_kg: 3000.0,
            wheelbase_m: 2.2,
            front_half_track_m: 0.7,
            rear_half_track_m: 0.6,
            cg_x_from_rear_axle_m: 1.0,
            cg_y_m: 0.0,
            cg_height_m: 0.8,
            pivot_height_m: 0.45,
            pivot_stop_deg: 8.0,
            rear_roll_centre_height_m: 0.02,
            front_tyre_width_m: 0.30,
            rear_tyre_width_m: 0.42,
        }
    }

    #[test]
    fn table_3_implement_combines_as_paper_reading_says() {
        // paper-reading.md: 3600 kg, b = 1.3 m, y_G = +0.1 m, h_G = 0.767 m.
        let imp = Implement {
            name: "sprayer".into(),
            mass_kg: 600.0,
            cg_x_from_rear_axle_m: 2.8,
            cg_y_m: 0.6,
            cg_height_m: 0.6,
        };
        let m = MassProperties::combine(&paper_tractor(), Some(&imp));
        assert_eq!(m.mass_kg, 3600.0);
        assert!((m.cg_x_m - 1.3).abs() < 1e-12);
        assert!((m.cg_y_m - 0.1).abs() < 1e-12);
        assert!((m.cg_height_m - 0.76667).abs() < 1e-4);
    }

    #[test]
    fn level_ground_loads_sum_to_weight() {
        let t = paper_tractor();
        let loads = MassProperties::combine(&t, None).level_ground_loads_n(&t);
        let sum: f64 = loads.iter().sum();
        assert!((sum - 3000.0 * GRAVITY_MPS2).abs() < 1e-9);
        assert!(loads.iter().all(|&f| f > 0.0));
    }
}

/// How the body moves vertically at the front while it rolls on the suspension.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Heave {
    /// The actuators' summed force stays equal to the front load.
    #[default]
    Free,
    /// Pure roll (eq. A2 with Δl_L = −Δl_R); hydraulic lock when a gas volume reaches zero.
    Blocked,
}

impl Heave {
    pub fn label(self) -> &'static str {
        match self {
            Heave::Free => "free",
            Heave::Blocked => "blocked",
        }
    }
}
