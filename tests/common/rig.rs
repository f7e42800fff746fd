//! The pieces every test that runs rollwatchd needs: a fresh directory, the default
//! configuration isolated on its own iceoryx2 prefix, a steady log, and the commands
//! (rollwatchd, rollwatch) pointed at them.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{SystemTime, UNIX_EPOCH};

/// A fresh, empty directory for one test (`tag` unique within the test binary).
pub fn test_dir(tag: &str) -> PathBuf {
    let bin = std::env::current_exe()
        .ok()
        .and_then(|p| p.file_stem().map(|s| s.to_string_lossy().to_string()))
        .unwrap_or_default();
    let bin = bin.split('-').next().unwrap_or("t").to_string();
    let d = std::env::temp_dir().join(format!("rollwatch-{bin}-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// An iceoryx2 prefix of its own for a test.
pub fn prefix(tag: &str) -> String {
    format!("rw{}{tag}_", std::process::id())
}

/// The default configuration (config/rollwatch.toml) with `top` replacing its `model`
/// line, and a `[daemon]` table: its own iceoryx2 prefix, control socket and state
/// directory (in `d`), a 50 ms heartbeat, then `daemon_extra` (more `[daemon]` keys, or
/// further tables).
pub fn config(d: &Path, prefix: &str, top: &str, daemon_extra: &str) -> PathBuf {
    let base = include_str!("../../config/rollwatch.toml");
    let base = if top.is_empty() {
        base.to_string()
    } else {
        base.replacen("model = \"B\"", top, 1)
    };
    let text = format!(
        "{base}\n[daemon]\niceoryx2_prefix = \"{prefix}\"\nheartbeat_ms = 50\n\
         control_socket = \"{}\"\nstate_dir = \"{}\"\n{daemon_extra}\n",
        d.join("control.sock").display(),
        d.join("state").display()
    );
    let p = d.join("rollwatch.toml");
    std::fs::write(&p, text).unwrap();
    p
}

pub fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// `seconds` of SSI2 frames at 100 Hz on a steady slope, from `t0_s`.
pub fn steady_log(d: &Path, name: &str, beta_deg: f64, sigma_deg: f64, seconds: f64) -> PathBuf {
    let n = (seconds * 100.0) as usize;
    let log: String = (0..n)
        .map(|i| super::ssi2_line(1_700_000_000.0 + i as f64 * 0.01, beta_deg, sigma_deg))
        .collect();
    let p = d.join(name);
    std::fs::write(&p, log).unwrap();
    p
}

/// rollwatchd on `cfg` with `args` (stdout discarded, stderr piped).
pub fn rollwatchd(cfg: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rollwatchd"));
    c.arg("--config")
        .arg(cfg)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

/// `rollwatch ARGS --config CFG`.
pub fn rollwatch(cfg: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rollwatch"));
    c.args(args).arg("--config").arg(cfg);
    c
}

/// libfaketime from Debian's `faketime`, or `None` (then the test says SKIPPED; CI
/// installs it and fails without it).
pub fn libfaketime() -> Option<&'static str> {
    const LIB: &str = "/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1";
    if Path::new(LIB).exists() {
        return Some(LIB);
    }
    assert!(
        std::env::var("CI").is_err(),
        "libfaketime is required in CI (apt-get install faketime)"
    );
    eprintln!("SKIPPED: libfaketime not installed (apt-get install faketime)");
    None
}

/// Runs `c` under libfaketime with its wall clock offset by what `offset_file` says
/// (`+0`, `-2h`, …; re-read on every clock call); the monotonic clock stays real.
pub fn with_faketime(c: &mut Command, lib: &str, offset_file: &Path) {
    c.env("LD_PRELOAD", lib)
        .env("FAKETIME_TIMESTAMP_FILE", offset_file)
        .env("FAKETIME_NO_CACHE", "1")
        .env("FAKETIME_DONT_FAKE_MONOTONIC", "1");
}

/// Runs `c` as `uid`:`gid` with exactly the supplementary `groups` (the test runs as
/// root): a user of the daemon, or an admin, or neither.
pub fn as_user(c: &mut Command, uid: u32, gid: u32, groups: &[u32]) {
    use std::os::unix::process::CommandExt;
    let groups: Vec<libc::gid_t> = groups.to_vec();
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        c.pre_exec(move || {
            if libc::setgroups(groups.len(), groups.as_ptr()) != 0
                || libc::setgid(gid) != 0
                || libc::setuid(uid) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// `p` and everything under it owned by `uid`:`gid`.
pub fn chown_tree(p: &Path, uid: u32, gid: u32) {
    std::os::unix::fs::chown(p, Some(uid), Some(gid)).unwrap();
    if p.is_dir() {
        for e in std::fs::read_dir(p).unwrap().flatten() {
            chown_tree(&e.path(), uid, gid);
        }
    }
}

/// Is this test running as root (able to run processes as other users)?
pub fn is_root() -> bool {
    let root = unsafe { libc::geteuid() } == 0;
    if !root {
        assert!(
            std::env::var("CI").is_err(),
            "the tests that switch users need root in CI"
        );
        eprintln!("SKIPPED: not root, cannot run processes as other users");
    }
    root
}
