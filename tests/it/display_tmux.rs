//! rollwatch-display as the operator sees it: driven in tmux (send-keys, capture-pane)
//! against rollwatchd replaying a recorded scenario. Needs tmux (CI installs it); without
//! it the tests say SKIPPED, and fail under CI.

use std::process::{Child, Command, Stdio};

use crate::common::rig;
use std::time::{Duration, Instant};

pub(crate) fn have_tmux() -> bool {
    let ok = Command::new("tmux")
        .arg("-V")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        assert!(std::env::var("CI").is_err(), "tmux is required in CI");
        eprintln!("SKIPPED: tmux not installed");
    }
    ok
}

/// A detached tmux session `name` of `w`×`h` running `cmd` (one of the same name, left by
/// an earlier run, killed first).
pub(crate) fn start_session(name: &str, w: u16, h: u16, cmd: &str) {
    let _ = Command::new("tmux")
        .args(["kill-session", "-t", name])
        .stderr(Stdio::null())
        .status();
    let (w, h) = (w.to_string(), h.to_string());
    let ok = Command::new("tmux")
        .args(["new-session", "-d", "-s", name, "-x", &w, "-y", &h, cmd])
        .status()
        .unwrap();
    assert!(ok.success(), "tmux new-session {name}");
}

/// What session `name` shows now.
pub(crate) fn capture(name: &str) -> String {
    let o = Command::new("tmux")
        .args(["capture-pane", "-t", name, "-p"])
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout).to_string()
}

struct Rig {
    session: String,
    cfg: std::path::PathBuf,
    prefix: String,
}

impl Rig {
    fn new(tag: &str) -> Rig {
        Rig::with_env(tag, "")
    }

    /// The display started with `env` (`VAR=value …`) before its command.
    fn with_env(tag: &str, env: &str) -> Rig {
        Rig::with_parts(tag, env, "")
    }

    /// … and `daemon_extra` added to the configuration (`[daemon]` keys or tables).
    fn with_parts(tag: &str, env: &str, daemon_extra: &str) -> Rig {
        let d = std::env::temp_dir().join(format!("rollwatch-disp-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let prefix = format!("rwdt{}{tag}_", std::process::id());
        let cfg = rig::Config::new(&d, &prefix)
            .active_implement("sprayer")
            .heartbeat_ms(100)
            .no_state_dir()
            .daemon_extra(daemon_extra)
            .write();
        let session = format!("rwdisp{}{tag}", std::process::id());
        let cmd = format!(
            "{env} {} --config {} --stale-ms 1000",
            env!("CARGO_BIN_EXE_rollwatch-display"),
            cfg.display()
        );
        start_session(&session, 100, 32, &cmd);
        Rig {
            session,
            cfg,
            prefix,
        }
    }

    fn daemon(&self, looping: bool) -> Child {
        self.daemon_on(
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/replay/turn-uphill-22-sprayer.log"
            ),
            looping,
        )
    }

    fn daemon_on(&self, log: &str, looping: bool) -> Child {
        let mut c = Command::new(env!("CARGO_BIN_EXE_rollwatchd"));
        c.arg("--config").arg(&self.cfg);
        c.args(["--source", &format!("log:{log}"), "--log-level", "error"]);
        if looping {
            c.arg("--loop");
        }
        c.stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    }

    fn screen(&self) -> String {
        capture(&self.session)
    }

    /// Waits until the screen satisfies `pred`; returns that screen.
    fn wait_for(&self, what: &str, within: Duration, pred: impl Fn(&str) -> bool) -> String {
        let end = Instant::now() + within;
        loop {
            let s = self.screen();
            if pred(&s) {
                return s;
            }
            assert!(
                Instant::now() < end,
                "timed out waiting for {what}; screen:\n{s}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["send-keys", "-t", &self.session, "q"])
            .status();
        std::thread::sleep(Duration::from_millis(200));
        let _ = Command::new("tmux")
            .args(["kill-session", "-t", &self.session])
            .stderr(Stdio::null())
            .status();
        for f in std::fs::read_dir("/dev/shm")
            .into_iter()
            .flatten()
            .flatten()
        {
            if f.file_name().to_string_lossy().starts_with(&self.prefix) {
                let _ = std::fs::remove_file(f.path());
            }
        }
    }
}

/// The first row of the band's block letters for a word.
fn band(word: &str) -> String {
    rollwatch_display::view::big_text(word, 200)[0]
        .trim_end()
        .to_string()
}

fn margin(screen: &str) -> Option<f64> {
    let line = screen.lines().find(|l| l.contains("margin to lift"))?;
    line.split("margin to lift")
        .nth(1)?
        .split('°')
        .next()?
        .trim()
        .parse()
        .ok()
}

#[test]
fn band_and_margin_follow_the_scenario_from_ok_to_danger() {
    if !have_tmux() {
        return;
    }
    let rig = Rig::new("a");
    rig.wait_for("waiting for rollwatchd", Duration::from_secs(5), |s| {
        s.contains("WAITING FOR ROLLWATCHD")
    });
    let mut d = rig.daemon(false);
    let caution = rig.wait_for("CAUTION", Duration::from_secs(8), |s| {
        s.contains(&band("CAUTION"))
    });
    let m0 = margin(&caution).expect("a margin");
    let ok = rig.wait_for("OK", Duration::from_secs(15), |s| {
        s.contains(&band("OK")) && !s.contains(&band("CAUTION"))
    });
    let m1 = margin(&ok).expect("a margin");
    let danger = rig.wait_for("DANGER", Duration::from_secs(15), |s| {
        s.contains(&band("DANGER"))
    });
    let m2 = margin(&danger).expect("a margin");
    // DANGER comes early (the margin is closing fast); the margin keeps shrinking.
    let late = rig.wait_for("a small margin", Duration::from_secs(5), |s| {
        margin(s).is_some_and(|m| m < 2.0)
    });
    let m3 = margin(&late).unwrap();
    assert!(
        m1 > m0 && m2 < m1 && m3 < m2,
        "margins {m0} → {m1} → {m2} → {m3}"
    );
    assert!(danger.contains("time to limit") && danger.contains("sprayer / B"));
    d.kill().unwrap();
    d.wait().unwrap();
}

#[test]
fn killed_daemon_shows_fault_within_the_timeout_and_clears_after_restart() {
    if !have_tmux() {
        return;
    }
    let rig = Rig::new("b");
    let mut d = rig.daemon(true);
    rig.wait_for("a level", Duration::from_secs(10), |s| {
        s.contains(&band("CAUTION")) || s.contains(&band("OK"))
    });
    unsafe { libc::kill(d.id() as i32, libc::SIGKILL) };
    d.wait().unwrap();
    let killed = Instant::now();
    let fault = rig.wait_for("FAULT", Duration::from_secs(3), |s| {
        s.contains(&band("FAULT"))
    });
    assert!(
        killed.elapsed() < Duration::from_millis(1000 + 500),
        "FAULT after {:?}",
        killed.elapsed()
    );
    assert!(fault.contains("NO DATA FROM ROLLWATCHD"));
    let mut d = rig.daemon(true);
    rig.wait_for("FAULT cleared", Duration::from_secs(10), |s| {
        !s.contains(&band("FAULT")) && (s.contains(&band("CAUTION")) || s.contains(&band("OK")))
    });
    unsafe { libc::kill(d.id() as i32, libc::SIGTERM) };
    d.wait().unwrap();
}

/// The daemon dies, then the display's wall clock is stepped back two hours (libfaketime;
/// a GNSS or NTP correction does the same): the display stays FAULT and never shows a
/// negative data age — freshness is judged on the monotonic clock.
#[test]
fn wall_clock_stepped_back_two_hours_after_the_daemon_died_keeps_fault() {
    if !have_tmux() {
        return;
    }
    const LIB: &str = "/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1";
    if !std::path::Path::new(LIB).exists() {
        assert!(
            std::env::var("CI").is_err(),
            "libfaketime is required in CI"
        );
        eprintln!("SKIPPED: libfaketime not installed (apt-get install faketime)");
        return;
    }
    let offset = std::env::temp_dir().join(format!("rollwatch-faketime-{}", std::process::id()));
    std::fs::write(&offset, "+0\n").unwrap();
    let rig = Rig::with_env(
        "f",
        &format!(
            "env LD_PRELOAD={LIB} FAKETIME_TIMESTAMP_FILE={} FAKETIME_NO_CACHE=1 \
             FAKETIME_DONT_FAKE_MONOTONIC=1",
            offset.display()
        ),
    );
    let mut d = rig.daemon(true);
    rig.wait_for("a level", Duration::from_secs(10), |s| {
        s.contains(&band("CAUTION")) || s.contains(&band("OK"))
    });
    unsafe { libc::kill(d.id() as i32, libc::SIGKILL) };
    d.wait().unwrap();
    rig.wait_for("FAULT", Duration::from_secs(3), |s| {
        s.contains(&band("FAULT"))
    });
    std::fs::write(&offset, "-2h\n").unwrap();
    let end = Instant::now() + Duration::from_secs(5);
    let mut screens = 0;
    while Instant::now() < end {
        let s = rig.screen();
        assert!(
            s.contains(&band("FAULT")) && !s.contains("data age        -"),
            "after the clock step:\n{s}"
        );
        screens += 1;
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(screens >= 20);
    let _ = std::fs::remove_file(&offset);
}

#[test]
fn acknowledge_key_is_shown_and_q_quits_restoring_the_terminal() {
    if !have_tmux() {
        return;
    }
    let rig = Rig::new("c");
    let mut d = rig.daemon(true);
    rig.wait_for("CAUTION", Duration::from_secs(10), |s| {
        s.contains(&band("CAUTION"))
    });
    Command::new("tmux")
        .args(["send-keys", "-t", &rig.session, "a"])
        .status()
        .unwrap();
    rig.wait_for("acknowledged", Duration::from_secs(3), |s| {
        s.contains("(alarm acknowledged)")
    });
    Command::new("tmux")
        .args(["send-keys", "-t", &rig.session, "q"])
        .status()
        .unwrap();
    // The program has ended: the pane is back to the shell-less dead pane or closed.
    std::thread::sleep(Duration::from_millis(500));
    let alive = Command::new("tmux")
        .args(["has-session", "-t", &rig.session])
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success();
    assert!(!alive, "the display did not exit on q");
    d.kill().unwrap();
    d.wait().unwrap();
}

/// An overturned tractor (a log of it lying at 70°): the display says OVERTURNED and
/// counts down to the call for help; `a` cancels it (the daemon's answer on the screen),
/// and the status then says so.
#[test]
fn the_a_key_cancels_the_call_for_help_of_an_overturn() {
    if !have_tmux() {
        return;
    }
    let rig = Rig::with_parts("ot", "", "[alarm]\ncountdown_s = 20\n");
    let d = rig.cfg.parent().unwrap().to_path_buf();
    let log = rig::steady_log(&d, "lying.log", 70.0, 90.0, 40.0);
    let mut daemon = rig.daemon_on(log.to_str().unwrap(), false);
    let counting = rig.wait_for("the countdown", Duration::from_secs(10), |s| {
        s.contains("calling for help in") && s.contains("press a to cancel")
    });
    assert!(counting.contains(&band("OVERTURNED")), "{counting}");
    let _ = Command::new("tmux")
        .args(["send-keys", "-t", &rig.session, "a"])
        .status();
    let done = rig.wait_for("cancelled", Duration::from_secs(5), |s| {
        s.contains("the call for help was cancelled")
    });
    assert!(done.contains("cancelled"), "{done}");
    daemon.kill().unwrap();
    daemon.wait().unwrap();
}
