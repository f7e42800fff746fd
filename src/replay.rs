//! Offline replay: the daemon's exact core ([`Pipeline`]) over a candump log, as fast as
//! the machine goes, emitting the status timeline. Heartbeats are generated in log time
//! exactly as the daemon would while a source is silent (every `heartbeat_ms` after the
//! last status), so a dropout turns into FAULT offline as it does live. Deterministic:
//! the same log and configuration give byte-identical output.

use std::io::{self, BufRead, Write};

use crate::can::candump::{LogReader, Record};
use crate::pipeline::{Output, Pipeline};
use crate::status::StabilityStatus;
use crate::vehicle::VehicleConfig;

/// Output formats of the status timeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimelineFormat {
    Csv,
    Jsonl,
    Cbor,
}

impl TimelineFormat {
    /// By file extension (.csv, .jsonl, .cbor).
    pub fn of_path(p: &std::path::Path) -> Option<TimelineFormat> {
        match p.extension()?.to_str()? {
            "csv" => Some(TimelineFormat::Csv),
            "jsonl" | "json" => Some(TimelineFormat::Jsonl),
            "cbor" => Some(TimelineFormat::Cbor),
            _ => None,
        }
    }
}

/// What a replay saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReplaySummary {
    pub lines: u64,
    pub frames: u64,
    pub bad_lines: u64,
    pub statuses: u64,
    pub heartbeats: u64,
    /// Highest level reached other than FAULT (0..3).
    pub max_level: u8,
    /// Statuses that were FAULT.
    pub faults: u64,
    /// Statuses per level, OK … FAULT.
    pub levels: [u64; 5],
}

pub const CSV_HEADER: &str = "sequence,frame_t_ns,t_ns,level,beta_deg,sigma_deg,beta_eff_deg,sigma_eff_deg,beta1_deg,beta2_deg,margin1_deg,margin2_deg,ratio,time_to_limit_s,heading_deg,aspect_deg,speed_mps,yaw_rate_dps,flags,data_age_ms,implement";

/// Appends `v` with exactly six decimals (round half away from zero on v·10⁶), or
/// nothing for NaN: fast and deterministic.
fn push_fixed6(buf: &mut Vec<u8>, v: f64) {
    if !v.is_finite() {
        return;
    }
    let scaled = (v * 1e6).round();
    if scaled.abs() >= 9.0e18 {
        buf.extend_from_slice(format!("{v:.6}").as_bytes());
        return;
    }
    let x = scaled as i64;
    if x < 0 {
        buf.push(b'-');
    }
    let a = x.unsigned_abs();
    let mut it = itoa::Buffer::new();
    buf.extend_from_slice(it.format(a / 1_000_000).as_bytes());
    buf.push(b'.');
    let frac = it.format(a % 1_000_000);
    buf.extend(std::iter::repeat_n(b'0', 6 - frac.len()));
    buf.extend_from_slice(frac.as_bytes());
}

fn push_int(buf: &mut Vec<u8>, v: impl itoa::Integer) {
    buf.extend_from_slice(itoa::Buffer::new().format(v).as_bytes());
}

/// A status as one CSV row, appended to `buf` (fixed six decimals, empty for NaN).
pub fn csv_row(buf: &mut Vec<u8>, s: &StabilityStatus, t_ns: i64) {
    push_int(buf, s.sequence);
    buf.push(b',');
    push_int(buf, s.frame_t_ns);
    buf.push(b',');
    push_int(buf, t_ns);
    buf.push(b',');
    buf.extend_from_slice(s.level().name().as_bytes());
    for v in s.values() {
        buf.push(b',');
        push_fixed6(buf, v);
    }
    buf.push(b',');
    push_int(buf, s.flags);
    buf.push(b',');
    push_int(buf, s.data_age_ms);
    buf.push(b',');
    push_int(buf, s.implement);
    buf.push(b'\n');
}

/// A status as one JSON object with the replay time `t_ns`.
pub fn json_value(s: &StabilityStatus, t_ns: i64) -> serde_json::Value {
    let mut v = s.to_json();
    v["t_ns"] = t_ns.into();
    v
}

#[cfg(test)]
mod tests {
    #[test]
    fn fixed_six_decimals() {
        let f = |v: f64| {
            let mut b = Vec::new();
            super::push_fixed6(&mut b, v);
            String::from_utf8(b).unwrap()
        };
        assert_eq!(f(0.0), "0.000000");
        assert_eq!(f(12.5), "12.500000");
        assert_eq!(f(-0.0000004), "0.000000");
        assert_eq!(f(-3.25), "-3.250000");
        assert_eq!(f(26.971886680281), "26.971887");
        assert_eq!(f(f64::NAN), "");
        assert_eq!(f(1e20), "100000000000000000000.000000");
    }
}

#[derive(serde::Serialize)]
struct CborRow {
    t_ns: i64,
    sequence: u64,
    frame_t_ns: i64,
    level: u8,
    values: [f64; 14],
    flags: u32,
    data_age_ms: u32,
    implement: u8,
}

/// Writes statuses in one format.
pub struct TimelineWriter<W: Write> {
    out: W,
    format: TimelineFormat,
    started: bool,
    row: Vec<u8>,
}

impl<W: Write> TimelineWriter<W> {
    pub fn new(out: W, format: TimelineFormat) -> TimelineWriter<W> {
        TimelineWriter {
            out,
            format,
            started: false,
            row: Vec::with_capacity(256),
        }
    }

    pub fn write(&mut self, s: &StabilityStatus, t_ns: i64) -> io::Result<()> {
        match self.format {
            TimelineFormat::Csv => {
                if !self.started {
                    writeln!(self.out, "{CSV_HEADER}")?;
                }
                self.row.clear();
                csv_row(&mut self.row, s, t_ns);
                self.out.write_all(&self.row)?;
            }
            TimelineFormat::Jsonl => {
                serde_json::to_writer(&mut self.out, &json_value(s, t_ns))?;
                self.out.write_all(b"\n")?;
            }
            TimelineFormat::Cbor => {
                let row = CborRow {
                    t_ns,
                    sequence: s.sequence,
                    frame_t_ns: s.frame_t_ns,
                    level: s.level,
                    values: [
                        s.beta_deg,
                        s.sigma_deg,
                        s.beta_eff_deg,
                        s.sigma_eff_deg,
                        s.beta1_deg,
                        s.beta2_deg,
                        s.margin1_deg,
                        s.margin2_deg,
                        s.ratio,
                        s.time_to_limit_s,
                        s.heading_deg,
                        s.aspect_deg,
                        s.speed_mps,
                        s.yaw_rate_dps,
                    ],
                    flags: s.flags,
                    data_age_ms: s.data_age_ms,
                    implement: s.implement,
                };
                ciborium::into_writer(&row, &mut self.out)
                    .map_err(|e| io::Error::other(e.to_string()))?;
            }
        }
        self.started = true;
        Ok(())
    }

    pub fn finish(mut self) -> io::Result<W> {
        if self.format == TimelineFormat::Csv && !self.started {
            writeln!(self.out, "{CSV_HEADER}")?;
        }
        self.out.flush()?;
        Ok(self.out)
    }
}

impl ReplaySummary {
    /// "levels: OK 7359, FAULT 1; highest level OK", or, when the monitor was blind
    /// throughout, "every status FAULT (…): no level reached".
    pub fn levels_text(&self) -> String {
        const NAMES: [&str; 5] = ["OK", "CAUTION", "WARNING", "DANGER", "FAULT"];
        let total: u64 = self.levels.iter().sum();
        if total == 0 {
            return "no status".into();
        }
        if self.levels[4] == total {
            return format!(
                "every status FAULT ({total}): the monitor was blind throughout, no level reached"
            );
        }
        let counts: Vec<String> = NAMES
            .iter()
            .zip(self.levels)
            .filter(|(_, n)| *n > 0)
            .map(|(l, n)| format!("{l} {n}"))
            .collect();
        format!(
            "levels: {}; highest level {}",
            counts.join(", "),
            NAMES[usize::from(self.max_level.min(3))]
        )
    }

    fn tally(&mut self, level: u8) {
        self.levels[usize::from(level.min(4))] += 1;
        if level >= 4 {
            self.faults += 1;
        } else {
            self.max_level = self.max_level.max(level);
        }
    }
}

/// Replays a log through `pipeline`, calling `sink(status, t_ns)` for every status
/// (frame-triggered and heartbeats). `progress` is told the bytes consumed so far.
pub fn replay<R: BufRead>(
    pipeline: &mut Pipeline,
    input: R,
    heartbeat_ns: i64,
    mut sink: impl FnMut(&Output, i64) -> io::Result<()>,
    mut bad_line: impl FnMut(usize, &'static str),
) -> io::Result<ReplaySummary> {
    let mut reader = LogReader::new(input);
    let mut sum = ReplaySummary::default();
    let mut last_status_t: Option<i64> = None;
    while let Some(rec) = reader.next_record() {
        let lf = match rec? {
            Ok(Record::Frame(lf)) => lf,
            Ok(_) => continue,
            Err(e) => {
                sum.bad_lines += 1;
                bad_line(e.line, e.reason);
                continue;
            }
        };
        sum.frames += 1;
        let t = lf.frame.t_ns;
        // Heartbeats the daemon would have sent during the silence before this frame.
        if let Some(mut last) = last_status_t {
            while t - last >= heartbeat_ns {
                last += heartbeat_ns;
                let o = pipeline.handle_tick(last);
                sum.heartbeats += 1;
                sum.tally(o.status.level);
                sink(&o, last)?;
            }
            last_status_t = Some(last);
        }
        if let Some(o) = pipeline.handle_frame(&lf.frame) {
            sum.statuses += 1;
            sum.tally(o.status.level);
            sink(&o, t)?;
            last_status_t = Some(t);
        } else if last_status_t.is_none() {
            // Nothing used yet: heartbeats count from the first frame.
            last_status_t = Some(t);
        }
    }
    sum.lines = reader.counts.lines;
    Ok(sum)
}

/// The pipeline for a configuration, all its envelopes generated, with `implement` (or
/// the configuration's `active_implement`; "none" = bare tractor) active. The one way
/// the daemon, the replay and the tools build the core.
pub fn pipeline_for(cfg: &VehicleConfig, implement: Option<&str>) -> Result<Pipeline, String> {
    let envs = crate::envelope::for_configuration(cfg, cfg.model).map_err(|e| e.to_string())?;
    let active = implement_index(cfg, implement.or(cfg.active_implement.as_deref()))?;
    Ok(Pipeline::new(cfg, cfg.model, envs, active))
}

/// The envelope index of an implement name: 0 for `None` or "none" (the bare tractor),
/// then the `[[implement]]` list in order.
pub fn implement_index(cfg: &VehicleConfig, name: Option<&str>) -> Result<usize, String> {
    match name {
        None | Some("none") => Ok(0),
        Some(n) => cfg
            .implements
            .iter()
            .position(|i| i.name == n)
            .map(|i| i + 1)
            .ok_or_else(|| format!("implement \"{n}\" is not in the configuration")),
    }
}
