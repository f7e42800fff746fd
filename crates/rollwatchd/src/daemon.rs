//! rollwatchd: the adapters around [`Pipeline`] — the frame source (`source`), the
//! iceoryx2 services (`services`), the control socket and its rules (`control_socket`,
//! `switching`), the persisted implement (`state_file`), the black-box recorder, systemd
//! notification, signals. One thread; no locks; the per-frame path allocates nothing in
//! our code (the iceoryx2 loan is its one known, balanced allocation).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use crate::control_socket::{BindError, ControlSocket, Reply};
use crate::state_file::StateFile;
use crate::switching::{Decision, Peer, SwitchPolicy};
use rollwatch_core::can::frame::{Frame, FrameKind};
use rollwatch_core::pipeline::{Output, Pipeline};
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::can::candump::{IfaceName, LogFrame};
use rollwatch_io::clock::{monotonic_ns, wall_ns};
use rollwatch_io::config::DaemonSettings;
use rollwatch_ipc::control::{
    COMMAND_COUNTERS, COMMAND_LIST, ControlResponse, DaemonCounters, LatencyHistogram,
    RESULT_BAD_REQUEST, RESULT_OK,
};
use rollwatch_ipc::services::{ServiceError, Services, event_id};

pub use rollwatch_io::source::{Event, FrameSource, SourceSpec};

/// Why the daemon stopped other than cleanly; each kind has its exit status (the table in
/// docs/daemon.md).
#[derive(Debug, Clone, PartialEq)]
pub enum DaemonError {
    /// Options that cannot work together (exit 2).
    Usage(String),
    /// Another rollwatchd owns the services or the control socket, or another program
    /// made a service of rollwatchd's name (exit 73, EX_CANTCREAT).
    AlreadyRunning(String),
    /// iceoryx2 could not be set up: its files, their permissions (exit 71, EX_OSERR).
    Ipc(String),
    /// The daemon ran and stopped, but the `--record` file lost frames (exit 74,
    /// EX_IOERR): a black box that cannot write must not look complete.
    RecordingIncomplete(String),
    /// Anything else that stops it (exit 1).
    Failed(String),
}

impl rollwatch_io::exit::ExitStatus for DaemonError {
    fn exit_status(&self) -> u8 {
        use rollwatch_io::exit;
        match self {
            DaemonError::Usage(_) => exit::USAGE,
            DaemonError::AlreadyRunning(_) => exit::CANNOT_CREATE,
            DaemonError::Ipc(_) => exit::OS_ERROR,
            DaemonError::RecordingIncomplete(_) => exit::IO_ERROR,
            DaemonError::Failed(_) => exit::FAILED,
        }
    }
}

impl std::fmt::Display for DaemonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DaemonError::Usage(m)
            | DaemonError::AlreadyRunning(m)
            | DaemonError::Ipc(m)
            | DaemonError::RecordingIncomplete(m)
            | DaemonError::Failed(m) => f.write_str(m),
        }
    }
}

impl From<ServiceError> for DaemonError {
    fn from(e: ServiceError) -> Self {
        match e {
            ServiceError::AlreadyRunning(m) | ServiceError::Foreign(m) => {
                DaemonError::AlreadyRunning(m)
            }
            ServiceError::Ipc(m) => DaemonError::Ipc(m),
        }
    }
}

/// Set by SIGTERM / SIGINT.
static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// Installs our own SIGTERM/SIGINT handlers (iceoryx2's are disabled).
pub fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
    }
}

/// Asks a daemon running in this process to stop (as SIGTERM would).
pub fn request_stop() {
    STOP.store(true, Ordering::Relaxed);
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// Applies `[realtime]`: SCHED_FIFO, CPU affinity, mlockall. Each that fails is a
/// warning, or an error when `required`.
pub fn apply_realtime(rt: &rollwatch_io::config::RealtimeSettings) -> Result<(), String> {
    let mut problems = Vec::new();
    if let Some(cpu) = rt.cpu {
        // SAFETY: plain libc calls on a zeroed cpu_set_t owned here.
        let ok = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
        };
        if !ok {
            problems.push(format!(
                "CPU affinity {cpu}: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    if rt.priority > 0 {
        let param = libc::sched_param {
            sched_priority: i32::from(rt.priority),
        };
        // SAFETY: valid param for the calling thread.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            problems.push(format!(
                "SCHED_FIFO priority {}: {} (needs CAP_SYS_NICE or LimitRTPRIO)",
                rt.priority,
                std::io::Error::last_os_error()
            ));
        }
    }
    if rt.mlockall {
        // SAFETY: no pointers involved.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            problems.push(format!(
                "mlockall: {} (needs CAP_IPC_LOCK or LimitMEMLOCK=infinity)",
                std::io::Error::last_os_error()
            ));
        }
    }
    if problems.is_empty() {
        if rt.priority > 0 || rt.cpu.is_some() || rt.mlockall {
            tracing::info!(priority = rt.priority, cpu = ?rt.cpu, mlockall = rt.mlockall, "real-time settings applied");
        }
        return Ok(());
    }
    let text = problems.join("; ");
    if rt.required {
        Err(format!("[realtime] required but not permitted: {text}"))
    } else {
        tracing::warn!("[realtime] not applied: {text}");
        Ok(())
    }
}

/// The id of group `name` (`None`: no such group).
pub fn group_id(name: &str) -> Option<u32> {
    let cname = std::ffi::CString::new(name).ok()?;
    let mut buf = vec![0 as libc::c_char; 16 * 1024];
    let mut grp: libc::group = unsafe { std::mem::zeroed() };
    let mut result: *mut libc::group = std::ptr::null_mut();
    // SAFETY: getgrnam_r writes into our buffers of the lengths given.
    let rc = unsafe {
        libc::getgrnam_r(
            cname.as_ptr(),
            &mut grp,
            buf.as_mut_ptr(),
            buf.len(),
            &mut result,
        )
    };
    (rc == 0 && !result.is_null()).then_some(grp.gr_gid)
}

/// The black box (`--record`): every frame received, with its receive time, as a candump
/// log. Buffered and written off the frame path (at most every 200 ms or 4 kB); a write
/// that fails is warned about (at most once a minute) and its frames counted as lost,
/// never dropped in silence.
struct Recorder {
    file: std::fs::File,
    path: PathBuf,
    iface: IfaceName,
    buf: Vec<u8>,
    frames_in_buf: u64,
    since: Instant,
    recorded: u64,
    lost: u64,
    last_error: Option<String>,
    warned: Option<Instant>,
}

impl Recorder {
    const FLUSH_BYTES: usize = 4096;
    const FLUSH_EVERY: Duration = Duration::from_millis(200);

    fn create(path: &Path, iface: IfaceName) -> Result<Recorder, DaemonError> {
        let file = std::fs::File::create(path).map_err(|e| {
            DaemonError::Failed(format!("--record {}: cannot create: {e}", path.display()))
        })?;
        Ok(Recorder {
            file,
            path: path.to_path_buf(),
            iface,
            buf: Vec::with_capacity(2 * Self::FLUSH_BYTES),
            frames_in_buf: 0,
            since: Instant::now(),
            recorded: 0,
            lost: 0,
            last_error: None,
            warned: None,
        })
    }

    fn record(&mut self, frame: &Frame) {
        let _ = rollwatch_io::can::candump::write_frame(
            &mut self.buf,
            &LogFrame {
                iface: self.iface.clone(),
                frame: *frame,
            },
        );
        self.frames_in_buf += 1;
    }

    /// Writes what is buffered if it is due (or `force`).
    fn flush(&mut self, force: bool) {
        if self.buf.is_empty()
            || !(force
                || self.buf.len() >= Self::FLUSH_BYTES
                || self.since.elapsed() >= Self::FLUSH_EVERY)
        {
            return;
        }
        match self.file.write_all(&self.buf) {
            Ok(()) => self.recorded += self.frames_in_buf,
            Err(e) => {
                self.lost += self.frames_in_buf;
                self.last_error = Some(e.to_string());
                if self
                    .warned
                    .is_none_or(|w| w.elapsed() >= Duration::from_secs(60))
                {
                    tracing::warn!(
                        file = %self.path.display(),
                        error = %e,
                        lost_frames = self.lost,
                        "the recording cannot be written: frames are lost"
                    );
                    self.warned = Some(Instant::now());
                }
            }
        }
        self.buf.clear();
        self.frames_in_buf = 0;
        self.since = Instant::now();
    }

    /// Flushes, syncs, and says what was lost.
    fn finish(mut self) -> Result<(), DaemonError> {
        self.flush(true);
        if let Err(e) = self.file.sync_data() {
            // A device such as /dev/full cannot be synced; that is not a lost frame.
            if e.raw_os_error() != Some(libc::EINVAL) {
                self.last_error.get_or_insert(e.to_string());
            }
        }
        if self.lost == 0 {
            return Ok(());
        }
        Err(DaemonError::RecordingIncomplete(format!(
            "--record {}: {} of {} frames could not be written ({})",
            self.path.display(),
            self.lost,
            self.lost + self.recorded,
            self.last_error.as_deref().unwrap_or("write error")
        )))
    }
}

/// How often the frame loop looks after the watchdog, late joiners and control requests
/// while frames flow (an idle loop does it on every wake-up, at least every heartbeat).
const CHORES_EVERY: Duration = Duration::from_millis(10);
/// How often the control socket and the read-only control requests are looked at.
const CONTROL_EVERY: Duration = Duration::from_millis(50);
/// Read-only control requests (iceoryx2) answered per pass; more wait for the next.
const CONTROL_REQUESTS_PER_PASS: usize = 8;
/// At most one implement switch per this interval.
const MIN_SWITCH_INTERVAL_NS: i64 = 1_000_000_000;
/// Refused or denied switch requests are logged at most once per this interval (the rest
/// are counted, and the count logged with the next one).
const CONTROL_LOG_EVERY: Duration = Duration::from_secs(1);

/// Options of one daemon run.
pub struct RunOptions {
    pub source: SourceSpec,
    /// Write every frame received (with its receive time) to this candump log: the
    /// black-box recording an offline replay reproduces exactly.
    pub record: Option<PathBuf>,
    /// Exit when a log source ends (tests, replays); a CAN source never ends.
    pub exit_at_end: bool,
}

/// Switches, and what became of the requests, for `rollwatch status`.
#[derive(Debug, Clone, Copy, Default)]
struct SwitchCounters {
    switches: u64,
    denied: u64,
    refused: u64,
    last: Option<(u32, i32, i64)>,
}

/// The state the control socket's requests act on.
struct Switcher<'a> {
    cfg: &'a VehicleConfig,
    policy: SwitchPolicy,
    state: Option<StateFile>,
    /// Where the choice is stored: a thread of its own, so the frame loop never waits
    /// for a disk (two fsyncs took 24–100 ms, once ~400 ms, on a busy test machine, and
    /// held every status that long).
    store: Option<StoreThread>,
    /// The switch whose choice is being stored: applied, and answered, once it is.
    in_flight: Option<InFlight>,
    counters: SwitchCounters,
    last_log: Option<Instant>,
    unlogged: u64,
}

/// The state-file writer: a choice in, whether it is stored out.
struct StoreThread {
    jobs: std::sync::mpsc::Sender<(String, Peer, i64)>,
    done: std::sync::mpsc::Receiver<std::io::Result<()>>,
}

impl StoreThread {
    fn spawn(state: StateFile) -> StoreThread {
        let (jobs, rx) = std::sync::mpsc::channel::<(String, Peer, i64)>();
        let (tx, done) = std::sync::mpsc::channel();
        std::thread::Builder::new()
            .name("rollwatchd-store".into())
            .spawn(move || {
                for (name, peer, unix_s) in rx {
                    if tx.send(state.store(&name, &peer, unix_s)).is_err() {
                        break;
                    }
                }
            })
            .expect("the state-file thread starts");
        StoreThread { jobs, done }
    }
}

/// A switch decided and being stored.
struct InFlight {
    to: usize,
    name: String,
    peer: Peer,
}

impl Switcher<'_> {
    /// Logs a refused or denied request, rate-limited.
    fn log_refusal(&mut self, peer: &Peer, what: &str, why: &str) {
        if self
            .last_log
            .is_some_and(|t| t.elapsed() < CONTROL_LOG_EVERY)
        {
            self.unlogged += 1;
            return;
        }
        tracing::warn!(
            uid = peer.uid,
            pid = peer.pid,
            more = self.unlogged,
            "implement switch {what}: {why}"
        );
        self.last_log = Some(Instant::now());
        self.unlogged = 0;
    }

    /// Answers one control-socket line: at once, or (a switch to be stored) once the
    /// choice is stored, from [`Switcher::poll_store`].
    fn answer(
        &mut self,
        peer: &Peer,
        line: &str,
        pipeline: &mut Pipeline,
        services: &Services,
        speed_mps: f64,
    ) -> Reply {
        let Some(name) = line.strip_prefix("set ").map(str::trim) else {
            self.counters.refused += 1;
            return Reply::Now("error unknown request (expected: set NAME)".into());
        };
        if self.in_flight.is_some() {
            self.counters.refused += 1;
            let why = "another switch is being stored";
            self.log_refusal(peer, "refused", why);
            return Reply::Now(format!("refused {why}"));
        }
        self.decide(peer, name, pipeline, services, speed_mps)
            .map_or(Reply::Later, Reply::Now)
    }

    /// The rules' answer; `None`: the switch is being stored.
    fn decide(
        &mut self,
        peer: &Peer,
        name: &str,
        pipeline: &mut Pipeline,
        services: &Services,
        speed_mps: f64,
    ) -> Option<String> {
        let wanted = rollwatch_io::replay::implement_index(self.cfg, Some(name)).ok();
        let active = pipeline.active_implement();
        let now = monotonic_ns();
        Some(
            match self.policy.decide(peer, wanted, active, speed_mps, now) {
                Decision::Switch(to) => {
                    if let Some(store) = &self.store {
                        let job = (name.to_string(), peer.clone(), wall_ns() / 1_000_000_000);
                        if store.jobs.send(job).is_ok() {
                            self.in_flight = Some(InFlight {
                                to,
                                name: name.to_string(),
                                peer: peer.clone(),
                            });
                            return None;
                        }
                        self.counters.refused += 1;
                        return Some("refused the state-file writer has stopped".into());
                    }
                    self.apply(to, name, peer, pipeline, services, speed_mps)
                }
                Decision::Denied(why) => {
                    self.counters.denied += 1;
                    self.log_refusal(peer, "denied", &why);
                    format!("denied {why}")
                }
                Decision::Refused(why) => {
                    self.counters.refused += 1;
                    self.log_refusal(peer, "refused", &why);
                    format!("refused {why}")
                }
                Decision::Unknown => {
                    self.counters.refused += 1;
                    let known: Vec<&str> = std::iter::once("none")
                        .chain(self.cfg.implements.iter().map(|i| i.name.as_str()))
                        .collect();
                    format!("unknown (known: {})", known.join(", "))
                }
            },
        )
    }

    /// Switches to `to` (its choice stored, or nothing to store): the pipeline, the
    /// counters, the log, the envelope republished and the displays told.
    fn apply(
        &mut self,
        to: usize,
        name: &str,
        peer: &Peer,
        pipeline: &mut Pipeline,
        services: &Services,
        speed_mps: f64,
    ) -> String {
        let from = implement_name(self.cfg, pipeline.active_implement());
        pipeline.set_implement(to);
        self.policy.switched(monotonic_ns());
        self.counters.switches += 1;
        self.counters.last = Some((peer.uid, peer.pid, wall_ns() / 1_000_000_000));
        tracing::warn!(
            uid = peer.uid,
            pid = peer.pid,
            from,
            to = name,
            speed_mps,
            persisted = self.state.is_some(),
            "active implement switched"
        );
        if let Err(e) = services.send_envelope(&pipeline.active_envelope().to_cbor()) {
            tracing::warn!(error = %e, "envelope not republished");
        }
        let _ = services
            .notifier
            .notify_with_custom_event_id(EventId::new(event_id::IMPLEMENT_SWITCHED));
        format!("ok {name}")
    }

    /// The switch being stored, when the writer has done: applied and answered "ok", or
    /// refused with the reason it could not be stored. Never waits.
    fn poll_store(
        &mut self,
        sock: &mut ControlSocket,
        pipeline: &mut Pipeline,
        services: &Services,
        speed_mps: f64,
    ) {
        let (Some(store), Some(_)) = (&self.store, &self.in_flight) else {
            return;
        };
        let stored = match store.done.try_recv() {
            Ok(r) => r.map_err(|e| e.to_string()),
            Err(std::sync::mpsc::TryRecvError::Empty) => return,
            Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                Err("the state-file writer has stopped".into())
            }
        };
        let Some(f) = self.in_flight.take() else {
            return;
        };
        let reply = match stored {
            Ok(()) => self.apply(f.to, &f.name, &f.peer, pipeline, services, speed_mps),
            Err(e) => {
                self.counters.refused += 1;
                let path = self.state.as_ref().map(|s| s.path().display().to_string());
                let why = format!(
                    "cannot store the choice in {}: {e}",
                    path.unwrap_or_default()
                );
                self.log_refusal(&f.peer, "refused", &why);
                format!("refused {why}")
            }
        };
        sock.reply_later(&reply);
    }
}

fn implement_name(cfg: &VehicleConfig, index: usize) -> &str {
    match index {
        0 => "none",
        i => cfg.implements.get(i - 1).map_or("?", |m| m.name.as_str()),
    }
}

/// The active implement at start: the stored choice when it names a configured
/// implement, else the configuration's `active_implement`.
fn starting_implement(cfg: &VehicleConfig, state: Option<&StateFile>) -> usize {
    let configured =
        rollwatch_io::replay::implement_index(cfg, cfg.active_implement.as_deref()).unwrap_or(0);
    let Some(state) = state else {
        return configured;
    };
    match state.load() {
        Ok(None) => configured,
        Ok(Some(c)) => {
            match rollwatch_io::replay::implement_index(cfg, Some(&c.active_implement)) {
                Ok(i) => {
                    tracing::info!(
                        implement = c.active_implement,
                        file = %state.path().display(),
                        switched_by_uid = c.switched_by_uid,
                        switched_at_unix_s = c.switched_at_unix_s,
                        "active implement restored"
                    );
                    i
                }
                Err(e) => {
                    tracing::warn!(
                        file = %state.path().display(),
                        "stored implement not used: {e}; using the configuration's"
                    );
                    configured
                }
            }
        }
        Err(e) => {
            tracing::warn!("stored implement not used: {e}; using the configuration's");
            configured
        }
    }
}

/// Runs the daemon until SIGTERM/SIGINT (or the end of a log source).
pub fn run(
    cfg: &VehicleConfig,
    settings: &DaemonSettings,
    opts: RunOptions,
) -> Result<(), DaemonError> {
    let started = Instant::now();
    opts.source.check().map_err(DaemonError::Usage)?;
    apply_realtime(&settings.realtime).map_err(DaemonError::Failed)?;
    if let Some(c) = &settings.cache_dir {
        tracing::warn!(
            cache_dir = %c.display(),
            "[daemon] cache_dir is ignored: envelopes are generated at every start, never read \
             from disk"
        );
    }
    // systemd's StateDirectory= sets STATE_DIRECTORY.
    let state = settings
        .state_dir
        .clone()
        .or_else(|| std::env::var_os("STATE_DIRECTORY").map(PathBuf::from))
        .and_then(|d| match std::fs::create_dir_all(&d) {
            Ok(()) => Some(StateFile::in_dir(&d)),
            Err(e) => {
                tracing::warn!(dir = %d.display(), error = %e, "no state directory");
                None
            }
        });
    let envelopes = rollwatch_core::envelope::for_configuration(cfg, cfg.model)
        .map_err(|e| DaemonError::Failed(e.to_string()))?;
    let active = starting_implement(cfg, state.as_ref());
    let policy = SwitchPolicy::new(
        &settings.admin_group,
        group_id(&settings.admin_group),
        MIN_SWITCH_INTERVAL_NS,
        &envelopes,
    );
    let mut pipeline = Pipeline::new(cfg, cfg.model, envelopes, active);
    if stop_requested() {
        // SIGTERM while the envelopes were generated: nothing is shared yet, nothing to
        // clean up; READY was never sent.
        tracing::info!("stop requested during start-up");
        return Ok(());
    }
    let envelope_blob = pipeline.active_envelope().to_cbor();

    let ice = rollwatch_ipc::services::iceoryx2_config(settings).map_err(DaemonError::Failed)?;
    rollwatch_ipc::services::warn_if_shared(&ice);
    clean_stale(&ice);
    let node = rollwatch_ipc::services::node(&ice)?;
    let services = Services::open(&node, settings, envelope_blob.len())?;
    services
        .send_envelope(&envelope_blob)
        .map_err(DaemonError::Ipc)?;
    let mut control_socket = match &settings.control_socket {
        None => None,
        Some(p) => match ControlSocket::bind(p) {
            Ok(s) => Some(s),
            Err(BindError::InUse(m)) => return Err(DaemonError::AlreadyRunning(m)),
            Err(BindError::Other(m)) => {
                tracing::warn!(
                    "implement switching unavailable: control socket {m} ([daemon] control_socket)"
                );
                None
            }
        },
    };
    let mut switcher = Switcher {
        cfg,
        policy,
        store: state.clone().map(StoreThread::spawn),
        in_flight: None,
        state,
        counters: SwitchCounters::default(),
        last_log: None,
        unlogged: 0,
    };
    if switcher.state.is_none() && control_socket.is_some() {
        tracing::warn!(
            "the implement choice is not persisted: no state directory ([daemon] state_dir or \
             systemd's StateDirectory=)"
        );
    }
    let mut names =
        [[0u8; rollwatch_ipc::control::NAME_LEN]; rollwatch_ipc::control::MAX_IMPLEMENTS + 1];
    let implement_count =
        (cfg.implements.len() + 1).min(rollwatch_ipc::control::MAX_IMPLEMENTS + 1);
    for (i, n) in names.iter_mut().enumerate().take(implement_count) {
        *n = rollwatch_ipc::control::name_field(implement_name(cfg, i));
    }
    let mut latency = LatencyHistogram::default();
    let mut bus_downs = 0u64;
    let mut published = 0u64;
    // Frames stamped on reception (a socket, or a log stamped at hand-over) make the
    // receive → published figures `rollwatch status` reports.
    let live = matches!(
        opts.source,
        SourceSpec::Can(_)
            | SourceSpec::Log {
                stamp_now: true,
                ..
            }
    );

    let heartbeat = Duration::from_millis(settings.heartbeat_ms);
    let filters = pipeline.can_filters().to_vec();
    let mut source = rollwatch_io::source::open(&opts.source, filters, heartbeat)
        .map_err(DaemonError::Failed)?;
    if !source.is_up() {
        tracing::warn!("CAN interface not available: publishing FAULT (bus down) and retrying");
        pipeline.set_bus_down(true);
    }
    let iface_name: IfaceName = match &opts.source {
        SourceSpec::Can(i) => i.as_str().try_into().unwrap_or_default(),
        SourceSpec::Log { .. } => "log".try_into().unwrap_or_default(),
    };
    let mut recorder = match &opts.record {
        Some(p) => Some(Recorder::create(p, iface_name)?),
        None => None,
    };

    let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
    tracing::info!(
        startup_ms = started.elapsed().as_millis() as u64,
        envelopes = pipeline.envelope_count(),
        implement = implement_name(cfg, pipeline.active_implement()),
        source = %opts.source,
        control_socket = %control_socket
            .as_ref()
            .map_or("none".to_string(), |s| s.path().display().to_string()),
        "rollwatchd ready"
    );
    // Pinged from this loop only: a stuck loop stops the pings and systemd restarts us.
    let watchdog_every = sd_notify::watchdog_enabled().map(|d| d / 2);
    let mut last_ping = Instant::now();
    // The pipeline schedules the heartbeats (in the source's time base); this starts it.
    let _ = pipeline.handle_timeout(source.now());
    let mut last_level = None;
    let mut last_connections = Instant::now();
    let mut last_chores = Instant::now();
    let mut last_control = Instant::now();
    let mut control_backlog = false;
    let mut speed_mps = f64::NAN;

    let publish = |out: &Output| -> Result<(), DaemonError> {
        let mut st = out.status;
        st.publish_t_ns = wall_ns();
        st.publish_mono_ns = monotonic_ns();
        services
            .status
            .send_copy(rollwatch_ipc::services::StatusSample(st))
            .map_err(|e| DaemonError::Ipc(format!("status send: {e:?}")))?;
        // Every sample wakes blocked displays; the event id says whether the level
        // changed.
        let id = if out.level_changed {
            event_id::LEVEL_CHANGED
        } else {
            event_id::SAMPLE
        };
        let _ = services
            .notifier
            .notify_with_custom_event_id(EventId::new(id));
        Ok(())
    };

    while !stop_requested() {
        // Until the next heartbeat is due, at most a heartbeat.
        let wait = pipeline.poll_timeout().map_or(heartbeat, |due| {
            due.saturating_duration_since(source.now()).min(heartbeat)
        });
        let out = match source.next(wait) {
            Event::Frame(f) => {
                if let Some(r) = recorder.as_mut() {
                    r.record(&f);
                }
                if f.kind != FrameKind::Error && pipeline.bus_down() && source.is_up() {
                    // Traffic again after a bus-off (the controller recovered without the
                    // link going down): the bus is back.
                    tracing::info!("CAN traffic again: bus up");
                    pipeline.set_bus_down(false);
                }
                pipeline.handle_frame(&f)
            }
            Event::Idle(_) => None,
            Event::Down(reason) => {
                tracing::warn!(%reason, "CAN down");
                bus_downs += 1;
                pipeline.set_bus_down(true);
                Some(pipeline.handle_tick(source.now()))
            }
            Event::Up => {
                tracing::info!("CAN up");
                pipeline.set_bus_down(false);
                None
            }
            Event::Restart => {
                tracing::info!("the log starts again: the estimator and the monitor restart");
                pipeline.restart();
                None
            }
            Event::End => {
                if opts.exit_at_end {
                    break;
                }
                std::thread::sleep(heartbeat);
                Some(pipeline.handle_tick(source.now()))
            }
        };
        // The heartbeat, when the pipeline's schedule says, after every event: silence or
        // frames that make no status (error frames, other traffic) alike.
        let out = out.or_else(|| pipeline.handle_timeout(source.now()));
        if let Some(o) = &out {
            publish(o)?;
            pipeline.after_publish();
            published += 1;
            speed_mps = o.status.speed_mps;
            if live && o.status.flags & rollwatch_core::status::daemon_flags::HEARTBEAT == 0 {
                latency.record(wall_ns() - o.status.frame_t_ns);
            }
            if last_level != Some(o.status.level) {
                last_level = Some(o.status.level);
                let level = o.status.level().name();
                tracing::info!(level, "level");
                let _ =
                    sd_notify::notify(&[sd_notify::NotifyState::Status(&format!("level {level}"))]);
            }
        }
        // The loop's chores (watchdog, late joiners, control, the recording) at most every
        // CHORES_EVERY, not after every frame: between a status's notification and the
        // next blocking read the loop does only what cannot wait (and, one status in
        // thirty, the safe-heading ring it kept off the frame → status path).
        if last_chores.elapsed() < CHORES_EVERY {
            continue;
        }
        last_chores = Instant::now();
        if watchdog_every.is_some_and(|every| last_ping.elapsed() >= every) {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
            last_ping = Instant::now();
        }
        // Late joiners get their history sample (status, envelope) on the next send or
        // here: twice a second, off the per-frame path.
        if last_connections.elapsed() >= Duration::from_millis(500) {
            let _ = services.status.update_connections();
            let _ = services.envelope.update_connections();
            last_connections = Instant::now();
        }
        if let Some(r) = recorder.as_mut() {
            r.flush(false);
        }
        // The control socket and the read-only requests: a person waits for them, not
        // the frames; every CONTROL_EVERY is soon enough and costs the loop little —
        // every chores pass while a backlog of connections lasts.
        // A switch whose choice the writer has stored since: applied and answered now.
        if let Some(sock) = control_socket.as_mut() {
            switcher.poll_store(sock, &mut pipeline, &services, speed_mps);
        }
        if !control_backlog && last_control.elapsed() < CONTROL_EVERY {
            continue;
        }
        last_control = Instant::now();
        if let Some(sock) = control_socket.as_mut() {
            control_backlog = sock.poll(Instant::now(), |peer, line| {
                switcher.answer(peer, line, &mut pipeline, &services, speed_mps)
            });
        }
        // Read-only control requests: cheap to poll, rare to arrive; a bounded number per
        // pass, so a flood cannot hold the loop.
        for _ in 0..CONTROL_REQUESTS_PER_PASS {
            let Ok(Some(req)) = services.control.receive() else {
                break;
            };
            let mut resp = ControlResponse {
                result: RESULT_OK,
                active: pipeline.active_implement() as u32,
                implement_count: implement_count as u32,
                _pad: 0,
                implements: names,
                counters: DaemonCounters::default(),
            };
            if !matches!(req.command, COMMAND_LIST | COMMAND_COUNTERS) {
                resp.result = RESULT_BAD_REQUEST;
            }
            let c = &mut resp.counters;
            let ic = pipeline.counters();
            c.frames = ic.frames;
            c.used = ic.used;
            c.wrong_source = ic.wrong_source;
            c.unused_known = ic.unused_known;
            c.unrelated = ic.unrelated;
            c.remote = ic.remote;
            c.error_frames = ic.error_frames;
            c.degraded_fields = ic.degraded_fields;
            c.bad_log_lines = source.bad_lines();
            c.bus_downs = bus_downs;
            c.published = published;
            let sc = switcher.counters;
            c.switches = sc.switches;
            c.switches_denied = sc.denied;
            c.switches_refused = sc.refused;
            c.control_dropped = control_socket.as_ref().map_or(0, |s| s.counters.dropped);
            if let Some((uid, pid, t)) = sc.last {
                c.last_switch_uid = uid;
                c.last_switch_pid = pid;
                c.last_switch_unix_s = t;
            }
            c.record_lost_frames = recorder.as_ref().map_or(0, |r| r.lost);
            latency.fill(c);
            c.sensor_count = 0;
            for (i, (p, n)) in pipeline.sensors().take(16).enumerate() {
                c.sensor_frames[i] = n.frames;
                c.sensor_pgn[i] = p.layout.pgn();
                c.sensor_sa[i] = p.source_address;
                c.sensor_count = i as u32 + 1;
            }
            if let Err(e) = req.send_copy(resp) {
                tracing::warn!(error = ?e, "control response not sent");
            }
        }
    }
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    tracing::info!(
        frames = pipeline.counters().frames,
        used = pipeline.counters().used,
        wrong_source = pipeline.counters().wrong_source,
        switches = switcher.counters.switches,
        "rollwatchd stopping"
    );
    // Ports, services, the node and the control socket drop here, removing their files.
    drop(control_socket);
    match recorder {
        Some(r) => r.finish(),
        None => Ok(()),
    }
}

/// Removes the iceoryx2 resources dead earlier instances left, so their services can be
/// created or taken over.
fn clean_stale(ice: &Config) {
    rollwatch_ipc::services::clean_stale_nodes(ice);
}
