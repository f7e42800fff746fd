//! The `candump -l` log format: `(1547753511.478075) can0 18EEFF47#4D74300400340220`.
//! Also, for the tools that only look (`rollwatch decode`), what `candump can0` prints on
//! a terminal — `can0  18EEFF47   [8]  4D 74 30 04 00 34 02 20`, optionally after a
//! `(seconds.fraction)` of `candump -t a` — which has no timestamp of its own
//! ([`parse_display_line`]).
//!
//! Read: data, remote (`123#R`, `123#R5`) and error frames (id with CAN_ERR_FLAG,
//! `20000080#…`), comment lines starting with `#`, blank lines. A line that does not
//! parse is returned as an error with its line number and the reader goes on: a log is
//! never thrown away for one bad line. CAN FD (`##`) and the `_dlc` suffix are refused
//! by name. Write: exactly what `candump -l` prints, so `canplayer` replays it as-is.
//! Parsing allocates nothing per line.

use std::io::{self, BufRead, Write};

use rollwatch_core::can::frame::{ERR_FLAG, ERR_MASK, Frame, FrameKind};

/// Linux interface names are at most 15 bytes (IFNAMSIZ − 1).
pub type IfaceName = heapless::String<15>;

/// A frame as logged: on which interface.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogFrame {
    pub iface: IfaceName,
    pub frame: Frame,
}

/// One line of a log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Record<'a> {
    Frame(LogFrame),
    /// A `#` line, kept verbatim (with the `#`).
    Comment(&'a str),
    Blank,
}

/// Why a line did not parse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LineError {
    /// 1-based.
    pub line: usize,
    pub reason: &'static str,
}

impl std::fmt::Display for LineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}: {}", self.line, self.reason)
    }
}

impl std::error::Error for LineError {}

/// Bad lines in a row after which the input is taken for something else than a candump
/// log (a binary file, the wrong file): the tools stop with [`NotALog`] instead of
/// reporting 0 frames and thousands of bad lines.
pub const NOT_A_LOG_RUN: u64 = 100;

/// Tracks the current run of bad lines; a good line ends it.
#[derive(Debug, Default, Clone, Copy)]
pub struct BadRun {
    first: Option<LineError>,
    len: u64,
}

impl BadRun {
    /// A line parsed: the run is over.
    #[inline]
    pub fn good(&mut self) {
        self.first = None;
        self.len = 0;
    }

    /// A bad line: `Err` once [`NOT_A_LOG_RUN`] of them came in a row.
    pub fn bad(&mut self, e: LineError) -> Result<(), NotALog> {
        let first = *self.first.get_or_insert(e);
        self.len += 1;
        if self.len >= NOT_A_LOG_RUN {
            return Err(NotALog {
                first,
                last_line: e.line,
            });
        }
        Ok(())
    }
}

/// The input is not a candump log: a run of bad lines from `first` to `last_line`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NotALog {
    pub first: LineError,
    pub last_line: usize,
}

impl std::fmt::Display for NotALog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "not a candump log: lines {} to {} are all bad (line {}: {}); rollwatch reads \
             candump -l and -L logs and what candump prints on a terminal",
            self.first.line, self.last_line, self.first.line, self.first.reason
        )
    }
}

impl std::error::Error for NotALog {}

#[inline]
fn hex(b: u8) -> Option<u8> {
    Some(HEX[usize::from(b)]).filter(|&d| d < 16)
}

/// Parses one line (without its newline).
pub fn parse_line(line: &str) -> Result<Record<'_>, &'static str> {
    let line = line.strip_suffix('\r').unwrap_or(line);
    let trimmed = line.trim_start();
    if trimmed.is_empty() {
        return Ok(Record::Blank);
    }
    if trimmed.starts_with('#') {
        return Ok(Record::Comment(line));
    }
    let b = trimmed.as_bytes();
    if b[0] != b'(' {
        return Err("expected '(' and a timestamp");
    }
    // (seconds.fraction)
    let mut i = 1;
    let mut secs: i64 = 0;
    let start = i;
    while i < b.len() && b[i].is_ascii_digit() {
        secs = secs
            .checked_mul(10)
            .and_then(|s| s.checked_add(i64::from(b[i] - b'0')))
            .ok_or("timestamp too large")?;
        i += 1;
    }
    if i == start || i >= b.len() || b[i] != b'.' {
        return Err("timestamp must be seconds.fraction");
    }
    i += 1;
    let mut frac_ns: i64 = 0;
    let mut digits = 0;
    while i < b.len() && b[i].is_ascii_digit() {
        if digits < 9 {
            frac_ns = frac_ns * 10 + i64::from(b[i] - b'0');
        }
        digits += 1;
        i += 1;
    }
    if digits == 0 || digits > 9 {
        return Err("timestamp fraction must have 1 to 9 digits");
    }
    for _ in digits..9 {
        frac_ns *= 10;
    }
    if i >= b.len() || b[i] != b')' {
        return Err("expected ')' after the timestamp");
    }
    i += 1;
    let t_ns = secs
        .checked_mul(1_000_000_000)
        .and_then(|s| s.checked_add(frac_ns))
        .ok_or("timestamp too large")?;
    if i >= b.len() || b[i] != b' ' {
        return Err("expected a space before the interface name");
    }
    while i < b.len() && b[i] == b' ' {
        i += 1;
    }
    let iface_start = i;
    while i < b.len() && b[i] != b' ' {
        i += 1;
    }
    let iface_str = &trimmed[iface_start..i];
    if iface_str.is_empty() {
        return Err("missing interface name");
    }
    let mut iface = IfaceName::new();
    iface
        .push_str(iface_str)
        .map_err(|_| "interface name longer than 15 bytes")?;
    while i < b.len() && b[i] == b' ' {
        i += 1;
    }
    let frame = parse_frame(&b[i..], t_ns)?;
    Ok(Record::Frame(LogFrame { iface, frame }))
}

/// Parses a line of candump's display format: `[(SECONDS.FRACTION)] IFACE ID [LEN] BYTES…`
/// (or `remote request` for a remote frame; an ASCII column `'…'` after the bytes is
/// ignored). `Ok((record, timed))`: `timed` is false without a timestamp (the default
/// display), and the frame's time is then 0.
pub fn parse_display_line(line: &str) -> Result<(Record<'_>, bool), &'static str> {
    let line = line.strip_suffix('\r').unwrap_or(line);
    let mut words = line.split_ascii_whitespace().peekable();
    let mut t_ns = 0i64;
    let mut timed = false;
    match words.peek() {
        None => return Ok((Record::Blank, false)),
        Some(w) if w.starts_with('#') => return Ok((Record::Comment(line), false)),
        Some(w) if w.starts_with('(') => {
            let w = words.next().unwrap_or_default();
            // Only `candump -t a` (absolute seconds): the same as a `-l` log's stamp.
            match parse_line(&format!("{w} x 000#")) {
                Ok(Record::Frame(f)) => t_ns = f.frame.t_ns,
                _ => return Err("a timestamp other than candump -t a's (seconds.fraction)"),
            }
            timed = true;
        }
        Some(_) => {}
    }
    let iface_str = words.next().ok_or("missing interface name")?;
    let mut iface = IfaceName::new();
    iface
        .push_str(iface_str)
        .map_err(|_| "interface name longer than 15 bytes")?;
    let id_str = words.next().ok_or("missing identifier")?;
    let len_str = words.next().ok_or("missing [LEN]")?;
    let len: usize = len_str
        .strip_prefix('[')
        .and_then(|l| l.strip_suffix(']'))
        .and_then(|l| l.parse().ok())
        .ok_or("expected [LEN] after the identifier")?;
    if len > 8 {
        return Err("CAN FD frames are not supported");
    }
    let mut text: heapless::String<40> = heapless::String::new();
    text.push_str(id_str).map_err(|_| "identifier too long")?;
    text.push('#').map_err(|_| "identifier too long")?;
    match words.peek() {
        Some(&"remote") => {
            text.push('R').map_err(|_| "identifier too long")?;
            if len > 0 {
                text.push(char::from(b"0123456789"[len]))
                    .map_err(|_| "identifier too long")?;
            }
        }
        _ => {
            for _ in 0..len {
                let b = words.next().ok_or("fewer data bytes than [LEN] says")?;
                if b.len() != 2 {
                    return Err("data bytes must be two hex digits each");
                }
                text.push_str(b).map_err(|_| "more than 8 data bytes")?;
            }
            if let Some(extra) = words.next() {
                if !extra.starts_with('\'') {
                    return Err("more data bytes than [LEN] says");
                }
            }
        }
    }
    let frame = parse_frame(text.as_bytes(), t_ns)?;
    Ok((Record::Frame(LogFrame { iface, frame }), timed))
}

/// The value of each hex digit, 0xFF for any other byte.
const HEX: [u8; 256] = {
    let mut t = [0xFF; 256];
    let mut i = 0;
    while i < 10 {
        t[b'0' as usize + i] = i as u8;
        i += 1;
    }
    let mut i = 0;
    while i < 6 {
        t[b'a' as usize + i] = 10 + i as u8;
        t[b'A' as usize + i] = 10 + i as u8;
        i += 1;
    }
    t
};

/// The common frame, `XXXXXXXX#` and up to 8 whole bytes (a 29-bit data frame), read
/// without branching per digit; `None` for anything else, left to [`parse_frame`]'s
/// general path (which also says what is wrong).
#[inline]
fn parse_extended_data_frame(b: &[u8], t_ns: i64) -> Option<Frame> {
    let (digits, rest) = b.split_first_chunk::<8>()?;
    let (&hash, data) = rest.split_first()?;
    if hash != b'#' || data.len() % 2 != 0 || data.len() > 16 {
        return None;
    }
    let mut invalid = 0u8;
    let mut id = 0u32;
    for &c in digits {
        let d = HEX[usize::from(c)];
        invalid |= d;
        id = (id << 4) | u32::from(d & 0x0F);
    }
    let mut frame = Frame {
        id,
        extended: true,
        kind: FrameKind::Data,
        len: (data.len() / 2) as u8,
        data: [0; 8],
        t_ns,
    };
    for (byte, pair) in frame.data.iter_mut().zip(data.chunks_exact(2)) {
        let (hi, lo) = (HEX[usize::from(pair[0])], HEX[usize::from(pair[1])]);
        invalid |= hi | lo;
        *byte = (hi << 4) | (lo & 0x0F);
    }
    // A digit is at most 0x0F; the error flag and ids above 29 bits take the long way.
    (invalid & 0xF0 == 0 && id <= 0x1FFF_FFFF).then_some(frame)
}

/// Parses `ID#DATA` (the cansend syntax, classic CAN only).
pub fn parse_frame(b: &[u8], t_ns: i64) -> Result<Frame, &'static str> {
    if let Some(f) = parse_extended_data_frame(b, t_ns) {
        return Ok(f);
    }
    let hash = b
        .iter()
        .position(|&c| c == b'#')
        .ok_or("expected ID#DATA")?;
    let id_digits = &b[..hash];
    let mut id: u32 = 0;
    for &c in id_digits {
        id = (id << 4) | u32::from(hex(c).ok_or("identifier is not hexadecimal")?);
    }
    let (extended, kind, id) = match id_digits.len() {
        3 if id <= 0x7FF => (false, FrameKind::Data, id),
        3 => return Err("11-bit identifier above 0x7FF"),
        8 if id & ERR_FLAG != 0 => (true, FrameKind::Error, id & ERR_MASK),
        8 if id <= 0x1FFF_FFFF => (true, FrameKind::Data, id),
        8 => return Err("29-bit identifier above 0x1FFFFFFF"),
        _ => return Err("identifier must have 3 (11-bit) or 8 (29-bit) hex digits"),
    };
    let rest = &b[hash + 1..];
    let mut frame = Frame {
        id,
        extended,
        kind,
        len: 0,
        data: [0; 8],
        t_ns,
    };
    match rest.first() {
        Some(b'#') => return Err("CAN FD frames are not supported"),
        Some(b'R') | Some(b'r') if kind == FrameKind::Data => {
            frame.kind = FrameKind::Remote;
            match &rest[1..] {
                [] => {}
                [d] => {
                    let len = hex(*d)
                        .filter(|&l| l <= 8)
                        .ok_or("remote frame length must be 0..8")?;
                    frame.len = len;
                }
                _ => return Err("unexpected text after the remote frame length"),
            }
            return Ok(frame);
        }
        _ => {}
    }
    let mut n = 0usize;
    let mut i = 0usize;
    while i < rest.len() {
        match rest[i] {
            b'.' => {
                i += 1;
                continue;
            }
            b'_' => return Err("the _dlc suffix (len8_dlc) is not supported"),
            b' ' | b'\t' => return Err("unexpected text after the data"),
            _ => {}
        }
        let hi = hex(rest[i]).ok_or("data is not hexadecimal")?;
        let lo = rest
            .get(i + 1)
            .and_then(|&c| hex(c))
            .ok_or("data must be whole bytes (pairs of hex digits)")?;
        if n == 8 {
            return Err("more than 8 data bytes");
        }
        frame.data[n] = (hi << 4) | lo;
        n += 1;
        i += 2;
    }
    frame.len = n as u8;
    Ok(frame)
}

/// Appends a frame as `candump -l` prints it, without the newline.
pub fn format_frame(out: &mut impl std::fmt::Write, f: &LogFrame) -> std::fmt::Result {
    let t = f.frame.t_ns;
    write!(
        out,
        "({:010}.{:06}) {} ",
        t.div_euclid(1_000_000_000),
        t.rem_euclid(1_000_000_000) / 1000,
        f.iface
    )?;
    let fr = &f.frame;
    match fr.kind {
        FrameKind::Error => write!(out, "{:08X}#", (fr.id & ERR_MASK) | ERR_FLAG)?,
        _ if fr.extended => write!(out, "{:08X}#", fr.id)?,
        _ => write!(out, "{:03X}#", fr.id)?,
    }
    if fr.kind == FrameKind::Remote {
        out.write_char('R')?;
        if fr.len > 0 {
            write!(out, "{:X}", fr.len)?;
        }
        return Ok(());
    }
    for byte in fr.payload() {
        write!(out, "{byte:02X}")?;
    }
    Ok(())
}

/// Writes one record as a line.
pub fn write_record(w: &mut impl Write, r: &Record<'_>) -> io::Result<()> {
    match r {
        Record::Frame(f) => write_frame(w, f),
        Record::Comment(c) => writeln!(w, "{c}"),
        Record::Blank => writeln!(w),
    }
}

/// Writes one frame as a `candump -l` line.
pub fn write_frame(w: &mut impl Write, f: &LogFrame) -> io::Result<()> {
    let mut line: heapless::String<80> = heapless::String::new();
    format_frame(&mut line, f).map_err(|_| io::Error::other("candump line too long"))?;
    line.push('\n')
        .map_err(|_| io::Error::other("candump line too long"))?;
    w.write_all(line.as_bytes())
}

/// Counts kept while reading a log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadCounts {
    pub lines: u64,
    pub frames: u64,
    pub comments: u64,
    pub blank: u64,
    pub bad: u64,
    /// Frames without a timestamp (candump's display format).
    pub untimed: u64,
}

/// One line (without its newline) as a record, counted in `counts`.
fn classify<'a>(
    line: &'a [u8],
    line_no: usize,
    display_format: bool,
    counts: &mut ReadCounts,
    last_untimed: &mut bool,
) -> Result<Record<'a>, LineError> {
    *last_untimed = false;
    let bad = |counts: &mut ReadCounts, reason| {
        counts.bad += 1;
        Err(LineError {
            line: line_no,
            reason,
        })
    };
    let Ok(line) = std::str::from_utf8(line) else {
        return bad(counts, "line is not valid UTF-8");
    };
    let parsed = match parse_line(line) {
        Err(_) if display_format && !line.contains('#') => {
            parse_display_line(line).map(|(rec, timed)| {
                if matches!(rec, Record::Frame(_)) && !timed {
                    *last_untimed = true;
                    counts.untimed += 1;
                }
                rec
            })
        }
        other => other,
    };
    match parsed {
        Ok(rec) => {
            match rec {
                Record::Frame(_) => counts.frames += 1,
                Record::Comment(_) => counts.comments += 1,
                Record::Blank => counts.blank += 1,
            }
            Ok(rec)
        }
        Err(reason) => bad(counts, reason),
    }
}

/// The longest line a log may have, bytes (a candump line of a classic frame is under
/// 60); a longer one is counted as bad and skipped without being held in memory.
pub const MAX_LINE_BYTES: usize = 4096;

/// Reads a log line by line, reusing one buffer. Bad lines are handed to the caller
/// (who reports them) and counted; reading goes on. An input that times out in the
/// middle of a line (a pipe whose writer is slow) keeps what it has of the line: the
/// next call continues it.
pub struct LogReader<R> {
    input: R,
    buf: Vec<u8>,
    /// The line in `buf` was returned: the next call starts a new one.
    returned: bool,
    /// Bytes of the input's buffer the line last returned lies in (parsed in place),
    /// consumed at the next call.
    pending: usize,
    /// Inside a line longer than [`MAX_LINE_BYTES`]: discarding up to its newline.
    skipping: bool,
    /// Also read candump's display format ([`parse_display_line`]).
    display_format: bool,
    /// The last line read had no timestamp (display format).
    last_untimed: bool,
    line_no: usize,
    pub counts: ReadCounts,
}

impl<R: BufRead> LogReader<R> {
    pub fn new(input: R) -> LogReader<R> {
        LogReader {
            input,
            buf: Vec::with_capacity(128),
            returned: false,
            pending: 0,
            skipping: false,
            display_format: false,
            last_untimed: false,
            line_no: 0,
            counts: ReadCounts::default(),
        }
    }

    /// Also reads what `candump` prints on a terminal (for tools that only look: its
    /// frames have no timestamp unless `-t a` was given).
    pub fn with_display_format(mut self) -> LogReader<R> {
        self.display_format = true;
        self
    }

    /// The last line read was a frame without a timestamp (candump's default display).
    pub fn last_untimed(&self) -> bool {
        self.last_untimed
    }

    /// Appends input to the current line up to its newline: `Ok(true)` with a whole line
    /// (or the last one, unterminated, at the end), `Ok(false)` at the end with nothing.
    fn fill_line(&mut self) -> io::Result<bool> {
        loop {
            let avail = match self.input.fill_buf() {
                Ok(a) => a,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            };
            if avail.is_empty() {
                return Ok(!self.buf.is_empty() || self.skipping);
            }
            let (take, done) = match memchr::memchr(b'\n', avail) {
                Some(i) => (i + 1, true),
                None => (avail.len(), false),
            };
            if !self.skipping {
                // The line's length without its newline.
                if self.buf.len() + take - usize::from(done) > MAX_LINE_BYTES {
                    self.skipping = true;
                    self.buf.clear();
                } else {
                    self.buf.extend_from_slice(&avail[..take]);
                }
            }
            self.input.consume(take);
            if done {
                return Ok(true);
            }
        }
    }

    /// The next line: `None` at the end, `Some(Err(_))` for an I/O error (which ends
    /// the log, except `TimedOut`/`WouldBlock`: call again to go on with the same line),
    /// `Some(Ok(Err(line_error)))` for a line that did not parse.
    #[allow(clippy::type_complexity)]
    pub fn next_record(&mut self) -> Option<io::Result<Result<Record<'_>, LineError>>> {
        if self.pending > 0 {
            self.input.consume(self.pending);
            self.pending = 0;
        }
        if self.returned {
            self.buf.clear();
            self.returned = false;
        }
        // The common case: a whole line in the input's buffer, parsed where it lies (it is
        // consumed at the next call). Else it is gathered in `buf`.
        if self.buf.is_empty() && !self.skipping {
            let whole = match self.input.fill_buf() {
                Ok(avail) => memchr::memchr(b'\n', avail).filter(|&i| i <= MAX_LINE_BYTES),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => None,
                Err(e) => return Some(Err(e)),
            };
            if let Some(i) = whole {
                return Some(self.line_in_place(i));
            }
        }
        match self.fill_line() {
            Ok(true) => {}
            Ok(false) => return None,
            Err(e) => return Some(Err(e)),
        }
        self.returned = true;
        self.line_no += 1;
        self.counts.lines += 1;
        if self.skipping {
            self.skipping = false;
            self.counts.bad += 1;
            return Some(Ok(Err(LineError {
                line: self.line_no,
                reason: "line longer than 4096 bytes",
            })));
        }
        let end = self.buf.len() - usize::from(self.buf.last() == Some(&b'\n'));
        Some(Ok(classify(
            &self.buf[..end],
            self.line_no,
            self.display_format,
            &mut self.counts,
            &mut self.last_untimed,
        )))
    }

    /// The line of `i` bytes (then a newline) at the start of the input's buffer, parsed
    /// where it lies. The buffer is asked for again: one that was not consumed is not
    /// refilled, so it holds the same bytes.
    fn line_in_place(&mut self, i: usize) -> io::Result<Result<Record<'_>, LineError>> {
        let avail = self.input.fill_buf()?;
        if avail.get(i) != Some(&b'\n') {
            return Err(io::Error::other(
                "the input's buffer changed without being consumed",
            ));
        }
        self.pending = i + 1;
        self.line_no += 1;
        self.counts.lines += 1;
        Ok(classify(
            &avail[..i],
            self.line_no,
            self.display_format,
            &mut self.counts,
            &mut self.last_untimed,
        ))
    }

    /// The number of the line last read.
    pub fn line_no(&self) -> usize {
        self.line_no
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(line: &str) -> LogFrame {
        match parse_line(line).unwrap() {
            Record::Frame(f) => f,
            other => panic!("{other:?}"),
        }
    }

    fn text(f: &LogFrame) -> String {
        let mut s = String::new();
        format_frame(&mut s, f).unwrap();
        s
    }

    #[test]
    fn data_frame_round_trips_to_the_same_text() {
        let line = "(1547753511.478075) can0 18EEFF47#4D74300400340220";
        let f = frame(line);
        assert_eq!(f.frame.id, 0x18EE_FF47);
        assert!(f.frame.extended);
        assert_eq!(f.frame.t_ns, 1_547_753_511_478_075_000);
        assert_eq!(
            f.frame.payload(),
            &[0x4D, 0x74, 0x30, 0x04, 0x00, 0x34, 0x02, 0x20]
        );
        assert_eq!(text(&f), line);
    }

    #[test]
    fn standard_remote_error_and_empty_frames() {
        let f = frame("(0000000001.000001) vcan0 123#");
        assert!(!f.frame.extended && f.frame.len == 0);
        assert_eq!(text(&f), "(0000000001.000001) vcan0 123#");
        let f = frame("(1.5) vcan0 123#R5");
        assert_eq!((f.frame.kind, f.frame.len), (FrameKind::Remote, 5));
        assert_eq!(text(&f), "(0000000001.500000) vcan0 123#R5");
        let f = frame("(1.000000) can0 20000040#0000000000000000");
        assert_eq!((f.frame.kind, f.frame.id), (FrameKind::Error, 0x40));
        assert_eq!(
            text(&f),
            "(0000000001.000000) can0 20000040#0000000000000000"
        );
        let f = frame("(1.000000) can0 123#11.22.33");
        assert_eq!(f.frame.payload(), &[0x11, 0x22, 0x33]);
    }

    #[test]
    fn comments_and_blank_lines() {
        assert_eq!(parse_line("# hello").unwrap(), Record::Comment("# hello"));
        assert_eq!(parse_line("   ").unwrap(), Record::Blank);
        assert_eq!(parse_line("").unwrap(), Record::Blank);
    }

    #[test]
    fn bad_lines_say_why() {
        for (line, why) in [
            ("1.0 can0 123#00", "expected '('"),
            ("(1.0 can0 123#00", "')'"),
            ("(1.0) can0 12#00", "3 (11-bit) or 8"),
            ("(1.0) can0 800#00", "above 0x7FF"),
            ("(1.0) can0 123#0", "pairs"),
            ("(1.0) can0 123#001122334455667788", "more than 8"),
            ("(1.0) can0 123##1001122", "CAN FD"),
            ("(1.0) can0 123#1122_9", "_dlc"),
            ("(1.0) can0 12G#00", "hexadecimal"),
            ("(1.0) averyveryverylongname 123#00", "15 bytes"),
            ("(1.0) can0 123#00 trailing", "unexpected text"),
        ] {
            let e = parse_line(line).expect_err(line);
            assert!(e.contains(why), "{line}: {e}");
        }
    }

    #[test]
    fn reader_reports_line_numbers_and_goes_on() {
        let log = "# c\n(1.0) can0 123#00\nnot a frame\n\n(2.0) can0 124#01";
        let mut r = LogReader::new(log.as_bytes());
        let mut seen = vec![];
        while let Some(rec) = r.next_record() {
            match rec.unwrap() {
                Ok(Record::Frame(f)) => seen.push(format!("frame {:X}", f.frame.id)),
                Ok(_) => {}
                Err(e) => seen.push(format!("bad {}", e.line)),
            }
        }
        assert_eq!(seen, ["frame 123", "bad 3", "frame 124"]);
        assert_eq!(r.counts.frames, 2);
        assert_eq!(r.counts.bad, 1);
        assert_eq!(r.counts.lines, 5);
    }

    /// Gives its chunks one by one, with a timeout before each (as a reader with a read
    /// timeout does when it has to read: a pipe whose writer stalls in the middle of
    /// lines); a chunk not yet consumed is given again without I/O, as `BufReader` does.
    struct Stalling {
        chunks: Vec<Vec<u8>>,
        /// The first chunk was given (it is in the buffer).
        buffered: bool,
    }

    impl io::Read for Stalling {
        fn read(&mut self, _: &mut [u8]) -> io::Result<usize> {
            unreachable!()
        }
    }

    impl io::BufRead for Stalling {
        fn fill_buf(&mut self) -> io::Result<&[u8]> {
            if !self.buffered && !self.chunks.is_empty() {
                self.buffered = true;
                return Err(io::ErrorKind::TimedOut.into());
            }
            Ok(self.chunks.first().map_or(&[][..], |c| c.as_slice()))
        }

        fn consume(&mut self, n: usize) {
            let c = &mut self.chunks[0];
            c.drain(..n);
            if c.is_empty() {
                self.chunks.remove(0);
                self.buffered = false;
            }
        }
    }

    #[test]
    fn a_line_interrupted_by_timeouts_is_continued_not_lost() {
        let line = "(1700000000.000100) can0 0CF029E2#F8FC7CA97D840002\n";
        let chunks: Vec<Vec<u8>> = line
            .as_bytes()
            .chunks(7)
            .map(<[u8]>::to_vec)
            .chain([b"(1700000000.000200) can0 123#00\n".to_vec()])
            .collect();
        let mut r = LogReader::new(Stalling {
            chunks,
            buffered: false,
        });
        let mut frames = vec![];
        let mut timeouts = 0;
        while let Some(rec) = r.next_record() {
            match rec {
                Err(e) if e.kind() == io::ErrorKind::TimedOut => timeouts += 1,
                Err(e) => panic!("{e}"),
                Ok(Ok(Record::Frame(f))) => frames.push(f.frame.id),
                Ok(other) => panic!("{:?}", other.map(|_| ())),
            }
        }
        assert!(timeouts >= 8, "{timeouts}");
        assert_eq!(frames, [0x0CF029E2, 0x123]);
        assert_eq!((r.counts.lines, r.counts.bad), (2, 0));
    }

    #[test]
    fn a_line_longer_than_the_limit_is_one_bad_line_and_not_kept() {
        let mut log = vec![b'A'; 10 * MAX_LINE_BYTES];
        log.extend_from_slice(b"\n(1700000000.000100) can0 123#00\n");
        log.extend(std::iter::repeat_n(b'B', MAX_LINE_BYTES + 1));
        let mut r = LogReader::new(io::BufReader::with_capacity(1000, log.as_slice()));
        let mut seen = vec![];
        while let Some(rec) = r.next_record() {
            match rec.unwrap() {
                Ok(Record::Frame(f)) => seen.push(format!("frame {:X}", f.frame.id)),
                Ok(_) => {}
                Err(e) => seen.push(format!("bad {} {}", e.line, e.reason)),
            }
            assert!(
                r.buf.capacity() <= 2 * MAX_LINE_BYTES + 2,
                "{}",
                r.buf.capacity()
            );
        }
        assert_eq!(
            seen,
            [
                "bad 1 line longer than 4096 bytes",
                "frame 123",
                "bad 3 line longer than 4096 bytes"
            ]
        );
        // Exactly the limit is a line (here a bad one for its content, not its length).
        let mut exact = vec![b'C'; MAX_LINE_BYTES];
        exact.push(b'\n');
        let mut r = LogReader::new(exact.as_slice());
        let e = r.next_record().unwrap().unwrap().unwrap_err();
        assert_ne!(e.reason, "line longer than 4096 bytes");
    }

    #[test]
    fn candumps_display_format_is_read_when_asked() {
        let log = "  can0  18FEF147   [8]  FF 00 FF FF FF FF FF FF\n\
                   (1700000000.250000) can1  123   [2]  11 22   '..'\n\
                   can0  0CF029E2   [2]  remote request\n\
                   can0  0CF029E2   [12]  00 00 00 00 00 00 00 00 00 00 00 00\n";
        let mut r = LogReader::new(log.as_bytes()).with_display_format();
        let mut seen = vec![];
        while let Some(rec) = r.next_record() {
            match rec.unwrap() {
                Ok(Record::Frame(f)) => seen.push(format!(
                    "{} {:X} {:?} {} {}",
                    f.iface,
                    f.frame.id,
                    f.frame.kind,
                    f.frame.t_ns,
                    r.last_untimed()
                )),
                Ok(_) => {}
                Err(e) => seen.push(format!("bad {}", e.reason)),
            }
        }
        assert_eq!(
            seen,
            [
                "can0 18FEF147 Data 0 true",
                "can1 123 Data 1700000000250000000 false",
                "can0 CF029E2 Remote 0 true",
                "bad CAN FD frames are not supported"
            ]
        );
        assert_eq!(r.counts.untimed, 2);
        // Without asking, a display line is a bad line, as before.
        let mut strict = LogReader::new(log.as_bytes());
        assert!(strict.next_record().unwrap().unwrap().is_err());
    }
}
