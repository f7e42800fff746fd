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

impl Tyres {
    /// Every stiffness times `factor` (tyres pumped harder: > 1).
    pub fn scaled(&self, factor: f64) -> Tyres {
        Tyres {
            front_vertical_n_per_m: self.front_vertical_n_per_m * factor,
            front_lateral_n_per_m: self.front_lateral_n_per_m * factor,
            rear_vertical_n_per_m: self.rear_vertical_n_per_m * factor,
            rear_lateral_n_per_m: self.rear_lateral_n_per_m * factor,
        }
    }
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

/// An implement attached to the tractor body (paper Table 3): rigid at its configured CG,
/// unless it rides on a three-point hitch ([`Lift`]) or carries a measured payload
/// ([`Payload`]); then its CG follows the live [`ImplementState`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Implement {
    pub name: String,
    /// The implement, empty.
    pub mass_kg: f64,
    pub cg_x_from_rear_axle_m: f64,
    pub cg_y_m: f64,
    /// With the hitch (if any) at 0 %, fully lowered.
    pub cg_height_m: f64,
    /// The hitch it rides on; `None`: rigid in height. Skipped when absent, so a rigid
    /// implement's envelope input hash is what it always was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lift: Option<Lift>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload: Option<Payload>,
}

/// Which three-point hitch an implement rides on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HitchSide {
    /// ISOBUS rear hitch status, PGN 65093.
    Rear,
    /// ISOBUS front hitch status, PGN 65094.
    Front,
}

impl HitchSide {
    pub fn name(self) -> &'static str {
        match self {
            HitchSide::Rear => "rear",
            HitchSide::Front => "front",
        }
    }
}

/// How the hitch moves the implement: a straight shift of its CG (and its payload's)
/// from hitch position 0 % to 100 %, proportional to the position. Not the linkage's
/// kinematics (docs/models.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Lift {
    pub hitch: HitchSide,
    /// CG rise over the full lift, m (≥ 0).
    pub lift_m: f64,
    /// CG shift forward over the full lift, m (negative: rearward).
    pub lift_x_m: f64,
}

/// A tank or hopper on the implement whose fill is measured (`fill_level` sensor role):
/// at fill f its mass is f/100 · capacity at its own CG (which moves with the hitch like
/// the implement's). Liquid sloshing is not modelled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Payload {
    /// Mass when full, kg (> 0).
    pub capacity_kg: f64,
    pub cg_x_from_rear_axle_m: f64,
    pub cg_y_m: f64,
    /// At hitch 0 %.
    pub cg_height_m: f64,
}

/// The live state of an implement: hitch position and payload fill, each 0–100 %.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImplementState {
    pub hitch_pct: f64,
    pub fill_pct: f64,
}

impl ImplementState {
    /// Hitch fully lowered, payload empty.
    pub const LOWERED_EMPTY: ImplementState = ImplementState {
        hitch_pct: 0.0,
        fill_pct: 0.0,
    };
}

impl Implement {
    /// A rigid implement (no hitch, no payload): one CG, as the paper's Table 3.
    pub fn rigid(name: &str, mass_kg: f64, cg_m: [f64; 3]) -> Implement {
        Implement {
            name: name.into(),
            mass_kg,
            cg_x_from_rear_axle_m: cg_m[0],
            cg_y_m: cg_m[1],
            cg_height_m: cg_m[2],
            lift: None,
            payload: None,
        }
    }

    /// Its mass and CG depend on a live state: it rides on a hitch or carries a payload.
    pub fn is_stateful(&self) -> bool {
        self.lift.is_some() || self.payload.is_some()
    }

    /// The point masses it is at `state` (kg, CG x/y/z): the implement, then the payload
    /// if it has one and it is not empty. Positions out of 0–100 % are clamped.
    pub fn masses_at(&self, state: ImplementState) -> [(f64, [f64; 3]); 2] {
        let h = state.hitch_pct.clamp(0.0, 100.0) / 100.0;
        let f = state.fill_pct.clamp(0.0, 100.0) / 100.0;
        let (dx, dz) = self
            .lift
            .map_or((0.0, 0.0), |l| (h * l.lift_x_m, h * l.lift_m));
        let body = (
            self.mass_kg,
            [
                self.cg_x_from_rear_axle_m + dx,
                self.cg_y_m,
                self.cg_height_m + dz,
            ],
        );
        let payload = self.payload.map_or((0.0, [0.0; 3]), |p| {
            (
                f * p.capacity_kg,
                [p.cg_x_from_rear_axle_m + dx, p.cg_y_m, p.cg_height_m + dz],
            )
        });
        [body, payload]
    }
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
    /// `[estimator]` settings (defaults when absent).
    #[serde(skip)]
    pub estimator: EstimatorSettings,
}
/// At most this many `[[implement]]`s in a configuration: each one's envelope (or family)
/// is generated at every start (17 ms each for model B, a family 0.2 s), and clients list
/// them all (`rollwatch implement list`, the control service).
pub const MAX_IMPLEMENTS: usize = 32;

/// `[estimator]` in the configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorSettings {
    /// Turn the body's attitude into the ground's with model B's tyre roll (needs
    /// `[tyres]`; default on).
    pub tyre_roll_correction: bool,
    /// The correction takes out the roll of tyres this much stiffer than `[tyres]`
    /// says (%): the least roll the tyre data allow, so a tyre pumped harder than
    /// configured never makes the slope read low (default 25).
    pub tyre_stiffness_tolerance_pct: f64,
    /// The IMU attitude filter.
    pub attitude_filter: AttitudeFilter,
}

/// The IMU attitude filter (`[estimator] attitude_filter`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AttitudeFilter {
    /// Complementary filter on SO(3), fixed gains (the default: docs/estimator.md says why).
    #[default]
    Mahony,
    /// Error-state Kalman filter: attitude error and gyro bias, six states.
    Eskf,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        EstimatorSettings {
            tyre_roll_correction: true,
            tyre_stiffness_tolerance_pct: 25.0,
            attitude_filter: AttitudeFilter::Mahony,
        }
    }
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
    /// Combined mass and CG of the tractor and (optionally) one implement as configured:
    /// a stateful one with its hitch lowered and its payload empty.
    pub fn combine(tractor: &Tractor, implement: Option<&Implement>) -> MassProperties {
        MassProperties::combine_at(tractor, implement, ImplementState::LOWERED_EMPTY)
    }

    /// Combined mass and CG of the tractor and (optionally) one implement at `state`
    /// (ignored by a rigid implement).
    pub fn combine_at(
        tractor: &Tractor,
        implement: Option<&Implement>,
        state: ImplementState,
    ) -> MassProperties {
        let tractor_mass = (
            tractor.mass_kg,
            [
                tractor.cg_x_from_rear_axle_m,
                tractor.cg_y_m,
                tractor.cg_height_m,
            ],
        );
        let [body, payload] = implement.map_or([(0.0, [0.0; 3]); 2], |i| i.masses_at(state));
        let parts = [tractor_mass, body, payload];
        let m: f64 = parts.iter().map(|p| p.0).sum();
        // A part of zero mass adds nothing (and leaves the bare tractor's CG bit for bit).
        let avg = |k: usize| {
            parts
                .iter()
                .filter(|p| p.0 > 0.0)
                .map(|p| p.0 * p.1[k])
                .sum::<f64>()
                / m
        };
        if implement.is_none() {
            return MassProperties {
                mass_kg: tractor.mass_kg,
                cg_x_m: tractor.cg_x_from_rear_axle_m,
                cg_y_m: tractor.cg_y_m,
                cg_height_m: tractor.cg_height_m,
            };
        }
        MassProperties {
            mass_kg: m,
            cg_x_m: avg(0),
            cg_y_m: avg(1),
            cg_height_m: avg(2),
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
        let imp = Implement::rigid("sprayer", 600.0, [2.8, 0.6, 0.6]);
        let m = MassProperties::combine(&paper_tractor(), Some(&imp));
        assert_eq!(m.mass_kg, 3600.0);
        assert!((m.cg_x_m - 1.3).abs() < 1e-12);
        assert!((m.cg_y_m - 0.1).abs() < 1e-12);
        assert!((m.cg_height_m - 0.76667).abs() < 1e-4);
    }

    /// The issue's mounted sprayer: 400 kg at (−1.0, 0, 0.5), lift 0.7 m, a 600 kg tank
    /// at (−1.1, 0.1, 0.8).
    pub(crate) fn mounted_sprayer() -> Implement {
        Implement {
            lift: Some(Lift {
                hitch: HitchSide::Rear,
                lift_m: 0.7,
                lift_x_m: 0.0,
            }),
            payload: Some(Payload {
                capacity_kg: 600.0,
                cg_x_from_rear_axle_m: -1.1,
                cg_y_m: 0.1,
                cg_height_m: 0.8,
            }),
            ..Implement::rigid("mounted-sprayer", 400.0, [-1.0, 0.0, 0.5])
        }
    }

    #[test]
    fn a_stateful_implement_moves_the_cg_with_its_hitch_and_fill() {
        let (t, imp) = (paper_tractor(), mounted_sprayer());
        let at = |h, f| {
            MassProperties::combine_at(
                &t,
                Some(&imp),
                ImplementState {
                    hitch_pct: h,
                    fill_pct: f,
                },
            )
        };
        // Lowered, empty: the implement alone, as a rigid one would be.
        let rigid =
            MassProperties::combine(&t, Some(&Implement::rigid("r", 400.0, [-1.0, 0.0, 0.5])));
        assert_eq!(at(0.0, 0.0), rigid);
        assert_eq!(MassProperties::combine(&t, Some(&imp)), rigid);
        // Raised and full, by hand: 3000·(1, 0, 0.8) + 400·(−1, 0, 1.2) + 600·(−1.1, 0.1, 1.5).
        let full = at(100.0, 100.0);
        assert_eq!(full.mass_kg, 4000.0);
        assert!((full.cg_x_m - (3000.0 - 400.0 - 660.0) / 4000.0).abs() < 1e-12);
        assert!((full.cg_y_m - 60.0 / 4000.0).abs() < 1e-12);
        assert!((full.cg_height_m - (2400.0 + 480.0 + 900.0) / 4000.0).abs() < 1e-12);
        // Half a tank: 300 kg of payload; out-of-range states are clamped.
        assert_eq!(at(50.0, 50.0).mass_kg, 3700.0);
        assert_eq!(at(150.0, -5.0), at(100.0, 0.0));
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
