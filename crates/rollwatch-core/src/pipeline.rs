//! The per-frame core the daemon, the offline replay and the tests all drive: frame →
//! input stage → estimator → monitor → status sample. Pure: frames carry their time,
//! `handle_timeout(now)` passes "now" in and `poll_timeout()` says when it wants it; nothing allocates per frame. Same input, same statuses — which is
//! why an offline replay of the daemon's own recording reproduces its output exactly.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;
use alloc::sync::Arc;
use alloc::vec::Vec;

use core::time::Duration;

use crate::alarm::{Alarm, AlarmState};
use crate::can::frame::Frame;
use crate::can::input::InputState;
use crate::can::input::{InputCounters, MAX_SENSORS, SensorCounters, SensorInput};
use crate::can::profile::SensorProfile;
use crate::envelope::{Envelope, ImplementEnvelope, KnownState};
use crate::estimator::{Estimator, EstimatorConfig};
use crate::monitor::MonitorState;
use crate::monitor::{Level, Monitor, MonitorConfig};
use crate::overturn::OverturnDetector;
use crate::position::PositionTrack;
use crate::status::{StabilityStatus, daemon_flags};
use crate::time::Timestamp;
use crate::tyre_roll::TyreRoll;
use crate::vehicle::{ModelKind, VehicleConfig};

/// The resolution of the implement state a drawn envelope is sent for, %.
pub const DRAWN_STATE_STEP_PCT: f64 = 2.0;

/// What one step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    pub status: StabilityStatus,
    /// The time it was judged at (the frame's, or the "now" of a heartbeat): what an
    /// event file records, so a replay judges the heartbeat at the same instant.
    pub t_ns: i64,
    /// The level differs from the previous sample's.
    pub level_changed: bool,
    /// The overturn alarm's countdown ran out with this sample: raise it (once).
    pub alarm_raised: bool,
}

/// Everything a pipeline has measured and decided, apart from what its configuration
/// gives it (envelopes, mountings, tyre roll tables, thresholds): with the same
/// configuration, a pipeline restored from it makes the statuses the original would have,
/// to the bit. The event recorder keeps one a second, so `rollwatch events replay`
/// can start inside a drive. A copy: taking one does not allocate.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PipelineState {
    /// The active implement's envelope index (0 the bare tractor).
    pub implement: usize,
    input: InputState,
    estimator: Estimator,
    monitor: MonitorState,
    pub sequence: u64,
    last_frame_t_ns: i64,
    last_level: Option<Level>,
    bus_down: bool,
    due: Option<Timestamp>,
    position: PositionTrack,
    overturn: OverturnDetector,
    alarm: Alarm,
}

/// Why a state could not be restored.
#[derive(Debug, Clone, PartialEq)]
pub enum RestoreError {
    /// Not a state this build writes (its CBOR does not decode).
    Undecodable(alloc::string::String),
    /// It names an implement this pipeline does not hold.
    NoSuchImplement(usize),
    /// Values no pipeline could have (a hostile or mismatched file).
    Inconsistent(&'static str),
}

impl core::fmt::Display for RestoreError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RestoreError::Undecodable(e) => write!(f, "the pipeline state does not decode: {e}"),
            RestoreError::NoSuchImplement(i) => write!(
                f,
                "the pipeline state names implement {i}, which this configuration does not have"
            ),
            RestoreError::Inconsistent(why) => write!(f, "the pipeline state is impossible: {why}"),
        }
    }
}

impl PipelineState {
    /// Its bytes (CBOR, field names kept: a reader can say what is in it). Allocates:
    /// made off the frame path (the event recorder's thread).
    pub fn to_cbor(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(8 * 1024);
        // Writing into a Vec cannot fail; every field serialises.
        let _ = ciborium::into_writer(self, &mut out);
        out
    }

    pub fn from_cbor(bytes: &[u8]) -> Result<PipelineState, RestoreError> {
        ciborium::from_reader(bytes).map_err(|e| RestoreError::Undecodable(alloc::format!("{e}")))
    }
}

/// Its stages are private: callers drive it with frames and timeouts and read what it
/// exposes below, so what the core does is decided here, not by the daemon's loop.
pub struct Pipeline {
    input: SensorInput,
    estimator: Estimator,
    monitor: Monitor,
    model: ModelKind,
    sequence: u64,
    last_frame_t_ns: i64,
    last_level: Option<Level>,
    bus_down: bool,
    /// A status at least every this long of the pipeline's time (`[daemon]
    /// heartbeat_ms`).
    heartbeat: Duration,
    /// When the next heartbeat is due: a heartbeat after the last status; `None` until
    /// the first frame or timeout starts the schedule.
    due: Option<Timestamp>,
    /// The tyre roll of each envelope the monitor holds (same order), generated at start.
    tyre_roll: Vec<Option<Arc<TyreRoll>>>,
    /// The envelope index of `tyre_roll[0]`.
    tyre_roll_first: usize,
    /// The `implement_id` of each envelope it holds (same order as `tyre_roll`).
    implement_ids: Vec<u32>,
    /// The newest position of the `position` sensors.
    position: PositionTrack,
    overturn: OverturnDetector,
    alarm: Alarm,
}

impl Pipeline {
    /// `envelopes`: index 0 the bare tractor, then one per `[[implement]]`, in order
    /// (`envelope::implement_envelopes`).
    pub fn new(
        cfg: &VehicleConfig,
        model: ModelKind,
        envelopes: Vec<ImplementEnvelope>,
        active: usize,
    ) -> Pipeline {
        let count = envelopes.len();
        let monitor = Monitor::new(MonitorConfig::default(), envelopes, active);
        Pipeline::with_monitor(cfg, model, monitor, 0, count)
    }

    /// `first`, `count`: the envelope indices the monitor holds.
    fn with_monitor(
        cfg: &VehicleConfig,
        model: ModelKind,
        monitor: Monitor,
        first: usize,
        count: usize,
    ) -> Pipeline {
        let tyre_roll: Vec<_> = (first..first + count)
            .map(|i| TyreRoll::for_envelope(cfg, i).map(Arc::new))
            .collect();
        let implement_ids = (first..first + count)
            .map(|i| {
                let name = i.checked_sub(1).and_then(|k| cfg.implements.get(k));
                crate::status::implement_id(name.map(|imp| imp.name.as_str()))
            })
            .collect();
        let estimator_cfg = EstimatorConfig {
            attitude_filter: cfg.estimator.attitude_filter,
            ..EstimatorConfig::default()
        };
        let mut estimator = Estimator::new(estimator_cfg, &cfg.sensors);
        estimator.set_tyre_roll(
            tyre_roll
                .get(monitor.active_index() - first)
                .cloned()
                .flatten(),
        );
        Pipeline {
            tyre_roll,
            tyre_roll_first: first,
            implement_ids,
            input: SensorInput::new(&cfg.sensors),
            estimator,
            monitor,
            model,
            sequence: 0,
            last_frame_t_ns: 0,
            last_level: None,
            bus_down: false,
            heartbeat: Duration::from_millis(cfg.daemon.heartbeat_ms),
            due: None,
            position: PositionTrack::default(),
            overturn: OverturnDetector::default(),
            alarm: Alarm::new(i64::from(cfg.daemon.alarm.countdown_s) * 1_000_000_000),
        }
    }

    /// A pipeline with only the envelope of implement `index` (an offline replay: it
    /// cannot switch implements, so the others are not generated).
    pub fn with_one_envelope(
        cfg: &VehicleConfig,
        model: ModelKind,
        envelope: ImplementEnvelope,
        index: usize,
    ) -> Pipeline {
        let monitor = Monitor::with_one(MonitorConfig::default(), envelope, index);
        Pipeline::with_monitor(cfg, model, monitor, index, 1)
    }

    /// What it has measured and decided (see [`PipelineState`]). No allocation.
    pub fn snapshot(&self) -> PipelineState {
        PipelineState {
            implement: self.active_implement(),
            input: self.input.live_state(),
            estimator: self.estimator.clone(),
            monitor: self.monitor.live_state(),
            sequence: self.sequence,
            last_frame_t_ns: self.last_frame_t_ns,
            last_level: self.last_level,
            bus_down: self.bus_down,
            due: self.due,
            position: self.position,
            overturn: self.overturn,
            alarm: self.alarm,
        }
    }

    /// Continues from a snapshot taken by a pipeline of the same configuration. On an
    /// error nothing it holds can be trusted: start again from a new pipeline.
    pub fn restore(&mut self, s: PipelineState) -> Result<(), RestoreError> {
        if !self.set_implement(s.implement) {
            return Err(RestoreError::NoSuchImplement(s.implement));
        }
        self.input
            .restore_live_state(&s.input)
            .map_err(RestoreError::Inconsistent)?;
        self.monitor
            .restore_live_state(s.monitor)
            .map_err(RestoreError::Inconsistent)?;
        if !s.estimator.is_consistent() {
            return Err(RestoreError::Inconsistent(
                "the estimator's windows have impossible counts",
            ));
        }
        self.estimator.restore_from(s.estimator);
        self.sequence = s.sequence;
        self.last_frame_t_ns = s.last_frame_t_ns;
        self.last_level = s.last_level;
        self.bus_down = s.bus_down;
        self.due = s.due;
        self.position = s.position;
        self.overturn = s.overturn;
        self.alarm = s.alarm;
        Ok(())
    }

    /// The bus went away (or came back): statuses say so, and while it is down the
    /// level is FAULT whatever the estimator still remembers.
    pub fn set_bus_down(&mut self, down: bool) {
        self.bus_down = down;
    }

    pub fn bus_down(&self) -> bool {
        self.bus_down
    }

    /// The active implement's envelope index (0 the bare tractor).
    pub fn active_implement(&self) -> usize {
        self.monitor.active_index()
    }

    /// Switches to the envelope of implement `index`; false if the pipeline holds none.
    pub fn set_implement(&mut self, index: usize) -> bool {
        let ok = self.monitor.set_active(index);
        if ok {
            let table = self.tyre_roll[index - self.tyre_roll_first].clone();
            self.estimator.set_tyre_roll(table);
        }
        ok
    }

    /// The envelope (or family) in use.
    pub fn active_envelope(&self) -> &ImplementEnvelope {
        self.monitor.active()
    }

    /// The active implement's state as a client draws it: the last assessment's, each
    /// part rounded to [`DRAWN_STATE_STEP_PCT`] (`Default` for a rigid implement). The
    /// daemon re-sends [`Pipeline::drawn_envelope`] when it changes.
    pub fn drawn_state(&self) -> KnownState {
        match self.monitor.active() {
            ImplementEnvelope::Rigid(_) => KnownState::default(),
            ImplementEnvelope::Stateful { .. } => {
                let s = self.monitor.state();
                let round = |p: f64| (p / DRAWN_STATE_STEP_PCT).round() * DRAWN_STATE_STEP_PCT;
                KnownState {
                    hitch_pct: s.hitch_pct.map(round),
                    fill_pct: s.fill_pct.map(round),
                }
            }
        }
    }

    /// The active implement's envelope at [`Pipeline::drawn_state`], for clients that
    /// draw it. Allocates for a stateful implement: after publishing, not per frame.
    pub fn drawn_envelope(&self) -> alloc::borrow::Cow<'_, Envelope> {
        self.monitor.active().envelope_at(self.drawn_state())
    }

    /// Each envelope it holds: its index (0 the bare tractor) and the hash of its inputs
    /// (for a stateful implement, of its drawn state's).
    pub fn envelope_hashes(&self) -> Vec<(usize, alloc::string::String)> {
        self.monitor
            .envelopes()
            .iter()
            .enumerate()
            .map(|(i, e)| {
                (
                    self.tyre_roll_first + i,
                    e.envelope_at(KnownState::default()).input_hash_hex(),
                )
            })
            .collect()
    }

    /// How many envelopes it holds (one per implement it can switch to).
    pub fn envelope_count(&self) -> usize {
        self.monitor.envelopes().len()
    }

    /// The kernel acceptance filters (id, mask) of the configured sensors.
    pub fn can_filters(&self) -> heapless::Vec<(u32, u32), MAX_SENSORS> {
        self.input.can_filters()
    }

    /// Where every frame went (each in exactly one bucket).
    pub fn counters(&self) -> InputCounters {
        self.input.counters
    }

    /// Conflicts begun (a second sender at a sensor's address), over every sensor.
    pub fn sensor_conflicts(&self) -> u64 {
        self.input.senders.iter().map(|w| w.conflicts).sum()
    }

    /// The configured sensors and each one's tallies, in configuration order.
    pub fn sensors(&self) -> impl Iterator<Item = (&SensorProfile, &SensorCounters)> {
        self.input.profiles().iter().zip(&self.input.per_sensor)
    }

    fn emit(&mut self, now_ns: i64, heartbeat: bool) -> Output {
        // A caller that did not call `after_publish` gets the same statuses.
        self.monitor.refresh_ring();
        let e = self.estimator.estimate(now_ns);
        let mut a = *self.monitor.assess(&e, now_ns);
        let mut extra = if heartbeat {
            daemon_flags::HEARTBEAT
        } else {
            0
        };
        if self.bus_down {
            extra |= daemon_flags::BUS_DOWN;
            a = Assessment::blind_like(&a);
        }
        if self.input.in_conflict(now_ns) {
            extra |= daemon_flags::SENSOR_CONFLICT;
        }
        let overturned = self.overturn.handle(now_ns, a.beta_deg, a.beta2_deg);
        if overturned {
            extra |= daemon_flags::OVERTURNED;
        }
        let alarm_raised = self.alarm.handle(now_ns, overturned);
        self.sequence += 1;
        let mut status = StabilityStatus::from_assessment(
            &a,
            self.model,
            e.terrain_age_ns,
            extra,
            self.sequence,
            self.last_frame_t_ns,
            0,
        );
        status.implement_id =
            self.implement_ids[self.monitor.active_index() - self.tyre_roll_first];
        let p = self.position.at(now_ns);
        status.latitude_deg = p.latitude_deg;
        status.longitude_deg = p.longitude_deg;
        status.position_age_ms = p.age_ms;
        status.position_method = p.method;
        status.alarm_state = self.alarm.state() as u8;
        status.alarm_remaining_ms = self.alarm.remaining_ms(now_ns);
        let level_changed = self.last_level != Some(a.level);
        self.last_level = Some(a.level);
        self.due = Some(Timestamp::from_ns(now_ns) + self.heartbeat);
        Output {
            status,
            t_ns: now_ns,
            level_changed,
            alarm_raised,
        }
    }

    /// One frame; a status when it produced a measurement.
    pub fn handle_frame(&mut self, f: &Frame) -> Option<Output> {
        let ms = self.input.handle_frame(f);
        if ms.is_empty() {
            // Nothing used yet: the heartbeats count from the first frame.
            self.due.get_or_insert(f.timestamp() + self.heartbeat);
            return None;
        }
        for m in &ms {
            self.estimator.handle_measurement(m);
            self.position.handle(m);
        }
        self.last_frame_t_ns = self.last_frame_t_ns.max(f.t_ns);
        Some(self.emit(f.t_ns, false))
    }

    /// A replayed log starts again (`--loop`): the estimator and the monitor forget the
    /// drive, so the jump from the log's end to its start is not taken for a real event
    /// (the end's speed falling to the start's read as a hard brake). Counters and the
    /// status sequence go on.
    pub fn restart(&mut self) {
        self.estimator.restart();
        self.monitor.restart();
        self.position.restart();
        self.overturn.restart();
        self.alarm.restart();
    }

    /// The operator cancels the overturn alarm (the display's key, `rollwatch alarm
    /// cancel`): true if a countdown or a raised alarm was cancelled. The next status
    /// says so.
    pub fn cancel_alarm(&mut self) -> bool {
        self.alarm.cancel()
    }

    /// Where the overturn alarm stands.
    pub fn alarm_state(&self) -> AlarmState {
        self.alarm.state()
    }

    /// Work that can wait until the status is out (a due refresh of the safe-heading
    /// ring): the daemon calls it after publishing, so it is not on the frame → status
    /// path. Whether and when it is called before the next step changes no status.
    pub fn after_publish(&mut self) {
        self.monitor.refresh_ring();
    }

    /// A status now, whatever the schedule (the bus went down, a log ended): a heartbeat
    /// judged at `now` (freshness, FAULT on stale input).
    pub fn handle_tick(&mut self, now: Timestamp) -> Output {
        self.emit(now.as_ns(), true)
    }

    /// When the pipeline next wants [`Pipeline::handle_timeout`]: the heartbeat due a
    /// heartbeat after the last status (`None` before the first frame or timeout). The
    /// one schedule of heartbeats, for the daemon and the offline replay alike.
    pub fn poll_timeout(&self) -> Option<Timestamp> {
        self.due
    }

    /// Time has reached `now` (the frames' time base): the heartbeat, judged at `now`, if
    /// one is due. The first call only starts the schedule. A clock that
    /// went back more than two heartbeats before the last status (a wall clock stepped
    /// back) gets a heartbeat at once and the schedule from then, so a step never
    /// silences the daemon; one that jumped ahead gets one heartbeat, not a burst. An
    /// offline replay calls it at each due time in turn, as a paced source's idle wake-ups
    /// do live.
    pub fn handle_timeout(&mut self, now: Timestamp) -> Option<Output> {
        let Some(due) = self.due else {
            self.due = Some(now + self.heartbeat);
            return None;
        };
        let went_back = now < due - self.heartbeat.saturating_mul(3);
        (now >= due || went_back).then(|| self.emit(now.as_ns(), true))
    }
}

use crate::monitor::Assessment;

impl Assessment {
    /// This assessment as FAULT with no values (bus down), keeping flags and envelope
    /// (not SETTLING: a bus that is down is a fault, whatever was settling).
    pub fn blind_like(a: &Assessment) -> Assessment {
        let mut b = Monitor::blind_assessment();
        b.t_ns = a.t_ns;
        b.flags = a.flags & !crate::estimator::flags::ATTITUDE_SETTLING;
        b.envelope = a.envelope;
        b
    }
}

#[cfg(test)]
mod state_tests {
    #[test]
    fn a_state_is_a_fixed_size_copy() {
        let n = core::mem::size_of::<super::PipelineState>();
        // 11 kB: the tyre roll table (18 kB) is shared, not in it; the event writer's
        // queue holds 8.
        assert!(n < 16 * 1024, "{n} bytes");
        std::println!("PipelineState: {n} bytes");
    }
}
