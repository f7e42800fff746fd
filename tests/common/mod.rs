//! Synthetic sensors for estimator and monitor tests: a tractor of known attitude on a
//! known slope, with the noise, vibration and bias the acceptance list names.
#![allow(dead_code)]

pub mod iox;
pub mod rig;
pub mod webdriver;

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

/// A small line chart as SVG (no dependencies; for figures the tests draw into docs/):
/// each series a polyline with its name in the legend, axes with their ranges.
pub fn line_chart_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(&str, Vec<(f64, f64)>)],
) -> String {
    let (w, h, l, r, t, b) = (720.0, 420.0, 70.0, 20.0, 40.0, 60.0);
    let pts = series.iter().flat_map(|s| s.1.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let pad = (y1 - y0).max(0.1) * 0.1;
    let (y0, y1) = (y0 - pad, y1 + pad);
    let sx = |x: f64| l + (x - x0) / (x1 - x0) * (w - l - r);
    let sy = |y: f64| h - b - (y - y0) / (y1 - y0) * (h - t - b);
    let colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"];
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"13\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">{title}</text>\n",
        w / 2.0
    );
    // Axes, the zero line, ticks.
    s += &format!(
        "<line x1=\"{l}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n<line x1=\"{l}\" y1=\"{t}\" x2=\"{l}\" y2=\"{}\" stroke=\"black\"/>\n",
        h - b,
        w - r,
        h - b,
        h - b
    );
    if y0 < 0.0 && y1 > 0.0 {
        s += &format!(
            "<line x1=\"{l}\" y1=\"{0}\" x2=\"{1}\" y2=\"{0}\" stroke=\"#888\" stroke-dasharray=\"4 3\"/>\n",
            sy(0.0),
            w - r
        );
    }
    for k in 0..=5 {
        let x = x0 + (x1 - x0) * k as f64 / 5.0;
        let y = y0 + (y1 - y0) * k as f64 / 5.0;
        s += &format!(
            "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">{x:.0}</text>\n",
            sx(x),
            h - b + 18.0
        );
        s += &format!(
            "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{y:.2}</text>\n",
            l - 6.0,
            sy(y) + 4.0
        );
    }
    s += &format!(
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{x_label}</text>\n",
        (l + w - r) / 2.0,
        h - 18.0
    );
    s += &format!(
        "<text x=\"16\" y=\"{}\" transform=\"rotate(-90 16 {0})\" text-anchor=\"middle\">{y_label}</text>\n",
        (t + h - b) / 2.0
    );
    for (i, (name, points)) in series.iter().enumerate() {
        let c = colours[i % colours.len()];
        let line: Vec<String> = points
            .iter()
            .map(|&(x, y)| format!("{:.1},{:.1}", sx(x), sy(y)))
            .collect();
        s += &format!(
            "<polyline fill=\"none\" stroke=\"{c}\" stroke-width=\"2\" points=\"{}\"/>\n",
            line.join(" ")
        );
        for &(x, y) in points {
            s += &format!(
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\" fill=\"{c}\"/>\n",
                sx(x),
                sy(y)
            );
        }
        let ly = t + 16.0 + 18.0 * i as f64;
        s += &format!(
            "<line x1=\"{}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{c}\" stroke-width=\"2\"/><text x=\"{}\" y=\"{}\">{name}</text>\n",
            w - r - 260.0,
            w - r - 236.0,
            w - r - 230.0,
            ly + 4.0
        );
    }
    s + "</svg>\n"
}
