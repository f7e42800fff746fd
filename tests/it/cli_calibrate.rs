//! `rollwatch calibrate` from a recorded log: a sensor mounted 1.5° rolled and 1° pitched
//! down on a 5° slope is found by the two-position method, written into the
//! configuration, and the estimator then reads the ground's true slope.

use crate::common;

use std::process::Command;

use common::*;
use nalgebra::{UnitQuaternion, Vector3};

fn ssi2(u: Vector3<f64>) -> String {
    let (p, r) = euler_pitch_roll([u.x, u.y, u.z]);
    let f = rollwatch_core::can::encode::ssi2(0xE2, p, r, 0, 0);
    format!(
        "{:08X}#{}",
        f.id,
        f.payload()
            .iter()
            .map(|b| format!("{b:02X}"))
            .collect::<String>()
    )
}

fn accs(u: Vector3<f64>) -> String {
    let raw = |v: f64| ((v * g() + 320.0) / 0.01).round() as u16;
    let (y, x, z) = (raw(u.y), raw(u.x), raw(u.z));
    format!(
        "0CF02DE2#{:02X}{:02X}{:02X}{:02X}{:02X}{:02X}0005",
        y & 0xFF,
        y >> 8,
        x & 0xFF,
        x >> 8,
        z & 0xFF,
        z >> 8
    )
}

#[test]
fn two_position_calibration_from_a_log_is_found_and_written() {
    let mount = UnitQuaternion::from_euler_angles(1.5f64.to_radians(), -1.0f64.to_radians(), 0.0);
    let ground = |sigma: f64| {
        let u = up(5.0, sigma);
        mount.inverse_transform_vector(&Vector3::new(u[0], u[1], u[2]))
    };
    let mut log = String::new();
    for (t0, sigma) in [(0.0, 30.0), (10.0, 210.0)] {
        for i in 0..500 {
            let t = 1_700_000_000.0 + t0 + i as f64 * 0.01;
            let u = ground(sigma);
            log.push_str(&format!("({t:.6}) can0 {}\n", ssi2(u)));
            log.push_str(&format!("({t:.6}) can0 {}\n", accs(u)));
        }
    }
    let dir = std::env::temp_dir().join(format!("rollwatch-cal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log_path = dir.join("cal.log");
    std::fs::write(&log_path, log).unwrap();
    let cfg_path = dir.join("rollwatch.toml");
    std::fs::write(&cfg_path, include_str!("../../config/rollwatch.toml")).unwrap();

    let o = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .args(["calibrate", "two-position", "--config"])
        .arg(&cfg_path)
        .arg("--log")
        .arg(&log_path)
        .args(["--window", "0:4.9", "--window", "10:14.9", "--write"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.contains("inclinometer: mounting roll +1.500°, pitch -1.000°"),
        "{out}"
    );
    assert!(
        out.contains("ground slope during the calibration 5.00°"),
        "{out}"
    );

    let cfg = rollwatch_io::config::load(&cfg_path).unwrap();
    let incl = &cfg.sensors[0];
    assert!(
        (incl.mounting_rpy_deg[0] - 1.5).abs() < 0.002
            && (incl.mounting_rpy_deg[1] + 1.0).abs() < 0.002,
        "{:?}",
        incl.mounting_rpy_deg
    );
    let acc = &cfg.sensors[2];
    assert!(
        (acc.mounting_rpy_deg[0] - 1.5).abs() < 0.1 && (acc.mounting_rpy_deg[1] + 1.0).abs() < 0.1,
        "{:?}",
        acc.mounting_rpy_deg
    );
    // The IMU's gyro shares the accelerometer's mounting.
    assert_eq!(cfg.sensors[1].mounting_rpy_deg, acc.mounting_rpy_deg);
    // Comments survive.
    assert!(
        std::fs::read_to_string(&cfg_path)
            .unwrap()
            .contains("# CAN sensors.")
    );

    // With the calibration, the misaligned sensor reads the ground's 5°.
    let mut e = rollwatch_core::estimator::Estimator::new(Default::default(), &cfg.sensors);
    let u = ground(30.0);
    let (p, r) = euler_pitch_roll([u.x, u.y, u.z]);
    e.handle_measurement(&rollwatch_core::can::input::Measurement {
        t_ns: 0,
        sensor: 0,
        reading: rollwatch_core::can::profile::Reading::Inclination {
            pitch_deg: Some(p),
            roll_deg: Some(r),
            convention: rollwatch_core::can::profile::AngleConvention::Euler,
            degraded: false,
        },
    });
    let ter = e.estimate(1).terrain.unwrap();
    assert!(
        (ter.beta_deg - 5.0).abs() < 0.01 && (ter.sigma_deg - 30.0).abs() < 0.1,
        "{ter:?}"
    );
}

#[test]
fn calibration_refuses_a_moving_tractor() {
    let mut log = String::new();
    for i in 0..500 {
        let t = 1_700_000_000.0 + i as f64 * 0.01;
        let u = up(i as f64 * 0.01, 0.0);
        log.push_str(&format!(
            "({t:.6}) can0 {}\n",
            ssi2(Vector3::new(u[0], u[1], u[2]))
        ));
    }
    let dir = std::env::temp_dir().join(format!("rollwatch-cal2-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("m.log"), log).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["calibrate", "level", "--log"])
        .arg(dir.join("m.log"))
        .args(["--window", "0:5"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("the tractor moved"), "{err}");
}
