//! The control socket: where `rollwatch implement set` asks rollwatchd to switch the
//! active implement. A Unix-domain stream socket, because the kernel tells the daemon who
//! is on the other end (SO_PEERCRED, SO_PEERGROUPS) and no client can forge that;
//! iceoryx2 0.10 has no access control of its own (the read-only queries stay there).
//! One line each way:
//!
//! ```text
//! → set NAME
//! ← ok NAME | denied REASON | refused REASON | unknown NAME (known: …) | error REASON
//! ```
//!
//! It never blocks the frame loop: the listener and every connection are non-blocking;
//! each poll (every 50 ms; every 10 ms while a backlog lasts) takes new connections for
//! at most [`POLL_BUDGET`] (and at most
//! [`MAX_ACCEPT_PER_POLL`]), at most [`MAX_PENDING`] wait for their line, each for at most
//! [`LINE_TIMEOUT`]; what exceeds that is closed and counted. Under a flood the kernel's
//! backlog fills and switches wait; the frame loop does not. The rules for who may switch
//! are `switching`'s.

use std::io::{self, Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::switching::Peer;

/// The time a poll may spend taking new connections: the daemon polls every 50 ms, and
/// every 10 ms while connections keep coming, so a flood takes at most a tenth of its
/// time (and delays a frame by at most this), while a few thousand requests a second are
/// still answered.
pub const POLL_BUDGET: Duration = Duration::from_millis(1);
/// New connections taken per poll at most, whatever the budget.
pub const MAX_ACCEPT_PER_POLL: usize = 256;
/// Connections waiting for their request line at once.
pub const MAX_PENDING: usize = 16;
/// How long a connection may take to send its line.
pub const LINE_TIMEOUT: Duration = Duration::from_millis(500);
/// The longest request line.
pub const MAX_LINE: usize = 256;

/// Linux's SO_PEERGROUPS (asm-generic; the same on x86_64, arm and aarch64).
const SO_PEERGROUPS: libc::c_int = 59;

/// What the socket did with connections, for `rollwatch status`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SocketCounters {
    /// Requests answered.
    pub answered: u64,
    /// Connections closed unanswered: over the limits, too slow, too long, no credentials.
    pub dropped: u64,
}

struct Pending {
    stream: UnixStream,
    peer: Peer,
    buf: [u8; MAX_LINE],
    len: usize,
    deadline: Instant,
}

/// What the daemon answers a request line: now, or later (a switch whose choice is being
/// stored off the frame loop: the connection waits, the loop does not).
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    Now(String),
    /// The answer comes with [`ControlSocket::reply_later`]; one such at a time.
    Later,
}

/// The daemon's end.
pub struct ControlSocket {
    listener: UnixListener,
    path: PathBuf,
    pending: Vec<Pending>,
    /// The connection whose answer was deferred ([`Reply::Later`]).
    awaiting: Option<UnixStream>,
    pub counters: SocketCounters,
}

/// Why the socket could not be bound.
#[derive(Debug, Clone, PartialEq)]
pub enum BindError {
    /// Another process answers on this path (another rollwatchd).
    InUse(String),
    /// Anything else (permissions, a non-socket file in the way).
    Other(String),
}

impl std::fmt::Display for BindError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BindError::InUse(m) | BindError::Other(m) => f.write_str(m),
        }
    }
}

impl ControlSocket {
    /// Binds `path` (mode 0666: anyone may ask; the credentials decide), replacing a
    /// socket a dead daemon left but never one that still answers.
    pub fn bind(path: &Path) -> Result<ControlSocket, BindError> {
        let other = |e: io::Error| BindError::Other(format!("{}: {e}", path.display()));
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            if !dir.exists() {
                std::fs::create_dir_all(dir).map_err(other)?;
                let _ = std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o755));
            }
        }
        match std::fs::symlink_metadata(path) {
            Ok(m) if m.file_type().is_socket() => match UnixStream::connect(path) {
                Ok(_) => {
                    return Err(BindError::InUse(format!(
                        "{}: another rollwatchd answers on this control socket",
                        path.display()
                    )));
                }
                Err(_) => std::fs::remove_file(path).map_err(other)?,
            },
            Ok(_) => {
                return Err(BindError::Other(format!(
                    "{}: exists and is not a socket",
                    path.display()
                )));
            }
            Err(_) => {}
        }
        let listener = UnixListener::bind(path).map_err(other)?;
        listener.set_nonblocking(true).map_err(other)?;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o666)).map_err(other)?;
        Ok(ControlSocket {
            listener,
            path: path.to_path_buf(),
            pending: Vec::with_capacity(MAX_PENDING),
            awaiting: None,
            counters: SocketCounters::default(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Takes what has arrived: new connections (bounded) and the lines of waiting ones,
    /// each answered with `answer(peer, line)`. Never blocks. Returns whether more may be
    /// waiting (the poll stopped at its budget, not at an empty backlog): the caller polls
    /// again soon.
    pub fn poll(&mut self, now: Instant, mut answer: impl FnMut(&Peer, &str) -> Reply) -> bool {
        // Connections still waiting for their line first, then new ones, each read at
        // once (a client writes its line right after connecting): only a slow one waits.
        let mut i = 0;
        while i < self.pending.len() {
            match self.pending[i].progress(now) {
                Progress::Waiting => i += 1,
                done => {
                    let p = self.pending.swap_remove(i);
                    self.finish(p, done, &mut answer);
                }
            }
        }
        let started = Instant::now();
        for _ in 0..MAX_ACCEPT_PER_POLL {
            if started.elapsed() >= POLL_BUDGET {
                return true;
            }
            let stream = match self.listener.accept() {
                Ok((s, _)) => s,
                Err(_) => return false,
            };
            let (Ok(peer), Ok(())) = (peer_of(&stream), stream.set_nonblocking(true)) else {
                self.counters.dropped += 1;
                continue;
            };
            let mut p = Pending {
                stream,
                peer,
                buf: [0; MAX_LINE],
                len: 0,
                deadline: now + LINE_TIMEOUT,
            };
            match p.progress(now) {
                Progress::Waiting if self.pending.len() < MAX_PENDING => self.pending.push(p),
                Progress::Waiting => {
                    let _ = (&p.stream).write_all(b"error busy\n");
                    self.counters.dropped += 1;
                }
                done => self.finish(p, done, &mut answer),
            }
        }
        true
    }

    /// Answers a connection whose line is complete, or closes one that will not have one.
    fn finish(
        &mut self,
        p: Pending,
        done: Progress,
        answer: &mut impl FnMut(&Peer, &str) -> Reply,
    ) {
        let line = match done {
            Progress::Line(end) => std::str::from_utf8(&p.buf[..end]).ok(),
            _ => None,
        };
        match line {
            Some(line) => match answer(&p.peer, line.trim_end_matches('\r')) {
                Reply::Now(mut reply) => {
                    reply.push('\n');
                    let _ = (&p.stream).write_all(reply.as_bytes());
                    self.counters.answered += 1;
                }
                Reply::Later if self.awaiting.is_none() => self.awaiting = Some(p.stream),
                Reply::Later => {
                    let _ = (&p.stream).write_all(b"error busy\n");
                    self.counters.dropped += 1;
                }
            },
            None => {
                let _ = (&p.stream).write_all(b"error no request line\n");
                self.counters.dropped += 1;
            }
        }
    }
}

impl ControlSocket {
    /// Answers the connection whose answer was deferred, if it is still there.
    pub fn reply_later(&mut self, reply: &str) {
        if let Some(stream) = self.awaiting.take() {
            let _ = (&stream).write_all(format!("{reply}\n").as_bytes());
            self.counters.answered += 1;
        }
    }
}

/// Where a connection's request line stands.
enum Progress {
    Waiting,
    /// The line ends at this offset.
    Line(usize),
    /// Closed, too long, too slow, or an error: no line will come.
    Failed,
}

impl Pending {
    /// Reads what has arrived.
    fn progress(&mut self, now: Instant) -> Progress {
        match self.stream.read(&mut self.buf[self.len..]) {
            Ok(0) => Progress::Failed,
            Ok(n) => {
                let from = self.len;
                self.len += n;
                match memchr::memchr(b'\n', &self.buf[from..self.len]) {
                    Some(i) => Progress::Line(from + i),
                    None if self.len == MAX_LINE => Progress::Failed,
                    None => Progress::Waiting,
                }
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                if now >= self.deadline {
                    Progress::Failed
                } else {
                    Progress::Waiting
                }
            }
            Err(_) => Progress::Failed,
        }
    }
}

impl Drop for ControlSocket {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Who is on the other end of `s`, as the kernel says.
fn peer_of(s: &UnixStream) -> io::Result<Peer> {
    let fd = s.as_raw_fd();
    let mut cred = libc::ucred {
        pid: 0,
        uid: 0,
        gid: 0,
    };
    let mut len = std::mem::size_of::<libc::ucred>() as libc::socklen_t;
    // SAFETY: getsockopt writes at most `len` bytes into `cred`.
    let rc = unsafe {
        libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_PEERCRED,
            (&mut cred as *mut libc::ucred).cast(),
            &mut len,
        )
    };
    if rc != 0 {
        return Err(io::Error::last_os_error());
    }
    let mut groups = [0 as libc::gid_t; 64];
    let mut glen = std::mem::size_of_val(&groups) as libc::socklen_t;
    // SAFETY: as above, into `groups`.
    let rc = unsafe {
        libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            SO_PEERGROUPS,
            groups.as_mut_ptr().cast(),
            &mut glen,
        )
    };
    // More than 64 supplementary groups (ERANGE) or an old kernel: the primary group only.
    let n = if rc == 0 {
        glen as usize / std::mem::size_of::<libc::gid_t>()
    } else {
        0
    };
    Ok(Peer {
        pid: cred.pid,
        uid: cred.uid,
        gid: cred.gid,
        groups: groups[..n.min(groups.len())].to_vec(),
    })
}

pub use rollwatch_ipc::control_client::{ClientError, request};

#[cfg(test)]
mod tests {
    use super::*;

    fn path(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("rw-ctl-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d.join("control.sock")
    }

    /// Polls until `f` returns true or a second passes.
    #[test]
    fn a_deferred_answer_reaches_its_client_after_the_poll() {
        let d = std::env::temp_dir().join(format!("rw-cs-later-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let p = d.join("control.sock");
        let mut s = ControlSocket::bind(&p).unwrap();
        let client = {
            let p = p.clone();
            std::thread::spawn(move || request(&p, "set sprayer", Duration::from_secs(5)))
        };
        let mut asked = false;
        poll_until(&mut s, |s| {
            s.poll(Instant::now(), |_, _| {
                asked = true;
                Reply::Later
            });
            asked
        });
        // The loop goes on; the answer comes when the choice is stored.
        std::thread::sleep(Duration::from_millis(100));
        assert!(!client.is_finished(), "answered before the reply");
        s.reply_later("ok sprayer");
        assert_eq!(client.join().unwrap().unwrap(), "ok sprayer");
        assert_eq!(s.counters.answered, 1);
        let _ = std::fs::remove_dir_all(&d);
    }

    fn poll_until(s: &mut ControlSocket, mut f: impl FnMut(&mut ControlSocket) -> bool) {
        let end = Instant::now() + Duration::from_secs(2);
        while Instant::now() < end && !f(s) {
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    #[test]
    fn answers_a_line_with_the_peers_credentials() {
        let p = path("answer");
        let mut s = ControlSocket::bind(&p).unwrap();
        let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o666);
        let client = {
            let p = p.clone();
            std::thread::spawn(move || request(&p, "set sprayer", Duration::from_secs(2)))
        };
        let mut seen = None;
        poll_until(&mut s, |s| {
            s.poll(Instant::now(), |peer, line| {
                seen = Some((peer.clone(), line.to_string()));
                Reply::Now("ok sprayer".into())
            });
            seen.is_some()
        });
        let (peer, line) = seen.expect("a request");
        assert_eq!(line, "set sprayer");
        assert_eq!(peer.pid, std::process::id() as i32);
        assert_eq!(peer.uid, unsafe { libc::geteuid() });
        assert_eq!(client.join().unwrap().unwrap(), "ok sprayer");
        assert_eq!(s.counters.answered, 1);
    }

    #[test]
    fn a_silent_connection_is_closed_after_the_timeout_and_counted() {
        let p = path("silent");
        let mut s = ControlSocket::bind(&p).unwrap();
        let _c = UnixStream::connect(&p).unwrap();
        let t0 = Instant::now();
        s.poll(t0, |_, _| unreachable!());
        assert_eq!(s.pending.len(), 1);
        s.poll(t0 + LINE_TIMEOUT, |_, _| unreachable!());
        assert_eq!(s.pending.len(), 0);
        assert_eq!(s.counters.dropped, 1);
    }

    #[test]
    fn a_flood_of_silent_connections_is_bounded_and_the_excess_closed() {
        let p = path("flood");
        let mut s = ControlSocket::bind(&p).unwrap();
        let conns: Vec<_> = (0..40).map(|_| UnixStream::connect(&p).unwrap()).collect();
        let t = Instant::now();
        for _ in 0..20 {
            s.poll(t, |_, _| unreachable!());
            assert!(s.pending.len() <= MAX_PENDING);
        }
        assert_eq!(s.pending.len(), MAX_PENDING);
        assert_eq!(s.counters.dropped, 40 - MAX_PENDING as u64);
        drop(conns);
    }

    #[test]
    fn a_stale_socket_is_replaced_and_a_live_one_is_not() {
        let p = path("stale");
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        // What a killed daemon leaves: the socket file, nobody listening.
        drop(UnixListener::bind(&p).unwrap());
        assert!(p.exists());
        let first = ControlSocket::bind(&p).unwrap();
        assert!(matches!(ControlSocket::bind(&p), Err(BindError::InUse(_))));
        drop(first);
        assert!(!p.exists(), "removed on drop");
        std::fs::write(&p, "not a socket").unwrap();
        assert!(matches!(ControlSocket::bind(&p), Err(BindError::Other(_))));
    }
}
