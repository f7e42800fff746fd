//! The black box: every frame received, as a candump log, written off the frame path.

use crate::error::DaemonError;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use rollwatch_core::can::frame::Frame;
use rollwatch_io::can::candump::{IfaceName, LogFrame};

pub use rollwatch_io::source::FrameSource;

/// The black box (`--record`): every frame received, with its receive time, as a candump
/// log. Buffered and written off the frame path (at most every 200 ms or 4 kB); a write
/// that fails is warned about (at most once a minute) and its frames counted as lost,
/// never dropped in silence. The file is opened to append, never truncated (a restart
/// on the same path adds to it), and never through a symbolic link (one planted at the
/// path would make the daemon write wherever it points). A write cut short by a full
/// disk is taken back to its last whole line: the file holds whole frames only, and the
/// frames counted lost are exactly those not in it.
pub(crate) struct Recorder {
    file: std::fs::File,
    path: PathBuf,
    iface: IfaceName,
    buf: Vec<u8>,
    frames_in_buf: u64,
    since: Instant,
    recorded: u64,
    pub(crate) lost: u64,
    last_error: Option<String>,
    warned: Option<Instant>,
}

impl Recorder {
    const FLUSH_BYTES: usize = 4096;
    const FLUSH_EVERY: Duration = Duration::from_millis(200);

    pub(crate) fn create(path: &Path, iface: IfaceName) -> Result<Recorder, DaemonError> {
        use std::os::unix::fs::OpenOptionsExt;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .create(true)
            .mode(0o640)
            .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
            .open(path)
            .map_err(|e| {
                let why = if e.raw_os_error() == Some(libc::ELOOP) {
                    "it is a symbolic link: refused (the recording is written only to a file of that name, never where a link points)"
                        .to_string()
                } else {
                    format!("cannot open: {e}")
                };
                DaemonError::Failed(format!("--record {}: {why}", path.display()))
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

    /// `iface`: the interface the frame was logged on when the source is a log (kept, so
    /// canplayer's mapping of the original log works on the recording); else the
    /// recorder's own (the socket's).
    pub(crate) fn record(&mut self, frame: &Frame, iface: Option<&IfaceName>) {
        let _ = rollwatch_io::can::candump::write_frame(
            &mut self.buf,
            &LogFrame {
                iface: iface.unwrap_or(&self.iface).clone(),
                frame: *frame,
            },
        );
        self.frames_in_buf += 1;
    }

    /// Writes what is buffered if it is due (or `force`).
    pub(crate) fn flush(&mut self, force: bool) {
        if self.buf.is_empty()
            || !(force
                || self.buf.len() >= Self::FLUSH_BYTES
                || self.since.elapsed() >= Self::FLUSH_EVERY)
        {
            return;
        }
        let (written, error) = self.write_buffer();
        // Frames are lines: those whose newline got out are recorded.
        let whole = self.buf[..written]
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |i| i + 1);
        let done = self.buf[..whole].iter().filter(|&&b| b == b'\n').count() as u64;
        self.recorded += done;
        if let Some(e) = error {
            if whole < written {
                // Take the half line back (a device without a length has none to cut).
                if let Ok(len) = self.file.metadata().map(|m| m.len()) {
                    let _ = self
                        .file
                        .set_len(len.saturating_sub((written - whole) as u64));
                }
            }
            self.lost += self.frames_in_buf - done;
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
        self.buf.clear();
        self.frames_in_buf = 0;
        self.since = Instant::now();
    }

    /// Writes the buffer: how much got out, and the error that stopped it.
    fn write_buffer(&mut self) -> (usize, Option<std::io::Error>) {
        let mut written = 0;
        while written < self.buf.len() {
            match self.file.write(&self.buf[written..]) {
                Ok(0) => return (written, Some(std::io::ErrorKind::WriteZero.into())),
                Ok(n) => written += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return (written, Some(e)),
            }
        }
        (written, None)
    }

    /// Flushes, syncs, and says what was lost.
    pub(crate) fn finish(mut self) -> Result<(), DaemonError> {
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
