//! `rollwatch demo [SCENARIO]`: rollwatchd on a recorded scenario (real time, looping)
//! and the full-screen display in the same terminal (status lines when stdout is not a
//! terminal, JSON with --json). Needs no CAN, no configuration file, no checkout: the
//! paper tractor and the scenarios are built in, the scenario's log is generated at
//! start, and the daemon runs in this process on an isolated iceoryx2 prefix.

use std::time::{Duration, Instant};

use rollwatchd::run_loop::{self, RunOptions, SourceSpec};
use rollwatchd::signals;

use crate::Failure;

/// Removes the generated log and the shared memory of the demo's prefix when the demo
/// ends, whichever way.
struct Cleanup {
    log: std::path::PathBuf,
    prefix: String,
}

impl Drop for Cleanup {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.log);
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

pub fn run(scenario: &str, seconds: Option<f64>, json: bool) -> Result<(), crate::Failure> {
    let (sc, origin) = rollwatch_io::builtin_scenarios::resolve(scenario)?;
    // The paper tractor, or the vehicle the scenario was made for (built in with it).
    let vehicle = rollwatch_io::builtin_scenarios::vehicle_of(&sc, &origin);
    let mut cfg = rollwatch_io::builtin_scenarios::load_vehicle(&vehicle)
        .map_err(|e| crate::Failure::new(rollwatch_io::exit::CONFIG, e.to_string()))?;
    cfg.active_implement = sc.scenario.implement.clone().filter(|n| n != "none");
    let prefix = format!("rwdemo{}_", std::process::id());
    cfg.daemon.iceoryx2_prefix = Some(prefix.clone());
    // In this process, for this terminal only: no control socket, nothing persisted.
    cfg.daemon.control_socket = None;
    cfg.daemon.state_dir = None;
    // The scenario's log, as `rollwatch simulate` makes it (the committed logs of replay/
    // are exactly this).
    let (frames, _) = rollwatch_io::simulate::simulate(&sc, &cfg)?;
    let dir = std::env::var_os("XDG_RUNTIME_DIR")
        .map(std::path::PathBuf::from)
        .filter(|d| d.is_dir())
        .unwrap_or_else(std::env::temp_dir);
    let log = dir.join(format!("rollwatch-demo-{}.log", std::process::id()));
    let cleanup = Cleanup {
        log: log.clone(),
        prefix: prefix.clone(),
    };
    let mut text = Vec::with_capacity(frames.len() * 48);
    for f in &frames {
        rollwatch_io::can::candump::write_frame(&mut text, f).map_err(|e| e.to_string())?;
    }
    std::fs::write(&log, text).map_err(|e| format!("{}: {e}", log.display()))?;
    eprintln!(
        "rollwatch demo: {} — {}",
        sc.scenario.name, sc.scenario.description
    );
    eprintln!(
        "rollwatch demo: rollwatchd replays {} in real time, looping, judged against {}; Ctrl-C ends",
        origin.describe(),
        vehicle.describe()
    );
    signals::install_signal_handlers();
    let dcfg = cfg.clone();
    let daemon_log = log.clone();
    let daemon_thread = std::thread::spawn(move || {
        run_loop::run(
            &dcfg,
            &dcfg.daemon,
            RunOptions {
                source: SourceSpec::Log {
                    path: daemon_log,
                    speed: 1.0,
                    looping: true,
                    stamp_now: false,
                },
                record: None,
                exit_at_end: false,
            },
        )
    });
    let until = seconds.map(|s| Instant::now() + Duration::from_secs_f64(s));
    let stop = move || signals::stop_requested() || until.is_some_and(|u| Instant::now() >= u);
    use std::io::IsTerminal;
    let shown = if !json && std::io::stdout().is_terminal() {
        let opts = rollwatch_display::terminal::TerminalOptions {
            stale_ms: 1000,
            alarm_command: None,
        };
        rollwatch_display::terminal::run(&cfg, &opts, Some(&stop)).map_err(Failure::from)
    } else {
        let opts = rollwatch_display::watch::WatchOptions {
            json,
            once: false,
            fail_on: rollwatch_core::monitor::Level::Fault,
            all: false,
            wait_s: 10.0,
            stale_ms: 1000,
            stamp: None,
        };
        rollwatch_display::watch::run_until(&cfg, opts, Some(&stop)).map_err(Failure::from)
    };
    signals::request_stop();
    let ran = daemon_thread
        .join()
        .map_err(|_| "the daemon thread panicked".to_string())?
        .map_err(Failure::from);
    drop(cleanup);
    shown.and(ran)
}
