//! Synthetic sensors for estimator and monitor tests: a tractor of known attitude on a
//! known slope, with the noise, vibration and bias the acceptance list names.
#![allow(dead_code)]

pub mod iox;
pub mod rig;

use rollwatch_core::can::input::Measurement;
use rollwatch_core::can::profile::{AngleConvention, Reading};
use rollwatch_core::vehicle::GRAVITY_MPS2;

/// Sensor indices as in config/rollwatch.toml.
pub const INCLINOMETER: u8 = 0;
pub const GYRO: u8 = 1;
pub const ACCEL: u8 = 2;
pub const HEADING: u8 = 3;
pub const SPEED: u8 = 4;

/// The "up" vector in the body frame on a plane of slope β, orientation σ.
pub fn up(beta_deg: f64, sigma_deg: f64) -> [f64; 3] {
    let (b, s) = (beta_deg.to_radians(), sigma_deg.to_radians());
    [b.sin() * s.cos(), b.sin() * s.sin(), b.cos()]
}

/// Body-signed Euler pitch and roll of that attitude.
pub fn euler_pitch_roll(u: [f64; 3]) -> (f64, f64) {
    ((-u[0]).asin().to_degrees(), u[1].atan2(u[2]).to_degrees())
}

pub fn inclination(t_ns: i64, beta_deg: f64, sigma_deg: f64) -> Measurement {
    let (p, r) = euler_pitch_roll(up(beta_deg, sigma_deg));
    Measurement {
        t_ns,
        sensor: INCLINOMETER,
        reading: Reading::Inclination {
            pitch_deg: Some(p),
            roll_deg: Some(r),
            convention: AngleConvention::Euler,
            degraded: false,
        },
    }
}

pub fn accel(t_ns: i64, f: [f64; 3]) -> Measurement {
    Measurement {
        t_ns,
        sensor: ACCEL,
        reading: Reading::SpecificForce {
            mps2: [Some(f[0]), Some(f[1]), Some(f[2])],
            degraded: false,
        },
    }
}

pub fn gyro(t_ns: i64, dps: [f64; 3]) -> Measurement {
    Measurement {
        t_ns,
        sensor: GYRO,
        reading: Reading::AngularRate {
            dps: [Some(dps[0]), Some(dps[1]), Some(dps[2])],
            degraded: false,
        },
    }
}

pub fn speed(t_ns: i64, mps: f64) -> Measurement {
    Measurement {
        t_ns,
        sensor: SPEED,
        reading: Reading::Speed {
            mps: Some(mps),
            forward: Some(true),
        },
    }
}

/// Deterministic Gaussian noise (xorshift64* + Box–Muller): tests must not flake.
pub struct Noise(u64);

impl Noise {
    pub fn new(seed: u64) -> Noise {
        Noise(seed.max(1))
    }

    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        ((v >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    pub fn gauss(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

pub fn g() -> f64 {
    GRAVITY_MPS2
}

/// Smallest difference of two angles, degrees.
pub fn angle_diff(a: f64, b: f64) -> f64 {
    (a - b + 180.0).rem_euclid(360.0) - 180.0
}

/// The default configuration, config/rollwatch.toml: the paper's tractor (Tables 1–3, A1).
pub fn paper_config() -> rollwatch_core::vehicle::VehicleConfig {
    rollwatch_io::config::load(std::path::Path::new("config/rollwatch.toml"))
        .expect("the default configuration loads")
}

/// The vehicle a recorded scenario in `replay/` is made for: its own `[scenario] config`
/// (relative to `replay/`), else the default one.
pub fn replay_scenario_vehicle(
    sc: &rollwatch_io::simulate::Scenario,
) -> rollwatch_core::vehicle::VehicleConfig {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = sc.scenario.config.as_ref().map_or_else(
        || root.join("config/rollwatch.toml"),
        |c| root.join("replay").join(c),
    );
    rollwatch_io::config::load(&config).unwrap()
}

/// What the daemon publishes for a body standing still at `body_beta_deg`, σ (a sensor
/// on the body of the default tractor, bare): the ground's β once model B's tyre roll is
/// taken out, and that roll (deg).
pub fn ground_beta_deg(body_beta_deg: f64, sigma_deg: f64) -> (f64, f64) {
    let roll = rollwatch_core::tyre_roll::TyreRoll::for_envelope(&paper_config(), 0)
        .expect("the default tractor has tyres");
    let c = roll.terrain_up(
        &nalgebra::Vector3::from(up(body_beta_deg, sigma_deg)),
        &nalgebra::Vector3::zeros(),
        0.0,
        0.0,
    );
    (c.up.z.clamp(-1.0, 1.0).acos().to_degrees(), c.roll_deg)
}

/// The envelope of `cfg` for `model` (`pivot`: model A's three-wheel case), bare or with
/// `implement`, on the default σ grid.
pub fn envelope(
    cfg: &rollwatch_core::vehicle::VehicleConfig,
    model: rollwatch_core::vehicle::ModelKind,
    pivot: rollwatch_core::model::rigid::PivotCase,
    implement: Option<&str>,
) -> rollwatch_core::envelope::Envelope {
    let req = rollwatch_core::envelope::EnvelopeRequest {
        model,
        pivot,
        implement: implement.map(str::to_string),
        ..Default::default()
    };
    rollwatch_core::envelope::Envelope::generate(cfg, &req).expect("envelope generates")
}

/// `ID#DATA` of an SSI2 frame from the configured inclinometer (SA 0xE2) on a slope.
pub fn ssi2_text(beta_deg: f64, sigma_deg: f64) -> String {
    let (p, r) = euler_pitch_roll(up(beta_deg, sigma_deg));
    let f = rollwatch_core::can::encode::ssi2(0xE2, p, r, 0, 0);
    let data: String = f.payload().iter().map(|b| format!("{b:02X}")).collect();
    format!("{:08X}#{data}", f.id)
}

/// A candump line of that frame at `t_s` seconds since the epoch on can0.
pub fn ssi2_line(t_s: f64, beta_deg: f64, sigma_deg: f64) -> String {
    format!("({t_s:.6}) can0 {}\n", ssi2_text(beta_deg, sigma_deg))
}
