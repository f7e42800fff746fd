//! Settling (issue #25): with an IMU alone the attitude is not known at power-up; the
//! statuses say SETTLING (level 5, no slope) until the estimator's own 99 % bound on the
//! tilt is within 0.5°, and the first slope they then give is right. Simulated starts
//! standing on slopes of 0°, 10°, 21° and just below β1 at every σ step of 45°, with the
//! sensor noise of the estimator issue (accelerometer 0.5 m/s² white per 100 Hz sample
//! plus a 14 Hz vibration of 0.8 / 0.8 / 1.5 m/s², gyro 0.2 °/s white plus ±0.3 °/s bias),
//! replayed through the daemon's core; a start on the move, the IMU coming back after a
//! gap, the restart at a looped log's wrap; the flags of sensors that are not configured.
//!
//! `cargo test --test it estimator_settling:: -- --nocapture` prints the figures of
//! docs/estimator.md.

use std::path::Path;

use rollwatch_core::can::profile::Role;
use rollwatch_core::estimator::flags;
use rollwatch_core::status::StabilityStatus;
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::replay::pipeline_for;
use rollwatch_io::simulate::{Scenario, Truth, simulate};

use crate::estimator_drives::{angle_diff, sensors, truth_at};

/// Level numbers as published.
const OK: u8 = 0;
const SETTLING: u8 = 5;

/// The default tractor with its inclinometer taken out of the configuration, the
/// tyre-roll correction on the tyres as configured (those the simulated body rolls on:
/// these tests measure settling; the default's stiffness tolerance adds a deliberate
/// positive bias of its own, measured in `estimator_drives`).
fn imu_only() -> VehicleConfig {
    let mut cfg = crate::common::paper_config();
    cfg.sensors.retain(|s| s.role != Role::Inclination);
    cfg.estimator.tyre_stiffness_tolerance_pct = 0.0;
    cfg
}

/// A start standing still for `seconds` on a plane of `beta_deg`, oriented at σ: the
/// fall line points north, the tractor's heading puts uphill σ to its left.
fn standing(beta_deg: f64, sigma_deg: f64, seconds: f64, seed: u64) -> String {
    let heading = (sigma_deg + 180.0).rem_euclid(360.0);
    format!(
        "[scenario]\nname = \"standing\"\nseed = {seed}\n\
         [terrain]\nslope_deg = {beta_deg}\naspect_deg = 0.0\n\
         [[path]]\nkind = \"stop\"\nduration_s = {seconds}\nheading_deg = {heading}\n"
    )
}

/// Simulates `scenario` with the sensor text given and replays it through the core of
/// `cfg`: every status with its time from the start of the log (s), and the truth.
fn run(
    scenario: &str,
    sensor_text: &str,
    cfg: &VehicleConfig,
) -> (Vec<(f64, StabilityStatus)>, Vec<Truth>) {
    let sc = Scenario::parse(&format!("{scenario}\n{sensor_text}"), Path::new("s.toml")).unwrap();
    let (frames, truth) = simulate(&sc, &crate::common::paper_config()).unwrap();
    let mut p = pipeline_for(cfg, None).unwrap();
    let t0 = (sc.scenario.start_s * 1e9) as i64;
    let rows = frames
        .iter()
        .filter_map(|lf| {
            let o = p.handle_frame(&lf.frame)?;
            Some(((lf.frame.t_ns - t0) as f64 * 1e-9, o.status))
        })
        .collect();
    (rows, truth)
}

/// What a start gave: when the first slope came and how far off it was.
#[derive(Debug, Clone, Copy)]
struct Start {
    first_s: f64,
    beta_err_deg: f64,
    sigma_err_deg: f64,
    /// Statuses that said OK where the truth was CAUTION or worse.
    false_ok: usize,
    /// Statuses before the first slope that were neither SETTLING nor FAULT.
    unsettled_levels: usize,
}

fn judge(rows: &[(f64, StabilityStatus)], truth: &[Truth]) -> Start {
    let first = rows
        .iter()
        .find(|(_, s)| s.beta_deg.is_finite())
        .expect("a slope within the drive");
    let tr = truth_at(truth, first.0);
    let sigma_err_deg = if tr.beta_deg >= 5.0 {
        angle_diff(first.1.sigma_deg, tr.sigma_deg).abs()
    } else {
        0.0
    };
    Start {
        first_s: first.0,
        beta_err_deg: (first.1.beta_deg - tr.beta_deg).abs(),
        sigma_err_deg,
        false_ok: rows
            .iter()
            .filter(|(t, s)| s.level == OK && truth_at(truth, *t).level as u8 >= 1)
            .count(),
        unsettled_levels: rows
            .iter()
            .take_while(|(_, s)| !s.beta_deg.is_finite())
            .filter(|(_, s)| s.level < 4)
            .count(),
    }
}

/// β just below the first lift at σ (the bare tractor's envelope, model B).
fn below_beta1(sigma_deg: f64) -> f64 {
    use rollwatch_core::model::rigid::PivotCase;
    use rollwatch_core::vehicle::ModelKind;
    let cfg = crate::common::paper_config();
    let env = crate::common::envelope(&cfg, ModelKind::B, PivotCase::Stop, None);
    env.limits_at(sigma_deg).beta1_deg - 0.5
}

/// Every standing start of the issue: (β, σ).
fn starts() -> Vec<(f64, f64)> {
    let mut v = vec![(0.0, 0.0)];
    for k in -3..=4 {
        let sigma = f64::from(k) * 45.0;
        for beta in [10.0, 21.0, below_beta1(sigma)] {
            v.push((beta, sigma));
        }
    }
    v
}

#[test]
fn a_standing_start_with_the_imu_alone_says_settling_then_a_slope_within_half_a_degree() {
    let cfg = imu_only();
    let mut worst: (f64, f64, f64) = (0.0, 0.0, 0.0);
    let mut times = vec![];
    println!("| β | σ | first slope | β error | σ error |");
    println!("|---|---|---|---|---|");
    for (i, (beta, sigma)) in starts().into_iter().enumerate() {
        let (rows, truth) = run(
            &standing(beta, sigma, 10.0, 40 + i as u64),
            &sensors(false),
            &cfg,
        );
        let s = judge(&rows, &truth);
        println!(
            "| {beta:.1}° | {sigma:+.0}° | {:.2} s | {:.2}° | {:.2}° |",
            s.first_s, s.beta_err_deg, s.sigma_err_deg
        );
        assert!(s.beta_err_deg <= 0.5, "β {beta} σ {sigma}: {s:?}");
        assert!(s.sigma_err_deg <= 3.0, "β {beta} σ {sigma}: {s:?}");
        assert_eq!(
            s.false_ok, 0,
            "β {beta} σ {sigma}: OK on a slope that is not: {s:?}"
        );
        assert_eq!(
            s.unsettled_levels, 0,
            "β {beta} σ {sigma}: a level before the slope: {s:?}"
        );
        // Until then every status says SETTLING (none FAULT: nothing was lost).
        if std::env::var("DBG").is_ok() {
            for (t, st) in rows
                .iter()
                .take_while(|(_, s)| !s.beta_deg.is_finite())
                .take(4)
            {
                println!(
                    "  {t:.3} level {} flags {:?}",
                    st.level,
                    rollwatch_core::status::flag_words(st.flags)
                );
            }
        }
        assert!(
            rows.iter()
                .take_while(|(_, s)| !s.beta_deg.is_finite())
                .all(|(_, s)| s.level == SETTLING && s.flags & flags::ATTITUDE_SETTLING != 0),
            "β {beta} σ {sigma}: not SETTLING before the slope"
        );
        worst = (
            worst.0.max(s.first_s),
            worst.1.max(s.beta_err_deg),
            worst.2.max(s.sigma_err_deg),
        );
        times.push(s.first_s);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "{} starts: first slope median {:.2} s, worst {:.2} s; worst β error {:.2}°, σ error {:.2}°",
        times.len(),
        times[times.len() / 2],
        worst.0,
        worst.1,
        worst.2
    );
    // The 1.0 s is not reachable with this noise at a 99 % bound (docs/estimator.md,
    // "Settling": 0.5 m/s² white per sample bounds the tilt of a 1 s mean to 0.29° per
    // axis, 1σ); the figure measured is held here so that it does not grow.
    assert!(worst.0 <= 6.0, "worst first slope {:.2} s", worst.0);
}

/// The worst first slope over every start with white accelerometer noise `noise_mps2`
/// (the vibration and gyro), each start within the bound and never a false OK.
fn worst_first_slope(noise_mps2: f64) -> f64 {
    let cfg = imu_only();
    let text = sensors(false).replace(
        "accel_noise_mps2 = 0.5",
        &format!("accel_noise_mps2 = {noise_mps2}"),
    );
    let mut worst = 0f64;
    for (i, (beta, sigma)) in starts().into_iter().enumerate() {
        let (rows, truth) = run(&standing(beta, sigma, 6.0, 80 + i as u64), &text, &cfg);
        let s = judge(&rows, &truth);
        assert!(
            s.beta_err_deg <= 0.5 && s.sigma_err_deg <= 3.0,
            "β {beta} σ {sigma}: {s:?}"
        );
        assert_eq!(s.false_ok, 0, "β {beta} σ {sigma}: {s:?}");
        worst = worst.max(s.first_s);
    }
    println!("accelerometer white noise {noise_mps2} m/s²: worst first slope {worst:.2} s");
    worst
}

/// A field-grade IMU (0.02 m/s² white per 100 Hz sample, 0.2 mg — still several times a
/// MEMS IMU's datasheet noise — with the 14 Hz vibration): the bound is met within
/// the 1.0 s on every start. The noisier ones are printed for docs/estimator.md.
#[test]
fn a_field_grade_imu_settles_within_a_second() {
    assert!(worst_first_slope(0.02) <= 1.0);
    for noise in [0.05, 0.1, 0.2] {
        worst_first_slope(noise);
    }
}

/// Entered on the move (a daemon restarted in the field): SETTLING until the filter and
/// the accelerometer agree within the bound; the first slope within 0.5°.
#[test]
fn a_start_on_the_move_settles_once_the_filter_agrees_with_gravity() {
    let cfg = imu_only();
    for (name, beta, sigma) in [("contour 15°", 15.0, 90.0), ("level", 0.0, 0.0)] {
        let heading = (sigma + 180.0f64).rem_euclid(360.0);
        let text = format!(
            "[scenario]\nname = \"moving\"\nseed = 9\n[terrain]\nslope_deg = {beta}\naspect_deg = 0.0\n\
             [[path]]\nkind = \"straight\"\nduration_s = 60\nspeed_mps = 2.0\nheading_deg = {heading}\n"
        );
        let text = text.replacen(
            "kind = \"straight\"",
            "kind = \"straight\"\naccel_mps2 = 100.0",
            1,
        );
        let (rows, truth) = run(&text, &sensors(false), &cfg);
        let s = judge(&rows, &truth);
        println!(
            "on the move, {name}: first slope at {:.2} s, β error {:.2}°, σ error {:.2}°",
            s.first_s, s.beta_err_deg, s.sigma_err_deg
        );
        assert!(s.beta_err_deg <= 0.5, "{name}: {s:?}");
        assert!(s.sigma_err_deg <= 3.0, "{name}: {s:?}");
        assert_eq!(s.false_ok, 0, "{name}: {s:?}");
        assert_eq!(s.unsettled_levels, 0, "{name}: {s:?}");
    }
}

/// The IMU silent for a second mid-drive: FAULT while it is away (it is configured and
/// silent), then SETTLING, then a slope within the bound again; never a stale slope.
#[test]
fn the_imu_back_after_a_gap_settles_again() {
    let cfg = imu_only();
    let text = format!(
        "{}\n[[fault]]\nkind = \"dropout\"\nsensor = \"acceleration\"\nfrom_s = 12.0\nto_s = 13.0\n\
         [[fault]]\nkind = \"dropout\"\nsensor = \"angular_rate\"\nfrom_s = 12.0\nto_s = 13.0\n",
        standing(21.0, 90.0, 25.0, 5)
    );
    let (rows, truth) = run(&text, &sensors(false), &cfg);
    let after: Vec<_> = rows.iter().filter(|(t, _)| *t >= 12.0).copied().collect();
    let back = after
        .iter()
        .position(|(t, s)| *t > 13.0 && s.level == SETTLING)
        .expect("SETTLING once the IMU is back");
    assert!(
        after[..back]
            .iter()
            .all(|(_, s)| !s.beta_deg.is_finite() || s.level != SETTLING),
        "no slope while settling"
    );
    let s = judge(&after[back..], &truth);
    println!(
        "IMU back at 13 s: first slope at {:.2} s, β error {:.2}°",
        s.first_s, s.beta_err_deg
    );
    assert!(s.beta_err_deg <= 0.5, "{s:?}");
    assert_eq!(s.false_ok, 0, "{s:?}");
    // While it was away (from its timeout on), FAULT: configured and silent.
    assert!(
        after
            .iter()
            .filter(|(t, _)| *t > 12.3 && *t < 13.0)
            .all(|(_, s)| s.level == 4 && s.flags & flags::STALE_IMU != 0),
        "FAULT while the IMU is away"
    );
}

/// A looped log starts again: the estimator restarts (a new drive), and its first
/// statuses say SETTLING, never FAULT — nothing was lost. With the inclinometer the slope
/// is back at its first frame.
#[test]
fn a_restart_at_the_wrap_settles_and_never_says_fault() {
    let cfg = crate::common::paper_config();
    let log = std::fs::read_to_string("replay/contour-15.log").unwrap();
    let frames: Vec<_> = log
        .lines()
        .take(300)
        .filter_map(|l| match rollwatch_io::can::candump::parse_line(l) {
            Ok(rollwatch_io::can::candump::Record::Frame(f)) => Some(f),
            _ => None,
        })
        .collect();
    let mut p = pipeline_for(&cfg, None).unwrap();
    let mut levels = vec![];
    for pass in 0..3 {
        if pass > 0 {
            p.restart();
        }
        for f in &frames {
            if let Some(o) = p.handle_frame(&f.frame) {
                levels.push((pass, o.status.level, o.status.flags));
            }
        }
    }
    assert!(
        levels.iter().all(|(_, l, _)| *l != 4),
        "a FAULT at a wrap: {:?}",
        levels
            .iter()
            .filter(|(_, l, _)| *l == 4)
            .take(3)
            .collect::<Vec<_>>()
    );
    for pass in 0..3 {
        let n = levels
            .iter()
            .filter(|(p, l, _)| *p == pass && *l == SETTLING)
            .count();
        assert!(
            n <= 3,
            "pass {pass}: {n} statuses SETTLING with the inclinometer"
        );
    }
}

/// IMU only: no status says NO INCLINOMETER DATA (there is none to be silent); they say
/// where the slope comes from. With an inclinometer configured and silent, they do.
#[test]
fn a_sensor_that_is_not_configured_is_not_flagged_silent() {
    let (rows, _) = run(&standing(10.0, 90.0, 8.0, 3), &sensors(false), &imu_only());
    let settled: Vec<_> = rows
        .iter()
        .filter(|(_, s)| s.beta_deg.is_finite())
        .collect();
    assert!(settled.len() > 100);
    for (t, s) in &settled {
        assert_eq!(
            s.flags & flags::STALE_INCLINATION,
            0,
            "at {t:.2} s: {:?}",
            s.flags
        );
        assert_ne!(s.flags & flags::IMU_SLOPE, 0, "at {t:.2} s: {:?}", s.flags);
        let words = rollwatch_core::status::flag_words(s.flags);
        assert!(words.contains(&"SLOPE FROM IMU"), "{words:?}");
        assert!(!words.contains(&"NO INCLINOMETER DATA"), "{words:?}");
    }
    // The full configuration, the inclinometer silent: it is configured, so it is said.
    let (rows, _) = run(
        &standing(10.0, 90.0, 8.0, 3),
        &sensors(false),
        &crate::common::paper_config(),
    );
    let settled: Vec<_> = rows
        .iter()
        .filter(|(_, s)| s.beta_deg.is_finite())
        .collect();
    assert!(settled.len() > 100);
    assert!(
        settled.iter().all(
            |(_, s)| s.flags & flags::STALE_INCLINATION != 0 && s.flags & flags::IMU_SLOPE != 0
        )
    );
}

/// The rule's own claim: its bound holds with 99 % confidence. 200 seeded standing starts
/// (level, where the whole tilt error is β's, and 21° at σ = 90°) with the noise:
/// at most 1 % beyond 0.5°, none beyond 0.75°.
#[test]
fn the_settling_bound_holds_its_confidence_over_200_starts() {
    let cfg = imu_only();
    let mut errs = vec![];
    let mut times = vec![];
    for seed in 0..200 {
        let (beta, sigma) = if seed % 2 == 0 {
            (0.0, 0.0)
        } else {
            (21.0, 90.0)
        };
        let (rows, truth) = run(
            &standing(beta, sigma, 9.0, 1000 + seed),
            &sensors(false),
            &cfg,
        );
        let s = judge(&rows, &truth);
        assert_eq!(s.false_ok, 0, "seed {seed}: {s:?}");
        errs.push(s.beta_err_deg);
        times.push(s.first_s);
    }
    errs.sort_by(f64::total_cmp);
    times.sort_by(f64::total_cmp);
    let over = errs.iter().filter(|e| **e > 0.5).count();
    println!(
        "200 starts: β error median {:.2}°, 95th percentile {:.2}°, worst {:.2}°, {over} beyond 0.5°; \
         first slope median {:.2} s, 95th percentile {:.2} s, worst {:.2} s",
        errs[100], errs[190], errs[199], times[100], times[190], times[199]
    );
    assert!(over <= 2, "{over} of 200 beyond 0.5°");
    assert!(errs[199] <= 0.75, "worst {:.2}°", errs[199]);
}

/// The daemon loops a log (`rollwatchd --loop`, as the demo does): `rollwatch watch --all`
/// sees no FAULT at any wrap, and the daemon logs no FAULT level (it did, once per wrap).
#[test]
fn a_looping_daemon_never_publishes_fault_at_the_wrap() {
    use crate::common::{iox, rig};
    let d = rig::test_dir("loop-wrap");
    let prefix = rig::prefix("loopwrap");
    let cfg = rig::config(&d, &prefix, "", "");
    // 3 s of contour-15 with every sensor (heading first at each start, as recorded).
    let log: String = std::fs::read_to_string("replay/contour-15.log")
        .unwrap()
        .lines()
        .take(900)
        .map(|l| format!("{l}\n"))
        .collect();
    let log_path = d.join("short.log");
    std::fs::write(&log_path, log).unwrap();
    let mut dmn = rig::rollwatchd(
        &cfg,
        &[
            "--source",
            &format!("log:{}", log_path.display()),
            "--loop",
            "--speed",
            "1",
        ],
    )
    .spawn()
    .unwrap();
    let mut watch = rig::rollwatch(&cfg, &["watch", "--all", "--wait", "10"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Read as it prints (a full pipe would hold it back, and it would rightly see gaps).
    let mut stdout = watch.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut s).unwrap();
        s
    });
    std::thread::sleep(std::time::Duration::from_secs(8));
    unsafe { libc::kill(watch.id() as i32, libc::SIGTERM) };
    watch.wait().unwrap();
    let lines = reader.join().unwrap();
    unsafe { libc::kill(dmn.id() as i32, libc::SIGTERM) };
    let mut err = String::new();
    std::io::Read::read_to_string(dmn.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(dmn.wait().unwrap().success(), "{err}");
    iox::remove_shm(&prefix);
    let wraps = err.matches("the log starts again").count();
    assert!(wraps >= 2, "{wraps} wraps in 8 s: {err}");
    let n = lines.lines().count();
    assert!(n > 300, "{n} lines");
    let faults: Vec<&str> = lines.lines().filter(|l| l.starts_with("FAULT")).collect();
    assert!(
        faults.is_empty(),
        "{} FAULT lines over {wraps} wraps: {:?}",
        faults.len(),
        &faults[..faults.len().min(3)]
    );
    assert!(!err.contains("level=\"FAULT\""), "{err}");
}
