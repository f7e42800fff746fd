//! Attitude estimator: body-frame measurements in, the slope the tractor stands on
//! (terrain β, σ: gravity only) and the slope it effectively has to resist (β_eff, σ_eff:
//! gravity plus the inertial load of turning and braking) out. Pure: fed measurements
//! with their timestamps, never reads a clock, allocates nothing per measurement.
//!
//! Conventions (ISO 8855 body frame: x forward, y left, z up). At rest the specific
//! force is f = |g|·(sin β cos σ, sin β sin σ, cos β), so β = acos(f_z/|f|) and
//! σ = atan2(f_y, f_x): σ = 0 front uphill, σ = +90° left side uphill. A left turn
//! (yaw rate r > 0 about +z) at speed v adds v·r along +y: the inner (left) wheels
//! unload, exactly as if the left side were uphill.
//!
//! Sources, in order of preference for the terrain slope: a fresh inclinometer; else the
//! IMU attitude (Mahony-type complementary filter on SO(3), gyro propagated,
//! accelerometer-corrected after removing the kinematic acceleration, and only while
//! |f| is near g). The effective slope is built from the terrain "up" vector and the
//! low-pass-filtered kinematic acceleration (speed derivative, speed × yaw rate), so
//! engine vibration is not amplified into it; group delay of that filter: 2τ = 80 ms.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;

use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector3};

use crate::can::input::{MAX_SENSORS, Measurement};
use crate::can::profile::{AngleConvention, InclinationReference, Reading, SensorProfile};
use crate::settling::{AgreementWindow, StandingWindow};
use crate::tyre_roll::TyreRoll;
pub use crate::vehicle::AttitudeFilter;
use crate::vehicle::GRAVITY_MPS2;
use crate::vehicle::HitchSide;
use alloc::sync::Arc;

/// The largest yaw acceleration the lateral term is carried over a sample's age with,
/// rad/s² (about 290 °/s²: a full steering lock at speed in a fraction of a second).
const MAX_YAW_ACCEL_RPS2: f64 = 5.0;

/// A heading this far from the attitude's yaw re-sets the yaw instead of correcting it.
const HEADING_REALIGN_RAD: f64 = 0.17;
/// The complementary filter corrects the yaw with a heading's error for this long.
const HEADING_HOLD_NS: i64 = 300_000_000;

/// Tunables, with defaults fit for a tractor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    /// An input older than this is stale, ns.
    pub inclination_timeout_ns: i64,
    pub imu_timeout_ns: i64,
    pub speed_timeout_ns: i64,
    pub heading_timeout_ns: i64,
    /// Hitch positions (ISOBUS sends them at 10 Hz) and tank fills.
    pub hitch_timeout_ns: i64,
    pub fill_timeout_ns: i64,
    /// Mahony proportional and integral gains (rad/s per rad of error, 1/s²).
    pub mahony_kp: f64,
    pub mahony_ki: f64,
    /// For this long after the first accelerometer sample the filter converges fast
    /// (gain `startup_kp`, no integral, no gate): the first sample may be far off.
    pub startup_ns: i64,
    pub startup_kp: f64,
    /// Accelerometer correction only while | |f − a_kin| − g | < this fraction of g.
    pub accel_gate: f64,
    /// Time constant of each of the two cascaded low-pass poles on the accelerometer
    /// (engine vibration) and on the kinematic acceleration subtracted from it, s.
    pub kinematic_tau_s: f64,
    /// Time constant of the one pole on the lateral term (speed × yaw rate) of the
    /// effective slope, s: the gyro is not vibration-limited, so a short τ keeps its noise
    /// out without delaying the turn.
    pub lateral_tau_s: f64,
    /// Time constant of the speed-derivative low-pass, s.
    pub speed_derivative_tau_s: f64,
    /// Below this β the orientation σ is undefined (flagged, reported NaN).
    pub sigma_min_beta_deg: f64,
    /// Standing still (speed below `still_speed_mps` for `still_after_ns`, gyro below
    /// `still_rate_dps` once corrected) the gyro's bias is its reading: learned with this
    /// time constant, s.
    pub still_speed_mps: f64,
    pub still_after_ns: i64,
    pub still_rate_dps: f64,
    pub still_bias_tau_s: f64,
    /// Time constant of the low-pass on the yaw acceleration that carries the lateral term
    /// over the gyro sample's age, s.
    pub yaw_accel_tau_s: f64,
    /// Which filter turns the IMU into an attitude.
    pub attitude_filter: AttitudeFilter,
    /// The complementary filter's integral gain for this long after the start while the
    /// bias has not been seen standing still (a drive entered on the move), 1/s².
    pub early_bias_ns: i64,
    pub early_bias_ki: f64,
    /// The heading sensor aids the IMU's yaw (and so its yaw-axis gyro bias) while the
    /// tractor moves forward at least `heading_min_speed_mps`: gains of the
    /// complementary filter's yaw correction, and the heading's noise for the Kalman
    /// filter.
    pub heading_aiding: bool,
    pub heading_min_speed_mps: f64,
    pub heading_kp: f64,
    pub heading_ki: f64,
    pub heading_noise_rad: f64,
    /// Error-state Kalman filter only: gyro white noise (rad/s per sample), gyro bias
    /// random walk (rad/s per √s), the accelerometer direction's noise (rad), and the
    /// initial attitude and bias uncertainties (rad, rad/s).
    pub eskf_gyro_noise_rps: f64,
    pub eskf_bias_walk_rps: f64,
    pub eskf_accel_dir_rad: f64,
    pub eskf_initial_rad: f64,
    pub eskf_initial_bias_rps: f64,
    /// The IMU's attitude is published once the 99 % bound on its tilt is this small
    /// (deg); until then, and while the first data are awaited, the estimate says
    /// SETTLING (`crate::settling`).
    pub settle_beta_deg: f64,
    /// For this long after the first measurement a terrain source that has not sent yet
    /// is awaited (SETTLING), not missing (FAULT), ns.
    pub first_data_grace_ns: i64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            inclination_timeout_ns: 500_000_000,
            imu_timeout_ns: 200_000_000,
            speed_timeout_ns: 1_000_000_000,
            heading_timeout_ns: 2_000_000_000,
            hitch_timeout_ns: 1_000_000_000,
            fill_timeout_ns: 3_000_000_000,
            mahony_kp: 0.3,
            mahony_ki: 0.02,
            startup_ns: 3_000_000_000,
            startup_kp: 2.0,
            accel_gate: 0.15,
            kinematic_tau_s: 0.04,
            lateral_tau_s: 0.0,
            speed_derivative_tau_s: 0.15,
            sigma_min_beta_deg: 0.5,
            still_speed_mps: 0.05,
            still_after_ns: 1_000_000_000,
            still_rate_dps: 2.0,
            still_bias_tau_s: 1.0,
            yaw_accel_tau_s: 0.01,
            attitude_filter: AttitudeFilter::Mahony,
            early_bias_ns: 60_000_000_000,
            early_bias_ki: 0.1,
            heading_aiding: true,
            heading_min_speed_mps: 0.5,
            heading_kp: 0.3,
            heading_ki: 0.02,
            heading_noise_rad: 1f64.to_radians(),
            eskf_gyro_noise_rps: 0.2f64.to_radians(),
            eskf_bias_walk_rps: 0.0005f64.to_radians(),
            eskf_accel_dir_rad: 0.4,
            eskf_initial_rad: 5f64.to_radians(),
            eskf_initial_bias_rps: 0.5f64.to_radians(),
            settle_beta_deg: 0.5,
            first_data_grace_ns: 500_000_000,
        }
    }
}

/// Flags of an [`Estimate`] (bits; the published payload carries them as they are).
pub mod flags {
    /// No fresh inclinometer reading.
    pub const STALE_INCLINATION: u32 = 1 << 0;
    /// No fresh IMU (gyro + accelerometer).
    pub const STALE_IMU: u32 = 1 << 1;
    /// No fresh terrain slope from any source: blind.
    pub const NO_TERRAIN: u32 = 1 << 2;
    pub const NO_HEADING: u32 = 1 << 3;
    /// No fresh speed: the effective slope lacks the turning/braking part.
    pub const NO_SPEED: u32 = 1 << 4;
    pub const NO_YAW_RATE: u32 = 1 << 5;
    /// A source reported a degraded figure of merit.
    pub const DEGRADED: u32 = 1 << 6;
    /// β below the threshold: σ is undefined.
    pub const SIGMA_UNDEFINED: u32 = 1 << 7;
    /// The IMU accelerometer correction is suspended (|f| far from g).
    pub const ACCEL_REJECTED: u32 = 1 << 8;
    /// Set by the monitor: the active implement rides on a hitch whose position is not
    /// known (no sensor, stale, not available): its worst position is assumed.
    pub const HITCH_UNKNOWN: u32 = 1 << 9;
    /// Set by the monitor: the active implement's payload fill is not known: its worst
    /// fill is assumed.
    pub const FILL_UNKNOWN: u32 = 1 << 10;
    /// The attitude is not known yet (start-up, a restart, the IMU back after a gap): the
    /// IMU's estimate is settling, or the first data are awaited. No slope is given; the
    /// level is SETTLING.
    pub const ATTITUDE_SETTLING: u32 = 1 << 11;
    /// The slope comes from the IMU's attitude (no inclinometer configured, or it is
    /// silent).
    pub const IMU_SLOPE: u32 = 1 << 12;
}

/// Which sensor roles the configuration has: a role it does not have is not flagged as
/// silent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Configured {
    pub inclination: bool,
    /// An accelerometer and a gyro: an attitude of its own.
    pub imu: bool,
    pub angular_rate: bool,
    pub heading: bool,
    pub speed: bool,
}

impl Configured {
    pub fn of(sensors: &[SensorProfile]) -> Configured {
        use crate::can::profile::Role;
        let has = |r: Role| sensors.iter().any(|s| s.role == r);
        Configured {
            inclination: has(Role::Inclination),
            imu: has(Role::Acceleration) && has(Role::AngularRate),
            angular_rate: has(Role::AngularRate),
            heading: has(Role::Heading),
            speed: has(Role::Speed),
        }
    }
}

/// A slope and orientation, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlopeAngles {
    pub beta_deg: f64,
    /// NaN when β is below `sigma_min_beta_deg`.
    pub sigma_deg: f64,
}

impl SlopeAngles {
    /// From an "up" (specific force) vector in the body frame.
    pub fn from_up(u: &Vector3<f64>, sigma_min_beta_deg: f64) -> SlopeAngles {
        // acos(z/|u|) as atan2 of the horizontal part over the vertical: the same angle,
        // better conditioned near level, and a few ns (crate::math) instead of ~20.
        let h = (u.x * u.x + u.y * u.y).sqrt();
        // (A zero or NaN vector has no direction: NaN, as acos of 0/0 gave.)
        let beta_deg = if (h == 0.0 && u.z == 0.0) || u.z.is_nan() {
            f64::NAN
        } else {
            crate::math::atan2(h, u.z).to_degrees()
        };
        let sigma_deg = if beta_deg < sigma_min_beta_deg {
            f64::NAN
        } else {
            crate::math::atan2(u.y, u.x).to_degrees()
        };
        SlopeAngles {
            beta_deg,
            sigma_deg,
        }
    }
}

/// What the estimator knows at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Time of the newest measurement used, ns.
    pub t_ns: i64,
    /// The ground's slope (gravity only); `None` when no source is fresh.
    pub terrain: Option<SlopeAngles>,
    /// Age of the terrain source at `now`, ns.
    pub terrain_age_ns: i64,
    /// The effective slope (gravity + turning + braking).
    pub effective: Option<SlopeAngles>,
    /// Clockwise from north.
    pub heading_deg: Option<f64>,
    /// Azimuth of the fall line (downhill), clockwise from north.
    pub aspect_deg: Option<f64>,
    pub speed_mps: Option<f64>,
    /// About body +z (positive: turning left).
    pub yaw_rate_dps: Option<f64>,
    /// Fresh hitch positions, 0–100 % (`None`: no sensor, stale, not available).
    pub rear_hitch_pct: Option<f64>,
    pub front_hitch_pct: Option<f64>,
    /// Fresh payload fill, 0–100 %.
    pub fill_pct: Option<f64>,
    /// The tyre roll taken out of the body's attitude to give the ground's (deg, right
    /// side down positive); `None` when no correction is applied.
    pub tyre_roll_deg: Option<f64>,
    pub flags: u32,
}

/// A position or fill in 0–100 % (half a percent of slack for a sender's rounding, then
/// clamped); anything else is not a value.
fn percentage(v: Option<f64>) -> Option<f64> {
    v.filter(|p| (-0.5..=100.5).contains(p))
        .map(|p| p.clamp(0.0, 100.0))
}

/// Two cascaded first-order low-pass poles; handles irregular sample times.
#[derive(Debug, Clone, Copy, Default, serde::Serialize, serde::Deserialize)]
struct LowPass2 {
    a: f64,
    b: f64,
    init: bool,
}

impl LowPass2 {
    fn update(&mut self, x: f64, dt_s: f64, tau_s: f64) -> f64 {
        if !self.init {
            self.a = x;
            self.b = x;
            self.init = true;
            return x;
        }
        let alpha = 1.0 - (-dt_s.max(0.0) / tau_s).exp();
        self.a += alpha * (x - self.a);
        self.b += alpha * (self.a - self.b);
        self.b
    }
}

/// The complementary attitude filter.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
struct Mahony {
    /// Body → world (world z up).
    q: UnitQuaternion<f64>,
    /// Integral of the correction (gyro bias estimate, negated), rad/s.
    integral: Vector3<f64>,
    initialised: bool,
    accel_rejected: bool,
    /// Error-state Kalman filter only: covariance of (attitude error, body frame; bias).
    p: Matrix6<f64>,
    /// The attitude's yaw has been set from a heading (before: only gravity's, any yaw).
    yaw_aligned: bool,
    /// The bias has been learned standing still at least once.
    bias_captured: bool,
    /// Settled on the move: the bias learned as far as gravity shows.
    bias_settled: bool,
    /// The last heading's error (measured minus estimated, rad) and when: the
    /// complementary filter corrects the yaw with it until the next.
    heading_error: Option<(i64, f64)>,
}

/// [v]×: the cross-product matrix.
fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

impl Mahony {
    fn new() -> Mahony {
        Mahony {
            q: UnitQuaternion::identity(),
            integral: Vector3::zeros(),
            initialised: false,
            accel_rejected: false,
            p: Matrix6::zeros(),
            yaw_aligned: false,
            bias_captured: false,
            bias_settled: false,
            heading_error: None,
        }
    }

    /// The compass heading (clockwise from north, rad) of the body's forward axis, the
    /// world frame being x east, y north, z up once the yaw is aligned.
    fn heading_rad(&self) -> f64 {
        let x = self.q * Vector3::x();
        x.x.atan2(x.y)
    }

    /// A heading measurement (rad, clockwise from north) at `t_ns`: the first, or one
    /// more than `HEADING_REALIGN_RAD` away (a course in reverse, a jump), sets the yaw
    /// (a rotation about the vertical: the tilt, hence β and σ, is untouched); the others
    /// correct the yaw and teach the bias (the yaw axis, which gravity does not show on
    /// level ground).
    fn heading(&mut self, heading_rad: f64, t_ns: i64, cfg: &EstimatorConfig) {
        let e = crate::model::wrap_pi(heading_rad - self.heading_rad());
        if !self.yaw_aligned || e.abs() > HEADING_REALIGN_RAD {
            self.q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -e) * self.q;
            self.yaw_aligned = true;
            self.heading_error = None;
            return;
        }
        match cfg.attitude_filter {
            AttitudeFilter::Mahony => self.heading_error = Some((t_ns, e)),
            AttitudeFilter::Eskf => {
                // ψ falls by a rotation about the world's up: H = −e_zᵀ·R (body error).
                let r = self.q.to_rotation_matrix();
                let row = -(r.matrix().transpose() * Vector3::z());
                let mut h = nalgebra::RowVector6::zeros();
                h.fixed_view_mut::<1, 3>(0, 0).copy_from(&row.transpose());
                let s = (h * self.p * h.transpose())[0] + cfg.heading_noise_rad.powi(2);
                let k = self.p * h.transpose() / s;
                self.correct(&(k * e), &(k * h));
            }
        }
    }

    /// The error-state Kalman filter's step: the nominal attitude propagated with the
    /// bias-corrected rate, the error covariance with it; then, when the accelerometer
    /// is usable, an update on the direction of gravity (the integral holds the negated
    /// bias, as the complementary filter's does).
    fn step_eskf(
        &mut self,
        omega: &Vector3<f64>,
        f_grav: Option<&Vector3<f64>>,
        dt_s: f64,
        startup: bool,
        cfg: &EstimatorConfig,
    ) {
        if self.p == Matrix6::zeros() {
            let (a, b) = (
                cfg.eskf_initial_rad.powi(2),
                cfg.eskf_initial_bias_rps.powi(2),
            );
            self.p = Matrix6::from_diagonal(&nalgebra::Vector6::new(a, a, a, b, b, b));
        }
        let w = omega + self.integral;
        self.q *= UnitQuaternion::from_scaled_axis(w * dt_s);
        // F = [[I − [w]× dt, −I dt], [0, I]].
        let mut f = Matrix6::identity();
        f.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() - skew(&w) * dt_s));
        f.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-Matrix3::identity() * dt_s));
        let qg = (cfg.eskf_gyro_noise_rps * dt_s).powi(2);
        let qb = cfg.eskf_bias_walk_rps.powi(2) * dt_s;
        self.p = f * self.p * f.transpose()
            + Matrix6::from_diagonal(&nalgebra::Vector6::new(qg, qg, qg, qb, qb, qb));
        self.accel_rejected = false;
        let Some(fm) = f_grav else { return };
        let n = fm.norm();
        if n <= 0.0 || (!startup && (n - GRAVITY_MPS2).abs() >= cfg.accel_gate * GRAVITY_MPS2) {
            self.accel_rejected = n > 0.0;
            return;
        }
        let up = self.up_body();
        // z = f/|f| ≈ up + [up]× δθ.
        let mut h = nalgebra::Matrix3x6::zeros();
        h.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&up));
        let r = Matrix3::identity() * cfg.eskf_accel_dir_rad.powi(2);
        let s = h * self.p * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else { return };
        let k = self.p * h.transpose() * s_inv;
        self.correct(&(k * (fm / n - up)), &(k * h));
    }

    /// A Kalman update's state correction `dx` injected into the nominal state, and the
    /// covariance shrunk by `kh` (gain × observation).
    fn correct(&mut self, dx: &nalgebra::Vector6<f64>, kh: &Matrix6<f64>) {
        self.q *= UnitQuaternion::from_scaled_axis(Vector3::new(dx[0], dx[1], dx[2]));
        // The bias grows by δb: the negated bias falls by it.
        self.integral -= Vector3::new(dx[3], dx[4], dx[5]);
        self.p = (Matrix6::identity() - kh) * self.p;
        self.p = (self.p + self.p.transpose()) * 0.5;
    }

    /// The estimated "up" in the body frame.
    fn up_body(&self) -> Vector3<f64> {
        self.q.inverse_transform_vector(&Vector3::z())
    }

    /// Aligns the attitude with a gravity-only specific force.
    fn align(&mut self, f_grav: &Vector3<f64>) {
        self.q = UnitQuaternion::rotation_between(f_grav, &Vector3::z()).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), core::f64::consts::PI)
        });
        self.initialised = true;
    }

    /// Sets the tilt to that of `up_body` (the body's up, any length), keeping the yaw
    /// a heading has set: a settled window or the inclinometer says where up is, not
    /// where north is.
    fn align_tilt(&mut self, up_body: &Vector3<f64>) {
        let keep = (self.initialised && self.yaw_aligned).then(|| self.heading_rad());
        self.align(up_body);
        if let Some(h) = keep {
            let e = crate::model::wrap_pi(h - self.heading_rad());
            self.q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -e) * self.q;
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        omega: &Vector3<f64>,
        f_grav: Option<&Vector3<f64>>,
        dt_s: f64,
        startup: bool,
        startup_elapsed_ns: i64,
        now_ns: i64,
        cfg: &EstimatorConfig,
    ) {
        if cfg.attitude_filter == AttitudeFilter::Eskf {
            return self.step_eskf(omega, f_grav, dt_s, startup, cfg);
        }
        let mut w = *omega;
        self.accel_rejected = false;
        // The heading's correction: about the world's up, toward the measured yaw.
        if let Some((t_h, e)) = self.heading_error {
            if now_ns - t_h <= HEADING_HOLD_NS {
                let e_body = self.q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -e));
                self.integral += e_body * (cfg.heading_ki * dt_s);
                w += e_body * cfg.heading_kp;
            } else {
                self.heading_error = None;
            }
        }
        if let Some(f) = f_grav {
            let n = f.norm();
            if startup && n > 0.0 {
                let e = (f / n).cross(&self.up_body());
                w += e * cfg.startup_kp;
            } else if (n - GRAVITY_MPS2).abs() < cfg.accel_gate * GRAVITY_MPS2 && n > 0.0 {
                // Error between the measured and the estimated up, body frame.
                let e = (f / n).cross(&self.up_body());
                // Until the bias has been seen standing (or for `early_bias_ns` after
                // the start), it is learned faster: a drive entered on the move.
                let early = !(self.bias_captured || self.bias_settled);
                let ki = if startup_elapsed_ns < cfg.early_bias_ns && early {
                    cfg.early_bias_ki
                } else {
                    cfg.mahony_ki
                };
                self.integral += e * (ki * dt_s);
                w += e * cfg.mahony_kp + self.integral;
            } else {
                self.accel_rejected = true;
                w += self.integral;
            }
        } else {
            w += self.integral;
        }
        let angle = w.norm() * dt_s;
        if angle > 0.0 {
            self.q *= small_rotation(&(w * dt_s), angle);
        }
    }
}

/// The rotation by the vector `v` of length `angle` (rad): nalgebra's
/// `from_scaled_axis`, with the half angle's sine and cosine from the small-angle series
/// (one gyro sample's turn is a milliradian or so; libm's sincos was a tenth of the frame).
fn small_rotation(v: &Vector3<f64>, angle: f64) -> UnitQuaternion<f64> {
    let (s, c) = crate::math::sin_cos_small(0.5 * angle);
    let axis = v * (s / angle);
    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(c, axis.x, axis.y, axis.z))
}

/// Per-sensor mounting rotations, precomputed.
#[derive(Debug, Clone)]
struct Mounts {
    r: [UnitQuaternion<f64>; MAX_SENSORS],
    reference: [InclinationReference; MAX_SENSORS],
    configured: Configured,
}

/// The estimator.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Estimator {
    // What the configuration decides is not state (a snapshot restores into an
    // estimator of the same configuration, which keeps its own).
    #[serde(skip)]
    cfg: EstimatorConfig,
    #[serde(skip, default = "Mounts::unset")]
    mounts: Mounts,
    // Inclinometer.
    incl_up: Vector3<f64>,
    incl_reference: InclinationReference,
    incl_t_ns: Option<i64>,
    incl_degraded: bool,
    // IMU.
    mahony: Mahony,
    accel: Vector3<f64>,
    /// Low-passed accelerometer (vibration removed) for the attitude correction.
    accel_lp: [LowPass2; 3],
    accel_t_ns: Option<i64>,
    first_accel_t_ns: Option<i64>,
    gyro: Vector3<f64>,
    gyro_t_ns: Option<i64>,
    imu_degraded: bool,
    // Kinematics.
    speed_mps: f64,
    speed_t_ns: Option<i64>,
    speed_rate: LowPass2,
    speed_prev: Option<(i64, f64)>,
    speed_dot_mps2: f64,
    /// The last speed difference over its interval, unsmoothed: the attitude correction
    /// compares it with the accelerometer, whose low-pass is about as slow (a smoothed
    /// one would lag the accelerometer and tilt the attitude whenever the speed changes).
    speed_dot_raw_mps2: f64,
    kin_x_eff: LowPass2,
    yaw_rate_rps: f64,
    /// The yaw acceleration (low-passed) and the yaw rate sample before.
    yaw_accel: LowPass2,
    yaw_prev: Option<(i64, f64)>,
    /// Since when the speed has been below `still_speed_mps`.
    still_since_ns: Option<i64>,
    kin_x: LowPass2,
    kin_y: LowPass2,
    kin_t_ns: Option<i64>,
    /// The kinematic acceleration through the accelerometer's own low-pass: what is
    /// subtracted from the low-passed accelerometer (same delay) to correct the attitude.
    kinematic_matched: Vector3<f64>,
    /// The lateral term's fast filter, and the kinematic acceleration the effective slope
    /// is built from.
    lateral: LowPass2,
    kinematic: Vector3<f64>,
    heading_deg: f64,
    heading_t_ns: Option<i64>,
    /// Implement state: the last valid value and when; a reading without one (not
    /// available, error, out of range) forgets it at once.
    rear_hitch: Option<(i64, f64)>,
    front_hitch: Option<(i64, f64)>,
    fill: Option<(i64, f64)>,
    last_t_ns: i64,
    /// The body's roll on its tyres, to turn its attitude into the ground's: shared with
    /// the pipeline (an 18 kB table: an implement switch or a snapshot copies a pointer).
    #[serde(skip)]
    tyre_roll: Option<Arc<TyreRoll>>,
    /// The roles the configuration has.
    #[serde(skip)]
    configured: Configured,
    /// The IMU's attitude may be published: set from a standing window, the
    /// inclinometer, or agreement on the move; lost with the IMU.
    imu_settled: bool,
    /// Aligned from one sample on the move: converge fast until then (ns).
    fast_until_ns: Option<i64>,
    standing: StandingWindow,
    agreement: AgreementWindow,
    /// The last gyro sample said "not rotating" (bias-corrected, below `still_rate_dps`).
    gyro_quiet: bool,
    /// The first measurement since the start or restart.
    started_ns: Option<i64>,
    /// The accelerometer low-pass's first sample (since the start or the IMU's return).
    lp_since_ns: Option<i64>,
}

impl Mounts {
    /// No sensor mounted (what a deserialised snapshot holds until restored).
    fn unset() -> Mounts {
        Mounts {
            r: [UnitQuaternion::identity(); MAX_SENSORS],
            reference: [InclinationReference::Gravity; MAX_SENSORS],
            configured: Configured::default(),
        }
    }
}

impl Estimator {
    pub fn new(cfg: EstimatorConfig, sensors: &[SensorProfile]) -> Estimator {
        let mut mounts = Mounts {
            configured: Configured::of(sensors),
            ..Mounts::unset()
        };
        for (i, s) in sensors.iter().take(MAX_SENSORS).enumerate() {
            let [r, p, y] = s.mounting_rpy_deg.map(f64::to_radians);
            mounts.r[i] = UnitQuaternion::from_euler_angles(r, p, y);
            mounts.reference[i] = s.inclination_reference;
        }
        Estimator::with_mounts(cfg, mounts)
    }

    /// Forgets everything measured (a replayed drive starting again): as new, with the
    /// same configuration and sensor mountings.
    pub fn restart(&mut self) {
        let tyre_roll = self.tyre_roll.take();
        *self = Estimator::with_mounts(self.cfg, self.mounts.clone());
        self.tyre_roll = tyre_roll;
    }

    /// Its windows' counts are ones a drive can reach (a restored snapshot is checked).
    pub fn is_consistent(&self) -> bool {
        self.agreement.is_consistent()
    }

    /// Takes what `snapshot` had measured (a deserialised estimator: an event's state),
    /// keeping this one's configuration, mountings and tyre roll.
    pub fn restore_from(&mut self, mut snapshot: Estimator) {
        snapshot.cfg = self.cfg;
        snapshot.mounts = self.mounts.clone();
        snapshot.configured = self.configured;
        snapshot.tyre_roll = self.tyre_roll.take();
        *self = snapshot;
    }

    /// The tyre roll table of the vehicle as it is now (`None`: the body's attitude is
    /// taken for the ground's). Shared, no allocation: an implement switch may call it.
    pub fn set_tyre_roll(&mut self, table: Option<Arc<TyreRoll>>) {
        self.tyre_roll = table;
    }

    fn with_mounts(cfg: EstimatorConfig, mounts: Mounts) -> Estimator {
        let configured = mounts.configured;
        Estimator {
            cfg,
            mounts,
            incl_up: Vector3::z(),
            incl_reference: InclinationReference::Gravity,
            incl_t_ns: None,
            incl_degraded: false,
            mahony: Mahony::new(),
            accel: Vector3::new(0.0, 0.0, GRAVITY_MPS2),
            accel_lp: [LowPass2::default(); 3],
            accel_t_ns: None,
            first_accel_t_ns: None,
            gyro: Vector3::zeros(),
            gyro_t_ns: None,
            imu_degraded: false,
            speed_mps: 0.0,
            speed_t_ns: None,
            speed_rate: LowPass2::default(),
            speed_prev: None,
            speed_dot_mps2: 0.0,
            speed_dot_raw_mps2: 0.0,
            kin_x_eff: LowPass2::default(),
            yaw_rate_rps: 0.0,
            yaw_accel: LowPass2::default(),
            yaw_prev: None,
            still_since_ns: None,
            kin_x: LowPass2::default(),
            kin_y: LowPass2::default(),
            kin_t_ns: None,
            kinematic_matched: Vector3::zeros(),
            lateral: LowPass2::default(),
            kinematic: Vector3::zeros(),
            heading_deg: 0.0,
            heading_t_ns: None,
            rear_hitch: None,
            front_hitch: None,
            fill: None,
            last_t_ns: 0,
            tyre_roll: None,
            configured,
            imu_settled: false,
            fast_until_ns: None,
            standing: StandingWindow::new(),
            agreement: AgreementWindow::new(),
            gyro_quiet: false,
            started_ns: None,
            lp_since_ns: None,
        }
    }

    fn fresh(t: Option<i64>, now: i64, timeout: i64) -> bool {
        t.is_some_and(|t| now - t <= timeout && now >= t - timeout)
    }

    /// The "up" unit vector of an inclinometer's two angles (body-signed: pitch positive
    /// nose down, roll positive right side down).
    pub fn up_from_angles(
        pitch_deg: f64,
        roll_deg: f64,
        convention: AngleConvention,
    ) -> Vector3<f64> {
        let (sp, cp) = pitch_deg.to_radians().sin_cos();
        let (sr, cr) = roll_deg.to_radians().sin_cos();
        match convention {
            AngleConvention::Euler => Vector3::new(-sp, sr * cp, cr * cp),
            AngleConvention::PerAxis => {
                let (x, y) = (-sp, sr);
                Vector3::new(x, y, (1.0 - x * x - y * y).max(0.0).sqrt())
            }
        }
    }

    /// The delay-matched kinematic acceleration (body frame) the attitude correction
    /// subtracts from the low-passed accelerometer.
    fn kinematic_now(&self, now: i64) -> Vector3<f64> {
        let speed_ok = Self::fresh(self.speed_t_ns, now, self.cfg.speed_timeout_ns);
        if speed_ok {
            self.kinematic_matched
        } else {
            Vector3::zeros()
        }
    }

    /// Feeds one measurement.
    pub fn handle_measurement(&mut self, m: &Measurement) {
        let t = m.t_ns;
        self.last_t_ns = self.last_t_ns.max(t);
        self.started_ns.get_or_insert(t);
        let i = usize::from(m.sensor).min(MAX_SENSORS - 1);
        let mount = self.mounts.r[i];
        match m.reading {
            Reading::Inclination {
                pitch_deg: Some(p),
                roll_deg: Some(r),
                convention,
                degraded,
            } => {
                self.incl_up = mount * Self::up_from_angles(p, r, convention);
                self.incl_reference = self.mounts.reference[i];
                self.incl_t_ns = Some(t);
                self.incl_degraded = degraded;
                if !self.imu_settled {
                    // The inclinometer knows the body's up at once: the IMU starts from
                    // it, settled (both are on the body).
                    let up = match self.incl_reference {
                        InclinationReference::Gravity => self.incl_up,
                        InclinationReference::SpecificForce => {
                            self.incl_up * GRAVITY_MPS2 - self.kinematic_now(t)
                        }
                    };
                    self.settle_at(&up);
                }
            }
            Reading::SpecificForce {
                mps2: [Some(x), Some(y), Some(z)],
                degraded,
            } => {
                if self
                    .accel_t_ns
                    .is_some_and(|t0| t.saturating_sub(t0) > self.cfg.imu_timeout_ns)
                {
                    self.imu_lost();
                }
                self.accel = mount * Vector3::new(x, y, z);
                self.lp_since_ns.get_or_insert(t);
                let dt = self.accel_t_ns.map_or(0.0, |t0| (t - t0) as f64 * 1e-9);
                let tau = self.cfg.kinematic_tau_s;
                for k in 0..3 {
                    self.accel_lp[k].update(self.accel[k], dt, tau);
                }
                self.accel_t_ns = Some(t);
                self.first_accel_t_ns.get_or_insert(t);
                self.imu_degraded = degraded;
                if !self.mahony.initialised {
                    // A first attitude from one sample, to converge from (fast, for
                    // `startup_ns`); published only once settled.
                    let f = self.accel - self.kinematic_now(t);
                    self.mahony.align(&f);
                    self.fast_until_ns = Some(t.saturating_add(self.cfg.startup_ns));
                }
                if !self.imu_settled {
                    // The low-passed accelerometer (vibration down 13× at 14 Hz), once
                    // its filter has forgotten its first sample.
                    let warm = t.saturating_sub(self.lp_since_ns.unwrap_or(t)) >= 3 * self.tau_ns();
                    if !warm {
                    } else if self.standing_now(t) {
                        let lp = Vector3::new(
                            self.accel_lp[0].b,
                            self.accel_lp[1].b,
                            self.accel_lp[2].b,
                        );
                        self.standing.push_accel(t, &lp);
                        let bound = self.standing.tilt_bound_rad();
                        if bound <= self.cfg.settle_beta_deg.to_radians() {
                            self.settle_from_window(bound);
                        }
                    } else {
                        self.standing.reset();
                    }
                }
            }
            Reading::AngularRate { dps, degraded } => {
                let w = mount
                    * Vector3::new(
                        dps[0].unwrap_or(0.0),
                        dps[1].unwrap_or(0.0),
                        dps[2].unwrap_or(0.0),
                    );
                let w = w.map(f64::to_radians);
                let full = dps.iter().all(Option::is_some);
                if full
                    && self
                        .gyro_t_ns
                        .is_some_and(|t0| t.saturating_sub(t0) > self.cfg.imu_timeout_ns)
                {
                    self.imu_lost();
                }
                if full {
                    self.gyro_quiet =
                        (w + self.mahony.integral).norm() < self.cfg.still_rate_dps.to_radians();
                    if !self.imu_settled && self.standing_now(t) {
                        self.standing.push_gyro(&w);
                    }
                }
                if full && self.standing_still(t) {
                    // No rotation: the reading is the bias (the integral is its negative).
                    let b = &mut self.mahony.integral;
                    let still = (w + *b).norm() < self.cfg.still_rate_dps.to_radians();
                    if let (Some(prev), true) = (self.gyro_t_ns, still) {
                        let dt = ((t - prev) as f64 * 1e-9).clamp(0.0, 0.1);
                        *b += (-w - *b) * (dt / self.cfg.still_bias_tau_s).min(1.0);
                        self.mahony.bias_captured = true;
                    }
                }
                if let Some(z) = dps[2] {
                    self.yaw_rate_rps =
                        (mount * Vector3::new(0.0, 0.0, z)).z.to_radians() + self.mahony.integral.z;
                    if let Some((t0, r0)) = self.yaw_prev {
                        let dt = (t - t0) as f64 * 1e-9;
                        if dt > 1e-4 && dt < 0.1 {
                            self.yaw_accel.update(
                                (self.yaw_rate_rps - r0) / dt,
                                dt,
                                self.cfg.yaw_accel_tau_s,
                            );
                        }
                    }
                    self.yaw_prev = Some((t, self.yaw_rate_rps));
                }
                self.imu_degraded |= degraded;
                if let (Some(prev), true) = (self.gyro_t_ns, full) {
                    let dt = (t - prev) as f64 * 1e-9;
                    if dt > 0.0 && dt < 0.5 && self.mahony.initialised {
                        let accel_fresh = Self::fresh(self.accel_t_ns, t, self.cfg.imu_timeout_ns);
                        let lp = Vector3::new(
                            self.accel_lp[0].b,
                            self.accel_lp[1].b,
                            self.accel_lp[2].b,
                        );
                        let f_grav = lp - self.kinematic_now(t);
                        let startup = self.fast_until_ns.is_some_and(|u| t < u);
                        if accel_fresh && !startup && !self.imu_settled {
                            self.judge_agreement(t, &f_grav);
                        }
                        self.mahony.step(
                            &w,
                            accel_fresh.then_some(&f_grav),
                            dt,
                            startup,
                            self.first_accel_t_ns.map_or(0, |t0| t - t0),
                            t,
                            &self.cfg,
                        );
                    }
                }
                self.gyro = w;
                self.gyro_t_ns = Some(t);
                self.update_kinematics(t);
            }
            Reading::Speed {
                mps: Some(v),
                forward,
            } => {
                let v = if forward == Some(false) { -v } else { v };
                if let Some((t0, v0)) = self.speed_prev {
                    let dt = (t - t0) as f64 * 1e-9;
                    if dt > 1e-4 && dt < 2.0 {
                        self.speed_dot_raw_mps2 = (v - v0) / dt;
                        self.speed_dot_mps2 = self.speed_rate.update(
                            (v - v0) / dt,
                            dt,
                            self.cfg.speed_derivative_tau_s,
                        );
                    }
                }
                self.speed_prev = Some((t, v));
                if v.abs() < self.cfg.still_speed_mps {
                    self.still_since_ns.get_or_insert(t);
                } else {
                    self.still_since_ns = None;
                }
                self.speed_mps = v;
                self.speed_t_ns = Some(t);
                self.update_kinematics(t);
            }
            Reading::Heading { deg: Some(h), .. } => {
                self.heading_deg = crate::math::rem_euclid(h, 360.0);
                self.heading_t_ns = Some(t);
                // Aiding the yaw only while moving forward: a course over ground is
                // noise standing still and the wrong way round in reverse.
                let moving = Self::fresh(self.speed_t_ns, t, self.cfg.speed_timeout_ns)
                    && self.speed_mps >= self.cfg.heading_min_speed_mps;
                if self.mahony.initialised && moving && self.cfg.heading_aiding {
                    self.mahony.heading(h.to_radians(), t, &self.cfg);
                }
            }
            Reading::Hitch {
                position_pct,
                front,
                ..
            } => {
                let slot = if front {
                    &mut self.front_hitch
                } else {
                    &mut self.rear_hitch
                };
                *slot = percentage(position_pct).map(|p| (t, p));
            }
            Reading::FillLevel { pct } => self.fill = percentage(pct).map(|p| (t, p)),
            // Readings with a missing component carry nothing usable; the input stage
            // counted why.
            _ => {}
        }
    }

    /// The IMU's samples stopped for longer than its timeout: the attitude is no longer
    /// known (the tractor may have moved meanwhile). It settles again when they return;
    /// the gyro bias learned is kept.
    fn imu_lost(&mut self) {
        self.imu_settled = false;
        self.mahony.initialised = false;
        self.mahony.heading_error = None;
        self.fast_until_ns = None;
        self.standing.reset();
        self.agreement.reset();
        for lp in &mut self.accel_lp {
            *lp = LowPass2::default();
        }
        self.lp_since_ns = None;
    }

    /// The accelerometer low-pass's time constant, ns.
    fn tau_ns(&self) -> i64 {
        (self.cfg.kinematic_tau_s * 1e9) as i64
    }

    /// Standing still as far as can be told at `t`: the gyro quiet and, where the speed
    /// is known, the speed below `still_speed_mps` (without a fresh speed the gyro
    /// alone decides: a straight, steady drive without one cannot be told from standing).
    fn standing_now(&self, t: i64) -> bool {
        let speed_says = !Self::fresh(self.speed_t_ns, t, self.cfg.speed_timeout_ns)
            || self.speed_mps.abs() < self.cfg.still_speed_mps;
        self.gyro_quiet && speed_says
    }

    /// The attitude's tilt from `up` (the body's up), settled.
    fn settle_at(&mut self, up: &Vector3<f64>) {
        if up.norm() <= 0.0 {
            return;
        }
        self.mahony.align_tilt(up);
        self.imu_settled = true;
        self.fast_until_ns = None;
        self.standing.reset();
        self.agreement.reset();
    }

    /// A standing window within the bound: its mean is the tilt, its gyro mean the bias.
    fn settle_from_window(&mut self, bound_rad: f64) {
        let up = self.standing.mean_accel();
        let bias = self.standing.gyro_mean();
        self.settle_at(&up);
        if let Some(b) = bias {
            self.mahony.integral = -b;
            self.mahony.bias_captured = true;
        }
        // The Kalman filter starts from what the window knows.
        let a = (bound_rad / 3.0).max(0.1f64.to_radians()).powi(2);
        let b = 0.05f64.to_radians().powi(2);
        self.mahony.p = Matrix6::from_diagonal(&nalgebra::Vector6::new(a, a, a, b, b, b));
    }

    /// On the move: the disagreement of the accelerometer (kinematics removed) with the
    /// attitude; settled once its bound is within `settle_beta_deg`.
    fn judge_agreement(&mut self, t: i64, f_grav: &Vector3<f64>) {
        let n = f_grav.norm();
        if n <= 0.0 || (n - GRAVITY_MPS2).abs() >= self.cfg.accel_gate * GRAVITY_MPS2 {
            return;
        }
        let e = (f_grav / n).cross(&self.mahony.up_body());
        self.agreement.push(t, &e);
        let transient_over = self.mahony.bias_captured
            || self
                .fast_until_ns
                .is_some_and(|u| t.saturating_sub(u) >= self.bias_transient_ns());
        if transient_over
            && self.agreement.error_bound_rad(&self.mahony.up_body())
                <= self.cfg.settle_beta_deg.to_radians()
        {
            self.imu_settled = true;
            self.standing.reset();
            // The bias has been learned as far as the agreement shows: the integral
            // goes back to its slow gain (a fast one would keep integrating noise).
            self.mahony.bias_settled = true;
        }
    }

    /// How long after its fast start the complementary filter needs on the move for the
    /// error of a gyro bias it has not yet learned to decay below 0.1°, ns: the error
    /// starts at most at b/Kp (b the largest bias expected, `eskf_initial_bias_rps`) and
    /// its PI loop's envelope decays as e^(−Kp t / 2) whatever the integral gain. The
    /// agreement window cannot see this transient (it swings with a period of tens of
    /// seconds), so it is waited out. 19 s with the default gains.
    fn bias_transient_ns(&self) -> i64 {
        let kp = self.cfg.mahony_kp;
        let start_rad = self.cfg.eskf_initial_bias_rps / kp;
        let decays = (start_rad / 0.1f64.to_radians()).ln().max(0.0);
        (decays * 2.0 / kp * 1e9) as i64
    }

    /// The speed has said "standing" for a while and is still fresh.
    fn standing_still(&self, t: i64) -> bool {
        Self::fresh(self.speed_t_ns, t, self.cfg.speed_timeout_ns)
            && self
                .still_since_ns
                .is_some_and(|t0| t - t0 >= self.cfg.still_after_ns)
    }

    fn update_kinematics(&mut self, t: i64) {
        let yaw_ok = Self::fresh(self.gyro_t_ns, t, self.cfg.imu_timeout_ns);
        let speed_ok = Self::fresh(self.speed_t_ns, t, self.cfg.speed_timeout_ns);
        let dt = self.kin_t_ns.map_or(0.0, |t0| (t - t0) as f64 * 1e-9);
        self.kin_t_ns = Some(t);
        let (ax, ax_raw) = if speed_ok {
            (self.speed_dot_mps2, self.speed_dot_raw_mps2)
        } else {
            (0.0, 0.0)
        };
        let ay = if speed_ok && yaw_ok {
            self.speed_mps * self.yaw_rate_rps
        } else {
            0.0
        };
        let tau = self.cfg.kinematic_tau_s;
        self.kinematic_matched = Vector3::new(
            self.kin_x.update(ax_raw, dt, tau),
            self.kin_y.update(ay, dt, tau),
            0.0,
        );
        let longitudinal = self.kin_x_eff.update(ax, dt, tau);
        let lateral = if self.cfg.lateral_tau_s > 0.0 {
            self.lateral.update(ay, dt, self.cfg.lateral_tau_s)
        } else {
            ay
        };
        self.kinematic = Vector3::new(longitudinal, lateral, 0.0);
    }

    /// The estimate at `now_ns` (freshness judged against it).
    pub fn estimate(&self, now_ns: i64) -> Estimate {
        let c = &self.cfg;
        let mut fl = 0u32;
        let incl_ok = Self::fresh(self.incl_t_ns, now_ns, c.inclination_timeout_ns);
        let imu_fresh = self.mahony.initialised
            && Self::fresh(self.gyro_t_ns, now_ns, c.imu_timeout_ns)
            && Self::fresh(self.accel_t_ns, now_ns, c.imu_timeout_ns);
        let imu_ok = imu_fresh && self.imu_settled;
        let speed_ok = Self::fresh(self.speed_t_ns, now_ns, c.speed_timeout_ns);
        let yaw_ok = Self::fresh(self.gyro_t_ns, now_ns, c.imu_timeout_ns);
        let heading_ok = Self::fresh(self.heading_t_ns, now_ns, c.heading_timeout_ns);
        // A sensor is flagged silent only where the configuration has one.
        let has = self.configured;
        for (configured, fresh, flag) in [
            (has.inclination, incl_ok, flags::STALE_INCLINATION),
            (has.imu, imu_fresh, flags::STALE_IMU),
            (has.speed, speed_ok, flags::NO_SPEED),
            (has.angular_rate, yaw_ok, flags::NO_YAW_RATE),
            (has.heading, heading_ok, flags::NO_HEADING),
        ] {
            if configured && !fresh {
                fl |= flag;
            }
        }
        // Not known yet (rather than lost): the IMU settling, or no slope source complete
        // since the start (no inclinometer, not both halves of the IMU) and the first
        // data still awaited.
        let nothing_yet =
            self.incl_t_ns.is_none() && (self.accel_t_ns.is_none() || self.gyro_t_ns.is_none());
        let awaited = nothing_yet
            && self
                .started_ns
                .is_some_and(|t0| now_ns.saturating_sub(t0) <= c.first_data_grace_ns);
        let settling = (imu_fresh && !self.imu_settled) || awaited;
        if imu_ok && self.mahony.accel_rejected {
            fl |= flags::ACCEL_REJECTED;
        }
        let kin = if speed_ok {
            // The lateral term carried over the yaw rate sample's age (its rate × age):
            // the turn's onset is not late by the gyro's sample period.
            let age_s = self
                .gyro_t_ns
                .map_or(0.0, |tg| ((now_ns - tg) as f64 * 1e-9).clamp(0.0, 0.05));
            let mut k = self.kinematic;
            if yaw_ok {
                // At most what a tractor's steering does: a glitch is not carried on.
                let yaw_accel = self
                    .yaw_accel
                    .b
                    .clamp(-MAX_YAW_ACCEL_RPS2, MAX_YAW_ACCEL_RPS2);
                k.y += self.speed_mps * yaw_accel * age_s;
            }
            k
        } else {
            Vector3::zeros()
        };
        let g = GRAVITY_MPS2;
        // (the body's gravity-only up unit vector, source time)
        let source = if incl_ok {
            if self.incl_degraded {
                fl |= flags::DEGRADED;
            }
            Some(match self.incl_reference {
                InclinationReference::Gravity => (self.incl_up, self.incl_t_ns),
                InclinationReference::SpecificForce => {
                    ((self.incl_up * g - kin).normalize(), self.incl_t_ns)
                }
            })
        } else if imu_ok {
            if self.imu_degraded {
                fl |= flags::DEGRADED;
            }
            fl |= flags::IMU_SLOPE;
            Some((self.mahony.up_body(), self.gyro_t_ns))
        } else if settling {
            fl |= flags::ATTITUDE_SETTLING;
            None
        } else {
            fl |= flags::NO_TERRAIN;
            None
        };
        // The ground's up: the body's with its tyre roll under the load taken out.
        let state = |v: Option<(i64, f64)>, timeout: i64| {
            v.filter(|&(t, _)| Self::fresh(Some(t), now_ns, timeout))
                .map(|(_, p)| p)
        };
        let rear_hitch_pct = state(self.rear_hitch, c.hitch_timeout_ns);
        let front_hitch_pct = state(self.front_hitch, c.hitch_timeout_ns);
        let fill_pct = state(self.fill, c.fill_timeout_ns);
        let mut tyre_roll_deg = None;
        let source = source.map(|(up_body, t)| {
            let up = match &self.tyre_roll {
                Some(roll) => {
                    let hitch = match roll.hitch {
                        Some(HitchSide::Front) => front_hitch_pct,
                        Some(HitchSide::Rear) => rear_hitch_pct,
                        None => None,
                    };
                    let c = roll.terrain_up(
                        &up_body,
                        &kin,
                        hitch.unwrap_or(0.0) / 100.0,
                        fill_pct.filter(|_| roll.payload).unwrap_or(0.0) / 100.0,
                    );
                    tyre_roll_deg = Some(c.roll_deg);
                    c.up
                }
                None => up_body,
            };
            (up, up * g + kin, t)
        });
        let (terrain, effective, age) = match source {
            Some((up, f_eff, t)) => {
                let ter = SlopeAngles::from_up(&up, c.sigma_min_beta_deg);
                if ter.sigma_deg.is_nan() {
                    fl |= flags::SIGMA_UNDEFINED;
                }
                (
                    Some(ter),
                    Some(SlopeAngles::from_up(&f_eff, c.sigma_min_beta_deg)),
                    t.map_or(i64::MAX, |t| now_ns - t),
                )
            }
            None => (None, None, self.incl_t_ns.map_or(i64::MAX, |t| now_ns - t)),
        };
        let heading = heading_ok.then_some(self.heading_deg);
        // Uphill lies σ to the left of the heading; the fall line is opposite.
        let aspect = match (heading, terrain) {
            (Some(h), Some(t)) if t.sigma_deg.is_finite() => {
                Some(crate::math::rem_euclid(h - t.sigma_deg + 180.0, 360.0))
            }
            _ => None,
        };
        Estimate {
            rear_hitch_pct,
            front_hitch_pct,
            fill_pct,
            tyre_roll_deg,
            t_ns: self.last_t_ns,
            terrain,
            terrain_age_ns: age,
            effective,
            heading_deg: heading,
            aspect_deg: aspect,
            speed_mps: speed_ok.then_some(self.speed_mps),
            yaw_rate_dps: yaw_ok.then_some(self.yaw_rate_rps.to_degrees()),
            flags: fl,
        }
    }

    /// The naive accelerometer-only slope (no compensation), for comparison in tests and
    /// tools: what a plain tilt sensor would claim.
    pub fn naive_accelerometer_slope(&self) -> SlopeAngles {
        SlopeAngles::from_up(&self.accel, self.cfg.sigma_min_beta_deg)
    }
}
