//! The key space, `rollwatch/<fleet>/<tractor>/…` (docs/fleet.md). Names are checked
//! by the configuration (one key level: no wildcard can be written as a name).

/// The first level of every key.
pub const ROOT: &str = "rollwatch";

/// A tractor's keys.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TractorKeys {
    base: String,
}

impl TractorKeys {
    pub fn new(fleet: &str, tractor: &str) -> TractorKeys {
        TractorKeys {
            base: format!("{ROOT}/{fleet}/{tractor}"),
        }
    }

    /// Lossy, at `status_hz` and on every change of level.
    pub fn status(&self) -> String {
        format!("{}/status", self.base)
    }
    /// Reliable, in order: level changes, alarm changes, closed events.
    pub fn journal(&self) -> String {
        format!("{}/journal", self.base)
    }
    /// The liveliness token.
    pub fn alive(&self) -> String {
        format!("{}/alive", self.base)
    }
    /// Queryable: the drawn envelope (the daemon's CBOR blob).
    pub fn envelope(&self) -> String {
        format!("{}/envelope", self.base)
    }
    /// Queryable: the black box's events, listed; `events/<id>`: one file's bytes.
    pub fn events(&self) -> String {
        format!("{}/events", self.base)
    }
    pub fn event(&self, id: u64) -> String {
        format!("{}/events/{id}", self.base)
    }
    /// Everything of this tractor (for the access rules).
    pub fn all(&self) -> String {
        format!("{}/**", self.base)
    }
}

/// The office's subscriptions: every tractor of `fleet`.
pub fn every(fleet: &str, leaf: &str) -> String {
    format!("{ROOT}/{fleet}/*/{leaf}")
}

/// The tractor a key of `fleet` belongs to (`rollwatch/<fleet>/<tractor>/…`).
pub fn tractor_of<'k>(fleet: &str, key: &'k str) -> Option<&'k str> {
    let rest = key.strip_prefix(ROOT)?.strip_prefix('/')?;
    let rest = rest.strip_prefix(fleet)?.strip_prefix('/')?;
    let (tractor, _) = rest.split_once('/')?;
    (!tractor.is_empty()).then_some(tractor)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_and_their_tractor() {
        let k = TractorKeys::new("north", "t-7");
        assert_eq!(k.status(), "rollwatch/north/t-7/status");
        assert_eq!(k.event(12), "rollwatch/north/t-7/events/12");
        assert_eq!(tractor_of("north", &k.journal()), Some("t-7"));
        assert_eq!(tractor_of("north", "rollwatch/south/t-7/status"), None);
        assert_eq!(tractor_of("north", "rollwatch/north/status"), None);
        assert_eq!(every("north", "alive"), "rollwatch/north/*/alive");
    }
}
