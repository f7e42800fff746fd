//! `rollwatch replay --offline`: deterministic (byte-identical output), every format
//! readable, bad lines reported and skipped.

use std::process::Command;

fn replay(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rollwatch"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("replay")
        .args(args)
        .output()
        .unwrap()
}

fn tmp(name: &str) -> String {
    let d = std::env::temp_dir().join(format!("rollwatch-replay-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name).display().to_string()
}

#[test]
fn offline_replay_is_byte_identical_run_to_run() {
    let (a, b) = (tmp("a.csv"), tmp("b.csv"));
    for out in [&a, &b] {
        let o = replay(&["replay/fast-turn-flat.log", "--offline", "--out", out]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (x, y) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(x.len() > 100_000 && x == y);
    let text = String::from_utf8(x).unwrap();
    assert!(text.starts_with(rollwatch::replay::CSV_HEADER));
    assert!(text.lines().any(|l| l.contains(",WARNING,")));
}

#[test]
fn jsonl_and_cbor_timelines_are_readable() {
    let j = tmp("t.jsonl");
    let o = replay(&["replay/dropout-slope.log", "--offline", "--out", &j]);
    assert!(o.status.success());
    let rows: Vec<serde_json::Value> = std::fs::read_to_string(&j)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(
        rows.iter()
            .any(|r| r["level"] == "FAULT" && r["margin1_deg"].is_null())
    );
    let c = tmp("t.cbor");
    let o = replay(&["replay/dropout-slope.log", "--offline", "--out", &c]);
    assert!(o.status.success());
    let bytes = std::fs::read(&c).unwrap();
    let mut r = &bytes[..];
    let mut n = 0;
    while !r.is_empty() {
        let v: ciborium::Value = ciborium::from_reader(&mut r).unwrap();
        assert!(v.is_map());
        n += 1;
    }
    assert_eq!(n, rows.len());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("heartbeats") && stderr.contains("levels: ") && stderr.contains(", FAULT "),
        "{stderr}"
    );
}

#[test]
fn bad_lines_are_reported_with_their_number_and_skipped() {
    let log = tmp("bad.log");
    let mut text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/replay/contour-15.log"
    ))
    .unwrap();
    text.insert_str(0, "garbage line\n");
    std::fs::write(&log, text).unwrap();
    let o = replay(&[&log, "--offline", "--out", &tmp("x.csv")]);
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.log:1: skipped") && err.contains("(1 bad lines)"),
        "{err}"
    );
}

#[test]
fn unknown_output_extension_is_refused() {
    let o = replay(&["replay/contour-15.log", "--offline", "--out", "/tmp/x.txt"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains(".csv, .jsonl or .cbor"));
}

/// The same core runs model C: with `model = "C"` the limits of every row are model C's
/// (at the row's effective σ).
#[test]
fn offline_replay_runs_model_c() {
    let text = std::fs::read_to_string("config/rollwatch.toml").unwrap();
    let cfg_c = tmp("model-c.toml");
    std::fs::write(&cfg_c, text.replacen("model = \"B\"", "model = \"C\"", 1)).unwrap();
    let out = tmp("c.csv");
    let o = replay(&[
        "replay/fast-turn-flat.log",
        "--offline",
        "--config",
        &cfg_c,
        "--out",
        &out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cfg = rollwatch::config::load(std::path::Path::new(&cfg_c)).unwrap();
    let env = rollwatch::envelope::Envelope::generate(
        &cfg,
        &rollwatch::envelope::EnvelopeRequest {
            model: rollwatch::vehicle::ModelKind::C,
            implement: cfg.active_implement.clone(),
            ..Default::default()
        },
    )
    .unwrap();
    let csv = std::fs::read_to_string(&out).unwrap();
    let mut checked = 0;
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (sigma_eff, beta1) = (f[7].parse::<f64>(), f[8].parse::<f64>());
        if let (Ok(s), Ok(b1)) = (sigma_eff, beta1) {
            assert!((env.limits_at(s).beta1_deg - b1).abs() < 1e-5, "{line}");
            checked += 1;
        }
    }
    assert!(checked > 1000, "{checked}");
}
