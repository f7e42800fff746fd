//! The daemon's run loop: the adapters around [`Pipeline`] joined on one thread — the
//! frame source (`rollwatch_io::source`), the iceoryx2 services
//! (`rollwatch_ipc::services`), the control socket (`control_socket`, decided by
//! `switcher`), the black box (`recorder`), systemd notification, the stop flag
//! (`signals`). The loop waits on the source until the pipeline's `poll_timeout`, hands
//! it every frame and every deadline, and publishes what comes out. No locks; the
//! per-frame path allocates nothing in our code (the iceoryx2 loan is its one known,
//! balanced allocation).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use crate::control_socket::{BindError, ControlSocket};
use crate::error::DaemonError;
use crate::event_writer::EventWriter;
use crate::realtime::apply_realtime;
use crate::recorder::Recorder;
use rollwatch_core::alarm::AlarmState;
use rollwatch_core::recorder::record::{Input, Record, Trigger, TriggerKind};
use rollwatch_io::event_file::{EventMeta, RecorderSettings};

use crate::signals::stop_requested;
use crate::state_file::StateFile;
use crate::switcher::{
    StoreThread, SwitchCounters, Switcher, group_id, implement_name, starting_implement,
};
use crate::switching::SwitchPolicy;
use rollwatch_core::can::frame::FrameKind;
use rollwatch_core::pipeline::{Output, Pipeline};
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::can::candump::IfaceName;
use rollwatch_io::clock::{monotonic_ns, wall_ns};
use rollwatch_io::config::DaemonSettings;
use rollwatch_ipc::control::{
    COMMAND_COUNTERS, COMMAND_LIST, ControlResponse, DaemonCounters, LatencyHistogram,
    RESULT_BAD_REQUEST, RESULT_OK,
};
use rollwatch_ipc::services::{Services, event_id};

pub use rollwatch_io::source::{Event, FrameSource, SourceSpec};

/// How often the frame loop looks after the watchdog, late joiners and control requests
/// while frames flow (an idle loop does it on every wake-up, at least every heartbeat).
pub(crate) const CHORES_EVERY: Duration = Duration::from_millis(10);
/// A stateful implement's drawn envelope is re-sent at most this often (a display's
/// drawing needs no more; each costs the loop ~140 µs).
const DRAWN_EVERY: Duration = Duration::from_millis(250);
/// How often the control socket and the read-only control requests are looked at.
pub(crate) const CONTROL_EVERY: Duration = Duration::from_millis(50);
/// Read-only control requests (iceoryx2) answered per pass; more wait for the next.
pub(crate) const CONTROL_REQUESTS_PER_PASS: usize = 8;
/// At most one implement switch per this interval.
pub(crate) const MIN_SWITCH_INTERVAL_NS: i64 = 1_000_000_000;
/// Options of one daemon run.
pub struct RunOptions {
    pub source: SourceSpec,
    /// Write every frame received (with its receive time) to this candump log: the
    /// black-box recording an offline replay reproduces exactly.
    pub record: Option<PathBuf>,
    /// Exit when a log source ends (tests, replays); a CAN source never ends.
    pub exit_at_end: bool,
}

/// Runs the daemon until SIGTERM/SIGINT (or the end of a log source).
pub fn run(
    cfg: &VehicleConfig,
    settings: &DaemonSettings,
    opts: RunOptions,
) -> Result<(), DaemonError> {
    let started = Instant::now();
    opts.source.check()?;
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
    for w in rollwatch_io::config::warnings(cfg) {
        tracing::warn!("{w}");
    }
    // Run anyway (blind, said in every status), but said at start too.
    for p in rollwatch_io::config::judging_problems(cfg) {
        tracing::error!("{p}");
    }
    let envelopes = rollwatch_core::envelope::implement_envelopes(cfg, cfg.model)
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
    let envelope_blob = pipeline.drawn_envelope().to_cbor();
    let mut drawn_state = pipeline.drawn_state();
    let mut last_drawn = Instant::now();

    let ice = rollwatch_ipc::services::iceoryx2_config(settings)?;
    rollwatch_ipc::services::warn_if_shared();
    clean_stale(&ice);
    let node = rollwatch_ipc::services::node(&ice)?;
    let services = Services::open(&node, settings, envelope_blob.len())?;
    services.send_envelope(&envelope_blob)?;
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
    let mut source = rollwatch_io::source::open(
        &opts.source,
        filters,
        heartbeat,
        settings.accept_local_frames,
    )?;
    if !source.is_up() {
        let iface = match &opts.source {
            SourceSpec::Can(i) => i.as_str(),
            _ => "the source",
        };
        tracing::warn!(
            iface,
            "CAN interface {iface} not available: publishing FAULT (bus down) and retrying"
        );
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
    let mut events = start_event_writer(cfg, settings, &pipeline);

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
    let mut alarm_counters = crate::alarm::AlarmCounters::default();
    let mut alarm_threads = Vec::new();
    let mut recorded_frame = None;
    let mut state_clock = rollwatch_core::recorder::state_clock::StateClock::default();

    // Who publishes: what a client checks against the service's one publisher.
    let (daemon_pid, daemon_start_ticks) = (
        std::process::id(),
        rollwatch_ipc::process::own_start_ticks(),
    );
    let publish = |out: &Output| -> Result<(), DaemonError> {
        let mut st = out.status;
        st.publish_t_ns = wall_ns();
        st.publish_mono_ns = monotonic_ns();
        st.daemon_pid = daemon_pid;
        st.daemon_start_ticks = daemon_start_ticks;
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
                    r.record(&f, source.frame_iface());
                }
                // The event recorder gets it after the status is out (off the frame →
                // status path).
                recorded_frame = Some(f);
                if f.kind != FrameKind::Error && pipeline.bus_down() && source.is_up() {
                    // Traffic again after a bus-off (the controller recovered without the
                    // link going down): the bus is back.
                    tracing::info!("CAN traffic again: bus up");
                    pipeline.set_bus_down(false);
                    record_input(events.as_mut(), f.t_ns, Input::BusDown(false));
                }
                pipeline.handle_frame(&f)
            }
            Event::Idle(_) => None,
            Event::Down(reason) => {
                tracing::warn!(%reason, "CAN down");
                bus_downs += 1;
                pipeline.set_bus_down(true);
                record_input(events.as_mut(), source.now().as_ns(), Input::BusDown(true));
                Some(pipeline.handle_tick(source.now()))
            }
            Event::Up => {
                tracing::info!("CAN up");
                pipeline.set_bus_down(false);
                record_input(events.as_mut(), source.now().as_ns(), Input::BusDown(false));
                None
            }
            Event::Restart => {
                tracing::info!("the log starts again: the estimator and the monitor restart");
                pipeline.restart();
                // No event spans the wrap: the log's end and its start are not one drive.
                if let Some(e) = events.as_mut() {
                    e.input(source.now().as_ns(), Input::Restart);
                    e.restart();
                }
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
        // A frame that made no status is recorded now (one that did, after its status).
        if out.is_none() {
            if let (Some(e), Some(f)) = (events.as_mut(), recorded_frame.take()) {
                e.push(Record::Frame(f));
            }
        }
        if let Some(o) = &out {
            publish(o)?;
            pipeline.after_publish();
            published += 1;
            if let Some(e) = events.as_mut() {
                if let Some(f) = recorded_frame.take() {
                    e.push(Record::Frame(f));
                }
                e.push(Record::Status {
                    t_ns: o.t_ns,
                    status: o.status,
                });
                // The pipeline's state once a second (a copy, no allocation): where
                // `rollwatch events replay` starts.
                if state_clock.due(o.t_ns) {
                    e.push_state(o.t_ns, pipeline.snapshot());
                }
            }
            speed_mps = o.status.speed_mps;
            if live && o.status.flags & rollwatch_core::status::daemon_flags::HEARTBEAT == 0 {
                latency.record(wall_ns() - o.status.frame_t_ns);
            }
            if o.alarm_raised {
                // The countdown ran out: call for help (off the loop).
                alarm_counters.raised += 1;
                tracing::error!(
                    latitude_deg = o.status.latitude_deg,
                    longitude_deg = o.status.longitude_deg,
                    position_age_ms = o.status.position_age_ms,
                    "OVERTURN ALARM RAISED"
                );
                alarm_threads.extend(crate::alarm::run_command(
                    &settings.alarm.command,
                    crate::alarm::event_json(cfg, &o.status, wall_ns()),
                ));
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
        // A stateful implement's hitch or fill moved (or became known or unknown): the
        // clients' drawing follows, from here, off the frame path (it allocates, and the
        // table and its blob take ~140 µs: at most every DRAWN_EVERY while it moves).
        if pipeline.drawn_state() != drawn_state && last_drawn.elapsed() >= DRAWN_EVERY {
            drawn_state = pipeline.drawn_state();
            last_drawn = Instant::now();
            if let Err(e) = services.send_envelope(&pipeline.drawn_envelope().to_cbor()) {
                tracing::warn!(error = %e, "envelope of the implement state not sent");
            }
        }
        // The control socket and the read-only requests: a person waits for them, not
        // the frames; every CONTROL_EVERY is soon enough and costs the loop little —
        // every chores pass while a backlog of connections lasts.
        // A switch whose choice the writer has stored since: applied and answered now.
        let before_control = (pipeline.active_implement(), pipeline.alarm_state());
        if let Some(sock) = control_socket.as_mut() {
            switcher.poll_store(sock, &mut pipeline, &services, speed_mps);
        }
        if !control_backlog && last_control.elapsed() < CONTROL_EVERY {
            record_control(events.as_mut(), &pipeline, before_control, source.now());
            continue;
        }
        last_control = Instant::now();
        if let Some(sock) = control_socket.as_mut() {
            control_backlog = sock.poll(Instant::now(), |peer, line| {
                if let Some(text) = line
                    .strip_prefix("mark")
                    .filter(|t| t.is_empty() || t.starts_with(' '))
                {
                    return mark(
                        peer,
                        text.trim(),
                        &switcher.policy,
                        events.as_mut(),
                        source.now(),
                    );
                }
                if line.trim() == "alarm cancel" {
                    crate::alarm::answer_cancel(
                        peer,
                        &switcher.policy,
                        &mut pipeline,
                        &mut alarm_counters,
                    )
                } else {
                    switcher.answer(peer, line, &mut pipeline, &services, speed_mps)
                }
            });
        }
        record_control(events.as_mut(), &pipeline, before_control, source.now());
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
            c.conflict_frames = ic.conflict;
            c.fast_packet_parts = ic.fast_packet_parts;
            c.fast_packet_dropped = ic.fast_packet_dropped;
            c.alarms_raised = alarm_counters.raised;
            c.alarm_cancels = alarm_counters.cancelled;
            c.alarm_cancels_refused = alarm_counters.cancel_refused;
            if let Some(e) = &events {
                use std::sync::atomic::Ordering::Relaxed;
                let s = &e.shared;
                c.recorder_on = 1;
                c.events_written = s.events_written.load(Relaxed);
                c.event_write_errors = s.write_errors.load(Relaxed);
                c.events_lost = s.events_lost.load(Relaxed);
                c.events_deleted = s.events_deleted.load(Relaxed);
                c.event_records_dropped = e.dropped;
                c.event_ring_bytes = s.ring_bytes.load(Relaxed);
                c.events_pre_window_short = s.pre_window_short.load(Relaxed);
                c.events_over_budget = u64::from(s.over_budget.load(Relaxed));
            }
            c.sensor_conflicts = pipeline.sensor_conflicts();
            c.bad_log_lines = source.bad_lines();
            c.local_frames = source.local_frames();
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
    // The open event ends here, its file synced.
    if let Some(e) = events {
        e.stop();
    }
    // A call for help under way is not cut short (each is bounded: killed after 60 s).
    for t in alarm_threads {
        let _ = t.join();
    }
    match recorder {
        Some(r) => r.finish(),
        None => Ok(()),
    }
}

/// The event recorder's thread, when there is somewhere to write: `[recorder] dir`, else
/// `events` in the state directory. Its ring is allocated here, at start.
fn start_event_writer(
    cfg: &VehicleConfig,
    settings: &DaemonSettings,
    pipeline: &Pipeline,
) -> Option<EventWriter> {
    let r = &settings.recorder;
    if !r.enabled {
        return None;
    }
    let Some(dir) = rollwatch_io::event_file::events_dir(
        settings,
        rollwatch_io::event_file::daemon_state_directory(),
    ) else {
        tracing::warn!(
            "no event recorder: no directory for its files ([recorder] dir, [daemon] state_dir or systemd's StateDirectory=)"
        );
        return None;
    };
    let meta = EventMeta::of(cfg, pipeline);
    let rs = RecorderSettings::of(r, dir.clone());
    match EventWriter::start(rs, meta, &pipeline.snapshot()) {
        Ok(w) => {
            tracing::info!(
                dir = %dir.display(),
                ring_bytes = w.shared.ring_bytes.load(std::sync::atomic::Ordering::Relaxed),
                pre_s = r.pre_s,
                post_s = r.post_s,
                "event recorder on"
            );
            Some(w)
        }
        Err(e) => {
            tracing::warn!(error = %e, "no event recorder: its thread could not start");
            None
        }
    }
}

/// What the pipeline was told that is not a frame, into the event recorder: a replay of
/// the event tells it the same.
fn record_input(events: Option<&mut EventWriter>, t_ns: i64, input: Input) {
    if let Some(e) = events {
        e.input(t_ns, input);
    }
}

/// What the control socket did to the pipeline since `before` (the implement switched,
/// the alarm cancelled), as inputs.
fn record_control(
    events: Option<&mut EventWriter>,
    pipeline: &Pipeline,
    before: (usize, AlarmState),
    now: rollwatch_core::time::Timestamp,
) {
    let Some(e) = events else {
        return;
    };
    if pipeline.active_implement() != before.0 {
        e.input(
            now.as_ns(),
            Input::Implement(pipeline.active_implement() as u8),
        );
    }
    if pipeline.alarm_state() == AlarmState::Cancelled && before.1 != AlarmState::Cancelled {
        e.input(now.as_ns(), Input::CancelAlarm);
    }
}

/// "mark TEXT" on the control socket: root, the admin group and the display's user may.
fn mark(
    peer: &crate::switching::Peer,
    text: &str,
    policy: &crate::switching::SwitchPolicy,
    events: Option<&mut EventWriter>,
    now: rollwatch_core::time::Timestamp,
) -> crate::control_socket::Reply {
    use crate::control_socket::Reply;
    // SAFETY: geteuid has no failure mode and touches no memory.
    let own = unsafe { libc::geteuid() };
    if !crate::alarm::may_cancel(peer, policy, own) {
        return Reply::Now(
            "denied only root, the admin group and the display's user may mark".into(),
        );
    }
    let Some(e) = events else {
        return Reply::Now("refused the event recorder is off".into());
    };
    tracing::info!(uid = peer.uid, pid = peer.pid, text, "event marked");
    e.push(Record::Trigger(Trigger::new(
        TriggerKind::Mark,
        now.as_ns(),
        text,
    )));
    Reply::Now("ok marked".into())
}

/// Removes the iceoryx2 resources dead earlier instances left, so their services can be
/// created or taken over.
pub(crate) fn clean_stale(ice: &Config) {
    rollwatch_ipc::services::clean_stale_nodes(ice);
}
