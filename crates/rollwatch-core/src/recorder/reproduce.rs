//! An event's records replayed through the core (`rollwatch events replay`): from its
//! first pipeline state, every frame and input in order; every status the pipeline makes
//! must be the one recorded, to the bit, and every later state the one recorded too.

use alloc::string::String;

use super::record::{Input, Record};
use crate::pipeline::{Output, Pipeline, PipelineState, RestoreError};
use crate::status::StabilityStatus;
use crate::time::Timestamp;

/// What a replay that matched covered.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Reproduced {
    /// The state it started from, and the statuses before it (not replayable).
    pub from_t_ns: i64,
    pub statuses_before: u64,
    /// Statuses made and found identical.
    pub statuses: u64,
    /// Later states found identical.
    pub states: u64,
    pub frames: u64,
    pub inputs: u64,
}

/// Where the replay parted from the recording.
#[derive(Debug, Clone, PartialEq)]
pub enum Divergence {
    /// No state record: nothing to start from.
    NoState,
    /// The state does not restore.
    Restore(RestoreError),
    /// A recorded status differs from the one made (record number, time, what differs).
    Status {
        record: usize,
        t_ns: i64,
        what: String,
    },
    /// A frame made a status the recording does not have.
    Unrecorded { record: usize, t_ns: i64 },
    /// A later state differs from the pipeline's.
    State { record: usize, t_ns: i64 },
    /// An input this pipeline cannot take (an implement it does not hold).
    Input { record: usize, what: &'static str },
}

impl core::fmt::Display for Divergence {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let s = |t: &i64| *t as f64 / 1e9;
        match self {
            Divergence::NoState => write!(
                f,
                "the event holds no pipeline state (a file from before state records, or one cut within its first second): nothing to start from"
            ),
            Divergence::Restore(e) => write!(f, "{e}"),
            Divergence::Status { record, t_ns, what } => write!(
                f,
                "record {record} (t = {:.3} s): the status differs: {what}",
                s(t_ns)
            ),
            Divergence::Unrecorded { record, t_ns } => write!(
                f,
                "record {record} (t = {:.3} s): the frame makes a status the event does not have",
                s(t_ns)
            ),
            Divergence::State { record, t_ns } => write!(
                f,
                "record {record} (t = {:.3} s): the pipeline's state differs from the one recorded",
                s(t_ns)
            ),
            Divergence::Input { record, what } => write!(f, "record {record}: {what}"),
        }
    }
}

fn bytes(s: &StabilityStatus) -> &[u8] {
    // SAFETY: repr(C), Copy, explicit padding fields, no pointers (as record.rs).
    unsafe {
        core::slice::from_raw_parts(
            (s as *const StabilityStatus).cast::<u8>(),
            core::mem::size_of::<StabilityStatus>(),
        )
    }
}

/// The fields an investigator reads first, where two statuses differ.
fn difference(recorded: &StabilityStatus, made: &StabilityStatus, made_t_ns: i64) -> String {
    use core::fmt::Write;
    let mut w = String::new();
    let mut field = |name: &str, a: f64, b: f64| {
        if a.to_bits() != b.to_bits() {
            let _ = write!(w, "{name} recorded {a} replayed {b}; ");
        }
    };
    field("level", recorded.level.into(), made.level.into());
    field("flags", recorded.flags.into(), made.flags.into());
    field("sequence", recorded.sequence as f64, made.sequence as f64);
    field("beta_deg", recorded.beta_deg, made.beta_deg);
    field("sigma_deg", recorded.sigma_deg, made.sigma_deg);
    field("beta_eff_deg", recorded.beta_eff_deg, made.beta_eff_deg);
    field("margin1_deg", recorded.margin1_deg, made.margin1_deg);
    field("ratio", recorded.ratio, made.ratio);
    field("speed_mps", recorded.speed_mps, made.speed_mps);
    field(
        "alarm_state",
        recorded.alarm_state.into(),
        made.alarm_state.into(),
    );
    if w.is_empty() {
        let _ = write!(w, "other fields (made at t = {made_t_ns} ns)");
    }
    w
}

/// Replays `records` (an event's, in order) through `pipeline`, a new pipeline of the
/// configuration that recorded them.
pub fn reproduce<'a>(
    pipeline: &mut Pipeline,
    records: impl IntoIterator<Item = &'a Record>,
) -> Result<Reproduced, Divergence> {
    let mut done = Reproduced::default();
    let mut started = false;
    // The status the last frame made, until its record comes.
    let mut pending: Option<Output> = None;
    for (i, r) in records.into_iter().enumerate() {
        if !started {
            match r {
                Record::State { t_ns, cbor } => {
                    let s = PipelineState::from_cbor(cbor).map_err(Divergence::Restore)?;
                    pipeline.restore(s).map_err(Divergence::Restore)?;
                    started = true;
                    done.from_t_ns = *t_ns;
                }
                Record::Status { .. } => done.statuses_before += 1,
                _ => {}
            }
            continue;
        }
        let next_is_its_status = matches!(r, Record::Status { .. } | Record::Trigger(_));
        if let Some(o) = pending.take_if(|_| !next_is_its_status) {
            return Err(Divergence::Unrecorded {
                record: i,
                t_ns: o.t_ns,
            });
        }
        match r {
            Record::Frame(f) => {
                done.frames += 1;
                pending = pipeline.handle_frame(f);
            }
            Record::Status { t_ns, status } => {
                // Not the last frame's: a heartbeat, judged at the instant recorded.
                let made = pending
                    .take()
                    .unwrap_or_else(|| pipeline.handle_tick(Timestamp::from_ns(*t_ns)));
                if made.t_ns != *t_ns || bytes(&made.status) != bytes(status) {
                    return Err(Divergence::Status {
                        record: i,
                        t_ns: *t_ns,
                        what: difference(status, &made.status, made.t_ns),
                    });
                }
                pipeline.after_publish();
                done.statuses += 1;
            }
            Record::Input { input, .. } => {
                done.inputs += 1;
                match *input {
                    Input::BusDown(d) => pipeline.set_bus_down(d),
                    Input::Implement(n) => {
                        if !pipeline.set_implement(usize::from(n)) {
                            return Err(Divergence::Input {
                                record: i,
                                what: "a switch to an implement this configuration does not have",
                            });
                        }
                    }
                    Input::CancelAlarm => {
                        pipeline.cancel_alarm();
                    }
                    Input::Restart => pipeline.restart(),
                }
            }
            Record::State { t_ns, cbor } => {
                if pipeline.snapshot().to_cbor() != *cbor {
                    return Err(Divergence::State {
                        record: i,
                        t_ns: *t_ns,
                    });
                }
                done.states += 1;
            }
            Record::Trigger(_) => {}
        }
    }
    if started {
        Ok(done)
    } else {
        Err(Divergence::NoState)
    }
}
