//! Offline replay: the daemon's exact core ([`Pipeline`]) over a candump log, as fast as
//! the machine goes, emitting the status timeline. Heartbeats are generated in log time
//! exactly as the daemon would while a source is silent (every `heartbeat_ms` after the
//! last status), so a dropout turns into FAULT offline as it does live. Deterministic:
//! the same log and configuration give byte-identical output.

use std::io::{self, BufRead};

use crate::can::candump::{BadRun, LogReader, NotALog, Record};
use crate::exit::{self, ExitStatus};
use rollwatch_core::envelope::EnvelopeError;
use rollwatch_core::monitor::Level;
use rollwatch_core::pipeline::{Output, Pipeline};
use rollwatch_core::vehicle::VehicleConfig;

/// What a replay saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReplaySummary {
    pub lines: u64,
    pub frames: u64,
    pub bad_lines: u64,
    pub statuses: u64,
    pub heartbeats: u64,
    /// Highest level reached other than FAULT and SETTLING (0..3).
    pub max_level: u8,
    /// Statuses that were FAULT.
    pub faults: u64,
    /// Statuses per level, OK … SETTLING.
    pub levels: [u64; 6],
}

impl ReplaySummary {
    /// "levels: OK 7359, FAULT 1; highest level OK", or, when the monitor was blind
    /// throughout, "every status FAULT (…): no level reached".
    pub fn levels_text(&self) -> String {
        let total: u64 = self.levels.iter().sum();
        if total == 0 {
            return "no status".into();
        }
        let (faults, settling) = (
            self.levels[Level::Fault as usize],
            self.levels[Level::Settling as usize],
        );
        if faults + settling == total {
            let which = match (faults, settling) {
                (_, 0) => "FAULT".to_string(),
                (0, _) => "SETTLING".to_string(),
                (f, s) => format!("FAULT ({f}) or SETTLING ({s})"),
            };
            return format!(
                "every status {which} ({total}): the monitor was blind throughout, no level reached"
            );
        }
        let counts: Vec<String> = Level::ALL
            .iter()
            .zip(self.levels)
            .filter(|(_, n)| *n > 0)
            .map(|(l, n)| format!("{} {n}", l.name()))
            .collect();
        format!(
            "levels: {}; highest level {}",
            counts.join(", "),
            Level::from_u8(self.max_level.min(3)).name()
        )
    }

    fn tally(&mut self, level: u8) {
        let level = Level::from_u8(level);
        self.levels[level as usize] += 1;
        match level {
            Level::Fault => self.faults += 1,
            Level::Settling => {}
            l => self.max_level = self.max_level.max(l as u8),
        }
    }
}

/// Why a replay stopped.
#[derive(Debug)]
pub enum ReplayError {
    /// Reading the log, or the sink's error.
    Io(io::Error),
    /// A run of bad lines: the input is something else (a binary file, the wrong file).
    NotALog(NotALog),
}

impl From<io::Error> for ReplayError {
    fn from(e: io::Error) -> Self {
        ReplayError::Io(e)
    }
}

impl std::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReplayError::Io(e) => e.fmt(f),
            ReplayError::NotALog(n) => n.fmt(f),
        }
    }
}

/// Replays a log through `pipeline`, calling `sink(status, t_ns)` for every status
/// (frame-triggered and heartbeats) and `bad_line(line, reason)` for a line skipped.
pub fn replay<R: BufRead>(
    pipeline: &mut Pipeline,
    input: R,
    sink: impl FnMut(&Output, i64) -> io::Result<()>,
    bad_line: impl FnMut(usize, &'static str),
) -> Result<ReplaySummary, ReplayError> {
    replay_observed(pipeline, input, |_| {}, sink, |_, _| {}, bad_line)
}

/// [`replay`], with every frame handed to `on_frame` before the pipeline takes it and
/// `on_status` given the pipeline after each status (the event recorder of `--events`
/// keeps them and its state, as the daemon's does; like the daemon, the replay calls
/// [`Pipeline::after_publish`] after each status).
pub fn replay_observed<R: BufRead>(
    pipeline: &mut Pipeline,
    input: R,
    mut on_frame: impl FnMut(&rollwatch_core::can::frame::Frame),
    mut sink: impl FnMut(&Output, i64) -> io::Result<()>,
    mut on_status: impl FnMut(&Output, &Pipeline),
    mut bad_line: impl FnMut(usize, &'static str),
) -> Result<ReplaySummary, ReplayError> {
    let mut reader = LogReader::new(input);
    let mut sum = ReplaySummary::default();
    let mut bad_run = BadRun::default();
    while let Some(rec) = reader.next_record() {
        let lf = match rec? {
            Ok(Record::Frame(lf)) => lf,
            Ok(_) => continue,
            Err(e) => {
                sum.bad_lines += 1;
                bad_line(e.line, e.reason);
                bad_run.bad(e).map_err(ReplayError::NotALog)?;
                continue;
            }
        };
        bad_run.good();
        sum.frames += 1;
        let t = lf.frame.t_ns;
        // The heartbeats the daemon would have sent during the silence before this frame:
        // time advanced to each due time in turn, as a paced source's wake-ups do live.
        let at = lf.frame.timestamp();
        while let Some(due) = pipeline.poll_timeout().filter(|&due| due <= at) {
            let Some(o) = pipeline.handle_timeout(due) else {
                break;
            };
            sum.heartbeats += 1;
            sum.tally(o.status.level);
            sink(&o, due.as_ns())?;
            pipeline.after_publish();
            on_status(&o, pipeline);
        }
        on_frame(&lf.frame);
        if let Some(o) = pipeline.handle_frame(&lf.frame) {
            sum.statuses += 1;
            sum.tally(o.status.level);
            sink(&o, t)?;
            pipeline.after_publish();
            on_status(&o, pipeline);
        }
    }
    sum.lines = reader.counts.lines;
    Ok(sum)
}

/// The pipeline for a configuration with `implement` (or the configuration's
/// `active_implement`; "none" = bare tractor) active, holding that implement's envelope
/// only: a replay cannot switch implements, so the others are not generated (a fifth of
/// the start-up with four implements). The one way the replay and the tools build the
/// core; the daemon builds it with every envelope, the same ones.
pub fn pipeline_for(
    cfg: &VehicleConfig,
    implement: Option<&str>,
) -> Result<Pipeline, PipelineError> {
    let active = implement_index(cfg, implement.or(cfg.active_implement.as_deref()))?;
    let name = active
        .checked_sub(1)
        .map(|i| cfg.implements[i].name.as_str());
    let env = rollwatch_core::envelope::ImplementEnvelope::for_implement(cfg, cfg.model, name)?;
    Ok(Pipeline::with_one_envelope(cfg, cfg.model, env, active))
}

/// Why the core for a replay could not be built.
#[derive(Debug, Clone, PartialEq)]
pub enum PipelineError {
    /// The implement asked for is not in the configuration (exit 64, as for `implement
    /// set`).
    NoSuchImplement(NoSuchImplement),
    /// Its envelope could not be generated (exit 78: the configuration cannot work).
    Envelope(EnvelopeError),
}

impl From<NoSuchImplement> for PipelineError {
    fn from(e: NoSuchImplement) -> Self {
        PipelineError::NoSuchImplement(e)
    }
}

impl From<EnvelopeError> for PipelineError {
    fn from(e: EnvelopeError) -> Self {
        PipelineError::Envelope(e)
    }
}

impl std::fmt::Display for PipelineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PipelineError::NoSuchImplement(e) => e.fmt(f),
            PipelineError::Envelope(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for PipelineError {}

impl ExitStatus for PipelineError {
    fn exit_status(&self) -> u8 {
        match self {
            PipelineError::NoSuchImplement(e) => e.exit_status(),
            PipelineError::Envelope(_) => exit::CONFIG,
        }
    }
}

/// An implement name the configuration does not have, with the ones it has.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NoSuchImplement {
    pub name: String,
    pub known: Vec<String>,
}

impl std::fmt::Display for NoSuchImplement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "implement \"{}\" is not in the configuration (known: ",
            self.name
        )?;
        if self.known.is_empty() {
            f.write_str("none defined")?;
        } else {
            f.write_str(&self.known.join(", "))?;
        }
        f.write_str("; or none)")
    }
}

impl std::error::Error for NoSuchImplement {}

impl ExitStatus for NoSuchImplement {
    fn exit_status(&self) -> u8 {
        exit::NO_SUCH_IMPLEMENT
    }
}

/// The envelope index of an implement name: 0 for `None` or "none" (the bare tractor),
/// then the `[[implement]]` list in order.
pub fn implement_index(cfg: &VehicleConfig, name: Option<&str>) -> Result<usize, NoSuchImplement> {
    match name {
        None | Some("none") => Ok(0),
        Some(n) => cfg
            .implements
            .iter()
            .position(|i| i.name == n)
            .map(|i| i + 1)
            .ok_or_else(|| NoSuchImplement {
                name: n.to_string(),
                known: cfg.implements.iter().map(|i| i.name.clone()).collect(),
            }),
    }
}
