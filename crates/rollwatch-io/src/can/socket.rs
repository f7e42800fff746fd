//! SocketCAN adapter (the `socketcan` crate, CAN_RAW): the only part of `can` that does
//! I/O. Opens an interface by name with kernel filters, reads frames with their kernel
//! receive timestamps, turns silence into [`SocketEvent::Timeout`] so the caller can
//! detect it, counts and classifies error frames, and survives the interface going down
//! or disappearing: it reports the loss, reopens with back-off and reports the return.
//! Frames that were sent on this host (any local user's raw CAN socket can write the bus
//! the daemon reads) are told apart by the kernel's `MSG_DONTROUTE` and dropped, counted,
//! unless the configuration takes them (`[daemon] accept_local_frames`: test rigs).
//! Nothing here is fatal.

use std::io;
use std::time::{Duration, Instant, SystemTime};

use crate::clock::system_time_ns;

use socketcan::{
    CanDataFrame, CanFilter, CanFrame, CanSocket, EmbeddedFrame, ExtendedId, Frame as _, Id,
    Socket, SocketOptions, StandardId,
};

use rollwatch_core::can::frame::{
    EFF_FLAG, ERR_BUSOFF, ERR_CRTL, ERR_FLAG, ERR_MASK, ERR_RESTARTED, Frame, FrameKind, RTR_FLAG,
};

/// How to open and keep a CAN interface.
#[derive(Debug, Clone, PartialEq)]
pub struct SocketConfig {
    pub iface: String,
    /// `(id, mask)` on the 29-bit identifier; EFF-only filters are installed. Empty:
    /// accept everything.
    pub filters: Vec<(u32, u32)>,
    /// The longest a [`CanSource::poll`] blocks.
    pub read_timeout: Duration,
    pub backoff_min: Duration,
    pub backoff_max: Duration,
    /// Take frames another socket of this host sent (a test rig injecting on a vcan);
    /// otherwise they are dropped and counted: on a tractor every sensor is on the wire.
    pub accept_local_frames: bool,
}

impl SocketConfig {
    pub fn new(iface: &str) -> SocketConfig {
        SocketConfig {
            iface: iface.to_string(),
            filters: Vec::new(),
            read_timeout: Duration::from_millis(100),
            backoff_min: Duration::from_millis(100),
            backoff_max: Duration::from_secs(5),
            accept_local_frames: false,
        }
    }
}

/// What one poll produced.
#[derive(Debug, Clone, PartialEq)]
pub enum SocketEvent {
    /// A data or remote frame.
    Frame(Frame),
    /// Nothing arrived within the read timeout (or the link is still down).
    Timeout,
    /// An error frame (its id the error class bits, its data the details): counted;
    /// `bus_off` also marks the link down until the controller restarts or a frame
    /// arrives.
    BusError { frame: Frame, bus_off: bool },
    /// The interface went away or down; the source will reopen it.
    Down { reason: String },
    /// The interface is (back) up and open.
    Up,
}

/// Tallies of the adapter.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SocketCounters {
    pub frames: u64,
    pub error_frames: u64,
    pub bus_off: u64,
    pub controller_errors: u64,
    pub timeouts: u64,
    pub downs: u64,
    pub reopens: u64,
    /// Frames without a kernel timestamp (stamped with the wall clock instead).
    pub missing_timestamps: u64,
    /// Frames sent on this host, not on the wire: dropped (unless accepted), counted.
    pub local_frames: u64,
}

/// A CAN interface kept open through outages.
pub struct CanSource {
    cfg: SocketConfig,
    socket: Option<CanSocket>,
    backoff: Duration,
    retry_at: Instant,
    bus_off: bool,
    pub counters: SocketCounters,
}

/// One frame with its kernel receive time and whether it was sent on this host (the
/// kernel sets `MSG_DONTROUTE` on a frame another local socket sent; a frame from the
/// wire, or through a vxcan tunnel from another namespace, has none). `recvmsg` with
/// the socket's read timeout (`EAGAIN` on silence).
fn receive(sock: &CanSocket) -> io::Result<(CanFrame, Option<SystemTime>, bool)> {
    use std::os::fd::AsRawFd;
    #[repr(C, align(8))]
    struct Ctrl([u8; 128]);
    // SAFETY: plain C structs, filled by the kernel within the lengths given.
    let mut raw: libc::can_frame = unsafe { std::mem::zeroed() };
    let mut iov = libc::iovec {
        iov_base: (&mut raw as *mut libc::can_frame).cast(),
        iov_len: std::mem::size_of::<libc::can_frame>(),
    };
    let mut ctrl = Ctrl([0; 128]);
    let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
    msg.msg_iov = &mut iov;
    msg.msg_iovlen = 1;
    msg.msg_control = ctrl.0.as_mut_ptr().cast();
    msg.msg_controllen = ctrl.0.len() as _;
    // SAFETY: a valid fd and msghdr pointing at the buffers above.
    let n = unsafe { libc::recvmsg(sock.as_raw_fd(), &mut msg, 0) };
    if n < 0 {
        return Err(io::Error::last_os_error());
    }
    if (n as usize) < std::mem::size_of::<libc::can_frame>() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            "short CAN frame",
        ));
    }
    let local = msg.msg_flags & libc::MSG_DONTROUTE != 0;
    let mut ts = None;
    // SAFETY: walking the control messages the kernel wrote, within msg_controllen.
    unsafe {
        let mut c = libc::CMSG_FIRSTHDR(&msg);
        while !c.is_null() {
            let min = libc::CMSG_LEN(std::mem::size_of::<libc::timespec>() as u32) as usize;
            if (*c).cmsg_level == libc::SOL_SOCKET
                && (*c).cmsg_type == libc::SO_TIMESTAMPNS
                && (*c).cmsg_len as usize >= min
            {
                let t: libc::timespec = std::ptr::read_unaligned(libc::CMSG_DATA(c).cast());
                ts = Some(
                    SystemTime::UNIX_EPOCH
                        + Duration::new(
                            t.tv_sec.max(0) as u64,
                            t.tv_nsec.clamp(0, 999_999_999) as u32,
                        ),
                );
            }
            c = libc::CMSG_NXTHDR(&msg, c);
        }
    }
    Ok((CanFrame::from(raw), ts, local))
}

/// Is the interface administratively up? `None`: it does not exist.
pub fn interface_up(iface: &str) -> Option<bool> {
    let flags = std::fs::read_to_string(format!("/sys/class/net/{iface}/flags")).ok()?;
    let v = u32::from_str_radix(flags.trim().trim_start_matches("0x"), 16).ok()?;
    Some(v & 0x1 != 0)
}

fn open(cfg: &SocketConfig) -> io::Result<CanSocket> {
    match interface_up(&cfg.iface) {
        None => return Err(io::Error::new(io::ErrorKind::NotFound, "no such interface")),
        Some(false) => return Err(io::Error::other("interface is down")),
        Some(true) => {}
    }
    let s = CanSocket::open(&cfg.iface)?;
    if !cfg.filters.is_empty() {
        let filters: Vec<CanFilter> = cfg
            .filters
            .iter()
            .map(|&(id, mask)| CanFilter::new(id | EFF_FLAG, mask | EFF_FLAG | RTR_FLAG))
            .collect();
        s.set_filters(&filters)?;
    }
    // Error frames always come through (they are not data and bypass the filters).
    s.set_error_filter_accept_all()?;
    s.set_recv_timestamp(true)?;
    s.set_read_timeout(cfg.read_timeout)?;
    Ok(s)
}

impl CanSource {
    /// Tries to open the interface now; if that fails the source starts down and keeps
    /// retrying on [`poll`](Self::poll).
    pub fn new(cfg: SocketConfig) -> CanSource {
        let mut s = CanSource {
            backoff: cfg.backoff_min,
            retry_at: Instant::now(),
            cfg,
            socket: None,
            bus_off: false,
            counters: SocketCounters::default(),
        };
        if let Ok(sock) = open(&s.cfg) {
            s.socket = Some(sock);
        }
        s
    }

    pub fn iface(&self) -> &str {
        &self.cfg.iface
    }

    /// Is the interface open (and not bus-off)?
    pub fn is_up(&self) -> bool {
        self.socket.is_some() && !self.bus_off
    }

    /// Waits for the next event, at most the read timeout.
    pub fn poll(&mut self) -> SocketEvent {
        let Some(sock) = &self.socket else {
            return self.try_reopen();
        };
        match receive(sock) {
            Ok((_, _, true)) if !self.cfg.accept_local_frames => {
                self.counters.local_frames += 1;
                if self.counters.local_frames.is_power_of_two() {
                    tracing::warn!(
                        iface = %self.cfg.iface,
                        dropped = self.counters.local_frames,
                        "frames sent on this host, not by a node on the bus, are dropped \
                         ([daemon] accept_local_frames = true takes them: test rigs only)"
                    );
                }
                SocketEvent::Timeout
            }
            Ok((frame, ts, _)) => {
                let t_ns = match ts {
                    Some(t) => system_time_ns(t),
                    None => {
                        self.counters.missing_timestamps += 1;
                        system_time_ns(SystemTime::now())
                    }
                };
                // Microseconds, as candump logs hold them: a recording then replays to
                // exactly what was computed live.
                let t_ns = t_ns - t_ns.rem_euclid(1000);
                self.on_frame(&frame, t_ns)
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock
                        | io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                ) =>
            {
                self.counters.timeouts += 1;
                SocketEvent::Timeout
            }
            Err(e) => {
                self.socket = None;
                self.counters.downs += 1;
                self.backoff = self.cfg.backoff_min;
                self.retry_at = Instant::now() + self.backoff;
                let reason = format!("{}: {e}", self.cfg.iface);
                tracing::warn!(iface = %self.cfg.iface, error = %e, "CAN interface lost; reopening with back-off");
                SocketEvent::Down { reason }
            }
        }
    }

    fn on_frame(&mut self, frame: &CanFrame, t_ns: i64) -> SocketEvent {
        let word = frame.id_word();
        if word & ERR_FLAG != 0 {
            let class = word & ERR_MASK;
            self.counters.error_frames += 1;
            if class & ERR_CRTL != 0 {
                self.counters.controller_errors += 1;
            }
            if class & ERR_BUSOFF != 0 {
                self.counters.bus_off += 1;
                self.bus_off = true;
                tracing::warn!(iface = %self.cfg.iface, "CAN bus-off");
            } else if class & ERR_RESTARTED != 0 {
                self.bus_off = false;
                tracing::info!(iface = %self.cfg.iface, "CAN controller restarted");
            } else {
                tracing::debug!(iface = %self.cfg.iface, class, "CAN error frame");
            }
            let d = frame.data();
            let n = d.len().min(8);
            let mut e = Frame {
                id: class,
                extended: true,
                kind: FrameKind::Error,
                len: n as u8,
                data: [0; 8],
                t_ns,
            };
            e.data[..n].copy_from_slice(&d[..n]);
            return SocketEvent::BusError {
                frame: e,
                bus_off: class & ERR_BUSOFF != 0,
            };
        }
        self.counters.frames += 1;
        // A frame received means the bus works again.
        self.bus_off = false;
        let extended = word & EFF_FLAG != 0;
        let id = if extended {
            word & 0x1FFF_FFFF
        } else {
            word & 0x7FF
        };
        let mut f = Frame {
            id,
            extended,
            kind: FrameKind::Data,
            len: 0,
            data: [0; 8],
            t_ns,
        };
        if word & RTR_FLAG != 0 {
            f.kind = FrameKind::Remote;
            f.len = frame.dlc().min(8) as u8;
        } else {
            let d = frame.data();
            let n = d.len().min(8);
            f.data[..n].copy_from_slice(&d[..n]);
            f.len = n as u8;
        }
        SocketEvent::Frame(f)
    }

    fn try_reopen(&mut self) -> SocketEvent {
        let now = Instant::now();
        if now < self.retry_at {
            std::thread::sleep((self.retry_at - now).min(self.cfg.read_timeout));
            if Instant::now() < self.retry_at {
                self.counters.timeouts += 1;
                return SocketEvent::Timeout;
            }
        }
        match open(&self.cfg) {
            Ok(s) => {
                self.socket = Some(s);
                self.bus_off = false;
                self.backoff = self.cfg.backoff_min;
                self.counters.reopens += 1;
                tracing::info!(iface = %self.cfg.iface, "CAN interface open");
                SocketEvent::Up
            }
            Err(e) => {
                self.backoff = (self.backoff * 2).min(self.cfg.backoff_max);
                self.retry_at = Instant::now() + self.backoff;
                tracing::debug!(iface = %self.cfg.iface, error = %e, retry_in_ms = self.backoff.as_millis() as u64, "CAN interface still unavailable");
                self.counters.timeouts += 1;
                SocketEvent::Timeout
            }
        }
    }
}

/// A socket for sending frames (replay onto a bus, tests).
pub struct CanSender {
    socket: CanSocket,
}

impl CanSender {
    pub fn open(iface: &str) -> io::Result<CanSender> {
        Ok(CanSender {
            socket: CanSocket::open(iface)?,
        })
    }

    /// Sends a data or remote frame; error frames cannot be sent.
    pub fn send(&self, f: &Frame) -> io::Result<()> {
        let id: Id = if f.extended {
            ExtendedId::new(f.id).map(Id::Extended)
        } else {
            StandardId::new(f.id as u16).map(Id::Standard)
        }
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "identifier out of range"))?;
        let frame: CanFrame = match f.kind {
            FrameKind::Data => CanDataFrame::new(id, f.payload())
                .map(CanFrame::Data)
                .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "bad data length"))?,
            FrameKind::Remote => CanFrame::new_remote(id, usize::from(f.len))
                .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "bad remote length"))?,
            FrameKind::Error => {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    "error frames cannot be sent",
                ));
            }
        };
        self.socket.write_frame(&frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use socketcan::CanErrorFrame;

    fn source() -> CanSource {
        CanSource {
            cfg: SocketConfig::new("test0"),
            socket: None,
            backoff: Duration::from_millis(100),
            retry_at: Instant::now(),
            bus_off: false,
            counters: SocketCounters::default(),
        }
    }

    #[test]
    fn bus_off_error_frame_is_counted_and_marks_the_link_down_until_traffic() {
        let mut s = source();
        let e = CanErrorFrame::new_error(ERR_BUSOFF, &[0; 8]).unwrap();
        let ev = s.on_frame(&CanFrame::Error(e), 1);
        assert!(matches!(
            ev,
            SocketEvent::BusError { frame, bus_off: true }
                if frame.id == ERR_BUSOFF && frame.kind == FrameKind::Error && frame.t_ns == 1
        ));
        assert!(s.bus_off);
        assert_eq!((s.counters.error_frames, s.counters.bus_off), (1, 1));
        let e = CanErrorFrame::new_error(ERR_CRTL, &[0, 0x04, 0, 0, 0, 0, 0, 0]).unwrap();
        s.on_frame(&CanFrame::Error(e), 2);
        assert_eq!(s.counters.controller_errors, 1);
        let d = CanDataFrame::new(ExtendedId::new(0x18FF_0042).unwrap(), &[1]).unwrap();
        let ev = s.on_frame(&CanFrame::Data(d), 3);
        assert!(
            matches!(ev, SocketEvent::Frame(f) if f.id == 0x18FF_0042 && f.extended && f.t_ns == 3)
        );
        assert!(!s.bus_off);
    }

    #[test]
    fn controller_restart_clears_bus_off() {
        let mut s = source();
        s.on_frame(
            &CanFrame::Error(CanErrorFrame::new_error(ERR_BUSOFF, &[0; 8]).unwrap()),
            1,
        );
        s.on_frame(
            &CanFrame::Error(CanErrorFrame::new_error(ERR_RESTARTED, &[0; 8]).unwrap()),
            2,
        );
        assert!(!s.bus_off);
    }
}
