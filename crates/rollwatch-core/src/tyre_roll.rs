//! Tyre roll: how far the body rolls on its tyres relative to the ground under a load.
//!
//! A body-mounted slope sensor measures the body's attitude, but the envelope is in the
//! ground's slope. Model B (paper section 4) gives the body roll ρ_r for a load direction
//! (β, σ): for the paper's tractor 1.08° on a 10° side slope, 2.18° on 20°. Its rear axle is
//! rigid with the body, so a sensor anywhere on the body or the rear axle rolls by ρ_r.
//! [`TyreRollTable`] solves it at start-up on a (β, σ) grid, and [`TyreRollTable::terrain_up`]
//! turns a body-frame "up" into the ground's at run time in O(1), allocating nothing.
//!
//! Sign: `roll` is positive when the body's right side sits lower than the ground would
//! put it (as an inclinometer's roll: right side down). A body rolled by ρ sees the
//! ground's up vector u_T as u_B = Rx(−ρ)·u_T.
//!
//! Only roll: model B has no pitch compliance (the tyres' fore-aft deflection difference
//! is not modelled), so the pitch is not corrected.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;

use nalgebra::Vector3;

use crate::model::compliant::{CompliantModel, RollWarmStart};
use crate::model::{Chassis, Orientation, TyreStiffness};
use crate::vehicle::{
    GRAVITY_MPS2, HitchSide, ImplementState, MassProperties, Tractor, Tyres, VehicleConfig,
};

/// Grid of the table: σ every 10° over the full turn, β every 2° up to 60°.
pub const SIGMA_STEP_DEG: f64 = 10.0;
pub const BETA_STEP_DEG: f64 = 2.0;
const N_SIGMA: usize = 37;
const N_BETA: usize = 31;

/// Model B's body roll for one vehicle (tractor + implement at one state).
#[derive(Debug, Clone, Copy)]
pub struct TyreRollModel {
    model: CompliantModel,
}

impl TyreRollModel {
    /// With the contact patches at the tyres' mid-planes: the paper moves each contact to
    /// the downhill edge of its tyre as soon as there is any lateral load, which is right
    /// for the limit but would make the body roll jump by 0.38° (the paper's tractor) as
    /// sin σ changes sign on any slope, which no tyre does.
    pub fn new(tractor: &Tractor, tyres: &Tyres, mass: &MassProperties) -> TyreRollModel {
        let mut chassis = Chassis::new(tractor, mass);
        chassis.front_tyre_width_m = 0.0;
        chassis.rear_tyre_width_m = 0.0;
        TyreRollModel {
            model: CompliantModel::new(chassis, TyreStiffness::from(tyres)),
        }
    }

    /// The body roll (deg, right side down positive) under a load of gravity's size
    /// tilted to (β, σ) in the ground frame, while all four wheels are loaded; `None`
    /// beyond the first lift or without an equilibrium.
    pub fn solve_deg(
        &self,
        beta_deg: f64,
        sigma_deg: f64,
        warm: &mut RollWarmStart,
    ) -> Option<f64> {
        let o = Orientation::new(sigma_deg.to_radians());
        let s = self
            .model
            .four_wheel_state(beta_deg.to_radians(), &o, warm)?;
        // The model's ρ_r rotates +y toward +z: right side down.
        s.loads_n
            .iter()
            .all(|&f| f > 0.0)
            .then(|| s.body_roll_rad.to_degrees())
    }

    /// The body roll under a load `f_mps2` (ground frame, any size): the roll of its
    /// direction scaled by its size over g (the tyres are linear springs). Beyond the first
    /// lift it is the roll at the lift, found by halving toward it.
    pub fn roll_for_load_deg(&self, f_mps2: &Vector3<f64>, warm: &mut RollWarmStart) -> f64 {
        let (beta, sigma) = load_angles_exact(f_mps2);
        let scale = f_mps2.norm() / GRAVITY_MPS2;
        if let Some(r) = self.solve_deg(beta, sigma, warm) {
            return r * scale;
        }
        let (mut lo, mut hi) = (0.0, beta);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if self
                .solve_deg(mid, sigma, &mut RollWarmStart::default())
                .is_some()
            {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        self.solve_deg(lo, sigma, &mut RollWarmStart::default())
            .unwrap_or(0.0)
            * scale
    }
}

/// (β, σ) in degrees of a load vector for the model's own solve (the simulator's, the
/// table's lift cells): std's acos and atan2, as they always were, so that the simulated
/// logs are the same to the bit.
fn load_angles_exact(f: &Vector3<f64>) -> (f64, f64) {
    let n = f.norm();
    if n <= 0.0 {
        return (0.0, 0.0);
    }
    let beta = (f.z / n).clamp(-1.0, 1.0).acos().to_degrees();
    (beta, f.y.atan2(f.x).to_degrees())
}

/// (β, σ) in degrees of a load vector in the ground frame (σ 0 for a vertical load), to
/// place it in the table's grid: β from atan2 of the horizontal and vertical parts (as
/// acos of the vertical over the size, better conditioned near level), both through
/// [`crate::math::atan2_coarse`] (0.0007°: the roll read moves by ~1e-4°).
fn load_angles(f: &Vector3<f64>) -> (f64, f64) {
    let h = (f.x * f.x + f.y * f.y).sqrt();
    if h == 0.0 && f.z >= 0.0 {
        return (0.0, 0.0);
    }
    (
        crate::math::atan2_coarse(h, f.z).to_degrees(),
        crate::math::atan2_coarse(f.y, f.x).to_degrees(),
    )
}

/// Where a load direction falls in the tables' (β, σ) grid: the cell and the place in
/// it, found once for the four tables a stateful implement blends.
#[derive(Debug, Clone, Copy)]
struct GridPlace {
    i: usize,
    j: usize,
    u: f64,
    v: f64,
}

impl GridPlace {
    fn of_angles(beta_deg: f64, sigma_deg: f64) -> GridPlace {
        // σ from atan2 is in [−180°, 180°] already: no remainder to take then.
        let y = sigma_deg + 180.0;
        let y = if (0.0..=360.0).contains(&y) {
            y
        } else {
            crate::math::rem_euclid(y, 360.0)
        };
        // (Multiplied by the steps' inverses: exact for these steps, and no division.)
        let fs = (y * (1.0 / SIGMA_STEP_DEG)).clamp(0.0, (N_SIGMA - 1) as f64);
        let fb = (beta_deg * (1.0 / BETA_STEP_DEG)).clamp(0.0, (N_BETA - 1) as f64);
        let (i, j) = (
            (fs as usize).min(N_SIGMA - 2),
            (fb as usize).min(N_BETA - 2),
        );
        GridPlace {
            i,
            j,
            u: fs - i as f64,
            v: fb - j as f64,
        }
    }
}

/// Rotation about +x by `rho_rad` applied to `u`.
fn rotate_x(u: &Vector3<f64>, rho_rad: f64) -> Vector3<f64> {
    let (s, c) = crate::math::sin_cos_small(rho_rad);
    Vector3::new(u.x, c * u.y - s * u.z, s * u.y + c * u.z)
}

/// The ground's up from a body-frame up, and the roll it took: the tabulated model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corrected {
    pub up: Vector3<f64>,
    pub roll_deg: f64,
}

/// Model B's body roll on a (β, σ) grid of load directions (load of gravity's size),
/// held at its first-lift value beyond the lift. f32 cells; 4.6 KB, fixed size: copied,
/// never allocated, when the implement changes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TyreRollTable {
    roll_deg: [[f32; N_BETA]; N_SIGMA],
}

impl TyreRollTable {
    /// Solves the model on the grid (a warm-started march up in β per σ).
    pub fn generate(model: &TyreRollModel) -> TyreRollTable {
        let mut roll_deg = [[0f32; N_BETA]; N_SIGMA];
        for (i, row) in roll_deg.iter_mut().enumerate() {
            let sigma = -180.0 + SIGMA_STEP_DEG * i as f64;
            let mut warm = RollWarmStart::default();
            let mut last = 0.0;
            let mut lifted = false;
            for (j, cell) in row.iter_mut().enumerate() {
                let beta = BETA_STEP_DEG * j as f64;
                if !lifted {
                    match model.solve_deg(beta, sigma, &mut warm) {
                        Some(r) => last = r,
                        None => {
                            // The roll at the lift itself, not the last grid point's.
                            let f = Vector3::new(
                                beta.to_radians().sin() * sigma.to_radians().cos(),
                                beta.to_radians().sin() * sigma.to_radians().sin(),
                                beta.to_radians().cos(),
                            ) * GRAVITY_MPS2;
                            last = model.roll_for_load_deg(&f, &mut warm);
                            lifted = true;
                        }
                    }
                }
                *cell = last as f32;
            }
        }
        TyreRollTable { roll_deg }
    }

    /// The body roll (deg) for a load of gravity's size tilted to (β, σ): bilinear,
    /// β clamped to the grid.
    pub fn roll_deg(&self, beta_deg: f64, sigma_deg: f64) -> f64 {
        self.roll_at(&GridPlace::of_angles(beta_deg, sigma_deg))
    }

    #[inline]
    fn roll_at(&self, p: &GridPlace) -> f64 {
        let (i, j, u, v) = (p.i, p.j, p.u, p.v);
        let c = |a: usize, b: usize| f64::from(self.roll_deg[a][b]);
        (c(i, j) * (1.0 - v) + c(i, j + 1) * v) * (1.0 - u)
            + (c(i + 1, j) * (1.0 - v) + c(i + 1, j + 1) * v) * u
    }

    /// The roll under a load in the ground frame (any size).
    pub fn roll_for_load_deg(&self, f_mps2: &Vector3<f64>) -> f64 {
        let (beta, sigma) = load_angles(f_mps2);
        self.roll_deg(beta, sigma) * f_mps2.norm() / GRAVITY_MPS2
    }

    /// The ground's up vector from the body's (unit) `up_body` when the kinematic
    /// acceleration `kinematic_mps2` (ground frame) also loads the tyres.
    pub fn terrain_up(&self, up_body: &Vector3<f64>, kinematic_mps2: &Vector3<f64>) -> Corrected {
        terrain_up(up_body, kinematic_mps2, |f| self.roll_for_load_deg(f))
    }

    /// The body's up for the ground's `up_terrain` under the same load: what a sensor on
    /// the body sees (the simulator's side of [`TyreRollTable::terrain_up`]).
    pub fn body_up(
        &self,
        up_terrain: &Vector3<f64>,
        kinematic_mps2: &Vector3<f64>,
    ) -> Vector3<f64> {
        let roll = self.roll_for_load_deg(&(up_terrain * GRAVITY_MPS2 + kinematic_mps2));
        rotate_x(up_terrain, -roll.to_radians())
    }
}

/// The roll depends on the load in the ground frame, which depends on the roll: a fixed
/// point ρ = G(ρ). G is nearly linear with a slope b of at most a fifth (the roll grows
/// by at most 0.2° per degree of load tilt), so two evaluations give it: ρ₁ = G(0),
/// ρ₂ = G(ρ₁), b = (ρ₂ − ρ₁)/ρ₁ and ρ = ρ₁ + (ρ₂ − ρ₁)/(1 − b) (Aitken's step), within
/// 0.011° of the converged fixed point where three plain passes were within 0.0063°
/// (the test below; the table itself is within 0.044° of the model), for two thirds of
/// their cost; b is clamped to ±0.5 where the table's cells make G bend.
fn terrain_up(
    up_body: &Vector3<f64>,
    kinematic_mps2: &Vector3<f64>,
    roll_for_load_deg: impl Fn(&Vector3<f64>) -> f64,
) -> Corrected {
    let r1 = roll_for_load_deg(&(up_body * GRAVITY_MPS2 + kinematic_mps2));
    let r2 =
        roll_for_load_deg(&(rotate_x(up_body, r1.to_radians()) * GRAVITY_MPS2 + kinematic_mps2));
    let step = r2 - r1;
    let b = if r1.abs() > 1e-9 {
        (step / r1).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    let roll_deg = r1 + step / (1.0 - b);
    Corrected {
        up: rotate_x(up_body, roll_deg.to_radians()),
        roll_deg,
    }
}

/// The tyre roll of one envelope: a rigid implement's (or the bare tractor's) table, or
/// for an implement whose hitch or payload moves, the tables at the four corners of its
/// state (hitch 0/100 %, fill 0/100 %), blended at the state the sensors report; an
/// unknown hitch or fill counts as 0 %, the least roll, so the ground's β is never made
/// smaller than it is. Fixed size (18 KB), no allocation: copied on an implement switch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TyreRoll {
    /// Lowered-empty, raised-empty, lowered-full, raised-full (a rigid one: four copies).
    corners: [TyreRollTable; 4],
    /// The hitch the implement rides on and whether it has a payload (rigid: neither).
    pub hitch: Option<HitchSide>,
    pub payload: bool,
}

impl TyreRoll {
    /// The tyre roll of envelope `index` of a configuration (0 the bare tractor, then its
    /// `[[implement]]`s), or `None` when the correction is off or there are no `[tyres]`.
    /// The tyres taken are `[estimator] tyre_stiffness_tolerance_pct` stiffer than
    /// configured: the least roll the tyre data allow, so the ground's β is never made
    /// smaller than it is by tyres pumped harder than the configuration says.
    pub fn for_envelope(cfg: &VehicleConfig, index: usize) -> Option<TyreRoll> {
        let tyres = cfg
            .tyres
            .as_ref()
            .filter(|_| cfg.estimator.tyre_roll_correction)?
            .scaled(1.0 + cfg.estimator.tyre_stiffness_tolerance_pct / 100.0);
        let tyres = &tyres;
        let implement = index.checked_sub(1).and_then(|i| cfg.implements.get(i));
        let table = |hitch_pct: f64, fill_pct: f64| {
            let state = ImplementState {
                hitch_pct,
                fill_pct,
            };
            let mass = MassProperties::combine_at(&cfg.tractor, implement, state);
            TyreRollTable::generate(&TyreRollModel::new(&cfg.tractor, tyres, &mass))
        };
        let hitch = implement.and_then(|i| i.lift).map(|l| l.hitch);
        let payload = implement.is_some_and(|i| i.payload.is_some());
        let base = table(0.0, 0.0);
        let corners = if hitch.is_some() || payload {
            [
                base,
                table(100.0, 0.0),
                table(0.0, 100.0),
                table(100.0, 100.0),
            ]
        } else {
            [base; 4]
        };
        Some(TyreRoll {
            corners,
            hitch,
            payload,
        })
    }

    /// The roll under a load at a state (hitch and fill as fractions 0–1).
    pub fn roll_for_load_deg(&self, f_mps2: &Vector3<f64>, hitch: f64, fill: f64) -> f64 {
        self.roll_weighted(f_mps2, &self.weights(hitch, fill))
    }

    /// The corners' bilinear weights at a state (a rigid implement: the first alone).
    fn weights(&self, hitch: f64, fill: f64) -> [f64; 4] {
        if self.hitch.is_none() && !self.payload {
            return [1.0, 0.0, 0.0, 0.0];
        }
        [
            (1.0 - hitch) * (1.0 - fill),
            hitch * (1.0 - fill),
            (1.0 - hitch) * fill,
            hitch * fill,
        ]
    }

    /// The roll under `f_mps2` blended over the corners with weights `w`: the grid place
    /// found once, each corner of weight read at it.
    #[inline]
    fn roll_weighted(&self, f_mps2: &Vector3<f64>, w: &[f64; 4]) -> f64 {
        let (beta, sigma) = load_angles(f_mps2);
        let place = GridPlace::of_angles(beta, sigma);
        let mut roll = 0.0;
        for (table, &w) in self.corners.iter().zip(w) {
            if w != 0.0 {
                roll += w * table.roll_at(&place);
            }
        }
        roll * f_mps2.norm() * (1.0 / GRAVITY_MPS2)
    }

    /// [`TyreRollTable::terrain_up`] at a state (fractions 0–1; unknown: 0).
    pub fn terrain_up(
        &self,
        up_body: &Vector3<f64>,
        kinematic_mps2: &Vector3<f64>,
        hitch: f64,
        fill: f64,
    ) -> Corrected {
        let w = self.weights(hitch.clamp(0.0, 1.0), fill.clamp(0.0, 1.0));
        terrain_up(up_body, kinematic_mps2, |f| self.roll_weighted(f, &w))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::{Tractor, Tyres};

    /// The paper's tractor (Table 1) on its tyres (Table 2).
    pub(super) fn paper() -> (Tractor, Tyres) {
        (
            crate::vehicle::tests::paper_tractor(),
            Tyres {
                front_vertical_n_per_m: 240000.0,
                front_lateral_n_per_m: 160000.0,
                rear_vertical_n_per_m: 260000.0,
                rear_lateral_n_per_m: 170000.0,
            },
        )
    }

    fn model() -> TyreRollModel {
        let (t, y) = paper();
        TyreRollModel::new(&t, &y, &MassProperties::combine(&t, None))
    }

    #[test]
    fn the_body_rolls_downhill_about_a_tenth_of_the_side_slope() {
        let m = model();
        let r10 = m
            .solve_deg(10.0, 90.0, &mut RollWarmStart::default())
            .unwrap();
        let r20 = m
            .solve_deg(20.0, 90.0, &mut RollWarmStart::default())
            .unwrap();
        let l10 = m
            .solve_deg(10.0, -90.0, &mut RollWarmStart::default())
            .unwrap();
        // Left side uphill: the right (downhill) side sinks (1.08° at 10°, 2.18° at 20°).
        assert!((1.0..1.2).contains(&r10), "{r10}");
        assert!((2.1..2.3).contains(&r20), "{r20}");
        assert!((l10 + r10).abs() < 1e-6, "{l10} {r10}");
        // Straight up or down the slope the body does not roll.
        let r0 = m
            .solve_deg(15.0, 0.0, &mut RollWarmStart::default())
            .unwrap();
        assert!(r0.abs() < 1e-6, "{r0}");
    }

    #[test]
    fn the_table_matches_the_model_and_its_inverse_recovers_the_ground() {
        let m = model();
        let t = TyreRollTable::generate(&m);
        let mut worst = 0f64;
        for k in 0..200 {
            let beta = 0.13 * k as f64;
            let sigma = ((k as f64 * 137.507_764) % 360.0) - 180.0;
            if let Some(r) = m.solve_deg(beta, sigma, &mut RollWarmStart::default()) {
                worst = worst.max((t.roll_deg(beta, sigma) - r).abs());
            }
            let (b, s) = (beta.to_radians(), sigma.to_radians());
            let up_t = Vector3::new(b.sin() * s.cos(), b.sin() * s.sin(), b.cos());
            let kin = Vector3::new(0.3, 1.5, 0.0);
            let back = t.terrain_up(&t.body_up(&up_t, &kin), &kin);
            // 5e-4 rad: 0.03°.
            assert!(
                (back.up - up_t).norm() < 5e-4,
                "β {beta} σ {sigma}: {back:?}"
            );
        }
        // Measured 0.044° (the β step near the first lift, where the roll grows fastest).
        assert!(worst < 0.05, "table vs model: {worst}°");
    }

    /// Aitken's step against the fixed point iterated to convergence (40 passes), over
    /// slopes to beyond the lift, every σ, and turning and braking loads: measured within
    /// 0.011° (three plain passes: 0.0063°), against the table's own 0.044° from the model.
    #[test]
    fn two_evaluations_find_the_fixed_point_within_a_fiftieth_of_a_degree() {
        let t = TyreRollTable::generate(&model());
        let (mut worst, mut worst_three) = (0f64, 0f64);
        for k in 0..4000 {
            let beta = 0.011 * k as f64;
            let sigma = ((k as f64 * 137.507_764) % 360.0) - 180.0;
            let kin = [
                Vector3::zeros(),
                Vector3::new(0.0, 2.5, 0.0),
                Vector3::new(-3.0, -1.5, 0.0),
            ][k % 3];
            let (b, s) = (beta.to_radians(), sigma.to_radians());
            let up_b = Vector3::new(b.sin() * s.cos(), b.sin() * s.sin(), b.cos());
            let pass = |rho: f64| {
                t.roll_for_load_deg(&(rotate_x(&up_b, rho.to_radians()) * GRAVITY_MPS2 + kin))
            };
            let mut exact = 0.0;
            for _ in 0..40 {
                exact = pass(exact);
            }
            let three = pass(pass(pass(0.0)));
            let got = t.terrain_up(&up_b, &kin);
            worst = worst.max((got.roll_deg - exact).abs());
            worst_three = worst_three.max((three - exact).abs());
            assert!(
                (got.up - rotate_x(&up_b, exact.to_radians())).norm() < 1e-3,
                "β {beta} σ {sigma} kin {kin:?}: {} against {exact} (three {three}, first {}, second {})",
                got.roll_deg,
                pass(0.0),
                pass(pass(0.0))
            );
        }
        assert!(
            worst < 0.02,
            "Aitken {worst}° (three passes {worst_three}°)"
        );
    }
}
