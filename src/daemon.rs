//! rollwatchd: the adapters around [`Pipeline`] — the frame source (SocketCAN or a paced
//! candump log), iceoryx2 publishing, the envelope cache, systemd notification, signals.
//! One thread; no locks; the per-frame path allocates nothing in our code (the iceoryx2
//! loan is its one known, balanced allocation).

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime};

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use crate::can::candump::{LogFrame, LogReader, Record};
use crate::can::frame::{Frame, FrameKind};
use crate::can::socket::{CanSource, SocketConfig, SocketEvent, system_time_ns};
use crate::config::DaemonSettings;
use crate::control::{
    COMMAND_COUNTERS, COMMAND_LIST, COMMAND_SET_IMPLEMENT, ControlRequest, ControlResponse,
    DaemonCounters, LatencyHistogram, RESULT_BAD_REQUEST, RESULT_OK, RESULT_UNKNOWN_IMPLEMENT,
};
use crate::envelope::{Envelope, EnvelopeRequest};
use crate::model::rigid::PivotCase;
use crate::pipeline::Output;
use crate::status::StabilityStatus;
use crate::vehicle::{ModelKind, VehicleConfig};

/// Where frames come from.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceSpec {
    Can(String),
    /// A candump log replayed with its recorded timing divided by `speed` (0: as fast
    /// as possible); `looping` starts it again at the end, shifting its timestamps so
    /// time keeps moving forward. `stamp_now` gives every frame the wall-clock time at
    /// which it is handed to the frame path instead of its recorded one, as a CAN socket
    /// stamps what it receives: a live rehearsal (statuses carry the present time and
    /// the daemon's latency figures count), where a plain replay reproduces the log's
    /// own timing exactly.
    Log {
        path: PathBuf,
        speed: f64,
        looping: bool,
        stamp_now: bool,
    },
}

impl SourceSpec {
    /// Refuses what cannot work: `--stamp-now` on a file at speed 0 would hand every frame
    /// over at once, all stamped with nearly the same instant.
    pub fn check(&self) -> Result<(), String> {
        match self {
            SourceSpec::Log {
                path,
                speed,
                stamp_now: true,
                ..
            } if *speed == 0.0 && path.as_os_str() != "-" => Err(format!(
                "--stamp-now with --speed 0: {} would be handed over all at once; stamp a \
                 paced replay (--speed > 0) or standard input",
                path.display()
            )),
            _ => Ok(()),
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
pub fn apply_realtime(rt: &crate::config::RealtimeSettings) -> Result<(), String> {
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

/// The iceoryx2 configuration for these settings.
pub fn iceoryx2_config(s: &DaemonSettings) -> Result<Config, String> {
    // Defaults, not a config file found by search: every participant must agree.
    let mut c = Config::default();
    if let Some(p) = &s.iceoryx2_prefix {
        c.global.prefix =
            FileName::new(p.as_bytes()).map_err(|e| format!("iceoryx2 prefix {p:?}: {e:?}"))?;
    }
    if let Some(r) = &s.iceoryx2_root_path {
        c.global.set_root_path(
            &iceoryx2::prelude::Path::new(r.as_bytes())
                .map_err(|e| format!("iceoryx2 root path {r:?}: {e:?}"))?,
        );
    }
    Ok(c)
}

/// Removes what dead earlier instances left behind.
pub fn clean_stale_nodes(cfg: &Config) {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(cfg, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    if cleaned > 0 {
        tracing::info!(cleaned, "removed the iceoryx2 resources of dead nodes");
    }
}

/// One envelope per implement configuration: the bare tractor first, then each
/// `[[implement]]`. Loaded from the cache when it holds a valid blob of the same inputs;
/// generated (and cached) otherwise. A corrupt cache file is rebuilt, never trusted.
pub fn envelopes(
    cfg: &VehicleConfig,
    model: ModelKind,
    cache_dir: Option<&Path>,
) -> Result<Vec<Envelope>, String> {
    let mut out = Vec::new();
    let names = std::iter::once(None).chain(cfg.implements.iter().map(|i| Some(i.name.clone())));
    for implement in names {
        let req = EnvelopeRequest {
            model,
            pivot: PivotCase::Stop,
            implement,
            ..EnvelopeRequest::default()
        };
        let hash = Envelope::expected_input_hash(cfg, &req).map_err(|e| e.to_string())?;
        let file = cache_dir.map(|d| d.join(format!("envelope-{}.cbor", hex::encode(&hash))));
        if let Some(f) = &file {
            if let Ok(bytes) = std::fs::read(f) {
                match Envelope::from_cbor(&bytes) {
                    Ok(e) if e.meta.input_hash == hash => {
                        tracing::debug!(file = %f.display(), "envelope from cache");
                        out.push(e);
                        continue;
                    }
                    Ok(_) => {
                        tracing::warn!(file = %f.display(), "cached envelope is for other inputs: rebuilding")
                    }
                    Err(e) => {
                        tracing::warn!(file = %f.display(), error = %e, "cached envelope refused: rebuilding")
                    }
                }
            }
        }
        let env = Envelope::generate(cfg, &req).map_err(|e| e.to_string())?;
        if let Some(f) = &file {
            let tmp = f.with_extension("cbor.tmp");
            let written = std::fs::create_dir_all(f.parent().unwrap_or(Path::new(".")))
                .and_then(|_| std::fs::write(&tmp, env.to_cbor()))
                .and_then(|_| std::fs::rename(&tmp, f));
            if let Err(e) = written {
                let _ = std::fs::remove_file(&tmp);
                tracing::warn!(file = %f.display(), error = %e, "could not cache the envelope (continuing without)");
            }
        }
        out.push(env);
    }
    Ok(out)
}

/// A frame source event.
enum Event {
    Frame(Frame),
    /// Nothing new; "now" in the source's time base.
    Idle(i64),
    Down(String),
    Up,
    End,
}

/// A candump log played with its recorded timing.
/// Standard input as a line source that does not block the frame loop: at a line
/// boundary with nothing buffered it waits at most `STDIN_POLL_MS` for data and then
/// reports `TimedOut`, so heartbeats, control requests and the watchdog go on while a
/// piped live source (`candump -L can0 | rollwatchd --source log:-`) is silent. Within
/// a line it waits as long as it takes (writers write whole lines), so no line is split.
struct PollingStdin {
    buf: Box<[u8]>,
    start: usize,
    end: usize,
    at_line_start: bool,
}

const STDIN_POLL_MS: i32 = 20;

impl PollingStdin {
    fn new() -> PollingStdin {
        PollingStdin {
            buf: vec![0u8; 64 * 1024].into_boxed_slice(),
            start: 0,
            end: 0,
            at_line_start: true,
        }
    }
}

impl std::io::Read for PollingStdin {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        let n = {
            let avail = std::io::BufRead::fill_buf(self)?;
            let n = avail.len().min(out.len());
            out[..n].copy_from_slice(&avail[..n]);
            n
        };
        std::io::BufRead::consume(self, n);
        Ok(n)
    }
}

impl BufRead for PollingStdin {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        if self.start == self.end {
            if self.at_line_start {
                let mut pfd = libc::pollfd {
                    fd: libc::STDIN_FILENO,
                    events: libc::POLLIN,
                    revents: 0,
                };
                // SAFETY: one valid pollfd, for the duration of the call.
                let r = unsafe { libc::poll(&mut pfd, 1, STDIN_POLL_MS) };
                if r == 0 {
                    return Err(std::io::ErrorKind::TimedOut.into());
                }
                if r < 0 {
                    let e = std::io::Error::last_os_error();
                    if e.kind() == std::io::ErrorKind::Interrupted {
                        return Err(std::io::ErrorKind::TimedOut.into());
                    }
                    return Err(e);
                }
            }
            // SAFETY: reading into our own buffer of its full length.
            let n = unsafe {
                libc::read(
                    libc::STDIN_FILENO,
                    self.buf.as_mut_ptr().cast(),
                    self.buf.len(),
                )
            };
            if n < 0 {
                return Err(std::io::Error::last_os_error());
            }
            self.start = 0;
            self.end = n as usize;
        }
        Ok(&self.buf[self.start..self.end])
    }

    fn consume(&mut self, amt: usize) {
        if amt > 0 {
            self.at_line_start = self.buf[self.start + amt - 1] == b'\n';
        }
        self.start += amt;
    }
}

struct LogSource {
    reader: LogReader<Box<dyn BufRead>>,
    path: PathBuf,
    looping: bool,
    /// Added to every timestamp (grows by one log span per loop).
    offset_ns: i64,
    first_t_ns: Option<i64>,
    last_t_ns: i64,
    speed: f64,
    start: Option<(i64, Instant)>,
    pending: Option<Frame>,
    /// The last frame handed out and when: at speed 0 (frames as fast as they come) the
    /// source's clock runs on from it with the wall clock while no frame arrives, so a
    /// silent pipe ages into FAULT instead of freezing time.
    last_handed: Option<(i64, Instant)>,
    /// See [`SourceSpec::Log`]: frames and idle ticks on the wall clock.
    stamp_now: bool,
    /// The acceptance filters a CAN socket gets (the configured sensors). A data frame
    /// none of them accepts carries nothing the pipeline uses: it is handed over at once
    /// instead of at its due time (counted as unrelated all the same), so a paced replay
    /// of a busy bus wakes the daemon only for its sensors, as the kernel's filters do
    /// on a socket. What is published does not change: such a frame makes no status.
    filters: Vec<(u32, u32)>,
    done: bool,
    bad_lines: u64,
}

impl LogSource {
    fn now_log(&self) -> i64 {
        if self.stamp_now {
            return system_time_ns(SystemTime::now());
        }
        match self.start {
            Some((t0, w0)) if self.speed > 0.0 => {
                t0 + (w0.elapsed().as_secs_f64() * self.speed * 1e9) as i64
            }
            Some((t0, _)) => match (self.pending, self.last_handed) {
                (Some(f), _) => f.t_ns,
                (None, Some((t, w))) => t + w.elapsed().as_nanos() as i64,
                (None, None) => t0,
            },
            None => 0,
        }
    }

    /// A data frame no acceptance filter lets through (see `filters`).
    fn filtered_out(&self, f: &Frame) -> bool {
        f.kind == FrameKind::Data
            && f.extended
            && !self.filters.is_empty()
            && !self
                .filters
                .iter()
                .any(|&(id, mask)| f.id & mask == id & mask)
    }

    fn next(&mut self, max_wait: Duration) -> Event {
        if self.pending.is_none() && !self.done {
            loop {
                match self.reader.next_record() {
                    None if self.looping && self.first_t_ns.is_some() => {
                        match std::fs::File::open(&self.path) {
                            Ok(f) => {
                                let input: Box<dyn BufRead> = Box::new(std::io::BufReader::new(f));
                                self.reader = LogReader::new(input);
                                let span = self.last_t_ns - self.first_t_ns.unwrap_or(0);
                                self.offset_ns += span + 10_000_000;
                                continue;
                            }
                            Err(e) => {
                                tracing::error!(error = %e, "log reopen failed: ending the replay");
                                self.done = true;
                                break;
                            }
                        }
                    }
                    None => {
                        self.done = true;
                        break;
                    }
                    Some(Err(e)) if e.kind() == std::io::ErrorKind::TimedOut => {
                        // A silent pipe: nothing yet, not the end.
                        return Event::Idle(self.now_log());
                    }
                    Some(Err(e)) => {
                        tracing::error!(error = %e, "log read error: ending the replay");
                        self.done = true;
                        break;
                    }
                    Some(Ok(Err(e))) => {
                        self.bad_lines += 1;
                        tracing::warn!(line = e.line, reason = e.reason, "log line skipped");
                    }
                    Some(Ok(Ok(Record::Frame(LogFrame { mut frame, .. })))) => {
                        if self.offset_ns == 0 {
                            self.first_t_ns.get_or_insert(frame.t_ns);
                            self.last_t_ns = self.last_t_ns.max(frame.t_ns);
                        }
                        frame.t_ns += self.offset_ns;
                        self.pending = Some(frame);
                        break;
                    }
                    Some(Ok(Ok(_))) => {}
                }
            }
        }
        let Some(f) = self.pending else {
            return Event::End;
        };
        let (t0, w0) = *self.start.get_or_insert((f.t_ns, Instant::now()));
        if self.speed > 0.0 && !self.filtered_out(&f) {
            let due =
                w0 + Duration::from_secs_f64(((f.t_ns - t0).max(0) as f64 * 1e-9) / self.speed);
            let now = Instant::now();
            if due > now {
                let wait = (due - now).min(max_wait);
                std::thread::sleep(wait);
                if Instant::now() < due {
                    return Event::Idle(self.now_log());
                }
            }
        }
        self.pending = None;
        self.last_handed = Some((f.t_ns, Instant::now()));
        let mut f = f;
        if self.stamp_now {
            f.t_ns = system_time_ns(SystemTime::now());
        }
        Event::Frame(f)
    }
}

enum Source {
    Can(Box<CanSource>),
    Log(Box<LogSource>),
}

impl Source {
    fn open(
        spec: &SourceSpec,
        filters: Vec<(u32, u32)>,
        timeout: Duration,
    ) -> Result<Source, String> {
        Ok(match spec {
            SourceSpec::Can(iface) => {
                let mut sc = SocketConfig::new(iface);
                sc.filters = filters;
                sc.read_timeout = timeout;
                Source::Can(Box::new(CanSource::new(sc)))
            }
            SourceSpec::Log {
                path,
                speed,
                looping,
                stamp_now,
            } => {
                let input: Box<dyn BufRead> = if path.as_os_str() == "-" {
                    Box::new(PollingStdin::new())
                } else {
                    Box::new(std::io::BufReader::new(
                        std::fs::File::open(path)
                            .map_err(|e| format!("{}: {e}", path.display()))?,
                    ))
                };
                Source::Log(Box::new(LogSource {
                    reader: LogReader::new(input),
                    path: path.clone(),
                    looping: *looping,
                    offset_ns: 0,
                    first_t_ns: None,
                    last_t_ns: 0,
                    speed: *speed,
                    start: None,
                    pending: None,
                    last_handed: None,
                    stamp_now: *stamp_now,
                    filters,
                    done: false,
                    bad_lines: 0,
                }))
            }
        })
    }

    fn next(&mut self, max_wait: Duration) -> Event {
        match self {
            Source::Can(c) => match c.poll() {
                SocketEvent::Frame(f) => Event::Frame(f),
                SocketEvent::Timeout => Event::Idle(system_time_ns(SystemTime::now())),
                SocketEvent::BusError { bus_off: true, .. } => Event::Down("bus-off".into()),
                SocketEvent::BusError { .. } => Event::Idle(system_time_ns(SystemTime::now())),
                SocketEvent::Down { reason } => Event::Down(reason),
                SocketEvent::Up => Event::Up,
            },
            Source::Log(l) => l.next(max_wait),
        }
    }

    fn is_up(&self) -> bool {
        match self {
            Source::Can(c) => c.is_up(),
            Source::Log(_) => true,
        }
    }
}

/// How often the frame loop looks after the watchdog, late joiners and control requests
/// while frames flow (an idle loop does it on every wake-up, at least every heartbeat).
const CHORES_EVERY: Duration = Duration::from_millis(10);

/// Options of one daemon run.
pub struct RunOptions {
    pub source: SourceSpec,
    /// Write every frame received (with its receive time) to this candump log: the
    /// black-box recording an offline replay reproduces exactly.
    pub record: Option<PathBuf>,
    /// Exit when a log source ends (tests, replays); a CAN source never ends.
    pub exit_at_end: bool,
}

/// Runs the daemon until SIGTERM/SIGINT (or the end of a log source). Returns the exit
/// status.
pub fn run(cfg: &VehicleConfig, settings: &DaemonSettings, opts: RunOptions) -> Result<(), String> {
    let started = Instant::now();
    opts.source.check()?;
    apply_realtime(&settings.realtime)?;
    // systemd's CacheDirectory= sets CACHE_DIRECTORY.
    let cache_dir = settings
        .cache_dir
        .clone()
        .or_else(|| std::env::var_os("CACHE_DIRECTORY").map(PathBuf::from));
    let mut pipeline = crate::replay::pipeline_with_cache(cfg, None, cache_dir.as_deref())?;
    if stop_requested() {
        // SIGTERM while the envelopes were generated: nothing is shared yet, nothing to
        // clean up; READY was never sent.
        tracing::info!("stop requested during start-up");
        return Ok(());
    }
    let envelope_blob = pipeline.monitor.active().to_cbor();

    let ice = iceoryx2_config(settings)?;
    clean_stale_nodes(&ice);
    let node = NodeBuilder::new()
        .config(&ice)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("iceoryx2 node: {e:?}"))?;
    let status_name: ServiceName = settings
        .status_service
        .as_str()
        .try_into()
        .map_err(|e| format!("service name {:?}: {e:?}", settings.status_service))?;
    let status_service = node
        .service_builder(&status_name)
        .publish_subscribe::<StabilityStatus>()
        .history_size(1)
        .subscriber_max_buffer_size(16)
        .max_subscribers(16)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| format!("iceoryx2 service {}: {e:?}", settings.status_service))?;
    let publisher = status_service
        .publisher_builder()
        .create()
        .map_err(|e| format!("iceoryx2 publisher: {e:?}"))?;
    let event_service = node
        .service_builder(&status_name)
        .event()
        .open_or_create()
        .map_err(|e| format!("iceoryx2 event service {}: {e:?}", settings.status_service))?;
    let notifier = event_service
        .notifier_builder()
        .create()
        .map_err(|e| format!("iceoryx2 notifier: {e:?}"))?;
    let envelope_name: ServiceName = settings
        .envelope_service
        .as_str()
        .try_into()
        .map_err(|e| format!("service name {:?}: {e:?}", settings.envelope_service))?;
    let envelope_service = node
        .service_builder(&envelope_name)
        .publish_subscribe::<[u8]>()
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .open_or_create()
        .map_err(|e| format!("iceoryx2 service {}: {e:?}", settings.envelope_service))?;
    let envelope_pub = envelope_service
        .publisher_builder()
        .initial_max_slice_len(envelope_blob.len())
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(|e| format!("iceoryx2 envelope publisher: {e:?}"))?;
    let send_envelope = |blob: &[u8]| -> Result<(), String> {
        let s = envelope_pub
            .loan_slice_uninit(blob.len())
            .map_err(|e| format!("envelope loan: {e:?}"))?;
        s.write_from_slice(blob)
            .send()
            .map_err(|e| format!("envelope send: {e:?}"))?;
        Ok(())
    };
    send_envelope(&envelope_blob)?;

    let control_name: ServiceName = settings
        .control_service
        .as_str()
        .try_into()
        .map_err(|e| format!("service name {:?}: {e:?}", settings.control_service))?;
    let control = node
        .service_builder(&control_name)
        .request_response::<ControlRequest, ControlResponse>()
        .open_or_create()
        .map_err(|e| format!("iceoryx2 service {}: {e:?}", settings.control_service))?;
    let server = control
        .server_builder()
        .create()
        .map_err(|e| format!("iceoryx2 server: {e:?}"))?;
    let mut names = [[0u8; crate::control::NAME_LEN]; crate::control::MAX_IMPLEMENTS + 1];
    let implement_count = (cfg.implements.len() + 1).min(crate::control::MAX_IMPLEMENTS + 1);
    names[0] = crate::control::name_field("none");
    for (i, imp) in cfg
        .implements
        .iter()
        .take(crate::control::MAX_IMPLEMENTS)
        .enumerate()
    {
        names[i + 1] = crate::control::name_field(&imp.name);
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
    let filters = pipeline.input.can_filters().to_vec();
    let mut source = Source::open(&opts.source, filters, heartbeat)?;
    if !source.is_up() {
        tracing::warn!("CAN interface not available: publishing FAULT (bus down) and retrying");
        pipeline.set_bus_down(true);
    }
    let mut recorder = match &opts.record {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).map_err(|e| format!("{}: {e}", p.display()))?,
        )),
        None => None,
    };
    let iface_name: crate::can::candump::IfaceName = match &opts.source {
        SourceSpec::Can(i) => i.as_str().try_into().unwrap_or_default(),
        SourceSpec::Log { .. } => "log".try_into().unwrap_or_default(),
    };

    let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
    tracing::info!(
        startup_ms = started.elapsed().as_millis() as u64,
        envelopes = pipeline.monitor.envelopes().len(),
        source = ?opts.source,
        "rollwatchd ready"
    );
    // Pinged from this loop only: a stuck loop stops the pings and systemd restarts us.
    let watchdog_every = sd_notify::watchdog_enabled().map(|d| d / 2);
    let mut last_ping = Instant::now();
    let mut last_publish = Instant::now();
    let mut last_level = None;
    let mut last_connections = Instant::now();
    let mut last_chores = Instant::now();

    let publish = |out: &Output| -> Result<(), String> {
        let mut st = out.status;
        st.publish_t_ns = system_time_ns(SystemTime::now());
        publisher
            .send_copy(st)
            .map_err(|e| format!("status send: {e:?}"))?;
        // Every sample wakes blocked displays; the event id says whether the level
        // changed (1) or not (0).
        let _ = notifier.notify_with_custom_event_id(EventId::new(usize::from(out.level_changed)));
        Ok(())
    };

    while !stop_requested() {
        let out = match source.next(heartbeat) {
            Event::Frame(f) => {
                if let Some(w) = recorder.as_mut() {
                    let _ = crate::can::candump::write_frame(
                        w,
                        &LogFrame {
                            iface: iface_name.clone(),
                            frame: f,
                        },
                    );
                }
                if pipeline.bus_down() && source.is_up() {
                    // Traffic again after a bus-off (the controller recovered without the
                    // link going down): the bus is back.
                    tracing::info!("CAN traffic again: bus up");
                    pipeline.set_bus_down(false);
                }
                pipeline.handle_frame(&f)
            }
            Event::Idle(now) => {
                (last_publish.elapsed() >= heartbeat).then(|| pipeline.handle_tick(now))
            }
            Event::Down(reason) => {
                tracing::warn!(%reason, "CAN down");
                bus_downs += 1;
                pipeline.set_bus_down(true);
                Some(pipeline.handle_tick(system_time_ns(SystemTime::now())))
            }
            Event::Up => {
                tracing::info!("CAN up");
                pipeline.set_bus_down(false);
                None
            }
            Event::End => {
                if opts.exit_at_end {
                    break;
                }
                std::thread::sleep(heartbeat);
                let now = match &source {
                    Source::Log(l) => l.now_log(),
                    Source::Can(_) => system_time_ns(SystemTime::now()),
                };
                Some(pipeline.handle_tick(now))
            }
        };
        if let Some(o) = &out {
            publish(o)?;
            pipeline.after_publish();
            published += 1;
            if live && o.status.flags & crate::status::daemon_flags::HEARTBEAT == 0 {
                latency.record(system_time_ns(SystemTime::now()) - o.status.frame_t_ns);
            }
            last_publish = Instant::now();
            if last_level != Some(o.status.level) {
                last_level = Some(o.status.level);
                let level = o.status.level().name();
                tracing::info!(level, "level");
                let _ =
                    sd_notify::notify(&[sd_notify::NotifyState::Status(&format!("level {level}"))]);
            }
        }
        // The loop's chores (watchdog, late joiners, control requests) at most every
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
            let _ = publisher.update_connections();
            let _ = envelope_pub.update_connections();
            last_connections = Instant::now();
        }

        // Control requests: cheap to poll, rare to arrive.
        while let Ok(Some(req)) = server.receive() {
            let mut resp = ControlResponse {
                result: RESULT_OK,
                active: 0,
                implement_count: implement_count as u32,
                _pad: 0,
                implements: names,
                counters: DaemonCounters::default(),
            };
            match req.command {
                COMMAND_LIST | COMMAND_COUNTERS => {}
                COMMAND_SET_IMPLEMENT => {
                    let wanted = req.name();
                    let idx = if wanted == "none" {
                        Some(0)
                    } else {
                        cfg.implements
                            .iter()
                            .position(|i| i.name == wanted)
                            .map(|i| i + 1)
                    };
                    match idx {
                        Some(i) if pipeline.monitor.set_active(i) => {
                            tracing::info!(implement = wanted, "active implement switched");
                            if let Err(e) =
                                send_envelope(&pipeline.monitor.envelopes()[i].to_cbor())
                            {
                                tracing::warn!(error = %e, "envelope not republished");
                            }
                        }
                        _ => resp.result = RESULT_UNKNOWN_IMPLEMENT,
                    }
                }
                _ => resp.result = RESULT_BAD_REQUEST,
            }
            resp.active = pipeline.monitor.active_index() as u32;
            let c = &mut resp.counters;
            let ic = pipeline.input.counters;
            c.frames = ic.frames;
            c.used = ic.used;
            c.wrong_source = ic.wrong_source;
            c.unused_known = ic.unused_known;
            c.unrelated = ic.unrelated;
            c.remote = ic.remote;
            c.error_frames = ic.error_frames;
            c.degraded_fields = ic.degraded_fields;
            c.bad_log_lines = match &source {
                Source::Log(l) => l.bad_lines,
                Source::Can(_) => 0,
            };
            c.bus_downs = bus_downs;
            c.published = published;
            latency.fill(c);
            let profiles = pipeline.input.profiles();
            c.sensor_count = profiles.len().min(16) as u32;
            for (i, p) in profiles.iter().take(16).enumerate() {
                c.sensor_frames[i] = pipeline.input.per_sensor[i].frames;
                c.sensor_pgn[i] = p.layout.pgn();
                c.sensor_sa[i] = p.source_address;
            }
            if let Err(e) = req.send_copy(resp) {
                tracing::warn!(error = ?e, "control response not sent");
            }
        }
    }
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    if let Some(mut w) = recorder {
        use std::io::Write as _;
        let _ = w.flush();
    }
    tracing::info!(
        frames = pipeline.input.counters.frames,
        used = pipeline.input.counters.used,
        wrong_source = pipeline.input.counters.wrong_source,
        "rollwatchd stopping"
    );
    // Ports, services and the node drop here, removing their shared memory.
    Ok(())
}
