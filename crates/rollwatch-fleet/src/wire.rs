//! What goes over the fleet link, as CBOR maps with named fields (a Python or Node client
//! reads them with any CBOR library; docs/fleet.md lists every field). Versioned: a
//! reader refuses a `v` it does not know rather than guess.

use serde::{Deserialize, Serialize};

/// The layout of every message below.
pub const WIRE_VERSION: u32 = 1;

/// A tractor's status, at `status_hz` and at once on every change of level (lossy: the
/// next one replaces it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TractorStatus {
    pub v: u32,
    /// The bridge's run: a new one restarts the journal's sequence.
    pub boot: u64,
    /// The journal's newest sequence: an office behind it asks for the rest.
    pub journal_seq: u64,
    /// Wall clock of the bridge when sent, ms since 1970.
    pub t_unix_ms: i64,
    /// OK, CAUTION, WARNING, DANGER, FAULT (FAULT also when the daemon's status is not
    /// believed or missing: `distrust` says why).
    pub level: String,
    pub distrust: Option<String>,
    pub margin_deg: Option<f64>,
    pub beta_deg: Option<f64>,
    pub sigma_deg: Option<f64>,
    pub slope_pct: Option<f64>,
    pub speed_mps: Option<f64>,
    pub implement: Option<String>,
    pub hitch_pct: Option<f64>,
    pub fill_pct: Option<f64>,
    pub latitude_deg: Option<f64>,
    pub longitude_deg: Option<f64>,
    /// The status's flags in words ("OVERTURNED", "ESTIMATOR SETTLING", …).
    pub flags: Vec<String>,
    /// idle, counting, raised, cancelled.
    pub alarm: String,
}

/// One entry of a tractor's journal: reliable, in order, numbered from 1 in each boot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JournalEntry {
    pub v: u32,
    pub boot: u64,
    pub seq: u64,
    pub t_unix_ms: i64,
    pub what: Happening,
}

/// What a journal entry tells.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Happening {
    /// The level changed (FAULT included).
    Level {
        from: String,
        to: String,
        margin_deg: Option<f64>,
        beta_deg: Option<f64>,
        latitude_deg: Option<f64>,
        longitude_deg: Option<f64>,
        distrust: Option<String>,
    },
    /// The overturn alarm changed state (counting at an overturn, raised, cancelled,
    /// idle again).
    Alarm {
        state: String,
        latitude_deg: Option<f64>,
        longitude_deg: Option<f64>,
    },
    /// The black box closed an event file (`events/<id>` serves its bytes).
    Event {
        id: u64,
        /// danger, fault_while_moving, overturn, mark.
        trigger: String,
        bytes: u64,
    },
}

/// The reply to `journal?since=N`: the entries held from N on, oldest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JournalReply {
    pub v: u32,
    pub boot: u64,
    /// The oldest sequence the bridge still holds: entries before it (and after what
    /// the asker had) were lost to the bridge's bound, and the asker says so.
    pub first_held: u64,
    /// The newest sequence: beyond the entries, the asker asks again.
    pub newest_seq: u64,
    pub entries: Vec<JournalEntry>,
}

/// One event of the black box, as `events` lists them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventListing {
    pub id: u64,
    pub trigger: String,
    pub bytes: u64,
    /// DANGER and overturn events are locked until exported.
    pub locked: bool,
}

/// CBOR bytes of `v`.
pub fn encode<T: Serialize>(v: &T) -> Vec<u8> {
    let mut out = Vec::with_capacity(256);
    // Writing to a Vec cannot fail.
    ciborium::into_writer(v, &mut out).expect("CBOR into a Vec");
    out
}

/// Why bytes from the link were not taken.
#[derive(Debug, Clone, PartialEq)]
pub enum WireError {
    Cbor(String),
    Version(u32),
}

impl std::fmt::Display for WireError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WireError::Cbor(e) => write!(f, "not a rollwatch fleet message: {e}"),
            WireError::Version(v) => {
                write!(f, "fleet message version {v}, this reads {WIRE_VERSION}")
            }
        }
    }
}

/// A message read back, its version checked.
pub fn decode<T: for<'de> Deserialize<'de> + Versioned>(bytes: &[u8]) -> Result<T, WireError> {
    let v: T = ciborium::from_reader(bytes).map_err(|e| WireError::Cbor(e.to_string()))?;
    if v.version() != WIRE_VERSION {
        return Err(WireError::Version(v.version()));
    }
    Ok(v)
}

/// A message that carries its layout's version.
pub trait Versioned {
    fn version(&self) -> u32;
}

impl Versioned for TractorStatus {
    fn version(&self) -> u32 {
        self.v
    }
}
impl Versioned for JournalEntry {
    fn version(&self) -> u32 {
        self.v
    }
}
impl Versioned for JournalReply {
    fn version(&self) -> u32 {
        self.v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_entry_goes_and_comes_back_and_a_future_version_is_refused() {
        let e = JournalEntry {
            v: WIRE_VERSION,
            boot: 7,
            seq: 3,
            t_unix_ms: 1_800_000_000_000,
            what: Happening::Alarm {
                state: "raised".into(),
                latitude_deg: Some(45.1),
                longitude_deg: None,
            },
        };
        assert_eq!(decode::<JournalEntry>(&encode(&e)).unwrap(), e);
        let later = JournalEntry { v: 2, ..e };
        assert_eq!(
            decode::<JournalEntry>(&encode(&later)),
            Err(WireError::Version(2))
        );
        assert!(matches!(
            decode::<JournalEntry>(b"\xff\x00garbage"),
            Err(WireError::Cbor(_))
        ));
    }
}
