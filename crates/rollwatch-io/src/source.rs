//! Where rollwatchd's frames come from: a SocketCAN interface, a candump log replayed
//! with its timing (optionally looping, optionally restamped as it is handed over), or
//! standard input. A source decides when a frame reaches the pipeline and with which
//! timestamp, never what the pipeline computes from it.

use std::io::BufRead;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::can::candump::{IfaceName, LogFrame, LogReader, Record};
use crate::can::socket::{CanSource, SocketConfig, SocketEvent};
use crate::clock::wall_ns;
use crate::exit::{self, ExitStatus};
use rollwatch_core::can::frame::{Frame, FrameKind};
use rollwatch_core::time::Timestamp;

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

impl std::fmt::Display for SourceSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceSpec::Can(i) => write!(f, "can:{i}"),
            SourceSpec::Log {
                path,
                speed,
                looping,
                stamp_now,
            } => {
                write!(f, "log:{}", path.display())?;
                if *speed == 0.0 {
                    write!(f, ", as fast as it reads")?;
                } else if *speed != 1.0 {
                    write!(f, ", {speed}× its timing")?;
                }
                if *looping {
                    write!(f, ", looping")?;
                }
                if *stamp_now {
                    write!(f, ", stamped as handed over")?;
                }
                Ok(())
            }
        }
    }
}

/// The slowest and fastest replay speeds (besides 0, as fast as possible): a millionth of
/// real time would hold every frame for days, and a duration that large overflows.
pub const MIN_SPEED: f64 = 1e-3;
pub const MAX_SPEED: f64 = 1e6;

impl SourceSpec {
    /// `--source`'s text: `can:IFACE` or `log:FILE` (`-`: standard input), a log with
    /// the replay options given beside it. Without a speed a file plays at its recorded
    /// timing (1) and standard input by arrival (0): its frames come when they come, and
    /// pacing them by their stamps would wait for whatever a stamp says (an hour, when
    /// the sender's clock is stepped).
    pub fn parse(
        text: &str,
        speed: Option<f64>,
        looping: bool,
        stamp_now: bool,
    ) -> Result<SourceSpec, SourceError> {
        match text.split_once(':') {
            Some(("can", iface)) if !iface.is_empty() => Ok(SourceSpec::Can(iface.to_string())),
            Some(("log", path)) if !path.is_empty() => Ok(SourceSpec::Log {
                path: PathBuf::from(path),
                speed: speed.unwrap_or(if path == "-" { 0.0 } else { 1.0 }),
                looping,
                stamp_now,
            }),
            _ => Err(SourceError::BadSpec(text.to_string())),
        }
    }

    /// Refuses what cannot work: a log that does not exist; a speed outside 0 or
    /// [`MIN_SPEED`]..=[`MAX_SPEED`]; `--stamp-now` on a file at speed 0, which would hand
    /// every frame over at once, all stamped with nearly the same instant.
    pub fn check(&self) -> Result<(), SourceError> {
        let SourceSpec::Log {
            path,
            speed,
            stamp_now,
            ..
        } = self
        else {
            return Ok(());
        };
        if path.as_os_str() != "-" && !path.exists() {
            return Err(SourceError::NoSuchLog(path.clone()));
        }
        if !(*speed == 0.0 || (MIN_SPEED..=MAX_SPEED).contains(speed)) {
            return Err(SourceError::Usage(format!(
                "--speed {speed}: must be 0 (as fast as possible) or between {MIN_SPEED} and \
                 {MAX_SPEED} (1 = the recorded timing)"
            )));
        }
        if *stamp_now && *speed == 0.0 && path.as_os_str() != "-" {
            return Err(SourceError::Usage(format!(
                "--stamp-now with --speed 0: {} would be handed over all at once; stamp a \
                 paced replay (--speed > 0) or standard input",
                path.display()
            )));
        }
        Ok(())
    }
}

/// Why a source cannot be had.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceError {
    /// `--source` is neither `can:IFACE` nor `log:FILE` (exit 2).
    BadSpec(String),
    /// Options that cannot work together (exit 2).
    Usage(String),
    /// The log does not exist (exit 66).
    NoSuchLog(PathBuf),
    /// The log exists but cannot be opened (exit 66).
    Unreadable { path: PathBuf, reason: String },
}

impl std::fmt::Display for SourceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceError::BadSpec(s) => write!(f, "--source {s}: expected can:IFACE or log:FILE"),
            SourceError::Usage(m) => f.write_str(m),
            SourceError::NoSuchLog(p) => write!(f, "{}: no such log (--source log:…)", p.display()),
            SourceError::Unreadable { path, reason } => write!(f, "{}: {reason}", path.display()),
        }
    }
}

impl std::error::Error for SourceError {}

impl ExitStatus for SourceError {
    fn exit_status(&self) -> u8 {
        match self {
            SourceError::BadSpec(_) | SourceError::Usage(_) => exit::USAGE,
            SourceError::NoSuchLog(_) | SourceError::Unreadable { .. } => exit::NO_INPUT,
        }
    }
}

/// A frame source event.
pub enum Event {
    Frame(Frame),
    /// Nothing new; "now" in the source's time base.
    Idle(Timestamp),
    Down(String),
    Up,
    End,
    /// A looping log starts again: what follows is a new drive.
    Restart,
}

/// Standard input as a line source that never blocks the frame loop: with nothing
/// buffered it waits at most `STDIN_POLL_MS` for data and then reports `TimedOut` — also
/// in the middle of a line, whose start the log reader keeps — so heartbeats, control
/// requests and the watchdog go on while a piped live source (`candump -L can0 |
/// rollwatchd --source log:-`) is silent or stalls mid-line.
struct PollingStdin {
    buf: Box<[u8]>,
    start: usize,
    end: usize,
}

const STDIN_POLL_MS: i32 = 20;

impl PollingStdin {
    fn new() -> PollingStdin {
        PollingStdin {
            buf: vec![0u8; 64 * 1024].into_boxed_slice(),
            start: 0,
            end: 0,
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
        self.start += amt;
    }
}

/// A paced log whose next frame is due further than this from now, ahead or behind, is
/// re-anchored at that frame: its stamps jumped (a stepped clock, a line stamped in
/// another year), and waiting for the stamp — or racing through every frame stamped
/// before it — would be what no tractor did.
pub const REANCHOR_NS: i64 = 5_000_000_000;

/// Warnings that could come once a line: the first few each, then a count at most every
/// `every` and at the end (`finish`), so a log of bad lines is a handful of lines in the
/// journal and not one per line. What is dropped is still counted where it is counted.
#[derive(Debug)]
pub struct WarnLimiter {
    what: &'static str,
    each: u64,
    every: Duration,
    total: u64,
    /// Held back since the last summary: (count, first line, last line).
    held: Option<(u64, usize, usize)>,
    last_summary: Option<Instant>,
}

impl WarnLimiter {
    /// `what`: a plural noun ("bad lines").
    pub fn new(what: &'static str, each: u64, every: Duration) -> WarnLimiter {
        WarnLimiter {
            what,
            each,
            every,
            total: 0,
            held: None,
            last_summary: None,
        }
    }

    /// One more at `line`; `warn` says it when it is among the first few.
    pub fn note(&mut self, line: usize, warn: impl FnOnce()) {
        self.total += 1;
        if self.total <= self.each {
            warn();
            if self.total == self.each {
                tracing::warn!(
                    "more {} will be counted, and said at most every {} s",
                    self.what,
                    self.every.as_secs()
                );
            }
            return;
        }
        let h = self.held.get_or_insert((0, line, line));
        h.0 += 1;
        h.2 = line;
        if self.last_summary.is_none_or(|t| t.elapsed() >= self.every) {
            self.summarise();
        }
    }

    fn summarise(&mut self) {
        if let Some((n, first, last)) = self.held.take() {
            tracing::warn!(
                "{n} more {} skipped (lines {first}–{last}); {} in all",
                self.what,
                self.total
            );
            self.last_summary = Some(Instant::now());
        }
    }

    /// At the end: what is still held, and the total.
    pub fn finish(&mut self) {
        self.summarise();
        if self.total > 0 {
            tracing::warn!(
                "{} {} in the log, skipped and counted",
                self.total,
                self.what
            );
            self.total = 0;
        }
    }
}

/// A candump log played with its recorded timing.
pub struct LogSource {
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
    /// The interface the pending frame was logged on, then the last handed frame's: a
    /// recording of a log keeps it (canplayer maps by it).
    pending_iface: IfaceName,
    handed_iface: IfaceName,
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
    bad_line_warnings: WarnLimiter,
    jump_warnings: WarnLimiter,
}

impl LogSource {
    fn now_log(&self) -> i64 {
        if self.stamp_now {
            return wall_ns();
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

    /// The next frame at its due time, or what stands in its way (the body of
    /// [`FrameSource::next`]).
    fn next_event(&mut self, max_wait: Duration) -> Event {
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
                                return Event::Restart;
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
                        self.bad_line_warnings.finish();
                        self.jump_warnings.finish();
                        break;
                    }
                    Some(Err(e)) if e.kind() == std::io::ErrorKind::TimedOut => {
                        // A silent pipe: nothing yet, not the end.
                        return Event::Idle(Timestamp::from_ns(self.now_log()));
                    }
                    Some(Err(e)) => {
                        tracing::error!(error = %e, "log read error: ending the replay");
                        self.done = true;
                        break;
                    }
                    Some(Ok(Err(e))) => {
                        self.bad_lines += 1;
                        self.bad_line_warnings.note(e.line, || {
                            tracing::warn!(line = e.line, reason = e.reason, "log line skipped");
                        });
                    }
                    Some(Ok(Ok(Record::Frame(LogFrame { mut frame, iface })))) => {
                        self.pending_iface = iface;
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
        let (mut t0, mut w0) = *self.start.get_or_insert((f.t_ns, Instant::now()));
        if self.speed > 0.0 && !self.filtered_out(&f) {
            // Where the pacing has this frame against now, ns (positive: ahead).
            let ahead_ns = ((f.t_ns - t0) as f64 / self.speed) as i64
                - w0.elapsed().as_nanos().min(i64::MAX as u128) as i64;
            if ahead_ns.abs() > REANCHOR_NS {
                let line = self.reader.line_no();
                self.jump_warnings.note(line, || {
                    tracing::warn!(
                        line,
                        jump_s = ahead_ns as f64 * 1e-9,
                        "the log's stamps jump at line {line}: {:+.1} s from where the pacing had them; pacing from there",
                        ahead_ns as f64 * 1e-9
                    );
                });
                (t0, w0) = (f.t_ns, Instant::now());
                self.start = Some((t0, w0));
            }
            let due =
                w0 + Duration::from_secs_f64(((f.t_ns - t0).max(0) as f64 * 1e-9) / self.speed);
            let now = Instant::now();
            if due > now {
                let wait = (due - now).min(max_wait);
                std::thread::sleep(wait);
                if Instant::now() < due {
                    return Event::Idle(Timestamp::from_ns(self.now_log()));
                }
            }
        }
        self.pending = None;
        self.handed_iface.clone_from(&self.pending_iface);
        self.last_handed = Some((f.t_ns, Instant::now()));
        let mut f = f;
        if self.stamp_now {
            f.t_ns = wall_ns();
        }
        Event::Frame(f)
    }
}

/// What the daemon's loop reads frames from — a SocketCAN socket ([`CanFrames`]), a
/// candump log played with its timing or standard input ([`LogSource`]) — as embedded-can's
/// `Frame` is what an ECU's driver gives: the loop knows only this, and a new source (a
/// vendor's CAN driver, a network tap) is one more implementation.
pub trait FrameSource {
    /// The next event, blocking at most `max_wait`.
    fn next(&mut self, max_wait: Duration) -> Event;
    /// "Now" in the frames' time base: a log's own time, the wall clock for a socket (the
    /// kernel stamps frames on it).
    fn now(&self) -> Timestamp;
    /// Whether the bus is up (a log's always is).
    fn is_up(&self) -> bool {
        true
    }
    /// Lines of a log that did not parse (0 for a socket).
    fn bad_lines(&self) -> u64 {
        0
    }
    /// Frames sent on this host and dropped (a socket's; 0 for a log).
    fn local_frames(&self) -> u64 {
        0
    }
    /// The interface the last frame was logged on (a log's); `None` for a socket, whose
    /// interface is the one it was opened on.
    fn frame_iface(&self) -> Option<&IfaceName> {
        None
    }
}

/// A SocketCAN socket as a frame source: error frames handed on like any frame; a
/// bus-off said first, as `Down`, and its frame held back for the next call.
pub struct CanFrames {
    socket: CanSource,
    held: Option<Frame>,
}

impl FrameSource for CanFrames {
    fn next(&mut self, _max_wait: Duration) -> Event {
        if let Some(f) = self.held.take() {
            return Event::Frame(f);
        }
        // Error frames go on like any frame: counted by the input stage and recorded,
        // as in a replay of the same traffic.
        match self.socket.poll() {
            SocketEvent::Frame(f) => Event::Frame(f),
            SocketEvent::Timeout => Event::Idle(self.now()),
            SocketEvent::BusError {
                frame,
                bus_off: true,
            } => {
                self.held = Some(frame);
                Event::Down("bus-off".into())
            }
            SocketEvent::BusError { frame, .. } => Event::Frame(frame),
            SocketEvent::Down { reason } => Event::Down(reason),
            SocketEvent::Up => Event::Up,
        }
    }

    fn now(&self) -> Timestamp {
        Timestamp::from_ns(wall_ns())
    }

    fn is_up(&self) -> bool {
        self.socket.is_up()
    }

    fn local_frames(&self) -> u64 {
        self.socket.counters.local_frames
    }
}

impl FrameSource for LogSource {
    fn next(&mut self, max_wait: Duration) -> Event {
        self.next_event(max_wait)
    }

    fn now(&self) -> Timestamp {
        Timestamp::from_ns(self.now_log())
    }

    fn bad_lines(&self) -> u64 {
        self.bad_lines
    }

    fn frame_iface(&self) -> Option<&IfaceName> {
        Some(&self.handed_iface).filter(|i| !i.is_empty())
    }
}

/// Opens the source `spec` names; `filters` are the sensors' acceptance filters,
/// `timeout` the longest a `next` may block, `accept_local_frames` whether a socket takes
/// frames sent on this host (see [`SocketConfig::accept_local_frames`]).
pub fn open(
    spec: &SourceSpec,
    filters: Vec<(u32, u32)>,
    timeout: Duration,
    accept_local_frames: bool,
) -> Result<Box<dyn FrameSource>, SourceError> {
    Ok(match spec {
        SourceSpec::Can(iface) => {
            let mut sc = SocketConfig::new(iface);
            sc.filters = filters;
            sc.read_timeout = timeout;
            sc.accept_local_frames = accept_local_frames;
            Box::new(CanFrames {
                socket: CanSource::new(sc),
                held: None,
            })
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
                Box::new(std::io::BufReader::new(std::fs::File::open(path).map_err(
                    |e| SourceError::Unreadable {
                        path: path.clone(),
                        reason: e.to_string(),
                    },
                )?))
            };
            Box::new(LogSource {
                reader: LogReader::new(input),
                path: path.clone(),
                looping: *looping,
                offset_ns: 0,
                first_t_ns: None,
                last_t_ns: 0,
                speed: *speed,
                start: None,
                pending: None,
                pending_iface: IfaceName::new(),
                handed_iface: IfaceName::new(),
                last_handed: None,
                stamp_now: *stamp_now,
                filters,
                done: false,
                bad_lines: 0,
                bad_line_warnings: WarnLimiter::new("bad lines", 5, Duration::from_secs(10)),
                jump_warnings: WarnLimiter::new("jumps in the stamps", 5, Duration::from_secs(10)),
            })
        }
    })
}
