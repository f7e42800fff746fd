//! The recorder's memory of the last minute: framed records in one byte ring whose size
//! is fixed when it is made (the oldest records give way to new ones; nothing grows).

use alloc::vec;
use alloc::vec::Vec;

use super::record::{FRAMING, MAX_PAYLOAD, Record};

/// A byte ring of framed records.
pub struct Ring {
    buf: Vec<u8>,
    /// Where the oldest record starts.
    head: usize,
    /// Bytes held.
    used: usize,
    /// Records held.
    records: usize,
    /// Records that gave way to newer ones.
    pub evicted: u64,
    scratch: Vec<u8>,
}

impl Ring {
    /// A ring of `bytes` (allocated here, once, and every page of it written: no page
    /// fault later).
    pub fn new(bytes: usize) -> Ring {
        let mut buf = vec![0u8; bytes.max(FRAMING + MAX_PAYLOAD)];
        for b in buf.iter_mut().step_by(4096) {
            // SAFETY: a valid, aligned pointer to an element of the vector; the volatile
            // write only keeps the touch from being optimised away.
            unsafe { core::ptr::write_volatile(b, 0) };
        }
        Ring {
            buf,
            head: 0,
            used: 0,
            records: 0,
            evicted: 0,
            scratch: vec![0; FRAMING + MAX_PAYLOAD],
        }
    }

    pub fn capacity(&self) -> usize {
        self.buf.len()
    }

    pub fn len(&self) -> usize {
        self.records
    }

    pub fn is_empty(&self) -> bool {
        self.records == 0
    }

    /// Adds a record, evicting the oldest as needed. No allocation.
    pub fn push(&mut self, r: &Record) {
        let n = r.encode(&mut self.scratch);
        while self.buf.len() - self.used < n {
            self.pop_oldest();
        }
        let cap = self.buf.len();
        let at = (self.head + self.used) % cap;
        let first = n.min(cap - at);
        self.buf[at..at + first].copy_from_slice(&self.scratch[..first]);
        self.buf[..n - first].copy_from_slice(&self.scratch[first..n]);
        self.used += n;
        self.records += 1;
    }

    fn framed_len_at(&self, at: usize) -> usize {
        let cap = self.buf.len();
        let mut len = [0u8; 4];
        for (i, b) in len.iter_mut().enumerate() {
            *b = self.buf[(at + i) % cap];
        }
        FRAMING + u32::from_le_bytes(len) as usize
    }

    fn pop_oldest(&mut self) {
        if self.records == 0 {
            return;
        }
        let n = self.framed_len_at(self.head);
        self.head = (self.head + n) % self.buf.len();
        self.used -= n;
        self.records -= 1;
        self.evicted += 1;
    }

    /// Every record held, oldest first, as framed bytes (each handed to `f` in turn, in
    /// a buffer of its own: allocated here, so called when an event opens, not per frame).
    pub fn for_each_framed(&self, mut f: impl FnMut(&[u8])) {
        let cap = self.buf.len();
        let mut at = self.head;
        let mut left = self.used;
        let mut one = vec![0u8; FRAMING + MAX_PAYLOAD];
        while left > 0 {
            let n = self.framed_len_at(at);
            for (i, b) in one[..n].iter_mut().enumerate() {
                *b = self.buf[(at + i) % cap];
            }
            f(&one[..n]);
            at = (at + n) % cap;
            left -= n;
        }
    }

    /// The time of the oldest record held (read in place: no copy, no allocation).
    pub fn oldest_t_ns(&self) -> Option<i64> {
        if self.records == 0 {
            return None;
        }
        let cap = self.buf.len();
        let mut t = [0u8; 8];
        for (i, b) in t.iter_mut().enumerate() {
            *b = self.buf[(self.head + FRAMING + 1 + i) % cap];
        }
        Some(i64::from_le_bytes(t))
    }

    pub fn clear(&mut self) {
        self.head = 0;
        self.used = 0;
        self.records = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::super::record::next_record;
    use super::*;
    use crate::can::frame::Frame;

    #[test]
    fn the_ring_keeps_the_newest_records_whole_across_its_end() {
        // The smallest ring: room for the largest record (a state), 49 kB.
        let mut r = Ring::new(1000);
        let cap = r.capacity();
        assert_eq!(cap, FRAMING + MAX_PAYLOAD);
        let n = 5000i64;
        for k in 0..n {
            let f = Frame::data(0x18FF_0000 | k as u32, true, &[k as u8; 8], k).unwrap();
            r.push(&Record::Frame(f));
        }
        // 31 bytes a frame: the newest cap / 31 fit.
        assert_eq!(r.len(), cap / 31);
        assert_eq!(r.evicted, n as u64 - r.len() as u64);
        let mut ts = alloc::vec::Vec::new();
        r.for_each_framed(|b| {
            let (rec, n) = next_record(b).expect("whole");
            assert_eq!(n, b.len());
            ts.push(rec.t_ns());
        });
        let want: alloc::vec::Vec<i64> = (n - r.len() as i64..n).collect();
        assert_eq!(ts, want);
        assert_eq!(r.oldest_t_ns(), Some(want[0]));
        r.clear();
        assert!(r.is_empty());
    }
}
