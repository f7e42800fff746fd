//! The stability monitor: an [`Estimate`] and the active envelope in, margins, time to
//! limit, safe headings and a warning level out. Pure; the caller's loop is
//! `handle_estimate(e, now)` per new estimate and `handle_timeout(now)` when nothing
//! arrives, then read [`Monitor::assessment`]. No allocation per call.
//!
//! Judged by the worse of two readings: the effective one (β_eff against β1(σ_eff)) and
//! the terrain one (β against β1(σ)). Centripetal force can hold the tractor up in a turn
//! on a slope and vanish within a fraction of a second as the steering unwinds; a monitor
//! that trusts that relief warns too late.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;
use alloc::vec;
use alloc::vec::Vec;

use crate::envelope::{ImplementEnvelope, KnownState};
use crate::estimator::{Estimate, flags};
use crate::vehicle::HitchSide;

/// Warning levels, in increasing order of danger; `Fault` and `Settling` stand apart:
/// the monitor is blind and says so — because a source was lost (FAULT) or because the
/// attitude is not known yet (SETTLING: start-up, a restart, the IMU back after a gap).
/// Neither is ever OK.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
#[repr(u8)]
pub enum Level {
    Ok = 0,
    Caution = 1,
    Warning = 2,
    Danger = 3,
    Fault = 4,
    Settling = 5,
}

impl Level {
    /// Every level, in the order of their numbers.
    pub const ALL: [Level; 6] = [
        Level::Ok,
        Level::Caution,
        Level::Warning,
        Level::Danger,
        Level::Fault,
        Level::Settling,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Level::Ok => "OK",
            Level::Caution => "CAUTION",
            Level::Warning => "WARNING",
            Level::Danger => "DANGER",
            Level::Fault => "FAULT",
            Level::Settling => "SETTLING",
        }
    }

    /// The level of a published number (anything unknown is FAULT).
    pub fn from_u8(v: u8) -> Level {
        Level::ALL
            .get(usize::from(v))
            .copied()
            .unwrap_or(Level::Fault)
    }

    /// No slope is known: FAULT or SETTLING (no margins, never OK).
    pub fn is_blind(self) -> bool {
        matches!(self, Level::Fault | Level::Settling)
    }
}

/// Thresholds (architecture-guide defaults: conservative, since operators misjudge tilt
/// by ±4–5°).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorConfig {
    /// Ratio β/β1 at or above which each level is entered: CAUTION, WARNING, DANGER.
    pub ratio: [f64; 3],
    /// First-wheel margin (deg) at or below which CAUTION and WARNING are entered.
    pub margin_deg: [f64; 2],
    /// Time to limit (s) at or below which DANGER is entered …
    pub danger_time_to_limit_s: f64,
    /// … once the first-wheel margin is at most this (deg): a quick but small change far
    /// from the limit (the onset of a turn on level ground) is not a danger.
    pub danger_time_to_limit_margin_deg: f64,
    /// Lowering needs the ratio this much below, the margin this much above, and the
    /// time to limit this factor above the threshold …
    pub hysteresis_ratio: f64,
    pub hysteresis_margin_deg: f64,
    pub hysteresis_time_factor: f64,
    /// … for this long.
    pub hold_ns: i64,
    /// Time constant of the margin-rate low-pass, s.
    pub rate_tau_s: f64,
    /// A margin closing slower than this (deg/s) is not closing.
    pub min_closing_dps: f64,
}

impl Default for MonitorConfig {
    fn default() -> Self {
        MonitorConfig {
            ratio: [0.6, 0.8, 0.95],
            margin_deg: [10.0, 5.0],
            danger_time_to_limit_s: 1.5,
            danger_time_to_limit_margin_deg: 10.0,
            hysteresis_ratio: 0.05,
            hysteresis_margin_deg: 1.0,
            hysteresis_time_factor: 1.5,
            hold_ns: 2_000_000_000,
            rate_tau_s: 0.3,
            min_closing_dps: 0.05,
        }
    }
}

/// Number of heading sectors of the safe-heading ring (5° each).
pub const SECTORS: usize = 72;

/// What the monitor says at one instant. Everything the level depends on is here.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Assessment {
    pub t_ns: i64,
    pub level: Level,
    /// The level the values alone would give, before hysteresis.
    pub raw_level: Level,
    pub beta_deg: f64,
    pub sigma_deg: f64,
    pub beta_eff_deg: f64,
    pub sigma_eff_deg: f64,
    /// Envelope at σ_eff.
    pub beta1_deg: f64,
    pub beta2_deg: f64,
    /// The worse (smaller) of the effective and terrain margins, deg.
    pub margin1_deg: f64,
    pub margin2_deg: f64,
    /// The worse (larger) of β_eff/β1(σ_eff) and β/β1(σ).
    pub ratio: f64,
    pub ratio_eff: f64,
    pub ratio_terrain: f64,
    /// Seconds until margin1 reaches zero at the current closing rate; NaN when not
    /// closing.
    pub time_to_limit_s: f64,
    /// Bit k set: turning k·5° clockwise from the current heading (sector centres at
    /// k·5°, k = 0..71) would put the tractor at WARNING or worse on this terrain.
    pub unsafe_sectors: u128,
    pub heading_deg: f64,
    pub aspect_deg: f64,
    pub speed_mps: f64,
    pub yaw_rate_dps: f64,
    /// The hitch position (the active implement's hitch, else the rear one) and the
    /// payload fill the envelope was looked up at, %; NaN when unknown.
    pub hitch_pct: f64,
    pub fill_pct: f64,
    /// The tyre roll taken out of the body's attitude (deg); NaN when not corrected.
    pub tyre_roll_deg: f64,
    /// Estimator flags, and the monitor's own (HITCH_UNKNOWN, FILL_UNKNOWN).
    pub flags: u32,
    /// Index of the active envelope.
    pub envelope: u8,
}

impl Assessment {
    /// No slope: SETTLING when the estimator says it is settling, else FAULT.
    fn blind(t_ns: i64, flags: u32, envelope: u8) -> Assessment {
        let nan = f64::NAN;
        let level = if flags & flags::ATTITUDE_SETTLING != 0 {
            Level::Settling
        } else {
            Level::Fault
        };
        Assessment {
            t_ns,
            level,
            raw_level: level,
            beta_deg: nan,
            sigma_deg: nan,
            beta_eff_deg: nan,
            sigma_eff_deg: nan,
            beta1_deg: nan,
            beta2_deg: nan,
            margin1_deg: nan,
            margin2_deg: nan,
            ratio: nan,
            ratio_eff: nan,
            ratio_terrain: nan,
            time_to_limit_s: nan,
            unsafe_sectors: 0,
            heading_deg: nan,
            aspect_deg: nan,
            speed_mps: nan,
            yaw_rate_dps: nan,
            hitch_pct: nan,
            fill_pct: nan,
            tyre_roll_deg: nan,
            flags,
            envelope,
        }
    }
}

/// The monitor.
#[derive(Debug, Clone)]
pub struct Monitor {
    cfg: MonitorConfig,
    envelopes: Vec<ImplementEnvelope>,
    /// The implement index of `envelopes[0]`: 0 when it holds every implement's, the
    /// active one's when it holds only that ([`Monitor::with_one`]).
    first: usize,
    /// Position in `envelopes`.
    active: usize,
    live: MonitorState,
}

/// What the monitor has measured and decided (a pipeline snapshot holds it; the
/// envelopes and thresholds are the configuration's).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MonitorState {
    current: Assessment,
    /// Since when the relaxed level has been below the current one.
    lower_since_ns: Option<i64>,
    rate_dps: f64,
    prev_margin: Option<(i64, f64)>,
    sectors_t_ns: Option<i64>,
    /// The safe-heading ring last computed, and whether it belongs to this episode (no
    /// blind spell or implement switch since).
    ring: u128,
    ring_valid: bool,
    /// A refresh that [`Monitor::assess`] left for [`Monitor::refresh_ring`].
    pending_ring: Option<PendingRing>,
    /// What the last assessment knew of the active implement's state.
    state: KnownState,
}

/// What a deferred safe-heading ring is computed from: the terrain and envelope of the
/// assessment that found the refresh due.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct PendingRing {
    beta_deg: f64,
    sigma_deg: f64,
    envelope: usize,
    state: KnownState,
}

/// The safe-heading ring is recomputed at most this often (display rate).
const SECTORS_REFRESH_NS: i64 = 100_000_000;

/// The level that a ratio, a first-wheel margin and a time to limit imply, without
/// hysteresis (what the truth of a simulation is judged by).
pub fn level_for(cfg: &MonitorConfig, ratio: f64, margin_deg: f64, time_to_limit_s: f64) -> Level {
    level_of(cfg, ratio, margin_deg, time_to_limit_s, false)
}

fn level_of(cfg: &MonitorConfig, ratio: f64, margin: f64, ttl: f64, relax: bool) -> Level {
    let (dr, dm, ft) = if relax {
        (
            cfg.hysteresis_ratio,
            cfg.hysteresis_margin_deg,
            cfg.hysteresis_time_factor,
        )
    } else {
        (0.0, 0.0, 1.0)
    };
    let ttl_danger = ttl <= cfg.danger_time_to_limit_s * ft
        && margin <= cfg.danger_time_to_limit_margin_deg + dm;
    if ratio >= cfg.ratio[2] - dr || ttl_danger {
        Level::Danger
    } else if ratio >= cfg.ratio[1] - dr || margin <= cfg.margin_deg[1] + dm {
        Level::Warning
    } else if ratio >= cfg.ratio[0] - dr || margin <= cfg.margin_deg[0] + dm {
        Level::Caution
    } else {
        Level::Ok
    }
}

impl Monitor {
    /// `envelopes`: one per implement configuration, precomputed at start-up; `active`
    /// indexes it. Panics on an empty list (a monitor without an envelope is a bug).
    pub fn new(cfg: MonitorConfig, envelopes: Vec<ImplementEnvelope>, active: usize) -> Monitor {
        assert!(
            !envelopes.is_empty(),
            "the monitor needs at least one envelope"
        );
        let active = active.min(envelopes.len() - 1);
        Monitor {
            cfg,
            envelopes,
            first: 0,
            active,
            live: MonitorState {
                current: Assessment::blind(0, flags::NO_TERRAIN, active as u8),
                lower_since_ns: None,
                rate_dps: 0.0,
                prev_margin: None,
                sectors_t_ns: None,
                ring: 0,
                ring_valid: false,
                pending_ring: None,
                state: KnownState::default(),
            },
        }
    }

    /// What it has measured and decided, for a snapshot (a copy: no allocation).
    pub fn live_state(&self) -> MonitorState {
        self.live
    }

    /// Takes a snapshot's state (the active implement is set apart, by
    /// [`Monitor::set_active`]). Refused when it names an envelope this monitor does not
    /// hold (a state from another configuration, or a hostile file).
    pub fn restore_live_state(&mut self, live: MonitorState) -> Result<(), &'static str> {
        if live
            .pending_ring
            .is_some_and(|p| p.envelope >= self.envelopes.len())
        {
            return Err("the monitor's pending ring names an envelope it does not hold");
        }
        self.live = live;
        Ok(())
    }

    /// A monitor that holds only the envelope of implement `index` (an offline replay,
    /// which cannot switch: the others are not generated). Its statuses name `index`.
    pub fn with_one(cfg: MonitorConfig, envelope: ImplementEnvelope, index: usize) -> Monitor {
        let mut m = Monitor::new(cfg, vec![envelope], 0);
        m.first = index;
        m.live.current = Assessment::blind(0, flags::NO_TERRAIN, index as u8);
        m
    }

    /// Forgets the drive so far (a replayed drive starting again): levels, hold times,
    /// rates and the ring as new; the same envelopes and active implement.
    pub fn restart(&mut self) {
        let envelopes = core::mem::take(&mut self.envelopes);
        let first = self.first;
        *self = Monitor::new(self.cfg, envelopes, self.active);
        self.first = first;
        self.live.current = Assessment::blind(0, flags::NO_TERRAIN, self.active_index() as u8);
    }

    /// Switches the active envelope (implement change): O(1). False for an implement
    /// whose envelope it does not hold.
    pub fn set_active(&mut self, index: usize) -> bool {
        let Some(position) = index.checked_sub(self.first) else {
            return false;
        };
        if position < self.envelopes.len() {
            self.active = position;
            self.live.sectors_t_ns = None;
            self.live.ring_valid = false;
            true
        } else {
            false
        }
    }

    /// The active implement's index (0 = bare tractor, then the `[[implement]]` list).
    pub fn active_index(&self) -> usize {
        self.first + self.active
    }

    pub fn active(&self) -> &ImplementEnvelope {
        &self.envelopes[self.active]
    }

    pub fn envelopes(&self) -> &[ImplementEnvelope] {
        &self.envelopes
    }

    /// The assessment of a blind monitor (FAULT, no values).
    pub fn blind_assessment() -> Assessment {
        Assessment::blind(0, flags::NO_TERRAIN, 0)
    }

    /// What the last assessment knew of the active implement's state (its envelope
    /// was looked up there).
    pub fn state(&self) -> KnownState {
        self.live.state
    }

    pub fn assessment(&self) -> &Assessment {
        &self.live.current
    }

    /// Nothing new arrived: the estimator's freshness verdict at `now` decides.
    pub fn handle_timeout(&mut self, estimate: &Estimate, now_ns: i64) -> &Assessment {
        self.handle_estimate(estimate, now_ns)
    }

    /// Judges one estimate, the safe-heading ring included.
    pub fn handle_estimate(&mut self, e: &Estimate, now_ns: i64) -> &Assessment {
        self.assess(e, now_ns);
        self.refresh_ring();
        &self.live.current
    }

    /// Judges one estimate; a due refresh of the safe-heading ring (72 envelope lookups,
    /// the one costly part, 10–20 µs with cold caches) is left for [`Monitor::refresh_ring`]
    /// when a ring of this episode exists: this assessment then carries that ring (at
    /// most [`SECTORS_REFRESH_NS`] and one sample old). The first ring after a blind
    /// spell or an implement switch is computed here, so no assessment shows an empty
    /// ring it has not computed.
    pub fn assess(&mut self, e: &Estimate, now_ns: i64) -> &Assessment {
        let env = &self.envelopes[self.active];
        let (state, hitch_pct, state_flags) = implement_state(env, e);
        self.live.state = state;
        let (Some(ter), Some(eff)) = (e.terrain, e.effective) else {
            // Blind: FAULT at once, never a stale OK.
            self.live.current =
                Assessment::blind(now_ns, e.flags | state_flags, self.active_index() as u8);
            self.live.current.hitch_pct = hitch_pct;
            self.live.current.fill_pct = state.fill_pct.unwrap_or(f64::NAN);
            self.live.lower_since_ns = None;
            self.live.prev_margin = None;
            self.live.rate_dps = 0.0;
            self.live.sectors_t_ns = None;
            self.live.ring = 0;
            self.live.ring_valid = false;
            self.live.pending_ring = None;
            return &self.live.current;
        };
        // σ undefined (nearly level): the most conservative orientation.
        let lookup = |sigma: f64| {
            if sigma.is_finite() {
                let l = env.limits_at(sigma, state);
                (l.beta1_deg, l.beta2_deg)
            } else {
                env.minima(state)
            }
        };
        let (b1_eff, b2_eff) = lookup(eff.sigma_deg);
        let (b1_ter, b2_ter) = lookup(ter.sigma_deg);
        let ratio_eff = eff.beta_deg / b1_eff;
        let ratio_ter = ter.beta_deg / b1_ter;
        let margin1 = (b1_eff - eff.beta_deg).min(b1_ter - ter.beta_deg);
        let margin2 = (b2_eff - eff.beta_deg).min(b2_ter - ter.beta_deg);
        let ratio = ratio_eff.max(ratio_ter);

        // Closing rate of margin1, low-passed.
        if let Some((t0, m0)) = self.live.prev_margin {
            let dt = (now_ns - t0) as f64 * 1e-9;
            if dt > 1e-4 {
                let alpha = 1.0 - (-dt / self.cfg.rate_tau_s).exp();
                self.live.rate_dps += alpha * ((margin1 - m0) / dt - self.live.rate_dps);
            }
        }
        self.live.prev_margin = Some((now_ns, margin1));
        let ttl = if self.live.rate_dps < -self.cfg.min_closing_dps {
            (margin1 / -self.live.rate_dps).max(0.0)
        } else {
            f64::NAN
        };
        let ttl_cmp = if ttl.is_nan() { f64::INFINITY } else { ttl };

        let raw = level_of(&self.cfg, ratio, margin1, ttl_cmp, false);
        let relaxed = level_of(&self.cfg, ratio, margin1, ttl_cmp, true);
        let prev = self.live.current.level;
        let level = if prev.is_blind() || raw >= prev {
            // Raising is immediate (and leaving FAULT or SETTLING goes straight to the
            // true level).
            self.live.lower_since_ns = None;
            raw
        } else if relaxed < prev {
            let since = *self.live.lower_since_ns.get_or_insert(now_ns);
            if now_ns - since >= self.cfg.hold_ns {
                self.live.lower_since_ns = None;
                relaxed
            } else {
                prev
            }
        } else {
            self.live.lower_since_ns = None;
            prev
        };

        // Safe-heading ring on the terrain: turning by k·5° changes σ by k·5°. Slow to
        // change, so refreshed at most every SECTORS_REFRESH_NS.
        let refresh = self
            .live
            .sectors_t_ns
            .is_none_or(|t| now_ns - t >= SECTORS_REFRESH_NS || now_ns < t);
        if refresh {
            self.live.sectors_t_ns = Some(now_ns);
            self.live.pending_ring = None;
            if ter.sigma_deg.is_finite() {
                let pending = PendingRing {
                    beta_deg: ter.beta_deg,
                    sigma_deg: ter.sigma_deg,
                    envelope: self.active,
                    state,
                };
                if self.live.ring_valid {
                    self.live.pending_ring = Some(pending);
                } else {
                    self.live.ring = self.ring_of(&pending);
                }
            } else {
                // Nearly level: every heading is as (un)safe as the most conservative one.
                let warn = level_of(
                    &self.cfg,
                    ratio_ter,
                    b1_ter - ter.beta_deg,
                    f64::INFINITY,
                    false,
                ) >= Level::Warning;
                self.live.ring = if warn { (1u128 << SECTORS) - 1 } else { 0 };
            }
            self.live.ring_valid = true;
        }
        let unsafe_sectors = self.live.ring;

        self.live.current = Assessment {
            t_ns: now_ns,
            level,
            raw_level: raw,
            beta_deg: ter.beta_deg,
            sigma_deg: ter.sigma_deg,
            beta_eff_deg: eff.beta_deg,
            sigma_eff_deg: eff.sigma_deg,
            beta1_deg: b1_eff,
            beta2_deg: b2_eff,
            margin1_deg: margin1,
            margin2_deg: margin2,
            ratio,
            ratio_eff,
            ratio_terrain: ratio_ter,
            time_to_limit_s: ttl,
            unsafe_sectors,
            heading_deg: e.heading_deg.unwrap_or(f64::NAN),
            aspect_deg: e.aspect_deg.unwrap_or(f64::NAN),
            speed_mps: e.speed_mps.unwrap_or(f64::NAN),
            yaw_rate_dps: e.yaw_rate_dps.unwrap_or(f64::NAN),
            hitch_pct,
            fill_pct: state.fill_pct.unwrap_or(f64::NAN),
            tyre_roll_deg: e.tyre_roll_deg.unwrap_or(f64::NAN),
            flags: e.flags | state_flags,
            envelope: self.active_index() as u8,
        };
        &self.live.current
    }

    /// Computes a ring refresh [`Monitor::assess`] left pending, for the assessments
    /// that follow. Call it once the sample is out; the result does not depend on when
    /// it runs before the next assessment (a pipeline runs it first thing otherwise).
    pub fn refresh_ring(&mut self) {
        if let Some(p) = self.live.pending_ring.take() {
            self.live.ring = self.ring_of(&p);
            self.live.current.unsafe_sectors = self.live.ring;
        }
    }

    /// A ring refresh is waiting for [`Monitor::refresh_ring`].
    pub fn ring_pending(&self) -> bool {
        self.live.pending_ring.is_some()
    }

    fn ring_of(&self, p: &PendingRing) -> u128 {
        let env = &self.envelopes[p.envelope];
        let mut ring = 0u128;
        for k in 0..SECTORS {
            let b1 = env.beta1_at(p.sigma_deg + 5.0 * k as f64, p.state);
            if level_of(
                &self.cfg,
                p.beta_deg / b1,
                b1 - p.beta_deg,
                f64::INFINITY,
                false,
            ) >= Level::Warning
            {
                ring |= 1u128 << k;
            }
        }
        ring
    }
}

/// What is known of the active implement's state, the hitch position to report (its
/// own hitch's, else the rear one), and the flags for what its envelope needs but is
/// not known.
fn implement_state(env: &ImplementEnvelope, e: &Estimate) -> (KnownState, f64, u32) {
    let (hitch, payload) = match env {
        ImplementEnvelope::Rigid(_) => (None, false),
        ImplementEnvelope::Stateful { hitch, payload, .. } => (*hitch, *payload),
    };
    let hitch_pct = match hitch {
        Some(HitchSide::Front) => e.front_hitch_pct,
        Some(HitchSide::Rear) => e.rear_hitch_pct,
        None => e.rear_hitch_pct.or(e.front_hitch_pct),
    };
    let mut fl = 0;
    if hitch.is_some() && hitch_pct.is_none() {
        fl |= flags::HITCH_UNKNOWN;
    }
    if payload && e.fill_pct.is_none() {
        fl |= flags::FILL_UNKNOWN;
    }
    let state = KnownState {
        hitch_pct: if hitch.is_some() { hitch_pct } else { None },
        fill_pct: e.fill_pct,
    };
    (state, hitch_pct.unwrap_or(f64::NAN), fl)
}
