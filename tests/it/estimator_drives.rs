//! The estimator on simulated drives with a field sensor model (issue #19): per drive and
//! sensor set, the RMS errors of the published β, σ (β ≥ 5°) and β_eff against the
//! simulator's truth, the β bias, and the effective slope's group delay. The drives and the
//! noise are those of the issue: accelerometer white noise 0.5 m/s² per axis plus a 14 Hz
//! engine vibration of 0.8 / 0.8 / 1.5 m/s² (x, y, z), gyro white noise 0.2 °/s plus a
//! constant bias of ±0.3 °/s per axis, heading noise 0.1°, speed noise 0.01 m/s, 0–0.5 ms
//! bus jitter; the body rolls on its tyres (model B) unless said otherwise. Seeds fixed.
//!
//! `cargo test --test it estimator_drives:: -- --nocapture` prints the table of
//! docs/estimator.md.

use std::path::{Path, PathBuf};

use rollwatch_core::vehicle::{AttitudeFilter, VehicleConfig};
use rollwatch_io::replay::pipeline_for;
use rollwatch_io::simulate::{Scenario, Truth, simulate};

/// The sensor model of the issue, as a scenario's `[sensors]` table (`inclinometer_hz`
/// 0: IMU only).
pub(crate) fn sensors(inclinometer: bool) -> String {
    if let Ok(v) = std::env::var("PROBE_SENSORS") {
        return v;
    }
    format!(
        "[sensors]\ninclinometer_hz = {}\nimu_hz = 100.0\nheading_hz = 10.0\nspeed_hz = 10.0\n\
         accel_noise_mps2 = 0.5\nvibration_mps2 = [0.8, 0.8, 1.5]\nvibration_hz = 14.0\n\
         gyro_noise_dps = 0.2\ngyro_bias_dps = [0.3, -0.3, 0.3]\nheading_noise_deg = 0.1\n\
         speed_noise_mps = 0.01\njitter_ms = 0.5\nangle_noise_deg = 0.02\n",
        if inclinometer { 100.0 } else { 0.0 }
    )
}

/// A contour pass where the side slope steepens from 10° to 30°: a height grid whose
/// slope toward the south grows eastward, driven east along its level line.
fn steepening_contour() -> String {
    // h(x, y) = y·tan β(x), β from 10° at x = 0 to 30° at x = 190 m; the tractor on y = 0.
    let cols = 21;
    let rows: Vec<String> = (-2..=2)
        .map(|r| {
            let y = r as f64 * 10.0;
            let row: Vec<String> = (0..cols)
                .map(|c| {
                    let beta = 10.0 + 20.0 * (c as f64 / (cols - 1) as f64);
                    format!("{:.4}", y * beta.to_radians().tan())
                })
                .collect();
            format!("[{}]", row.join(", "))
        })
        .collect();
    format!(
        "[scenario]\nname = \"steepening-contour\"\nseed = 11\n\
         [terrain]\ngrid_cell_m = 10.0\nstart_xy_m = [2.0, 20.0]\ngrid_heights_m = [{}]\n\
         [[path]]\nkind = \"stop\"\nduration_s = 5\nheading_deg = 90.0\n\
         [[path]]\nkind = \"straight\"\nduration_s = 60\nspeed_mps = 3.0\n",
        rows.join(", ")
    )
}

/// A slalom on flat ground at 6 m/s: R = 8 m arcs left and right (0.75 rad/s), the yaw
/// rate reversing at 200 °/s² between them (β_eff swings ±24.6° at up to ~100 °/s).
fn slalom() -> String {
    let mut s = String::from(
        "[scenario]\nname = \"slalom\"\nseed = 12\n[terrain]\nslope_deg = 0.0\n\
         [[path]]\nkind = \"stop\"\nduration_s = 5\nheading_deg = 0.0\n\
         [[path]]\nkind = \"straight\"\nduration_s = 5\nspeed_mps = 6.0\naccel_mps2 = 2.0\n",
    );
    let r_dps = (6.0f64 / 8.0).to_degrees();
    for k in 0..12 {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        s += &format!(
            "[[path]]\nkind = \"turn\"\nduration_s = 2.0\nspeed_mps = 6.0\nyaw_rate_dps = {:.4}\nyaw_accel_dps2 = 200.0\n",
            sign * r_dps
        );
    }
    s += "[[path]]\nkind = \"straight\"\nduration_s = 3\nspeed_mps = 6.0\nyaw_accel_dps2 = 200.0\n";
    s
}

/// Field work on undulating ground: passes across rolling hills (a height grid of
/// sines), headland U-turns, a reverse.
fn field_work() -> String {
    let (rows, cols, cell) = (13, 13, 10.0);
    let grid: Vec<String> = (0..rows)
        .map(|r| {
            let row: Vec<String> = (0..cols)
                .map(|c| {
                    let (x, y) = (c as f64 * cell, r as f64 * cell);
                    // 5–12° slopes: a long swell plus a cross roll.
                    let h = 6.0 * (x / 40.0).sin() + 4.0 * (y / 30.0).cos() + 0.05 * x;
                    format!("{h:.3}")
                })
                .collect();
            format!("[{}]", row.join(", "))
        })
        .collect();
    let mut s = format!(
        "[scenario]\nname = \"undulating-field-work\"\nseed = 13\n\
         [terrain]\ngrid_cell_m = {cell}\nstart_xy_m = [20.0, 15.0]\ngrid_heights_m = [{}]\n\
         [[path]]\nkind = \"stop\"\nduration_s = 5\nheading_deg = 0.0\n",
        grid.join(", ")
    );
    for k in 0..3 {
        let turn = if k % 2 == 0 { -1.0 } else { 1.0 };
        s += &format!(
            "[[path]]\nkind = \"straight\"\nduration_s = 25\nspeed_mps = 3.0\n\
             [[path]]\nkind = \"turn\"\nduration_s = 6.0\nspeed_mps = 2.5\nyaw_rate_dps = {:.3}\nyaw_accel_dps2 = 20.0\n\
             [[path]]\nkind = \"straight\"\nduration_s = 2\nspeed_mps = 2.5\nyaw_accel_dps2 = 20.0\n",
            turn * 30.0
        );
    }
    s += "[[path]]\nkind = \"stop\"\nduration_s = 2\n\
          [[path]]\nkind = \"straight\"\nduration_s = 8\nspeed_mps = -1.5\n\
          [[path]]\nkind = \"stop\"\nduration_s = 3\n";
    s
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The default tractor with the tyre-roll correction on or off. The drives measure the
/// estimator's own accuracy: the correction with the tyres exactly as configured (the
/// simulator's body rolls on those), `tyre_stiffness_tolerance_pct = 0`. The default's
/// 25 % tolerance adds a deliberate, conservative β bias on top, measured by
/// `the_tyre_roll_correction_never_reads_the_slope_low_within_the_tolerance`.
fn config(correct_tyre_roll: bool) -> VehicleConfig {
    let mut cfg = rollwatch_io::config::load(&root().join("config/rollwatch.toml")).unwrap();
    cfg.estimator.tyre_roll_correction = correct_tyre_roll;
    cfg.estimator.tyre_stiffness_tolerance_pct = 0.0;
    cfg
}

/// One drive's figures.
#[derive(Debug, Clone, Copy)]
pub struct Figures {
    pub beta_rms_deg: f64,
    pub beta_bias_deg: f64,
    pub sigma_rms_deg: f64,
    pub beta_eff_rms_deg: f64,
    /// The lag that best aligns the published β_eff with the truth, ms.
    pub beta_eff_delay_ms: f64,
    /// The first DANGER, and the truth's first crossing of β1 (s).
    pub danger_s: Option<f64>,
    pub cross_s: Option<f64>,
    /// β RMS over the turning seconds (the path's yaw rate at least 5 °/s); NaN on a
    /// drive without turns.
    pub turning_beta_rms_deg: f64,
    /// The β bias where the truth is past the first wheel's lift (NaN: never).
    pub beyond_lift_bias_deg: f64,
}

pub(crate) fn angle_diff(a: f64, b: f64) -> f64 {
    (a - b + 540.0).rem_euclid(360.0) - 180.0
}

/// The truth at `t_s` (linear between its 10 ms samples; angles by their shorter way).
pub(crate) fn truth_at(truth: &[Truth], t_s: f64) -> Truth {
    let i = ((t_s / 0.01) as usize).min(truth.len() - 2);
    let (a, b) = (truth[i], truth[i + 1]);
    let w = ((t_s - a.t_s) / (b.t_s - a.t_s)).clamp(0.0, 1.0);
    let lin = |x: f64, y: f64| x + (y - x) * w;
    let ang = |x: f64, y: f64| {
        if x.is_finite() && y.is_finite() {
            x + angle_diff(y, x) * w
        } else {
            x
        }
    };
    Truth {
        t_s,
        beta_deg: lin(a.beta_deg, b.beta_deg),
        sigma_deg: ang(a.sigma_deg, b.sigma_deg),
        beta_eff_deg: lin(a.beta_eff_deg, b.beta_eff_deg),
        sigma_eff_deg: ang(a.sigma_eff_deg, b.sigma_eff_deg),
        ..a
    }
}

/// Simulates `scenario` (with the sensor set and tyre roll given) and replays it through
/// the daemon's core; the figures from 2 s on (the start-up convergence excluded).
pub fn measure(scenario: &str, inclinometer: bool, tyre_roll: bool, correct: bool) -> Figures {
    measure_from(scenario, inclinometer, tyre_roll, correct, 2.0)
}

/// [`measure`] with β_eff judged from `eff_from_s` on (the slalom's arcs).
pub fn measure_from(
    scenario: &str,
    inclinometer: bool,
    tyre_roll: bool,
    correct: bool,
    eff_from_s: f64,
) -> Figures {
    measure_with(
        scenario,
        inclinometer,
        tyre_roll,
        correct,
        eff_from_s,
        AttitudeFilter::Mahony,
    )
}

/// [`measure_from`] with the IMU attitude from `filter`.
pub fn measure_with(
    scenario: &str,
    inclinometer: bool,
    tyre_roll: bool,
    correct: bool,
    eff_from_s: f64,
    filter: AttitudeFilter,
) -> Figures {
    let tyre_roll = std::env::var("PROBE_ROLL").map_or(tyre_roll, |v| v == "1");
    let correct = std::env::var("PROBE_CORRECT").map_or(correct, |v| v == "1");
    let mut cfg = config(correct);
    cfg.estimator.attitude_filter = filter;
    measure_on(scenario, inclinometer, tyre_roll, eff_from_s, &cfg, &cfg)
}

/// [`measure_with`] with the body of `body` (its tyres roll it) judged by the estimator of
/// `judge`: the tyres as they are against the tyres as configured.
pub fn measure_on(
    scenario: &str,
    inclinometer: bool,
    tyre_roll: bool,
    eff_from_s: f64,
    body: &VehicleConfig,
    judge: &VehicleConfig,
) -> Figures {
    let text = format!(
        "{scenario}\n{}\n[body]\ntyre_roll = {tyre_roll}\n",
        sensors(inclinometer)
    );
    let sc = Scenario::parse(&text, Path::new("drive.toml")).unwrap();
    let (frames, truth) = simulate(&sc, body).unwrap();
    let mut p = pipeline_for(judge, None).unwrap();
    let t0 = (sc.scenario.start_s * 1e9) as i64;
    let mut rows = vec![];
    for lf in &frames {
        if let Some(o) = p.handle_frame(&lf.frame) {
            let s = o.status;
            let t = (lf.frame.t_ns - t0) as f64 * 1e-9;
            rows.push((t, s.beta_deg, s.sigma_deg, s.beta_eff_deg, s.level));
        }
    }
    let after: Vec<_> = rows.iter().filter(|r| r.0 >= 2.0).collect();
    let (mut sb, mut bias, mut nb, mut ss, mut ns, mut se, mut ne) = (0.0, 0.0, 0, 0.0, 0, 0.0, 0);
    let (mut st, mut nt, mut sl, mut nl) = (0.0, 0, 0.0, 0);
    for r in &after {
        let tr = truth_at(&truth, r.0);
        if r.1.is_finite() {
            sb += (r.1 - tr.beta_deg).powi(2);
            bias += r.1 - tr.beta_deg;
            nb += 1;
            if tr.beta_deg >= tr.beta1_deg {
                sl += r.1 - tr.beta_deg;
                nl += 1;
            }
            if tr.yaw_rate_dps.abs() >= 5.0 {
                st += (r.1 - tr.beta_deg).powi(2);
                nt += 1;
            }
        }
        if tr.beta_deg >= 5.0 && r.2.is_finite() {
            ss += angle_diff(r.2, tr.sigma_deg).powi(2);
            ns += 1;
        }
        if r.3.is_finite() && r.0 >= eff_from_s {
            se += (r.3 - tr.beta_eff_deg).powi(2);
            ne += 1;
        }
    }
    // The delay: the lag (0–150 ms, 2 ms steps) minimising the β_eff error.
    let err_at = |lag_s: f64| {
        let (mut e, mut n) = (0.0, 0);
        for r in after
            .iter()
            .filter(|r| r.3.is_finite() && r.0 > eff_from_s.max(2.2))
        {
            e += (r.3 - truth_at(&truth, r.0 - lag_s).beta_eff_deg).powi(2);
            n += 1;
        }
        e / n.max(1) as f64
    };
    let delay_ms = (0..=75)
        .map(|k| k as f64 * 2.0)
        .min_by(|a, b| err_at(a * 1e-3).total_cmp(&err_at(b * 1e-3)))
        .unwrap();
    Figures {
        beta_rms_deg: (sb / nb.max(1) as f64).sqrt(),
        beta_bias_deg: bias / nb.max(1) as f64,
        sigma_rms_deg: if ns > 0 {
            (ss / ns as f64).sqrt()
        } else {
            f64::NAN
        },
        beta_eff_rms_deg: (se / ne.max(1) as f64).sqrt(),
        beta_eff_delay_ms: delay_ms,
        beyond_lift_bias_deg: if nl > 0 { sl / nl as f64 } else { f64::NAN },
        turning_beta_rms_deg: if nt > 0 {
            (st / nt as f64).sqrt()
        } else {
            f64::NAN
        },
        danger_s: after.iter().find(|r| r.4 == 3).map(|r| r.0),
        cross_s: truth
            .iter()
            .find(|t| t.beta_deg.max(t.beta_eff_deg) >= t.beta1_deg)
            .map(|t| t.t_s),
    }
}

/// A traverse of a 15° hillside with headland turns: passes along the contour (right
/// side uphill, then left), 180° turns at 2.5 m/s and 30 °/s between them, a stop.
fn hill_traverse() -> String {
    let mut s = String::from(
        "[scenario]\nname = \"hill-traverse\"\nseed = 14\n[terrain]\nslope_deg = 15.0\naspect_deg = 0.0\n\
         [[path]]\nkind = \"stop\"\nduration_s = 5\nheading_deg = 90.0\n",
    );
    for k in 0..4 {
        let turn = if k % 2 == 0 { 30.0 } else { -30.0 };
        s += &format!(
            "[[path]]\nkind = \"straight\"\nduration_s = 12\nspeed_mps = 3.0\n\
             [[path]]\nkind = \"turn\"\nduration_s = 6.0\nspeed_mps = 2.5\nyaw_rate_dps = {turn:.1}\nyaw_accel_dps2 = 20.0\n\
             [[path]]\nkind = \"straight\"\nduration_s = 2\nspeed_mps = 2.5\nyaw_accel_dps2 = 20.0\n"
        );
    }
    s += "[[path]]\nkind = \"stop\"\nduration_s = 3\n";
    s
}

/// A named drive: its scenario text without the sensor table.
type Drive = (&'static str, fn() -> String);

const DRIVES: [Drive; 3] = [
    ("steepening contour 10→30°", steepening_contour),
    ("slalom 6 m/s, R 8 m", slalom),
    ("undulating field work", field_work),
];

fn print(name: &str, set: &str, roll: &str, f: &Figures) {
    println!(
        "| {name} | {set} | {roll} | {:.2}° | {:+.2}° | {:.2}° | {:.2}° | {:.0} ms |",
        f.beta_rms_deg, f.beta_bias_deg, f.sigma_rms_deg, f.beta_eff_rms_deg, f.beta_eff_delay_ms
    );
}

#[test]
fn imu_alone_is_as_good_as_an_inclinometer_on_every_drive() {
    let mut all = vec![];
    for (name, drive) in DRIVES {
        for inclinometer in [true, false] {
            let f = measure(&drive(), inclinometer, true, true);
            let set = if inclinometer {
                "SSI2 + IMU"
            } else {
                "IMU only"
            };
            print(name, set, "rolls, corrected", &f);
            all.push((name, set, f));
        }
    }
    for (name, set, f) in all {
        {
            assert!(f.beta_rms_deg <= 0.3, "{name}, {set}: β RMS {f:?}");
            assert!(
                f.sigma_rms_deg.is_nan() || f.sigma_rms_deg <= 1.5,
                "{name}, {set}: σ RMS {f:?}"
            );
            // The contour steepens past β1 (27.3° at σ = 90°): DANGER must come 1 s
            // ahead. The slalom runs at 90 % of β1 with the margin closing fast at every
            // arc: DANGER by time to the limit is right there. Field work is safe.
            match (f.cross_s, name.starts_with("slalom")) {
                (Some(c), _) => {
                    let d = f.danger_s.expect("DANGER before the crossing");
                    println!(
                        "{name}, {set}: DANGER {:.2} s before the truth crosses β1",
                        c - d
                    );
                    assert!(c - d >= 1.0, "{name}, {set}: lead {:.2} s", c - d);
                }
                (None, false) => {
                    assert!(
                        f.danger_s.is_none(),
                        "{name}, {set}: DANGER on a safe drive {f:?}"
                    )
                }
                (None, true) => {}
            }
        }
    }
}

/// The recorded scenarios (replay/) with the sensor model, with and without the
/// inclinometer: (first DANGER, s; the truth's first crossing of β1, s).
fn danger_and_crossing(name: &str, inclinometer: bool) -> (Option<f64>, Option<f64>) {
    let (danger, cross, _) = danger_crossing_and_first_slope(name, inclinometer);
    (danger, cross)
}

/// [`danger_and_crossing`] and when the first slope came (s), every status before it
/// having been SETTLING: the recorded scenarios start on the move, so with the IMU alone
/// the attitude settles only once the filter agrees with gravity (issue #25).
fn danger_crossing_and_first_slope(
    name: &str,
    inclinometer: bool,
) -> (Option<f64>, Option<f64>, f64) {
    let dir = root().join("replay");
    let mut sc = Scenario::load(&dir.join(format!("{name}.toml"))).unwrap();
    let model: Scenario = Scenario::parse(
        &format!("{}\n{}", slalom(), sensors(inclinometer)),
        Path::new("sensors.toml"),
    )
    .unwrap();
    sc.sensors = model.sensors;
    // The scenario's own vehicle (relative to it), else the default one.
    let cfg = crate::common::replay_scenario_vehicle(&sc);
    let (frames, truth) = simulate(&sc, &cfg).unwrap();
    let mut p = pipeline_for(&cfg, sc.scenario.implement.as_deref()).unwrap();
    let t0 = (sc.scenario.start_s * 1e9) as i64;
    let mut first_slope = None;
    let danger = frames.iter().find_map(|lf| {
        let o = p.handle_frame(&lf.frame)?;
        let t = (lf.frame.t_ns - t0) as f64 * 1e-9;
        if o.status.beta_deg.is_finite() {
            first_slope.get_or_insert(t);
        } else if first_slope.is_none() {
            assert_eq!(
                o.status.level, 5,
                "{name} at {t:.2} s: not SETTLING before the slope"
            );
        }
        (t >= 1.0 && o.status.level == 3).then_some(t)
    });
    let cross = truth
        .iter()
        .find(|t| t.beta_deg.max(t.beta_eff_deg) >= t.beta1_deg)
        .map(|t| t.t_s);
    (danger, cross, first_slope.unwrap_or(f64::INFINITY))
}

#[test]
fn imu_alone_warns_as_early_and_not_more_often() {
    // Warned drives: DANGER at least 1 s before the truth crosses β1 with either set;
    // safe drives: never DANGER with either set.
    // These logs start on the move: with the IMU alone the attitude settles only once the
    // filter agrees with gravity (22–30 s, docs/estimator.md "Settling"), SETTLING until
    // then (asserted in `danger_crossing_and_first_slope`). Where the truth crosses β1
    // before that, the monitor has said SETTLING, never a level, and the lead is lost:
    // reported, not hidden.
    for name in ["turn-uphill-22-sprayer", "raise-full-sprayer"] {
        for inclinometer in [true, false] {
            let (danger, cross, first) = danger_crossing_and_first_slope(name, inclinometer);
            let c = cross.expect("a crossing");
            let set = if inclinometer {
                "SSI2 + IMU"
            } else {
                "IMU only"
            };
            if inclinometer || first + 1.0 <= c {
                let d = danger.expect("DANGER");
                println!(
                    "{name}, {set}: first slope at {first:.2} s, DANGER {:.2} s before the truth crosses β1",
                    c - d
                );
                assert!(c - d >= 1.0, "{name}: lead {:.2} s", c - d);
            } else {
                println!(
                    "{name}, {set}: SETTLING (entered on the move) until {first:.2} s, the truth crosses β1 at {c:.2} s: no lead"
                );
                assert!(danger.is_none_or(|d| d >= first));
            }
        }
    }
    for name in [
        "contour-15",
        "level-field-work",
        "downhill-25",
        "draining-tank-contour",
    ] {
        for inclinometer in [true, false] {
            let (danger, _) = danger_and_crossing(name, inclinometer);
            assert!(danger.is_none(), "{name}: DANGER at {danger:?}");
        }
    }
}

/// Turns with the IMU alone (issue #25): β RMS over the turning seconds (the path's yaw
/// rate at least 5 °/s) of the slalom and of a hill traverse with headland turns, ≤ 0.3°,
/// started standing and entered on the move (a log that starts mid-drive: counted from
/// the first settled slope; a drive that turns throughout may stay SETTLING, printed).
#[test]
fn the_imu_alone_holds_the_slope_through_turns() {
    println!("| drive | sensors | start | body | β RMS, turning | β RMS, all |");
    println!("|---|---|---|---|---|---|");
    for (name, drive) in [
        ("slalom 6 m/s, R 8 m", slalom as fn() -> String),
        ("hill traverse 15° with turns", hill_traverse),
    ] {
        for (inclinometer, roll, moving) in [
            (true, true, false),
            (false, true, false),
            (false, false, false),
            (false, true, true),
            (false, false, true),
        ] {
            let text = if moving {
                on_the_move(&drive())
            } else {
                drive()
            };
            // Without tyre roll the correction is off too (a body that does not roll).
            let f = measure(&text, inclinometer, roll, roll);
            let set = if inclinometer {
                "SSI2 + IMU"
            } else {
                "IMU only"
            };
            let start = if moving { "moving" } else { "standing" };
            let body = if roll {
                "rolls, corrected"
            } else {
                "does not roll"
            };
            if f.turning_beta_rms_deg.is_nan() && moving {
                println!("| {name} | {set} | {start} | {body} | SETTLING throughout | – |");
                continue;
            }
            println!(
                "| {name} | {set} | {start} | {body} | {:.2}° | {:.2}° |",
                f.turning_beta_rms_deg, f.beta_rms_deg
            );
            assert!(
                f.turning_beta_rms_deg.is_finite(),
                "{name}: no turning seconds"
            );
            assert!(
                f.turning_beta_rms_deg <= 0.3,
                "{name}, {set}, {start}, {body}: β RMS {:.2}° over the turns",
                f.turning_beta_rms_deg
            );
        }
    }
}

#[test]
fn the_effective_slope_follows_the_slalom() {
    // From the first arc on (10 s): the start accelerates at 2 m/s², which the speed
    // derivative follows more slowly (docs/estimator.md).
    for inclinometer in [true, false] {
        let f = measure_from(&slalom(), inclinometer, true, true, 10.0);
        let set = if inclinometer {
            "SSI2 + IMU"
        } else {
            "IMU only"
        };
        print("slalom", set, "rolls, corrected", &f);
        assert!(f.beta_eff_rms_deg <= 1.0, "{set}: β_eff RMS {f:?}");
        assert!(f.beta_eff_delay_ms <= 30.0, "{set}: β_eff delay {f:?}");
    }
}

#[test]
fn the_ground_slope_is_not_the_body_slope() {
    // Corrected, the β bias against the ground's truth is at most 0.2°; uncorrected, it is
    // the body roll (shown, and asserted to be there, so the test can fail).
    for inclinometer in [true, false] {
        let set = if inclinometer {
            "SSI2 + IMU"
        } else {
            "IMU only"
        };
        let on = measure(&steepening_contour(), inclinometer, true, true);
        let off = measure(&steepening_contour(), inclinometer, true, false);
        let none = measure(&steepening_contour(), inclinometer, false, true);
        print("steepening contour", set, "rolls, corrected", &on);
        print("steepening contour", set, "rolls, not corrected", &off);
        print("steepening contour", set, "no roll, corrected", &none);
        assert!(
            on.beta_bias_deg.abs() <= 0.2,
            "{set}: corrected bias {on:?}"
        );
        assert!(
            off.beta_bias_deg >= 1.0,
            "{set}: the uncorrected body roll {off:?}"
        );
    }
}

#[test]
fn the_figures_of_docs_estimator_md() {
    // Every drive, both sensor sets, the body rolling (corrected, not corrected) and not
    // rolling (uncorrected: the world before tyre roll). Printed, for docs/estimator.md.
    println!(
        "| drive | sensors | tyre roll | β RMS | β bias | σ RMS (β ≥ 5°) | β_eff RMS | β_eff delay | DANGER lead |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (name, drive) in DRIVES {
        let eff_from = if name.starts_with("slalom") {
            10.0
        } else {
            2.0
        };
        for inclinometer in [true, false] {
            let set = if inclinometer {
                "SSI2 + IMU"
            } else {
                "IMU only"
            };
            for (roll, correct, label) in [
                (true, true, "rolls, corrected"),
                (true, false, "rolls, not corrected"),
                (false, false, "none, not corrected"),
            ] {
                let f = measure_from(&drive(), inclinometer, roll, correct, eff_from);
                // What the table shows: corrected, the targets; uncorrected, the roll's
                // bias on the sloped drives.
                // (On level ground β ≥ 0 makes any error a positive "bias": not the
                // roll's.)
                let sloped = !name.starts_with("slalom");
                if roll && correct {
                    assert!(f.beta_rms_deg <= 0.3, "{f:?}");
                    assert!(!sloped || f.beta_bias_deg.abs() <= 0.2, "{f:?}");
                    assert!(f.sigma_rms_deg.is_nan() || f.sigma_rms_deg <= 1.5, "{f:?}");
                } else if roll && sloped {
                    assert!(f.beta_bias_deg >= 0.5, "{name}, {set}, {label}: {f:?}");
                }
                let lead = match (f.danger_s, f.cross_s) {
                    (Some(d), Some(c)) => format!("{:.2} s", c - d),
                    (None, Some(_)) => "none".into(),
                    (Some(d), None) => format!("DANGER at {d:.1} s"),
                    (None, None) => "–".into(),
                };
                // The delay means something only where β_eff moves fast: the slalom.
                let delay = if eff_from > 2.0 {
                    format!("{:.0} ms", f.beta_eff_delay_ms)
                } else {
                    "–".into()
                };
                println!(
                    "{} {delay} | {lead} |",
                    figures_row(&format!("{name} | {set} | {label}"), &f)
                );
            }
        }
    }
}

/// A table row: `cells`, then β RMS, β bias, σ RMS, β_eff RMS (ending in "|").
fn figures_row(cells: &str, f: &Figures) -> String {
    format!(
        "| {cells} | {:.2}° | {:+.2}° | {} | {:.2}° |",
        f.beta_rms_deg,
        f.beta_bias_deg,
        if f.sigma_rms_deg.is_finite() {
            format!("{:.2}°", f.sigma_rms_deg)
        } else {
            "–".into()
        },
        f.beta_eff_rms_deg,
    )
}

/// A filter comparison's row.
fn filter_row(cells: &str, f: &Figures) {
    println!("{}", figures_row(cells, f));
}

/// A drive entered at 2 m/s instead of standing (a daemon restarted on the move).
fn on_the_move(drive: &str) -> String {
    drive.replacen(
        "kind = \"stop\"\nduration_s = 5\n",
        "kind = \"straight\"\nduration_s = 5\nspeed_mps = 2.0\n",
        1,
    )
}

#[test]
fn the_default_attitude_filter_is_the_better_one() {
    // IMU only, every drive, standing and moving starts: the complementary filter
    // (default) against the error-state Kalman filter (`[estimator] attitude_filter =
    // "eskf"`, tuned on these drives). The choice rests on the worst drive's β RMS (β is
    // what meets the limit): the default's must be the lower; σ is printed (the Kalman
    // filter's is better on field work).
    let (mut worst_m, mut worst_k) = (0f64, 0f64);
    for (name, drive) in DRIVES {
        let eff_from = if name.starts_with("slalom") {
            10.0
        } else {
            2.0
        };
        for (start, text) in [("standing", drive()), ("moving", on_the_move(&drive()))] {
            let m = measure_with(&text, false, true, true, eff_from, AttitudeFilter::Mahony);
            let k = measure_with(&text, false, true, true, eff_from, AttitudeFilter::Eskf);
            for (label, f) in [("Mahony", &m), ("ESKF", &k)] {
                filter_row(&format!("{name} | {start} | {label}"), f);
            }
            worst_m = worst_m.max(m.beta_rms_deg);
            worst_k = worst_k.max(k.beta_rms_deg);
        }
    }
    println!("worst β RMS: Mahony {worst_m:.2}°, ESKF {worst_k:.2}°");
    assert!(
        worst_m < worst_k,
        "Mahony {worst_m}° against ESKF {worst_k}°: reconsider the default"
    );
}

#[test]
fn starting_on_the_move_the_bias_is_learned_in_motion() {
    // The same drives entered at 2 m/s instead of standing (a daemon restarted on the
    // move): the gyro bias is then learned only from gravity and the heading, and the
    // figures are worse than the targets for the first tens of seconds (docs/estimator.md
    // gives them). Asserted: the warnings stay right (DANGER ≥ 1 s ahead of the contour's
    // crossing, none on field work), and the figures stay within today's bounds.
    for (name, drive) in DRIVES {
        let text = on_the_move(&drive());
        let eff_from = if name.starts_with("slalom") {
            10.0
        } else {
            2.0
        };
        for filter in [AttitudeFilter::Mahony, AttitudeFilter::Eskf] {
            let f = measure_with(&text, false, true, true, eff_from, filter);
            filter_row(&format!("{name} | {filter:?}"), &f);
            assert!(f.beta_rms_deg <= 0.6, "{name} {filter:?}: {f:?}");
            assert!(
                f.sigma_rms_deg.is_nan() || f.sigma_rms_deg <= 2.0,
                "{name} {filter:?}: {f:?}"
            );
            match (f.cross_s, name.starts_with("slalom")) {
                (Some(c), _) => assert!(c - f.danger_s.expect("DANGER") >= 1.0, "{name}: {f:?}"),
                (None, false) => assert!(f.danger_s.is_none(), "{name}: {f:?}"),
                (None, true) => {}
            }
        }
    }
}

#[test]
fn engine_vibration_does_not_trip_the_accelerometer_gate() {
    // The gate judges the low-passed accelerometer, where the 14 Hz vibration (up to
    // 1.5 m/s²) is ~0.1 m/s² against the gate's 1.47 m/s²: on every drive, IMU only, no
    // status says ACCEL_REJECTED, so the correction is never lost to vibration.
    for (name, drive) in DRIVES {
        let text = format!("{}\n{}\n", drive(), sensors(false));
        let sc = Scenario::parse(&text, Path::new("drive.toml")).unwrap();
        let cfg = config(true);
        let (frames, _) = simulate(&sc, &cfg).unwrap();
        let mut p = pipeline_for(&cfg, None).unwrap();
        let (mut n, mut rejected) = (0, 0);
        for lf in &frames {
            if let Some(o) = p.handle_frame(&lf.frame) {
                n += 1;
                let flag = rollwatch_core::estimator::flags::ACCEL_REJECTED;
                rejected += usize::from(o.status.flags & flag != 0);
            }
        }
        assert!(n > 5000, "{name}: {n} statuses");
        assert_eq!(
            rejected, 0,
            "{name}: {rejected} of {n} statuses rejected the accelerometer"
        );
    }
}

/// The steepening contour with the body on tyres `stiffness_factor` times as stiff as the
/// configuration says, judged with `tolerance_pct` (`[estimator]
/// tyre_stiffness_tolerance_pct`): the figures.
fn contour_with_tyres(inclinometer: bool, stiffness_factor: f64, tolerance_pct: f64) -> Figures {
    let judge = {
        let mut c = config(true);
        // This one is about the tolerance itself.
        c.estimator.tyre_stiffness_tolerance_pct = tolerance_pct;
        c
    };
    let mut body = judge.clone();
    body.tyres = body.tyres.map(|t| t.scaled(stiffness_factor));
    measure_on(
        &steepening_contour(),
        inclinometer,
        true,
        2.0,
        &body,
        &judge,
    )
}

/// Issue #25, item 4: the tyre-roll correction never makes β read low by more than 0.1°
/// while the tyres are within the stated tolerance of the configuration (up to 25 %
/// stiffer by default: a tyre pumped harder rolls less, and taking out the configured
/// tyres' roll then under-reads the slope). Against the exact tyres the bias is positive
/// (conservative), and said.
#[test]
fn the_tyre_roll_correction_never_reads_the_slope_low_within_the_tolerance() {
    for inclinometer in [true, false] {
        let set = if inclinometer {
            "SSI2 + IMU"
        } else {
            "IMU only"
        };
        for factor in [1.0, 1.1, 1.25] {
            let f = contour_with_tyres(inclinometer, factor, 25.0);
            println!(
                "{set}: tyres {:+.0} % stiffer than configured, tolerance 25 %: β bias {:+.2}°",
                (factor - 1.0) * 100.0,
                f.beta_bias_deg
            );
            assert!(f.beta_bias_deg >= -0.1, "{set}, ×{factor}: {f:?}");
        }
        // Past the first lift the table holds the roll at its lift value while the body
        // rolls on: β reads high there (conservative), by this much.
        let f = contour_with_tyres(inclinometer, 1.0, 25.0);
        println!(
            "{set}: past the first wheel's lift β reads {:+.2}° (exact tyres, tolerance 25 %)",
            f.beyond_lift_bias_deg
        );
        assert!(f.beyond_lift_bias_deg >= -0.1, "{set}: {f:?}");
        // The exact correction (no tolerance) on exact tyres still has no bias …
        let exact = contour_with_tyres(inclinometer, 1.0, 0.0);
        assert!(exact.beta_bias_deg.abs() <= 0.2, "{set}: {exact:?}");
        // … and reads low on harder tyres: what the tolerance is for.
        let hard = contour_with_tyres(inclinometer, 1.25, 0.0);
        assert!(hard.beta_bias_deg < -0.1, "{set}: {hard:?}");
    }
}

/// β error on the steepening contour against the true tyres' stiffness error, −50 % to
/// +100 %, with the default tolerance (25 %) and without: printed, and drawn into
/// docs/tyre-stiffness.svg with `ROLLWATCH_WRITE_DOCS=1`.
#[test]
fn the_beta_error_against_a_tyre_stiffness_error() {
    let errors = [-50.0, -25.0, 0.0, 25.0, 50.0, 75.0, 100.0];
    let mut rows = vec![];
    for e in errors {
        let factor = 1.0 + e / 100.0;
        let with = contour_with_tyres(true, factor, 25.0).beta_bias_deg;
        let without = contour_with_tyres(true, factor, 0.0).beta_bias_deg;
        println!("| {e:+.0} % | {with:+.2}° | {without:+.2}° |");
        rows.push((e, with, without));
    }
    // Softer tyres roll more: β reads high (conservative) either way; within the
    // tolerance never low by more than 0.1°; beyond it, low.
    for &(e, with, without) in &rows {
        assert!(with >= without - 1e-9, "{e}: the tolerance never lowers β");
        if e <= 25.0 {
            assert!(with >= -0.1, "{e} %: {with}");
        }
    }
    assert!(
        rows.last().unwrap().1 < -0.1,
        "beyond the tolerance β reads low"
    );
    if std::env::var("ROLLWATCH_WRITE_DOCS").is_ok() {
        let svg = crate::common::line_chart_svg(
            "β bias on the steepening contour (SSI2 + IMU) against the tyres' true stiffness",
            "true tyre stiffness against [tyres], %",
            "β bias, °",
            &[
                (
                    "tolerance 25 % (default)",
                    rows.iter().map(|r| (r.0, r.1)).collect(),
                ),
                (
                    "tolerance 0 (the configured tyres)",
                    rows.iter().map(|r| (r.0, r.2)).collect(),
                ),
            ],
        );
        std::fs::write(
            concat!(env!("CARGO_MANIFEST_DIR"), "/docs/tyre-stiffness.svg"),
            svg,
        )
        .unwrap();
    }
}
