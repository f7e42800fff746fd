//! The estimator on synthetic inputs with known truth (issue #5 acceptance).

use crate::common;

use common::*;
use rollwatch_core::estimator::{Estimator, EstimatorConfig, flags};

const MS: i64 = 1_000_000;

fn estimator() -> Estimator {
    Estimator::new(EstimatorConfig::default(), &paper_config().sensors)
}

#[test]
fn static_tilt_over_the_sphere_is_recovered_to_0_05_deg() {
    // 50 (β, σ) pairs: β up to 45°, σ all the way round, golden-angle spread.
    for k in 0..50 {
        let beta = 0.9 * k as f64;
        let sigma = ((k as f64 * 137.507_764) % 360.0) - 180.0;
        for imu in [false, true] {
            let mut e = estimator();
            // The inclinometer gives the slope at once; the IMU after settling (three
            // blocks of 150 ms within the bound, its low-pass warmed up: 0.57 s).
            for i in 0..100 {
                let t = i * 10 * MS;
                if imu {
                    let u = up(beta, sigma);
                    e.handle_measurement(&accel(t, u.map(|c| c * g())));
                    e.handle_measurement(&gyro(t, [0.0; 3]));
                } else {
                    e.handle_measurement(&inclination(t, beta, sigma));
                }
                if imu && i == 20 {
                    let early = e.estimate(t);
                    assert!(
                        early.terrain.is_none() && early.flags & flags::ATTITUDE_SETTLING != 0,
                        "β {beta} σ {sigma}: a slope from the IMU after 0.2 s: {early:?}"
                    );
                }
            }
            let est = e.estimate(990 * MS);
            let ter = est.terrain.expect("fresh");
            assert!(
                (ter.beta_deg - beta).abs() < 0.05,
                "β {beta} σ {sigma} imu {imu}: got {ter:?}"
            );
            if beta < 0.5 {
                assert!(
                    ter.sigma_deg.is_nan() && est.flags & flags::SIGMA_UNDEFINED != 0,
                    "σ must be flagged at β {beta}"
                );
            } else {
                assert!(
                    angle_diff(ter.sigma_deg, sigma).abs() < 0.05,
                    "β {beta} σ {sigma} imu {imu}: got {ter:?}"
                );
            }
        }
    }
}

#[test]
fn steady_turn_on_flat_ground_is_effective_tilt_not_slope() {
    for (r_rps, side) in [(0.3, 90.0), (-0.3, -90.0)] {
        let mut e = estimator();
        let v = 5.0;
        let lateral = v * r_rps; // +1.5 m/s² toward the inside of a left turn
        // Entered turning (no standstill): settled once the filter agrees with gravity
        // and its bias transient is over (22 s, docs/estimator.md "Settling").
        for i in 0..2500 {
            let t = i * 10 * MS;
            e.handle_measurement(&accel(t, [0.0, lateral, g()]));
            e.handle_measurement(&gyro(t, [0.0, 0.0, r_rps.to_degrees()]));
            if i % 10 == 0 {
                e.handle_measurement(&speed(t, v));
            }
        }
        let est = e.estimate(24_990 * MS);
        let ter = est.terrain.unwrap();
        let eff = est.effective.unwrap();
        let naive = e.naive_accelerometer_slope();
        let want = (1.5f64 / g()).atan().to_degrees();
        println!(
            "turn r={r_rps:+} rad/s: terrain β {:.3}°, β_eff {:.3}° (want {want:.3}°) σ_eff {:+.1}°; naive accelerometer-only slope {:.3}°",
            ter.beta_deg, eff.beta_deg, eff.sigma_deg, naive.beta_deg
        );
        assert!(ter.beta_deg <= 0.5, "terrain {ter:?}");
        assert!((eff.beta_deg - want).abs() <= 0.3, "effective {eff:?}");
        assert!(angle_diff(eff.sigma_deg, side).abs() < 1.0, "σ_eff {eff:?}");
        assert!(
            (naive.beta_deg - want).abs() < 0.05,
            "the naive reading is the effective tilt"
        );
    }
}

#[test]
fn side_slope_with_vibration_and_gyro_bias() {
    // 20° side slope (left side uphill), IMU only: 1 m/s² RMS white noise plus a 12 Hz,
    // 2 m/s² sinusoid on every accelerometer axis; gyro noise 0.1°/s RMS and a 0.5°/s
    // bias on every axis. 100 Hz, 90 s; errors over the last 60 s.
    let (beta, sigma) = (20.0, 90.0);
    let u = up(beta, sigma);
    let mut e = estimator();
    let mut n = Noise::new(7);
    let (mut se_b, mut se_s, mut count) = (0.0, 0.0, 0);
    for i in 0..9000i64 {
        let t = i * 10 * MS;
        let ts = t as f64 * 1e-9;
        let vib = 2.0 * (2.0 * std::f64::consts::PI * 12.0 * ts).sin();
        let f = [0, 1, 2].map(|k| u[k] * g() + n.gauss() + vib);
        e.handle_measurement(&accel(t, f));
        let w = [0, 1, 2].map(|_| 0.5 + 0.1 * n.gauss());
        e.handle_measurement(&gyro(t, w));
        if i >= 3000 {
            let ter = e.estimate(t).terrain.unwrap();
            se_b += (ter.beta_deg - beta).powi(2);
            se_s += angle_diff(ter.sigma_deg, sigma).powi(2);
            count += 1;
        }
    }
    let (rms_b, rms_s) = ((se_b / count as f64).sqrt(), (se_s / count as f64).sqrt());
    println!(
        "20° side slope, vibration + 0.5°/s gyro bias: terrain β RMS error {rms_b:.3}°, σ RMS error {rms_s:.3}°"
    );
    assert!(rms_b <= 0.5, "β RMS {rms_b}");
    assert!(rms_s <= 2.0, "σ RMS {rms_s}");
}

#[test]
fn inclinometer_only_builds_the_effective_slope_from_speed_and_yaw_rate() {
    // Flat ground, compensated inclinometer reads 0; turning left at 5 m/s, 0.3 rad/s
    // from the gyro's z axis only.
    let mut e = estimator();
    for i in 0..300 {
        let t = i * 10 * MS;
        e.handle_measurement(&inclination(t, 0.0, 0.0));
        e.handle_measurement(&gyro(t, [0.0, 0.0, 0.3f64.to_degrees()]));
        if i % 10 == 0 {
            e.handle_measurement(&speed(t, 5.0));
        }
    }
    let est = e.estimate(2_990 * MS);
    assert!(est.terrain.unwrap().beta_deg < 1e-6);
    let eff = est.effective.unwrap();
    assert!(
        (eff.beta_deg - (1.5f64 / g()).atan().to_degrees()).abs() < 0.3,
        "{eff:?}"
    );
    assert!(angle_diff(eff.sigma_deg, 90.0).abs() < 1.0);
}

#[test]
fn braking_tilts_the_effective_slope_forward() {
    // Decelerating at 2 m/s² on flat ground: like facing downhill, σ_eff = 180°.
    let mut e = estimator();
    for i in 0..300i64 {
        let t = i * 10 * MS;
        e.handle_measurement(&inclination(t, 0.0, 0.0));
        e.handle_measurement(&gyro(t, [0.0; 3]));
        if i % 10 == 0 {
            e.handle_measurement(&speed(t, 10.0 - 2.0 * t as f64 * 1e-9));
        }
    }
    let eff = e.estimate(2_990 * MS).effective.unwrap();
    let want = (2.0f64 / g()).atan().to_degrees();
    assert!((eff.beta_deg - want).abs() < 0.3, "{eff:?} want {want}");
    assert!(angle_diff(eff.sigma_deg, 180.0).abs() < 1.0, "{eff:?}");
}

#[test]
fn stale_inclinometer_is_flagged_and_leaves_no_terrain() {
    let mut e = estimator();
    e.handle_measurement(&inclination(0, 10.0, 45.0));
    assert!(e.estimate(100 * MS).terrain.is_some());
    let est = e.estimate(600 * MS);
    assert!(est.terrain.is_none());
    assert!(est.flags & flags::STALE_INCLINATION != 0 && est.flags & flags::NO_TERRAIN != 0);
}

#[test]
fn slope_aspect_follows_heading_and_orientation() {
    // Heading 30° (clockwise from north), left side uphill: uphill lies at 300°, the
    // fall line at 120°.
    let mut e = estimator();
    e.handle_measurement(&inclination(0, 15.0, 90.0));
    e.handle_measurement(&rollwatch_core::can::input::Measurement {
        t_ns: 0,
        sensor: HEADING,
        reading: rollwatch_core::can::profile::Reading::Heading {
            deg: Some(30.0),
            magnetic: Some(false),
        },
    });
    let est = e.estimate(10 * MS);
    assert!((est.aspect_deg.unwrap() - 120.0).abs() < 1e-6, "{est:?}");
}

#[test]
fn mounting_misalignment_is_removed() {
    // A sensor mounted rolled 2° and pitched −1.5°: with that mounting configured, level
    // ground reads level.
    let text = include_str!("../../config/rollwatch.toml").replacen(
        "angle_convention = \"euler\"",
        "angle_convention = \"euler\"\nmounting_rpy_deg = [2.0, -1.5, 0.0]",
        1,
    );
    let cfg = rollwatch_io::config::parse(&text, std::path::Path::new("t.toml")).unwrap();
    let mut e = Estimator::new(EstimatorConfig::default(), &cfg.sensors);
    // What the misaligned sensor reads on level ground: R⁻¹ · up.
    let r =
        nalgebra::UnitQuaternion::from_euler_angles(2f64.to_radians(), -1.5f64.to_radians(), 0.0);
    let us = r.inverse_transform_vector(&nalgebra::Vector3::z());
    let (p, rl) = euler_pitch_roll([us.x, us.y, us.z]);
    e.handle_measurement(&rollwatch_core::can::input::Measurement {
        t_ns: 0,
        sensor: INCLINOMETER,
        reading: rollwatch_core::can::profile::Reading::Inclination {
            pitch_deg: Some(p),
            roll_deg: Some(rl),
            convention: rollwatch_core::can::profile::AngleConvention::Euler,
            degraded: false,
        },
    });
    assert!(e.estimate(1).terrain.unwrap().beta_deg < 1e-9);
}

#[test]
fn effective_slope_group_delay_is_under_30_ms() {
    // Flat ground, 5 m/s, yaw rate ramping 0.1 rad/s per second: the effective lateral
    // acceleration lags the true one by the filter's group delay. Judged half-way between
    // two gyro samples, where the last sample is 5 ms old (the lateral term is carried
    // over that age by the yaw acceleration).
    let mut e = estimator();
    let v = 5.0;
    let mut t = 0i64;
    for i in 0..300 {
        t = i * 10 * MS;
        let r = 0.1 * t as f64 * 1e-9;
        e.handle_measurement(&inclination(t, 0.0, 0.0));
        e.handle_measurement(&gyro(t, [0.0, 0.0, r.to_degrees()]));
        if i % 10 == 0 {
            e.handle_measurement(&speed(t, v));
        }
    }
    let now = t + 5 * MS;
    let eff = e.estimate(now).effective.unwrap();
    let a_est = eff.beta_deg.to_radians().tan() * g();
    let a_true = v * 0.1 * now as f64 * 1e-9;
    let delay_s = (a_true - a_est) / (v * 0.1);
    println!("effective-slope group delay: {:.1} ms", delay_s * 1e3);
    assert!(delay_s.abs() <= 0.030, "delay {delay_s} s");
}
