//! Model C (paper section 5): the front axle is suspended. Its wheels are joined to the
//! body through a fixed roll centre at height h_f (Table A1) and the hydro-pneumatic roll
//! moment of [`super::suspension`]; the rear axle is rigid with the body, as in model B.
//!
//! Reading (docs/models.md gives the reasons and the alternatives measured):
//! - Pitch: eqs. (28) and (31), unchanged.
//! - Rear tyres: vertical law (30) rolls the body by ρ_r; lateral deflection moves the rear
//!   patches uphill as in model B.
//! - Front wheels: "the front axle is removed and only the forces and the moment acting on
//!   the roll centre are considered" (sec. 5.1). The wheels roll by ρ_f on their vertical
//!   tyre stiffness (law 33), which in series with the suspension is eq. (35); their
//!   contact points stay at the tyre mid-planes shifted w/6 downhill (no lateral
//!   deflection: eqs. 19–21 belong to the pivoting axle that is gone).
//! - The wheels' roll balance about the roll centre: Σ F_iz (y_i + tanβ sinσ · h_f) + M_s = 0,
//!   M_s = M_s(ρ_r − ρ_f, N_f) the suspension's moment on them.
//! - The body's balance (38) is then the whole vehicle's roll balance about a
//!   longitudinal axis on the ground minus the wheels' balance; the solver closes the
//!   whole-vehicle one directly, so equilibrium holds by construction (and is tested).
//! - Beyond the hydraulic lock the relative roll stays at the lock and the joint carries
//!   whatever moment the balance needs.
//!
//! One unknown: the generalised relative roll `s`. For |s| ≤ lock the relative roll is s
//! and the moment M_s(s); past the lock the roll stays at the lock and the moment grows
//! linearly with s, so the residual stays monotone. Given s, the front wheel roll follows
//! in closed form, and ρ_r = ρ_f + ρ_s by a short fixed point (the front load depends on
//! the CG height, which depends weakly on ρ_r). The residual is the whole-vehicle roll
//! balance; a 1-D bracketed root as in model B.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;
use alloc::format;
use alloc::string::String;

use super::compliant::CompliantModel;
use super::limit::secant_near;
use super::suspension::HydroPneumatic;
use super::{Chassis, LimitModel, Margin, Orientation, Tilt, TyreStiffness, Wheel};

/// The generalised relative roll is searched in ±this (rad).
const S_BRACKET_RAD: f64 = 0.3;
const S_XTOL_RAD: f64 = 1e-13;
const S_FIRST_STEP_RAD: f64 = 2e-4;
/// The fixed point in ρ_r stops when a step is below this (rad).
const RHO_TOL_RAD: f64 = 1e-10;
const RHO_MAX_ITER: usize = 12;
/// sin of the largest front wheel roll on the tyres a state may have.
const MAX_WHEEL_ROLL_SIN: f64 = 0.5;
/// A lifted wheel may "touch" by this share of the weight (the state at β1 itself).
const LIFTED_TOLERANCE: f64 = 1e-6;
/// Step and reach of the three-wheel branch's continuation from the four-wheel seed.
const CONTINUATION_STEP_RAD: f64 = 0.005 * core::f64::consts::PI / 180.0;
const CONTINUATION_MAX_STEPS: f64 = 400.0;

#[derive(Debug, Clone, Copy)]
pub struct SuspendedModel {
    /// The chassis with `pivot_height_m` = the suspension's roll centre height.
    pub chassis: Chassis,
    pub tyres: TyreStiffness,
    pub suspension: HydroPneumatic,
    /// Whether the front tyres deflect laterally (Table 2's k_fL). True for the envelope;
    /// false reproduces the reading without it (docs/models.md compares the two).
    pub front_lateral_deflection: bool,
    /// Moment per radian of `s` past the lock: only a scale for the solver (the rigid
    /// joint carries any moment); the suspension's linear stiffness at the static load.
    rigid_scale_nm_per_rad: f64,
}

/// Warm starts carried between evaluations.
#[derive(Debug, Clone, Copy, Default)]
pub struct SuspendedWarmStart {
    /// The last four-wheel solution: the start of every three-wheel solve.
    pub four: SolveWarmStart,
    /// The slope angle it was solved at, rad.
    pub four_beta_rad: f64,
}

/// One equilibrium's warm start: the generalised roll, the body roll and the residual's
/// slope in s at the previous solution (0 = unknown).
#[derive(Debug, Clone, Copy, Default)]
pub struct SolveWarmStart {
    pub s_rad: f64,
    pub body_roll_rad: f64,
    pub slope: f64,
}

/// A solved equilibrium, with everything needed to check it from outside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuspendedState {
    /// F_1z..F_4z, N (0 for a lifted wheel).
    pub loads_n: [f64; 4],
    /// Lateral contact positions, m, plane frame (contacts are on the ground, x = p for the
    /// front wheels and 0 for the rear).
    pub contact_y_m: [f64; 4],
    /// CG height and lateral position in the rolled pose.
    pub cg_height_m: f64,
    pub cg_y_m: f64,
    /// ρ_r: body (and rear axle) roll.
    pub body_roll_rad: f64,
    /// ρ_f: roll of the front wheels on their tyres.
    pub wheel_roll_rad: f64,
    /// ρ_r − ρ_f.
    pub suspension_roll_rad: f64,
    /// M_s on the front wheels, N·m.
    pub suspension_moment_nm: f64,
    /// The circuit is at its hydraulic lock.
    pub locked: bool,
    /// Residual of the whole-vehicle roll balance, N·m.
    pub roll_residual_nm: f64,
    /// Three-wheel state: the load the lifted wheel's tyre would carry at this body roll
    /// (tyre law 30), N. Positive means the wheel would be pressed into the ground: the
    /// three-wheel state is not the tractor's (it still stands on four wheels).
    pub lifted_tyre_load_n: f64,
    /// False when the front tyres cannot give the roll this state needs (only ever seen
    /// far from an equilibrium; such a state is never returned by the solvers).
    pub valid: bool,
}

impl SuspendedModel {
    /// `chassis` must carry the suspension's roll centre as `pivot_height_m`.
    pub fn new(chassis: Chassis, tyres: TyreStiffness, suspension: HydroPneumatic) -> Self {
        let static_front_n = chassis.weight_n() * chassis.b_m / chassis.wheelbase_m;
        let k = suspension.linear_stiffness_nm_per_rad(static_front_n);
        SuspendedModel {
            chassis,
            tyres,
            suspension,
            rigid_scale_nm_per_rad: if k.is_finite() { k } else { 1e5 },
            front_lateral_deflection: true,
        }
    }

    /// Model C of a configured tractor (with implement mass folded into `mass`).
    pub fn for_vehicle(
        tractor: &crate::vehicle::Tractor,
        tyres: &crate::vehicle::Tyres,
        suspension: &crate::vehicle::Suspension,
        mass: &crate::vehicle::MassProperties,
    ) -> SuspendedModel {
        let mut chassis = Chassis::new(tractor, mass);
        chassis.pivot_height_m = suspension.roll_centre_height_m;
        SuspendedModel::new(
            chassis,
            TyreStiffness::from(tyres),
            HydroPneumatic::new(suspension),
        )
    }

    /// Can the tractor stand on this suspension and these tyres? On a 1° slope, every 15°
    /// of σ, the four-wheel equilibrium must exist with every wheel loaded.
    pub fn level_ground_check(&self) -> Result<(), String> {
        let mut warm = SuspendedWarmStart::default();
        match super::first_sigma_without_loaded_stance(|beta, o| {
            self.four_wheel_state(beta, o, &mut warm).map(|s| s.loads_n)
        }) {
            Some(sigma_deg) => Err(format!(
                "on a 1° slope at σ = {sigma_deg}° model C finds no equilibrium on four loaded wheels: check the tyre stiffnesses and the suspension data"
            )),
            None => Ok(()),
        }
    }

    /// The state for a trial `s`, with `lifted` rear wheel in the air (or none).
    /// `rho_guess` warm-starts the fixed point and receives its result.
    fn evaluate(
        &self,
        s: f64,
        lifted: Option<Wheel>,
        tilt: &Tilt,
        o: &Orientation,
        rho_guess: &mut f64,
    ) -> Option<SuspendedState> {
        let c = &self.chassis;
        let (m, g, k, p) = (c.mass_kg, tilt.g, tilt.lateral_ratio, c.wheelbase_m);
        let (tf, hf) = (c.front_half_track_m, self.suspension.roll_centre_height_m);
        let (y1, y2) = Chassis::contact_y(tf, c.front_tyre_width_m, o);
        let kl = if self.front_lateral_deflection {
            self.tyres.front_lateral
        } else {
            f64::INFINITY
        };
        let mut rho_r = *rho_guess;
        let mut front = None;
        let mut last: Option<(f64, f64)> = None;
        let mut valid = false;
        for _ in 0..RHO_MAX_ITER {
            valid = true;
            let (h, _) = c.rolled_cg(rho_r);
            let n_f = m * (g.x * h - g.z * c.b_m) / p; // (31)
            let loaded = self.suspension.at_load(n_f.max(0.0));
            let (rho_s, moment, locked) = if s.abs() <= loaded.lock_rad {
                (s, loaded.roll(s).moment_nm, false)
            } else {
                let lock = s.signum() * loaded.lock_rad;
                (
                    lock,
                    loaded.roll(lock).moment_nm + self.rigid_scale_nm_per_rad * (s - lock),
                    true,
                )
            };
            // Wheels' roll balance about the roll centre, Σ F_i (y_i + k h_f) + M = 0 with
            // y_i = y0_i + k F_i / k_L, is quadratic in D = F1 − F2:
            // (k / 2k_L) D² + (y0_1 − y0_2)/2 · D + c = 0. The root that tends to the
            // rigid-patch one (−c/b) as k → 0:
            let qa = k / (2.0 * kl);
            let qb = (y1 - y2) / 2.0;
            let qc = n_f * (y1 + y2) / 2.0 + qa * n_f * n_f + k * hf * n_f + moment;
            let disc = qb * qb - 4.0 * qa * qc;
            if disc.is_nan() {
                return None;
            }
            valid &= disc >= 0.0;
            let diff = -2.0 * qc / (qb + disc.max(0.0).sqrt());
            let arg = -diff / (2.0 * self.tyres.front_vertical * tf); // (33)
            if arg.is_nan() {
                return None;
            }
            // Far from any root the moment can ask more of the front tyres than they give:
            // keep the residual finite and monotone there for the root finder, and refuse
            // the state if the solution itself lands there.
            let rho_f = arg.clamp(-MAX_WHEEL_ROLL_SIN, MAX_WHEEL_ROLL_SIN).asin();
            valid &= arg.abs() < MAX_WHEEL_ROLL_SIN;
            let next = rho_f + rho_s;
            let step = next - rho_r;
            front = Some((n_f, diff, rho_f, rho_s, moment, locked));
            if step.abs() <= RHO_TOL_RAD {
                rho_r = next;
                break;
            }
            // Secant on g(ρ) − ρ = 0 once two steps are known (the plain iteration
            // contracts only by ~10⁻² per step where the gas is soft).
            let guess = match last {
                Some((r0, s0)) if step != s0 => rho_r - step * (rho_r - r0) / (step - s0),
                _ => next,
            };
            last = Some((rho_r, step));
            rho_r = guess;
            // Not converged (yet): a state left here is refused.
            valid = false;
        }
        let (n_f, diff, rho_f, rho_s, moment, locked) = front?;
        *rho_guess = rho_r;

        let (h, y) = c.rolled_cg(rho_r);
        let n_r = -m * (g.x * h + g.z * c.a_m) / p; // (28)
        let (f1, f2) = ((n_f + diff) / 2.0, (n_f - diff) / 2.0);
        let d = -2.0 * self.tyres.rear_vertical * c.rear_half_track_m * rho_r.sin(); // (30)
        let (f3, f4, lifted_tyre_load_n) = match lifted {
            None => ((n_r + d) / 2.0, (n_r - d) / 2.0, 0.0),
            // The remaining tyre carries N_r; the lifted one's rim is 2 t_r sin ρ_r higher.
            Some(Wheel::RearLeft) => (0.0, n_r, (n_r + d) / 2.0),
            Some(_) => (n_r, 0.0, (n_r - d) / 2.0),
        };
        let (y3, y4) = CompliantModel::axle_contacts(
            c.rear_half_track_m,
            c.rear_tyre_width_m,
            self.tyres.rear_lateral,
            c.rear_roll_centre_m,
            rho_r,
            f3,
            f4,
            tilt,
            o,
        );
        let (y1, y2) = (y1 + k * f1 / kl, y2 + k * f2 / kl);
        let residual = f1 * y1 + f2 * y2 + f3 * y3 + f4 * y4 + m * (g.z * y - g.y * h);
        Some(SuspendedState {
            loads_n: [f1, f2, f3, f4],
            contact_y_m: [y1, y2, y3, y4],
            cg_height_m: h,
            cg_y_m: y,
            body_roll_rad: rho_r,
            wheel_roll_rad: rho_f,
            suspension_roll_rad: rho_s,
            suspension_moment_nm: moment,
            locked,
            roll_residual_nm: residual,
            lifted_tyre_load_n,
            valid,
        })
    }

    fn solve(
        &self,
        beta_rad: f64,
        o: &Orientation,
        lifted: Option<Wheel>,
        warm: &mut SolveWarmStart,
    ) -> Option<SuspendedState> {
        let tilt = Tilt::new(beta_rad, o);
        let mut rho = warm.body_roll_rad;
        // The body roll's fixed point starts from a linear prediction in s off the last
        // two solutions: one iteration then usually suffices.
        let mut last: [Option<(f64, f64)>; 2] = [None, None];
        let mut residual = |s: f64| {
            if let [Some((s0, r0)), Some((s1, r1))] = last
                && s1 != s0
            {
                rho = r1 + (r1 - r0) / (s1 - s0) * (s - s1);
            }
            let out = self
                .evaluate(s, lifted, &tilt, o, &mut rho)
                .map_or(f64::NAN, |st| st.roll_residual_nm);
            if out.is_finite() {
                last = [last[1], Some((s, rho))];
            }
            out
        };
        let (mut s, slope) = secant_near(
            &mut residual,
            warm.s_rad,
            warm.slope,
            S_FIRST_STEP_RAD,
            -S_BRACKET_RAD,
            S_BRACKET_RAD,
            S_XTOL_RAD,
        )?;
        // The secant's slope says which way the residual runs; a positive one is checked
        // with a central difference before it is believed (it can be rounding noise when
        // the warm start was already the root).
        let h = 1e-6;
        if slope > 0.0 && residual(s + h) > residual(s - h) {
            // An unstable equilibrium: the softening suspension cannot hold the body, which
            // rolls on until the stroke ends. Take the stable one on either side, the worse
            // for the tractor.
            s = self.stable_root(&mut residual, s, lifted, &tilt, o)?;
        }
        let state = self.evaluate(s, lifted, &tilt, o, &mut rho)?;
        if !state.valid {
            return None;
        }
        *warm = SolveWarmStart {
            s_rad: s,
            body_roll_rad: rho,
            slope: if slope < 0.0 { slope } else { 0.0 },
        };
        Some(state)
    }

    /// The stable equilibria beside an unstable root `s`: a root in (s, S] and one in
    /// [−S, s); of those that exist, the one with the smaller least wheel load.
    fn stable_root(
        &self,
        residual: &mut impl FnMut(f64) -> f64,
        s: f64,
        lifted: Option<Wheel>,
        tilt: &Tilt,
        o: &Orientation,
    ) -> Option<f64> {
        let eps = 1e-9;
        let mut best: Option<(f64, f64)> = None;
        for (a, b) in [(s + eps, S_BRACKET_RAD), (-S_BRACKET_RAD, s - eps)] {
            let (fa, fb) = (residual(a), residual(b));
            if !(fa.is_finite() && fb.is_finite()) || (fa < 0.0) == (fb < 0.0) {
                continue;
            }
            let root = super::limit::brent(&mut *residual, a, b, fa, fb, S_XTOL_RAD);
            let mut rho = 0.0;
            if let Some(st) = self.evaluate(root, lifted, tilt, o, &mut rho)
                && st.valid
            {
                let least = match lifted {
                    Some(w) => Margin::of(st.loads_n, 1.0, Some(w)).value,
                    None => Margin::of(st.loads_n, 1.0, None).value,
                };
                if best.is_none_or(|(_, l)| least < l) {
                    best = Some((root, least));
                }
            }
        }
        best.map(|(root, _)| root)
    }

    /// All four wheels down.
    pub fn four_wheel_state(
        &self,
        beta_rad: f64,
        o: &Orientation,
        warm: &mut SuspendedWarmStart,
    ) -> Option<SuspendedState> {
        let state = self.solve(beta_rad, o, None, &mut warm.four);
        if state.is_some() {
            warm.four_beta_rad = beta_rad;
        }
        state
    }

    /// The rear wheel `lifted` in the air (sec. 5.2). The solve starts from the last
    /// four-wheel solution — in the limit search, the state at β1 where this branch
    /// begins — so that where the soft suspension admits more than one equilibrium, the
    /// one nearest the tractor's state on four wheels is taken, whatever was solved before.
    pub fn three_wheel_state(
        &self,
        beta_rad: f64,
        o: &Orientation,
        lifted: Wheel,
        warm: &mut SuspendedWarmStart,
    ) -> Option<SuspendedState> {
        let weight = self.chassis.weight_n();
        let consistent = |s: &SuspendedState| s.lifted_tyre_load_n <= LIFTED_TOLERANCE * weight;
        let mut seed = warm.four;
        let direct = self.solve(beta_rad, o, Some(lifted), &mut seed);
        if direct.as_ref().is_none_or(consistent) {
            return direct;
        }
        // The secant from the four-wheel seed can land on a root of the roll balance whose
        // "lifted" tyre would be pressed into the ground (found beside the real one, at
        // σ and not at −σ, by rounding). Follow the branch from the seed's β instead, in
        // small steps; each depends only on the seed and β, not on what was solved before.
        let span = beta_rad - warm.four_beta_rad;
        let steps = (span.abs() / CONTINUATION_STEP_RAD).ceil();
        if !(1.0..=CONTINUATION_MAX_STEPS).contains(&steps) {
            return direct;
        }
        let mut seed = warm.four;
        let mut state = None;
        for i in 1..=steps as usize {
            let beta = warm.four_beta_rad + span * i as f64 / steps;
            state = self.solve(beta, o, Some(lifted), &mut seed);
            if state.is_none() {
                break;
            }
        }
        state.filter(consistent).or(direct)
    }
}

impl LimitModel for SuspendedModel {
    type Scratch = SuspendedWarmStart;

    fn second_limit_above_first(&self) -> bool {
        true
    }

    fn first_margin(&self, beta_rad: f64, o: &Orientation, warm: &mut Self::Scratch) -> Margin {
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
        warm: &mut Self::Scratch,
    ) -> Margin {
        match self.three_wheel_state(beta_rad, o, lifted, warm) {
            // Below β1 the rear wheel is still down: no three-wheel state to speak of.
            Some(s) if s.lifted_tyre_load_n > LIFTED_TOLERANCE * self.chassis.weight_n() => {
                Margin::none(s.loads_n)
            }
            Some(s) => Margin::of(s.loads_n, self.chassis.weight_n(), Some(lifted)),
            None => Margin::none([f64::NAN; 4]),
        }
    }
}
