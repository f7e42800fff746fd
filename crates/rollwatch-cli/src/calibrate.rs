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

/// A standing tractor's sensor should not wander more than this.
const MAX_SPREAD_DEG: f64 = 0.5;
const MIN_SAMPLES: u64 = 20;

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

fn collect_can(
    cfg: &VehicleConfig,
    src: &mut CanSource,
    seconds: f64,
) -> Result<[UpAverager; MAX_SENSORS], String> {
    let mut input = SensorInput::new(&cfg.sensors);
    let mut avg = [UpAverager::default(); MAX_SENSORS];
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    while Instant::now() < end {
        match src.poll() {
            SocketEvent::Frame(f) => {
                for m in input.handle_frame(&f) {
                    avg[usize::from(m.sensor)].add(&m.reading);
                }
            }
            SocketEvent::Down { reason } => {
                return Err(format!("CAN lost during the measurement: {reason}"));
            }
            _ => {}
        }
    }
    Ok(avg)
}

fn collect_log(
    cfg: &VehicleConfig,
    path: &Path,
    windows: &[(f64, f64)],
) -> Result<Vec<[UpAverager; MAX_SENSORS]>, String> {
    let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut reader = LogReader::new(std::io::BufReader::new(f));
    let mut input = SensorInput::new(&cfg.sensors);
    let mut out = vec![[UpAverager::default(); MAX_SENSORS]; windows.len()];
    let mut t0 = None;
    while let Some(rec) = reader.next_record() {
        let rec = rec.map_err(|e| format!("{}: {e}", path.display()))?;
        let Ok(Record::Frame(lf)) = rec else { continue };
        let t0 = *t0.get_or_insert(lf.frame.t_ns);
        let t_s = (lf.frame.t_ns - t0) as f64 * 1e-9;
        for m in input.handle_frame(&lf.frame) {
            for (w, avg) in windows.iter().zip(out.iter_mut()) {
                if t_s >= w.0 && t_s <= w.1 {
                    avg[usize::from(m.sensor)].add(&m.reading);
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

fn check(cfg: &VehicleConfig, i: usize, a: &UpAverager, what: &str) -> Result<(), String> {
    let name = &cfg.sensors[i].name;
    if a.samples < MIN_SAMPLES {
        return Err(format!(
            "{name}: only {} readings {what} (at least {MIN_SAMPLES} needed): is the sensor on the bus and configured right?",
            a.samples
        ));
    }
    if a.spread_deg() > MAX_SPREAD_DEG {
        return Err(format!(
            "{name}: readings {what} spread {:.2}° (more than {MAX_SPREAD_DEG}°): the tractor moved, or the engine shakes the sensor; stand still and repeat",
            a.spread_deg()
        ));
    }
    Ok(())
}

/// Runs a calibration; returns (sensor index, roll, pitch) per calibrated sensor.
pub fn run(
    cfg: &VehicleConfig,
    two_positions: bool,
    source: Source<'_>,
) -> Result<Vec<(usize, [f64; 2])>, String> {
    let sensors = tilt_sensors(cfg);
    if sensors.is_empty() {
        return Err("no inclination or acceleration sensor is configured".into());
    }
    let sets: Vec<[UpAverager; MAX_SENSORS]> = match source {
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
    let mut out = Vec::new();
    for i in sensors {
        let name = &cfg.sensors[i].name;
        if two_positions {
            check(cfg, i, &sets[0][i], "in position 1")?;
            check(cfg, i, &sets[1][i], "in position 2")?;
            let r = two_position(&sets[0][i].mean().unwrap(), &sets[1][i].mean().unwrap())
                .ok_or_else(|| {
                    format!("{name}: the two positions are opposite: not a 180° turn on a plane")
                })?;
            println!(
                "{name}: mounting roll {:+.3}°, pitch {:+.3}° (ground slope during the calibration {:.2}°; {} + {} readings)",
                r.mounting_deg[0],
                r.mounting_deg[1],
                r.ground_slope_deg,
                sets[0][i].samples,
                sets[1][i].samples
            );
            out.push((i, r.mounting_deg));
        } else {
            check(cfg, i, &sets[0][i], "")?;
            let m = mounting_for_up(&sets[0][i].mean().unwrap());
            println!(
                "{name}: mounting roll {:+.3}°, pitch {:+.3}° ({} readings)",
                m[0], m[1], sets[0][i].samples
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

pub(crate) fn calibrate_cmd(
    method: CalibrationMethod,
    config_flag: Option<&Path>,
    can: Option<&str>,
    seconds: f64,
    log: Option<&Path>,
    windows: Vec<(f64, f64)>,
    write: bool,
) -> Result<(), Failure> {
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
    let results = run(&cfg, method == CalibrationMethod::TwoPosition, source)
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
