//! The sensor input stage of the core: frames in, body-frame [`Measurement`]s out,
//! every frame accounted for. No allocation, no clock: time is the frame's.

use super::fast_packet::FastPacket;
use super::frame::{Frame, FrameKind};
use super::j1939::J1939Id;
use super::message::MessageKind;
use super::profile::{Layout, Reading, SensorProfile};
use super::sender_watch::SenderWatch;

/// The most sensors a configuration may have (fixed-size bookkeeping).
pub const MAX_SENSORS: usize = 16;

/// One sensor reading with its time and origin.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Measurement {
    /// Receive time of the frame, ns.
    pub t_ns: i64,
    /// Index of the sensor in the configuration's `[[sensor]]` list.
    pub sensor: u8,
    pub reading: Reading,
}

/// What the input stage saw, by category. Everything that is not used is counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct InputCounters {
    pub frames: u64,
    /// Frames that produced at least one measurement.
    pub used: u64,
    /// A configured PGN from a source address no sensor is configured at: another
    /// device, or someone spoofing ours. Never used.
    pub wrong_source: u64,
    /// A built-in PGN no sensor is configured for.
    pub unused_known: u64,
    /// PGNs rollwatch does not know, and 11-bit frames.
    pub unrelated: u64,
    pub remote: u64,
    pub error_frames: u64,
    /// Measurements with at least one field not available / error / too short / FOM
    /// rejected.
    pub degraded_fields: u64,
    /// Frames of a sensor in conflict (a second sender at its address): not used.
    pub conflict: u64,
    /// Frames of a configured sensor's fast-packet message (NMEA 2000 129029) before its
    /// last: gathered, used when the message is whole.
    pub fast_packet_parts: u64,
    /// Fast-packet messages dropped unfinished (a frame lost or out of order; a tally,
    /// not a bucket: their frames were counted as parts).
    pub fast_packet_dropped: u64,
}

impl InputCounters {
    /// The buckets' sum: every frame lands in exactly one, so this is `frames` (what
    /// the tests and fuzzers hold the input stage to).
    pub fn bucket_total(&self) -> u64 {
        self.used
            + self.wrong_source
            + self.unused_known
            + self.unrelated
            + self.remote
            + self.error_frames
            + self.conflict
            + self.fast_packet_parts
    }
}

/// Per-sensor tallies.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SensorCounters {
    pub frames: u64,
    pub not_available: u64,
    pub missing: u64,
    pub fom_rejected: u64,
    /// Time of the last frame, ns (0: none yet).
    pub last_t_ns: i64,
}

/// Frames → measurements for a set of sensor profiles.
#[derive(Debug, Clone)]
pub struct SensorInput {
    profiles: heapless::Vec<SensorProfile, MAX_SENSORS>,
    pub counters: InputCounters,
    pub per_sensor: [SensorCounters; MAX_SENSORS],
    /// Each sensor's watch for a second sender at its address.
    pub senders: [SenderWatch; MAX_SENSORS],
    /// Each sensor's fast-packet message being gathered (used by fast-packet layouts
    /// only; fixed at start, no allocation).
    fast: [FastPacket; MAX_SENSORS],
}

/// What the input stage has counted and is gathering, for its configured sensors (a
/// pipeline snapshot holds it; the profiles are the configuration's).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct InputState {
    pub counters: InputCounters,
    per_sensor: heapless::Vec<SensorCounters, MAX_SENSORS>,
    senders: heapless::Vec<SenderWatch, MAX_SENSORS>,
    fast: heapless::Vec<FastPacket, MAX_SENSORS>,
}

impl SensorInput {
    /// What it has counted and is gathering (a copy: no allocation).
    pub fn live_state(&self) -> InputState {
        let n = self.profiles.len();
        InputState {
            counters: self.counters,
            per_sensor: heapless::Vec::from_slice(&self.per_sensor[..n]).unwrap_or_default(),
            senders: heapless::Vec::from_slice(&self.senders[..n]).unwrap_or_default(),
            fast: heapless::Vec::from_slice(&self.fast[..n]).unwrap_or_default(),
        }
    }

    /// Takes a snapshot's state; refused if it is for another number of sensors, or a
    /// fast packet being gathered is not one a frame could have left (a hostile file).
    pub fn restore_live_state(&mut self, s: &InputState) -> Result<(), &'static str> {
        let n = self.profiles.len();
        if s.per_sensor.len() != n || s.senders.len() != n || s.fast.len() != n {
            return Err("it is for another number of sensors");
        }
        if !s.fast.iter().all(FastPacket::is_consistent) {
            return Err("a fast packet being gathered has impossible lengths");
        }
        self.counters = s.counters;
        self.per_sensor[..n].copy_from_slice(&s.per_sensor);
        self.senders[..n].copy_from_slice(&s.senders);
        self.fast[..n].copy_from_slice(&s.fast);
        Ok(())
    }

    /// `profiles` beyond [`MAX_SENSORS`] are refused by configuration validation.
    pub fn new(profiles: &[SensorProfile]) -> SensorInput {
        let mut v = heapless::Vec::new();
        for p in profiles.iter().take(MAX_SENSORS) {
            let _ = v.push(p.clone());
        }
        SensorInput {
            profiles: v,
            counters: InputCounters::default(),
            per_sensor: [SensorCounters::default(); MAX_SENSORS],
            senders: [SenderWatch::default(); MAX_SENSORS],
            fast: [FastPacket::default(); MAX_SENSORS],
        }
    }

    /// A configured sensor is in conflict at `now_ns`: a second sender at its address.
    pub fn in_conflict(&self, now_ns: i64) -> bool {
        self.senders[..self.profiles.len()]
            .iter()
            .any(|w| w.in_conflict(now_ns))
    }

    pub fn profiles(&self) -> &[SensorProfile] {
        &self.profiles
    }

    /// The kernel filters that let exactly the configured (PGN, source address) pairs
    /// through: `(id, mask)` on the 29-bit id, EFF only. PDU1 PGNs match any
    /// destination.
    pub fn can_filters(&self) -> heapless::Vec<(u32, u32), MAX_SENSORS> {
        let mut out: heapless::Vec<(u32, u32), MAX_SENSORS> = heapless::Vec::new();
        for p in &self.profiles {
            let pgn = p.layout.pgn();
            let pf = (pgn >> 8) & 0xFF;
            // PGN bits 8..25 of the id; for PDU1 the PS (destination) byte is free.
            let (id, mask) = if pf < 240 {
                ((pgn << 8) | u32::from(p.source_address), 0x03FF_00FF)
            } else {
                ((pgn << 8) | u32::from(p.source_address), 0x03FF_FFFF)
            };
            if !out.contains(&(id, mask)) {
                let _ = out.push((id, mask));
            }
        }
        out
    }

    /// Handles one frame. Returns up to two measurements (a VDS or COG/SOG frame can
    /// feed both a heading and a speed sensor).
    pub fn handle_frame(&mut self, f: &Frame) -> heapless::Vec<Measurement, 2> {
        let mut out = heapless::Vec::new();
        let c = &mut self.counters;
        c.frames += 1;
        match f.kind {
            FrameKind::Error => {
                c.error_frames += 1;
                return out;
            }
            FrameKind::Remote => {
                c.remote += 1;
                return out;
            }
            FrameKind::Data => {}
        }
        if !f.extended {
            c.unrelated += 1;
            return out;
        }
        let id = J1939Id::from_raw(f.id);
        let mut pgn_configured = false;
        let mut conflicted = false;
        let mut gathering = false;
        for (i, p) in self.profiles.iter().enumerate() {
            if p.layout.pgn() != id.pgn {
                continue;
            }
            pgn_configured = true;
            if p.source_address != id.source_address {
                continue;
            }
            let payload = if matches!(p.layout, Layout::Builtin(k) if k.is_fast_packet()) {
                let fp = &mut self.fast[i];
                let before = fp.dropped;
                let whole = fp.push(f.payload());
                c.fast_packet_dropped += fp.dropped - before;
                if !whole {
                    gathering = true;
                    continue;
                }
                fp.message()
            } else {
                f.payload()
            };
            let (reading, q) = p.read(payload);
            let s = &mut self.per_sensor[i];
            s.frames += 1;
            s.last_t_ns = f.t_ns;
            s.not_available += u64::from(q.not_available);
            s.missing += u64::from(q.missing);
            s.fom_rejected += u64::from(q.fom_rejected);
            if q.not_available + q.missing + q.fom_rejected > 0 {
                c.degraded_fields += 1;
            }
            if let Some(reading) = reading {
                if self.senders[i].handle(f.t_ns, &reading) {
                    let _ = out.push(Measurement {
                        t_ns: f.t_ns,
                        sensor: i as u8,
                        reading,
                    });
                } else {
                    conflicted = true;
                }
            }
        }
        if !out.is_empty() {
            c.used += 1;
        } else if conflicted {
            c.conflict += 1;
        } else if gathering {
            c.fast_packet_parts += 1;
        } else if pgn_configured {
            // Either the wrong source, or (rarely) a configured sensor whose frame held
            // nothing usable: tell them apart by the source.
            if !self
                .profiles
                .iter()
                .any(|p| p.layout.pgn() == id.pgn && p.source_address == id.source_address)
            {
                c.wrong_source += 1;
            }
        } else if MessageKind::of_pgn(id.pgn).is_some() {
            c.unused_known += 1;
        } else {
            c.unrelated += 1;
        }
        out
    }
}
