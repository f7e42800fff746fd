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
/// never dropped in silence.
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

    pub(crate) fn record(&mut self, frame: &Frame) {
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
    pub(crate) fn flush(&mut self, force: bool) {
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
