//! `rollwatch-display --json` and `--once`: one JSON object per status, every field with
//! the right type.

use std::io::BufRead;
use std::process::{Command, Stdio};

use crate::common::rig;

#[test]
fn json_mode_prints_every_field_with_its_type() {
    let d = rig::test_dir("display-json");
    let prefix = rig::prefix("dj");
    let cfg = rig::Config::new(&d, &prefix).no_state_dir().write();
    let mut daemon = Command::new(env!("CARGO_BIN_EXE_rollwatchd"))
        .arg("--config")
        .arg(&cfg)
        .args([
            "--source",
            concat!("log:", env!("CARGO_MANIFEST_DIR"), "/replay/contour-15.log"),
            "--loop",
            "--log-level",
            "error",
        ])
        .spawn()
        .unwrap();
    let mut disp = Command::new(env!("CARGO_BIN_EXE_rollwatch-display"))
        .arg("--config")
        .arg(&cfg)
        .arg("--json")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(disp.stdout.take().unwrap()).lines();
    for _ in 0..50 {
        let v: serde_json::Value = serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap();
        for k in ["sequence", "frame_t_ns", "publish_t_ns", "implement"] {
            assert!(v[k].is_u64() || v[k].is_i64(), "{k}: {v}");
        }
        assert!(
            ["OK", "CAUTION", "WARNING", "DANGER", "FAULT"].contains(&v["level"].as_str().unwrap())
        );
        assert!(v["flags"].is_array() && v["model"].is_string());
        for k in [
            "beta_deg",
            "slope_pct",
            "sigma_deg",
            "beta_eff_deg",
            "sigma_eff_deg",
            "beta1_deg",
            "beta2_deg",
            "margin1_deg",
            "margin2_deg",
            "ratio",
            "time_to_limit_s",
            "heading_deg",
            "aspect_deg",
            "speed_mps",
            "yaw_rate_dps",
            "data_age_ms",
        ] {
            assert!(v.get(k).is_some(), "{k} missing: {v}");
            assert!(v[k].is_number() || v[k].is_null(), "{k}: {v}");
        }
    }
    disp.kill().unwrap();
    disp.wait().unwrap();
    let once = Command::new(env!("CARGO_BIN_EXE_rollwatch-display"))
        .arg("--config")
        .arg(&cfg)
        .args(["--once", "--json"])
        .output()
        .unwrap();
    assert!(once.status.success());
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&once.stdout).trim()).unwrap();
    assert!(
        v["beta_deg"]
            .as_f64()
            .is_some_and(|b| (b - 15.0).abs() < 0.5),
        "{v}"
    );
    unsafe { libc::kill(daemon.id() as i32, libc::SIGTERM) };
    daemon.wait().unwrap();
    for f in std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
    {
        if f.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_file(f.path());
        }
    }
}
