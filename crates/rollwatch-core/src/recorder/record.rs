//! One record of the event recorder — a frame the filters accepted, a status published,
//! a trigger, an input that is not a frame, the pipeline's state — and its bytes: `[u32 length][u32 CRC-32 of the payload][payload]`, little
//! endian, the payload `kind u8, t_ns i64, body`. A reader stops at the first record
//! whose length or CRC is wrong: a file cut by a power loss reads up to its last whole
//! record and never accepts a torn one.

use crate::can::frame::{Frame, FrameKind};
use crate::status::StabilityStatus;

/// The longest pipeline state (its CBOR; the default sensor set's is ~9 kB).
pub const MAX_STATE_BYTES: usize = 48 * 1024;
/// The longest payload: a state (kind, time, format, CBOR).
pub const MAX_PAYLOAD: usize = 1 + 8 + 2 + MAX_STATE_BYTES;
/// The format of a state record's CBOR ([`crate::pipeline::PipelineState`]'s fields):
/// a replay refuses another.
pub const STATE_FORMAT: u16 = 1;
/// Length and CRC before each payload.
pub const FRAMING: usize = 8;
/// An operator's note is cut to this many bytes.
pub const MAX_TEXT: usize = 120;

/// Record kinds (the payload's first byte).
pub mod kind {
    pub const FRAME: u8 = 1;
    pub const STATUS: u8 = 2;
    pub const TRIGGER: u8 = 3;
    pub const INPUT: u8 = 4;
    pub const STATE: u8 = 5;
}

/// What the pipeline was told that is not a frame (so a replay tells it the same).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// The bus went down (true) or came back.
    BusDown(bool),
    /// The operator switched to implement `n` (0 the bare tractor).
    Implement(u8),
    /// The operator cancelled the overturn alarm.
    CancelAlarm,
    /// A replayed log started again.
    Restart,
}

impl Input {
    fn code(self) -> (u8, u8) {
        match self {
            Input::BusDown(d) => (1, u8::from(d)),
            Input::Implement(n) => (2, n),
            Input::CancelAlarm => (3, 0),
            Input::Restart => (4, 0),
        }
    }

    fn from_code(c: u8, arg: u8) -> Option<Input> {
        Some(match (c, arg) {
            (1, 0 | 1) => Input::BusDown(arg == 1),
            (2, n) => Input::Implement(n),
            (3, 0) => Input::CancelAlarm,
            (4, 0) => Input::Restart,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Input::BusDown(true) => "bus_down",
            Input::BusDown(false) => "bus_up",
            Input::Implement(_) => "implement",
            Input::CancelAlarm => "cancel_alarm",
            Input::Restart => "restart",
        }
    }
}

/// What opened or extended an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum TriggerKind {
    /// The level entered DANGER.
    Danger = 1,
    /// FAULT while the tractor was moving (a sensor or the bus lost at work).
    FaultWhileMoving = 2,
    /// OVERTURNED was decided.
    Overturn = 3,
    /// The operator asked (`rollwatch mark`, the display).
    Mark = 4,
}

impl TriggerKind {
    pub fn from_u8(b: u8) -> Option<TriggerKind> {
        Some(match b {
            1 => TriggerKind::Danger,
            2 => TriggerKind::FaultWhileMoving,
            3 => TriggerKind::Overturn,
            4 => TriggerKind::Mark,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            TriggerKind::Danger => "danger",
            TriggerKind::FaultWhileMoving => "fault_while_moving",
            TriggerKind::Overturn => "overturn",
            TriggerKind::Mark => "mark",
        }
    }

    /// Events with this trigger are kept until exported (the investigator's).
    pub fn locks(self) -> bool {
        matches!(self, TriggerKind::Danger | TriggerKind::Overturn)
    }
}

/// A trigger with its time and (a mark's) text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Trigger {
    pub kind: TriggerKind,
    pub t_ns: i64,
    pub text: heapless::String<MAX_TEXT>,
}

impl Trigger {
    pub fn new(kind: TriggerKind, t_ns: i64, text: &str) -> Trigger {
        let mut t = heapless::String::new();
        for c in text.chars() {
            if t.push(c).is_err() {
                break;
            }
        }
        Trigger {
            kind,
            t_ns,
            text: t,
        }
    }
}

/// One record.
#[derive(Debug, Clone, PartialEq)]
pub enum Record {
    Frame(Frame),
    /// A published status and the time it was made at (the frames' time base).
    Status {
        t_ns: i64,
        status: StabilityStatus,
    },
    Trigger(Trigger),
    Input {
        t_ns: i64,
        input: Input,
    },
    /// The pipeline's state after the status of `t_ns` ([`STATE_FORMAT`] CBOR of
    /// [`crate::pipeline::PipelineState`], at most [`MAX_STATE_BYTES`]): where a replay
    /// can start. Made by the recorder's thread, never on the frame path.
    State {
        t_ns: i64,
        cbor: alloc::vec::Vec<u8>,
    },
}

impl Record {
    pub fn t_ns(&self) -> i64 {
        match self {
            Record::Frame(f) => f.t_ns,
            Record::Status { t_ns, .. } => *t_ns,
            Record::Trigger(t) => t.t_ns,
            Record::Input { t_ns, .. } | Record::State { t_ns, .. } => *t_ns,
        }
    }

    /// The framed bytes into `out` (at least [`FRAMING`] + [`MAX_PAYLOAD`] long); how many.
    pub fn encode(&self, out: &mut [u8]) -> usize {
        let p = &mut out[FRAMING..];
        let n = match self {
            Record::Frame(f) => {
                p[0] = kind::FRAME;
                p[1..9].copy_from_slice(&f.t_ns.to_le_bytes());
                p[9..13].copy_from_slice(&f.id.to_le_bytes());
                let k = match f.kind {
                    FrameKind::Data => 0,
                    FrameKind::Remote => 1,
                    FrameKind::Error => 2,
                };
                p[13] = u8::from(f.extended) | (k << 1);
                p[14] = f.len;
                p[15..23].copy_from_slice(&f.data);
                23
            }
            Record::Status { t_ns, status } => {
                p[0] = kind::STATUS;
                p[1..9].copy_from_slice(&t_ns.to_le_bytes());
                let size = core::mem::size_of::<StabilityStatus>();
                // SAFETY: StabilityStatus is repr(C), Copy, with explicit padding fields
                // and no pointers: its bytes are its value (as iceoryx2 ships it).
                let bytes = unsafe {
                    core::slice::from_raw_parts(
                        (status as *const StabilityStatus).cast::<u8>(),
                        size,
                    )
                };
                p[9..9 + size].copy_from_slice(bytes);
                9 + size
            }
            Record::Trigger(t) => {
                p[0] = kind::TRIGGER;
                p[1..9].copy_from_slice(&t.t_ns.to_le_bytes());
                p[9] = t.kind as u8;
                let text = t.text.as_bytes();
                p[10] = text.len() as u8;
                p[11..11 + text.len()].copy_from_slice(text);
                11 + text.len()
            }
            Record::Input { t_ns, input } => {
                p[0] = kind::INPUT;
                p[1..9].copy_from_slice(&t_ns.to_le_bytes());
                (p[9], p[10]) = input.code();
                11
            }
            Record::State { t_ns, cbor } => {
                p[0] = kind::STATE;
                p[1..9].copy_from_slice(&t_ns.to_le_bytes());
                p[9..11].copy_from_slice(&STATE_FORMAT.to_le_bytes());
                let n = cbor.len().min(MAX_STATE_BYTES);
                p[11..11 + n].copy_from_slice(&cbor[..n]);
                11 + n
            }
        };
        let crc = crc32fast::hash(&out[FRAMING..FRAMING + n]);
        out[0..4].copy_from_slice(&(n as u32).to_le_bytes());
        out[4..8].copy_from_slice(&crc.to_le_bytes());
        FRAMING + n
    }

    /// A payload (the bytes after length and CRC) back into a record; `None` if it is
    /// not one.
    pub fn decode(p: &[u8]) -> Option<Record> {
        let (&k, rest) = p.split_first()?;
        let t_ns = i64::from_le_bytes(rest.get(..8)?.try_into().ok()?);
        let body = &rest[8..];
        Some(match k {
            kind::FRAME if body.len() == 14 => {
                let id = u32::from_le_bytes(body[0..4].try_into().ok()?);
                let kind = match (body[4] >> 1) & 3 {
                    0 => FrameKind::Data,
                    1 => FrameKind::Remote,
                    2 => FrameKind::Error,
                    _ => return None,
                };
                let len = body[5];
                if len > 8 {
                    return None;
                }
                let mut data = [0u8; 8];
                data.copy_from_slice(&body[6..14]);
                Record::Frame(Frame {
                    id,
                    extended: body[4] & 1 == 1,
                    kind,
                    len,
                    data,
                    t_ns,
                })
            }
            kind::STATUS if body.len() == core::mem::size_of::<StabilityStatus>() => {
                let mut status = core::mem::MaybeUninit::<StabilityStatus>::uninit();
                // SAFETY: every bit pattern is a valid StabilityStatus (integers, floats
                // and byte arrays only); the length was checked.
                let status = unsafe {
                    core::ptr::copy_nonoverlapping(
                        body.as_ptr(),
                        status.as_mut_ptr().cast::<u8>(),
                        body.len(),
                    );
                    status.assume_init()
                };
                Record::Status { t_ns, status }
            }
            kind::TRIGGER if body.len() >= 2 => {
                let kind = TriggerKind::from_u8(body[0])?;
                let n = usize::from(body[1]);
                let text = core::str::from_utf8(body.get(2..2 + n)?).ok()?;
                Record::Trigger(Trigger::new(kind, t_ns, text))
            }
            kind::INPUT if body.len() == 2 => Record::Input {
                t_ns,
                input: Input::from_code(body[0], body[1])?,
            },
            kind::STATE if body.len() >= 2 => {
                let format = u16::from_le_bytes([body[0], body[1]]);
                if format != STATE_FORMAT {
                    return None;
                }
                Record::State {
                    t_ns,
                    cbor: body[2..].to_vec(),
                }
            }
            _ => return None,
        })
    }
}

/// The time of a framed record, without decoding it (its payload's bytes 1–8).
pub fn framed_t_ns(framed: &[u8]) -> Option<i64> {
    let t = framed.get(FRAMING + 1..FRAMING + 9)?;
    Some(i64::from_le_bytes(t.try_into().ok()?))
}

/// The next record of `bytes`: (record, bytes it took), `None` at the end or at the
/// first torn or corrupt one.
pub fn next_record(bytes: &[u8]) -> Option<(Record, usize)> {
    let len = u32::from_le_bytes(bytes.get(0..4)?.try_into().ok()?) as usize;
    if len == 0 || len > MAX_PAYLOAD {
        return None;
    }
    let crc = u32::from_le_bytes(bytes.get(4..8)?.try_into().ok()?);
    let payload = bytes.get(FRAMING..FRAMING + len)?;
    if crc32fast::hash(payload) != crc {
        return None;
    }
    Some((Record::decode(payload)?, FRAMING + len))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn records() -> [Record; 5] {
        let f = Frame::data(0x0CF0_29E2, true, &[1, 2, 3, 4, 5, 6, 7, 8], 123).unwrap();
        let mut s = StabilityStatus::from_assessment(
            &crate::monitor::Monitor::blind_assessment(),
            crate::vehicle::ModelKind::B,
            0,
            0,
            7,
            9,
            0,
        );
        s.latitude_deg = 44.35;
        [
            Record::Frame(f),
            Record::Status {
                t_ns: -5,
                status: s,
            },
            Record::Trigger(Trigger::new(
                TriggerKind::Mark,
                77,
                "ditch at the headland é",
            )),
            Record::Input {
                t_ns: 80,
                input: Input::Implement(3),
            },
            Record::State {
                t_ns: 81,
                cbor: alloc::vec![0xA0, 1, 2],
            },
        ]
    }

    #[test]
    fn records_read_back_and_a_torn_or_flipped_one_is_refused() {
        let mut buf = alloc::vec![0u8; FRAMING + MAX_PAYLOAD];
        let mut file = alloc::vec::Vec::new();
        for r in records() {
            let n = r.encode(&mut buf);
            file.extend_from_slice(&buf[..n]);
        }
        let mut at = 0;
        let mut back = alloc::vec::Vec::new();
        while let Some((r, n)) = next_record(&file[at..]) {
            back.push(r);
            at += n;
        }
        assert_eq!(at, file.len());
        // NaN != NaN: compare the status through its bytes.
        assert_eq!(back.len(), 5);
        assert_eq!(back[0], records()[0]);
        assert_eq!(back[2..], records()[2..]);
        let Record::Status { status, .. } = &back[1] else {
            panic!()
        };
        assert_eq!(status.latitude_deg, 44.35);
        // Every cut short of the end reads the whole records before it, never more.
        for cut in 0..file.len() {
            let mut at = 0;
            let mut n_read = 0;
            while let Some((_, n)) = next_record(&file[at..cut]) {
                at += n;
                n_read += 1;
            }
            assert!(at <= cut && n_read <= 5);
        }
        // A flipped bit anywhere in a record: that record and what follows are refused.
        for i in 0..file.len() {
            let mut bad = file.clone();
            bad[i] ^= 0x10;
            let mut at = 0;
            while let Some((_, n)) = next_record(&bad[at..]) {
                at += n;
            }
            assert!(at <= i, "a flipped byte {i} was accepted");
        }
    }
}
