//! The control service (`rollwatch/control`, iceoryx2 request/response): read-only
//! queries — the implements and which is active, the daemon's counters. Fixed-size
//! `#[repr(C)]` messages, like the status. Switching the implement is not here: it goes
//! through the control socket (`control_socket`), where the kernel vouches for who asks.

use iceoryx2::prelude::ZeroCopySend;

pub const COMMAND_LIST: u32 = 1;
pub const COMMAND_COUNTERS: u32 = 3;

pub const RESULT_OK: u32 = 0;
pub const RESULT_BAD_REQUEST: u32 = 2;

/// The configuration's limit (`rollwatch_core::vehicle::MAX_IMPLEMENTS`): every implement
/// fits the list.
pub const MAX_IMPLEMENTS: usize = rollwatch_core::vehicle::MAX_IMPLEMENTS;
pub const NAME_LEN: usize = 48;

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("rollwatch.ControlRequest.v3")]
pub struct ControlRequest {
    pub command: u32,
    pub _pad: u32,
    /// NUL-padded UTF-8 (unused by the current commands).
    pub name: [u8; NAME_LEN],
}

impl ControlRequest {
    pub fn new(command: u32, name: &str) -> ControlRequest {
        let mut n = [0u8; NAME_LEN];
        let b = name.as_bytes();
        let len = b.len().min(NAME_LEN);
        n[..len].copy_from_slice(&b[..len]);
        ControlRequest {
            command,
            _pad: 0,
            name: n,
        }
    }

    pub fn name(&self) -> &str {
        text(&self.name)
    }
}

/// Counters of the daemon, for `rollwatch status`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct DaemonCounters {
    pub frames: u64,
    pub used: u64,
    pub wrong_source: u64,
    pub unused_known: u64,
    pub unrelated: u64,
    pub remote: u64,
    pub error_frames: u64,
    pub degraded_fields: u64,
    pub bad_log_lines: u64,
    /// CAN frames sent on this host, not on the wire, dropped (`[daemon]
    /// accept_local_frames`).
    pub local_frames: u64,
    /// Frames of a sensor in conflict (a second sender at its address), not used; and
    /// the conflicts begun.
    pub conflict_frames: u64,
    pub sensor_conflicts: u64,
    /// Frames of a fast-packet message (129029) before its last, and the messages
    /// dropped unfinished (v4).
    pub fast_packet_parts: u64,
    pub fast_packet_dropped: u64,
    /// Overturn alarms raised (countdowns that ran out), cancelled by the operator, and
    /// cancels refused (not authorised, nothing to cancel) (v4).
    pub alarms_raised: u64,
    pub alarm_cancels: u64,
    pub alarm_cancels_refused: u64,
    /// The event recorder (v4): on (1) or off (0), events written, write errors (a full
    /// disk, a read-only directory), events lost, deleted to make room, records dropped
    /// (its queue full), its ring's size, events whose ring held less than `pre_s`, and
    /// whether locked events alone exceed the budget (1).
    pub recorder_on: u64,
    pub events_written: u64,
    pub event_write_errors: u64,
    pub events_lost: u64,
    pub events_deleted: u64,
    pub event_records_dropped: u64,
    pub event_ring_bytes: u64,
    pub events_pre_window_short: u64,
    pub events_over_budget: u64,
    pub bus_downs: u64,
    pub published: u64,
    /// Implement switches made, denied (not authorised) and refused (no-op, too soon,
    /// moving, not stored) on the control socket; connections it closed unanswered.
    pub switches: u64,
    pub switches_denied: u64,
    pub switches_refused: u64,
    pub control_dropped: u64,
    /// The last switch: who (uid, pid) and when (s since the Unix epoch; 0: none yet).
    pub last_switch_uid: u32,
    pub last_switch_pid: i32,
    pub last_switch_unix_s: i64,
    /// Frames received but lost to the `--record` file (it could not be written).
    pub record_lost_frames: u64,
    /// Frame receive → status published, ns (live CAN only).
    pub latency_p50_ns: u64,
    pub latency_p99_ns: u64,
    pub latency_p999_ns: u64,
    pub latency_max_ns: u64,
    pub latency_samples: u64,
    /// Frames per configured sensor (PGN, SA), in configuration order.
    pub sensor_frames: [u64; 16],
    pub sensor_pgn: [u32; 16],
    pub sensor_sa: [u8; 16],
    pub sensor_count: u32,
    pub _pad: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("rollwatch.ControlResponse.v4")]
pub struct ControlResponse {
    pub result: u32,
    /// 0 = bare tractor, then [[implement]] order.
    pub active: u32,
    /// Configurations, including the bare tractor.
    pub implement_count: u32,
    pub _pad: u32,
    pub implements: [[u8; NAME_LEN]; MAX_IMPLEMENTS + 1],
    pub counters: DaemonCounters,
}

impl ControlResponse {
    pub fn implement_names(&self) -> Vec<&str> {
        self.implements[..(self.implement_count as usize).min(MAX_IMPLEMENTS + 1)]
            .iter()
            .map(|n| text(n))
            .collect()
    }
}

fn text(b: &[u8]) -> &str {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    std::str::from_utf8(&b[..end]).unwrap_or("")
}

pub fn name_field(s: &str) -> [u8; NAME_LEN] {
    ControlRequest::new(0, s).name
}

/// Frame-to-publish latency histogram: 1 µs buckets up to 8 ms, then an overflow bucket.
/// Fixed size, allocated once.
pub struct LatencyHistogram {
    buckets: Box<[u64; 8192]>,
    overflow: u64,
    max_ns: u64,
    count: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram {
            buckets: Box::new([0; 8192]),
            overflow: 0,
            max_ns: 0,
            count: 0,
        }
    }
}

impl LatencyHistogram {
    pub fn record(&mut self, ns: i64) {
        let ns = ns.max(0) as u64;
        let us = (ns / 1000) as usize;
        match self.buckets.get_mut(us) {
            Some(b) => *b += 1,
            None => self.overflow += 1,
        }
        self.max_ns = self.max_ns.max(ns);
        self.count += 1;
    }

    /// The q-quantile (0..1), ns (bucket upper edge; the max if beyond the buckets).
    pub fn quantile(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let target = ((self.count as f64) * q).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (i, &b) in self.buckets.iter().enumerate() {
            seen += b;
            if seen >= target {
                return (i as u64 + 1) * 1000;
            }
        }
        self.max_ns
    }

    pub fn fill(&self, c: &mut DaemonCounters) {
        c.latency_p50_ns = self.quantile(0.5);
        c.latency_p99_ns = self.quantile(0.99);
        c.latency_p999_ns = self.quantile(0.999);
        c.latency_max_ns = self.max_ns;
        c.latency_samples = self.count;
    }
}
