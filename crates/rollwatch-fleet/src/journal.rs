//! The bridge's journal: level changes, alarm changes and closed events, numbered, held
//! in a bounded ring until they are old. Sent live as they happen; an office that missed
//! some (the link was down, it was not running) asks for them with `journal?since=N`
//! and gets them oldest first; the sequence lets it drop what it already has.

use std::collections::VecDeque;

use crate::wire::{Happening, JournalEntry, JournalReply, WIRE_VERSION};

/// Entries held: a year of a tractor's level changes at a few dozen a day, 150 bytes
/// each (0.6 MB at most).
pub const JOURNAL_CAPACITY: usize = 4096;
/// Entries in one reply (the asker asks again from the last one).
pub const REPLY_MAX: usize = 256;

/// The ring.
#[derive(Debug)]
pub struct Journal {
    boot: u64,
    next_seq: u64,
    held: VecDeque<JournalEntry>,
    capacity: usize,
    /// Entries pushed out of the ring by newer ones (counted, shown in the status).
    pub overwritten: u64,
}

impl Journal {
    pub fn new(boot: u64, capacity: usize) -> Journal {
        Journal {
            boot,
            next_seq: 1,
            held: VecDeque::with_capacity(capacity.min(JOURNAL_CAPACITY)),
            capacity: capacity.max(1),
            overwritten: 0,
        }
    }

    /// A journal read back (oldest first, one run, numbered without a gap): the run
    /// goes on from its newest entry.
    pub fn resumed(boot: u64, capacity: usize, entries: Vec<JournalEntry>) -> Journal {
        let mut j = Journal::new(boot, capacity);
        j.next_seq = entries.last().map_or(1, |e| e.seq + 1);
        let skip = entries.len().saturating_sub(j.capacity);
        j.held.extend(entries.into_iter().skip(skip));
        j
    }

    /// The entries held, oldest first.
    pub fn held(&self) -> &VecDeque<JournalEntry> {
        &self.held
    }

    pub fn boot(&self) -> u64 {
        self.boot
    }

    /// The newest sequence (0: none yet).
    pub fn newest_seq(&self) -> u64 {
        self.next_seq - 1
    }

    /// Appends; returns the entry as numbered.
    pub fn push(&mut self, t_unix_ms: i64, what: Happening) -> JournalEntry {
        let e = JournalEntry {
            v: WIRE_VERSION,
            boot: self.boot,
            seq: self.next_seq,
            t_unix_ms,
            what,
        };
        self.next_seq += 1;
        if self.held.len() == self.capacity {
            self.held.pop_front();
            self.overwritten += 1;
        }
        self.held.push_back(e.clone());
        e
    }

    /// The entries from `since` on (at most [`REPLY_MAX`]).
    pub fn since(&self, since: u64) -> JournalReply {
        let first_held = self.held.front().map_or(self.next_seq, |e| e.seq);
        let skip = since.saturating_sub(first_held) as usize;
        JournalReply {
            v: WIRE_VERSION,
            boot: self.boot,
            first_held,
            newest_seq: self.newest_seq(),
            entries: self
                .held
                .iter()
                .skip(skip)
                .take(REPLY_MAX)
                .cloned()
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mark(j: &mut Journal, i: u64) {
        j.push(
            i as i64,
            Happening::Event {
                id: i,
                trigger: "mark".into(),
                bytes: 0,
            },
        );
    }

    #[test]
    fn since_gives_the_rest_oldest_first_and_says_what_the_ring_lost() {
        let mut j = Journal::new(9, 4);
        assert_eq!(j.since(1).entries.len(), 0);
        assert_eq!(j.since(1).first_held, 1);
        for i in 1..=6 {
            mark(&mut j, i);
        }
        assert_eq!(j.newest_seq(), 6);
        assert_eq!(j.overwritten, 2);
        let r = j.since(1);
        assert_eq!(r.first_held, 3);
        let seqs: Vec<u64> = r.entries.iter().map(|e| e.seq).collect();
        assert_eq!(seqs, [3, 4, 5, 6]);
        let seqs: Vec<u64> = j.since(5).entries.iter().map(|e| e.seq).collect();
        assert_eq!(seqs, [5, 6]);
        assert!(j.since(7).entries.is_empty());
        assert!(j.since(u64::MAX).entries.is_empty());
        assert!(j.since(0).entries.iter().all(|e| e.boot == 9));
    }

    #[test]
    fn a_reply_is_bounded() {
        let mut j = Journal::new(1, 1000);
        for i in 1..=1000 {
            mark(&mut j, i);
        }
        let r = j.since(1);
        assert_eq!(r.entries.len(), REPLY_MAX);
        assert_eq!(r.entries.last().unwrap().seq, REPLY_MAX as u64);
    }
}
