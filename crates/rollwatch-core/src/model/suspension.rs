//! The hydro-pneumatic front suspension of model C (paper Appendix, eqs. A1–A4): its roll
//! moment as a function of the body's roll relative to the front wheels and of the front
//! axle load (the paper's Figure 15).
//!
//! Two double-acting actuators, vertical, at ± the lever arm from the centre line, are
//! cross-connected: tank L takes the left bore chamber and the right annulus, tank R the
//! right bore and the left annulus. A roll that extends the left actuator by d and
//! compresses the right one by d draws B·d of oil out of tank L and pushes B·d into tank R,
//! B = 2A_p − A_r; both gases follow the isentrope p·V^k = P_initial·V_initial^k (A3).
//!
//! How the body's front heaves as it rolls is not fixed by the Appendix, so both readings
//! are here ([`Heave`]):
//! - [`Heave::Free`] (default): the actuators carry the whole front axle load, so the body
//!   heaves until the summed actuator force (P_L + P_R)·A_r equals the current load N_f —
//!   the condition that gives the static pressure of eq. (A1), kept at every roll. A heave
//!   of z puts A_r·z into each tank. No gas volume reaches zero: the moment stiffens less
//!   and saturates toward 2 P_stat B a.
//! - [`Heave::Blocked`]: eq. (A2) with pure roll, Δl_L = −Δl_R. The compressed tank's gas
//!   volume V_stat − B·d reaches zero at a finite roll: the hydraulic lock, past which the
//!   axle is rigid in roll (2.77° for the paper's tractor at rest).
//!
//! The gas follows the isentrope through (P_initial, V_initial) at every load (A1, A3);
//! Table A1 gives no tank size, so the oil reserve is taken as never running out.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;
use alloc::format;
use alloc::string::String;

use crate::vehicle::Suspension;

pub use crate::vehicle::Heave;

/// The lock is placed where the compressed gas is down to this share of V_stat: the
/// pressure there is 10^(3k) times the static one, the moment some 10⁷ N·m, rigid for
/// every purpose (a tractor's whole overturning moment is a few 10⁴ N·m).
const BLOCKED_LOCK_VOLUME_SHARE: f64 = 1e-3;

/// The suspension with its derived constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HydroPneumatic {
    pub roll_centre_height_m: f64,
    tank_volume_m3: f64,
    precharge_pa: f64,
    piston_area_m2: f64,
    rod_area_m2: f64,
    gas_exponent: f64,
    lever_arm_m: f64,
    heave: Heave,
    /// End of the actuators' stroke, as a relative roll.
    roll_stop_rad: f64,
    /// B = 2A_p − A_r: oil moved per metre of roll stroke into (out of) each tank.
    roll_area_m2: f64,
    /// 2^(−1/k), a bound of the heave solve.
    two_pow_minus_inv_k: f64,
}

/// The suspension at one front load: the static gas state of eq. (A1) and where it locks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadedSuspension {
    pub front_load_n: f64,
    /// P_stat = N_f / (2 A_r).
    pub static_pressure_pa: f64,
    /// V_stat = V_initial (P_initial / P_stat)^(1/k).
    pub static_volume_m3: f64,
    /// Relative roll past which the axle is rigid in roll: the end of stroke, or before
    /// it the hydraulic lock ([`Heave::Blocked`]; with the heave free there is none).
    pub lock_rad: f64,
    suspension: HydroPneumatic,
}

/// One evaluation of the roll characteristic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollState {
    /// Restoring roll moment, N·m, odd in the roll angle: positive for a positive relative
    /// roll (body's left side up relative to the front wheels), acting on the body as −M
    /// and on the wheels as +M.
    pub moment_nm: f64,
    /// Gas volumes and pressures of tanks L and R.
    pub volumes_m3: [f64; 2],
    pub pressures_pa: [f64; 2],
    /// Actuator forces (A4), left and right, N, compression positive.
    pub forces_n: [f64; 2],
    /// Body heave at the front, m, up positive.
    pub heave_m: f64,
}

impl HydroPneumatic {
    pub fn new(s: &Suspension) -> HydroPneumatic {
        HydroPneumatic {
            roll_centre_height_m: s.roll_centre_height_m,
            tank_volume_m3: s.tank_volume_m3,
            precharge_pa: s.tank_precharge_pa,
            piston_area_m2: s.piston_area_m2,
            rod_area_m2: s.rod_area_m2,
            gas_exponent: s.gas_exponent,
            lever_arm_m: s.actuator_lever_arm_m,
            heave: s.heave,
            roll_stop_rad: s.roll_stop_deg.to_radians(),
            roll_area_m2: 2.0 * s.piston_area_m2 - s.rod_area_m2,
            two_pow_minus_inv_k: 2f64.powf(-1.0 / s.gas_exponent),
        }
    }

    pub fn heave(&self) -> Heave {
        self.heave
    }

    /// Eq. (A1) at this front load, and the lock.
    pub fn at_load(&self, front_load_n: f64) -> LoadedSuspension {
        // A load of zero or less (front wheels off) leaves the gas at a nominal 1 Pa.
        let p_stat = (front_load_n / (2.0 * self.rod_area_m2)).max(1.0);
        let v_stat =
            self.tank_volume_m3 * (self.precharge_pa / p_stat).powf(1.0 / self.gas_exponent);
        let mut l = LoadedSuspension {
            front_load_n,
            static_pressure_pa: p_stat,
            static_volume_m3: v_stat,
            lock_rad: self.roll_stop_rad,
            suspension: *self,
        };
        if self.heave == Heave::Blocked {
            let stroke = v_stat * (1.0 - BLOCKED_LOCK_VOLUME_SHARE) / self.roll_area_m2;
            l.lock_rad = l.lock_rad.min((stroke / self.lever_arm_m).min(1.0).asin());
        }
        l
    }

    /// Small-angle roll stiffness in closed form: dM/dρ at ρ = 0 is
    /// 2 k P_stat B² a² / V_stat (the heave is second order in ρ and drops out).
    pub fn linear_stiffness_nm_per_rad(&self, front_load_n: f64) -> f64 {
        let l = self.at_load(front_load_n);
        2.0 * self.gas_exponent
            * l.static_pressure_pa
            * self.roll_area_m2.powi(2)
            * self.lever_arm_m.powi(2)
            / l.static_volume_m3
    }
}

impl LoadedSuspension {
    /// The roll characteristic at relative roll `roll_rad`, |roll| ≤ `lock_rad`.
    pub fn roll(&self, roll_rad: f64) -> RollState {
        let s = &self.suspension;
        let k = s.gas_exponent;
        let v0 = self.static_volume_m3;
        let sign = roll_rad.signum();
        let rho = roll_rad.abs().min(self.lock_rad);
        let d = s.roll_area_m2 * s.lever_arm_m * rho.sin();
        let x = d / v0;
        // w = u / V_stat, u the mean gas volume: the tanks hold u − d (compressed) and u + d.
        let (w, ak, bk) = match s.heave {
            Heave::Blocked => (1.0, (1.0 - x).powf(-k), (1.0 + x).powf(-k)),
            Heave::Free => heave_solve(x, k, s.two_pow_minus_inv_k),
        };
        let u = w * v0;
        // Compressed tank (R for a positive roll) and expanding tank; P = P_stat (V/V_stat)^−k.
        let (v_comp, v_exp) = (u - d, u + d);
        let p_comp = self.static_pressure_pa * ak;
        let p_exp = self.static_pressure_pa * bk;
        let annulus = s.piston_area_m2 - s.rod_area_m2;
        let f_comp = p_comp * s.piston_area_m2 - p_exp * annulus; // A4
        let f_exp = p_exp * s.piston_area_m2 - p_comp * annulus;
        let moment = (f_comp - f_exp) * s.lever_arm_m * rho.cos();
        let (volumes_m3, pressures_pa, forces_n) = if sign >= 0.0 {
            ([v_exp, v_comp], [p_exp, p_comp], [f_exp, f_comp])
        } else {
            ([v_comp, v_exp], [p_comp, p_exp], [f_comp, f_exp])
        };
        RollState {
            moment_nm: sign * moment,
            volumes_m3,
            pressures_pa,
            forces_n,
            heave_m: (u - v0) / s.rod_area_m2,
        }
    }
}

/// The free heave in normalised form: w with (w − x)^−k + (w + x)^−k = 2, x = d / V_stat;
/// returns w and the two terms (w ∓ x)^−k. The left side is convex and decreasing in w,
/// so Newton from the left of the root climbs to it monotonically; from the right, its
/// first step lands left of the root. Both 1 and x + 2^(−1/k) are below the root (each
/// term alone is at most 2): iterates are kept above that bound. The start is the series
/// w = 1 + (k+1)/2 x² − (k+1)(k+3)(2k+1)/24 x⁴ + …, two Newton steps from the root at
/// the rolls the limits reach.
fn heave_solve(x: f64, k: f64, two_pow_minus_inv_k: f64) -> (f64, f64, f64) {
    let lower = f64::max(1.0, x + two_pow_minus_inv_k);
    let x2 = x * x;
    let c2 = 0.5 * (k + 1.0);
    let guess = if x < 0.5 {
        1.0 + c2 * x2 - (k + 1.0) * (k + 3.0) * (2.0 * k + 1.0) / 24.0 * x2 * x2
    } else {
        (1.0 + c2 * x2).min(x + 1.0)
    };
    let mut w = guess.max(lower);
    for _ in 0..50 {
        let (a, b) = (w - x, w + x);
        let (ak, bk) = (a.powf(-k), b.powf(-k));
        let step = (ak + bk - 2.0) / (-k * (ak / a + bk / b));
        if step.abs() <= 1e-8 && w - step >= lower {
            // Quadratic convergence: the error after this step is ~1e-16. Carry the
            // terms along to first order instead of evaluating them again.
            return (
                w - step,
                ak * (1.0 + k * step / a),
                bk * (1.0 + k * step / b),
            );
        }
        w = (w - step).max(lower);
    }
    let (a, b) = (w - x, w + x);
    (w, a.powf(-k), b.powf(-k))
}

/// Why these suspension data cannot hold the tractor, if they cannot: the static gas
/// volume must leave the actuators a useful stroke (at least 1° of roll before a lock).
pub fn holds(s: &Suspension, static_front_load_n: f64) -> Result<(), String> {
    let l = HydroPneumatic::new(&Suspension {
        heave: Heave::Blocked,
        roll_stop_deg: 90.0,
        ..s.clone()
    })
    .at_load(static_front_load_n);
    if l.lock_rad < 1f64.to_radians() {
        return Err(format!(
            "at the static front axle load {static_front_load_n:.0} N the gas is compressed to {:.3} L per tank ({:.1} bar): the actuators would lock after {:.2}° of roll; the tanks are too small or the precharge too low",
            l.static_volume_m3 * 1e3,
            l.static_pressure_pa / 1e5,
            l.lock_rad.to_degrees()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Table A1 with the actuators at the wheels.
    fn table_a1(heave: Heave) -> Suspension {
        Suspension {
            roll_centre_height_m: 0.244,
            tank_volume_m3: 0.5e-3,
            tank_precharge_pa: 5e5,
            piston_area_m2: 3.85e-3,
            rod_area_m2: 2.83e-3,
            gas_exponent: 1.4,
            actuator_lever_arm_m: 0.7,
            heave,
            roll_stop_deg: 8.0,
        }
    }

    /// The paper's tractor: 3000 kg, b = 1.0 m of p = 2.2 m.
    const FRONT_LOAD_N: f64 = 3000.0 * 9.81 * 1.0 / 2.2;
    const BOTH: [Heave; 2] = [Heave::Free, Heave::Blocked];

    #[test]
    fn static_state_follows_eq_a1() {
        for heave in BOTH {
            let hp = HydroPneumatic::new(&table_a1(heave));
            let l = hp.at_load(FRONT_LOAD_N);
            assert!((l.static_pressure_pa - FRONT_LOAD_N / (2.0 * 2.83e-3)).abs() < 1e-6);
            let v = 0.5e-3 * (5e5 / l.static_pressure_pa).powf(1.0 / 1.4);
            assert!((l.static_volume_m3 - v).abs() < 1e-15);
            // At rest: no heave, both actuators carry half the load (eq. A4).
            let r = l.roll(0.0);
            assert_eq!(r.moment_nm, 0.0);
            assert!((r.forces_n[0] - FRONT_LOAD_N / 2.0).abs() < 1e-6);
            assert!((r.forces_n[1] - FRONT_LOAD_N / 2.0).abs() < 1e-6);
            assert!(r.heave_m.abs() < 1e-12);
        }
    }

    #[test]
    fn roll_moment_is_odd_and_monotone_up_to_the_lock() {
        for heave in BOTH {
            let hp = HydroPneumatic::new(&table_a1(heave));
            for load in [3000.0, 6000.0, 10_000.0, FRONT_LOAD_N, 20_000.0, 30_000.0] {
                let l = hp.at_load(load);
                let end = l.lock_rad;
                let mut last = 0.0;
                for i in 1..=400 {
                    let rho = end * f64::from(i) / 400.0;
                    let m = l.roll(rho).moment_nm;
                    assert_eq!(l.roll(-rho).moment_nm, -m, "{heave:?}: odd at {rho}");
                    assert!(m > last, "{heave:?}: monotone at {load} N, roll {rho} rad");
                    if heave == Heave::Free {
                        // Saturating toward 2 P_stat B a.
                        assert!(m < 2.0 * l.static_pressure_pa * (2.0 * 3.85e-3 - 2.83e-3) * 0.7);
                    }
                    last = m;
                }
            }
        }
    }

    #[test]
    fn small_angle_stiffness_matches_the_closed_form() {
        for heave in BOTH {
            let hp = HydroPneumatic::new(&table_a1(heave));
            for load in [3000.0, 8000.0, FRONT_LOAD_N, 25_000.0] {
                let k = hp.linear_stiffness_nm_per_rad(load);
                let h = 1e-6;
                let l = hp.at_load(load);
                let numeric = (l.roll(h).moment_nm - l.roll(-h).moment_nm) / (2.0 * h);
                assert!(
                    (numeric - k).abs() < 1e-5 * k,
                    "{heave:?} at {load} N: numeric {numeric}, closed form {k}"
                );
            }
            // paper-reading.md: about 4.7e5 N·m/rad for the paper's tractor.
            let k = hp.linear_stiffness_nm_per_rad(FRONT_LOAD_N);
            assert!((k - 4.67e5).abs() < 0.01e5, "{k}");
        }
    }

    #[test]
    fn free_heave_keeps_the_summed_actuator_force_equal_to_the_front_load() {
        let hp = HydroPneumatic::new(&table_a1(Heave::Free));
        let l = hp.at_load(FRONT_LOAD_N);
        for i in 0..=40 {
            let r = l.roll(f64::from(i) * 0.25f64.to_radians());
            let sum = r.forces_n[0] + r.forces_n[1];
            assert!(
                (sum - FRONT_LOAD_N).abs() < 1e-9 * FRONT_LOAD_N,
                "{i}: {sum}"
            );
            assert!(r.volumes_m3.iter().all(|&v| v > 0.0));
            assert!(i == 0 || r.heave_m > 0.0, "the body rises as it rolls");
        }
    }

    #[test]
    fn blocked_heave_locks_where_the_compressed_gas_volume_reaches_zero() {
        let hp = HydroPneumatic::new(&table_a1(Heave::Blocked));
        let l = hp.at_load(FRONT_LOAD_N);
        // paper-reading.md: the lock near 2.8° for the paper's tractor.
        let expected = (l.static_volume_m3 / (2.0 * 3.85e-3 - 2.83e-3) / 0.7).asin();
        assert!((l.lock_rad - expected).abs() < 1.1e-3 * expected);
        assert!(
            (l.lock_rad.to_degrees() - 2.77).abs() < 0.01,
            "{}",
            l.lock_rad.to_degrees()
        );
        let r = l.roll(l.lock_rad);
        assert!(
            r.volumes_m3[1] < 1.01e-3 * l.static_volume_m3,
            "{:?}",
            r.volumes_m3
        );
        // Stiffening without bound toward the lock.
        assert!(r.moment_nm > 1e3 * hp.linear_stiffness_nm_per_rad(FRONT_LOAD_N) * l.lock_rad);
        assert!(r.moment_nm > 1e7, "{}", r.moment_nm);
        // Past the lock the roll does not grow.
        assert_eq!(l.roll(2.0 * l.lock_rad).moment_nm, r.moment_nm);
        // Pure roll: no heave, and the summed force exceeds the load (the blocked
        // heave carries the difference).
        assert_eq!(r.heave_m, 0.0);
    }

    #[test]
    fn a_tank_too_small_is_refused() {
        let mut s = table_a1(Heave::Free);
        assert!(holds(&s, FRONT_LOAD_N).is_ok());
        s.tank_volume_m3 = 0.02e-3;
        let e = holds(&s, FRONT_LOAD_N).unwrap_err();
        assert!(e.contains("lock after"), "{e}");
    }
}
