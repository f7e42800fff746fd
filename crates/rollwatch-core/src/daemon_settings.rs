//! The `[daemon]` table of a configuration as plain data: what rollwatchd and the clients
//! need to find each other and how the daemon runs. Apart from `config` (which parses and
//! checks it) so that `vehicle`, which carries it, does not depend on the parser.

use alloc::string::String;
use alloc::vec::Vec;

/// A file system path: std's where there is one; a string on a `no_std` target, where
/// the daemon's files do not exist.
#[cfg(any(test, feature = "std"))]
pub type PathBuf = std::path::PathBuf;
#[cfg(not(any(test, feature = "std")))]
pub type PathBuf = String;

/// The daemon's control socket unless `[daemon] control_socket` says otherwise (systemd's
/// RuntimeDirectory=rollwatch makes /run/rollwatch).
pub const DEFAULT_CONTROL_SOCKET: &str = "/run/rollwatch/control.sock";
/// The group whose members may switch the implement.
pub const DEFAULT_ADMIN_GROUP: &str = "rollwatch-admin";

/// Daemon settings (`[daemon]` in the configuration), with defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct DaemonSettings {
    pub interface: String,
    pub heartbeat_ms: u64,
    pub status_service: String,
    pub envelope_service: String,
    pub control_service: String,
    /// iceoryx2 file prefix and root path, to isolate instances (tests, displays).
    pub iceoryx2_prefix: Option<String>,
    pub iceoryx2_root_path: Option<String>,
    /// Accepted for old configurations and ignored: envelopes are generated at every
    /// start, never read from disk (a cached limit could have been planted).
    pub cache_dir: Option<PathBuf>,
    /// The control socket that takes implement switches (`None`: switching disabled).
    pub control_socket: Option<PathBuf>,
    /// Members of this group (and root) may switch the implement.
    pub admin_group: String,
    /// Where the active implement is persisted (default: systemd's $STATE_DIRECTORY;
    /// neither: not persisted).
    pub state_dir: Option<PathBuf>,
    pub realtime: RealtimeSettings,
    /// tracing filter (e.g. "info", "rollwatch=debug"); RUST_LOG and --log-level win.
    pub log_level: Option<String>,
    /// Take CAN frames that another socket of this host sent (a test rig injecting on a
    /// vcan). Default false: on a tractor every sensor is a node on the wire, and any
    /// local user's raw socket could otherwise write the bus the daemon reads.
    pub accept_local_frames: bool,
    pub alarm: AlarmSettings,
    pub recorder: EventRecorderSettings,
    /// `[fleet]`: read by rollwatch-fleet, never by the daemon.
    pub fleet: FleetSettings,
}

/// `[recorder]`: the event recorder (docs/recorder.md).
#[derive(Debug, Clone, PartialEq)]
pub struct EventRecorderSettings {
    pub enabled: bool,
    /// Where event files go (default: `events` in the state directory).
    pub dir: Option<PathBuf>,
    pub pre_s: f64,
    pub post_s: f64,
    pub max_bytes: u64,
    pub max_events: usize,
}

impl Default for EventRecorderSettings {
    fn default() -> Self {
        EventRecorderSettings {
            enabled: true,
            dir: None,
            pre_s: 60.0,
            post_s: 30.0,
            max_bytes: 200_000_000,
            max_events: 1000,
        }
    }
}

/// How a fleet bridge joins Zenoh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FleetMode {
    /// Through a router (the office's, over LTE or the farm's network).
    Client,
    /// Peer to peer with the others it is given (a farm's Wi-Fi).
    Peer,
}

/// `[fleet]`: the tractor on the farm's Zenoh network (docs/fleet.md).
#[derive(Debug, Clone, PartialEq)]
pub struct FleetSettings {
    /// Whether the table is present: rollwatch-fleet refuses to run without it.
    pub configured: bool,
    /// The first part of every key, `rollwatch/<fleet>/<tractor>/…`.
    pub fleet: String,
    pub tractor: String,
    pub mode: FleetMode,
    /// Zenoh endpoints to connect to, e.g. `tls/office.example:7447`.
    pub endpoints: Vec<String>,
    /// Statuses a second (and at once on every change of level).
    pub status_hz: f64,
    /// TLS: the CA that signed the router's certificate, and this tractor's own.
    pub tls_root_ca: Option<PathBuf>,
    pub tls_cert: Option<PathBuf>,
    pub tls_key: Option<PathBuf>,
}

impl Default for FleetSettings {
    fn default() -> Self {
        FleetSettings {
            configured: false,
            fleet: String::new(),
            tractor: String::new(),
            mode: FleetMode::Client,
            endpoints: Vec::new(),
            status_hz: 2.0,
            tls_root_ca: None,
            tls_cert: None,
            tls_key: None,
        }
    }
}

/// `[alarm]`: what happens when an overturn is detected.
#[derive(Debug, Clone, PartialEq)]
pub struct AlarmSettings {
    /// The operator has this long to cancel before the alarm is raised.
    pub countdown_s: u32,
    /// Run when the alarm is raised, the event as JSON on its standard input (program
    /// and arguments, no shell); empty: none.
    pub command: Vec<String>,
}

impl Default for AlarmSettings {
    fn default() -> Self {
        AlarmSettings {
            countdown_s: 30,
            command: Vec::new(),
        }
    }
}

/// `[realtime]`: scheduling for the frame loop, applied at start.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RealtimeSettings {
    /// SCHED_FIFO priority 1..=99; 0 leaves the normal scheduler.
    pub priority: u8,
    /// Pin the daemon to this CPU.
    pub cpu: Option<usize>,
    /// Lock all memory (no page faults on the frame path).
    pub mlockall: bool,
    /// Refuse to start when a setting cannot be applied (else: a warning).
    pub required: bool,
}

impl Default for DaemonSettings {
    fn default() -> Self {
        DaemonSettings {
            interface: "can0".into(),
            heartbeat_ms: 100,
            status_service: "rollwatch/status".into(),
            envelope_service: "rollwatch/envelope".into(),
            control_service: "rollwatch/control".into(),
            iceoryx2_prefix: None,
            accept_local_frames: false,
            iceoryx2_root_path: None,
            cache_dir: None,
            control_socket: Some(PathBuf::from(DEFAULT_CONTROL_SOCKET)),
            admin_group: DEFAULT_ADMIN_GROUP.into(),
            state_dir: None,
            realtime: RealtimeSettings::default(),
            log_level: None,
            alarm: AlarmSettings::default(),
            recorder: EventRecorderSettings::default(),
            fleet: FleetSettings::default(),
        }
    }
}
