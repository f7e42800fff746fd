//! `rollwatch demo [SCENARIO]`: rollwatchd on a recorded scenario (real time, looping)
//! and the full-screen display in the same terminal (status lines when stdout is not a
//! terminal, JSON with --json). Needs no CAN and nothing installed: the
//! daemon runs in this process on an isolated iceoryx2 prefix.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use rollwatch::daemon::{self, RunOptions, SourceSpec};

pub fn run(root: &Path, scenario: &str, seconds: Option<f64>, json: bool) -> Result<(), String> {
    let dir = root.join("replay");
    let sc_path = dir.join(format!("{scenario}.toml"));
    let log = dir.join(format!("{scenario}.log"));
    let sc = rollwatch::simulate::Scenario::load(&sc_path).map_err(|e| {
        let known: Vec<String> = std::fs::read_dir(&dir)
            .map(|rd| {
                rd.flatten()
                    .filter_map(|e| {
                        e.file_name()
                            .to_str()
                            .and_then(|n| n.strip_suffix(".expect.toml"))
                            .map(str::to_string)
                    })
                    .collect()
            })
            .unwrap_or_default();
        format!("{e} (scenarios: {})", known.join(", "))
    })?;
    let mut cfg =
        rollwatch::config::load(&root.join("config/rollwatch.toml")).map_err(|e| e.to_string())?;
    cfg.active_implement = sc.scenario.implement.clone().filter(|n| n != "none");
    cfg.daemon.iceoryx2_prefix = Some(format!("rwdemo{}_", std::process::id()));
    // In this process, for this terminal only: no control socket, nothing persisted.
    cfg.daemon.control_socket = None;
    cfg.daemon.state_dir = None;
    eprintln!(
        "rollwatch demo: {} — {}",
        sc.scenario.name, sc.scenario.description
    );
    eprintln!(
        "rollwatch demo: rollwatchd replays {} in real time, looping; Ctrl-C ends",
        log.display()
    );
    daemon::install_signal_handlers();
    let dcfg = cfg.clone();
    let log2: PathBuf = log.clone();
    let daemon_thread = std::thread::spawn(move || {
        daemon::run(
            &dcfg,
            &dcfg.daemon,
            RunOptions {
                source: SourceSpec::Log {
                    path: log2,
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
    let stop = move || daemon::stop_requested() || until.is_some_and(|u| Instant::now() >= u);
    use std::io::IsTerminal;
    let shown = if !json && std::io::stdout().is_terminal() {
        let opts = rollwatch::display_terminal::TerminalOptions {
            stale_ms: 1000,
            alarm_command: None,
        };
        rollwatch::display_terminal::run(&cfg, &opts, Some(&stop))
    } else {
        crate::watch::run_until(&cfg, json, false, 10.0, 1000, Some(&stop))
    };
    daemon::request_stop();
    let ran = daemon_thread
        .join()
        .map_err(|_| "the daemon thread panicked".to_string())?
        .map_err(|e| e.to_string());
    if let Some(p) = &cfg.daemon.iceoryx2_prefix {
        for f in std::fs::read_dir("/dev/shm")
            .into_iter()
            .flatten()
            .flatten()
        {
            if f.file_name().to_string_lossy().starts_with(p.as_str()) {
                let _ = std::fs::remove_file(f.path());
            }
        }
    }
    shown.and(ran)
}
