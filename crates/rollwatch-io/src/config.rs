//! Loading and validating the vehicle configuration (TOML).
//!
//! The file is parsed into a "raw" mirror of [`VehicleConfig`] whose values keep their
//! byte spans, every value is checked, and only then is the plain [`VehicleConfig`] built.
//! An error names the file, line and column, the key and the reason, in the manner of
//! rustc: `config/rollwatch.toml:14:15: [tractor] cg_height_m = -0.8: must be > 0 (...)`.
//! Unknown keys are errors, with the nearest known key suggested.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

use rollwatch_core::can::input::MAX_SENSORS;
use rollwatch_core::can::message::MessageKind;
use rollwatch_core::can::profile::{
    AngleConvention, AxisMap, CustomLayout, CustomSignal, InclinationReference, Layout,
    NotAvailableRule, Quantity, Role, SensorProfile,
};
use rollwatch_core::vehicle::{
    Heave, Implement, MassProperties, ModelKind, Suspension, Tractor, Tyres, VehicleConfig,
};

pub use rollwatch_core::daemon_settings::{DaemonSettings, RealtimeSettings};

impl crate::exit::ExitStatus for ConfigError {
    fn exit_status(&self) -> u8 {
        crate::exit::CONFIG
    }
}

pub use rollwatch_core::daemon_settings::{DEFAULT_ADMIN_GROUP, DEFAULT_CONTROL_SOCKET};
/// A configuration file is at most this large (a real one is a few kB).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// The longest vehicle, sensor or layout name, characters.
pub const MAX_NAME_CHARS: usize = 128;
/// The longest implement name, bytes: it must fit the control service's name field
/// (`rollwatch_ipc::control::NAME_LEN`, checked where both are known: rollwatchd).
pub const MAX_IMPLEMENT_NAME_BYTES: usize = 47;

/// A configuration problem, located in its file; `also` holds the others found in the
/// same file (every one is reported, not only the first).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ConfigError {
    pub file: PathBuf,
    /// 1-based line and column; 0 when the problem has no place (unreadable file).
    pub line: usize,
    pub column: usize,
    /// Dotted key path, e.g. `tractor.cg_height_m`; empty for syntax errors.
    pub key: String,
    /// The offending value as written, when there is one.
    pub value: Option<Box<str>>,
    pub message: String,
    /// Further problems of the same file, in the order found.
    pub also: Box<[ConfigError]>,
}

impl ConfigError {
    /// The first of `errors` in file order, carrying the others; `Ok` when there are
    /// none.
    fn combine(errors: Vec<ConfigError>) -> Result<(), ConfigError> {
        let mut errors: Vec<ConfigError> = errors
            .into_iter()
            .flat_map(|mut e| {
                let also = std::mem::take(&mut e.also);
                std::iter::once(e).chain(also.into_vec())
            })
            .collect();
        if errors.is_empty() {
            return Ok(());
        }
        errors.sort_by_key(|e| (e.line, e.column));
        let mut first = errors.remove(0);
        first.also = errors.into_boxed_slice();
        Err(first)
    }

    /// This problem and the others, one per item.
    pub fn all(&self) -> impl Iterator<Item = &ConfigError> {
        std::iter::once(self).chain(self.also.iter())
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.fmt_one(f)?;
        for e in &self.also {
            // The binaries print "error: " before the first line.
            write!(f, "\nerror: ")?;
            e.fmt_one(f)?;
        }
        Ok(())
    }
}

impl ConfigError {
    fn fmt_one(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if self.line > 0 {
            write!(f, ":{}:{}", self.line, self.column)?;
        }
        write!(f, ": ")?;
        if !self.key.is_empty() {
            write!(f, "{}", display_key(&self.key))?;
            if let Some(v) = &self.value {
                write!(f, " = {v}")?;
            }
            write!(f, ": ")?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for ConfigError {}

/// `tractor.mass_kg` → `[tractor] mass_kg`; top-level keys stay as they are.
fn display_key(key: &str) -> String {
    const TABLES: [&str; 8] = [
        "tractor",
        "tyres",
        "suspension",
        "realtime",
        "implement",
        "sensor",
        "can_layout",
        "daemon",
    ];
    match key.split_once('.') {
        Some((table, rest)) => format!("[{table}] {rest}"),
        None if TABLES.contains(&key) => format!("[{key}]"),
        None => key.to_string(),
    }
}

/// Reads and validates a configuration file.
pub fn load(path: &Path) -> Result<VehicleConfig, ConfigError> {
    let text = read_text(path).map_err(|why| ConfigError {
        file: path.to_path_buf(),
        line: 0,
        column: 0,
        key: String::new(),
        value: None,
        message: format!("cannot read the configuration: {why}"),
        also: Box::default(),
    })?;
    parse(&text, path)
}

/// The text of a configuration file: a regular file (not a FIFO, which would block, nor a
/// device, which never ends) of at most [`MAX_CONFIG_BYTES`].
fn read_text(path: &Path) -> Result<String, String> {
    use std::io::Read;
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    // Non-blocking, so that opening a FIFO does not wait for a writer; then judged by
    // what was opened, not by a name that may change in between.
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| e.to_string())?;
    let meta = f.metadata().map_err(|e| e.to_string())?;
    let t = meta.file_type();
    if !t.is_file() {
        let kind = if t.is_dir() {
            "a directory"
        } else if t.is_fifo() {
            "a FIFO"
        } else if t.is_char_device() || t.is_block_device() {
            "a device"
        } else if t.is_socket() {
            "a socket"
        } else {
            "not a file"
        };
        return Err(format!("not a regular file ({kind})"));
    }
    let too_big = |n: u64| {
        format!("{n} bytes: larger than the {MAX_CONFIG_BYTES} bytes a configuration may have")
    };
    if meta.len() > MAX_CONFIG_BYTES {
        return Err(too_big(meta.len()));
    }
    let mut text = String::new();
    f.take(MAX_CONFIG_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| e.to_string())?;
    if text.len() as u64 > MAX_CONFIG_BYTES {
        return Err(too_big(text.len() as u64));
    }
    Ok(text)
}

/// Parses and validates configuration text; `file` only labels errors.
pub fn parse(text: &str, file: &Path) -> Result<VehicleConfig, ConfigError> {
    let locate = Locator { text, file };
    let raw: RawConfig = toml::from_str(text).map_err(|e| locate.toml_error(&e))?;
    raw.validate(&locate)
}

/// Turns byte spans into `file:line:column` errors.
struct Locator<'a> {
    text: &'a str,
    file: &'a Path,
}

impl Locator<'_> {
    fn at(&self, span: Range<usize>, key: &str, message: String) -> ConfigError {
        let (line, column) = line_column(self.text, span.start);
        ConfigError {
            file: self.file.to_path_buf(),
            line,
            column,
            key: key.to_string(),
            value: None,
            message,
            also: Box::default(),
        }
    }

    fn toml_error(&self, e: &toml::de::Error) -> ConfigError {
        let (line, column) = e
            .span()
            .map(|s| line_column(self.text, s.start))
            .unwrap_or((0, 0));
        let mut message = e.message().trim().to_string();
        if let Some(hint) = unknown_key_hint(&message) {
            message.push_str(&hint);
        }
        ConfigError {
            file: self.file.to_path_buf(),
            line,
            column,
            key: String::new(),
            value: None,
            message,
            also: Box::default(),
        }
    }
}

fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// serde says "unknown field `x`, expected one of `a`, `b`"; add "did you mean `a`?".
fn unknown_key_hint(message: &str) -> Option<String> {
    let rest = message.strip_prefix("unknown field `")?;
    let (unknown, expected) = rest.split_once('`')?;
    let best = expected
        .split('`')
        .skip(1)
        .step_by(2)
        .map(|k| (strsim::jaro_winkler(unknown, k), k))
        .max_by(|a, b| a.0.total_cmp(&b.0))?;
    (best.0 > 0.8).then(|| format!(" (did you mean `{}`?)", best.1))
}

// ---------------------------------------------------------------------------------------
// Raw, spanned mirror of the file.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    name: Option<Spanned<String>>,
    model: Spanned<String>,
    active_implement: Option<Spanned<String>>,
    tractor: RawTractor,
    tyres: Option<RawTyres>,
    suspension: Option<RawSuspension>,
    #[serde(default)]
    implement: Vec<Spanned<RawImplement>>,
    #[serde(default)]
    sensor: Vec<Spanned<RawSensor>>,
    #[serde(default)]
    can_layout: Vec<Spanned<RawLayout>>,
    daemon: Option<Spanned<RawDaemon>>,
    realtime: Option<Spanned<RawRealtime>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRealtime {
    priority: Option<Spanned<i64>>,
    cpu: Option<Spanned<i64>>,
    #[serde(default)]
    mlockall: bool,
    #[serde(default)]
    required: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDaemon {
    interface: Option<String>,
    heartbeat_ms: Option<Spanned<i64>>,
    status_service: Option<String>,
    envelope_service: Option<String>,
    control_service: Option<String>,
    iceoryx2_prefix: Option<String>,
    iceoryx2_root_path: Option<String>,
    cache_dir: Option<String>,
    control_socket: Option<String>,
    admin_group: Option<Spanned<String>>,
    state_dir: Option<String>,
    log_level: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSensor {
    name: Option<Spanned<String>>,
    role: Spanned<String>,
    source_address: Spanned<i64>,
    message: Spanned<String>,
    axes: Option<Spanned<Vec<String>>>,
    angle_convention: Option<Spanned<String>>,
    mounting_rpy_deg: Option<Spanned<Vec<f64>>>,
    inclination_reference: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLayout {
    name: Spanned<String>,
    pgn: Spanned<i64>,
    signal: Vec<Spanned<RawSignal>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSignal {
    quantity: Spanned<String>,
    byte_offset: Spanned<i64>,
    #[serde(default)]
    bit_offset: Option<Spanned<i64>>,
    bit_length: Spanned<i64>,
    #[serde(default)]
    signed: bool,
    scale: Spanned<f64>,
    #[serde(default)]
    offset: Option<Spanned<f64>>,
    not_available: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTractor {
    mass_kg: Spanned<f64>,
    wheelbase_m: Spanned<f64>,
    front_half_track_m: Spanned<f64>,
    rear_half_track_m: Spanned<f64>,
    cg_x_from_rear_axle_m: Spanned<f64>,
    cg_y_m: Spanned<f64>,
    cg_height_m: Spanned<f64>,
    pivot_height_m: Spanned<f64>,
    pivot_stop_deg: Spanned<f64>,
    rear_roll_centre_height_m: Spanned<f64>,
    front_tyre_width_m: Spanned<f64>,
    rear_tyre_width_m: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTyres {
    front_vertical_n_per_m: Spanned<f64>,
    front_lateral_n_per_m: Spanned<f64>,
    rear_vertical_n_per_m: Spanned<f64>,
    rear_lateral_n_per_m: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSuspension {
    front_half_track_m: Option<Spanned<f64>>,
    roll_centre_height_m: Spanned<f64>,
    tank_volume_m3: Spanned<f64>,
    tank_precharge_pa: Spanned<f64>,
    piston_area_m2: Spanned<f64>,
    rod_area_m2: Spanned<f64>,
    gas_exponent: Spanned<f64>,
    actuator_lever_arm_m: Option<Spanned<f64>>,
    heave: Option<Spanned<String>>,
    roll_stop_deg: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawImplement {
    name: Spanned<String>,
    mass_kg: Spanned<f64>,
    cg_x_from_rear_axle_m: Spanned<f64>,
    cg_y_m: Spanned<f64>,
    cg_height_m: Spanned<f64>,
}

/// Checks the numbers of one table against open or closed ranges and explains the unit;
/// `num_*` record a problem and go on (NaN for the value), so that every bad value of
/// the table is reported; a range whose bound is NaN (its own value was bad) is not
/// checked, so one mistake does not cause others.
struct Check<'a, 'b> {
    locate: &'a Locator<'b>,
    table: &'a str,
    errors: std::cell::RefCell<Vec<ConfigError>>,
}

impl<'a, 'b> Check<'a, 'b> {
    fn new(locate: &'a Locator<'b>, table: &'a str) -> Check<'a, 'b> {
        Check {
            locate,
            table,
            errors: Default::default(),
        }
    }

    fn note(&self, e: ConfigError) {
        self.errors.borrow_mut().push(e);
    }

    fn num_range(
        &self,
        name: &str,
        v: &Spanned<f64>,
        lo: f64,
        lo_inclusive: bool,
        hi: f64,
        what: &str,
    ) -> f64 {
        let checked = if lo.is_nan() || hi.is_nan() {
            self.range(name, v, f64::MIN, true, f64::MAX, what)
        } else {
            self.range(name, v, lo, lo_inclusive, hi, what)
        };
        checked.unwrap_or_else(|e| {
            self.note(e);
            f64::NAN
        })
    }

    fn num_positive(&self, name: &str, v: &Spanned<f64>, hi: f64, what: &str) -> f64 {
        self.num_range(name, v, 0.0, false, hi, what)
    }

    /// Every problem noted, or `Ok`.
    fn done(self) -> Result<(), ConfigError> {
        ConfigError::combine(self.errors.into_inner())
    }
}

impl Check<'_, '_> {
    fn key(&self, name: &str) -> String {
        format!("{}.{}", self.table, name)
    }

    fn fail(&self, name: &str, v: &Spanned<f64>, why: String) -> ConfigError {
        let mut e = self.locate.at(v.span(), &self.key(name), why);
        e.value = Some(v.get_ref().to_string().into());
        e
    }

    /// `lo < v <= hi` (or `lo <= v` when `lo_inclusive`).
    fn range(
        &self,
        name: &str,
        v: &Spanned<f64>,
        lo: f64,
        lo_inclusive: bool,
        hi: f64,
        what: &str,
    ) -> Result<f64, ConfigError> {
        let x = *v.get_ref();
        if !x.is_finite() {
            return Err(self.fail(name, v, format!("must be a finite number ({what})")));
        }
        let low_ok = if lo_inclusive { x >= lo } else { x > lo };
        if !low_ok {
            let op = if lo_inclusive { ">=" } else { ">" };
            return Err(self.fail(name, v, format!("must be {op} {lo} ({what})")));
        }
        if x > hi {
            return Err(self.fail(
                name,
                v,
                format!("must be <= {hi} ({what}); is the unit right?"),
            ));
        }
        Ok(x)
    }
}

/// The value of `r`, or `None` with its error kept in `errs`.
fn kept<T>(errs: &mut Vec<ConfigError>, r: Result<T, ConfigError>) -> Option<T> {
    r.map_err(|e| errs.push(e)).ok()
}

/// A vehicle, sensor or layout name: at most [`MAX_NAME_CHARS`] characters, none of them
/// control characters (names go into every blob, log line and screen).
fn check_name(
    locate: &Locator<'_>,
    span: Range<usize>,
    key: &str,
    name: &str,
) -> Result<(), ConfigError> {
    let n = name.chars().count();
    if n > MAX_NAME_CHARS || name.chars().any(char::is_control) {
        return Err(locate.at(
            span,
            key,
            format!(
                "{n} characters: a name has at most {MAX_NAME_CHARS} and no control characters"
            ),
        ));
    }
    Ok(())
}

impl RawConfig {
    fn validate(self, locate: &Locator<'_>) -> Result<VehicleConfig, ConfigError> {
        // Every problem of the file is collected, each table and item checked even when
        // an earlier one failed; what depends on a bad part is not checked.
        let mut errs: Vec<ConfigError> = Vec::new();
        if let Some(n) = &self.name {
            if let Err(e) = check_name(locate, n.span(), "name", n.get_ref()) {
                errs.push(e);
            }
        }
        let model = match self.model.get_ref().as_str() {
            "A" | "a" => ModelKind::A,
            "B" | "b" => ModelKind::B,
            "C" | "c" => ModelKind::C,
            "triangle" => ModelKind::Triangle,
            other => {
                errs.push(locate.at(
                    self.model.span(),
                    "model",
                    format!("\"{other}\": must be \"A\", \"B\", \"C\" or \"triangle\""),
                ));
                ModelKind::B
            }
        };
        let tractor = kept(&mut errs, self.tractor.validate(locate));
        let tyres_span = self.tyres.as_ref().map(|t| t.front_vertical_n_per_m.span());
        let tyres_given = self.tyres.is_some();
        let tyres = self.tyres.and_then(|t| kept(&mut errs, t.validate(locate)));
        if !tyres_given && matches!(model, ModelKind::B | ModelKind::C) {
            errs.push(locate.at(
                self.model.span(),
                "model",
                format!(
                    "\"{}\" needs the tyre stiffnesses: add a [tyres] table",
                    model.label()
                ),
            ));
        }
        let suspension_span = self
            .suspension
            .as_ref()
            .map(|s| s.roll_centre_height_m.span());
        let suspension_given = self.suspension.is_some();
        let suspension = match (&tractor, self.suspension) {
            (Some(t), Some(s)) => kept(&mut errs, s.validate(t, locate)),
            _ => None,
        };
        if !suspension_given && model == ModelKind::C {
            errs.push(locate.at(
                self.model.span(),
                "model",
                "\"C\" needs the front suspension: add a [suspension] table".to_string(),
            ));
        }

        let mut implements: Vec<Implement> = Vec::with_capacity(self.implement.len());
        for raw in &self.implement {
            let Some(imp) = kept(&mut errs, raw.get_ref().validate(locate)) else {
                continue;
            };
            if implements.iter().any(|i| i.name == imp.name) {
                errs.push(locate.at(
                    raw.get_ref().name.span(),
                    "implement.name",
                    format!("\"{}\": two implements have this name", imp.name),
                ));
            }
            // An implement may hang outside the wheelbase, but the tractor carrying it
            // must still stand on four wheels on level ground.
            if let Some(t) = &tractor {
                if let Err(why) = check_support(t, Some(&imp)) {
                    errs.push(locate.at(
                        raw.span(),
                        "implement",
                        format!("\"{}\": with this implement {why}", imp.name),
                    ));
                }
            }
            implements.push(imp);
        }

        let active_implement = match &self.active_implement {
            None => None,
            Some(s) if s.get_ref() == "none" => None,
            Some(s) => {
                if !implements.iter().any(|i| &i.name == s.get_ref()) {
                    let known: Vec<_> = implements
                        .iter()
                        .map(|i| format!("\"{}\"", i.name))
                        .collect();
                    errs.push(locate.at(
                        s.span(),
                        "active_implement",
                        format!(
                            "\"{}\": no [[implement]] has this name (known: {}; or \"none\")",
                            s.get_ref(),
                            if known.is_empty() {
                                "none defined".to_string()
                            } else {
                                known.join(", ")
                            }
                        ),
                    ));
                }
                Some(s.get_ref().clone())
            }
        };

        // Whether the tyres and the suspension hold the load: only of parts that are
        // themselves right.
        let parts_ok = errs.is_empty();
        if let (true, Some(tractor), Some(t), Some(span)) = (parts_ok, &tractor, &tyres, tyres_span)
        {
            for imp in std::iter::once(None).chain(implements.iter().map(Some)) {
                if let Err(why) = tyres_hold(tractor, t, imp) {
                    let with = imp
                        .map(|i| format!(" with implement \"{}\"", i.name))
                        .unwrap_or_default();
                    errs.push(locate.at(span.clone(), "tyres", format!("{why}{with}")));
                }
            }
        }
        if let (true, Some(tractor), Some(s), Some(span)) =
            (parts_ok, &tractor, &suspension, suspension_span)
        {
            for imp in std::iter::once(None).chain(implements.iter().map(Some)) {
                if let Err(why) = suspension_holds(tractor, tyres.as_ref(), s, imp) {
                    let with = imp
                        .map(|i| format!(" with implement \"{}\"", i.name))
                        .unwrap_or_default();
                    errs.push(locate.at(span.clone(), "suspension", format!("{why}{with}")));
                }
            }
        }
        let mut daemon = DaemonSettings::default();
        if let Some(d) = &self.daemon {
            let d = d.get_ref();
            if let Some(i) = &d.interface {
                daemon.interface = i.clone();
            }
            if let Some(h) = &d.heartbeat_ms {
                let v = *h.get_ref();
                if !(10..=5000).contains(&v) {
                    errs.push(locate.at(
                        h.span(),
                        "daemon.heartbeat_ms",
                        format!("{v}: must be 10..=5000 ms"),
                    ));
                }
                daemon.heartbeat_ms = v as u64;
            }
            if let Some(v) = &d.status_service {
                daemon.status_service = v.clone();
            }
            if let Some(v) = &d.envelope_service {
                daemon.envelope_service = v.clone();
            }
            if let Some(v) = &d.control_service {
                daemon.control_service = v.clone();
            }
            daemon.iceoryx2_prefix = d.iceoryx2_prefix.clone();
            daemon.iceoryx2_root_path = d.iceoryx2_root_path.clone();
            daemon.cache_dir = d.cache_dir.as_ref().map(PathBuf::from);
            if let Some(c) = &d.control_socket {
                daemon.control_socket = (!c.is_empty()).then(|| PathBuf::from(c));
            }
            if let Some(g) = &d.admin_group {
                let v = g.get_ref();
                let ok = !v.is_empty()
                    && v.len() <= 32
                    && v.bytes()
                        .all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b));
                if !ok {
                    errs.push(locate.at(
                        g.span(),
                        "daemon.admin_group",
                        format!("\"{v}\": must be a group name (letters, digits, . _ -; up to 32)"),
                    ));
                }
                daemon.admin_group = v.clone();
            }
            daemon.state_dir = d.state_dir.as_ref().map(PathBuf::from);
            daemon.log_level = d.log_level.clone();
        }
        if let Some(r) = &self.realtime {
            let r = r.get_ref();
            if let Some(p) = &r.priority {
                let v = *p.get_ref();
                if !(0..=99).contains(&v) {
                    errs.push(locate.at(
                        p.span(),
                        "realtime.priority",
                        format!("{v}: must be 0 (off) or a SCHED_FIFO priority 1..=99"),
                    ));
                }
                daemon.realtime.priority = v as u8;
            }
            if let Some(c) = &r.cpu {
                let v = *c.get_ref();
                if !(0..1024).contains(&v) {
                    errs.push(locate.at(
                        c.span(),
                        "realtime.cpu",
                        format!("{v}: not a CPU number"),
                    ));
                }
                daemon.realtime.cpu = Some(v as usize);
            }
            daemon.realtime.mlockall = r.mlockall;
            daemon.realtime.required = r.required;
        }
        let layouts = kept(&mut errs, validate_layouts(&self.can_layout, locate));
        let sensors = layouts
            .as_ref()
            .and_then(|l| kept(&mut errs, validate_sensors(&self.sensor, l, locate)));
        ConfigError::combine(errs)?;
        let (Some(tractor), Some(layouts), Some(sensors)) = (tractor, layouts, sensors) else {
            // Each is None only after an error, and there was none.
            return Err(locate.at(0..0, "", "internal: a part without an error".into()));
        };

        Ok(VehicleConfig {
            daemon,
            sensors,
            layouts,
            name: self
                .name
                .map(|n| n.into_inner())
                .unwrap_or_else(|| "unnamed tractor".to_string()),
            model,
            tractor,
            tyres,
            suspension,
            implements,
            active_implement,
        })
    }
}

fn validate_layouts(
    raw: &[Spanned<RawLayout>],
    locate: &Locator<'_>,
) -> Result<Vec<CustomLayout>, ConfigError> {
    let mut out: Vec<CustomLayout> = Vec::new();
    let mut errors = Vec::new();
    for l in raw {
        let one = (|| -> Result<CustomLayout, ConfigError> {
            let l = l.get_ref();
            let name = l.name.get_ref().trim().to_string();
            check_name(locate, l.name.span(), "can_layout.name", &name)?;
            if name.is_empty() || MessageKind::by_name(&name).is_some() {
                return Err(locate.at(
                    l.name.span(),
                    "can_layout.name",
                    format!("\"{name}\": must be non-empty and not the name of a built-in message"),
                ));
            }
            if out.iter().any(|o| o.name == name) {
                return Err(locate.at(
                    l.name.span(),
                    "can_layout.name",
                    format!("\"{name}\": two layouts have this name"),
                ));
            }
            let pgn = *l.pgn.get_ref();
            let pf = (pgn >> 8) & 0xFF;
            if !(0..=0x3FFFF).contains(&pgn) || (pf < 240 && pgn & 0xFF != 0) {
                return Err(locate.at(
                    l.pgn.span(),
                    "can_layout.pgn",
                    format!("{pgn}: not a J1939 PGN (0..=262143; a PDU1 PGN, PF < 240, has 0 in its low byte)"),
                ));
            }
            if l.signal.is_empty() {
                return Err(locate.at(
                    l.name.span(),
                    "can_layout.signal",
                    format!("\"{name}\": a layout needs at least one [[can_layout.signal]]"),
                ));
            }
            let mut signals = Vec::new();
            for sig in &l.signal {
                let sig = sig.get_ref();
                let quantity = Quantity::by_name(sig.quantity.get_ref()).ok_or_else(|| {
                    let known: Vec<_> = Quantity::ALL.iter().map(|q| q.name()).collect();
                    locate.at(
                        sig.quantity.span(),
                        "can_layout.signal.quantity",
                        format!(
                            "\"{}\": unknown quantity (known: {})",
                            sig.quantity.get_ref(),
                            known.join(", ")
                        ),
                    )
                })?;
                let byte = *sig.byte_offset.get_ref();
                let bit = sig.bit_offset.as_ref().map_or(0, |b| *b.get_ref());
                let len = *sig.bit_length.get_ref();
                if !(0..8).contains(&byte) || !(0..8).contains(&bit) {
                    return Err(locate.at(
                        sig.byte_offset.span(),
                        "can_layout.signal.byte_offset",
                        "byte_offset must be 0..7 and bit_offset 0..7".into(),
                    ));
                }
                if !(1..=32).contains(&len) || byte * 8 + bit + len > 64 {
                    return Err(locate.at(
                        sig.bit_length.span(),
                        "can_layout.signal.bit_length",
                        format!("{len}: must be 1..32 bits and end inside the 8 data bytes"),
                    ));
                }
                let scale = *sig.scale.get_ref();
                if !scale.is_finite() || scale == 0.0 {
                    return Err(locate.at(
                        sig.scale.span(),
                        "can_layout.signal.scale",
                        format!("{scale}: must be finite and non-zero"),
                    ));
                }
                let offset = sig.offset.as_ref().map_or(0.0, |o| *o.get_ref());
                if !offset.is_finite() {
                    return Err(locate.at(
                        sig.byte_offset.span(),
                        "can_layout.signal.offset",
                        "must be finite".into(),
                    ));
                }
                let not_available = match sig.not_available.as_ref().map(|n| n.get_ref().as_str()) {
                    None if sig.signed => NotAvailableRule::Nmea2000,
                    None => NotAvailableRule::J1939,
                    Some("j1939") => NotAvailableRule::J1939,
                    Some("nmea2000") => NotAvailableRule::Nmea2000,
                    Some("none") => NotAvailableRule::None,
                    Some(other) => {
                        return Err(locate.at(
                            sig.not_available.as_ref().unwrap().span(),
                            "can_layout.signal.not_available",
                            format!("\"{other}\": must be \"j1939\", \"nmea2000\" or \"none\""),
                        ));
                    }
                };
                signals.push(CustomSignal {
                    quantity,
                    start_bit: (byte * 8 + bit) as u32,
                    bit_length: len as u32,
                    signed: sig.signed,
                    scale,
                    offset,
                    not_available,
                });
            }
            Ok(CustomLayout {
                name,
                pgn: pgn as u32,
                signals,
            })
        })();
        match one {
            Ok(x) => out.push(x),
            Err(e) => errors.push(e),
        }
    }
    ConfigError::combine(errors)?;
    Ok(out)
}

fn validate_sensors(
    raw: &[Spanned<RawSensor>],
    layouts: &[CustomLayout],
    locate: &Locator<'_>,
) -> Result<Vec<SensorProfile>, ConfigError> {
    if raw.len() > MAX_SENSORS {
        return Err(locate.at(
            raw[MAX_SENSORS].span(),
            "sensor",
            format!("at most {MAX_SENSORS} sensors"),
        ));
    }
    let mut out: Vec<SensorProfile> = Vec::new();
    let mut errors = Vec::new();
    for (i, s) in raw.iter().enumerate() {
        let one = (|| -> Result<SensorProfile, ConfigError> {
            let s = s.get_ref();
            let role = Role::by_name(s.role.get_ref()).ok_or_else(|| {
                let known: Vec<_> = Role::ALL.iter().map(|r| r.name()).collect();
                locate.at(
                    s.role.span(),
                    "sensor.role",
                    format!(
                        "\"{}\": unknown role (known: {})",
                        s.role.get_ref(),
                        known.join(", ")
                    ),
                )
            })?;
            let sa = *s.source_address.get_ref();
            if !(0..=253).contains(&sa) {
                return Err(locate.at(
                    s.source_address.span(),
                    "sensor.source_address",
                    format!("{sa}: must be a J1939 source address 0..=253 (0x00..0xFD; 254 is the null address, 255 global)"),
                ));
            }
            let wanted = s.message.get_ref().as_str();
            let layout = if let Some(kind) = MessageKind::by_name(wanted) {
                if !role.builtin_messages().contains(&kind) {
                    let ok: Vec<_> = role.builtin_messages().iter().map(|m| m.name()).collect();
                    return Err(locate.at(
                        s.message.span(),
                        "sensor.message",
                        format!("\"{wanted}\" cannot serve the {} role (built-in messages that can: {}; or a [[can_layout]])", role.name(), ok.join(", ")),
                    ));
                }
                Layout::Builtin(kind)
            } else if let Some(custom) = layouts.iter().find(|l| l.name == wanted) {
                if let Some(bad) = custom
                    .signals
                    .iter()
                    .find(|sig| !role.quantities().contains(&sig.quantity))
                {
                    return Err(locate.at(
                        s.message.span(),
                        "sensor.message",
                        format!(
                            "layout \"{wanted}\" has a {} signal, which the {} role does not use",
                            bad.quantity.name(),
                            role.name()
                        ),
                    ));
                }
                Layout::Custom(custom.clone())
            } else {
                let mut known: Vec<String> = MessageKind::ALL
                    .iter()
                    .map(|m| m.name().to_string())
                    .collect();
                known.extend(layouts.iter().map(|l| l.name.clone()));
                return Err(locate.at(
                    s.message.span(),
                    "sensor.message",
                    format!(
                        "\"{wanted}\": no built-in message or [[can_layout]] has this name (known: {})",
                        known.join(", ")
                    ),
                ));
            };
            let axes = match &s.axes {
                None if matches!(layout, Layout::Builtin(k) if k.pgn() >= 0x1F000) => AxisMap::X_FORWARD_Y_RIGHT_Z_DOWN,
                None => AxisMap::IDENTITY,
                Some(a) => AxisMap::parse(a.get_ref()).ok_or_else(|| {
                    locate.at(
                        a.span(),
                        "sensor.axes",
                        format!("{:?}: must name the body axis of sensor X, Y, Z as a signed permutation, e.g. [\"+x\", \"-y\", \"-z\"]", a.get_ref()),
                    )
                })?,
            };
            let angle_convention = match s.angle_convention.as_ref().map(|c| c.get_ref().as_str()) {
                None | Some("euler") => AngleConvention::Euler,
                Some("per_axis") => AngleConvention::PerAxis,
                Some(other) => {
                    return Err(locate.at(
                        s.angle_convention.as_ref().unwrap().span(),
                        "sensor.angle_convention",
                        format!("\"{other}\": must be \"euler\" or \"per_axis\""),
                    ));
                }
            };
            let mounting_rpy_deg = match &s.mounting_rpy_deg {
                None => [0.0; 3],
                Some(m) => match m.get_ref().as_slice() {
                    [r, p, y] if [r, p, y].iter().all(|v| v.is_finite() && v.abs() <= 180.0) => {
                        [*r, *p, *y]
                    }
                    _ => {
                        return Err(locate.at(
                            m.span(),
                            "sensor.mounting_rpy_deg",
                            format!(
                                "{:?}: must be [roll, pitch, yaw] in degrees, each within ±180",
                                m.get_ref()
                            ),
                        ));
                    }
                },
            };
            let inclination_reference = match s
                .inclination_reference
                .as_ref()
                .map(|c| c.get_ref().as_str())
            {
                None | Some("gravity") => InclinationReference::Gravity,
                Some("specific_force") => InclinationReference::SpecificForce,
                Some(other) => {
                    return Err(locate.at(
                        s.inclination_reference.as_ref().unwrap().span(),
                        "sensor.inclination_reference",
                        format!("\"{other}\": must be \"gravity\" (compensated sensor) or \"specific_force\" (pendulum / accelerometer type)"),
                    ));
                }
            };
            if let Some(n) = &s.name {
                check_name(locate, n.span(), "sensor.name", n.get_ref())?;
            }
            let name = s.name.as_ref().map_or_else(
                || format!("{}-{}", role.name(), i + 1),
                |n| n.get_ref().clone(),
            );
            if out.iter().any(|o| o.name == name) {
                return Err(locate.at(
                    s.role.span(),
                    "sensor.name",
                    format!("\"{name}\": two sensors have this name"),
                ));
            }
            let profile = SensorProfile {
                name,
                role,
                source_address: sa as u8,
                layout,
                axes,
                angle_convention,
                mounting_rpy_deg,
                inclination_reference,
            };
            if out.iter().any(|o| {
                o.role == profile.role
                    && o.layout.pgn() == profile.layout.pgn()
                    && o.source_address == profile.source_address
            }) {
                return Err(locate.at(
                    s.role.span(),
                    "sensor",
                    format!(
                        "the {} sensor at source address {sa} on PGN {} is configured twice",
                        role.name(),
                        profile.layout.pgn()
                    ),
                ));
            }
            if role != Role::Speed && out.iter().any(|o| o.role == role) {
                return Err(locate.at(
                    s.role.span(),
                    "sensor.role",
                    format!("a second {} sensor: only speed may have several sources (the first listed is preferred)", role.name()),
                ));
            }
            Ok(profile)
        })();
        match one {
            Ok(x) => out.push(x),
            Err(e) => errors.push(e),
        }
    }
    ConfigError::combine(errors)?;
    Ok(out)
}

/// Why the tyres cannot hold the tractor (model B/C), if they cannot.
fn tyres_hold(
    tractor: &Tractor,
    tyres: &Tyres,
    implement: Option<&Implement>,
) -> Result<(), String> {
    let mass = MassProperties::combine(tractor, implement);
    let chassis = rollwatch_core::model::Chassis::new(tractor, &mass);
    rollwatch_core::model::compliant::CompliantModel::new(
        chassis,
        rollwatch_core::model::TyreStiffness::from(tyres),
    )
    .level_ground_check()
}

/// Why the suspension cannot hold the tractor (model C), if it cannot: the static front
/// load must lift the gas above its precharge, and with the tyres (if given) the tractor
/// must stand on four loaded wheels on a gentle slope.
fn suspension_holds(
    tractor: &Tractor,
    tyres: Option<&Tyres>,
    suspension: &Suspension,
    implement: Option<&Implement>,
) -> Result<(), String> {
    let mass = MassProperties::combine(tractor, implement);
    let front_n =
        mass.mass_kg * rollwatch_core::vehicle::GRAVITY_MPS2 * mass.cg_x_m / tractor.wheelbase_m;
    rollwatch_core::model::suspension::holds(suspension, front_n)?;
    if let Some(t) = tyres {
        rollwatch_core::model::suspended::SuspendedModel::for_vehicle(
            tractor, t, suspension, &mass,
        )
        .level_ground_check()?;
    }
    Ok(())
}

/// The physical checks of a whole vehicle that no single key can make: it stands on
/// level ground with and without each implement, and its tyres (if given) hold it.
/// `parse` applies them with located errors; tools that build a [`VehicleConfig`] in
/// code (tests, generators) call this.
pub fn check_vehicle(cfg: &VehicleConfig) -> Result<(), String> {
    for imp in std::iter::once(None).chain(cfg.implements.iter().map(Some)) {
        check_support(&cfg.tractor, imp)?;
        if let Some(t) = &cfg.tyres {
            tyres_hold(&cfg.tractor, t, imp)?;
        }
        if let Some(s) = &cfg.suspension {
            suspension_holds(&cfg.tractor, cfg.tyres.as_ref(), s, imp)?;
        }
    }
    Ok(())
}

/// Why a CG is not supported on level ground, if it is not.
fn check_support(tractor: &Tractor, implement: Option<&Implement>) -> Result<(), String> {
    let mass = MassProperties::combine(tractor, implement);
    if mass.cg_x_m <= 0.0 || mass.cg_x_m >= tractor.wheelbase_m {
        return Err(format!(
            "the centre of gravity is {:.3} m ahead of the rear axle, outside the wheelbase (0, {}) m: the tractor would tip over on level ground",
            mass.cg_x_m, tractor.wheelbase_m
        ));
    }
    let loads = mass.level_ground_loads_n(tractor);
    if loads.iter().any(|&f| f <= 0.0) {
        return Err(format!(
            "the centre of gravity is {:.3} m to the side, outside the rear track (±{} m): the tractor would tip over on level ground",
            mass.cg_y_m, tractor.rear_half_track_m
        ));
    }
    Ok(())
}

impl RawTractor {
    fn validate(&self, locate: &Locator<'_>) -> Result<Tractor, ConfigError> {
        let c = Check::new(locate, "tractor");
        let wheelbase_m = c.num_positive(
            "wheelbase_m",
            &self.wheelbase_m,
            10.0,
            "metres, rear to front axle",
        );
        let front_half_track_m = c.num_positive(
            "front_half_track_m",
            &self.front_half_track_m,
            3.0,
            "metres, HALF the front track",
        );
        let rear_half_track_m = c.num_positive(
            "rear_half_track_m",
            &self.rear_half_track_m,
            3.0,
            "metres, HALF the rear track",
        );
        let pivot_height_m = c.num_positive(
            "pivot_height_m",
            &self.pivot_height_m,
            3.0,
            "metres above ground",
        );
        let t = Tractor {
            mass_kg: c.num_positive("mass_kg", &self.mass_kg, 100_000.0, "kilograms"),
            wheelbase_m,
            front_half_track_m,
            rear_half_track_m,
            cg_x_from_rear_axle_m: c.num_range(
                "cg_x_from_rear_axle_m",
                &self.cg_x_from_rear_axle_m,
                0.0,
                false,
                wheelbase_m,
                "metres ahead of the rear axle, inside the wheelbase",
            ),
            cg_y_m: c.num_range(
                "cg_y_m",
                &self.cg_y_m,
                -rear_half_track_m,
                false,
                rear_half_track_m,
                "metres, left positive, inside the rear track",
            ),
            cg_height_m: c.num_positive(
                "cg_height_m",
                &self.cg_height_m,
                5.0,
                "metres above ground",
            ),
            pivot_height_m,
            pivot_stop_deg: c.num_range(
                "pivot_stop_deg",
                &self.pivot_stop_deg,
                0.0,
                true,
                30.0,
                "degrees",
            ),
            rear_roll_centre_height_m: c.num_range(
                "rear_roll_centre_height_m",
                &self.rear_roll_centre_height_m,
                0.0,
                true,
                pivot_height_m,
                "metres above ground, at most the pivot height",
            ),
            front_tyre_width_m: c.num_range(
                "front_tyre_width_m",
                &self.front_tyre_width_m,
                0.0,
                false,
                2.0 * front_half_track_m,
                "metres; the tyres may not cross the centre line",
            ),
            rear_tyre_width_m: c.num_range(
                "rear_tyre_width_m",
                &self.rear_tyre_width_m,
                0.0,
                false,
                2.0 * rear_half_track_m,
                "metres; the tyres may not cross the centre line",
            ),
        };
        if t.cg_x_from_rear_axle_m >= t.wheelbase_m {
            c.note(c.fail(
                "cg_x_from_rear_axle_m",
                &self.cg_x_from_rear_axle_m,
                format!(
                    "must be < wheelbase_m = {} (inside the wheelbase)",
                    t.wheelbase_m
                ),
            ));
        }
        if t.cg_y_m.abs() >= t.rear_half_track_m {
            c.note(c.fail(
                "cg_y_m",
                &self.cg_y_m,
                format!(
                    "must be inside the rear track (|cg_y_m| < {})",
                    t.rear_half_track_m
                ),
            ));
        }
        c.done()?;
        Ok(t)
    }
}

impl RawTyres {
    fn validate(&self, locate: &Locator<'_>) -> Result<Tyres, ConfigError> {
        let c = Check::new(locate, "tyres");
        const MAX: f64 = 1.0e8;
        let t = Tyres {
            front_vertical_n_per_m: c.num_positive(
                "front_vertical_n_per_m",
                &self.front_vertical_n_per_m,
                MAX,
                "N/m per tyre",
            ),
            front_lateral_n_per_m: c.num_positive(
                "front_lateral_n_per_m",
                &self.front_lateral_n_per_m,
                MAX,
                "N/m per tyre",
            ),
            rear_vertical_n_per_m: c.num_positive(
                "rear_vertical_n_per_m",
                &self.rear_vertical_n_per_m,
                MAX,
                "N/m per tyre",
            ),
            rear_lateral_n_per_m: c.num_positive(
                "rear_lateral_n_per_m",
                &self.rear_lateral_n_per_m,
                MAX,
                "N/m per tyre",
            ),
        };
        c.done()?;
        Ok(t)
    }
}

impl RawSuspension {
    fn validate(&self, tractor: &Tractor, locate: &Locator<'_>) -> Result<Suspension, ConfigError> {
        let c = Check::new(locate, "suspension");
        if let Some(t) = &self.front_half_track_m
            && *t.get_ref() != tractor.front_half_track_m
        {
            c.note(c.fail(
                "front_half_track_m",
                t,
                format!(
                    "must equal [tractor] front_half_track_m = {} (the suspended wheels are the front wheels); or leave it out",
                    tractor.front_half_track_m
                ),
            ));
        }
        let piston_area_m2 = c.num_positive(
            "piston_area_m2",
            &self.piston_area_m2,
            0.1,
            "square metres, the bore of one actuator",
        );
        let rod_area_m2 = c.num_positive(
            "rod_area_m2",
            &self.rod_area_m2,
            0.1,
            "square metres, the rod of one actuator",
        );
        if rod_area_m2 >= piston_area_m2 {
            c.note(c.fail(
                "rod_area_m2",
                &self.rod_area_m2,
                format!(
                    "must be < piston_area_m2 = {piston_area_m2} (the annulus A_p − A_r would vanish)"
                ),
            ));
        }
        let heave = match &self.heave {
            None => Heave::default(),
            Some(h) => match h.get_ref().as_str() {
                "free" => Heave::Free,
                "blocked" => Heave::Blocked,
                other => {
                    c.note(locate.at(
                        h.span(),
                        "suspension.heave",
                        format!("\"{other}\": must be \"free\" or \"blocked\""),
                    ));
                    Heave::default()
                }
            },
        };
        let s = Suspension {
            heave,
            roll_stop_deg: match &self.roll_stop_deg {
                None => 8.0,
                Some(v) => c.num_positive(
                    "roll_stop_deg",
                    v,
                    30.0,
                    "degrees of body roll relative to the front wheels at the end of stroke",
                ),
            },
            roll_centre_height_m: c.num_positive(
                "roll_centre_height_m",
                &self.roll_centre_height_m,
                tractor.cg_height_m,
                "metres above ground, below the centre of gravity",
            ),
            tank_volume_m3: c.num_positive(
                "tank_volume_m3",
                &self.tank_volume_m3,
                0.1,
                "cubic metres of gas at the precharge, per tank",
            ),
            tank_precharge_pa: c.num_positive(
                "tank_precharge_pa",
                &self.tank_precharge_pa,
                1.0e8,
                "pascals, absolute",
            ),
            piston_area_m2,
            rod_area_m2,
            gas_exponent: c.num_range(
                "gas_exponent",
                &self.gas_exponent,
                1.0,
                true,
                1.67,
                "isentropic exponent: 1.4 for nitrogen, 1.0 isothermal",
            ),
            actuator_lever_arm_m: match &self.actuator_lever_arm_m {
                None => tractor.front_half_track_m,
                Some(v) => c.num_positive(
                    "actuator_lever_arm_m",
                    v,
                    tractor.front_half_track_m,
                    "metres from the centre line, at most the half track",
                ),
            },
        };
        c.done()?;
        Ok(s)
    }
}

impl RawImplement {
    fn validate(&self, locate: &Locator<'_>) -> Result<Implement, ConfigError> {
        let c = Check::new(locate, "implement");
        let name = self.name.get_ref().trim().to_string();
        if name.is_empty() || name == "none" {
            c.note(locate.at(
                self.name.span(),
                "implement.name",
                "must be a non-empty name other than \"none\"".to_string(),
            ));
        }
        if name.len() > MAX_IMPLEMENT_NAME_BYTES || name.chars().any(char::is_control) {
            c.note(locate.at(
                self.name.span(),
                "implement.name",
                format!(
                    "{} bytes: an implement name has at most {MAX_IMPLEMENT_NAME_BYTES} bytes \
                     and no control characters",
                    name.len()
                ),
            ));
        }
        let imp = Implement {
            name,
            mass_kg: c.num_positive("mass_kg", &self.mass_kg, 50_000.0, "kilograms"),
            cg_x_from_rear_axle_m: c.num_range(
                "cg_x_from_rear_axle_m",
                &self.cg_x_from_rear_axle_m,
                -20.0,
                true,
                20.0,
                "metres ahead of the rear axle; negative behind it",
            ),
            cg_y_m: c.num_range(
                "cg_y_m",
                &self.cg_y_m,
                -10.0,
                true,
                10.0,
                "metres, left positive",
            ),
            cg_height_m: c.num_positive(
                "cg_height_m",
                &self.cg_height_m,
                10.0,
                "metres above ground",
            ),
        };
        c.done()?;
        Ok(imp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_column_counts_from_one() {
        assert_eq!(line_column("a\nbc = 1", 5), (2, 4));
        assert_eq!(line_column("x", 0), (1, 1));
    }

    #[test]
    fn unknown_key_suggests_nearest() {
        let m = "unknown field `cg_heigth_m`, expected one of `mass_kg`, `cg_height_m`";
        assert_eq!(
            unknown_key_hint(m).unwrap(),
            " (did you mean `cg_height_m`?)"
        );
        assert!(unknown_key_hint("unknown field `zzz`, expected `mass_kg`").is_none());
    }
}
