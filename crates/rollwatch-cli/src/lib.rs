//! `rollwatch`: the command-line tool. Data on stdout, progress and errors on stderr.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};
use rollwatch_display::watch;

pub mod plot;

mod calibrate;
mod control_cmd;
mod decode;
mod demo;
mod replay_cmd;
mod suspension_cmd;

use rollwatch_core::envelope::{DEFAULT_STEP_DEG, Envelope, EnvelopeRequest};
use rollwatch_core::model::rigid::PivotCase;
use rollwatch_core::vehicle::{MassProperties, ModelKind, VehicleConfig};
use rollwatch_io::config;
use rollwatch_io::config_source::{self, Fallback};
use rollwatch_io::exit::{self, ExitStatus};

#[derive(Parser)]
#[command(
    name = "rollwatch",
    version,
    about = "Rollover-stability monitor for farm tractors: tools"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// rollwatchd on a recorded scenario (real time, looping) with the status display:
    /// try rollwatch without a tractor.
    Demo {
        /// A built-in scenario (contour-15, …, as in replay/) or a scenario file.
        #[arg(default_value = "turn-uphill-22-sprayer")]
        scenario: String,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        seconds: Option<f64>,
        /// One JSON object per status instead of text lines.
        #[arg(long)]
        json: bool,
    },
    /// Compute the rollover envelope β1(σ), β2(σ) of the configured tractor.
    Envelope(EnvelopeArgs),
    /// Model C's front suspension: static state, stiffness, lock, roll-moment table and
    /// the roll-moment-vs-roll chart for several front loads (the paper's Figure 15).
    Suspension {
        /// Vehicle configuration (TOML); see `rollwatch check-config --help` for where it
        /// is looked for.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Also draw the chart to this .svg or .png file.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// Decode a candump log (or stdin with `-`) into named signals with units.
    Decode {
        /// candump -l log file, or `-` for stdin (`candump -L can0 | rollwatch decode -`).
        #[arg(default_value = "-")]
        log: String,
        /// Vehicle configuration whose sensor profiles to check (default: found as
        /// `rollwatch check-config --help` says).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output per decoded message.
        #[arg(long, value_enum, default_value = "table")]
        format: DecodeFormatArg,
        /// Only a summary: frames per PGN and source address, sensors found and missing,
        /// what could serve a missing role, bad lines, ignored frames.
        #[arg(long)]
        summary: bool,
        /// Radians and m/s instead of degrees and km/h.
        #[arg(long)]
        si: bool,
    },
    /// Calibrate the mounting of the tilt sensors (level ground, or two positions 180°
    /// apart), from live CAN or a candump log.
    Calibrate {
        /// `level`: on level ground; `two-position`: stand, turn 180° on the spot, stand.
        #[arg(value_enum)]
        method: CalibrationMethod,
        /// Vehicle configuration with the sensor profiles (a file, for --write).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Live: the CAN interface; the operator is guided through the steps.
        #[arg(long, conflicts_with = "log")]
        can: Option<String>,
        /// Seconds of standing still measured per position (live).
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// From a recording: a candump log …
        #[arg(long)]
        log: Option<PathBuf>,
        /// … and the time windows (seconds from its first frame) when the tractor stood
        /// still, `FROM:TO`; two for `two-position`.
        #[arg(long = "window", value_parser = parse_window)]
        windows: Vec<(f64, f64)>,
        /// Store the result in the configuration file.
        #[arg(long)]
        write: bool,
    },
    /// Print rollwatchd's status: a line (or `--json` an object) on every change of level
    /// and otherwise at most four a second; `--all` every sample; `--once` the current
    /// status, then exit.
    Watch {
        /// Configuration whose [daemon] settings name the services.
        #[arg(long)]
        config: Option<PathBuf>,
        /// One JSON object per status instead of a text line.
        #[arg(long)]
        json: bool,
        /// Print the current status and exit (0 if it is fresh and believed, else 1).
        #[arg(long)]
        once: bool,
        /// Every sample (about 300 a second), not only changes and four a second.
        #[arg(long)]
        all: bool,
        /// How long to wait for the daemon, seconds.
        #[arg(long, default_value_t = 5.0)]
        wait: f64,
        /// A status older than this (ms, on the monotonic clock) is not believed: a FAULT
        /// line "no data from rollwatchd" instead, repeated every second while it lasts.
        #[arg(long, default_value_t = 1000)]
        stale_ms: u64,
    },
    /// List or switch rollwatchd's active implement.
    Implement {
        #[command(subcommand)]
        action: ImplementAction,
        /// Configuration whose [daemon] settings name the services and the control
        /// socket.
        #[arg(long, global = true)]
        config: Option<PathBuf>,
    },
    /// rollwatchd's counters: frames per sensor, ignored, bad, bus losses, latency.
    Status {
        /// Configuration whose [daemon] settings name the services.
        #[arg(long)]
        config: Option<PathBuf>,
        /// One JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Replay a candump log: offline through the daemon's core (status timeline), or
    /// onto a (v)CAN interface with its recorded timing. One of --offline and --onto.
    Replay {
        /// candump -l log, or `-` for stdin.
        log: PathBuf,
        /// Offline: no bus, no iceoryx2, as fast as possible.
        #[arg(long, conflicts_with = "onto")]
        offline: bool,
        /// Onto this interface: every frame goes there (or as --map says).
        #[arg(long)]
        onto: Option<String>,
        /// Vehicle configuration (offline).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Offline output: a file (FILE.csv, FILE.jsonl or FILE.cbor), or `-` for
        /// standard output (the default).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Offline output format (default: by --out's extension, else CSV).
        #[arg(long, value_enum)]
        format: Option<TimelineArg>,
        /// Offline: the active implement (default: the scenario's when the log comes
        /// with one, X.toml beside X.log; else the configuration's).
        #[arg(long)]
        implement: Option<String>,
        /// Onto: speed factor (1 = recorded timing, 0 = as fast as possible).
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Onto: start again at the end, after 2.5 s of silence on the bus (a listening
        /// monitor sees a dropout, not the end's speed jumping to the start's).
        #[arg(long = "loop")]
        looping: bool,
        /// Onto: send frames logged on FROM to TO (repeatable), e.g. can0=vcan0.
        #[arg(long)]
        map: Vec<String>,
    },
    /// Generate a realistic candump log (and its truth) from a scenario.
    Simulate {
        /// A scenario file, or the name of a built-in one (contour-15, …).
        scenario: String,
        /// The candump log to write.
        #[arg(long)]
        out: PathBuf,
        /// Also write the truth (t, β, σ, β_eff, σ_eff, β1, level) as CSV.
        #[arg(long)]
        truth: Option<PathBuf>,
        /// Sensor addresses and the envelope come from this configuration.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Load and validate a configuration; print which one is used and what it describes.
    ///
    /// Every program looks for its configuration in one order: --config FILE, then
    /// $ROLLWATCH_CONFIG, then /etc/rollwatch/rollwatch.toml, then (rollwatch and
    /// rollwatch-display only, never rollwatchd) the built-in paper tractor.
    CheckConfig {
        /// Vehicle configuration (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

#[derive(clap::Args)]
struct EnvelopeArgs {
    /// Vehicle configuration (TOML); see `rollwatch check-config --help` for where it is
    /// looked for.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Model; default: the configuration's `model`.
    #[arg(long, value_enum)]
    model: Option<ModelArg>,
    /// Implement name, or `none` for the bare tractor; default: `active_implement`.
    #[arg(long)]
    implement: Option<String>,
    /// Model A's three-wheel case: body at the bump stop (the dangerous one) or not
    /// pivoted.
    #[arg(long, value_enum, default_value = "stop")]
    pivot: PivotArg,
    /// σ grid step, degrees (must divide 360).
    #[arg(long, default_value_t = DEFAULT_STEP_DEG)]
    step: f64,
    /// Output on stdout.
    #[arg(long, value_enum, default_value = "table")]
    format: Format,
    /// Also draw the rollover chart (polar + Cartesian) to this .svg or .png file.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Also write the envelope as a CBOR blob to this file (`-`: to standard output,
    /// instead of the table).
    #[arg(long)]
    cbor: Option<PathBuf>,
}

#[derive(Clone, Copy, ValueEnum)]
enum ModelArg {
    #[value(name = "A", alias = "a")]
    A,
    #[value(name = "B", alias = "b")]
    B,
    #[value(name = "C", alias = "c")]
    C,
    #[value(name = "triangle")]
    Triangle,
}

#[derive(Clone, Copy, ValueEnum)]
enum PivotArg {
    Stop,
    Zero,
}

#[derive(Subcommand)]
enum ImplementAction {
    /// The implements rollwatchd knows (* = active).
    List,
    /// Switch the active implement (`none` for the bare tractor): asks rollwatchd on its
    /// control socket; only root and the admin group may, and not while moving. Exit 0
    /// switched, 64 unknown implement, 69 no daemon, 75 refused, 77 not authorised.
    Set {
        /// An [[implement]] name of the configuration, or `none`.
        name: String,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum CalibrationMethod {
    Level,
    TwoPosition,
}

fn parse_window(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(':')
        .ok_or("expected FROM:TO in seconds, e.g. 2:7")?;
    let (a, b): (f64, f64) = (
        a.trim().parse().map_err(|_| "FROM is not a number")?,
        b.trim().parse().map_err(|_| "TO is not a number")?,
    );
    if !(a.is_finite() && b.is_finite() && b > a) {
        return Err("the window must have FROM < TO".into());
    }
    Ok((a, b))
}

#[derive(Clone, Copy, ValueEnum)]
enum TimelineArg {
    Csv,
    Jsonl,
    Cbor,
}

impl TimelineArg {
    fn format(self) -> rollwatch_io::timeline::TimelineFormat {
        match self {
            TimelineArg::Csv => rollwatch_io::timeline::TimelineFormat::Csv,
            TimelineArg::Jsonl => rollwatch_io::timeline::TimelineFormat::Jsonl,
            TimelineArg::Cbor => rollwatch_io::timeline::TimelineFormat::Cbor,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum DecodeFormatArg {
    Table,
    Jsonl,
}

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    Table,
    Csv,
    Json,
}

/// A failure with its exit status.
struct Failure {
    code: u8,
    message: String,
}

impl Failure {
    fn new(code: u8, message: impl Into<String>) -> Failure {
        Failure {
            code,
            message: message.into(),
        }
    }
}

impl From<config::ConfigError> for Failure {
    fn from(e: config::ConfigError) -> Self {
        Failure::new(e.exit_status(), e.to_string())
    }
}

impl From<rollwatch_io::simulate::ScenarioError> for Failure {
    fn from(e: rollwatch_io::simulate::ScenarioError) -> Self {
        Failure::new(e.exit_status(), e.to_string())
    }
}

impl From<String> for Failure {
    fn from(message: String) -> Self {
        Failure::new(1, message)
    }
}

/// A missing input file is exit 66 everywhere, said before anything else happens.
fn require_input(path: &Path, what: &str) -> Result<(), Failure> {
    if path.as_os_str() == "-" || path.exists() {
        return Ok(());
    }
    Err(Failure::new(
        exit::NO_INPUT,
        format!("{}: no such {what}", path.display()),
    ))
}

/// The configuration by the one search order (rollwatch falls back to the built-in paper
/// tractor).
fn load_config(flag: Option<&Path>) -> Result<VehicleConfig, Failure> {
    Ok(config_source::find(flag, Fallback::BuiltIn)?.0)
}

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
        Command::CheckConfig { config } => check_config(config.as_deref()),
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
            load_config(config.as_deref()).and_then(|cfg| match action {
                ImplementAction::List => control_cmd::list(&cfg).map_err(|e| Failure::new(1, e)),
                ImplementAction::Set { name } => {
                    control_cmd::set(&cfg, &name).map_err(|(code, e)| Failure::new(code, e))
                }
            })
        }
        Command::Status { config, json } => load_config(config.as_deref())
            .and_then(|cfg| control_cmd::status(&cfg, json).map_err(|e| Failure::new(1, e))),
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
        } => require_input(&log, "log").and_then(|_| match (offline, onto) {
            (true, None) => load_config(config_path.as_deref()).and_then(|cfg| {
                replay_cmd::offline(
                    &cfg,
                    &log,
                    out.as_deref(),
                    format.map(TimelineArg::format),
                    implement.as_deref(),
                )
            }),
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
        } => load_config(config_path.as_deref())
            .and_then(|cfg| simulate_cmd(&cfg, &scenario, &out, truth.as_deref())),
        Command::Watch {
            config,
            json,
            once,
            all,
            wait,
            stale_ms,
        } => load_config(config.as_deref()).and_then(|cfg| {
            let opts = watch::WatchOptions {
                json,
                once,
                all,
                wait_s: wait,
                stale_ms,
            };
            watch::run(&cfg, opts).map_err(|e| Failure::new(1, e))
        }),
        Command::Calibrate {
            method,
            config,
            can,
            seconds,
            log,
            windows,
            write,
        } => calibrate_cmd(
            method,
            config.as_deref(),
            can.as_deref(),
            seconds,
            log.as_deref(),
            windows,
            write,
        ),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}

fn decode_cmd(
    log: &str,
    config_path: Option<&Path>,
    format: DecodeFormatArg,
    summary: bool,
    si: bool,
) -> Result<(), Failure> {
    let (cfg, origin) = config_source::find(config_path, Fallback::BuiltIn)?;
    let input: Box<dyn std::io::BufRead> = if log == "-" {
        use std::io::IsTerminal;
        if std::io::stdin().is_terminal() {
            eprintln!(
                "rollwatch decode: reading a candump log from standard input (Ctrl-D ends it; \
                 `rollwatch decode FILE` decodes a file, `candump -L can0 | rollwatch decode` a \
                 live bus)"
            );
        }
        Box::new(std::io::BufReader::new(std::io::stdin()))
    } else {
        let f = std::fs::File::open(log).map_err(|e| {
            Failure::new(exit::NO_INPUT, format!("{log}: cannot open the log: {e}"))
        })?;
        Box::new(std::io::BufReader::with_capacity(1 << 16, f))
    };
    let name = if log == "-" { "stdin" } else { log };
    let opts = decode::DecodeOptions {
        format: match format {
            DecodeFormatArg::Table => decode::DecodeFormat::Table,
            DecodeFormatArg::Jsonl => decode::DecodeFormat::Jsonl,
        },
        summary,
        si,
    };
    let cfg_name = origin.describe();
    match decode::run(input, name, Some(&cfg), Some(&cfg_name), opts) {
        Ok(()) => Ok(()),
        // A closed pipe (`| head`) is not an error.
        Err(decode::DecodeError::Io(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(decode::DecodeError::Io(e)) => Err(Failure::new(1, format!("{name}: {e}"))),
        Err(decode::DecodeError::NotALog(m)) => Err(Failure::new(exit::DATA_ERROR, m)),
    }
}

fn calibrate_cmd(
    method: CalibrationMethod,
    config_flag: Option<&Path>,
    can: Option<&str>,
    seconds: f64,
    log: Option<&Path>,
    windows: Vec<(f64, f64)>,
    write: bool,
) -> Result<(), Failure> {
    if let Some(l) = log {
        require_input(l, "log")?;
    }
    let (cfg, origin) = config_source::find(config_flag, Fallback::BuiltIn)?;
    let config_path = match (origin.path(), write) {
        (Some(p), _) => p.to_path_buf(),
        (None, false) => PathBuf::from("(built-in)"),
        (None, true) => {
            return Err(Failure::new(
                2,
                "--write needs a configuration file to write into: give --config FILE (the \
                 built-in paper tractor cannot be written)",
            ));
        }
    };
    let config_path = config_path.as_path();
    let source = match (can, log) {
        (Some(iface), None) => calibrate::Source::Can { iface, seconds },
        (None, Some(path)) => calibrate::Source::Log { path, windows },
        _ => {
            return Err(Failure::new(
                2,
                "give either --can IFACE or --log FILE --window FROM:TO",
            ));
        }
    };
    let results = calibrate::run(&cfg, method == CalibrationMethod::TwoPosition, source)
        .map_err(|e| Failure::new(1, e))?;
    if write {
        calibrate::write(config_path, &cfg, &results).map_err(|e| Failure::new(1, e))?;
        eprintln!("rollwatch: mounting written to {}", config_path.display());
    } else {
        eprintln!(
            "rollwatch: not written (add --write to store it in {})",
            config_path.display()
        );
    }
    Ok(())
}

fn simulate_cmd(
    cfg: &rollwatch_core::vehicle::VehicleConfig,
    scenario: &str,
    out: &Path,
    truth: Option<&Path>,
) -> Result<(), Failure> {
    let (sc, origin) = rollwatch_io::builtin_scenarios::resolve(scenario)?;
    let (frames, t) = rollwatch_io::simulate::simulate(&sc, cfg)?;
    let to_stdout = out.as_os_str() == "-";
    let sink: Box<dyn Write> = if to_stdout {
        Box::new(std::io::stdout().lock())
    } else {
        Box::new(std::fs::File::create(out).map_err(|e| format!("{}: {e}", out.display()))?)
    };
    let mut w = std::io::BufWriter::new(sink);
    let written = frames
        .iter()
        .try_for_each(|f| rollwatch_io::can::candump::write_frame(&mut w, f))
        .and_then(|_| w.flush());
    match written {
        Ok(()) => {}
        // A reader that has seen enough (`| head`) ends the output, not the run.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
        Err(e) => return Err(format!("{}: {e}", out.display()).into()),
    }
    if let Some(p) = truth {
        std::fs::write(p, rollwatch_io::simulate::truth_csv(&t))
            .map_err(|e| format!("{}: {e}", p.display()))?;
    }
    eprintln!(
        "rollwatch: {} ({}): {} frames over {:.1} s → {}",
        sc.scenario.name,
        origin.describe(),
        frames.len(),
        sc.duration_s(),
        if to_stdout {
            "standard output".to_string()
        } else {
            out.display().to_string()
        }
    );
    Ok(())
}

fn check_config(flag: Option<&Path>) -> Result<(), Failure> {
    let origin = config_source::locate(flag, Fallback::BuiltIn)?;
    let cfg = config_source::load_from(&origin)?;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "using {}", origin.describe());
    let _ = writeln!(
        out,
        "{}: ok",
        origin
            .path()
            .map_or("(built-in)".into(), |p| p.display().to_string())
    );
    let _ = writeln!(out, "vehicle: {}", cfg.name);
    let _ = writeln!(out, "model: {}", cfg.model.label());
    for imp in std::iter::once(None).chain(cfg.implements.iter().map(Some)) {
        let m = MassProperties::combine(&cfg.tractor, imp);
        let active = imp.map(|i| i.name.as_str()) == cfg.active_implement.as_deref();
        let _ = writeln!(
            out,
            "{} {:<12} mass {:.0} kg, CG {:.3} m ahead of the rear axle, {:+.3} m left, {:.3} m high",
            if active { "*" } else { " " },
            imp.map_or("(none)", |i| i.name.as_str()),
            m.mass_kg,
            m.cg_x_m,
            m.cg_y_m,
            m.cg_height_m
        );
    }
    let _ = writeln!(out, "sensors:");
    for s in &cfg.sensors {
        let _ = writeln!(
            out,
            "  {:<16} {:<13} {:<20} SA 0x{:02X}  PGN {}",
            s.name,
            s.role.name(),
            s.layout.name(),
            s.source_address,
            s.layout.pgn()
        );
    }
    Ok(())
}

fn envelope(args: EnvelopeArgs) -> Result<(), Failure> {
    let cfg = load_config(args.config.as_deref())?;
    let model = match args.model {
        None => cfg.model,
        Some(ModelArg::A) => ModelKind::A,
        Some(ModelArg::B) => ModelKind::B,
        Some(ModelArg::C) => ModelKind::C,
        Some(ModelArg::Triangle) => ModelKind::Triangle,
    };
    let implement = match args.implement.as_deref() {
        None => cfg.active_implement.clone(),
        Some("none") => None,
        Some(name) => {
            if cfg.implement(name).is_none() {
                let known: Vec<&str> = cfg.implements.iter().map(|i| i.name.as_str()).collect();
                return Err(Failure::new(
                    2,
                    format!(
                        "--implement {name}: not in the configuration (known: {}; or none)",
                        if known.is_empty() {
                            "none defined".into()
                        } else {
                            known.join(", ")
                        }
                    ),
                ));
            }
            Some(name.to_string())
        }
    };
    let req = EnvelopeRequest {
        model,
        pivot: match args.pivot {
            PivotArg::Stop => PivotCase::Stop,
            PivotArg::Zero => PivotCase::Zero,
        },
        implement,
        step_deg: args.step,
    };

    if let Some(path) = &args.plot {
        crate::plot::chart_format(path).map_err(|e| Failure::new(2, e.to_string()))?;
    }

    let started = Instant::now();
    eprintln!(
        "rollwatch: generating the model {} envelope of \"{}\" ({} implement), σ step {}°…",
        req.model.label(),
        cfg.name,
        req.implement.as_deref().unwrap_or("no"),
        req.step_deg
    );
    let env = Envelope::generate(&cfg, &req).map_err(|e| Failure::new(1, e.to_string()))?;
    eprintln!(
        "rollwatch: {} σ points in {:.1} ms",
        env.nodes().count(),
        started.elapsed().as_secs_f64() * 1e3
    );

    let cbor_to_stdout = args.cbor.as_deref().is_some_and(|p| p.as_os_str() == "-");
    if let Some(path) = args.cbor.as_deref().filter(|_| !cbor_to_stdout) {
        std::fs::write(path, env.to_cbor()).map_err(|e| {
            Failure::new(
                1,
                format!("{}: cannot write the CBOR envelope: {e}", path.display()),
            )
        })?;
        eprintln!("rollwatch: envelope written to {}", path.display());
    }
    if let Some(path) = &args.plot {
        crate::plot::write_chart(&env, path).map_err(|e| Failure::new(1, e.to_string()))?;
        eprintln!("rollwatch: chart written to {}", path.display());
    }

    // Standard output carries the blob (`--cbor -`) or the table, CSV or JSON.
    let bytes = if cbor_to_stdout {
        env.to_cbor()
    } else {
        match args.format {
            Format::Table => table(&cfg, &env),
            Format::Csv => csv(&env),
            Format::Json => json(&env),
        }
        .into_bytes()
    };
    write_stdout(&bytes)
}

/// Writes `bytes` to standard output; a reader that closed it early (`| head`) ends the
/// output quietly, as cat does.
fn write_stdout(bytes: &[u8]) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    match out.write_all(bytes).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(Failure::new(1, format!("standard output: {e}")))
        }
        _ => Ok(()),
    }
}

fn table(cfg: &VehicleConfig, env: &Envelope) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let mass = MassProperties::combine(
        &cfg.tractor,
        env.meta.implement.as_deref().and_then(|n| cfg.implement(n)),
    );
    let _ = writeln!(s, "{}", crate::plot::chart_title(env));
    let _ = writeln!(
        s,
        "vehicle: {:.0} kg, CG {:.3} m ahead of the rear axle, {:+.3} m left, {:.3} m high; wheelbase {} m, half tracks {}/{} m",
        mass.mass_kg,
        mass.cg_x_m,
        mass.cg_y_m,
        mass.cg_height_m,
        cfg.tractor.wheelbase_m,
        cfg.tractor.front_half_track_m,
        cfg.tractor.rear_half_track_m
    );
    let (m1, m2) = (env.min_beta1(), env.min_beta2());
    let _ = writeln!(
        s,
        "min β1 {:6.2}° at σ {:+7.1}°  (first wheel lifts)",
        m1.beta_deg, m1.sigma_deg
    );
    let _ = writeln!(
        s,
        "min β2 {:6.2}° at σ {:+7.1}°  (second wheel lifts)",
        m2.beta_deg, m2.sigma_deg
    );
    let _ = writeln!(s);
    let _ = writeln!(s, "  σ (deg)   β1 (deg)   β2 (deg)   first wheel");
    for sigma in [-135.0, -90.0, -45.0, 0.0, 45.0, 90.0, 135.0, 180.0] {
        let l = env.limits_at(sigma);
        let first = env
            .nodes()
            .min_by(|a, b| (a.0 - sigma).abs().total_cmp(&(b.0 - sigma).abs()))
            .map_or("?", |(_, n)| n.first.label());
        let _ = writeln!(
            s,
            "  {sigma:+7.0}   {:8.2}   {:8.2}   {first}",
            l.beta1_deg, l.beta2_deg
        );
    }
    s
}

fn csv(env: &Envelope) -> String {
    use std::fmt::Write as _;
    let decimals = decimals_for(env.step_deg());
    let mut s = String::from("sigma_deg,beta1_deg,beta2_deg,first_wheel\n");
    for (sigma, n) in env.nodes() {
        let _ = writeln!(
            s,
            "{sigma:.decimals$},{:.4},{:.4},{}",
            n.beta1_deg,
            n.beta2_deg,
            n.first.label()
        );
    }
    s
}

/// Enough decimals to print every grid σ exactly (0.1 → 1, 0.25 → 2).
fn decimals_for(step: f64) -> usize {
    (0..6)
        .find(|&d| {
            let scale = 10f64.powi(d as i32);
            ((step * scale).round() - step * scale).abs() < 1e-9
        })
        .unwrap_or(6)
}

fn json(env: &Envelope) -> String {
    let (m1, m2) = (env.min_beta1(), env.min_beta2());
    let v = serde_json::json!({
        "vehicle": env.meta.vehicle_name,
        "model": env.meta.model.label(),
        "pivot": match env.meta.pivot { PivotCase::Stop => "stop", PivotCase::Zero => "zero" },
        "implement": env.meta.implement,
        "min_beta1_deg": m1.beta_deg,
        "min_beta1_sigma_deg": m1.sigma_deg,
        "min_beta2_deg": m2.beta_deg,
        "min_beta2_sigma_deg": m2.sigma_deg,
        "step_deg": env.step_deg(),
        "input_hash": env.input_hash_hex(),
    });
    format!("{v}\n")
}
