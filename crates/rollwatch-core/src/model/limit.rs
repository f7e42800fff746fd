//! Robust root finding for limit angles: bracket first, then refine with a bracketing
//! method. Never a bare Newton from a fixed start (it converges to non-physical roots,
//! e.g. β = 325°, where β1 > ~45°, and diverges for model B from poor starts).

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;

/// A margin is "up" (the wheels in question still carry load) only when strictly
/// positive; NaN (no equilibrium) counts as down, which is the conservative reading.
#[inline]
pub fn is_up(margin: f64) -> bool {
    margin > 0.0
}

/// NaN → −1 so that interpolation steps stay finite; the sign is what matters.
#[inline]
fn finite(v: f64) -> f64 {
    if v.is_nan() { -1.0 } else { v }
}

/// Brent's method (as scipy's `brentq`) on `[a, b]` where `fa` and `fb` have opposite
/// signs. Returns x with |bracket| ≤ `xtol` (+ 4ε|x|).
pub fn brent(mut f: impl FnMut(f64) -> f64, a: f64, b: f64, fa: f64, fb: f64, xtol: f64) -> f64 {
    let (mut xpre, mut xcur) = (a, b);
    let (mut fpre, mut fcur) = (finite(fa), finite(fb));
    let (mut xblk, mut fblk) = (0.0, 0.0);
    let (mut spre, mut scur) = (0.0f64, 0.0f64);
    if fpre == 0.0 {
        return xpre;
    }
    if fcur == 0.0 {
        return xcur;
    }
    for _ in 0..200 {
        if fpre != 0.0 && fcur != 0.0 && (fpre < 0.0) != (fcur < 0.0) {
            xblk = xpre;
            fblk = fpre;
            spre = xcur - xpre;
            scur = spre;
        }
        if fblk.abs() < fcur.abs() {
            xpre = xcur;
            xcur = xblk;
            xblk = xpre;
            fpre = fcur;
            fcur = fblk;
            fblk = fpre;
        }
        let delta = (xtol + 4.0 * f64::EPSILON * xcur.abs()) / 2.0;
        let sbis = (xblk - xcur) / 2.0;
        if fcur == 0.0 || sbis.abs() < delta {
            return xcur;
        }
        if spre.abs() > delta && fcur.abs() < fpre.abs() {
            let stry = if xpre == xblk {
                // secant
                -fcur * (xcur - xpre) / (fcur - fpre)
            } else {
                // inverse quadratic interpolation
                let dpre = (fpre - fcur) / (xpre - xcur);
                let dblk = (fblk - fcur) / (xblk - xcur);
                -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            };
            if 2.0 * stry.abs() < spre.abs().min(3.0 * sbis.abs() - delta) {
                spre = scur;
                scur = stry;
            } else {
                spre = sbis;
                scur = sbis;
            }
        } else {
            spre = sbis;
            scur = sbis;
        }
        xpre = xcur;
        fpre = fcur;
        if scur.abs() > delta {
            xcur += scur;
        } else {
            xcur += if sbis > 0.0 { delta } else { -delta };
        }
        fcur = finite(f(xcur));
    }
    xcur
}

/// Finds a bracket for a root of a (locally monotone) function near `x0` by stepping
/// outward from it, then refines it with [`brent`]. `None` when no sign change lies in
/// `[lo, hi]` along the way. For inner solves (roll angles), warm-started from the
/// previous solution.
pub fn root_near(
    mut f: impl FnMut(f64) -> f64,
    x0: f64,
    first_step: f64,
    lo: f64,
    hi: f64,
    xtol: f64,
) -> Option<f64> {
    let f0 = finite(f(x0));
    if f0 == 0.0 {
        return Some(x0);
    }
    let mut step = first_step;
    let (mut a, mut fa) = (x0, f0);
    let (mut b, mut fb) = (x0, f0);
    loop {
        let mut moved = false;
        if a > lo {
            let x = (a - step).max(lo);
            let fx = finite(f(x));
            if (fx < 0.0) != (fa < 0.0) || fx == 0.0 {
                return Some(brent(&mut f, x, a, fx, fa, xtol));
            }
            a = x;
            fa = fx;
            moved = true;
        }
        if b < hi {
            let x = (b + step).min(hi);
            let fx = finite(f(x));
            if (fx < 0.0) != (fb < 0.0) || fx == 0.0 {
                return Some(brent(&mut f, b, x, fb, fx, xtol));
            }
            b = x;
            fb = fx;
            moved = true;
        }
        if !moved {
            return None;
        }
        step *= 2.0;
    }
}

/// A root near `x0` by secant steps, the first one a Newton step with `slope_hint`
/// (the derivative at the previous solution): for smooth, locally monotone inner
/// solves with a good warm start it needs 3–5 evaluations where [`root_near`]'s outward
/// stepping needs 7–8. Once a sign change is seen the bracket goes to [`brent`]. Returns
/// the root and the last secant slope (the next call's hint); `None` when the iterate is
/// pinned at an end of `[lo, hi]` with no sign change (so `f` must be monotone); falls
/// back to [`root_near`] when the secant misbehaves (flat, NaN, not converging).
pub fn secant_near(
    mut f: impl FnMut(f64) -> f64,
    x0: f64,
    slope_hint: f64,
    first_step: f64,
    lo: f64,
    hi: f64,
    xtol: f64,
) -> Option<(f64, f64)> {
    let fallback = |f: &mut dyn FnMut(f64) -> f64, slope: f64| {
        root_near(f, x0, first_step, lo, hi, xtol).map(|x| (x, slope))
    };
    let (mut xa, mut fa) = (x0, f(x0));
    if fa == 0.0 {
        return Some((xa, slope_hint));
    }
    if !fa.is_finite() {
        return fallback(&mut f, slope_hint);
    }
    let mut slope = slope_hint;
    // Steps are capped so a flat stretch cannot throw the iterate across the interval.
    let max_step = (hi - lo) / 8.0;
    let towards = |x: f64, target: f64| x + (target - x).clamp(-max_step, max_step);
    let mut xb = if slope.is_finite() && slope != 0.0 {
        towards(x0, x0 - fa / slope)
    } else {
        x0 + first_step
    }
    .clamp(lo, hi);
    if (xb - xa).abs() <= xtol {
        return Some((xb, slope));
    }
    for _ in 0..40 {
        let fb = f(xb);
        if fb == 0.0 {
            return Some((xb, slope));
        }
        if !fb.is_finite() {
            return fallback(&mut f, slope_hint);
        }
        if (fb < 0.0) != (fa < 0.0) {
            slope = (fb - fa) / (xb - xa);
            let (a, b, fa_, fb_) = if xa < xb {
                (xa, xb, fa, fb)
            } else {
                (xb, xa, fb, fa)
            };
            return Some((brent(&mut f, a, b, fa_, fb_, xtol), slope));
        }
        let s = (fb - fa) / (xb - xa);
        if !s.is_finite() || s == 0.0 {
            return fallback(&mut f, slope_hint);
        }
        slope = s;
        let next = towards(xb, xb - fb / slope).clamp(lo, hi);
        if (next - xb).abs() <= xtol {
            if next == xb && (xb == lo || xb == hi) {
                // Pinned at an end of the interval with no sign change: for the monotone
                // residuals this serves, there is no root in it.
                return None;
            }
            return Some((next, slope));
        }
        (xa, fa) = (xb, fb);
        xb = next;
    }
    fallback(&mut f, slope_hint)
}

/// The first x in `[lo, hi]` where `f` goes from up to down ([`is_up`]), found by a
/// scan of `step` then refined. Regions where `f` is down before it was ever up are
/// skipped: that is how the three-wheel state behaves near β = 0, where it does not hold
/// the tractor at all. `None` when there is no such crossing.
pub fn first_crossing(
    mut f: impl FnMut(f64) -> f64,
    lo: f64,
    hi: f64,
    step: f64,
    xtol: f64,
) -> Option<f64> {
    let mut prev_x = lo;
    let mut prev_v = f(lo);
    let mut seen_up = is_up(prev_v);
    let n = ((hi - lo) / step).ceil() as usize;
    for i in 1..=n {
        let x = (lo + i as f64 * step).min(hi);
        let v = f(x);
        if seen_up && is_up(prev_v) && !is_up(v) {
            return Some(brent(&mut f, prev_x, x, prev_v, v, xtol));
        }
        seen_up |= is_up(v);
        prev_x = x;
        prev_v = v;
    }
    None
}

/// Warm start: the crossing is expected within `delta` of `guess` (the neighbouring σ's
/// answer). Succeeds only if `f` is up at the low end and down at the high end.
pub fn crossing_near(
    mut f: impl FnMut(f64) -> f64,
    guess: f64,
    delta: f64,
    lo: f64,
    hi: f64,
    xtol: f64,
) -> Option<f64> {
    let a = (guess - delta).max(lo);
    let b = (guess + delta).min(hi);
    let fa = f(a);
    if !is_up(fa) {
        return None;
    }
    let fb = f(b);
    if is_up(fb) {
        return None;
    }
    Some(brent(&mut f, a, b, fa, fb, xtol))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brent_finds_cubic_root() {
        let f = |x: f64| x * x * x - 2.0 * x - 5.0;
        let r = brent(f, 2.0, 3.0, f(2.0), f(3.0), 1e-14);
        assert!((r - 2.094_551_481_542_326_5).abs() < 1e-12);
    }

    #[test]
    fn first_crossing_skips_initial_down_region() {
        // Down on (0, 0.2), up on (0.2, 0.7), down after: the answer is 0.7, not 0.
        let f = |x: f64| -(x - 0.2) * (x - 0.7);
        let r = first_crossing(f, 0.0, 1.5, 0.05, 1e-12).unwrap();
        assert!((r - 0.7).abs() < 1e-10);
    }

    #[test]
    fn first_crossing_none_when_never_up() {
        assert!(first_crossing(|x: f64| -1.0 - x, 0.0, 1.0, 0.1, 1e-12).is_none());
    }

    #[test]
    fn nan_counts_as_down() {
        let f = |x: f64| if x > 0.5 { f64::NAN } else { 1.0 };
        let r = first_crossing(f, 0.0, 1.0, 0.1, 1e-12).unwrap();
        assert!((r - 0.5).abs() < 1e-10);
    }

    #[test]
    fn root_near_expands_until_it_brackets() {
        let r = root_near(|x: f64| x - 0.3, 0.0, 1e-3, -1.0, 1.0, 1e-14).unwrap();
        assert!((r - 0.3).abs() < 1e-12);
        assert!(root_near(|x: f64| x * x + 1.0, 0.0, 1e-3, -1.0, 1.0, 1e-14).is_none());
    }

    #[test]
    fn crossing_near_rejects_bad_bracket() {
        let f = |x: f64| 1.0 - x;
        assert!(crossing_near(f, 1.0, 0.1, 0.0, 2.0, 1e-12).is_some());
        assert!(crossing_near(f, 2.0, 0.1, 0.0, 3.0, 1e-12).is_none());
    }

    #[test]
    fn secant_near_converges_reports_the_slope_and_refuses_a_root_outside() {
        let f = |x: f64| 3.0 - 2.0 * x - 0.1 * x.powi(3);
        let (x, slope) = secant_near(f, 0.0, 0.0, 1e-3, -10.0, 10.0, 1e-13).unwrap();
        assert!(f(x).abs() < 1e-10, "{x}");
        assert!(slope < 0.0);
        // With a good hint it lands in a few evaluations.
        let mut n = 0;
        let counted = |x: f64| {
            n += 1;
            f(x)
        };
        secant_near(counted, x + 1e-3, slope, 1e-3, -10.0, 10.0, 1e-13).unwrap();
        assert!(n <= 5, "{n} evaluations");
        // Monotone with its root beyond the interval: pinned at the end, no root.
        assert!(secant_near(|x| 5.0 - x, 0.0, -1.0, 1e-3, -1.0, 1.0, 1e-13).is_none());
        // Already at the root.
        assert_eq!(
            secant_near(|x| 2.0 - x, 2.0, -1.0, 1e-3, 0.0, 4.0, 1e-13),
            Some((2.0, -1.0))
        );
    }
}
