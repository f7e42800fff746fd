//! The status timeline an offline replay writes: CSV, JSON lines or CBOR, one row per
//! status. Rows are formatted in place in one 64 KiB buffer of the writer's own, so a
//! row costs no allocation, no copy, no call per number and no system call (a replay writes several hundred thousand rows a second). CSV numbers have
//! exactly six decimals; JSON rows are byte for byte what `serde_json` prints for
//! [`json_value`] (a test holds them to it), only faster.

use std::io::{self, Write};

use rollwatch_core::status::{StabilityStatus, VALUE_COUNT, flag_word_iter};

/// Output formats of the status timeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimelineFormat {
    Csv,
    Jsonl,
    Cbor,
}

impl TimelineFormat {
    /// By file extension (.csv, .jsonl, .cbor).
    pub fn of_path(p: &std::path::Path) -> Option<TimelineFormat> {
        match p.extension()?.to_str()? {
            "csv" => Some(TimelineFormat::Csv),
            "jsonl" | "json" => Some(TimelineFormat::Jsonl),
            "cbor" => Some(TimelineFormat::Cbor),
            _ => None,
        }
    }
}

pub const CSV_HEADER: &str = "sequence,frame_t_ns,t_ns,level,beta_deg,sigma_deg,beta_eff_deg,sigma_eff_deg,beta1_deg,beta2_deg,margin1_deg,margin2_deg,ratio,time_to_limit_s,heading_deg,aspect_deg,speed_mps,yaw_rate_dps,hitch_pct,fill_pct,tyre_roll_deg,latitude_deg,longitude_deg,flags,data_age_ms,implement,position_age_ms,alarm_state,alarm_remaining_ms,flag_words,implement_name";

/// The implements a timeline names (index 0 the bare tractor, "none"), each with its
/// id: a status's implement is named only when its id agrees (it may come from another
/// configuration).
#[derive(Clone, Debug, Default)]
pub struct ImplementNames(Vec<(String, u32)>);

impl ImplementNames {
    /// The bare tractor and a configuration's implements, in its order.
    pub fn of(cfg: &rollwatch_core::vehicle::VehicleConfig) -> ImplementNames {
        ImplementNames(
            std::iter::once("none".to_string())
                .chain(cfg.implements.iter().map(|i| i.name.clone()))
                .map(|n| {
                    let id = rollwatch_core::status::implement_id(Some(&n));
                    (n, id)
                })
                .collect(),
        )
    }

    /// The name of a status's implement, if this list has it.
    pub fn name_of(&self, s: &StabilityStatus) -> Option<&str> {
        self.of_status(s)
    }

    #[inline]
    fn of_status(&self, s: &StabilityStatus) -> Option<&str> {
        self.0
            .get(usize::from(s.implement))
            .filter(|(_, id)| *id == s.implement_id)
            .map(|(n, _)| n.as_str())
    }
}

/// The longest row: 32 JSON keys and their punctuation (< 500 bytes), 20 floats of at
/// most 24 characters, 10 integers of at most 20, every flag word (< 250).
const ROW_MAX: usize = 2048;

/// Two decimal digits of 0..100, for writing numbers in place.
const PAIRS: &[u8; 200] = b"00010203040506070809101112131415161718192021222324252627282930313233343536373839\
404142434445464748495051525354555657585960616263646566676869707172737475767778798081828384858687888990919293949596979899";

/// Rows gathered (`b[..n]`), each formatted in place after the last; room for one more
/// row is always left.
struct Rows {
    b: Box<[u8]>,
    n: usize,
}

impl Rows {
    /// Room for `rows` rows.
    fn new(rows: usize) -> Rows {
        Rows {
            b: vec![0; rows * ROW_MAX].into_boxed_slice(),
            n: 0,
        }
    }

    fn text(&self) -> &[u8] {
        &self.b[..self.n]
    }

    /// One more row, written by `f` at the end.
    #[inline]
    fn push(&mut self, f: impl FnOnce(&mut Cursor<'_>)) {
        let mut c = Cursor {
            b: &mut self.b[self.n..],
            n: 0,
        };
        f(&mut c);
        self.n += c.n;
    }
}

/// Where a row is being written: a local slice and length, kept in registers.
struct Cursor<'a> {
    b: &'a mut [u8],
    n: usize,
}

impl Cursor<'_> {
    #[inline]
    fn byte(&mut self, c: u8) {
        self.b[self.n] = c;
        self.n += 1;
    }

    #[inline]
    fn bytes(&mut self, s: &[u8]) {
        self.b[self.n..self.n + s.len()].copy_from_slice(s);
        self.n += s.len();
    }

    /// [`Cursor::bytes`] for a short text of unknown length (a number): two overlapping
    /// fixed-size copies instead of a call to `memcpy`, which costs more than the copy.
    #[inline]
    fn short(&mut self, s: &[u8]) {
        let (n, at) = (s.len(), self.n);
        let d = &mut self.b[at..];
        match n {
            0..4 => d[..n].copy_from_slice(s),
            4..8 => {
                d[..4].copy_from_slice(&s[..4]);
                d[n - 4..n].copy_from_slice(&s[n - 4..]);
            }
            8..16 => {
                d[..8].copy_from_slice(&s[..8]);
                d[n - 8..n].copy_from_slice(&s[n - 8..]);
            }
            16..=32 => {
                d[..16].copy_from_slice(&s[..16]);
                d[n - 16..n].copy_from_slice(&s[n - 16..]);
            }
            _ => d[..n].copy_from_slice(s),
        }
        self.n += n;
    }

    /// Two digits of `v` (< 100) at `at`.
    #[inline]
    fn pair_at(&mut self, at: usize, v: usize) {
        self.b[at] = PAIRS[2 * v];
        self.b[at + 1] = PAIRS[2 * v + 1];
    }

    /// Exactly eight digits of `v` (< 10⁸), in four independent pairs.
    #[inline]
    fn eight(&mut self, v: u32) {
        let (hi, lo) = ((v / 10_000) as usize, (v % 10_000) as usize);
        let at = self.n;
        self.pair_at(at, hi / 100);
        self.pair_at(at + 2, hi % 100);
        self.pair_at(at + 4, lo / 100);
        self.pair_at(at + 6, lo % 100);
        self.n += 8;
    }

    /// `v` < 10⁸ in decimal.
    #[inline]
    fn small(&mut self, v: u32) {
        let digits = v.checked_ilog10().unwrap_or(0) as usize + 1;
        let mut v = v as usize;
        let mut at = self.n + digits;
        while v >= 100 {
            at -= 2;
            self.pair_at(at, v % 100);
            v /= 100;
        }
        if v >= 10 {
            self.pair_at(at - 2, v);
        } else {
            self.b[at - 1] = b'0' + v as u8;
        }
        self.n += digits;
    }

    /// `v` in decimal, written where it goes (itoa would format it aside, then copy);
    /// a long number as eight-digit blocks, which do not wait on each other.
    #[inline]
    fn uint(&mut self, v: u64) {
        const E8: u64 = 100_000_000;
        if v < E8 {
            self.small(v as u32);
        } else if v < E8 * E8 {
            self.small((v / E8) as u32);
            self.eight((v % E8) as u32);
        } else {
            let hi = v / E8;
            self.small((hi / E8) as u32);
            self.eight((hi % E8) as u32);
            self.eight((v % E8) as u32);
        }
    }

    #[inline]
    fn int(&mut self, v: i64) {
        if v < 0 {
            self.byte(b'-');
        }
        self.uint(v.unsigned_abs());
    }

    /// `v` with exactly six decimals (round half away from zero on v·10⁶), or nothing
    /// for NaN or an infinity: fast and deterministic.
    #[inline]
    fn fixed6(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        let scaled = v * 1e6;
        if scaled.abs() >= 9.0e18 {
            self.bytes(format!("{v:.6}").as_bytes());
            return;
        }
        // `round()` without the libm call: the fraction left by truncation is exact.
        let t = scaled as i64;
        let rest = scaled - t as f64;
        let x = if rest >= 0.5 {
            t + 1
        } else if rest <= -0.5 {
            t - 1
        } else {
            t
        };
        if x < 0 {
            self.byte(b'-');
        }
        let a = x.unsigned_abs();
        self.uint(a / 1_000_000);
        self.byte(b'.');
        let frac = (a % 1_000_000) as usize;
        let at = self.n;
        self.pair_at(at, frac / 10_000);
        self.pair_at(at + 2, frac / 100 % 100);
        self.pair_at(at + 4, frac % 100);
        self.n += 6;
    }

    /// A JSON number as `serde_json` prints an `f64` (shortest round trip), `null` for
    /// NaN or an infinity.
    #[inline]
    fn json_f64(&mut self, v: f64) {
        if v.is_finite() {
            self.short(zmij::Buffer::new().format_finite(v).as_bytes());
        } else {
            self.bytes(b"null");
        }
    }
}

/// A status as one CSV row, appended to `buf` (fixed six decimals, empty for NaN).
pub fn csv_row(buf: &mut Vec<u8>, s: &StabilityStatus, t_ns: i64) {
    let mut r = Rows::new(1);
    r.push(|c| write_csv(c, s, t_ns, &ImplementNames::default()));
    buf.extend_from_slice(r.text());
}

fn write_csv(r: &mut Cursor<'_>, s: &StabilityStatus, t_ns: i64, names: &ImplementNames) {
    r.uint(s.sequence);
    r.byte(b',');
    r.int(s.frame_t_ns);
    r.byte(b',');
    r.int(t_ns);
    r.byte(b',');
    r.bytes(s.level().name().as_bytes());
    for v in s.values() {
        r.byte(b',');
        r.fixed6(v);
    }
    r.byte(b',');
    r.uint(u64::from(s.flags));
    r.byte(b',');
    // None: empty, as NaN is (it was 4294967295).
    if s.data_age_ms != u32::MAX {
        r.uint(u64::from(s.data_age_ms));
    }
    r.byte(b',');
    r.uint(u64::from(s.implement));
    r.byte(b',');
    if s.position_age_ms != u32::MAX {
        r.uint(u64::from(s.position_age_ms));
    }
    r.byte(b',');
    r.uint(u64::from(s.alarm_state));
    r.byte(b',');
    r.uint(u64::from(s.alarm_remaining_ms));
    // The flags in words (";" between them) and the implement by name, beside the numbers.
    r.byte(b',');
    for (i, w) in flag_word_iter(s.flags).enumerate() {
        if i > 0 {
            r.byte(b';');
        }
        r.bytes(w.as_bytes());
    }
    r.byte(b',');
    if let Some(n) = names.of_status(s) {
        r.bytes(n.as_bytes());
    }
    r.byte(b'\n');
}

/// One JSON object (the shape of `rollwatch watch --json`, `rollwatch-display --json`
/// and `rollwatch replay --out F.jsonl`): NaN as null, flags in words.
pub fn status_json(s: &StabilityStatus) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    m.insert("alarm_remaining_ms".into(), s.alarm_remaining_ms.into());
    m.insert("alarm_state".into(), s.alarm_state.into());
    m.insert("sequence".into(), s.sequence.into());
    m.insert("level".into(), s.level().name().into());
    m.insert("frame_t_ns".into(), s.frame_t_ns.into());
    m.insert("publish_t_ns".into(), s.publish_t_ns.into());
    m.insert("publish_mono_ns".into(), s.publish_mono_ns.into());
    for (k, v) in rollwatch_core::status::VALUE_NAMES.iter().zip(s.values()) {
        m.insert(
            (*k).into(),
            if v.is_finite() {
                v.into()
            } else {
                serde_json::Value::Null
            },
        );
    }
    let pct = s.beta_deg.to_radians().tan() * 100.0;
    m.insert(
        "slope_pct".into(),
        if pct.is_finite() {
            pct.into()
        } else {
            serde_json::Value::Null
        },
    );
    m.insert(
        "data_age_ms".into(),
        if s.data_age_ms == u32::MAX {
            serde_json::Value::Null
        } else {
            s.data_age_ms.into()
        },
    );
    m.insert("implement".into(), s.implement.into());
    m.insert(
        "position_age_ms".into(),
        if s.position_age_ms == u32::MAX {
            serde_json::Value::Null
        } else {
            s.position_age_ms.into()
        },
    );
    m.insert("position_method".into(), s.position_method.into());
    m.insert("model".into(), (s.model as char).to_string().into());
    m.insert("flag_bits".into(), s.flags.into());
    m.insert(
        "flags".into(),
        rollwatch_core::status::flag_words(s.flags).into(),
    );
    serde_json::Value::Object(m)
}

/// The JSON of a status that is not believed (the shape of `rollwatch watch --json`):
/// the newest status's values if there is one, level FAULT, the reason's `code` and
/// `words`, its age, and for no data the flag "NO DATA FROM ROLLWATCHD".
pub fn fault_json(
    code: &str,
    words: &str,
    no_data: bool,
    last: Option<&StabilityStatus>,
    age_ms: Option<i64>,
) -> serde_json::Value {
    let mut v = last.map_or_else(|| serde_json::json!({}), status_json);
    v["level"] = "FAULT".into();
    v["distrust"] = code.into();
    v["reason"] = words.into();
    if let Some(a) = age_ms {
        v["age_ms"] = a.into();
    }
    if no_data {
        v["flags"] = serde_json::json!(["NO DATA FROM ROLLWATCHD"]);
    }
    v
}

/// A status as one JSON object with the replay time `t_ns` (the shape of
/// [`status_json`] plus `t_ns`).
pub fn json_value(s: &StabilityStatus, t_ns: i64) -> serde_json::Value {
    let mut v = status_json(s);
    v["t_ns"] = t_ns.into();
    v
}

/// [`json_value`] as one line, appended to `buf`: the same bytes `serde_json` prints
/// for it (keys in its order, sorted), with the newline.
pub fn json_row(buf: &mut Vec<u8>, s: &StabilityStatus, t_ns: i64) {
    let mut r = Rows::new(1);
    r.push(|c| write_json(c, s, t_ns, &ImplementNames::default()));
    buf.extend_from_slice(r.text());
}

fn write_json(r: &mut Cursor<'_>, s: &StabilityStatus, t_ns: i64, names: &ImplementNames) {
    let slope_pct = s.beta_deg.to_radians().tan() * 100.0;
    r.bytes(b"{\"alarm_remaining_ms\":");
    r.uint(u64::from(s.alarm_remaining_ms));
    r.bytes(b",\"alarm_state\":");
    r.uint(u64::from(s.alarm_state));
    r.bytes(b",\"aspect_deg\":");
    r.json_f64(s.aspect_deg);
    r.bytes(b",\"beta1_deg\":");
    r.json_f64(s.beta1_deg);
    r.bytes(b",\"beta2_deg\":");
    r.json_f64(s.beta2_deg);
    r.bytes(b",\"beta_deg\":");
    r.json_f64(s.beta_deg);
    r.bytes(b",\"beta_eff_deg\":");
    r.json_f64(s.beta_eff_deg);
    r.bytes(b",\"data_age_ms\":");
    if s.data_age_ms == u32::MAX {
        r.bytes(b"null");
    } else {
        r.uint(u64::from(s.data_age_ms));
    }
    r.bytes(b",\"fill_pct\":");
    r.json_f64(s.fill_pct);
    r.bytes(b",\"flag_bits\":");
    r.uint(u64::from(s.flags));
    r.bytes(b",\"flags\":[");
    for (i, w) in flag_word_iter(s.flags).enumerate() {
        if i > 0 {
            r.byte(b',');
        }
        r.byte(b'"');
        r.bytes(w.as_bytes());
        r.byte(b'"');
    }
    r.bytes(b"],\"frame_t_ns\":");
    r.int(s.frame_t_ns);
    r.bytes(b",\"heading_deg\":");
    r.json_f64(s.heading_deg);
    r.bytes(b",\"hitch_pct\":");
    r.json_f64(s.hitch_pct);
    r.bytes(b",\"implement\":");
    r.uint(u64::from(s.implement));
    if let Some(n) = names.of_status(s) {
        // Implement names are checked names (no quote or control character), but
        // escaped all the same.
        r.bytes(b",\"implement_name\":");
        r.bytes(serde_json::to_string(n).unwrap_or_default().as_bytes());
    }
    r.bytes(b",\"latitude_deg\":");
    r.json_f64(s.latitude_deg);
    r.bytes(b",\"level\":\"");
    r.bytes(s.level().name().as_bytes());
    r.bytes(b"\",\"longitude_deg\":");
    r.json_f64(s.longitude_deg);
    r.bytes(b",\"margin1_deg\":");
    r.json_f64(s.margin1_deg);
    r.bytes(b",\"margin2_deg\":");
    r.json_f64(s.margin2_deg);
    r.bytes(b",\"model\":");
    if s.model.is_ascii_alphanumeric() {
        r.byte(b'"');
        r.byte(s.model);
        r.byte(b'"');
    } else {
        // Whatever the byte, the string serde_json makes of it (escaped).
        let text = serde_json::to_string(&(s.model as char).to_string()).unwrap_or_default();
        r.bytes(text.as_bytes());
    }
    r.bytes(b",\"position_age_ms\":");
    if s.position_age_ms == u32::MAX {
        r.bytes(b"null");
    } else {
        r.uint(u64::from(s.position_age_ms));
    }
    r.bytes(b",\"position_method\":");
    r.uint(u64::from(s.position_method));
    r.bytes(b",\"publish_mono_ns\":");
    r.int(s.publish_mono_ns);
    r.bytes(b",\"publish_t_ns\":");
    r.int(s.publish_t_ns);
    r.bytes(b",\"ratio\":");
    r.json_f64(s.ratio);
    r.bytes(b",\"sequence\":");
    r.uint(s.sequence);
    r.bytes(b",\"sigma_deg\":");
    r.json_f64(s.sigma_deg);
    r.bytes(b",\"sigma_eff_deg\":");
    r.json_f64(s.sigma_eff_deg);
    r.bytes(b",\"slope_pct\":");
    r.json_f64(slope_pct);
    r.bytes(b",\"speed_mps\":");
    r.json_f64(s.speed_mps);
    r.bytes(b",\"t_ns\":");
    r.int(t_ns);
    r.bytes(b",\"time_to_limit_s\":");
    r.json_f64(s.time_to_limit_s);
    r.bytes(b",\"tyre_roll_deg\":");
    r.json_f64(s.tyre_roll_deg);
    r.bytes(b",\"yaw_rate_dps\":");
    r.json_f64(s.yaw_rate_dps);
    r.bytes(b"}\n");
}

#[derive(serde::Serialize)]
struct CborRow {
    t_ns: i64,
    sequence: u64,
    frame_t_ns: i64,
    level: u8,
    values: [f64; VALUE_COUNT],
    flags: u32,
    data_age_ms: u32,
    implement: u8,
    position_age_ms: u32,
    alarm_state: u8,
    alarm_remaining_ms: u32,
}

/// Bytes gathered before they are written out.
const CHUNK: usize = 64 << 10;

/// Writes statuses in one format, buffered (give it the file or pipe itself, not a
/// `BufWriter`; [`TimelineWriter::finish`] writes the rest).
pub struct TimelineWriter<W: Write> {
    out: W,
    format: TimelineFormat,
    rows: Rows,
    names: ImplementNames,
}

impl<W: Write> TimelineWriter<W> {
    pub fn new(out: W, format: TimelineFormat) -> TimelineWriter<W> {
        let mut rows = Rows::new(CHUNK / ROW_MAX + 1);
        if format == TimelineFormat::Csv {
            rows.push(|c| {
                c.bytes(CSV_HEADER.as_bytes());
                c.byte(b'\n');
            });
        }
        TimelineWriter {
            out,
            format,
            rows,
            names: ImplementNames::default(),
        }
    }

    /// Names each row's implement (CSV `implement_name`, JSON `implement_name`) from
    /// these; without, the column is empty and the key absent.
    pub fn with_implement_names(mut self, names: ImplementNames) -> Self {
        self.names = names;
        self
    }

    pub fn write(&mut self, s: &StabilityStatus, t_ns: i64) -> io::Result<()> {
        let r = &mut self.rows;
        match self.format {
            TimelineFormat::Csv => r.push(|c| write_csv(c, s, t_ns, &self.names)),
            TimelineFormat::Jsonl => r.push(|c| write_json(c, s, t_ns, &self.names)),
            TimelineFormat::Cbor => {
                let row = CborRow {
                    t_ns,
                    sequence: s.sequence,
                    frame_t_ns: s.frame_t_ns,
                    level: s.level,
                    values: s.values(),
                    flags: s.flags,
                    data_age_ms: s.data_age_ms,
                    implement: s.implement,
                    position_age_ms: s.position_age_ms,
                    alarm_state: s.alarm_state,
                    alarm_remaining_ms: s.alarm_remaining_ms,
                };
                let mut rest = &mut r.b[r.n..];
                let room = rest.len();
                ciborium::into_writer(&row, &mut rest)
                    .map_err(|e| io::Error::other(e.to_string()))?;
                r.n += room - rest.len();
            }
        }
        if r.n >= CHUNK {
            self.out.write_all(r.text())?;
            r.n = 0;
        }
        Ok(())
    }

    /// Writes what is gathered (the CSV header at least) and flushes.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.write_all(self.rows.text())?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Statuses handed to the writing thread at a time (188 KiB).
const BATCH: usize = 1024;

/// A [`TimelineWriter`] on a thread of its own: the caller's thread only copies each
/// status into a batch; formatting and the system calls happen beside it (a replay
/// runs the core on one core and the output on the other). Batches come back to be
/// reused, so nothing is allocated once a few are in circulation. The same bytes as the
/// writer itself, in the same order.
pub struct BackgroundTimeline<W: Write + Send + 'static> {
    batch: Vec<(StabilityStatus, i64)>,
    to_thread: Option<std::sync::mpsc::SyncSender<Vec<(StabilityStatus, i64)>>>,
    returned: std::sync::mpsc::Receiver<Vec<(StabilityStatus, i64)>>,
    thread: Option<std::thread::JoinHandle<io::Result<W>>>,
}

impl<W: Write + Send + 'static> TimelineWriter<W> {
    /// This writer on a thread of its own.
    pub fn in_background(self) -> io::Result<BackgroundTimeline<W>> {
        let (to_thread, batches) = std::sync::mpsc::sync_channel::<Vec<(StabilityStatus, i64)>>(2);
        let (give_back, returned) = std::sync::mpsc::channel();
        let mut w = self;
        let thread = std::thread::Builder::new()
            .name("timeline".into())
            .spawn(move || {
                for mut batch in batches {
                    for (s, t_ns) in &batch {
                        w.write(s, *t_ns)?;
                    }
                    batch.clear();
                    let _ = give_back.send(batch);
                }
                w.finish()
            })?;
        Ok(BackgroundTimeline {
            batch: Vec::with_capacity(BATCH),
            to_thread: Some(to_thread),
            returned,
            thread: Some(thread),
        })
    }
}

impl<W: Write + Send + 'static> BackgroundTimeline<W> {
    pub fn write(&mut self, s: &StabilityStatus, t_ns: i64) -> io::Result<()> {
        self.batch.push((*s, t_ns));
        if self.batch.len() >= BATCH {
            self.hand_over()?;
        }
        Ok(())
    }

    /// Sends the batch; the thread's error if it has stopped (it stops at its first).
    fn hand_over(&mut self) -> io::Result<()> {
        let next = self
            .returned
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(BATCH));
        let full = std::mem::replace(&mut self.batch, next);
        let sent = self.to_thread.as_ref().map(|t| t.send(full));
        if let Some(Ok(())) = sent {
            return Ok(());
        }
        match self.join() {
            Err(e) => Err(e),
            Ok(_) => Err(io::Error::other(
                "the timeline's writing thread has stopped",
            )),
        }
    }

    fn join(&mut self) -> io::Result<W> {
        self.to_thread = None;
        match self.thread.take().map(std::thread::JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(io::Error::other("the timeline's writing thread panicked")),
            None => Err(io::Error::other(
                "the timeline's writing thread has stopped",
            )),
        }
    }

    /// Writes what is left, waits for the thread and flushes: every status is out.
    pub fn finish(mut self) -> io::Result<W> {
        if !self.batch.is_empty() {
            self.hand_over()?;
        }
        self.join()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixed6(v: f64) -> String {
        let mut r = Rows::new(1);
        r.push(|c| c.fixed6(v));
        String::from_utf8(r.text().to_vec()).unwrap()
    }

    /// The formatting of the builds before this one (itoa and `f64::round`), which
    /// every CSV timeline so far was written with.
    fn fixed6_reference(v: f64) -> String {
        if !v.is_finite() {
            return String::new();
        }
        let scaled = (v * 1e6).round();
        if scaled.abs() >= 9.0e18 {
            return format!("{v:.6}");
        }
        let x = scaled as i64;
        let a = x.unsigned_abs();
        format!(
            "{}{}.{:06}",
            if x < 0 { "-" } else { "" },
            a / 1_000_000,
            a % 1_000_000
        )
    }

    #[test]
    fn fixed_six_decimals() {
        assert_eq!(fixed6(0.0), "0.000000");
        assert_eq!(fixed6(12.5), "12.500000");
        assert_eq!(fixed6(-0.0000004), "0.000000");
        assert_eq!(fixed6(-0.0000005), "-0.000001");
        assert_eq!(fixed6(0.0000005), "0.000001");
        assert_eq!(fixed6(-3.25), "-3.250000");
        assert_eq!(fixed6(26.971886680281), "26.971887");
        assert_eq!(fixed6(f64::NAN), "");
        assert_eq!(fixed6(f64::INFINITY), "");
        assert_eq!(fixed6(1e20), "100000000000000000000.000000");
        assert_eq!(fixed6(-9.2e12), "-9200000000000.000000");
    }

    /// A deterministic spread of doubles: every exponent that matters, halves exactly
    /// at the sixth decimal, their neighbours, integers.
    fn doubles() -> Vec<f64> {
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut out = vec![];
        for k in 0..200_000i32 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let e = k % 40 - 20;
            let v = (x >> 11) as f64 / (1u64 << 53) as f64 * 10f64.powi(e);
            let half = ((x % 2_000_000) as f64 + 0.5) / 1e6;
            for w in [
                v,
                -v,
                half,
                -half,
                half.next_up(),
                half.next_down(),
                v.round(),
            ] {
                out.push(w);
            }
        }
        out
    }

    #[test]
    fn fixed_six_decimals_as_before_for_any_double() {
        for v in doubles() {
            assert_eq!(fixed6(v), fixed6_reference(v), "{v:e}");
        }
    }

    #[test]
    fn integers_as_itoa_writes_them() {
        let mut vals = vec![0u64, 9, 10, 99, 100, 101, u64::MAX, u64::MAX / 10];
        vals.extend((0..20).map(|e| 10u64.pow(e)));
        vals.extend((1..20).map(|e| 10u64.pow(e) - 1));
        for v in vals {
            let mut r = Rows::new(1);
            r.push(|c| c.uint(v));
            assert_eq!(r.text(), itoa::Buffer::new().format(v).as_bytes());
        }
        for v in [i64::MIN, -1, 0, i64::MAX, -1_700_000_000_000_000_000] {
            let mut r = Rows::new(1);
            r.push(|c| c.int(v));
            assert_eq!(r.text(), itoa::Buffer::new().format(v).as_bytes());
        }
    }

    fn status(seed: usize, values: [f64; VALUE_COUNT]) -> StabilityStatus {
        let mut s = StabilityStatus::from_assessment(
            &rollwatch_core::monitor::Monitor::blind_assessment(),
            rollwatch_core::vehicle::ModelKind::B,
            0,
            0,
            seed as u64 * 7919,
            1_700_000_000_000_000_000 + seed as i64,
            -(seed as i64),
        );
        s.implement = seed as u8;
        s.publish_mono_ns = seed as i64 * 3;
        [
            s.beta_deg,
            s.sigma_deg,
            s.beta_eff_deg,
            s.sigma_eff_deg,
            s.beta1_deg,
            s.beta2_deg,
            s.margin1_deg,
            s.margin2_deg,
            s.ratio,
            s.time_to_limit_s,
            s.heading_deg,
            s.aspect_deg,
            s.speed_mps,
            s.yaw_rate_dps,
            s.hitch_pct,
            s.fill_pct,
            s.tyre_roll_deg,
            s.latitude_deg,
            s.longitude_deg,
        ] = values;
        s.position_age_ms = if seed % 4 == 0 {
            u32::MAX
        } else {
            seed as u32 * 11
        };
        s.position_method = (seed % 16) as u8;
        s.alarm_state = (seed % 4) as u8;
        s.alarm_remaining_ms = seed as u32 * 13;
        s.level = (seed % 6) as u8;
        s.flags = (seed as u32).wrapping_mul(0x9E37_79B9) | if seed % 5 == 0 { !0 } else { 0 };
        s.data_age_ms = if seed % 3 == 0 { u32::MAX } else { seed as u32 };
        s.model = [b'A', b'B', b'C', b'T', b'"', 0, 0xE9][seed % 7];
        s
    }

    #[test]
    fn json_rows_are_what_serde_json_prints() {
        let d = doubles();
        let specials = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.0, 0.0, 1e300];
        for (k, chunk) in d.chunks(VALUE_COUNT).take(20_000).enumerate() {
            let mut values = [0.0; VALUE_COUNT];
            values.copy_from_slice(&chunk[..VALUE_COUNT.min(chunk.len())]);
            values[k % VALUE_COUNT] = specials[k % specials.len()];
            let s = status(k, values);
            let t_ns = 1_700_000_000_000_000_000 - k as i64 * 1_000_003;
            let mut ours = vec![];
            json_row(&mut ours, &s, t_ns);
            let mut theirs = serde_json::to_vec(&json_value(&s, t_ns)).unwrap();
            theirs.push(b'\n');
            assert_eq!(
                String::from_utf8_lossy(&ours),
                String::from_utf8_lossy(&theirs)
            );
        }
    }

    #[test]
    fn csv_rows_have_every_column_of_the_header() {
        let s = status(3, [f64::NAN; VALUE_COUNT]);
        let mut row = vec![];
        csv_row(&mut row, &s, 5);
        let row = String::from_utf8(row).unwrap();
        assert_eq!(
            row.trim_end().split(',').count(),
            CSV_HEADER.split(',').count()
        );
        assert!(
            row.starts_with("23757,1700000000000000003,5,DANGER,,"),
            "{row}"
        );
    }

    #[test]
    fn the_writer_gathers_rows_and_writes_them_all() {
        for format in [
            TimelineFormat::Csv,
            TimelineFormat::Jsonl,
            TimelineFormat::Cbor,
        ] {
            let mut w = TimelineWriter::new(Vec::new(), format);
            let mut expected = vec![];
            if format == TimelineFormat::Csv {
                expected.extend_from_slice(CSV_HEADER.as_bytes());
                expected.push(b'\n');
            }
            for k in 0..2000 {
                let s = status(k, [k as f64 / 7.0; VALUE_COUNT]);
                w.write(&s, k as i64).unwrap();
                match format {
                    TimelineFormat::Csv => csv_row(&mut expected, &s, k as i64),
                    TimelineFormat::Jsonl => json_row(&mut expected, &s, k as i64),
                    TimelineFormat::Cbor => {
                        let mut one = TimelineWriter::new(Vec::new(), format);
                        one.write(&s, k as i64).unwrap();
                        expected.extend(one.finish().unwrap());
                    }
                }
            }
            let out = w.finish().unwrap();
            assert!(out.len() > CHUNK, "{format:?}: {}", out.len());
            assert_eq!(out, expected, "{format:?}");
        }
        // Nothing written: the CSV header alone.
        let w = TimelineWriter::new(Vec::new(), TimelineFormat::Csv)
            .in_background()
            .unwrap();
        assert_eq!(w.finish().unwrap(), format!("{CSV_HEADER}\n").into_bytes());
        let w = TimelineWriter::new(Vec::new(), TimelineFormat::Csv);
        assert_eq!(w.finish().unwrap(), format!("{CSV_HEADER}\n").into_bytes());
    }

    #[test]
    fn in_background_the_same_bytes() {
        for format in [
            TimelineFormat::Csv,
            TimelineFormat::Jsonl,
            TimelineFormat::Cbor,
        ] {
            let mut direct = TimelineWriter::new(Vec::new(), format);
            let mut beside = TimelineWriter::new(Vec::new(), format)
                .in_background()
                .unwrap();
            // Several batches and a part of one.
            for k in 0..(3 * BATCH + 17) {
                let s = status(k, [k as f64 / 3.0; VALUE_COUNT]);
                direct.write(&s, k as i64).unwrap();
                beside.write(&s, k as i64).unwrap();
            }
            assert_eq!(
                beside.finish().unwrap(),
                direct.finish().unwrap(),
                "{format:?}"
            );
        }
    }

    /// Fails every write after the first `ok` bytes.
    #[derive(Debug)]
    struct Failing {
        ok: usize,
    }

    impl Write for Failing {
        fn write(&mut self, b: &[u8]) -> io::Result<usize> {
            if self.ok < b.len() {
                return Err(io::ErrorKind::BrokenPipe.into());
            }
            self.ok -= b.len();
            Ok(b.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn in_background_the_outputs_error_comes_back() {
        let mut w = TimelineWriter::new(Failing { ok: 100_000 }, TimelineFormat::Jsonl)
            .in_background()
            .unwrap();
        let mut failed = None;
        for k in 0..(20 * BATCH) {
            if let Err(e) = w.write(&status(k, [1.0; VALUE_COUNT]), 0) {
                failed = Some((k, e.kind()));
                break;
            }
        }
        let (k, kind) = failed.expect("the error reached the caller");
        assert_eq!(kind, io::ErrorKind::BrokenPipe);
        // Within a few batches of the failure (about 160 rows fit in 100 000 bytes).
        assert!(k < 5 * BATCH, "{k}");
        // And finishing a writer whose output failed at the end says so too.
        let mut w = TimelineWriter::new(Failing { ok: 10 }, TimelineFormat::Csv)
            .in_background()
            .unwrap();
        w.write(&status(1, [1.0; VALUE_COUNT]), 0).unwrap();
        assert_eq!(w.finish().unwrap_err().kind(), io::ErrorKind::BrokenPipe);
    }
}
