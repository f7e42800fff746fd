//! `rollwatch`: the command-line tool. Data on stdout, progress and errors on stderr.

use std::process::ExitCode;

use clap::Parser;
use rollwatch_display::watch;

pub mod plot;

mod args;
mod calibrate;
mod check_config;
mod control_cmd;
mod decode;
mod demo;
mod envelope_cmd;
mod events_cmd;
mod failure;
mod fleet_cmd;
pub mod fleet_screen;
mod replay_cmd;
mod simulate_cmd;
mod suspension_cmd;

use args::*;
pub(crate) use failure::Failure;
use failure::*;

use calibrate::calibrate_cmd;
use check_config::check_config;
use decode::decode_cmd;
use envelope_cmd::envelope;
use simulate_cmd::simulate_cmd;

/// The `rollwatch` binary's body.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Envelope(args) => envelope(args),
        Command::Demo {
            scenario,
            seconds,
            json,
        } => demo::run(&scenario, seconds, json),
        Command::CheckConfig { config, against } => {
            check_config(config.as_deref(), against.as_deref())
        }
        Command::Suspension { config, plot } => load_config(config.as_deref())
            .and_then(|cfg| suspension_cmd::run(&cfg, plot.as_deref())),
        Command::Decode {
            log,
            config,
            format,
            summary,
            si,
        } => decode_cmd(&log, config.as_deref(), format, summary, si),
        Command::Implement { action, config } => {
            load_client_config(config.as_deref()).and_then(|cfg| match action {
                ImplementAction::List => control_cmd::list(&cfg).map_err(Failure::from),
                ImplementAction::Set { name } => {
                    control_cmd::set(&cfg, &name).map_err(|(code, e)| Failure::new(code, e))
                }
            })
        }
        Command::Events {
            action,
            dir,
            config,
        } => events_cmd::run(action, dir.as_deref(), config.as_deref()),
        Command::Mark { text, config } => load_client_config(config.as_deref()).and_then(|cfg| {
            control_cmd::mark(&cfg, &text.join(" ")).map_err(|(code, e)| Failure::new(code, e))
        }),
        Command::Alarm { action, config } => {
            load_client_config(config.as_deref()).and_then(|cfg| match action {
                args::AlarmAction::Cancel => {
                    control_cmd::cancel_alarm(&cfg).map_err(|(code, e)| Failure::new(code, e))
                }
            })
        }
        Command::Status { config, json } => load_client_config(config.as_deref())
            .and_then(|cfg| control_cmd::status(&cfg, json).map_err(Failure::from)),
        Command::Replay {
            log,
            offline,
            onto,
            config: config_path,
            out,
            format,
            implement,
            speed,
            looping,
            map,
            events,
            plot,
        } => require_input(&log, "log").and_then(|_| match (offline, onto) {
            (false, _) if plot.is_some() => Err(Failure::new(
                2,
                "--plot is for --offline (a replay onto a bus is watched with rollwatch watch)",
            )),
            (true, None) if speed != 1.0 || looping || !map.is_empty() => Err(Failure::new(
                2,
                "--speed, --loop and --map are for --onto IFACE: --offline runs as fast as it can, once",
            )),
            (true, None) => replay_cmd::offline(
                config_path.as_deref(),
                &log,
                out.as_deref(),
                format.map(TimelineArg::format),
                implement.as_deref(),
                events.as_deref(),
                plot.as_deref(),
            ),
            (false, Some(iface)) if speed >= 0.0 && speed.is_finite() => {
                replay_cmd::onto(&log, &iface, speed, looping, &map)
            }
            (false, Some(_)) => Err(Failure::new(2, "--speed must be >= 0")),
            _ => Err(Failure::new(2, "give --offline or --onto IFACE")),
        }),
        Command::Simulate {
            scenario,
            out,
            truth,
            config: config_path,
        } => simulate_cmd(config_path.as_deref(), &scenario, &out, truth.as_deref()),
        Command::Watch {
            config,
            json,
            once,
            fail_on,
            all,
            timestamp,
            wait,
            stale_ms,
        } => load_client_config(config.as_deref()).and_then(|cfg| {
            let opts = watch::WatchOptions {
                json,
                once,
                fail_on,
                stamp: timestamp,
                all,
                wait_s: wait,
                stale_ms,
            };
            watch::run(&cfg, opts).map_err(Failure::from)
        }),
        Command::Fleet(args) => fleet_cmd::run(args),
        Command::Calibrate {
            method,
            config,
            can,
            seconds,
            log,
            windows,
            sensor,
            write,
        } => calibrate_cmd(calibrate::CalibrateArgs {
            method,
            config_flag: config.as_deref(),
            can: can.as_deref(),
            seconds,
            log: log.as_deref(),
            windows,
            sensor: sensor.as_deref(),
            write,
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}
