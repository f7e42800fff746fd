//! NMEA 2000 fast packets: a message of up to 223 bytes in a run of frames. The first
//! frame's byte 0 is a 3-bit sequence and a 5-bit frame counter (0), byte 1 the length,
//! then 6 bytes; each following frame the same byte 0 (counter + 1) and 7 bytes. A frame
//! out of order, of another sequence, or a new first frame before the end drops what
//! was gathered (counted): a message is used whole or not at all. Fixed buffer, no
//! allocation.

/// The longest fast-packet message.
pub const MAX_LEN: usize = 223;

/// One sender's message being gathered.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct FastPacket {
    #[serde(with = "serde_bytes")]
    buf: [u8; MAX_LEN],
    len: usize,
    filled: usize,
    seq: u8,
    next_counter: u8,
    active: bool,
    /// Messages dropped unfinished (a frame missing, out of order, another sequence).
    pub dropped: u64,
}

impl Default for FastPacket {
    fn default() -> Self {
        FastPacket {
            buf: [0; MAX_LEN],
            len: 0,
            filled: 0,
            seq: 0,
            next_counter: 0,
            active: false,
            dropped: 0,
        }
    }
}

impl FastPacket {
    /// One frame's payload; true when it completed a message ([`FastPacket::message`]).
    pub fn push(&mut self, d: &[u8]) -> bool {
        let Some((&b0, rest)) = d.split_first() else {
            return false;
        };
        let (seq, counter) = (b0 >> 5, b0 & 0x1F);
        if counter == 0 {
            if self.active {
                self.dropped += 1;
            }
            let Some((&len, data)) = rest.split_first() else {
                return false;
            };
            let len = usize::from(len).min(MAX_LEN);
            self.len = len;
            self.seq = seq;
            self.next_counter = 1;
            self.filled = 0;
            self.active = true;
            self.take(data);
        } else if self.active && seq == self.seq && counter == self.next_counter {
            self.next_counter += 1;
            self.take(rest);
        } else {
            if self.active {
                self.dropped += 1;
            }
            self.active = false;
            return false;
        }
        if self.filled >= self.len {
            self.active = false;
            return true;
        }
        false
    }

    /// Its lengths and counter are ones `push` can leave (a restored snapshot is checked:
    /// a hostile one must not index past the buffer).
    pub fn is_consistent(&self) -> bool {
        self.len <= MAX_LEN && self.filled <= self.len && self.next_counter < 32
    }

    /// The last message completed.
    pub fn message(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    fn take(&mut self, data: &[u8]) {
        let n = data.len().min(self.len - self.filled);
        self.buf[self.filled..self.filled + n].copy_from_slice(&data[..n]);
        self.filled += n;
    }
}

/// The frames of `msg` as a fast packet of sequence `seq` (for the simulator and tests).
pub fn split(msg: &[u8], seq: u8, mut frame: impl FnMut([u8; 8])) {
    let len = msg.len().min(MAX_LEN);
    let mut f = [0xFF; 8];
    f[0] = (seq & 7) << 5;
    f[1] = len as u8;
    let first = len.min(6);
    f[2..2 + first].copy_from_slice(&msg[..first]);
    frame(f);
    let mut at = first;
    let mut counter = 1u8;
    while at < len {
        let mut f = [0xFF; 8];
        f[0] = ((seq & 7) << 5) | (counter & 0x1F);
        let n = (len - at).min(7);
        f[1..1 + n].copy_from_slice(&msg[at..at + n]);
        frame(f);
        at += n;
        counter += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_split_is_gathered_whole_and_a_missing_frame_drops_it() {
        let msg: heapless::Vec<u8, 64> = (0..43u8).collect();
        let mut frames: heapless::Vec<[u8; 8], 16> = heapless::Vec::new();
        split(&msg, 3, |f| {
            let _ = frames.push(f);
        });
        assert_eq!(frames.len(), 7);
        let mut fp = FastPacket::default();
        let mut got = None;
        for f in &frames {
            if fp.push(f) {
                got = Some(heapless::Vec::<u8, 64>::from_slice(fp.message()).unwrap());
            }
        }
        assert_eq!(got.as_deref(), Some(&msg[..]));
        // Frame 3 lost: nothing, counted.
        let mut fp = FastPacket::default();
        for (i, f) in frames.iter().enumerate() {
            if i != 3 {
                assert!(!fp.push(f));
            }
        }
        assert_eq!(fp.dropped, 1);
        // A frame of another sequence in the middle: dropped, and the next message is
        // gathered whole again.
        let mut fp = FastPacket::default();
        fp.push(&frames[0]);
        let mut other = frames[1];
        other[0] = (5 << 5) | 1;
        assert!(!fp.push(&other));
        let mut got = None;
        for f in &frames {
            if fp.push(f) {
                got = Some(fp.message().len());
            }
        }
        assert_eq!(got, Some(43));
        assert!(!fp.push(&[]));
    }
}
