//! The display's terminal adapter: crossterm input, the ratatui terminal, iceoryx2
//! subscribers (status, its event, the envelope), reconnection after a daemon restart,
//! the alarm bell/command. The view itself is `display`.

use std::io::Write;
use std::time::{Duration, Instant};

use crossterm::event::{self, Event, KeyCode, KeyModifiers};
use iceoryx2::prelude::*;

use crate::error::DisplayError;
use crate::view::{DisplayConfig, DisplayState};
use rollwatch_core::envelope::Envelope;
use rollwatch_io::clock::monotonic_ns as now_ns;
use rollwatch_ipc::reader::Connection;

/// Terminal options.
pub struct TerminalOptions {
    pub stale_ms: u64,
    pub alarm_command: Option<String>,
}

/// Runs the full-screen display until q / Ctrl-C (or `stop` says so).
pub fn run(
    cfg: &rollwatch_core::vehicle::VehicleConfig,
    args: &TerminalOptions,
    stop: Option<&dyn Fn() -> bool>,
) -> Result<(), DisplayError> {
    let ice = rollwatch_ipc::services::iceoryx2_config(&cfg.daemon)?;
    let node = rollwatch_ipc::services::client_node(&ice, SignalHandlingMode::Disabled)?;
    let mut state = DisplayState::new(DisplayConfig {
        stale_ns: i64::try_from(args.stale_ms.saturating_mul(1_000_000)).unwrap_or(i64::MAX),
        monochrome: std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty()),
        require_identity: true,
        ..DisplayConfig::default()
    });
    state.set_implement_names(
        std::iter::once("none".to_string())
            .chain(cfg.implements.iter().map(|i| i.name.clone()))
            .collect(),
    );
    use std::io::IsTerminal;
    if !(std::io::stdin().is_terminal() && std::io::stdout().is_terminal()) {
        return Err(DisplayError::NoTerminal);
    }
    // ratatui puts the terminal in raw mode on the alternate screen and restores it on
    // panic; restore() below on every normal exit.
    let mut terminal = ratatui::try_init()?;
    let mut conn = None;
    let mut last_try = Instant::now() - Duration::from_secs(1);
    let mut last_draw = Instant::now() - Duration::from_secs(1);
    // The daemon's answers to "cancel the call for help", from a thread of their own
    // (the request waits for the daemon; the screen does not).
    let (answers_tx, answers) = std::sync::mpsc::channel::<String>();
    let result = (|| -> Result<(), DisplayError> {
        loop {
            while let Ok(a) = answers.try_recv() {
                state.cancel_answer = Some(a);
            }
            if stop.is_some_and(|f| f()) {
                return Ok(());
            }
            if conn.is_none() && last_try.elapsed() >= Duration::from_millis(500) {
                last_try = Instant::now();
                conn = rollwatch_ipc::reader::connect(&node, &cfg.daemon);
                if let Some(c) = &conn {
                    state.connected(c.service.static_config().max_publishers());
                    // Perhaps a new daemon: no envelope drawn until its own comes.
                    state.clear_envelope();
                }
            }
            if let Some(c) = conn.as_mut() {
                c.open_envelope_if_missing(&node, &cfg.daemon);
            }
            let mut sound = false;
            let mut lost = false;
            if let Some(Connection {
                status: sub,
                listener,
                envelope: env,
                service,
            }) = &conn
            {
                let _ = listener.timed_wait(|_| {}, Duration::from_millis(50));
                loop {
                    match sub.receive() {
                        Ok(Some(s)) => {
                            let from = s.header().publisher_id().value();
                            if !state.knows_publisher(from, s.daemon_pid) {
                                let found =
                                    rollwatch_ipc::services::status_publisher(service, from);
                                state.publisher_is(from, found);
                            }
                            sound |= state.handle_status(s.0, from, now_ns()).sound;
                        }
                        Ok(None) => break,
                        Err(_) => {
                            lost = true;
                            break;
                        }
                    }
                }
                if let Some(env) = env {
                    while let Ok(Some(blob)) = env.receive() {
                        if let Ok(e) = Envelope::from_cbor(blob.payload()) {
                            state.set_envelope(e);
                        }
                    }
                }
            } else {
                std::thread::sleep(Duration::from_millis(50));
            }
            // A restarted daemon: reconnect once our data goes stale.
            if lost
                || (conn.is_some()
                    && state.stale(now_ns())
                    && last_try.elapsed() >= Duration::from_secs(1))
            {
                conn = None;
            }
            sound |= state.tick(now_ns()).sound;
            if sound {
                print!("\x07");
                let _ = std::io::stdout().flush();
                if let Some(cmd) = &args.alarm_command {
                    let _ = std::process::Command::new("sh").args(["-c", cmd]).spawn();
                }
            }
            while event::poll(Duration::ZERO)? {
                if let Event::Key(k) = event::read()? {
                    match k.code {
                        KeyCode::Char('q') => return Ok(()),
                        KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => {
                            return Ok(());
                        }
                        KeyCode::Char('a') => {
                            state.acknowledge(now_ns());
                            use crate::view::OverturnAlarm as O;
                            if matches!(
                                state.overturn_alarm(now_ns()),
                                Some(O::Counting(_) | O::Raised)
                            ) {
                                cancel_alarm(cfg, answers_tx.clone());
                            }
                        }
                        _ => {}
                    }
                }
            }
            if last_draw.elapsed() >= Duration::from_millis(50) {
                let now = now_ns();
                terminal.draw(|f| state.render(f, now))?;
                last_draw = Instant::now();
            }
        }
    })();
    ratatui::restore();
    result
}

/// Asks rollwatchd to cancel the call for help (the overturn alarm), on its control
/// socket, from a thread; its answer in words goes to `answer`.
fn cancel_alarm(
    cfg: &rollwatch_core::vehicle::VehicleConfig,
    answer: std::sync::mpsc::Sender<String>,
) {
    let Some(path) = cfg.daemon.control_socket.clone() else {
        let _ = answer.send("cannot cancel: [daemon] control_socket is empty".into());
        return;
    };
    std::thread::spawn(move || {
        let words = match rollwatch_ipc::control_client::request(
            &path,
            "alarm cancel",
            Duration::from_secs(3),
        ) {
            Ok(a) if a.starts_with("ok") => "cancelled".to_string(),
            Ok(a) => format!("not cancelled: {a}"),
            Err(e) => format!("not cancelled: {e:?}"),
        };
        let _ = answer.send(words);
    });
}
