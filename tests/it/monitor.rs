//! The warning state machine on synthetic estimates: levels, hysteresis and hold time,
//! FAULT on stale input and recovery, the worse of effective and terrain, time to limit,
//! safe headings, implement switch.

use crate::common;

use common::*;
use rollwatch_core::envelope::{Envelope, EnvelopeRequest};
use rollwatch_core::estimator::{Estimate, Estimator, EstimatorConfig, SlopeAngles, flags};
use rollwatch_core::monitor::{Level, Monitor, MonitorConfig};

const MS: i64 = 1_000_000;

fn envelopes() -> Vec<Envelope> {
    let cfg = paper_config();
    [None, Some("sprayer".to_string())]
        .into_iter()
        .map(|implement| {
            Envelope::generate(
                &cfg,
                &EnvelopeRequest {
                    implement,
                    step_deg: 0.5,
                    ..EnvelopeRequest::default()
                },
            )
            .unwrap()
        })
        .collect()
}

fn monitor() -> Monitor {
    Monitor::new(
        MonitorConfig::default(),
        envelopes().into_iter().map(Into::into).collect(),
        0,
    )
}

/// An estimate with the same terrain and effective slope.
fn est(t_ns: i64, beta: f64, sigma: f64) -> Estimate {
    est2(t_ns, (beta, sigma), (beta, sigma))
}

fn est2(t_ns: i64, ter: (f64, f64), eff: (f64, f64)) -> Estimate {
    Estimate {
        t_ns,
        terrain: Some(SlopeAngles {
            beta_deg: ter.0,
            sigma_deg: ter.1,
        }),
        terrain_age_ns: 0,
        effective: Some(SlopeAngles {
            beta_deg: eff.0,
            sigma_deg: eff.1,
        }),
        heading_deg: None,
        aspect_deg: None,
        speed_mps: None,
        yaw_rate_dps: None,
        rear_hitch_pct: None,
        front_hitch_pct: None,
        fill_pct: None,
        tyre_roll_deg: None,
        flags: 0,
    }
}

#[test]
fn levels_follow_the_ratio_to_first_wheel_lift() {
    // Model B, σ = 90°: β1 = 27.26°.
    let mut m = monitor();
    let b1 = m.active().limits_at(90.0, Default::default()).beta1_deg;
    for (beta, want) in [
        (5.0, Level::Ok),
        (0.65 * b1, Level::Caution),
        (0.85 * b1, Level::Warning),
        (0.96 * b1, Level::Danger),
    ] {
        let mut fresh = monitor();
        let a = fresh.handle_estimate(&est(0, beta, 90.0), 0);
        assert_eq!(a.level, want, "β {beta}: {a:?}");
        assert!((a.margin1_deg - (b1 - beta)).abs() < 1e-9);
        assert!((a.ratio - beta / b1).abs() < 1e-12);
    }
    // A small margin alone is enough: at σ = 0 (β1 = 51.3°) a 47° slope has a 4.3° margin.
    let a = m.handle_estimate(&est(0, 47.0, 0.0), 0);
    assert_eq!(a.level, Level::Warning, "{a:?}");
}

#[test]
fn raising_is_immediate_lowering_needs_hysteresis_and_hold_time() {
    let mut m = monitor();
    let b1 = m.active().limits_at(90.0, Default::default()).beta1_deg;
    assert_eq!(
        m.handle_estimate(&est(0, 0.85 * b1, 90.0), 0).level,
        Level::Warning
    );
    // Just below the WARNING threshold but inside the hysteresis band: stays WARNING.
    let inside = 0.78 * b1;
    for t in (100..5000).step_by(100) {
        assert_eq!(
            m.handle_estimate(&est(t * MS, inside, 90.0), t * MS).level,
            Level::Warning,
            "t {t} ms"
        );
    }
    // Clearly below (ratio 0.70): held for 2 s, then CAUTION.
    let below = 0.70 * b1;
    let t0 = 5000 * MS;
    for k in 0..20 {
        let t = t0 + k * 100 * MS;
        assert_eq!(
            m.handle_estimate(&est(t, below, 90.0), t).level,
            Level::Warning,
            "held at +{} ms",
            k * 100
        );
    }
    let t = t0 + 2000 * MS;
    assert_eq!(
        m.handle_estimate(&est(t, below, 90.0), t).level,
        Level::Caution
    );
    // A spike during the hold restarts it, and raising is immediate.
    let t = t + 100 * MS;
    assert_eq!(
        m.handle_estimate(&est(t, 0.97 * b1, 90.0), t).level,
        Level::Danger
    );
}

#[test]
fn stale_inclination_raises_fault_within_the_timeout_plus_one_sample_and_recovers() {
    let cfg = paper_config();
    let ecfg = EstimatorConfig::default();
    let mut e = Estimator::new(ecfg, &cfg.sensors);
    let mut m = monitor();
    // 100 Hz inclinometer on a 10° slope, then silence at t = 1 s.
    let mut t = 0;
    while t < 1000 * MS {
        e.handle_measurement(&inclination(t, 10.0, 90.0));
        assert_eq!(m.handle_estimate(&e.estimate(t), t).level, Level::Ok);
        t += 10 * MS;
    }
    let last = t - 10 * MS;
    let mut fault_at = None;
    while t < 3000 * MS {
        let a = *m.handle_timeout(&e.estimate(t), t);
        if t - last > ecfg.inclination_timeout_ns + 10 * MS {
            assert_eq!(
                a.level,
                Level::Fault,
                "stale data not FAULT {} ms after the last sample",
                (t - last) / MS
            );
        }
        if a.level == Level::Fault && fault_at.is_none() {
            fault_at = Some(t);
            assert!(
                a.margin1_deg.is_nan() && a.beta_deg.is_nan(),
                "a blind monitor reports no margin"
            );
            assert!(a.flags & flags::STALE_INCLINATION != 0);
        }
        t += 10 * MS;
    }
    let fault_at = fault_at.expect("FAULT");
    assert!(
        fault_at - last <= ecfg.inclination_timeout_ns + 10 * MS,
        "FAULT {} ms after the last sample",
        (fault_at - last) / MS
    );
    // Fresh data: straight back to the true level.
    e.handle_measurement(&inclination(t, 10.0, 90.0));
    assert_eq!(m.handle_estimate(&e.estimate(t), t).level, Level::Ok);
}

#[test]
fn centripetal_relief_is_not_trusted() {
    // On a 24° side slope a turn's centripetal force lowers the effective slope to 15°:
    // the terrain reading (ratio 0.88) rules.
    let mut m = monitor();
    let a = m.handle_estimate(&est2(0, (24.0, 90.0), (15.0, 90.0)), 0);
    assert!(a.ratio_eff < 0.6 && a.ratio_terrain > 0.8, "{a:?}");
    assert_eq!(a.level, Level::Warning);
    // And the other way: a turn on flat ground that loads the outer wheels.
    let mut m = monitor();
    let a = m.handle_estimate(&est2(0, (0.0, f64::NAN), (25.0, -90.0)), 0);
    assert_eq!(a.level, Level::Warning, "{a:?}");
}

#[test]
fn time_to_limit_from_the_closing_rate() {
    let mut m = monitor();
    // β rising 2°/s at σ = 90° from 5°.
    let b1 = m.active().limits_at(90.0, Default::default()).beta1_deg;
    let mut a = *m.assessment();
    for k in 0..300 {
        let t = k * 10 * MS;
        a = *m.handle_estimate(&est(t, 5.0 + 2.0 * t as f64 * 1e-9, 90.0), t);
    }
    let margin = b1 - (5.0 + 2.0 * 2.99);
    assert!(
        (a.time_to_limit_s - margin / 2.0).abs() < 0.3,
        "ttl {} want {}",
        a.time_to_limit_s,
        margin / 2.0
    );
    // Steady: not closing.
    let mut m = monitor();
    for k in 0..300 {
        let t = k * 10 * MS;
        a = *m.handle_estimate(&est(t, 10.0, 90.0), t);
    }
    assert!(a.time_to_limit_s.is_nan());
}

#[test]
fn fast_closing_margin_is_danger_by_time_to_limit() {
    let mut m = monitor();
    let mut a = *m.assessment();
    for k in 0..200 {
        let t = k * 10 * MS;
        // 12°/s toward the limit: well below the ratio thresholds at first.
        a = *m.handle_estimate(&est(t, 5.0 + 12.0 * t as f64 * 1e-9, 90.0), t);
        if a.level == Level::Danger {
            break;
        }
    }
    assert_eq!(a.level, Level::Danger, "{a:?}");
    assert!(a.ratio < 0.95 && a.time_to_limit_s <= 1.5, "{a:?}");
    assert!(
        a.margin1_deg <= 10.0,
        "DANGER by time to limit needs a margin of 10° or less"
    );
}

#[test]
fn a_quick_small_change_far_from_the_limit_is_not_danger() {
    // The onset of a turn on level ground: β_eff 0 → 4.5° in 0.1 s. The margin closes
    // fast but 22° remain.
    let mut m = monitor();
    let mut a = *m.assessment();
    for k in 0..100 {
        let t = k * 10 * MS;
        let beta = (k as f64 * 0.45).min(4.5);
        a = *m.handle_estimate(&est2(t, (0.2, f64::NAN), (beta.max(0.6), 90.0)), t);
        assert_ne!(a.level, Level::Danger, "at {k}: {a:?}");
    }
    assert_eq!(a.level, Level::Ok);
}

#[test]
fn safe_headings_show_which_way_to_turn() {
    let mut m = monitor();
    // 24° side slope, left side uphill: now at WARNING; turning 90° right puts the
    // front downhill (σ = 180°), safe; turning 180° puts the right side uphill, unsafe.
    let a = m.handle_estimate(&est(0, 24.0, 90.0), 0);
    let unsafe_at = |deg: usize| a.unsafe_sectors & (1u128 << (deg / 5)) != 0;
    assert!(
        unsafe_at(0) && !unsafe_at(90) && unsafe_at(180) && !unsafe_at(270),
        "{:072b}",
        a.unsafe_sectors
    );
}

#[test]
fn implement_switch_swaps_the_envelope() {
    let mut m = monitor();
    // Bare tractor: β1(−106.5°) ≈ 27.7°, so 14° is OK.
    let a = *m.handle_estimate(&est(0, 14.0, -106.5), 0);
    assert_eq!(a.level, Level::Ok);
    assert!(m.set_active(1));
    let a = *m.handle_estimate(&est(10 * MS, 14.0, -106.5), 10 * MS);
    // With the sprayer, β1 there is 15.1°: 14° is DANGER.
    assert_eq!(a.level, Level::Danger, "{a:?}");
    assert_eq!(a.envelope, 1);
    assert!(!m.set_active(7));
}

#[test]
fn no_estimate_is_fault_never_ok() {
    let mut m = monitor();
    let blind = Estimate {
        t_ns: 0,
        terrain: None,
        terrain_age_ns: i64::MAX,
        effective: None,
        heading_deg: None,
        aspect_deg: None,
        speed_mps: None,
        yaw_rate_dps: None,
        rear_hitch_pct: None,
        front_hitch_pct: None,
        fill_pct: None,
        tyre_roll_deg: None,
        flags: flags::NO_TERRAIN,
    };
    assert_eq!(m.handle_estimate(&blind, 0).level, Level::Fault);
}

/// A turn on a 24° slope at 100 Hz: σ sweeps 0 → 360° in 3 s, so the ring changes at
/// every refresh; a blind spell in the middle.
fn turning_on_a_slope() -> Vec<Estimate> {
    (0..300i64)
        .map(|k| {
            let mut e = est(k * 10 * MS, 24.0, k as f64 * 1.2);
            if (140..150).contains(&k) {
                e.terrain = None;
                e.effective = None;
            }
            e
        })
        .collect()
}

#[test]
fn when_the_deferred_ring_is_computed_changes_no_assessment() {
    // `after`: the daemon's order (assess, publish, then the ring); `before`: a caller
    // that leaves it to the next step, as the pipeline then does.
    let (mut after, mut before) = (monitor(), monitor());
    let mut refreshes = 0;
    for e in turning_on_a_slope() {
        before.refresh_ring();
        let b = *before.assess(&e, e.t_ns);
        let a = *after.assess(&e, e.t_ns);
        refreshes += usize::from(after.ring_pending());
        after.refresh_ring();
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "at {} ms", e.t_ns / MS);
    }
    assert!(refreshes >= 25, "{refreshes} deferred refreshes");
}

#[test]
fn a_deferred_ring_is_one_sample_late_and_the_first_of_an_episode_is_not() {
    // `now` computes the ring inside each assessment (handle_estimate); `deferred`
    // leaves it until after the sample (assess, then refresh_ring).
    let (mut now, mut deferred) = (monitor(), monitor());
    let mut previous: Option<u128> = None;
    let mut late = 0;
    for e in turning_on_a_slope() {
        let n = *now.handle_estimate(&e, e.t_ns);
        let pending_before = deferred.ring_pending();
        let d = *deferred.assess(&e, e.t_ns);
        let was_deferred = deferred.ring_pending();
        deferred.refresh_ring();
        assert!(!pending_before);
        if n.level == Level::Fault {
            assert_eq!(d.unsafe_sectors, 0);
            previous = None;
            continue;
        }
        match previous {
            // The first ring after start or a blind spell: computed at once.
            None => assert_eq!(d.unsafe_sectors, n.unsafe_sectors, "at {} ms", e.t_ns / MS),
            // Otherwise the sample carries the ring as it stood after the last one.
            Some(p) => assert_eq!(d.unsafe_sectors, p, "at {} ms", e.t_ns / MS),
        }
        assert_ne!(n.unsafe_sectors, 0, "a 24° side slope has unsafe headings");
        late += usize::from(was_deferred && d.unsafe_sectors != n.unsafe_sectors);
        previous = Some(n.unsafe_sectors);
    }
    assert!(
        late >= 10,
        "the turn changes the ring between refreshes: {late}"
    );
}
