//! The command line: every subcommand and option, with the words `--help` shows.

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};
use rollwatch_core::envelope::DEFAULT_STEP_DEG;

#[derive(Parser)]
#[command(
    name = "rollwatch",
    version,
    about = "Rollover-stability monitor for farm tractors: tools"
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Subcommand)]
pub(crate) enum Command {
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
        /// Calibrate only this sensor (its [[sensor]] name); default: every inclinometer
        /// and accelerometer.
        #[arg(long)]
        sensor: Option<String>,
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
        /// Print the current status and exit — a health check: 0 for a fresh, believed
        /// status below --fail-on; 1 at or above it, or not believed; 69 when no
        /// rollwatchd publishes (none there, or silent for --stale-ms).
        #[arg(long)]
        once: bool,
        /// With --once: the level that fails the check, caution, warning, danger or
        /// fault (SETTLING counts as fault: blind, the attitude not known yet).
        #[arg(long, requires = "once", default_value = "fault", value_parser = rollwatch_display::watch::parse_fail_on)]
        fail_on: rollwatch_core::monitor::Level,
        /// Every sample (about 300 a second), not only changes and four a second.
        #[arg(long)]
        all: bool,
        /// A stamp before each line, as candump's -t: a absolute (s since the epoch), A
        /// with the date (UTC), z since the first line, d since the previous one. A
        /// status is stamped with its publication. (JSON carries its own times.)
        #[arg(short = 't', long = "timestamp", value_name = "a|A|z|d", conflicts_with = "json", value_parser = rollwatch_display::watch::parse_stamp)]
        timestamp: Option<rollwatch_display::watch::Stamp>,
        /// How long to wait for the daemon, seconds.
        #[arg(long, default_value_t = 5.0)]
        wait: f64,
        /// A status older than this (ms, on the monotonic clock, 100–10000) is not
        /// believed: a FAULT line "no data from rollwatchd" instead, repeated every second
        /// while it lasts.
        #[arg(long, default_value_t = 1000, value_parser = rollwatch_ipc::guard::parse_stale_ms)]
        stale_ms: u64,
    },
    /// The farm office: every tractor of a fleet over Zenoh (docs/fleet.md) — one row per
    /// tractor, incidents below, an overturn as a full-width alarm until acknowledged.
    Fleet(FleetArgs),
    /// List or switch rollwatchd's active implement.
    Implement {
        #[command(subcommand)]
        action: ImplementAction,
        /// Configuration whose [daemon] settings name the services and the control
        /// socket.
        #[arg(long, global = true)]
        config: Option<PathBuf>,
    },
    /// The overturn alarm: `cancel` the call for help while it counts down (or after it
    /// was raised), as the display's `a` key does. Only root and the admin group may.
    /// Exit 0 cancelled, 69 no daemon, 75 nothing to cancel, 77 not authorised.
    Alarm {
        #[command(subcommand)]
        action: AlarmAction,
        /// Configuration whose [daemon] settings name the control socket.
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
        /// Offline: a chart of the replay (FILE.svg or FILE.png): β, β_eff and β1, the
        /// margin and the level against time, each change of level, implement and flags
        /// named where it happened.
        #[arg(long, value_name = "FILE")]
        plot: Option<PathBuf>,
        /// Offline: write the event files a daemon would have written (DANGER, FAULT
        /// while moving, overturn) into this directory.
        #[arg(long)]
        events: Option<PathBuf>,
    },
    /// The event recorder's files: list, show, export (which unlocks a DANGER or
    /// overturn event), replay.
    Events {
        #[command(subcommand)]
        action: EventsAction,
        /// The events' directory (default: `[recorder] dir`, else `events` in the state
        /// directory of the configuration, else /var/lib/rollwatch/events).
        #[arg(long, global = true)]
        dir: Option<PathBuf>,
        /// Configuration (for its [recorder] and [daemon] state_dir).
        #[arg(long, global = true)]
        config: Option<PathBuf>,
    },
    /// Mark this moment: the recorder keeps the minute before and `post_s` after (an
    /// incident worth keeping). Root, the admin group and the display's user may.
    Mark {
        /// A note kept with the mark.
        text: Vec<String>,
        /// Configuration whose [daemon] settings name the control socket.
        #[arg(long)]
        config: Option<PathBuf>,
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
        /// A candump log of the tractor's bus: each configured sensor found in it with
        /// its rate, the ones missing (exit 1), and what on the bus could serve.
        #[arg(long, value_name = "LOG")]
        against: Option<PathBuf>,
    },
}

#[derive(clap::Args)]
pub(crate) struct EnvelopeArgs {
    /// Vehicle configuration (TOML); see `rollwatch check-config --help` for where it is
    /// looked for.
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Model; default: the configuration's `model`.
    #[arg(long, value_enum)]
    pub(crate) model: Option<ModelArg>,
    /// Implement name, or `none` for the bare tractor; default: `active_implement`.
    #[arg(long)]
    pub(crate) implement: Option<String>,
    /// Model A's three-wheel case: body at the bump stop (the dangerous one) or not
    /// pivoted.
    #[arg(long, value_enum, default_value = "stop")]
    pub(crate) pivot: PivotArg,
    /// σ grid step, degrees (in (0, 10], dividing 360).
    #[arg(long, default_value_t = DEFAULT_STEP_DEG, value_parser = parse_step)]
    pub(crate) step: f64,
    /// Output on stdout.
    #[arg(long, value_enum, default_value = "table")]
    pub(crate) format: Format,
    /// Also draw the rollover chart (polar + Cartesian) to this .svg or .png file.
    #[arg(long)]
    pub(crate) plot: Option<PathBuf>,
    /// Also write the envelope as a CBOR blob to this file (`-`: to standard output,
    /// instead of the table).
    #[arg(long)]
    pub(crate) cbor: Option<PathBuf>,
    /// A stateful implement's state, e.g. `hitch=80,fill=50` (percent; a part not given
    /// is 0): the envelope of that state by a direct solve. Default: lowered and empty.
    #[arg(long, value_name = "hitch=H,fill=F", conflicts_with = "family")]
    pub(crate) state: Option<String>,
    /// For a stateful implement: min β1 over its grid of hitch positions and fills, as
    /// the daemon generates it (`--plot` draws it: what raising it full costs).
    #[arg(long, conflicts_with = "cbor")]
    pub(crate) family: bool,
}

/// `--step`: refused before anything is generated (exit 2), not after.
fn parse_step(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?}: not a number of degrees"))?;
    rollwatch_core::envelope::check_step(v)
        .map(|()| v)
        .map_err(|_| format!("{s}: the σ step must be in (0, 10] degrees and divide 360 evenly"))
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum ModelArg {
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
pub(crate) enum PivotArg {
    Stop,
    Zero,
}

#[derive(Subcommand)]
pub(crate) enum ImplementAction {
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

#[derive(Subcommand)]
pub(crate) enum EventsAction {
    /// Every event: id, when, what triggered it, how long, locked.
    List,
    /// One event's header, triggers and summary.
    Show { id: u64 },
    /// One event's records: its statuses as a timeline (csv, jsonl) or its frames as a
    /// candump log; unlocks it.
    Export {
        id: u64,
        #[arg(long, value_enum, default_value_t = ExportFormat::Jsonl)]
        format: ExportFormat,
        /// Write here (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Replays one event through the core from its first pipeline state and checks that
    /// every status comes out as recorded, to the bit (the configuration must be the one
    /// that recorded it: its hash is in the event). Exit 0 identical, 1 not.
    Replay { id: u64 },
    /// One event as a chart: β, β_eff and β1 against time, the margin and the level,
    /// its triggers marked.
    Plot {
        id: u64,
        /// The chart file (.svg or .png).
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum ExportFormat {
    Jsonl,
    Csv,
    Candump,
}

#[derive(Subcommand)]
pub(crate) enum AlarmAction {
    /// Cancel the call for help.
    Cancel,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum CalibrationMethod {
    Level,
    TwoPosition,
}

pub(crate) fn parse_window(s: &str) -> Result<(f64, f64), String> {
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
pub(crate) enum TimelineArg {
    Csv,
    Jsonl,
    Cbor,
}

impl TimelineArg {
    pub(crate) fn format(self) -> rollwatch_io::timeline::TimelineFormat {
        match self {
            TimelineArg::Csv => rollwatch_io::timeline::TimelineFormat::Csv,
            TimelineArg::Jsonl => rollwatch_io::timeline::TimelineFormat::Jsonl,
            TimelineArg::Cbor => rollwatch_io::timeline::TimelineFormat::Cbor,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum DecodeFormatArg {
    Table,
    Jsonl,
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum Format {
    Table,
    Csv,
    Json,
}

/// `rollwatch fleet`'s options.
#[derive(clap::Args)]
pub(crate) struct FleetArgs {
    /// The fleet, `rollwatch/<fleet>/…` (default: the configuration's [fleet] fleet).
    #[arg(long)]
    pub(crate) fleet: Option<String>,
    /// The router (or a peer) to connect to, e.g. tls/office.example:7447
    /// (repeatable; default: the configuration's [fleet] endpoints).
    #[arg(long)]
    pub(crate) connect: Vec<String>,
    /// The CA that signed the router's certificate (for tls/ endpoints).
    #[arg(long)]
    pub(crate) tls_root_ca: Option<PathBuf>,
    /// The office's own certificate (mutual TLS; the router's access rules know the
    /// office by its name).
    #[arg(long, requires = "tls_key")]
    pub(crate) tls_cert: Option<PathBuf>,
    /// The key of --tls-cert.
    #[arg(long, requires = "tls_cert")]
    pub(crate) tls_key: Option<PathBuf>,
    /// Configuration whose [fleet] table gives the defaults.
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// JSON lines (statuses, incidents, alarms, online/offline) instead of the screen.
    #[arg(long)]
    pub(crate) json: bool,
    /// Run this shell command for each alarm (an overturn; a tractor gone offline in
    /// DANGER), the alarm as JSON on its standard input.
    #[arg(long)]
    pub(crate) on_alarm: Option<String>,
    /// Stop after this many seconds.
    #[arg(long = "for")]
    pub(crate) for_s: Option<f64>,
}
