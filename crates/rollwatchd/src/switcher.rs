//! The daemon's side of implement switching: requests from the control socket decided
//! by `switching`'s rules, the choice stored by a thread of its own (`state_file`) before
//! it takes effect, and the answer sent once it is stored; the implement to start with.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use crate::control_socket::{ControlSocket, Reply};
use crate::state_file::StateFile;
use crate::switching::{Decision, Peer, SwitchPolicy};
use rollwatch_core::pipeline::Pipeline;
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::clock::{monotonic_ns, wall_ns};
use rollwatch_ipc::services::{Services, event_id};

/// Refused or denied switch requests are logged at most once per this interval (the rest
/// are counted, and the count logged with the next one).
pub(crate) const CONTROL_LOG_EVERY: Duration = Duration::from_secs(1);

/// Switches, and what became of the requests, for `rollwatch status`.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct SwitchCounters {
    pub(crate) switches: u64,
    pub(crate) denied: u64,
    pub(crate) refused: u64,
    pub(crate) last: Option<(u32, i32, i64)>,
}

/// The state the control socket's requests act on.
pub(crate) struct Switcher<'a> {
    pub(crate) cfg: &'a VehicleConfig,
    pub(crate) policy: SwitchPolicy,
    pub(crate) state: Option<StateFile>,
    /// Where the choice is stored: a thread of its own, so the frame loop never waits
    /// for a disk (two fsyncs took 24–100 ms, once ~400 ms, on a busy test machine, and
    /// held every status that long).
    pub(crate) store: Option<StoreThread>,
    /// The switch whose choice is being stored: applied, and answered, once it is.
    pub(crate) in_flight: Option<InFlight>,
    pub(crate) counters: SwitchCounters,
    pub(crate) last_log: Option<Instant>,
    pub(crate) unlogged: u64,
}

/// The state-file writer: a choice in, whether it is stored out.
pub(crate) struct StoreThread {
    pub(crate) jobs: std::sync::mpsc::Sender<(String, Peer, i64)>,
    pub(crate) done: std::sync::mpsc::Receiver<std::io::Result<()>>,
}

impl StoreThread {
    pub(crate) fn spawn(state: StateFile) -> StoreThread {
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
pub(crate) struct InFlight {
    pub(crate) to: usize,
    pub(crate) name: String,
    pub(crate) peer: Peer,
}

impl Switcher<'_> {
    /// Logs a refused or denied request, rate-limited.
    pub(crate) fn log_refusal(&mut self, peer: &Peer, what: &str, why: &str) {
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
    pub(crate) fn answer(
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
    pub(crate) fn decide(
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
    pub(crate) fn apply(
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
        if let Err(e) = services.send_envelope(&pipeline.drawn_envelope().to_cbor()) {
            tracing::warn!(error = %e, "envelope not republished");
        }
        let _ = services
            .notifier
            .notify_with_custom_event_id(EventId::new(event_id::IMPLEMENT_SWITCHED));
        format!("ok {name}")
    }

    /// The switch being stored, when the writer has done: applied and answered "ok", or
    /// refused with the reason it could not be stored. Never waits.
    pub(crate) fn poll_store(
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

pub(crate) fn implement_name(cfg: &VehicleConfig, index: usize) -> &str {
    match index {
        0 => "none",
        i => cfg.implements.get(i - 1).map_or("?", |m| m.name.as_str()),
    }
}

/// The active implement at start: the stored choice when it names a configured
/// implement, else the configuration's `active_implement`.
pub(crate) fn starting_implement(cfg: &VehicleConfig, state: Option<&StateFile>) -> usize {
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
