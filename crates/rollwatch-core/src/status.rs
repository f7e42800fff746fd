//! The published payload: `StabilityStatus`, a fixed-size `#[repr(C)]` struct with no
//! pointers and explicit padding, so a C, C++ or Python subscriber reads it as is
//! (`include/rollwatch_status.h`, kept in sync by a test). Versioned by its `version`
//! field and its iceoryx2 type name.

use alloc::string::String;
use alloc::vec::Vec;
use alloc::{format, vec};

use crate::monitor::{Assessment, Level};
use crate::vehicle::ModelKind;

/// Layout version carried in every sample.
pub const STATUS_VERSION: u32 = 6;
/// The iceoryx2 type name (openers are matched on it, its size and alignment).
pub const STATUS_TYPE_NAME: &str = "rollwatch.StabilityStatus.v6";

/// Daemon-level flags, above the estimator's (`estimator::flags`, bits 0..15).
pub mod daemon_flags {
    /// The CAN interface is missing, down, or bus-off.
    pub const BUS_DOWN: u32 = 1 << 16;
    /// A heartbeat: no new measurement since the previous status.
    pub const HEARTBEAT: u32 = 1 << 17;
    /// A configured sensor is in conflict: a second sender at its address (rate or
    /// interleaved readings); its frames are not used.
    pub const SENSOR_CONFLICT: u32 = 1 << 18;
    /// The tractor has overturned: its tilt stayed past β2 + 5° (at most 60°) for 0.6 s
    /// (`overturn`); held until it stands upright again for 10 s (v6).
    pub const OVERTURNED: u32 = 1 << 19;
}

/// One status sample. All angles in degrees, NaN where unknown.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct StabilityStatus {
    /// [`STATUS_VERSION`].
    pub version: u32,
    /// 0 OK, 1 CAUTION, 2 WARNING, 3 DANGER, 4 FAULT, 5 SETTLING (v5: the attitude
    /// not known yet; like FAULT no slope and never OK).
    pub level: u8,
    /// b'A', b'B', b'C', b'T' (stability triangle).
    pub model: u8,
    /// Index of the active implement configuration (0 = bare tractor, then the
    /// `[[implement]]` list in order).
    pub implement: u8,
    /// How the newest position was fixed, the NMEA 2000 129029 method code (0 no fix,
    /// 1 GNSS, 2 DGNSS, 3 precise, 4 RTK fixed, 5 RTK float, 6 dead reckoning …; 15 when
    /// no 129029 came) (v6).
    pub position_method: u8,
    /// Increments with every sample.
    pub sequence: u64,
    /// Receive time of the newest frame used, ns since the Unix epoch.
    pub frame_t_ns: i64,
    /// When this sample was published, ns since the Unix epoch (for logs; it can be
    /// stepped: never judge freshness with it).
    pub publish_t_ns: i64,
    /// When this sample was published, CLOCK_MONOTONIC ns of the daemon's host: a
    /// client's freshness test is its own CLOCK_MONOTONIC minus this (see
    /// [`crate::guard`]; negative means another clock, i.e. not this host's daemon).
    pub publish_mono_ns: i64,
    pub beta_deg: f64,
    pub sigma_deg: f64,
    pub beta_eff_deg: f64,
    pub sigma_eff_deg: f64,
    /// Envelope at σ_eff.
    pub beta1_deg: f64,
    pub beta2_deg: f64,
    /// The worse of the effective and terrain margins.
    pub margin1_deg: f64,
    pub margin2_deg: f64,
    /// The worse of β_eff/β1(σ_eff) and β/β1(σ).
    pub ratio: f64,
    /// NaN when not closing.
    pub time_to_limit_s: f64,
    pub heading_deg: f64,
    /// Fall-line azimuth, clockwise from north.
    pub aspect_deg: f64,
    pub speed_mps: f64,
    pub yaw_rate_dps: f64,
    /// Estimator flags (bits 0..15) and daemon flags (16..).
    pub flags: u32,
    /// Age of the terrain slope source, ms (u32::MAX when none).
    pub data_age_ms: u32,
    /// Bit k: turning k·5° clockwise would be WARNING or worse (72 bits in 3 words).
    pub unsafe_sectors: [u32; 3],
    /// Which implement `implement` is, whatever configuration a client has: the first
    /// four bytes of SHA-256 of its name ([`implement_id`]; "none" for the bare tractor).
    /// A client names the implement from the envelope blob whose name has this id, and
    /// says so when its own configuration has another at that index (v5).
    pub implement_id: u32,
    /// The hitch position the envelope was looked up at (the active implement's hitch,
    /// else the rear one), 0 % lowered to 100 % raised; NaN when unknown (v3).
    pub hitch_pct: f64,
    /// The active implement's payload fill, 0 % empty to 100 % full; NaN when unknown
    /// or when it has no payload (v3).
    pub fill_pct: f64,
    /// The body's roll on its tyres that was taken out of the measured attitude to give
    /// the ground's slope (model B, right side down positive); NaN when the correction
    /// is off, not possible (no `[tyres]`) or there is no slope (v4).
    pub tyre_roll_deg: f64,
    /// The publishing daemon's pid and its start (clock ticks since boot, as
    /// /proc/PID/stat says): a client believes the sample only when the one publisher of
    /// the service is this process and its executable is rollwatchd (v5).
    pub daemon_pid: u32,
    /// Since the newest position, ms: the place below is the last known one, this old
    /// (u32::MAX when none was received) (v6).
    pub position_age_ms: u32,
    pub daemon_start_ticks: u64,
    /// The newest position, WGS 84 degrees (north, east positive); NaN when none was
    /// received. Kept when the fix is lost, with its age (v6).
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// The overturn alarm's countdown: ms until help is called (0 unless counting) (v6).
    pub alarm_remaining_ms: u32,
    /// 0 idle, 1 counting down, 2 raised, 3 cancelled by the operator (v6).
    pub alarm_state: u8,
    pub _pad3: [u8; 3],
}

impl StabilityStatus {
    /// The sample for an assessment.
    pub fn from_assessment(
        a: &Assessment,
        model: ModelKind,
        data_age_ns: i64,
        extra_flags: u32,
        sequence: u64,
        frame_t_ns: i64,
        publish_t_ns: i64,
    ) -> StabilityStatus {
        let s = a.unsafe_sectors;
        StabilityStatus {
            version: STATUS_VERSION,
            level: a.level as u8,
            model: match model {
                ModelKind::A => b'A',
                ModelKind::B => b'B',
                ModelKind::C => b'C',
                ModelKind::Triangle => b'T',
            },
            implement: a.envelope,
            position_method: crate::position::METHOD_NOT_AVAILABLE,
            sequence,
            frame_t_ns,
            publish_t_ns,
            publish_mono_ns: 0,
            beta_deg: a.beta_deg,
            sigma_deg: a.sigma_deg,
            beta_eff_deg: a.beta_eff_deg,
            sigma_eff_deg: a.sigma_eff_deg,
            beta1_deg: a.beta1_deg,
            beta2_deg: a.beta2_deg,
            margin1_deg: a.margin1_deg,
            margin2_deg: a.margin2_deg,
            ratio: a.ratio,
            time_to_limit_s: a.time_to_limit_s,
            heading_deg: a.heading_deg,
            aspect_deg: a.aspect_deg,
            speed_mps: a.speed_mps,
            yaw_rate_dps: a.yaw_rate_dps,
            flags: a.flags | extra_flags,
            data_age_ms: if data_age_ns < 0 || data_age_ns >= i64::from(u32::MAX) * 1_000_000 {
                u32::MAX
            } else {
                (data_age_ns / 1_000_000) as u32
            },
            unsafe_sectors: [s as u32, (s >> 32) as u32, (s >> 64) as u32],
            implement_id: 0,
            hitch_pct: a.hitch_pct,
            fill_pct: a.fill_pct,
            tyre_roll_deg: a.tyre_roll_deg,
            daemon_pid: 0,
            position_age_ms: u32::MAX,
            daemon_start_ticks: 0,
            latitude_deg: f64::NAN,
            longitude_deg: f64::NAN,
            alarm_remaining_ms: 0,
            alarm_state: 0,
            _pad3: [0; 3],
        }
    }

    pub fn level(&self) -> Level {
        Level::from_u8(self.level)
    }

    /// Every value in its physical range, or NaN where the daemon does not know; FAULT
    /// never carries a margin. `Err` names the first field that is not. What the
    /// robustness tests and the fuzzers hold every published sample to; a subscriber
    /// may use it as a sanity gate.
    pub fn check_physical(&self) -> Result<(), String> {
        let within = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_nan() || (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(format!("{name} = {v}: outside [{lo}, {hi}]"))
            }
        };
        within("beta_deg", self.beta_deg, 0.0, 180.0)?;
        within("beta_eff_deg", self.beta_eff_deg, 0.0, 180.0)?;
        within("sigma_deg", self.sigma_deg, -180.0, 180.0)?;
        within("sigma_eff_deg", self.sigma_eff_deg, -180.0, 180.0)?;
        within("beta1_deg", self.beta1_deg, 0.0, 90.0)?;
        within("beta2_deg", self.beta2_deg, 0.0, 90.0)?;
        within("margin1_deg", self.margin1_deg, -180.0, 90.0)?;
        within("margin2_deg", self.margin2_deg, -180.0, 90.0)?;
        within("heading_deg", self.heading_deg, 0.0, 360.0)?;
        within("hitch_pct", self.hitch_pct, 0.0, 100.0)?;
        within("fill_pct", self.fill_pct, 0.0, 100.0)?;
        within("tyre_roll_deg", self.tyre_roll_deg, -15.0, 15.0)?;
        within("latitude_deg", self.latitude_deg, -90.0, 90.0)?;
        within("longitude_deg", self.longitude_deg, -180.0, 180.0)?;
        if self.latitude_deg.is_nan() != self.longitude_deg.is_nan() {
            return Err(format!(
                "latitude_deg = {}, longitude_deg = {}: a position is both or neither",
                self.latitude_deg, self.longitude_deg
            ));
        }
        if self.time_to_limit_s.is_finite() && self.time_to_limit_s < 0.0 {
            return Err(format!(
                "time_to_limit_s = {}: negative",
                self.time_to_limit_s
            ));
        }
        if usize::from(self.level) >= Level::ALL.len() {
            return Err(format!("level = {}: not a level", self.level));
        }
        if self.level().is_blind() && !(self.margin1_deg.is_nan() && self.beta_deg.is_nan()) {
            return Err(format!(
                "{} with margin1_deg = {}, beta_deg = {}: a blind status carries no slope",
                self.level().name(),
                self.margin1_deg,
                self.beta_deg
            ));
        }
        Ok(())
    }
}

/// The identifier of an implement (`None`: the bare tractor) as the status carries it:
/// the first four bytes of SHA-256 of its name, little-endian. Names are unique in a
/// configuration; two configurations that name an implement alike mean the same one.
pub fn implement_id(name: Option<&str>) -> u32 {
    use sha2::{Digest, Sha256};
    let d = Sha256::digest(name.unwrap_or("none").as_bytes());
    u32::from_le_bytes([d[0], d[1], d[2], d[3]])
}

/// Beyond this the time to the limit is not shown as a number: on a steady contour the
/// margin's rate wanders about zero and the time flipped between "not closing" and 50,
/// 70, 86 s; a limit half a minute away at the present rate is not closing in any sense
/// an operator acts on (DANGER is at 1.5 s).
pub const TIME_TO_LIMIT_SHOWN_S: f64 = 30.0;

/// The time to the limit in words, the same everywhere (display, `rollwatch watch`, the
/// cab page): seconds up to [`TIME_TO_LIMIT_SHOWN_S`], else "not closing" (also when
/// the margin is not closing at all, NaN).
pub fn time_to_limit_words(t_s: f64) -> String {
    if t_s.is_finite() && t_s <= TIME_TO_LIMIT_SHOWN_S {
        format!("{t_s:.1} s")
    } else {
        "not closing".into()
    }
}

/// How many numbers [`StabilityStatus::values`] gives.
pub const VALUE_COUNT: usize = 19;

/// Names of [`StabilityStatus::values`], in order (units in the names).
pub const VALUE_NAMES: [&str; VALUE_COUNT] = [
    "beta_deg",
    "sigma_deg",
    "beta_eff_deg",
    "sigma_eff_deg",
    "beta1_deg",
    "beta2_deg",
    "margin1_deg",
    "margin2_deg",
    "ratio",
    "time_to_limit_s",
    "heading_deg",
    "aspect_deg",
    "speed_mps",
    "yaw_rate_dps",
    "hitch_pct",
    "fill_pct",
    "tyre_roll_deg",
    "latitude_deg",
    "longitude_deg",
];

/// Flag bits in words, as tools and the display show them.
pub fn flag_words(flags: u32) -> Vec<&'static str> {
    flag_word_iter(flags).collect()
}

/// Every flag bit: its value, its name in the C header (`ROLLWATCH_…`) and the Python
/// mirror, and its words on screens and in timelines, in the order shown. The tests hold
/// the header and the mirror to this table.
pub const FLAGS: [(u32, &str, &str); 17] = {
    use crate::estimator::flags as ef;
    [
        (daemon_flags::OVERTURNED, "OVERTURNED", "OVERTURNED"),
        (ef::ATTITUDE_SETTLING, "ATTITUDE_SETTLING", "SETTLING"),
        (
            ef::STALE_INCLINATION,
            "STALE_INCLINATION",
            "NO INCLINOMETER DATA",
        ),
        (ef::STALE_IMU, "STALE_IMU", "NO IMU DATA"),
        (ef::NO_TERRAIN, "NO_TERRAIN", "NO SLOPE DATA"),
        (daemon_flags::BUS_DOWN, "BUS_DOWN", "CAN BUS DOWN"),
        (
            daemon_flags::SENSOR_CONFLICT,
            "SENSOR_CONFLICT",
            "TWO SENDERS AT A SENSOR'S ADDRESS",
        ),
        (ef::DEGRADED, "DEGRADED", "SENSOR DEGRADED"),
        (ef::NO_HEADING, "NO_HEADING", "NO HEADING"),
        (ef::NO_SPEED, "NO_SPEED", "NO SPEED"),
        (ef::NO_YAW_RATE, "NO_YAW_RATE", "NO YAW RATE"),
        (ef::SIGMA_UNDEFINED, "SIGMA_UNDEFINED", "LEVEL GROUND"),
        (
            ef::ACCEL_REJECTED,
            "ACCEL_REJECTED",
            "ACCELEROMETER REJECTED",
        ),
        (ef::HITCH_UNKNOWN, "HITCH_UNKNOWN", "HITCH UNKNOWN"),
        (ef::FILL_UNKNOWN, "FILL_UNKNOWN", "FILL UNKNOWN"),
        (ef::IMU_SLOPE, "IMU_SLOPE", "SLOPE FROM IMU"),
        (daemon_flags::HEARTBEAT, "HEARTBEAT", "HEARTBEAT"),
    ]
};

/// [`flag_words`] without a `Vec` (per status in a timeline).
pub fn flag_word_iter(flags: u32) -> impl Iterator<Item = &'static str> {
    FLAGS
        .iter()
        .filter(move |(b, _, _)| flags & b != 0)
        .map(|(_, _, words)| *words)
}

impl StabilityStatus {
    /// The numeric fields, in [`VALUE_NAMES`] order.
    pub fn values(&self) -> [f64; VALUE_COUNT] {
        [
            self.beta_deg,
            self.sigma_deg,
            self.beta_eff_deg,
            self.sigma_eff_deg,
            self.beta1_deg,
            self.beta2_deg,
            self.margin1_deg,
            self.margin2_deg,
            self.ratio,
            self.time_to_limit_s,
            self.heading_deg,
            self.aspect_deg,
            self.speed_mps,
            self.yaw_rate_dps,
            self.hitch_pct,
            self.fill_pct,
            self.tyre_roll_deg,
            self.latitude_deg,
            self.longitude_deg,
        ]
    }
}

/// Field names, offsets and sizes, for the C header test.
pub fn layout() -> Vec<(&'static str, usize, usize)> {
    use core::mem::{offset_of, size_of_val};
    let s = StabilityStatus::from_assessment(
        &crate::monitor::Monitor::blind_assessment(),
        ModelKind::B,
        0,
        0,
        0,
        0,
        0,
    );
    macro_rules! f {
        ($name:ident) => {
            (
                stringify!($name),
                offset_of!(StabilityStatus, $name),
                size_of_val(&s.$name),
            )
        };
    }
    vec![
        f!(version),
        f!(level),
        f!(model),
        f!(implement),
        f!(position_method),
        f!(sequence),
        f!(frame_t_ns),
        f!(publish_t_ns),
        f!(publish_mono_ns),
        f!(beta_deg),
        f!(sigma_deg),
        f!(beta_eff_deg),
        f!(sigma_eff_deg),
        f!(beta1_deg),
        f!(beta2_deg),
        f!(margin1_deg),
        f!(margin2_deg),
        f!(ratio),
        f!(time_to_limit_s),
        f!(heading_deg),
        f!(aspect_deg),
        f!(speed_mps),
        f!(yaw_rate_dps),
        f!(flags),
        f!(data_age_ms),
        f!(unsafe_sectors),
        f!(implement_id),
        f!(hitch_pct),
        f!(fill_pct),
        f!(tyre_roll_deg),
        f!(daemon_pid),
        f!(position_age_ms),
        f!(daemon_start_ticks),
        f!(latitude_deg),
        f!(longitude_deg),
        f!(alarm_remaining_ms),
        f!(alarm_state),
        f!(_pad3),
    ]
}

#[cfg(test)]
mod time_words_tests {
    use super::time_to_limit_words;

    #[test]
    fn a_time_beyond_half_a_minute_is_not_closing_like_no_time_at_all() {
        assert_eq!(time_to_limit_words(1.44), "1.4 s");
        assert_eq!(time_to_limit_words(30.0), "30.0 s");
        // The steady contour's wandering rate: 49.8, 69.3, 86.2 s flipped with "not closing".
        for t in [49.8, 69.3, 86.2, f64::INFINITY, f64::NAN] {
            assert_eq!(time_to_limit_words(t), "not closing", "{t}");
        }
    }
}
