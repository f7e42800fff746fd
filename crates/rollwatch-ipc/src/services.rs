//! rollwatchd's iceoryx2 side: the configuration every participant must share, the node,
//! and the services, each made for exactly one writer — one status publisher, one
//! notifier, one envelope publisher, one control server — so no other process can
//! publish beside the daemon (iceoryx2 refuses the second port).
//!
//! A service is created, or taken over only when it is what a dead rollwatchd left: a
//! subscriber (the display) keeps a service alive after its creator died, and the
//! restarted daemon must publish on it again. Taken over means: the same settings,
//! admitting one writer, and no writer alive on it. Anything else — a live writer (a
//! second daemon), a service made for several writers (not made by rollwatchd) — is
//! refused, and the daemon does not start.

use std::os::unix::fs::MetadataExt;
use std::path::Path as FsPath;

use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeCreateError;
use iceoryx2::service::builder::request_response::RequestResponseCreateError;
use iceoryx2::service::port_factory::server::ServerCreateError;

use crate::control::{ControlRequest, ControlResponse};
use crate::daemon_settings::DaemonSettings;
use crate::status::{STATUS_TYPE_NAME, StabilityStatus};

/// Why the services could not be set up.
#[derive(Debug, Clone, PartialEq)]
pub enum ServiceError {
    /// Another live process writes on one of rollwatchd's services.
    AlreadyRunning(String),
    /// A service of rollwatchd's name that rollwatchd did not make.
    Foreign(String),
    /// iceoryx2 itself failed (its files, permissions, configuration).
    Ipc(String),
    /// The `[daemon]` settings name a prefix or root path iceoryx2 cannot use.
    Settings(String),
    /// A live process that is not rollwatchd holds one of rollwatchd's services: not
    /// another daemon (which would be permanent), but something to wait out.
    Squatted(String),
}

impl std::fmt::Display for ServiceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ServiceError::AlreadyRunning(m)
            | ServiceError::Foreign(m)
            | ServiceError::Ipc(m)
            | ServiceError::Settings(m)
            | ServiceError::Squatted(m) => f.write_str(m),
        }
    }
}

/// Why a client of the services (a display, `watch`, `status`) got nothing it can use.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientError {
    /// The settings or iceoryx2 itself.
    Service(ServiceError),
    /// No rollwatchd publishes or answers (waited as long as the client said).
    NoDaemon(String),
    /// It is there, but what came is not believed, or came too late.
    Failed(String),
}

impl From<ServiceError> for ClientError {
    fn from(e: ServiceError) -> Self {
        ClientError::Service(e)
    }
}

impl std::fmt::Display for ClientError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ClientError::Service(e) => e.fmt(f),
            ClientError::NoDaemon(m) | ClientError::Failed(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for ClientError {}

/// The iceoryx2 configuration for these settings: iceoryx2's defaults (not a file found
/// by search: every participant must agree), with the configured prefix and root path.
/// The root path is the configured one, else [`root_path::default_root_path`]
/// (rollwatch's own, never the shared /tmp/iceoryx2).
pub fn iceoryx2_config(s: &DaemonSettings) -> Result<Config, ServiceError> {
    let mut c = Config::default();
    if let Some(p) = &s.iceoryx2_prefix {
        c.global.prefix = FileName::new(p.as_bytes()).map_err(|e| {
            ServiceError::Settings(format!("[daemon] iceoryx2_prefix {p:?}: {e:?}"))
        })?;
    }
    let r = s
        .iceoryx2_root_path
        .clone()
        .unwrap_or_else(crate::root_path::default_root_path);
    let r = if r.ends_with('/') { r } else { format!("{r}/") };
    c.global
        .set_root_path(&iceoryx2::prelude::Path::new(r.as_bytes()).map_err(|e| {
            ServiceError::Settings(format!("[daemon] iceoryx2_root_path {r:?}: {e:?}"))
        })?);
    Ok(c)
}

/// The root path is fit for rollwatch's files ([`root_path::check`], made if missing),
/// and its file systems are not full.
fn root_path_fit(cfg: &Config) -> Result<(), ServiceError> {
    let root = cfg.global.root_path().to_string();
    if let Some(full) = crate::root_path::full_file_system(&root) {
        return Err(ServiceError::Ipc(full));
    }
    crate::root_path::check(&root, true).map_err(ServiceError::Ipc)
}

/// A client's node on `cfg` (a display, `watch`, `rollwatch status`): the root path
/// checked as the daemon checks it, so a client never reads services another user could
/// have made.
pub fn client_node(
    cfg: &Config,
    signals: SignalHandlingMode,
) -> Result<Node<ipc::Service>, ServiceError> {
    root_path_fit(cfg)?;
    NodeBuilder::new()
        .config(cfg)
        .signal_handling_mode(signals)
        .create::<ipc::Service>()
        .map_err(|e| ServiceError::Ipc(format!("iceoryx2 node: {e:?}")))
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

/// A node on `cfg`, without iceoryx2's signal handling. When iceoryx2 cannot make one,
/// the error says which of its files or directories blocks it and who owns them.
pub fn node(cfg: &Config) -> Result<Node<ipc::Service>, ServiceError> {
    root_path_fit(cfg)?;
    NodeBuilder::new()
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| ServiceError::Ipc(diagnose_node_failure(cfg, &format!("{e:?}"))))
}

/// Why iceoryx2 could not make a node, as far as its files tell: a directory of its root
/// path this user cannot write (another user made it first), or its management file in
/// /dev/shm, which every local user can write — and so damage or plant.
fn diagnose_node_failure(cfg: &Config, error: &str) -> String {
    let prefix = cfg.global.prefix.to_string();
    let root = cfg.global.root_path().to_string();
    let uid = unsafe { libc::geteuid() };
    let mut m = format!("iceoryx2 cannot create a node ({error})");
    if let Some(full) = crate::root_path::full_file_system(&root) {
        return format!("{m}: {full}");
    }
    let mut explained = false;
    for dir in [
        root.clone(),
        format!("{root}nodes"),
        format!("{root}services"),
    ] {
        let p = FsPath::new(&dir);
        if p.exists() && !writable(p) {
            m.push_str(&format!(
                "; its directory {} is not writable by this user (uid {uid}): remove it, or \
                 give it to this user; the systemd units give rollwatch directories of its own",
                describe_file(p)
            ));
            explained = true;
        }
    }
    for f in management_files(FsPath::new("/dev/shm"), &prefix) {
        let blocked = !writable(FsPath::new(&f));
        if blocked || !explained {
            m.push_str(&format!(
                "; its management file {} {}: stop every program of iceoryx2 prefix \
                 \"{prefix}\", remove the file (as root or its owner), and run rollwatch under \
                 its systemd units, which give it a /dev/shm of its own",
                describe_file(FsPath::new(&f)),
                if blocked {
                    format!("is not writable by this user (uid {uid})")
                } else {
                    "may be damaged or planted (every local user can write it in a shared \
                     /dev/shm)"
                        .to_string()
                }
            ));
            explained = true;
        }
    }
    if !explained {
        m.push_str(&format!(
            "; no management file of prefix \"{prefix}\" in /dev/shm and the root path {root} \
             is writable"
        ));
    }
    m
}

fn writable(p: &FsPath) -> bool {
    let Ok(c) = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()) else {
        return false;
    };
    // SAFETY: a NUL-terminated path.
    unsafe { libc::access(c.as_ptr(), libc::W_OK) == 0 }
}

/// "PATH (owner uid N (name), mode 0NNN, N bytes)".
fn describe_file(path: &FsPath) -> String {
    match std::fs::symlink_metadata(path) {
        Ok(m) => format!(
            "{} (owner uid {}{}, mode {:04o}, {} bytes)",
            path.display(),
            m.uid(),
            crate::root_path::user_name(m.uid()).map_or(String::new(), |n| format!(" ({n})")),
            m.mode() & 0o7777,
            m.len()
        ),
        Err(err) => format!("{} ({err})", path.display()),
    }
}

/// The paths of iceoryx2's global management files of `prefix` in `dir`.
pub fn management_files(dir: &FsPath, prefix: &str) -> Vec<String> {
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            name.starts_with(prefix) && name.ends_with(".global_mgmt")
        })
        .map(|e| e.path().display().to_string())
        .collect()
}

/// Warns when others can reach rollwatch's iceoryx2 files: a /dev/shm every local user
/// may write (the systemd units give rollwatch its own). A root path another user could
/// change is not warned about but refused ([`node`]).
pub fn warn_if_shared() {
    if let Ok(m) = std::fs::metadata("/dev/shm") {
        if m.mode() & 0o002 != 0 {
            tracing::warn!(
                "iceoryx2's shared memory is in a /dev/shm that every local user can write: any \
                 of them can disturb or stop rollwatch (docs/daemon.md, \"Trust model\"); the \
                 systemd units give rollwatchd and the display a /dev/shm of their own"
            );
        }
    }
}

/// The status service's port factory, as the clients open it.
pub type StatusService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, StatusSample, ()>;

/// What the process behind publisher `from` of the status service is: rollwatchd, with
/// its pid and start time (what its samples must name), or the pid of something else (0:
/// no such publisher). For [`crate::guard::Guard::publisher_is`].
pub fn status_publisher(service: &StatusService, from: u128) -> crate::guard::PublisherIdentity {
    let mut node = None;
    service.dynamic_config().list_publishers(|p| {
        if p.publisher_id.value() == from {
            node = Some(p.node_id);
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    let pid = node.as_ref().map_or(0, pid_of);
    crate::process::is_rollwatchd(pid)
        .map(|p| (pid, p.start_ticks))
        .map_err(|_| pid)
}

/// The status as iceoryx2 carries it: the core's [`StabilityStatus`] (plain data that
/// knows nothing of iceoryx2) under its versioned type name, [`STATUS_TYPE_NAME`]. The
/// same bytes, size and alignment: what C, C++ and Python subscribers open.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(transparent)]
pub struct StatusSample(pub StabilityStatus);

// SAFETY: `StabilityStatus` is `#[repr(C)]`, numbers only (no pointer, reference or
// handle), with explicit padding; `StatusSample` is that layout (`repr(transparent)`).
// The type name is the one the C header and the Python mirror use.
unsafe impl ZeroCopySend for StatusSample {
    unsafe fn type_name() -> &'static str {
        STATUS_TYPE_NAME
    }
}

impl std::ops::Deref for StatusSample {
    type Target = StabilityStatus;
    fn deref(&self) -> &StabilityStatus {
        &self.0
    }
}

type StatusPublisher = iceoryx2::port::publisher::Publisher<ipc::Service, StatusSample, ()>;
type EnvelopePublisher = iceoryx2::port::publisher::Publisher<ipc::Service, [u8], ()>;
type ControlServer =
    iceoryx2::port::server::Server<ipc::Service, ControlRequest, (), ControlResponse, ()>;

/// Event ids on the status service's event: every sample wakes the listeners.
pub mod event_id {
    /// A sample, same level as the previous one.
    pub const SAMPLE: usize = 0;
    /// A sample whose level differs from the previous one.
    pub const LEVEL_CHANGED: usize = 1;
    /// The active implement (and so the envelope) was switched.
    pub const IMPLEMENT_SWITCHED: usize = 2;
}

/// The daemon's ports, one writer each.
pub struct Services {
    pub status: StatusPublisher,
    pub notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    pub envelope: EnvelopePublisher,
    pub control: ControlServer,
}

fn service_name(name: &str) -> Result<ServiceName, ServiceError> {
    name.try_into()
        .map_err(|e| ServiceError::Ipc(format!("service name {name:?}: {e:?}")))
}

/// Who holds a service: how many writers it admits and the pids of the live ones.
struct Holders {
    max_writers: usize,
    pids: Vec<i32>,
}

fn pid_of(id: &iceoryx2::identifiers::UniqueNodeId) -> i32 {
    id.pid::<ipc::Service>().map_or(0, |p| p.value())
}

fn describe(pid: i32) -> String {
    let comm = std::fs::read_to_string(format!("/proc/{pid}/comm")).unwrap_or_default();
    let comm = comm.trim();
    if comm.is_empty() {
        format!("pid {pid}")
    } else {
        format!("pid {pid} ({comm})")
    }
}

/// Opening an existing service of rollwatchd's name failed: when its settings differ from
/// rollwatchd's (types, buffer sizes, port counts — the `Incompatible…` and
/// `DoesNotSupport…` errors of each messaging pattern), another program made it.
fn open_failure(name: &str, e: &dyn std::fmt::Debug, prefix: &str) -> ServiceError {
    let why = format!("{e:?}");
    if why.starts_with("Incompatible") || why.starts_with("DoesNotSupport") {
        ServiceError::Foreign(format!(
            "the iceoryx2 service {name} exists with other settings than rollwatchd's ({why}): \
             another program made it (prefix \"{prefix}\"); refusing to start beside it"
        ))
    } else {
        ServiceError::Ipc(format!("iceoryx2 service {name}: {why}"))
    }
}

/// A service of ours that already exists may be taken over only if it admits one writer
/// and none is alive on it.
fn check_takeover(name: &str, what: &str, h: Holders, prefix: &str) -> Result<(), ServiceError> {
    if h.max_writers != 1 {
        return Err(ServiceError::Foreign(format!(
            "the iceoryx2 service {name} exists and admits {} {what}s: rollwatchd makes it for \
             one, so another program made it (prefix \"{prefix}\"); refusing to start beside it",
            h.max_writers
        )));
    }
    if let Some(pid) = h.pids.first() {
        // Only rollwatchd is "another rollwatchd": any other process of this user could
        // have made the service first, and its word is not taken.
        if let Err(what_it_is) = crate::process::is_rollwatchd(*pid) {
            return Err(ServiceError::Squatted(format!(
                "the {what} of {name} (iceoryx2 prefix \"{prefix}\") is {what_it_is}, which is \
                 not rollwatchd: a process of this user made rollwatch's service first; stop \
                 it (clients show its samples as FAULT, foreign publisher); this daemon exits \
                 to be started again"
            )));
        }
        return Err(ServiceError::AlreadyRunning(format!(
            "another rollwatchd is already running: {} is the {what} of {name} (iceoryx2 \
             prefix \"{prefix}\"); stop it first, or give this instance its own [daemon] \
             iceoryx2_prefix",
            describe(*pid)
        )));
    }
    Ok(())
}

/// What a failed `create()` says about the service.
enum Exists {
    /// It exists: see whether it may be taken over.
    Yes,
    /// Another process is creating it right now: another rollwatchd starting.
    BeingCreated,
    /// Something else went wrong.
    No,
}

fn raced(name: &str, what: &str, prefix: &str) -> ServiceError {
    ServiceError::AlreadyRunning(format!(
        "another rollwatchd is already running: it took the {what} of {name} while this one \
         started (iceoryx2 prefix \"{prefix}\")"
    ))
}

/// Creates a service, or takes over the one a dead instance left: `create` and `open`
/// with rollwatchd's settings, `exists` reads `create`'s error, `holders` says who writes
/// on an existing one. `what` names the writer port ("publisher", "notifier", …).
fn claim<S, CE: std::fmt::Debug, OE: std::fmt::Debug>(
    name: &str,
    what: &str,
    prefix: &str,
    create: impl FnOnce() -> Result<S, CE>,
    exists: impl FnOnce(&CE) -> Exists,
    open: impl FnOnce() -> Result<S, OE>,
    holders: impl FnOnce(&S) -> Holders,
) -> Result<S, ServiceError> {
    let e = match create() {
        Ok(v) => return Ok(v),
        Err(e) => e,
    };
    match exists(&e) {
        Exists::Yes => {
            let v = open().map_err(|e| open_failure(name, &e, prefix))?;
            check_takeover(name, what, holders(&v), prefix)?;
            tracing::info!(
                service = name,
                "iceoryx2 service taken over from a dead instance (its subscribers kept it)"
            );
            Ok(v)
        }
        Exists::BeingCreated => Err(raced(name, what, prefix)),
        Exists::No => Err(ServiceError::Ipc(format!("iceoryx2 service {name}: {e:?}"))),
    }
}

/// The pids of the nodes of some ports, from their node ids.
fn pids<'a>(ids: impl IntoIterator<Item = &'a iceoryx2::identifiers::UniqueNodeId>) -> Vec<i32> {
    ids.into_iter().map(pid_of).collect()
}

impl Services {
    /// Creates (or takes over from a dead instance) the status, event, envelope and
    /// control services, each with its one writer; `envelope_len` sizes the envelope
    /// publisher's first loan.
    pub fn open(
        node: &Node<ipc::Service>,
        s: &DaemonSettings,
        envelope_len: usize,
    ) -> Result<Services, ServiceError> {
        let prefix = node.config().global.prefix.to_string();
        let port_err = |what: &str, e: &dyn std::fmt::Debug| {
            ServiceError::Ipc(format!("iceoryx2 {what}: {e:?}"))
        };

        let status_name = service_name(&s.status_service)?;
        let status_builder = || {
            node.service_builder(&status_name)
                .publish_subscribe::<StatusSample>()
                .history_size(1)
                .subscriber_max_buffer_size(16)
                .max_subscribers(16)
                .max_publishers(1)
                .enable_safe_overflow(true)
        };
        let pubsub_exists = |e: &PublishSubscribeCreateError| match e {
            PublishSubscribeCreateError::AlreadyExists => Exists::Yes,
            PublishSubscribeCreateError::IsBeingCreatedByAnotherInstance => Exists::BeingCreated,
            _ => Exists::No,
        };
        let status_service = claim(
            &s.status_service,
            "publisher",
            &prefix,
            || status_builder().create(),
            pubsub_exists,
            || status_builder().open(),
            |v| {
                let mut ids = vec![];
                v.dynamic_config().list_publishers(|p| {
                    ids.push(p.node_id);
                    CallbackProgression::Continue
                });
                Holders {
                    max_writers: v.static_config().max_publishers(),
                    pids: pids(&ids),
                }
            },
        )?;
        let status = status_service
            .publisher_builder()
            .create()
            .map_err(|e| match e {
                PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    raced(&s.status_service, "publisher", &prefix)
                }
                e => port_err("status publisher", &e),
            })?;

        let event_builder = || node.service_builder(&status_name).event().max_notifiers(1);
        let event_service = claim(
            &s.status_service,
            "notifier",
            &prefix,
            || event_builder().create(),
            |e| match e {
                EventCreateError::AlreadyExists => Exists::Yes,
                EventCreateError::IsBeingCreatedByAnotherInstance => Exists::BeingCreated,
                _ => Exists::No,
            },
            || event_builder().open(),
            |v| {
                let mut ids = vec![];
                v.dynamic_config().list_notifiers(|n| {
                    ids.push(n.node_id);
                    CallbackProgression::Continue
                });
                Holders {
                    max_writers: v.static_config().max_notifiers(),
                    pids: pids(&ids),
                }
            },
        )?;
        let notifier = event_service
            .notifier_builder()
            .create()
            .map_err(|e| match e {
                NotifierCreateError::ExceedsMaxSupportedNotifiers => {
                    raced(&s.status_service, "notifier", &prefix)
                }
                e => port_err("notifier", &e),
            })?;

        let envelope_name = service_name(&s.envelope_service)?;
        let envelope_builder = || {
            node.service_builder(&envelope_name)
                .publish_subscribe::<[u8]>()
                .history_size(1)
                .subscriber_max_buffer_size(1)
                .max_publishers(1)
        };
        let envelope_service = claim(
            &s.envelope_service,
            "publisher",
            &prefix,
            || envelope_builder().create(),
            pubsub_exists,
            || envelope_builder().open(),
            |v| {
                let mut ids = vec![];
                v.dynamic_config().list_publishers(|p| {
                    ids.push(p.node_id);
                    CallbackProgression::Continue
                });
                Holders {
                    max_writers: v.static_config().max_publishers(),
                    pids: pids(&ids),
                }
            },
        )?;
        let envelope = envelope_service
            .publisher_builder()
            .initial_max_slice_len(envelope_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| match e {
                PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    raced(&s.envelope_service, "publisher", &prefix)
                }
                e => port_err("envelope publisher", &e),
            })?;

        let control_name = service_name(&s.control_service)?;
        let control_builder = || {
            node.service_builder(&control_name)
                .request_response::<ControlRequest, ControlResponse>()
                .max_servers(1)
        };
        let control_service = claim(
            &s.control_service,
            "server",
            &prefix,
            || control_builder().create(),
            |e| match e {
                RequestResponseCreateError::AlreadyExists => Exists::Yes,
                RequestResponseCreateError::IsBeingCreatedByAnotherInstance => Exists::BeingCreated,
                _ => Exists::No,
            },
            || control_builder().open(),
            |v| {
                let mut ids = vec![];
                v.dynamic_config().list_servers(|p| {
                    ids.push(p.node_id);
                    CallbackProgression::Continue
                });
                Holders {
                    max_writers: v.static_config().max_servers(),
                    pids: pids(&ids),
                }
            },
        )?;
        let control = control_service
            .server_builder()
            .create()
            .map_err(|e| match e {
                ServerCreateError::ExceedsMaxSupportedServers => {
                    raced(&s.control_service, "server", &prefix)
                }
                e => port_err("control server", &e),
            })?;
        Ok(Services {
            status,
            notifier,
            envelope,
            control,
        })
    }

    /// Sends an envelope blob to the envelope service's subscribers (history 1).
    pub fn send_envelope(&self, blob: &[u8]) -> Result<(), ServiceError> {
        let s = self
            .envelope
            .loan_slice_uninit(blob.len())
            .map_err(|e| ServiceError::Ipc(format!("envelope loan: {e:?}")))?;
        s.write_from_slice(blob)
            .send()
            .map_err(|e| ServiceError::Ipc(format!("envelope send: {e:?}")))?;
        Ok(())
    }
}
