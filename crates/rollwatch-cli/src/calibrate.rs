//! `rollwatch calibrate`: guided mounting calibration of the tilt sensors, from live CAN
//! or a candump log; prints the result and, with `--write`, stores it in the
//! configuration (`mounting_rpy_deg` of each calibrated [[sensor]], comments kept).

use crate::args::*;
use crate::failure::*;
use rollwatch_io::config_source::{self, Fallback};
use std::path::{Path, PathBuf};

use std::io::{BufRead, Write};
use std::time::{Duration, Instant};

use rollwatch_core::calibrate::{UpAverager, mounting_for_up, two_position};
use rollwatch_core::can::input::{MAX_SENSORS, SensorInput};
use rollwatch_core::can::profile::Role;
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::can::candump::{LogReader, Record};
use rollwatch_io::can::socket::{CanSource, SocketConfig, SocketEvent};

/// The mean "up" of a standing window must be known this well (95 %, degrees): the
/// readings of a running engine's tractor shake by degrees (3.6° on the shipped
/// level-field-work log), and their mean is what a standing tractor has.
const MAX_UNCERTAINTY_DEG: f64 = 0.2;
/// The two halves of a window may not disagree by more than this: more is a tractor
/// that moved, or settled, during it.
const MAX_DRIFT_DEG: f64 = 0.3;
/// Faster than this in a window is a tractor that moves (a standing one's speed sensor
/// reads 0, or a few cm/s of noise).
const MAX_STANDING_SPEED_MPS: f64 = 0.1;
const MIN_SAMPLES: u64 = 20;

/// What one standing window gave: each sensor's up vectors, over the whole window and
/// per half, and the highest speed any speed sensor read in it (and when, s).
#[derive(Clone)]
struct Window {
    whole: [UpAverager; MAX_SENSORS],
    halves: [[UpAverager; MAX_SENSORS]; 2],
    max_speed: Option<(f64, f64)>,
}

impl Window {
    fn new() -> Window {
        Window {
            whole: [UpAverager::default(); MAX_SENSORS],
            halves: [[UpAverager::default(); MAX_SENSORS]; 2],
            max_speed: None,
        }
    }

    /// A reading of sensor `i` at `t_s`, in the half `second` or not.
    fn add(&mut self, i: usize, r: &rollwatch_core::can::profile::Reading, t_s: f64, second: bool) {
        if let rollwatch_core::can::profile::Reading::Speed { mps: Some(v), .. } = *r {
            if self.max_speed.is_none_or(|(m, _)| v > m) {
                self.max_speed = Some((v, t_s));
            }
            return;
        }
        self.whole[i].add(r);
        self.halves[usize::from(second)][i].add(r);
    }
}

pub enum Source<'a> {
    Can {
        iface: &'a str,
        seconds: f64,
    },
    /// Windows in seconds from the first frame of the log: one for `level`, two for
    /// `two-position`.
    Log {
        path: &'a Path,
        windows: Vec<(f64, f64)>,
    },
}

/// Which sensors get calibrated: inclinometers and accelerometers.
fn tilt_sensors(cfg: &VehicleConfig) -> Vec<usize> {
    cfg.sensors
        .iter()
        .enumerate()
        .filter(|(_, s)| matches!(s.role, Role::Inclination | Role::Acceleration))
        .map(|(i, _)| i)
        .collect()
}

/// The CAN interface, open and up, before the operator is asked to do anything.
fn open_can(cfg: &VehicleConfig, iface: &str) -> Result<CanSource, String> {
    let mut sc = SocketConfig::new(iface);
    sc.filters = SensorInput::new(&cfg.sensors).can_filters().to_vec();
    sc.accept_local_frames = cfg.daemon.accept_local_frames;
    let src = CanSource::new(sc);
    if !src.is_up() {
        return Err(match rollwatch_io::can::socket::interface_up(iface) {
            None => format!("{iface}: no such CAN interface (`ip link show` lists them)"),
            Some(false) => format!("{iface}: the CAN interface is down (`ip link set {iface} up`)"),
            Some(true) => format!("{iface}: cannot open the CAN interface"),
        });
    }
    Ok(src)
}

fn collect_can(cfg: &VehicleConfig, src: &mut CanSource, seconds: f64) -> Result<Window, String> {
    let mut input = SensorInput::new(&cfg.sensors);
    let mut w = Window::new();
    let start = Instant::now();
    let end = start + Duration::from_secs_f64(seconds);
    while Instant::now() < end {
        match src.poll() {
            SocketEvent::Frame(f) => {
                let t_s = start.elapsed().as_secs_f64();
                for m in input.handle_frame(&f) {
                    w.add(usize::from(m.sensor), &m.reading, t_s, t_s > seconds / 2.0);
                }
            }
            SocketEvent::Down { reason } => {
                return Err(format!("CAN lost during the measurement: {reason}"));
            }
            _ => {}
        }
    }
    Ok(w)
}

fn collect_log(
    cfg: &VehicleConfig,
    path: &Path,
    windows: &[(f64, f64)],
) -> Result<Vec<Window>, String> {
    let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut reader = LogReader::new(std::io::BufReader::new(f));
    let mut input = SensorInput::new(&cfg.sensors);
    let mut out = vec![Window::new(); windows.len()];
    let mut t0 = None;
    while let Some(rec) = reader.next_record() {
        let rec = rec.map_err(|e| format!("{}: {e}", path.display()))?;
        let Ok(Record::Frame(lf)) = rec else { continue };
        let t0 = *t0.get_or_insert(lf.frame.t_ns);
        let t_s = (lf.frame.t_ns - t0) as f64 * 1e-9;
        for m in input.handle_frame(&lf.frame) {
            for (w, win) in windows.iter().zip(out.iter_mut()) {
                if t_s >= w.0 && t_s <= w.1 {
                    let second = t_s > (w.0 + w.1) / 2.0;
                    win.add(usize::from(m.sensor), &m.reading, t_s, second);
                }
            }
        }
    }
    Ok(out)
}

fn prompt(text: &str) -> Result<(), String> {
    eprint!("{text} — press Enter when ready: ");
    let _ = std::io::stderr().flush();
    let mut line = String::new();
    std::io::stdin()
        .lock()
        .read_line(&mut line)
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Whether the tractor stood through the window (no speed above a standing one's).
fn check_standing(w: &Window, what: &str) -> Result<(), String> {
    match w.max_speed {
        Some((v, t_s)) if v > MAX_STANDING_SPEED_MPS => Err(format!(
            "the tractor moved {what}: speed {v:.2} m/s at {t_s:.1} s (a standing tractor reads at most {MAX_STANDING_SPEED_MPS} m/s); choose a time when it stands"
        )),
        _ => Ok(()),
    }
}

/// Whether sensor `i`'s mean up vector of the window is good enough, in words a user can
/// act on; else what it was, averaged.
fn check(cfg: &VehicleConfig, i: usize, w: &Window, what: &str) -> Result<String, String> {
    let name = &cfg.sensors[i].name;
    let a = &w.whole[i];
    if a.samples < MIN_SAMPLES {
        return Err(format!(
            "{name}: only {} readings {what} (at least {MIN_SAMPLES} needed): is the sensor on the bus and configured right?",
            a.samples
        ));
    }
    let (spread, unc) = (a.spread_deg(), a.mean_uncertainty_deg());
    if unc > MAX_UNCERTAINTY_DEG {
        // The readings needed for the bound at this shaking.
        let needed = (2.0 * spread / MAX_UNCERTAINTY_DEG).powi(2).ceil();
        return Err(format!(
            "{name}: the readings {what} shake by ±{spread:.2}° (engine vibration?): over {} readings their mean is known to ±{unc:.2}° only (±{MAX_UNCERTAINTY_DEG}° needed): measure longer, {:.1} times as long ({needed:.0} readings), or with the engine at idle",
            a.samples,
            needed / a.samples as f64
        ));
    }
    // The halves' means differ by their noise too (95 %): beyond that and the allowance,
    // the tractor moved.
    let (h0, h1) = (&w.halves[0][i], &w.halves[1][i]);
    let noise =
        2.0 * spread * (1.0 / h0.samples.max(1) as f64 + 1.0 / h1.samples.max(1) as f64).sqrt();
    let drift = h0.angle_to_deg(h1);
    if drift > MAX_DRIFT_DEG + noise {
        return Err(format!(
            "{name}: its reading moved by {drift:.2}° between the first and the second half {what} (more than {MAX_DRIFT_DEG}° beyond the shaking's ±{noise:.2}°): the tractor moved or settled; let it stand and repeat"
        ));
    }
    Ok(format!(
        "{} readings, shaking ±{spread:.2}°, the mean known to ±{unc:.2}°",
        a.samples
    ))
}

/// Runs a calibration; returns (sensor index, roll, pitch) per calibrated sensor.
pub fn run(
    cfg: &VehicleConfig,
    two_positions: bool,
    source: Source<'_>,
    only: Option<&str>,
) -> Result<Vec<(usize, [f64; 2])>, String> {
    let mut sensors = tilt_sensors(cfg);
    if sensors.is_empty() {
        return Err("no inclination or acceleration sensor is configured".into());
    }
    if let Some(name) = only {
        let known: Vec<&str> = sensors
            .iter()
            .map(|&i| cfg.sensors[i].name.as_str())
            .collect();
        sensors.retain(|&i| cfg.sensors[i].name == name);
        if sensors.is_empty() {
            return Err(format!(
                "--sensor {name}: no inclination or acceleration sensor of that name (these can be calibrated: {})",
                known.join(", ")
            ));
        }
    }
    let sets: Vec<Window> = match source {
        Source::Can { iface, seconds } => {
            let mut src = open_can(cfg, iface)?;
            if two_positions {
                prompt("Position 1: stop the tractor and let it stand still")?;
                eprintln!("measuring for {seconds} s …");
                let a = collect_can(cfg, &mut src, seconds)?;
                prompt(
                    "Position 2: turn the tractor 180° on the same spot (wheels in the same tracks), stop, stand still",
                )?;
                eprintln!("measuring for {seconds} s …");
                let b = collect_can(cfg, &mut src, seconds)?;
                vec![a, b]
            } else {
                prompt("Stand the tractor still on level ground")?;
                eprintln!("measuring for {seconds} s …");
                vec![collect_can(cfg, &mut src, seconds)?]
            }
        }
        Source::Log { path, windows } => {
            let want = if two_positions { 2 } else { 1 };
            if windows.len() != want {
                return Err(format!("{want} time window(s) needed for this method"));
            }
            collect_log(cfg, path, &windows)?
        }
    };
    let (what_a, what_b) = if two_positions {
        ("in position 1", "in position 2")
    } else {
        ("in the window", "")
    };
    check_standing(&sets[0], what_a)?;
    if two_positions {
        check_standing(&sets[1], what_b)?;
    }
    let mut out = Vec::new();
    for i in sensors {
        let name = &cfg.sensors[i].name;
        if two_positions {
            let how_a = check(cfg, i, &sets[0], what_a)?;
            let how_b = check(cfg, i, &sets[1], what_b)?;
            let (a, b) = (&sets[0].whole[i], &sets[1].whole[i]);
            let r = two_position(&a.mean().unwrap(), &b.mean().unwrap()).ok_or_else(|| {
                format!("{name}: the two positions are opposite: not a 180° turn on a plane")
            })?;
            println!(
                "{name}: mounting roll {:+.3}°, pitch {:+.3}° (ground slope during the calibration {:.2}°; position 1: {how_a}; position 2: {how_b})",
                r.mounting_deg[0], r.mounting_deg[1], r.ground_slope_deg,
            );
            out.push((i, r.mounting_deg));
        } else {
            let how = check(cfg, i, &sets[0], what_a)?;
            let m = mounting_for_up(&sets[0].whole[i].mean().unwrap());
            println!(
                "{name}: mounting roll {:+.3}°, pitch {:+.3}° ({how})",
                m[0], m[1]
            );
            out.push((i, m));
        }
    }
    Ok(out)
}

/// Writes `mounting_rpy_deg` into the [[sensor]] tables of the configuration file,
/// keeping everything else (comments included). The angular-rate sensor at the same
/// source address as a calibrated accelerometer (one IMU) gets the same mounting.
pub fn write(
    path: &Path,
    cfg: &VehicleConfig,
    results: &[(usize, [f64; 2])],
) -> Result<(), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let tables = doc
        .get_mut("sensor")
        .and_then(|s| s.as_array_of_tables_mut())
        .ok_or_else(|| format!("{}: no [[sensor]] tables", path.display()))?;
    let mut set = |i: usize, m: [f64; 2]| {
        if let Some(t) = tables.get_mut(i) {
            let mut arr = toml_edit::Array::new();
            for v in [m[0], m[1], 0.0] {
                arr.push((v * 1000.0).round() / 1000.0);
            }
            t["mounting_rpy_deg"] = toml_edit::value(arr);
        }
    };
    for &(i, m) in results {
        set(i, m);
        if cfg.sensors[i].role == Role::Acceleration {
            let sa = cfg.sensors[i].source_address;
            for (j, s) in cfg.sensors.iter().enumerate() {
                if s.role == Role::AngularRate && s.source_address == sa {
                    set(j, m);
                }
            }
        }
    }
    let new_text = doc.to_string();
    // Never write a file that no longer loads.
    rollwatch_io::config::parse(&new_text, path)
        .map_err(|e| format!("refusing to write an invalid configuration: {e}"))?;
    std::fs::write(path, new_text).map_err(|e| format!("{}: {e}", path.display()))
}

/// What `rollwatch calibrate` was asked (its command line).
pub(crate) struct CalibrateArgs<'a> {
    pub method: CalibrationMethod,
    pub config_flag: Option<&'a Path>,
    pub can: Option<&'a str>,
    pub seconds: f64,
    pub log: Option<&'a Path>,
    pub windows: Vec<(f64, f64)>,
    pub sensor: Option<&'a str>,
    pub write: bool,
}

pub(crate) fn calibrate_cmd(a: CalibrateArgs<'_>) -> Result<(), Failure> {
    let CalibrateArgs {
        method,
        config_flag,
        can,
        seconds,
        log,
        windows,
        sensor,
        write,
    } = a;
    if let Some(l) = log {
        require_input(l, "log")?;
    }
    let (cfg, origin) = config_source::find(config_flag, Fallback::BuiltIn)?;
    let config_path = match (origin.path(), write) {
        (Some(p), _) => p.to_path_buf(),
        (None, false) => PathBuf::from("(built-in)"),
        (None, true) => {
            return Err(Failure::new(
                2,
                "--write needs a configuration file to write into: give --config FILE (the \
                 built-in paper tractor cannot be written)",
            ));
        }
    };
    let config_path = config_path.as_path();
    // A sensor that cannot be calibrated is a usage error, said before any measuring.
    if let Some(name) = sensor {
        let tilt = tilt_sensors(&cfg);
        if !tilt.iter().any(|&i| cfg.sensors[i].name == name) {
            let known: Vec<&str> = tilt.iter().map(|&i| cfg.sensors[i].name.as_str()).collect();
            return Err(Failure::new(
                2,
                format!(
                    "--sensor {name}: no inclination or acceleration sensor of that name in {} (these can be calibrated: {})",
                    config_path.display(),
                    known.join(", ")
                ),
            ));
        }
    }
    let source = match (can, log) {
        (Some(iface), None) => Source::Can { iface, seconds },
        (None, Some(path)) => Source::Log { path, windows },
        _ => {
            return Err(Failure::new(
                2,
                "give either --can IFACE or --log FILE --window FROM:TO",
            ));
        }
    };
    let results = run(
        &cfg,
        method == CalibrationMethod::TwoPosition,
        source,
        sensor,
    )
    .map_err(|e| Failure::new(1, e))?;
    if write {
        self::write(config_path, &cfg, &results).map_err(|e| Failure::new(1, e))?;
        eprintln!("rollwatch: mounting written to {}", config_path.display());
    } else {
        eprintln!(
            "rollwatch: not written (add --write to store it in {})",
            config_path.display()
        );
    }
    Ok(())
}
