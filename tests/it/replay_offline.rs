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
    assert!(text.starts_with(rollwatch_io::timeline::CSV_HEADER));
    assert!(text.lines().any(|l| l.contains(",DANGER,")));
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

/// A file that is not a candump log stops the replay after a run of bad lines with exit
/// 65, as in `decode`, instead of "0 frames (1479 bad lines)" and exit 0; 99 bad lines
/// in a row inside a log are still skipped.
#[test]
fn a_binary_file_is_not_replayed() {
    let bin = tmp("binary.log");
    let mut x = 0x2545_F491_u32;
    let bytes: Vec<u8> = (0..200_000)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x as u8
        })
        .collect();
    std::fs::write(&bin, bytes).unwrap();
    let o = replay(&[&bin, "--offline", "--out", &tmp("bin.csv")]);
    assert_eq!(o.status.code(), Some(65));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("binary.log: not a candump log: lines 1 to"),
        "{err}"
    );

    let log = tmp("99-bad.log");
    let good = std::fs::read_to_string("replay/contour-15.log").unwrap();
    let cut = good[..good.len() / 2].rfind('\n').unwrap() + 1;
    let garbage = "garbage\n".repeat(99);
    std::fs::write(&log, format!("{}{garbage}{}", &good[..cut], &good[cut..])).unwrap();
    let o = replay(&[&log, "--offline", "--out", &tmp("99.csv")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("(99 bad lines)"));
}

/// Overwriting a previous timeline gives the same bytes as writing a new one, keeps the
/// old file's permissions, leaves nothing beside it, writes through a symlink and into
/// a file with a second link as truncation would (the old file is deleted on a thread of
/// its own instead of being truncated in place, which blocks).
#[test]
fn overwriting_a_timeline_is_like_truncating_it() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let dir = std::path::Path::new(&tmp("overwrite")).to_path_buf();
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let fresh = dir.join("fresh.csv");
    let o = replay(&[
        "replay/contour-15.log",
        "--offline",
        "--out",
        fresh.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let want = std::fs::read(&fresh).unwrap();

    let old = dir.join("old.csv");
    std::fs::write(&old, vec![b'x'; 3 << 20]).unwrap();
    std::fs::set_permissions(&old, std::fs::Permissions::from_mode(0o640)).unwrap();
    let o = replay(&[
        "replay/contour-15.log",
        "--offline",
        "--out",
        old.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert_eq!(std::fs::read(&old).unwrap(), want);
    let m = std::fs::metadata(&old).unwrap();
    assert_eq!(m.permissions().mode() & 0o777, 0o640);

    let target = dir.join("target.csv");
    std::fs::write(&target, b"old").unwrap();
    let link = dir.join("link.csv");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let o = replay(&[
        "replay/contour-15.log",
        "--offline",
        "--out",
        link.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert_eq!(std::fs::read(&target).unwrap(), want);

    let second = dir.join("second-link.csv");
    std::fs::hard_link(&target, &second).unwrap();
    let ino = std::fs::metadata(&target).unwrap().ino();
    let o = replay(&[
        "replay/contour-15.log",
        "--offline",
        "--out",
        target.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert_eq!(std::fs::metadata(&target).unwrap().ino(), ino);
    assert_eq!(std::fs::read(&second).unwrap(), want);

    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "fresh.csv",
            "link.csv",
            "old.csv",
            "second-link.csv",
            "target.csv"
        ]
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
    let cfg = rollwatch_io::config::load(std::path::Path::new(&cfg_c)).unwrap();
    let env = rollwatch_core::envelope::Envelope::generate(
        &cfg,
        &rollwatch_core::envelope::EnvelopeRequest {
            model: rollwatch_core::vehicle::ModelKind::C,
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
