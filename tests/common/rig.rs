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
    let mut c = Config::new(d, prefix)
        .heartbeat_ms(50)
        .daemon_extra(daemon_extra);
    if !top.is_empty() {
        c = c.replace("model = \"B\"", top);
    }
    c.write()
}

/// A test's configuration, built from the default one: the one place the tests make
/// theirs (isolated on its own iceoryx2 prefix and control socket, in the test's
/// directory), whatever else they change.
pub struct Config<'a> {
    dir: &'a Path,
    prefix: String,
    replace: Vec<(String, String)>,
    heartbeat_ms: Option<u64>,
    state_dir: bool,
    daemon_extra: String,
}

impl<'a> Config<'a> {
    /// The default configuration in `dir`, on `prefix`, with a state directory there
    /// and the default heartbeat.
    pub fn new(dir: &'a Path, prefix: &str) -> Config<'a> {
        Config {
            dir,
            prefix: prefix.to_string(),
            replace: Vec::new(),
            heartbeat_ms: None,
            state_dir: true,
            daemon_extra: String::new(),
        }
    }

    /// The first `from` of the default file replaced by `to` (it must be there).
    pub fn replace(mut self, from: &str, to: &str) -> Self {
        self.replace.push((from.to_string(), to.to_string()));
        self
    }

    /// The configuration's active implement.
    pub fn active_implement(self, name: &str) -> Self {
        self.replace(
            "active_implement = \"none\"",
            &format!("active_implement = \"{name}\""),
        )
    }

    pub fn heartbeat_ms(mut self, ms: u64) -> Self {
        self.heartbeat_ms = Some(ms);
        self
    }

    /// No `state_dir` (the implement choice not persisted; a test may add its own).
    pub fn no_state_dir(mut self) -> Self {
        self.state_dir = false;
        self
    }

    /// More `[daemon]` keys, or further tables, after the ones made here.
    pub fn daemon_extra(mut self, text: &str) -> Self {
        self.daemon_extra = text.to_string();
        self
    }

    /// Writes `rollwatch.toml` in the directory and gives its path.
    pub fn write(self) -> PathBuf {
        let mut base = include_str!("../../config/rollwatch.toml").to_string();
        for (from, to) in &self.replace {
            assert!(
                base.contains(from.as_str()),
                "the default configuration has no {from:?}"
            );
            base = base.replacen(from.as_str(), to, 1);
        }
        let mut daemon = format!(
            "[daemon]\niceoryx2_prefix = \"{}\"\ncontrol_socket = \"{}\"\n",
            self.prefix,
            self.dir.join("control.sock").display()
        );
        if let Some(ms) = self.heartbeat_ms {
            daemon += &format!("heartbeat_ms = {ms}\n");
        }
        if self.state_dir {
            daemon += &format!("state_dir = \"{}\"\n", self.dir.join("state").display());
        }
        let p = self.dir.join("rollwatch.toml");
        std::fs::write(&p, format!("{base}\n{daemon}{}\n", self.daemon_extra)).unwrap();
        p
    }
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

/// `rollwatchd --config CFG --source log:LOG --speed 0 --exit-at-end EXTRA…`: the log as
/// fast as it goes, the daemon exiting at its end.
pub fn rollwatchd_through_log(cfg: &Path, log: &Path, extra: &[&str]) -> Command {
    let source = format!("log:{}", log.display());
    let mut args = vec!["--source", source.as_str(), "--speed", "0", "--exit-at-end"];
    args.extend_from_slice(extra);
    rollwatchd(cfg, &args)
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

/// A local user made for one test (`useradd`) and removed after it (`userdel`), for the
/// rules that are about who may do what.
pub struct TestUser {
    pub name: String,
    pub uid: u32,
    pub gid: u32,
}

impl TestUser {
    /// A new system user `rwt<pid><tag>` without a home; `None` (the test says SKIPPED)
    /// when this is not root, which CI always is.
    pub fn new(tag: &str) -> Option<TestUser> {
        if !is_root() {
            return None;
        }
        let name = format!("rwt{}{tag}", std::process::id());
        let _ = Command::new("userdel").arg(&name).output();
        let o = Command::new("useradd")
            .args([
                "--system",
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                &name,
            ])
            .output()
            .expect("useradd runs");
        assert!(
            o.status.success(),
            "useradd {name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let id = |flag: &str| -> u32 {
            let o = Command::new("id").args([flag, &name]).output().unwrap();
            String::from_utf8_lossy(&o.stdout).trim().parse().unwrap()
        };
        Some(TestUser {
            uid: id("-u"),
            gid: id("-g"),
            name,
        })
    }

    /// `sh -c SCRIPT` as this user; its output.
    pub fn sh(&self, script: &str) -> std::process::Output {
        let mut c = Command::new("sh");
        c.args(["-c", script]);
        as_user(&mut c, self.uid, self.gid, &[]);
        c.output().unwrap()
    }
}

impl Drop for TestUser {
    fn drop(&mut self) {
        let _ = Command::new("userdel").arg(&self.name).output();
    }
}

/// The child's output once it exits, or after `limit` (then SIGTERM, and SIGKILL a
/// second later): a test of a hang fails instead of hanging.
pub fn wait_at_most(
    mut child: std::process::Child,
    limit: std::time::Duration,
) -> std::process::Output {
    let end = std::time::Instant::now() + limit;
    while std::time::Instant::now() < end {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    std::thread::sleep(std::time::Duration::from_secs(1));
    let _ = child.kill();
    child.wait_with_output().unwrap()
}

/// `script` run by `sh` in a mount namespace of its own (so it may mount a small tmpfs):
/// its output, or None when this machine gives none (the script exits 99 when its mount
/// fails) — a skip allowed outside CI only.
pub fn in_mount_namespace(
    script: &str,
    limit: std::time::Duration,
) -> Option<std::process::Output> {
    let child = std::process::Command::new("unshare")
        .args(["--mount", "sh", "-c", script])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let out = wait_at_most(child, limit);
    if out.status.code() == Some(99) {
        assert!(
            std::env::var("CI").is_err(),
            "a mount namespace is needed in CI: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        eprintln!("SKIPPED: no mount namespace here");
        return None;
    }
    Some(out)
}

/// A finished command's standard output and error, together (for assertions' messages).
pub fn output_text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}
