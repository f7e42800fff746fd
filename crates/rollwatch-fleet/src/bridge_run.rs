//! `rollwatch-fleet`'s bridge, the adapter around [`crate::bridge::Bridge`]: the daemon's
//! iceoryx2 services in (the client's checks applied), the black box's directory listed
//! once a second, and Zenoh out — statuses (lossy), the journal (reliable), the
//! liveliness token, and the queryables. One thread reads the daemon; Zenoh runs on its
//! own threads and a link thread opens the session: a link that is down or slow costs
//! the reading nothing, and nothing at all to the daemon (a subscriber that falls
//! behind loses its own oldest samples in iceoryx2; the publisher never waits).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use zenoh::Wait;
use zenoh::qos::CongestionControl;

use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::clock::{monotonic_ns, wall_ns};
use rollwatch_ipc::feed::{DaemonFeed, Judged, Verdict};

use crate::bridge::{Bridge, EventSeen, Seen};
use crate::journal_file::JournalFile;
use crate::keys::TractorKeys;
use crate::link::{self, TlsFiles};
use crate::wire::{self, EventListing, JournalEntry};

/// Why the bridge stopped.
#[derive(Debug)]
pub enum BridgeError {
    /// `[fleet]` is missing or wrong.
    Config(String),
    /// iceoryx2 (the daemon's side) could not be set up.
    Ipc(String),
}

impl std::fmt::Display for BridgeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BridgeError::Config(m) | BridgeError::Ipc(m) => f.write_str(m),
        }
    }
}

/// The Zenoh side once the session is open.
struct Link {
    session: zenoh::Session,
    status: zenoh::pubsub::Publisher<'static>,
    journal: zenoh::pubsub::Publisher<'static>,
    _alive: zenoh::liveliness::LivelinessToken,
    journal_q: zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
    envelope_q: zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
    events_q: zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
}

impl Link {
    fn declare(session: zenoh::Session, keys: &TractorKeys) -> Result<Link, String> {
        let e = |what: &str, err: zenoh::Error| format!("{what}: {err}");
        let status = session
            .declare_publisher(keys.status())
            .congestion_control(CongestionControl::Drop)
            .wait()
            .map_err(|x| e("status publisher", x))?;
        // Not Block: a slow link must not stop the reading either (the daemon's samples
        // would overflow the subscriber). An entry dropped in congestion is asked for
        // by its sequence, which every status carries.
        let journal = session
            .declare_publisher(keys.journal())
            .congestion_control(CongestionControl::Drop)
            .wait()
            .map_err(|x| e("journal publisher", x))?;
        let alive = session
            .liveliness()
            .declare_token(keys.alive())
            .wait()
            .map_err(|x| e("liveliness token", x))?;
        let journal_q = session
            .declare_queryable(keys.journal())
            .wait()
            .map_err(|x| e("journal queryable", x))?;
        let envelope_q = session
            .declare_queryable(keys.envelope())
            .wait()
            .map_err(|x| e("envelope queryable", x))?;
        let events_q = session
            .declare_queryable(format!("{}/**", keys.events()))
            .wait()
            .map_err(|x| e("events queryable", x))?;
        Ok(Link {
            session,
            status,
            journal,
            _alive: alive,
            journal_q,
            envelope_q,
            events_q,
        })
    }
}

/// The counters the bridge logs when it stops (and `--json` status lines could carry).
#[derive(Debug, Default, Clone, Copy)]
pub struct BridgeCounters {
    pub statuses_sent: u64,
    pub entries_sent: u64,
    pub queries_answered: u64,
    /// Puts Zenoh refused (counted; the journal keeps the entries for a query).
    pub put_errors: u64,
    /// Entries the journal file could not take (held in memory still).
    pub journal_write_errors: u64,
    /// Daemon samples the bridge missed (a gap in the sequence it passed over).
    pub samples_missed: u64,
}

/// The daemon's state directory under systemd (rollwatchd.service's StateDirectory=).
const DAEMON_STATE_DIRECTORY: &str = "/var/lib/rollwatch";

/// Where the journal is kept: this unit's state directory (rollwatch-fleet.service's
/// StateDirectory=, $STATE_DIRECTORY), else `fleet-journal` in `[daemon] state_dir`.
fn journal_path(cfg: &VehicleConfig) -> Option<PathBuf> {
    std::env::var_os("STATE_DIRECTORY")
        .map(|d| PathBuf::from(d).join("journal"))
        .or_else(|| {
            cfg.daemon
                .state_dir
                .as_ref()
                .map(|d| d.join("fleet-journal"))
        })
}

fn fleet_settings(
    cfg: &VehicleConfig,
) -> Result<&rollwatch_core::daemon_settings::FleetSettings, BridgeError> {
    let f = &cfg.daemon.fleet;
    if !f.configured {
        return Err(BridgeError::Config(
            "the configuration has no [fleet] table (fleet, tractor, endpoints: docs/fleet.md)"
                .into(),
        ));
    }
    Ok(f)
}

/// A number for this run of the bridge: its journal's sequence restarts with it.
fn new_boot() -> u64 {
    let mut b = [0u8; 8];
    if std::fs::File::open("/dev/urandom")
        .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut b))
        .is_err()
    {
        b = (wall_ns() as u64 ^ (u64::from(std::process::id()) << 40)).to_le_bytes();
    }
    u64::from_le_bytes(b) >> 1
}

/// The event files of `dir`, with their trigger (from the name, `ID-UNIX-TRIGGER.rwev`).
fn list_events(dir: &std::path::Path) -> Vec<EventSeen> {
    rollwatch_io::event_file::list(dir)
        .into_iter()
        .map(|l| EventSeen {
            id: l.id,
            trigger: l
                .path
                .file_stem()
                .and_then(|s| s.to_str())
                .and_then(|s| s.splitn(3, '-').nth(2))
                .unwrap_or("unknown")
                .to_string(),
            bytes: l.bytes,
            locked: l.locked,
        })
        .collect()
}

/// Runs the bridge until SIGTERM/SIGINT (`rollwatch_io::stop_signal`).
pub fn run(cfg: &VehicleConfig, stale_ms: u64) -> Result<BridgeCounters, BridgeError> {
    let stop = Arc::new(AtomicBool::new(false));
    let f = fleet_settings(cfg)?;
    let keys = TractorKeys::new(&f.fleet, &f.tractor);
    let ice = rollwatch_ipc::services::iceoryx2_config(&cfg.daemon)
        .map_err(|e| BridgeError::Ipc(e.to_string()))?;
    let node = rollwatch_ipc::services::client_node(&ice, SignalHandlingMode::Disabled)
        .map_err(|e| BridgeError::Ipc(e.to_string()))?;
    let names: Vec<String> = cfg.implements.iter().map(|i| i.name.clone()).collect();
    let (mut journal_file, mut bridge) = match journal_path(cfg) {
        Some(p) => {
            let (file, journal) =
                JournalFile::open(&p, crate::journal::JOURNAL_CAPACITY, new_boot())
                    .map_err(BridgeError::Config)?;
            tracing::info!(
                file = %p.display(),
                boot = journal.boot(),
                newest = journal.newest_seq(),
                "journal"
            );
            (
                Some(file),
                Bridge::with_journal(journal, f.status_hz, &names),
            )
        }
        None => {
            tracing::warn!(
                "no state directory ([daemon] state_dir or systemd's StateDirectory=): the journal is kept in memory only, lost if the bridge restarts"
            );
            (None, Bridge::new(new_boot(), f.status_hz, &names))
        }
    };
    // The daemon's black box: its unit's state directory, not this one's.
    let events_dir: Option<PathBuf> = rollwatch_io::event_file::events_dir(
        &cfg.daemon,
        Some(PathBuf::from(DAEMON_STATE_DIRECTORY)),
    );
    let tls = TlsFiles::of(f);
    let link_cfg = link::connecting(f.mode, &f.endpoints, &tls);
    tls.check().map_err(|e| BridgeError::Config(e.0))?;
    link::check(&link_cfg).map_err(|e| BridgeError::Config(e.0))?;
    let opened = link::open_in_background(link_cfg, Duration::from_secs(1), stop.clone());
    let mut link: Option<Link> = None;
    let mut feed = DaemonFeed::new(node, &cfg.daemon, stale_ms, monotonic_ns);
    let mut judged_now: Vec<Judged> = Vec::with_capacity(64);
    let mut last_scan = Instant::now() - Duration::from_secs(1);
    let mut counters = BridgeCounters::default();
    tracing::info!(key = %keys.status(), "fleet bridge started");
    while !rollwatch_io::stop_signal::stop_requested() {
        if link.is_none()
            && let Ok(s) = opened.try_recv()
        {
            match Link::declare(s, &keys) {
                Ok(l) => {
                    tracing::info!("fleet link open");
                    link = Some(l);
                }
                Err(e) => return Err(BridgeError::Config(format!("fleet link: {e}"))),
            }
        }
        judged_now.clear();
        let alive = feed.poll(Duration::from_millis(100), &mut judged_now);
        counters.samples_missed = feed.samples_missed;
        let mut out: Vec<(Vec<JournalEntry>, Option<wire::TractorStatus>)> =
            judged_now.iter().map(|j| judged(&mut bridge, j)).collect();
        if let Some(dir) = &events_dir
            && last_scan.elapsed() >= Duration::from_secs(1)
        {
            last_scan = Instant::now();
            let entries = bridge.on_events(&list_events(dir), wall_ns() / 1_000_000);
            out.push((entries, None));
        }
        // On the disk before anything goes out.
        for e in out.iter().flat_map(|(entries, _)| entries) {
            if let Some(jf) = &mut journal_file
                && let Err(err) = jf.append(e, bridge.journal())
            {
                counters.journal_write_errors += 1;
                tracing::error!("journal: {err} (the entry is held in memory)");
            }
        }
        if let Some(l) = &link {
            for (entries, status) in out {
                for e in entries {
                    match l.journal.put(wire::encode(&e)).wait() {
                        Ok(()) => counters.entries_sent += 1,
                        Err(_) => counters.put_errors += 1,
                    }
                }
                if let Some(s) = status {
                    match l.status.put(wire::encode(&s)).wait() {
                        Ok(()) => counters.statuses_sent += 1,
                        Err(_) => counters.put_errors += 1,
                    }
                }
            }
            counters.queries_answered +=
                answer_queries(l, &keys, &bridge, feed.envelope(), events_dir.as_deref());
        }
        if !alive {
            break;
        }
    }
    stop.store(true, Ordering::Relaxed);
    if let Some(l) = link {
        let _ = l.session.close().wait();
    }
    tracing::info!(?counters, "fleet bridge stopped");
    Ok(counters)
}

/// The bridge fed one of the feed's verdicts.
fn judged(bridge: &mut Bridge, j: &Judged) -> (Vec<JournalEntry>, Option<wire::TractorStatus>) {
    let unix_ms = wall_ns() / 1_000_000;
    match &j.verdict {
        Verdict::Believed(s) => bridge.on_status(Seen::Believed(s), j.now_mono_ns, unix_ms),
        Verdict::NotBelieved { why, last } => {
            let why = why.words();
            bridge.on_status(
                Seen::NotBelieved {
                    why: &why,
                    last: last.as_ref(),
                },
                j.now_mono_ns,
                unix_ms,
            )
        }
    }
}

/// Answers what was asked since the last turn; how many.
fn answer_queries(
    l: &Link,
    keys: &TractorKeys,
    bridge: &Bridge,
    envelope: Option<&[u8]>,
    events_dir: Option<&std::path::Path>,
) -> u64 {
    let mut n = 0;
    while let Ok(Some(q)) = l.journal_q.try_recv() {
        let since = q
            .parameters()
            .get("since")
            .and_then(|s| s.parse::<u64>().ok())
            .unwrap_or(1);
        let _ = q
            .reply(keys.journal(), wire::encode(&bridge.journal().since(since)))
            .wait();
        n += 1;
    }
    while let Ok(Some(q)) = l.envelope_q.try_recv() {
        let _ = match envelope {
            Some(b) => q.reply(keys.envelope(), b.to_vec()).wait(),
            None => q.reply_err("no envelope from rollwatchd yet").wait(),
        };
        n += 1;
    }
    while let Ok(Some(q)) = l.events_q.try_recv() {
        let key = q.key_expr().as_str().to_string();
        let Some(dir) = events_dir else {
            let _ = q.reply_err("this tractor has no event recorder").wait();
            continue;
        };
        let listed = list_events(dir);
        let tail = key.strip_prefix(&keys.events()).unwrap_or("");
        let _ = if tail.is_empty() || tail == "/**" {
            let list: Vec<EventListing> = listed
                .iter()
                .map(|e| EventListing {
                    id: e.id,
                    trigger: e.trigger.clone(),
                    bytes: e.bytes,
                    locked: e.locked,
                })
                .collect();
            q.reply(keys.events(), wire::encode(&list)).wait()
        } else {
            match tail
                .trim_start_matches('/')
                .parse::<u64>()
                .ok()
                .and_then(|id| {
                    let p = rollwatch_io::event_file::list(dir)
                        .into_iter()
                        .find(|e| e.id == id)?;
                    std::fs::read(&p.path).ok().map(|b| (id, b))
                }) {
                Some((id, bytes)) => q.reply(keys.event(id), bytes).wait(),
                None => q
                    .reply_err(format!("no event {tail:?} on this tractor"))
                    .wait(),
            }
        };
        n += 1;
    }
    n
}
