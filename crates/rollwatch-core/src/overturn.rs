//! Overturn detection: the tractor has gone over, as opposed to "it is about to". Plain
//! type fed with each assessment's slope and limit; no clock of its own.
//!
//! The physics. β2(σ) is the slope at which the tractor's centre of gravity stands over
//! its downhill contact line (the paper's overturn limit): beyond it gravity's moment
//! about that line turns the body further over and nothing on the tractor brings it back.
//! So a body whose measured tilt is past β2 by more than the estimator's error, and stays
//! there, is overturning or lies overturned. A bump that throws the body past β2 for a
//! moment (the ground pushing a wheel back) is the one way back, and it lasts as long as
//! the bump: the tilt must stay past the threshold for [`OverturnConfig::hold_ns`]
//! (0.6 s, longer than the 0.5 s roll spike of a ditch at speed). The threshold is
//! β2 + 5° (never above 60°, a tilt no tractor works at; 60° when β2 is not known).
//! Without an attitude (FAULT, SETTLING) nothing is decided: a sensor that fails is not
//! an overturn, and an overturn already detected stays detected. The flag clears only
//! when the tractor has stood upright again (10° inside the threshold) for 10 s: an
//! overturned tractor does not right itself.

/// The rule's constants (stated in docs/recorder.md).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OverturnConfig {
    /// Past β2 by this much before the tilt counts.
    pub beyond_beta2_deg: f64,
    /// The threshold never exceeds this tilt (and is this when β2 is unknown).
    pub absolute_deg: f64,
    /// How long the tilt must stay past the threshold.
    pub hold_ns: i64,
    /// Upright again: this far inside the threshold …
    pub upright_margin_deg: f64,
    /// … for this long clears the flag.
    pub upright_ns: i64,
}

impl Default for OverturnConfig {
    fn default() -> Self {
        OverturnConfig {
            beyond_beta2_deg: 5.0,
            absolute_deg: 60.0,
            hold_ns: 600_000_000,
            upright_margin_deg: 10.0,
            upright_ns: 10_000_000_000,
        }
    }
}

/// Whether the tractor is overturned, from the statuses' slope and limit.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OverturnDetector {
    cfg: OverturnConfig,
    /// Since when the tilt has been past the threshold.
    beyond_since: Option<i64>,
    /// When the overturn was decided (latched).
    overturned_at: Option<i64>,
    /// Since when an overturned tractor has stood upright.
    upright_since: Option<i64>,
}

impl OverturnDetector {
    pub const fn new(cfg: OverturnConfig) -> OverturnDetector {
        OverturnDetector {
            cfg,
            beyond_since: None,
            overturned_at: None,
            upright_since: None,
        }
    }

    /// The tilt past which (held) the tractor is overturned, for a limit `beta2_deg`.
    pub fn threshold_deg(&self, beta2_deg: f64) -> f64 {
        if beta2_deg.is_finite() {
            (beta2_deg + self.cfg.beyond_beta2_deg).min(self.cfg.absolute_deg)
        } else {
            self.cfg.absolute_deg
        }
    }

    /// One assessment: the measured slope `beta_deg` (NaN when blind) and the limit
    /// `beta2_deg` at its time. True while overturned.
    pub fn handle(&mut self, t_ns: i64, beta_deg: f64, beta2_deg: f64) -> bool {
        if beta_deg.is_nan() {
            // Blind: no new decision either way.
            self.beyond_since = None;
            self.upright_since = None;
            return self.overturned_at.is_some();
        }
        let threshold = self.threshold_deg(beta2_deg);
        if beta_deg >= threshold {
            let since = *self.beyond_since.get_or_insert(t_ns);
            self.upright_since = None;
            if self.overturned_at.is_none() && t_ns.saturating_sub(since) >= self.cfg.hold_ns {
                self.overturned_at = Some(t_ns);
            }
        } else {
            self.beyond_since = None;
            if self.overturned_at.is_some() {
                if beta_deg < threshold - self.cfg.upright_margin_deg {
                    let since = *self.upright_since.get_or_insert(t_ns);
                    if t_ns.saturating_sub(since) >= self.cfg.upright_ns {
                        self.overturned_at = None;
                        self.upright_since = None;
                    }
                } else {
                    self.upright_since = None;
                }
            }
        }
        self.overturned_at.is_some()
    }

    /// When the overturn was decided, while it holds.
    pub fn overturned_at(&self) -> Option<i64> {
        self.overturned_at
    }

    /// A replayed log starts again: what it showed is of another time.
    pub fn restart(&mut self) {
        *self = OverturnDetector::new(self.cfg);
    }
}

impl Default for OverturnDetector {
    fn default() -> Self {
        OverturnDetector::new(OverturnConfig::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    /// Feeds `beta(t)` at 100 Hz for `ms` from `t0`; the first time it said overturned.
    fn run(
        d: &mut OverturnDetector,
        t0: i64,
        ms: i64,
        beta2: f64,
        beta: impl Fn(i64) -> f64,
    ) -> Option<i64> {
        let mut first = None;
        for k in 0..ms / 10 {
            let t = t0 + k * 10 * MS;
            if d.handle(t, beta(t - t0), beta2) && first.is_none() {
                first = Some(t - t0);
            }
        }
        first
    }

    #[test]
    fn past_beta2_held_is_an_overturn_and_a_bump_past_it_is_not() {
        let mut d = OverturnDetector::default();
        // A 0.5 s spike to 25° past β2 on a 15° slope: not an overturn.
        let spike = |t: i64| {
            if (1000 * MS..1500 * MS).contains(&t) {
                15.0 + 40.0
            } else {
                15.0
            }
        };
        assert_eq!(run(&mut d, 0, 5000, 38.0, spike), None);
        // A tilt that goes on past β2 + 5° (the fall): decided 0.6 s after it passed.
        let fall = |t: i64| 38.0 + t as f64 / MS as f64 * 0.02;
        let at = run(&mut d, 10_000 * MS, 3000, 38.0, fall).unwrap();
        assert!((850 * MS..=870 * MS).contains(&at), "{at}");
        // It lies on its side: still overturned, blind or not.
        assert!(d.handle(20_000 * MS, 90.0, 38.0));
        assert!(d.handle(20_010 * MS, f64::NAN, f64::NAN));
        // Righted (a crane) and standing for 10 s: clears.
        assert_eq!(run(&mut d, 30_000 * MS, 9_000, 38.0, |_| 5.0), Some(0));
        assert!(!d.handle(40_500 * MS, 5.0, 38.0));
    }

    #[test]
    fn blind_is_never_an_overturn_and_the_limit_is_capped_at_60() {
        let mut d = OverturnDetector::default();
        assert_eq!(run(&mut d, 0, 10_000, f64::NAN, |_| f64::NAN), None);
        // β2 unknown: 60°; a broken β2 of 80°: still 60°.
        assert_eq!(d.threshold_deg(f64::NAN), 60.0);
        assert_eq!(d.threshold_deg(80.0), 60.0);
        assert_eq!(d.threshold_deg(35.0), 40.0);
        // Upside down with β2 unknown: decided after the hold.
        let at = run(&mut d, 20_000 * MS, 2000, f64::NAN, |_| 170.0).unwrap();
        assert_eq!(at, 600 * MS);
        d.restart();
        assert!(!d.handle(0, 5.0, 38.0));
        // Blind in the middle of the hold restarts it.
        let mut d = OverturnDetector::default();
        let gap = |t: i64| {
            if (300 * MS..400 * MS).contains(&t) {
                f64::NAN
            } else {
                70.0
            }
        };
        assert_eq!(run(&mut d, 0, 1100, 38.0, gap), Some(1000 * MS));
    }
}
