//! Scenario generator: a tractor driven along a path over terrain, with the sensor set
//! and rates of the configured profiles, mounting misalignment, noise, engine vibration,
//! bus jitter and faults, written as a candump log; and the truth (β, σ, β_eff, σ_eff, the
//! level the envelope implies). Deterministic for a given scenario (seeded noise).
//!
//! Terrain: a plane of a given slope and fall-line aspect, or a height grid (bilinear,
//! the local gradient gives slope and aspect under the tractor). The tractor drives in the
//! ground plane under it (its attitude is the plane's tilt and its yaw in the plane); the
//! gyro reads the body's true angular rate, the heading sensor its true compass heading.
//! The body rolls on its tyres under the load (model B, `rollwatch_core::tyre_roll`,
//! solved at every step) unless `[body] tyre_roll = false`: the slope sensors see the
//! body, the truth is the ground.

use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::can::candump::LogFrame;
use rollwatch_core::can::encode;
use rollwatch_core::can::frame::Frame;
use rollwatch_core::can::message::MessageKind;
use rollwatch_core::can::profile::{Layout, Quantity, Role};
use rollwatch_core::envelope::{Envelope, EnvelopeRequest, ImplementEnvelope, KnownState};
use rollwatch_core::model::compliant::RollWarmStart;
use rollwatch_core::monitor::{Level, MonitorConfig, level_for};
use rollwatch_core::tyre_roll::TyreRollModel;
use rollwatch_core::vehicle::{
    GRAVITY_MPS2, HitchSide, ImplementState, MassProperties, VehicleConfig,
};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub scenario: Meta,
    pub terrain: Terrain,
    pub path: Vec<Segment>,
    #[serde(default)]
    pub sensors: Sensors,
    #[serde(default)]
    pub fault: Vec<Fault>,
    /// The implement's live state (hitch, payload fill) and how it changes; absent: no
    /// hitch or fill frames.
    pub state: Option<StateSchedule>,
    #[serde(default)]
    pub body: Body,
    /// Ditches and bumps: the body thrown into a roll and back.
    #[serde(default)]
    pub bump: Vec<Bump>,
}

/// A bump or ditch under one side: the body rolls by `roll_deg` (right side down
/// positive) and back, a half sine over `duration_s`, about its own axis (the ground
/// pushes it back: no overturn however far it goes).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bump {
    pub at_s: f64,
    #[serde(default = "half")]
    pub duration_s: f64,
    pub roll_deg: f64,
}

fn half() -> f64 {
    0.5
}

impl Bump {
    /// The roll it adds at `t_s`, degrees.
    fn roll_at(&self, t_s: f64) -> f64 {
        let u = (t_s - self.at_s) / self.duration_s;
        if (0.0..1.0).contains(&u) {
            self.roll_deg * (std::f64::consts::PI * u).sin()
        } else {
            0.0
        }
    }
}

/// How the body sits on the ground.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Body {
    /// The body rolls on its tyres under the load, as model B computes (needs `[tyres]`
    /// in the configuration; without them the body follows the ground).
    pub tyre_roll: bool,
    /// The body's radius of gyration about its centre of gravity for the roll over its
    /// contact line (an overturn), m.
    pub gyration_m: f64,
}

impl Default for Body {
    fn default() -> Self {
        Body {
            tyre_roll: true,
            gyration_m: 0.7,
        }
    }
}

/// A figure for all three axes or one per axis (x, y, z).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum PerAxis {
    All(f64),
    Axes([f64; 3]),
}

impl PerAxis {
    pub fn axis(self, k: usize) -> f64 {
        match self {
            PerAxis::All(v) => v,
            PerAxis::Axes(a) => a[k],
        }
    }
}

/// The implement state over the drive: where the hitch and the fill start, how they
/// move, and how often their sensors send (RHS or FHS for the implement's hitch, the
/// configured `fill_level` sensor's layout for the fill).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateSchedule {
    #[serde(default)]
    pub hitch_pct: f64,
    #[serde(default)]
    pub fill_pct: f64,
    /// The hitch sensor's rate (default 10 Hz; sent only when the configuration has
    /// one: an error only when written and there is none).
    pub hitch_hz: Option<f64>,
    /// The fill sensor's rate (default 1 Hz; likewise).
    pub fill_hz: Option<f64>,
    /// In time order per part.
    #[serde(default, rename = "move")]
    pub moves: Vec<StateMove>,
}

impl StateSchedule {
    /// The hitch sensor's rate, Hz.
    pub fn hitch_rate(&self) -> f64 {
        self.hitch_hz.unwrap_or(10.0)
    }

    /// The fill sensor's rate, Hz.
    pub fn fill_rate(&self) -> f64 {
        self.fill_hz.unwrap_or(1.0)
    }
}

/// One change of the hitch or the fill: from `at_s`, toward `to_pct`, over `over_s`
/// seconds or at `rate_pct_per_s` (one of the two).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateMove {
    /// "hitch" or "fill".
    pub what: String,
    pub at_s: f64,
    pub to_pct: f64,
    pub over_s: Option<f64>,
    pub rate_pct_per_s: Option<f64>,
}

impl StateSchedule {
    /// Hitch and fill at `t` (s): each move ramps linearly from where the part was.
    pub fn at(&self, t: f64) -> (f64, f64) {
        let part = |what: &str, start: f64| {
            let mut v = start;
            for m in self.moves.iter().filter(|m| m.what == what && m.at_s <= t) {
                let rate = match (m.over_s, m.rate_pct_per_s) {
                    (Some(d), _) if d > 0.0 => (m.to_pct - v).abs() / d,
                    (_, Some(r)) => r.abs(),
                    _ => f64::INFINITY,
                };
                let step = rate * (t - m.at_s);
                v = if m.to_pct >= v {
                    (v + step).min(m.to_pct)
                } else {
                    (v - step).max(m.to_pct)
                };
            }
            v.clamp(0.0, 100.0)
        };
        (part("hitch", self.hitch_pct), part("fill", self.fill_pct))
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default = "one")]
    pub seed: u64,
    /// The active implement ("none" or absent: bare tractor) for the truth level.
    pub implement: Option<String>,
    /// Start of the log, s since the epoch.
    #[serde(default = "epoch")]
    pub start_s: f64,
    /// The vehicle configuration it is made for, relative to the scenario file (absent:
    /// the default one); `rollwatch simulate --config` overrides it.
    pub config: Option<String>,
    /// Where the terrain's (0, 0) is on the earth: the log gets the tractor's position
    /// from the configuration's `position` sensors (absent: no position frames).
    pub origin: Option<Origin>,
}

/// A place, WGS 84 degrees.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Origin {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
}

impl Origin {
    /// The place `east_m`, `north_m` from this one (local tangent plane on the WGS 84
    /// ellipsoid: exact to millimetres over a field).
    pub fn offset(&self, east_m: f64, north_m: f64) -> (f64, f64) {
        const A_M: f64 = 6_378_137.0;
        const E2: f64 = 6.694_379_990_14e-3;
        let phi = self.latitude_deg.to_radians();
        let w = (1.0 - E2 * phi.sin().powi(2)).sqrt();
        let meridian_m = A_M * (1.0 - E2) / w.powi(3);
        let normal_m = A_M / w;
        (
            self.latitude_deg + (north_m / meridian_m).to_degrees(),
            self.longitude_deg + (east_m / (normal_m * phi.cos())).to_degrees(),
        )
    }
}

fn one() -> u64 {
    1
}
fn epoch() -> f64 {
    1_700_000_000.0
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Terrain {
    /// A plane: its slope …
    #[serde(default)]
    pub slope_deg: f64,
    /// … and the azimuth of its fall line (downhill), clockwise from north.
    #[serde(default)]
    pub aspect_deg: f64,
    /// Or a height grid: rows from south to north, columns from west to east, metres,
    /// `grid_cell_m` apart. The tractor starts at `start_xy_m` (east, north) from the
    /// south-west corner.
    pub grid_heights_m: Option<Vec<Vec<f64>>>,
    #[serde(default = "ten")]
    pub grid_cell_m: f64,
    #[serde(default)]
    pub start_xy_m: [f64; 2],
}

fn ten() -> f64 {
    10.0
}

/// The tractor's wheels span about this much ground each way from its centre (half the
/// paper's wheelbase): the slope it stands on is the ground's over that span, so a kink in
/// the height grid tilts it over a couple of metres, not in an instant.
const FOOTPRINT_HALF_M: f64 = 1.1;

impl Terrain {
    /// The grid's height (m) at (east, north) in metres: bilinear inside, the edge cells
    /// extended linearly beyond it.
    fn height_at(g: &[Vec<f64>], c: f64, x: f64, y: f64) -> f64 {
        let (rows, cols) = (g.len(), g[0].len());
        let (fx, fy) = (x / c, y / c);
        let j = (fx.floor().max(0.0) as usize).min(cols - 2);
        let i = (fy.floor().max(0.0) as usize).min(rows - 2);
        let (u, v) = (fx - j as f64, fy - i as f64);
        let (h00, h01, h10, h11) = (g[i][j], g[i][j + 1], g[i + 1][j], g[i + 1][j + 1]);
        (h00 * (1.0 - u) + h01 * u) * (1.0 - v) + (h10 * (1.0 - u) + h11 * u) * v
    }

    /// Slope (deg) and fall-line azimuth (deg) under the point (east, north) in metres:
    /// of a plane, or of the grid over the tractor's footprint (central differences
    /// [`FOOTPRINT_HALF_M`] each way).
    pub fn slope_at(&self, x: f64, y: f64) -> (f64, f64) {
        let Some(g) = &self.grid_heights_m else {
            return (self.slope_deg, self.aspect_deg);
        };
        let (c, d) = (self.grid_cell_m, FOOTPRINT_HALF_M);
        let h = |x: f64, y: f64| Self::height_at(g, c, x, y);
        let dhdx = (h(x + d, y) - h(x - d, y)) / (2.0 * d);
        let dhdy = (h(x, y + d) - h(x, y - d)) / (2.0 * d);
        let slope = dhdx.hypot(dhdy).atan().to_degrees();
        let aspect = (-dhdx).atan2(-dhdy).to_degrees().rem_euclid(360.0);
        (slope, aspect)
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// "straight", "turn" or "stop".
    pub kind: String,
    pub duration_s: f64,
    #[serde(default)]
    pub speed_mps: f64,
    /// Turns: yaw rate, positive = left (counter-clockwise seen from above).
    #[serde(default)]
    pub yaw_rate_dps: f64,
    /// Sets the heading at the start of this segment (compass degrees).
    pub heading_deg: Option<f64>,
    /// Speed changes at most this fast.
    #[serde(default = "accel")]
    pub accel_mps2: f64,
    /// The yaw rate changes at most this fast (absent: it steps at the segment's start).
    pub yaw_accel_dps2: Option<f64>,
}

fn accel() -> f64 {
    1.0
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sensors {
    /// 0 disables a sensor.
    pub inclinometer_hz: f64,
    /// Rapid position (129025, VP); a 129029 comes once a second whatever this is.
    pub position_hz: f64,
    pub imu_hz: f64,
    pub heading_hz: f64,
    pub speed_hz: f64,
    /// True mounting misalignment of the tilt sensors (roll, pitch, yaw deg).
    pub mount_rpy_deg: [f64; 3],
    pub angle_noise_deg: f64,
    pub accel_noise_mps2: f64,
    pub gyro_noise_dps: f64,
    /// Constant, all axes or per axis.
    pub gyro_bias_dps: PerAxis,
    /// Engine vibration on the accelerometer: amplitude (all axes or per axis) and
    /// frequency.
    pub vibration_mps2: PerAxis,
    pub vibration_hz: f64,
    /// White noise on the heading and the speed sensors.
    pub heading_noise_deg: f64,
    pub speed_noise_mps: f64,
    /// Bus jitter: each frame is late by up to this.
    pub jitter_ms: f64,
}

impl Default for Sensors {
    fn default() -> Self {
        Sensors {
            inclinometer_hz: 100.0,
            position_hz: 10.0,
            imu_hz: 100.0,
            heading_hz: 10.0,
            speed_hz: 10.0,
            mount_rpy_deg: [0.0; 3],
            angle_noise_deg: 0.02,
            accel_noise_mps2: 0.2,
            gyro_noise_dps: 0.05,
            gyro_bias_dps: PerAxis::All(0.1),
            vibration_mps2: PerAxis::All(0.5),
            vibration_hz: 12.0,
            heading_noise_deg: 0.0,
            speed_noise_mps: 0.0,
            jitter_ms: 0.3,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    /// "dropout", "stuck", "degraded" or "unrelated_traffic".
    pub kind: String,
    /// inclination | acceleration | angular_rate | heading | speed | position | all
    /// (dropout; stuck and degraded for the first five).
    #[serde(default)]
    pub sensor: String,
    pub from_s: f64,
    pub to_s: f64,
    /// unrelated_traffic: frames per second.
    #[serde(default)]
    pub rate_hz: f64,
}

/// One truth sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    pub t_s: f64,
    /// The implement state (NaN without a `[state]` schedule).
    pub hitch_pct: f64,
    pub fill_pct: f64,
    pub beta_deg: f64,
    pub sigma_deg: f64,
    pub beta_eff_deg: f64,
    pub sigma_eff_deg: f64,
    pub beta1_deg: f64,
    pub level: Level,
    /// The path's yaw rate (positive left), °/s: when the tractor turns.
    pub yaw_rate_dps: f64,
    /// The tractor has gone over: its tilt is past β2 + 5° (the overturn detector's
    /// threshold; the fall from there is fast and certain) and it has not been righted.
    pub overturned: bool,
}

/// Why a scenario could not be had.
#[derive(Debug, Clone, PartialEq)]
pub enum ScenarioError {
    /// Neither a file nor a built-in scenario of that name.
    NotFound {
        arg: String,
        built_in: Vec<&'static str>,
    },
    /// The file exists but cannot be read.
    Unreadable { path: PathBuf, error: String },
    /// The file does not parse, or a value is out of its range.
    Invalid { path: PathBuf, message: String },
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ScenarioError::NotFound { arg, built_in } => write!(
                f,
                "{arg}: no such scenario file, and no built-in scenario of that name (built in: {})",
                built_in.join(", ")
            ),
            ScenarioError::Unreadable { path, error } => write!(f, "{}: {error}", path.display()),
            ScenarioError::Invalid { path, message } => {
                write!(f, "{}: {message}", path.display())
            }
        }
    }
}

impl std::error::Error for ScenarioError {}

impl crate::exit::ExitStatus for ScenarioError {
    fn exit_status(&self) -> u8 {
        match self {
            ScenarioError::NotFound { .. } | ScenarioError::Unreadable { .. } => {
                crate::exit::NO_INPUT
            }
            ScenarioError::Invalid { .. } => crate::exit::DATA_ERROR,
        }
    }
}

impl Scenario {
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Unreadable {
            path: path.to_path_buf(),
            error: e.to_string(),
        })?;
        Scenario::parse(&text, path)
    }

    /// A scenario from its text; `path` only labels errors.
    pub fn parse(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
        let invalid = |message: String| ScenarioError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let s: Scenario = toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
        for seg in &s.path {
            if !matches!(seg.kind.as_str(), "straight" | "turn" | "stop")
                || seg.duration_s.is_nan()
                || seg.duration_s <= 0.0
            {
                return Err(invalid(format!(
                    "path segment {:?}: kind must be straight|turn|stop and duration_s > 0",
                    seg.kind
                )));
            }
        }
        for f in &s.fault {
            if !matches!(
                f.kind.as_str(),
                "dropout" | "stuck" | "degraded" | "unrelated_traffic"
            ) || f.to_s < f.from_s
            {
                return Err(invalid(format!(
                    "fault {:?}: kind must be dropout|stuck|degraded|unrelated_traffic and to_s >= from_s",
                    f.kind
                )));
            }
        }
        if !(0.0..=60.0).contains(&s.terrain.slope_deg) {
            return Err(invalid("[terrain] slope_deg must be 0..60".into()));
        }
        if let Some(g) = &s.terrain.grid_heights_m {
            let cols = g.first().map_or(0, Vec::len);
            if g.len() < 2 || cols < 2 || g.iter().any(|r| r.len() != cols) {
                return Err(invalid(
                    "[terrain] grid_heights_m must have at least 2 rows of the same length, at least 2 each".into(),
                ));
            }
            if !(s.terrain.grid_cell_m.is_finite() && s.terrain.grid_cell_m > 0.0) {
                return Err(invalid("[terrain] grid_cell_m must be > 0".into()));
            }
        }
        if let Some(st) = &s.state {
            let pct = |v: f64| (0.0..=100.0).contains(&v);
            let rate = |v: f64| (0.0..=1000.0).contains(&v);
            if !pct(st.hitch_pct)
                || !pct(st.fill_pct)
                || !rate(st.hitch_rate())
                || !rate(st.fill_rate())
            {
                return Err(invalid(
                    "[state] hitch_pct and fill_pct must be 0..100, the rates 0..1000 Hz".into(),
                ));
            }
            for m in &st.moves {
                let timed = match (m.over_s, m.rate_pct_per_s) {
                    (Some(d), None) => d.is_finite() && d >= 0.0,
                    (None, Some(r)) => r.is_finite() && r > 0.0,
                    _ => false,
                };
                let at = m.at_s.is_finite() && m.at_s >= 0.0;
                if !matches!(m.what.as_str(), "hitch" | "fill") || !pct(m.to_pct) || !timed || !at {
                    return Err(invalid(format!(
                        "[[state.move]] {:?} at {} s: what must be hitch|fill, to_pct 0..100, at_s >= 0, and one of over_s >= 0 or rate_pct_per_s > 0",
                        m.what, m.at_s
                    )));
                }
            }
        }
        Ok(s)
    }

    pub fn duration_s(&self) -> f64 {
        self.path.iter().map(|s| s.duration_s).sum()
    }
}

/// Deterministic noise (xorshift64* + Box–Muller).
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// Gaussian noise of this deviation; none drawn for 0, so a scenario without it
    /// keeps the noise stream (and the log) it always had.
    fn noise(&mut self, sd: f64) -> f64 {
        if sd > 0.0 { sd * self.gauss() } else { 0.0 }
    }

    fn gauss(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

fn sa_of(cfg: &VehicleConfig, role: Role, kind: MessageKind) -> Option<u8> {
    cfg.sensors
        .iter()
        .find(|s| s.role == role && s.layout == Layout::Builtin(kind))
        .map(|s| s.source_address)
}

/// The ground plane's tilt (slope `beta_deg`, fall line toward the compass azimuth
/// `aspect_deg`) as the least rotation taking the world's up (x east, y north, z up) to
/// the plane's normal.
fn plane_tilt(beta_deg: f64, aspect_deg: f64) -> UnitQuaternion<f64> {
    let (b, a) = (beta_deg.to_radians(), aspect_deg.to_radians());
    let normal = Vector3::new(b.sin() * a.sin(), b.sin() * a.cos(), b.cos());
    UnitQuaternion::rotation_between(&Vector3::z(), &normal)
        .unwrap_or_else(UnitQuaternion::identity)
}

/// The compass heading (clockwise from north) of an attitude's forward axis.
fn compass_deg(attitude: &UnitQuaternion<f64>) -> f64 {
    let x = attitude * Vector3::x();
    x.x.atan2(x.y).to_degrees().rem_euclid(360.0)
}

/// The yaw in the plane whose forward axis has the compass heading `heading_deg`.
fn yaw_for_heading(tilt: &UnitQuaternion<f64>, heading_deg: f64) -> f64 {
    let mut gamma = (90.0 - heading_deg).to_radians();
    for _ in 0..6 {
        let q = tilt * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), gamma);
        let d = (compass_deg(&q) - heading_deg + 180.0).rem_euclid(360.0) - 180.0;
        gamma += d.to_radians();
    }
    gamma
}

/// An overturn as a rigid body: past β2 (its centre of gravity over the downhill contact
/// line) the tractor rotates about that line, `ψ̈ = g·r / (k² + r²) · sin(β + ψ − β2)`,
/// r the distance from the line to the centre of gravity (h / cos β2, h its height: the
/// geometry that makes β2 the balance point), k its radius of gyration (`[body]
/// gyration_m`), β the ground's slope, ψ the roll over the line from the ground. It
/// starts at rest (the ground steepened under it), lands on its side at ψ = 90° and lies
/// there (no bounce, no roll onto the roof). The accelerometer, taken at the centre of
/// gravity, sees the rotation's tangential and centripetal accelerations.
struct Tip {
    /// The roll axis in the ground plane's frame (the contact line's direction, turning
    /// the downhill side down for positive ψ).
    axis: nalgebra::Unit<Vector3<f64>>,
    /// Pivot → centre of gravity at ψ = 0, ground frame.
    r0: Vector3<f64>,
    beta2_deg: f64,
    /// g·r / (k² + r²), 1/s².
    lambda2: f64,
    psi: f64,
    psi_dot: f64,
}

impl Tip {
    fn start(up: Vector3<f64>, beta2_deg: f64, cg_height_m: f64, gyration_m: f64) -> Tip {
        let uphill = Vector3::new(up.x, up.y, 0.0).normalize();
        let axis = nalgebra::Unit::new_normalize(Vector3::new(uphill.y, -uphill.x, 0.0));
        let b2 = beta2_deg.to_radians();
        // The pivot lies downhill of the centre of gravity by h·tan β2.
        let r0 = uphill * (cg_height_m * b2.tan()) + Vector3::z() * cg_height_m;
        let r = cg_height_m / b2.cos();
        Tip {
            axis,
            r0,
            beta2_deg,
            lambda2: GRAVITY_MPS2 * r / (gyration_m * gyration_m + r * r),
            psi: 0.0,
            psi_dot: 0.0,
        }
    }

    /// One step of `dt` on a slope `beta_deg`; the centre of gravity's acceleration
    /// (ground frame).
    fn step(&mut self, beta_deg: f64, dt: f64) -> Vector3<f64> {
        let land = std::f64::consts::FRAC_PI_2;
        if self.psi >= land {
            return Vector3::zeros();
        }
        let excess = beta_deg.to_radians() + self.psi - self.beta2_deg.to_radians();
        let psi_ddot = self.lambda2 * excess.sin();
        self.psi_dot += psi_ddot * dt;
        self.psi += self.psi_dot * dt;
        if self.psi >= land {
            self.psi = land;
            self.psi_dot = 0.0;
            return Vector3::zeros();
        }
        let r = self.rotation() * self.r0;
        let w = self.axis.into_inner() * self.psi_dot;
        let alpha = self.axis.into_inner() * psi_ddot;
        alpha.cross(&r) + w.cross(&w.cross(&r))
    }

    /// The body's rotation over the contact line (ground frame).
    fn rotation(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&self.axis, self.psi)
    }

    /// The tilt is past β2 + 5°.
    fn past_threshold(&self, beta_deg: f64) -> bool {
        beta_deg + self.psi.to_degrees() >= self.beta2_deg + 5.0
    }
}

/// Runs a scenario: the log (time-ordered) and the truth at 100 Hz.
pub fn simulate(sc: &Scenario, cfg: &VehicleConfig) -> Result<(Vec<LogFrame>, Vec<Truth>), String> {
    let implement = sc.scenario.implement.clone().filter(|n| n != "none");
    // The truth's limits at the true state: the family the daemon uses (within 0.03° of
    // a direct solve, tests/it/envelope_family.rs) for a stateful implement.
    let env: ImplementEnvelope = match implement.as_deref().and_then(|n| cfg.implement(n)) {
        Some(i) if i.is_stateful() => {
            ImplementEnvelope::for_implement(cfg, cfg.model, Some(&i.name))
                .map_err(|e| e.to_string())?
        }
        _ => Envelope::generate(
            cfg,
            &EnvelopeRequest {
                implement: implement.clone(),
                ..EnvelopeRequest::default()
            },
        )
        .map_err(|e| e.to_string())?
        .into(),
    };
    let lift = implement
        .as_deref()
        .and_then(|n| cfg.implement(n))
        .and_then(|i| i.lift);
    let front_hitch = lift.is_some_and(|l| l.hitch == HitchSide::Front);
    let hitch_sa = cfg
        .sensors
        .iter()
        .find(|p| p.role == Role::Hitch && p.is_front_hitch() == front_hitch)
        .map(|p| p.source_address);
    let fill_sensor = cfg.sensors.iter().find_map(|p| match (&p.role, &p.layout) {
        (Role::FillLevel, Layout::Custom(l)) => Some((p.source_address, l.clone())),
        _ => None,
    });
    if let Some(st) = &sc.state {
        // A rate the scenario did not write is not a complaint: nothing is sent for a
        // sensor the configuration does not have.
        if st.hitch_hz.is_some_and(|r| r > 0.0) && hitch_sa.is_none() {
            return Err(format!(
                "[state] hitch_hz > 0 but the configuration has no hitch sensor on {} (the simulator sends those)",
                if front_hitch { "FHS" } else { "RHS" }
            ));
        }
        if st.fill_hz.is_some_and(|r| r > 0.0) && fill_sensor.is_none() {
            return Err("[state] fill_hz > 0 but the configuration has no fill_level sensor (the simulator sends its [[can_layout]])".into());
        }
    }
    let need = |role: Role, kind: MessageKind| {
        sa_of(cfg, role, kind).ok_or_else(|| {
            format!(
                "the configuration has no {} sensor on {} (the simulator sends those)",
                role.name(),
                kind.name()
            )
        })
    };
    let sa_incl = need(Role::Inclination, MessageKind::Ssi2)?;
    let sa_rate = need(Role::AngularRate, MessageKind::Ari)?;
    let sa_acc = need(Role::Acceleration, MessageKind::Accs)?;
    let sa_head = need(Role::Heading, MessageKind::VesselHeading)?;
    let sa_speed = need(Role::Speed, MessageKind::GroundSpeed)?;
    let s = &sc.sensors;
    let position_sensors: Vec<(u8, MessageKind)> = match sc.scenario.origin {
        Some(_) => cfg
            .sensors
            .iter()
            .filter_map(|p| match (p.role, &p.layout) {
                (Role::Position, Layout::Builtin(k)) => Some((p.source_address, *k)),
                _ => None,
            })
            .collect(),
        None => Vec::new(),
    };
    let mut position_next = [0.0f64; 2]; // rapid (129025, VP), 129029
    let mut fast_seq = 0u8;
    let mut rng = Rng(sc.scenario.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).max(1));
    let mount = {
        let [r, p, y] = s.mount_rpy_deg.map(f64::to_radians);
        UnitQuaternion::from_euler_angles(r, p, y)
    };
    let dt = 0.001; // integration step
    let t_end = sc.duration_s();
    let t0_ns = (sc.scenario.start_s * 1e9) as i64;
    let mut frames: Vec<Frame> = Vec::new();
    let mut truth = Vec::new();
    let mcfg = MonitorConfig::default();
    let [mut px, mut py] = sc.terrain.start_xy_m;
    // The tractor's yaw in the ground plane (rad, counter-clockwise), its compass
    // heading, and the body's attitude at the previous step (for the gyro).
    let mut gamma = 0.0f64;
    let mut r_dps = 0.0f64;
    let mut q_prev: Option<UnitQuaternion<f64>> = None;
    let implement_ref = implement.as_deref().and_then(|n| cfg.implement(n));
    let roll_model = |hitch: f64, fill: f64| {
        let tyres = cfg.tyres.as_ref().filter(|_| sc.body.tyre_roll)?;
        let state = ImplementState {
            hitch_pct: if hitch.is_finite() { hitch } else { 0.0 },
            fill_pct: if fill.is_finite() { fill } else { 0.0 },
        };
        let mass = MassProperties::combine_at(&cfg.tractor, implement_ref, state);
        Some(TyreRollModel::new(&cfg.tractor, tyres, &mass))
    };
    let mut roll_warm = RollWarmStart::default();
    // The last load the roll was solved for and its roll: re-solved when the load moves.
    let mut roll_at: Option<(Vector3<f64>, f64, f64, f64)> = None;
    let mut v = 0.0f64;
    let mut seg_i = 0usize;
    let mut seg_t = 0.0;
    let mut next = [0.0f64; 6]; // inclinometer, imu, heading, speed, hitch, fill
    let mut stuck: [Option<Frame>; 7] = [None; 7];
    let mut unrelated_next = 0.0;
    let mut k = 0u64;
    let fault_on = |kind: &str, sensor: &str, t: f64| {
        sc.fault.iter().any(|f| {
            f.kind == kind
                && (f.sensor == sensor || f.sensor == "all")
                && t >= f.from_s
                && t < f.to_s
        })
    };
    let mut truth_next = 0.0;
    let mut tip: Option<Tip> = None;
    let mut t = 0.0;
    while t < t_end {
        let seg = &sc.path[seg_i];
        let (beta_t, aspect) = sc.terrain.slope_at(px, py);
        let tilt = plane_tilt(beta_t, aspect);
        if seg_t == 0.0 {
            // A heading set by the scenario is a jump, not a turn: the gyro does not see it.
            if let Some(h) = seg.heading_deg.or((t == 0.0).then_some(0.0)) {
                gamma = yaw_for_heading(&tilt, h);
                q_prev = None;
            }
        }
        let (target_v, target_r) = match seg.kind.as_str() {
            "stop" => (0.0, 0.0),
            "turn" => (seg.speed_mps, seg.yaw_rate_dps),
            _ => (seg.speed_mps, 0.0),
        };
        r_dps = match seg.yaw_accel_dps2 {
            Some(a) => r_dps + (target_r - r_dps).clamp(-a * dt, a * dt),
            None => target_r,
        };
        let target_v = if tip.is_some() { 0.0 } else { target_v };
        if tip.is_some() {
            // Over on its side: the wheels are off the ground, nothing drives.
            r_dps = 0.0;
            v = 0.0;
        }
        let dv = (target_v - v).clamp(-seg.accel_mps2 * dt, seg.accel_mps2 * dt);
        let v_dot = dv / dt;
        v += dv;
        gamma += r_dps.to_radians() * dt;
        let plane = tilt * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), gamma);
        let forward = plane * Vector3::x();
        px += v * forward.x * dt;
        py += v * forward.y * dt;
        let heading = compass_deg(&plane);
        // The ground's up in the tractor's frame: the truth's β and σ.
        let up = plane.inverse_transform_vector(&Vector3::z());
        let sigma = up.y.atan2(up.x).to_degrees();
        let (hitch, fill) = sc
            .state
            .as_ref()
            .map_or((f64::NAN, f64::NAN), |st| st.at(t));
        let known = KnownState {
            hitch_pct: Some(hitch).filter(|h| h.is_finite()),
            fill_pct: Some(fill).filter(|f| f.is_finite()),
        };
        // Past β2 the tractor goes over its downhill contact line (see `Tip`).
        if tip.is_none() && beta_t >= 0.5 {
            let beta2 = env.limits_at(sigma, known).beta2_deg;
            if beta_t >= beta2 {
                tip = Some(Tip::start(
                    up,
                    beta2,
                    cfg.tractor.cg_height_m,
                    sc.body.gyration_m,
                ));
            }
        }
        let a_kin = match tip.as_mut() {
            Some(tp) => tp.step(beta_t, dt),
            None => Vector3::new(v_dot, v * r_dps.to_radians(), 0.0),
        };
        let f = up * GRAVITY_MPS2 + a_kin;
        // The body rolls on its tyres under the load f (right side down positive).
        let roll_deg = match roll_at {
            Some((f0, h0, l0, r)) if (f - f0).norm() < 1e-4 && h0 == hitch && l0 == fill => r,
            _ => {
                let r = roll_model(hitch, fill)
                    .map_or(0.0, |m| m.roll_for_load_deg(&f, &mut roll_warm));
                roll_at = Some((f, hitch, fill, r));
                r
            }
        };
        let bump_deg: f64 = sc.bump.iter().map(|b| b.roll_at(t)).sum();
        let body = match &tip {
            Some(tp) => plane * tp.rotation(),
            None => {
                let roll = (roll_deg + bump_deg).to_radians();
                plane * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll)
            }
        };
        let up_body = body.inverse_transform_vector(&Vector3::z());
        let f_body = body.inverse_transform_vector(&(plane * f));
        let omega_dps = match q_prev {
            Some(q0) => (q0.inverse() * body)
                .scaled_axis()
                .map(|w| w.to_degrees() / dt),
            None => Vector3::new(0.0, 0.0, r_dps),
        };
        q_prev = Some(body);
        if t >= truth_next - 1e-12 {
            truth_next += 0.01;
            let beta_eff = (f.z / f.norm()).acos().to_degrees();
            let sigma_eff = if beta_eff < 0.5 {
                f64::NAN
            } else {
                f.y.atan2(f.x).to_degrees()
            };
            let b1_eff = if sigma_eff.is_finite() {
                env.limits_at(sigma_eff, known).beta1_deg
            } else {
                env.minima(known).0
            };
            let b1_ter = if beta_t < 0.5 {
                env.minima(known).0
            } else {
                env.limits_at(sigma, known).beta1_deg
            };
            let ratio = (beta_eff / b1_eff).max(beta_t / b1_ter);
            let margin = (b1_eff - beta_eff).min(b1_ter - beta_t);
            truth.push(Truth {
                t_s: t,
                hitch_pct: hitch,
                fill_pct: fill,
                beta_deg: beta_t,
                sigma_deg: if beta_t < 0.5 { f64::NAN } else { sigma },
                beta_eff_deg: beta_eff,
                sigma_eff_deg: sigma_eff,
                beta1_deg: b1_eff.min(b1_ter),
                level: level_for(&mcfg, ratio, margin, f64::INFINITY),
                yaw_rate_dps: r_dps,
                overturned: tip.as_ref().is_some_and(|tp| tp.past_threshold(beta_t)),
            });
        }
        let t_ns = t0_ns + (t * 1e9) as i64;
        let mut emit = |slot: usize, sensor: &str, mut fr: Frame, rng: &mut Rng| {
            if fault_on("dropout", sensor, t) {
                return;
            }
            if fault_on("stuck", sensor, t) {
                if let Some(prev) = stuck[slot] {
                    fr.data = prev.data;
                }
            } else {
                stuck[slot] = Some(fr);
            }
            fr.t_ns = t_ns + (rng.uniform() * s.jitter_ms * 1e6) as i64;
            frames.push(fr);
        };
        if s.inclinometer_hz > 0.0 && t >= next[0] - 1e-12 {
            next[0] += 1.0 / s.inclinometer_hz;
            let u = mount.inverse_transform_vector(&up_body);
            let pitch = (-u.x).asin().to_degrees() + s.angle_noise_deg * rng.gauss();
            let roll = u.y.atan2(u.z).to_degrees() + s.angle_noise_deg * rng.gauss();
            let fom = if fault_on("degraded", "inclination", t) {
                1
            } else {
                0
            };
            emit(
                0,
                "inclination",
                encode::ssi2(sa_incl, pitch, roll, fom, 0),
                &mut rng,
            );
        }
        if s.imu_hz > 0.0 && t >= next[1] - 1e-12 {
            next[1] += 1.0 / s.imu_hz;
            let vib = (2.0 * std::f64::consts::PI * s.vibration_hz * t).sin();
            let fs = mount.inverse_transform_vector(&f_body);
            let n = |k: usize, rng: &mut Rng| {
                s.accel_noise_mps2 * rng.gauss() + s.vibration_mps2.axis(k) * vib
            };
            let (ax, ay, az) = (
                fs.x + n(0, &mut rng),
                fs.y + n(1, &mut rng),
                fs.z + n(2, &mut rng),
            );
            emit(
                1,
                "acceleration",
                encode::accs(sa_acc, ax, ay, az, 0),
                &mut rng,
            );
            let w = mount.inverse_transform_vector(&omega_dps);
            let g = |c: f64, k: usize, rng: &mut Rng| {
                c + s.gyro_bias_dps.axis(k) + s.gyro_noise_dps * rng.gauss()
            };
            // ARI order: pitch rate (y), roll rate (x), yaw rate (z).
            let (gx, gy, gz) = (
                g(w.x, 0, &mut rng),
                g(w.y, 1, &mut rng),
                g(w.z, 2, &mut rng),
            );
            emit(
                2,
                "angular_rate",
                encode::ari(sa_rate, gy, gx, gz, 0),
                &mut rng,
            );
        }
        if s.heading_hz > 0.0 && t >= next[2] - 1e-12 {
            next[2] += 1.0 / s.heading_hz;
            let noise = rng.noise(s.heading_noise_deg);
            emit(
                3,
                "heading",
                encode::vessel_heading(sa_head, heading + noise, 0),
                &mut rng,
            );
        }
        if s.speed_hz > 0.0 && t >= next[3] - 1e-12 {
            next[3] += 1.0 / s.speed_hz;
            let noise = rng.noise(s.speed_noise_mps);
            emit(
                4,
                "speed",
                encode::ground_speed(sa_speed, v + noise, 0),
                &mut rng,
            );
        }
        if let Some(st) = &sc.state {
            if let (Some(sa), true) = (hitch_sa, st.hitch_rate() > 0.0 && t >= next[4] - 1e-12) {
                next[4] += 1.0 / st.hitch_rate();
                emit(
                    5,
                    "hitch",
                    encode::hitch(sa, front_hitch, Some(hitch), 0),
                    &mut rng,
                );
            }
            if let (Some((sa, layout)), true) =
                (&fill_sensor, st.fill_rate() > 0.0 && t >= next[5] - 1e-12)
            {
                next[5] += 1.0 / st.fill_rate();
                emit(
                    6,
                    "fill_level",
                    encode::custom(layout, *sa, &[(Quantity::FillPct, fill)], 0),
                    &mut rng,
                );
            }
        }
        if let Some(origin) = sc.scenario.origin.filter(|_| !position_sensors.is_empty()) {
            let rapid = s.position_hz > 0.0 && t >= position_next[0] - 1e-12;
            let full = t >= position_next[1] - 1e-12;
            if rapid {
                position_next[0] += 1.0 / s.position_hz;
            }
            if full {
                position_next[1] += 1.0;
            }
            let (lat, lon) = origin.offset(px, py);
            let late = t_ns + (rng.uniform() * s.jitter_ms * 1e6) as i64;
            for &(sa, kind) in &position_sensors {
                if fault_on("dropout", "position", t) {
                    continue;
                }
                match kind {
                    MessageKind::PositionRapid if rapid => {
                        frames.push(encode::position_rapid(sa, lat, lon, late));
                    }
                    MessageKind::VehiclePosition if rapid => {
                        frames.push(encode::vehicle_position(sa, lat, lon, late));
                    }
                    MessageKind::GnssPosition if full => {
                        // Method 8: simulated. Its frames keep their order (a stable sort
                        // of one time).
                        let unix_s = late as f64 / 1e9;
                        frames.extend(encode::gnss_position(
                            sa, lat, lon, 8, unix_s, fast_seq, late,
                        ));
                        fast_seq = (fast_seq + 1) % 8;
                    }
                    _ => {}
                }
            }
        }
        for f in sc
            .fault
            .iter()
            .filter(|f| f.kind == "unrelated_traffic" && t >= f.from_s && t < f.to_s)
        {
            while unrelated_next <= t && f.rate_hz > 0.0 {
                unrelated_next += 1.0 / f.rate_hz;
                // EEC1-like engine traffic from SA 0x00 with changing bytes.
                k += 1;
                let d = [
                    0xF0,
                    0xFF,
                    (k & 0xFF) as u8,
                    (k >> 8) as u8,
                    0x00,
                    0xFF,
                    0xFF,
                    0xFF,
                ];
                if let Some(mut fr) = Frame::data(0x0CF0_0400, true, &d, 0) {
                    fr.t_ns = t_ns;
                    frames.push(fr);
                }
            }
        }
        t += dt;
        seg_t += dt;
        if seg_t >= seg.duration_s - 1e-9 && seg_i + 1 < sc.path.len() {
            seg_i += 1;
            seg_t = 0.0;
        }
    }
    frames.sort_by_key(|f| f.t_ns);
    let iface: crate::can::candump::IfaceName = "can0".try_into().expect("short name");
    Ok((
        frames
            .into_iter()
            .map(|frame| LogFrame {
                iface: iface.clone(),
                frame,
            })
            .collect(),
        truth,
    ))
}

/// The truth as CSV (with the implement state's columns after the level when the
/// scenario has a `[state]`, and `overturned` last when the tractor goes over).
pub fn truth_csv(truth: &[Truth]) -> String {
    use std::fmt::Write as _;
    let stateful = truth.iter().any(|t| t.hitch_pct.is_finite());
    let overturns = truth.iter().any(|t| t.overturned);
    let mut s = String::from("t_s,beta_deg,sigma_deg,beta_eff_deg,sigma_eff_deg,beta1_deg,level");
    if stateful {
        s += ",hitch_pct,fill_pct";
    }
    s += if overturns { ",overturned\n" } else { "\n" };
    let f = |v: f64| {
        if v.is_finite() {
            format!("{v:.4}")
        } else {
            String::new()
        }
    };
    for t in truth {
        let _ = write!(
            s,
            "{:.3},{},{},{},{},{},{}",
            t.t_s,
            f(t.beta_deg),
            f(t.sigma_deg),
            f(t.beta_eff_deg),
            f(t.sigma_eff_deg),
            f(t.beta1_deg),
            t.level.name()
        );
        if stateful {
            let _ = write!(s, ",{:.1},{:.1}", t.hitch_pct, t.fill_pct);
        }
        if overturns {
            s += if t.overturned { ",1" } else { ",0" };
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_planar_grid_has_the_plane_slope_and_aspect() {
        // Heights falling 0.2679 m per metre toward the east: 15°, fall line east (90°).
        let drop = 15f64.to_radians().tan() * 10.0;
        let row: Vec<f64> = (0..5).map(|k| -drop * k as f64).collect();
        let t = Terrain {
            slope_deg: 0.0,
            aspect_deg: 0.0,
            grid_heights_m: Some(vec![row.clone(), row.clone(), row]),
            grid_cell_m: 10.0,
            start_xy_m: [0.0, 0.0],
        };
        for (x, y) in [(5.0, 5.0), (33.0, 12.0), (-10.0, 100.0)] {
            let (s, a) = t.slope_at(x, y);
            assert!(
                (s - 15.0).abs() < 1e-9 && (a - 90.0).abs() < 1e-9,
                "{s} {a}"
            );
        }
    }

    #[test]
    fn a_hill_slopes_away_from_its_top() {
        let g = vec![
            vec![0.0, 0.0, 0.0],
            vec![0.0, 5.0, 0.0],
            vec![0.0, 0.0, 0.0],
        ];
        let t = Terrain {
            slope_deg: 0.0,
            aspect_deg: 0.0,
            grid_heights_m: Some(g),
            grid_cell_m: 10.0,
            start_xy_m: [0.0; 2],
        };
        // South-west of the top the ground falls toward the south-west.
        let (s, a) = t.slope_at(5.0, 5.0);
        assert!(s > 10.0 && (a - 225.0).abs() < 1e-6, "{s} {a}");
    }
}
