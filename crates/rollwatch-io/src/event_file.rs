//! Event files: one per event in the recorder's directory, written as the event goes
//! (the pre-window from the ring at its opening, then every record until `post_s` after
//! its last trigger), and read back by `rollwatch events`. The same writer serves the
//! daemon (on a thread of its own) and `rollwatch replay --offline --events DIR`.
//!
//! The file: `RWEVENT1\n`, a u32 (LE) length and a JSON header that describes itself
//! (the event's metadata and the record layout, the status's fields with their offsets),
//! then records `[u32 length][u32 CRC-32][kind u8, t_ns i64, body]`
//! (`rollwatch_core::recorder::record`). A file cut by a power loss or a SIGKILL reads up
//! to its last whole record; a torn or corrupt one is never accepted. It is fsynced at
//! least every second while the event is open, and at its end.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use rollwatch_core::recorder::events::{EventTracker, Step};
use rollwatch_core::recorder::record::{
    FRAMING, MAX_PAYLOAD, Record, Trigger, framed_t_ns, next_record,
};
use rollwatch_core::recorder::ring::Ring;

pub const MAGIC: &[u8; 9] = b"RWEVENT1\n";
/// The file name's extension; a locked event has a `NAME.lock` beside it.
pub const EXTENSION: &str = "rwev";
/// The header is refused beyond this (a hostile file).
const MAX_HEADER: usize = 1 << 20;
/// fsync at least this often while an event is open.
const SYNC_EVERY: Duration = Duration::from_secs(1);

/// The ring's size per second of `pre_s`: the default sensor set's frames and statuses
/// make 92 kB/s and its pipeline states 8.2 kB/s (docs/recorder.md); 112 KiB/s is 14 %
/// over it (6.9 MB for 60 s).
pub const DEFAULT_RING_BYTES_PER_S: usize = 112 << 10;

/// `[recorder]` settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderSettings {
    pub dir: PathBuf,
    pub pre_s: f64,
    pub post_s: f64,
    pub max_bytes: u64,
    pub max_events: usize,
    /// The ring's size: `pre_s` at this rate (the default sensor set makes ~95 kB/s).
    pub ring_bytes_per_s: usize,
}

impl RecorderSettings {
    /// The configuration's `[recorder]`, writing to `dir`.
    pub fn of(
        cfg: &rollwatch_core::daemon_settings::EventRecorderSettings,
        dir: PathBuf,
    ) -> RecorderSettings {
        RecorderSettings {
            dir,
            pre_s: cfg.pre_s,
            post_s: cfg.post_s,
            max_bytes: cfg.max_bytes,
            max_events: cfg.max_events,
            ring_bytes_per_s: DEFAULT_RING_BYTES_PER_S,
        }
    }

    pub fn ring_bytes(&self) -> usize {
        (self.pre_s * self.ring_bytes_per_s as f64).ceil() as usize
    }
}

/// What the event's header says of the daemon and the tractor.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EventMeta {
    pub tractor: String,
    pub model: String,
    /// SHA-256 of the configuration as the daemon parsed it.
    pub config_sha256: String,
    /// Each implement's envelope (name, the hash of its inputs: `rollwatch envelope`'s).
    pub envelopes: Vec<(String, String)>,
    pub version: String,
}

impl EventMeta {
    /// Of a configuration and the pipeline built for it.
    pub fn of(
        cfg: &rollwatch_core::vehicle::VehicleConfig,
        pipeline: &rollwatch_core::pipeline::Pipeline,
    ) -> EventMeta {
        use sha2::{Digest, Sha256};
        let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
        let name = |i: usize| match i {
            0 => "none".to_string(),
            i => cfg
                .implements
                .get(i - 1)
                .map_or("?".to_string(), |m| m.name.clone()),
        };
        EventMeta {
            tractor: cfg.name.clone(),
            model: cfg.model.label().to_string(),
            config_sha256: hex(&Sha256::digest(format!("{cfg:?}").as_bytes())),
            envelopes: pipeline
                .envelope_hashes()
                .into_iter()
                .map(|(i, h)| (name(i), h))
                .collect(),
            version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }
}

/// What the recorder has done (for `rollwatch status`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecorderCounters {
    pub events_written: u64,
    pub records_written: u64,
    /// Writes that failed (a full disk, a read-only directory …): the event is cut
    /// there, readable up to its last whole record.
    pub write_errors: u64,
    pub last_error: Option<String>,
    /// Events not recorded: the directory could not take them.
    pub events_lost: u64,
    /// Old events deleted to stay within `max_bytes` / `max_events`.
    pub events_deleted: u64,
    /// Events that were not deleted because every one left is locked.
    pub over_budget: bool,
    /// Events whose ring held less than `pre_s` before the trigger (a rate above the
    /// ring's sizing, or a trigger soon after the start).
    pub pre_window_short: u64,
}

struct OpenEvent {
    out: BufWriter<File>,
    path: PathBuf,
    synced: Instant,
    locked: bool,
}

/// The recorder: ring, triggers, files.
pub struct EventRecorder {
    settings: RecorderSettings,
    meta: EventMeta,
    ring: Ring,
    tracker: EventTracker,
    open: Option<OpenEvent>,
    pub counters: RecorderCounters,
    scratch: Vec<u8>,
    /// The time the ring's content is taken from at an opening: `pre_s` before it.
    pre_ns: i64,
}

impl EventRecorder {
    /// The ring is allocated here, once. The directory is made if need be (0750); an
    /// event cut before its header was whole (`NAME.part`, a kill at its opening) is
    /// removed and counted.
    pub fn new(settings: RecorderSettings, meta: EventMeta) -> EventRecorder {
        use std::os::unix::fs::DirBuilderExt;
        let _ = std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o750)
            .create(&settings.dir);
        let mut counters = RecorderCounters::default();
        for e in std::fs::read_dir(&settings.dir)
            .into_iter()
            .flatten()
            .flatten()
        {
            if e.path().extension().is_some_and(|x| x == "part")
                && std::fs::remove_file(e.path()).is_ok()
            {
                counters.events_lost += 1;
            }
        }
        EventRecorder {
            ring: Ring::new(settings.ring_bytes()),
            tracker: EventTracker::new((settings.post_s * 1e9) as i64),
            pre_ns: (settings.pre_s * 1e9) as i64,
            settings,
            meta,
            open: None,
            counters,
            scratch: vec![0; FRAMING + MAX_PAYLOAD],
        }
    }

    /// The ring's size, bytes.
    pub fn ring_bytes(&self) -> usize {
        self.ring.capacity()
    }

    pub fn is_open(&self) -> bool {
        self.open.is_some()
    }

    /// One record (a frame accepted, a status published): into the ring, into the open
    /// event, and through the triggers.
    pub fn handle(&mut self, r: &Record) {
        if let Record::Trigger(t) = r {
            // The operator's mark, handed over with the other records.
            let step = self.tracker.mark(t.t_ns, &t.text);
            self.apply(step);
            return;
        }
        self.ring.push(r);
        self.write(r);
        let step = match r {
            Record::Status { t_ns, status } => self.tracker.handle_status(*t_ns, status),
            _ => self.tracker.poll(r.t_ns()),
        };
        self.apply(step);
        self.sync_if_due();
    }

    /// The operator's mark.
    pub fn mark(&mut self, t_ns: i64, text: &str) {
        let step = self.tracker.mark(t_ns, text);
        self.apply(step);
    }

    /// The log starts again (`--loop`), or the recorder stops: the open event ends here.
    pub fn finish(&mut self) {
        if let Step::Close = self.tracker.restart() {
            self.close();
        }
        self.ring.clear();
    }

    fn apply(&mut self, step: Step) {
        match step {
            Step::None => {}
            Step::Open(t) => self.open_event(t),
            Step::Extend(t) => {
                self.lock_if(&t);
                self.write(&Record::Trigger(t));
            }
            Step::Close => self.close(),
        }
    }

    fn write(&mut self, r: &Record) {
        let Some(ev) = self.open.as_mut() else {
            return;
        };
        let n = r.encode(&mut self.scratch);
        if let Err(e) = ev.out.write_all(&self.scratch[..n]) {
            let why = format!("{}: {e}", ev.path.display());
            self.failed(why);
            return;
        }
        self.counters.records_written += 1;
    }

    fn failed(&mut self, why: String) {
        self.counters.write_errors += 1;
        self.counters.last_error = Some(why);
        // What reached the file stays readable up to its last whole record; the rest of
        // this event is lost (counted), the next one tries again.
        self.open = None;
    }

    fn sync_if_due(&mut self) {
        let due = self
            .open
            .as_ref()
            .is_some_and(|e| e.synced.elapsed() >= SYNC_EVERY);
        if due {
            self.sync();
        }
    }

    fn sync(&mut self) {
        let Some(ev) = self.open.as_mut() else {
            return;
        };
        let r = ev.out.flush().and_then(|()| ev.out.get_ref().sync_data());
        ev.synced = Instant::now();
        if let Err(e) = r {
            let why = format!("{}: {e}", ev.path.display());
            self.failed(why);
        }
    }

    fn lock_if(&mut self, t: &Trigger) {
        if let Some(ev) = self.open.as_mut() {
            if t.kind.locks() && !ev.locked {
                ev.locked = true;
                let _ = File::create(lock_path(&ev.path));
            }
        }
    }

    fn open_event(&mut self, t: Trigger) {
        self.make_room(1);
        // Locked events alone fill the budget: the disk stays bounded — a new event is
        // not written (lost, counted), but for an overturn, the one that is always kept.
        if self.counters.over_budget
            && t.kind != rollwatch_core::recorder::record::TriggerKind::Overturn
        {
            self.counters.events_lost += 1;
            self.counters.write_errors += 1;
            self.counters.last_error = Some(format!(
                "{}: locked events fill max_bytes/max_events: a {} event was not recorded (export them: rollwatch events export)",
                self.settings.dir.display(),
                t.kind.name()
            ));
            return;
        }
        let id = next_id(&self.settings.dir);
        let unix_s = t.t_ns.div_euclid(1_000_000_000);
        let path = self
            .settings
            .dir
            .join(format!("{id:06}-{unix_s}-{}.{EXTENSION}", t.kind.name()));
        // Written as NAME.part until its header and pre-window are on the disk, then
        // renamed: a kill in between leaves no event file without a whole header.
        let part = part_path(&path);
        let file = {
            use std::os::unix::fs::OpenOptionsExt;
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(0o640)
                .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
                .open(&part)
        };
        let file = match file {
            Ok(f) => f,
            Err(e) => {
                self.counters.events_lost += 1;
                self.counters.write_errors += 1;
                self.counters.last_error = Some(format!("{}: {e}", path.display()));
                return;
            }
        };
        // The minute before: what the ring holds from `pre_s` before the trigger (the
        // record that triggered it is in the ring already). A ring too small for the
        // rate holds less: the header says how much, and it is counted.
        let from = t.t_ns.saturating_sub(self.pre_ns);
        let held_from = self.ring.oldest_t_ns().map_or(t.t_ns, |o| o.max(from));
        if held_from > from {
            self.counters.pre_window_short += 1;
        }
        let pre_held_s = (t.t_ns - held_from) as f64 / 1e9;
        let header = header_json(&self.meta, &self.settings, id, &t, pre_held_s);
        let mut out = BufWriter::with_capacity(64 << 10, file);
        let r = out
            .write_all(MAGIC)
            .and_then(|()| out.write_all(&(header.len() as u32).to_le_bytes()))
            .and_then(|()| out.write_all(header.as_bytes()));
        self.open = Some(OpenEvent {
            out,
            path: path.clone(),
            synced: Instant::now(),
            locked: false,
        });
        if let Err(e) = r {
            self.failed(format!("{}: {e}", path.display()));
            self.counters.events_lost += 1;
            return;
        }
        self.counters.events_written += 1;
        let mut records = 0u64;
        // From the first record at or after `from` on, every record (a replay needs an
        // unbroken run, even where a clock stepped back), straight into the file's
        // buffer: no copy of the ring's megabytes is made.
        let mut started = false;
        let mut error = None;
        let (ring, open) = (&self.ring, &mut self.open);
        if let Some(ev) = open.as_mut() {
            ring.for_each_framed(|b| {
                started = started || framed_t_ns(b).is_some_and(|t| t >= from);
                if started && error.is_none() {
                    match ev.out.write_all(b) {
                        Ok(()) => records += 1,
                        Err(e) => error = Some(format!("{}: {e}", ev.path.display())),
                    }
                }
            });
        }
        if let Some(why) = error {
            self.failed(why);
            return;
        }
        self.counters.records_written += records;
        self.write(&Record::Trigger(t.clone()));
        self.sync();
        if self.open.is_none() {
            return;
        }
        if let Err(e) = std::fs::rename(&part, &path) {
            self.failed(format!("{}: {e}", path.display()));
            self.counters.events_lost += 1;
            return;
        }
        if let Ok(d) = File::open(&self.settings.dir) {
            let _ = d.sync_all();
        }
        if let Some(ev) = self.open.as_mut() {
            ev.path = path;
        }
        self.lock_if(&t);
    }

    fn close(&mut self) {
        self.sync();
        self.open = None;
        self.make_room(0);
    }

    /// Within `max_bytes` and `max_events` (with room for `new` more): the oldest
    /// unlocked events go first; the open one never.
    fn make_room(&mut self, new: usize) {
        let mut events = list(&self.settings.dir);
        let open = self.open.as_ref().map(|e| e.path.clone());
        let mut total: u64 = events.iter().map(|e| e.bytes).sum();
        let mut count = events.len() + new;
        let max_events = self.settings.max_events.max(1);
        self.counters.over_budget = false;
        events.sort_by_key(|e| e.id);
        for e in &events {
            if total <= self.settings.max_bytes && count <= max_events {
                break;
            }
            if e.locked || Some(&e.path) == open.as_ref() {
                continue;
            }
            if std::fs::remove_file(&e.path).is_ok() {
                total -= e.bytes;
                count -= 1;
                self.counters.events_deleted += 1;
            }
        }
        if total > self.settings.max_bytes || count > max_events {
            self.counters.over_budget = true;
        }
    }
}

fn part_path(p: &Path) -> PathBuf {
    let mut s = p.as_os_str().to_owned();
    s.push(".part");
    PathBuf::from(s)
}

fn lock_path(p: &Path) -> PathBuf {
    let mut s = p.as_os_str().to_owned();
    s.push(".lock");
    PathBuf::from(s)
}

fn header_json(
    meta: &EventMeta,
    s: &RecorderSettings,
    id: u64,
    t: &Trigger,
    pre_held_s: f64,
) -> String {
    let layout: Vec<serde_json::Value> = rollwatch_core::status::layout()
        .into_iter()
        .map(|(n, o, z)| serde_json::json!([n, o, z]))
        .collect();
    serde_json::json!({
        "format": "rollwatch event 1",
        "id": id,
        "meta": meta,
        "opened_by": t.kind.name(),
        "opened_t_ns": t.t_ns,
        "opened_unix_ns_wall": crate::clock::wall_ns(),
        "opened_mono_ns": crate::clock::monotonic_ns(),
        "pre_s": s.pre_s,
        "pre_held_s": pre_held_s,
        "post_s": s.post_s,
        "records": "[u32 LE length][u32 LE CRC-32 (IEEE) of the payload][payload]; payload: kind u8, t_ns i64 LE, body",
        "kinds": {
            "1": "frame: id u32 LE, flags u8 (bit 0 extended, bits 1-2: 0 data, 1 remote, 2 error), len u8, data 8 bytes",
            "2": format!("status: {} v{} as C lays it out (little endian), {} bytes", rollwatch_core::status::STATUS_TYPE_NAME, rollwatch_core::status::STATUS_VERSION, core::mem::size_of::<rollwatch_core::status::StabilityStatus>()),
            "3": "trigger: kind u8 (1 danger, 2 fault_while_moving, 3 overturn, 4 mark), text length u8, text UTF-8",
        },
        "status_layout": layout,
    })
    .to_string()
}

/// Where the daemon writes its event files: `[recorder] dir`, else `events` in the state
/// directory (`[daemon] state_dir`, else `state_directory`: the daemon's and the tool's
/// is systemd's $STATE_DIRECTORY, [`daemon_state_directory`]); `None`: nowhere.
pub fn events_dir(
    settings: &rollwatch_core::daemon_settings::DaemonSettings,
    state_directory: Option<PathBuf>,
) -> Option<PathBuf> {
    settings.recorder.dir.clone().or_else(|| {
        settings
            .state_dir
            .clone()
            .or(state_directory)
            .map(|d| d.join("events"))
    })
}

/// The daemon's state directory as systemd gives it to the daemon's unit (and to a tool
/// run in it): $STATE_DIRECTORY. Another unit (the fleet link) has its own.
pub fn daemon_state_directory() -> Option<PathBuf> {
    std::env::var_os("STATE_DIRECTORY").map(PathBuf::from)
}

/// One event file as listed.
#[derive(Debug, Clone, PartialEq)]
pub struct Listed {
    pub id: u64,
    pub path: PathBuf,
    pub bytes: u64,
    pub locked: bool,
}

/// The event files of `dir`, by id.
pub fn list(dir: &Path) -> Vec<Listed> {
    let mut out: Vec<Listed> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let path = e.path();
            if path.extension()? != EXTENSION {
                return None;
            }
            let id = path
                .file_name()?
                .to_str()?
                .split('-')
                .next()?
                .parse()
                .ok()?;
            Some(Listed {
                id,
                bytes: e.metadata().ok()?.len(),
                locked: lock_path(&path).exists(),
                path,
            })
        })
        .collect();
    out.sort_by_key(|e| e.id);
    out
}

fn next_id(dir: &Path) -> u64 {
    list(dir).last().map_or(1, |e| e.id + 1)
}

/// An event file read back.
#[derive(Debug, Clone)]
pub struct EventFile {
    pub header: serde_json::Value,
    pub records: Vec<Record>,
    /// Bytes after the last whole record (a cut or a corrupt record): not read.
    pub trailing_bytes: usize,
}

/// Reads an event file: its header and every whole record up to the first torn or
/// corrupt one. `Err` names what is wrong when it is not an event file at all.
pub fn read(path: &Path) -> Result<EventFile, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    parse(&bytes, &path.display().to_string())
}

/// [`read`] of bytes that came another way (the fleet's `events/<id>`); `name` is what
/// an error calls them.
pub fn parse(bytes: &[u8], name: &str) -> Result<EventFile, String> {
    let rest = bytes
        .strip_prefix(MAGIC.as_slice())
        .ok_or_else(|| format!("{name}: not a rollwatch event file (no RWEVENT1 header)"))?;
    let len = rest
        .get(..4)
        .map(|b| u32::from_le_bytes(b.try_into().unwrap()) as usize)
        .ok_or_else(|| format!("{name}: cut in its header"))?;
    if len > MAX_HEADER {
        return Err(format!(
            "{name}: a header of {len} bytes: not an event file"
        ));
    }
    let text = rest
        .get(4..4 + len)
        .ok_or_else(|| format!("{name}: cut in its header"))?;
    let header: serde_json::Value =
        serde_json::from_slice(text).map_err(|e| format!("{name}: its header is not JSON: {e}"))?;
    let mut at = 4 + len;
    let mut records = Vec::new();
    while let Some((r, n)) = next_record(&rest[at..]) {
        records.push(r);
        at += n;
    }
    Ok(EventFile {
        header,
        records,
        trailing_bytes: rest.len() - at,
    })
}

/// One status of an event as drawn: (t_s from the event's first record, β, β_eff, β1,
/// margin1, level).
pub type EventRow = (f64, f64, f64, f64, f64, u8);

/// An event's time series, as `rollwatch events plot` and the office's web page draw
/// them.
#[derive(Debug, Clone, Default)]
pub struct EventSeries {
    pub title: String,
    pub rows: Vec<EventRow>,
    /// (t_s, what): every trigger and every input that is not a frame.
    pub triggers: Vec<(f64, String)>,
}

impl EventSeries {
    /// The series of event `id` as read.
    pub fn of(id: u64, ev: &EventFile) -> EventSeries {
        let t0 = ev.records.first().map_or(0, Record::t_ns);
        let s = |t: i64| (t - t0) as f64 / 1e9;
        let mut series = EventSeries {
            title: format!(
                "Event {id} — {} — opened by {}",
                ev.header["meta"]["tractor"].as_str().unwrap_or("?"),
                ev.header["opened_by"].as_str().unwrap_or("?")
            ),
            ..Default::default()
        };
        for r in &ev.records {
            match r {
                Record::Status { t_ns, status: st } => series.rows.push((
                    s(*t_ns),
                    st.beta_deg,
                    st.beta_eff_deg,
                    st.beta1_deg,
                    st.margin1_deg,
                    st.level,
                )),
                Record::Trigger(t) => series.triggers.push((s(t.t_ns), t.kind.name().to_string())),
                Record::Input { t_ns, input } => {
                    series.triggers.push((s(*t_ns), input.name().to_string()))
                }
                Record::Frame(_) | Record::State { .. } => {}
            }
        }
        series
    }
}

/// Unlocks an exported event (its DANGER or overturn lock), so it may be deleted to
/// make room.
pub fn unlock(path: &Path) -> std::io::Result<()> {
    match std::fs::remove_file(lock_path(path)) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        r => r,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollwatch_core::can::frame::Frame;
    use rollwatch_core::monitor::{Level, Monitor};
    use rollwatch_core::status::StabilityStatus;

    fn status(level: Level) -> StabilityStatus {
        let mut a = Monitor::blind_assessment();
        a.level = level;
        a.speed_mps = 1.0;
        StabilityStatus::from_assessment(&a, rollwatch_core::vehicle::ModelKind::B, 0, 0, 0, 0, 0)
    }

    fn settings(dir: &Path) -> RecorderSettings {
        RecorderSettings {
            dir: dir.to_path_buf(),
            pre_s: 2.0,
            post_s: 1.0,
            max_bytes: 200_000,
            max_events: 3,
            ring_bytes_per_s: 30_000,
        }
    }

    /// 100 Hz of one frame and one status from `t0_s`, levels by `level(t)`, for `s`
    /// seconds.
    fn drive(r: &mut EventRecorder, t0_s: f64, s: f64, level: impl Fn(f64) -> Level) {
        for k in 0..(s * 100.0) as i64 {
            let t = (t0_s * 1e9) as i64 + k * 10_000_000;
            let f = Frame::data(0x0CF0_29E2, true, &[k as u8; 8], t).unwrap();
            r.handle(&Record::Frame(f));
            r.handle(&Record::Status {
                t_ns: t,
                status: status(level(t as f64 / 1e9)),
            });
        }
    }

    #[test]
    fn an_event_holds_the_seconds_before_its_trigger_and_after_its_last() {
        let d = std::env::temp_dir().join(format!("rw-evf-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let mut r = EventRecorder::new(settings(&d), EventMeta::default());
        drive(&mut r, 0.0, 10.0, |t| {
            if (5.0..5.5).contains(&t) {
                Level::Danger
            } else {
                Level::Ok
            }
        });
        r.finish();
        let l = list(&d);
        assert_eq!(l.len(), 1);
        assert!(l[0].locked, "a DANGER event is locked");
        let ev = read(&l[0].path).unwrap();
        assert_eq!(ev.trailing_bytes, 0);
        assert_eq!(ev.header["opened_by"], "danger");
        assert_eq!(ev.header["pre_held_s"], 2.0);
        assert_eq!(r.counters.pre_window_short, 0);
        let ts: Vec<i64> = ev.records.iter().map(Record::t_ns).collect();
        // From 2 s before the trigger (5 s) to 1 s after the last one (still 5 s).
        assert_eq!(*ts.first().unwrap(), 3_000_000_000);
        assert!(*ts.last().unwrap() >= 6_000_000_000 && *ts.last().unwrap() < 6_100_000_000);
        assert!(ts.windows(2).all(|w| w[1] >= w[0]));
        // Cut anywhere: whole records up to the cut, never a torn one.
        let bytes = std::fs::read(&l[0].path).unwrap();
        for cut in [bytes.len() - 1, bytes.len() - 200, bytes.len() / 2] {
            let p = d.join("cut.rwev.x");
            std::fs::write(&p, &bytes[..cut]).unwrap();
            let c = read(&p).unwrap();
            assert!(c.records.len() < ev.records.len());
            // The same records (NaN != NaN: compared by time and kind).
            let key = |r: &Record| (r.t_ns(), std::mem::discriminant(r));
            let got: Vec<_> = c.records.iter().map(key).collect();
            let want: Vec<_> = ev.records[..c.records.len()].iter().map(key).collect();
            assert!(got == want, "cut at {cut}");
        }
        // A hostile file: named, not read.
        std::fs::write(d.join("x.rwev"), b"RWEVENT1\n\xff\xff\xff\xff").unwrap();
        assert!(
            read(&d.join("x.rwev"))
                .unwrap_err()
                .contains("not an event file")
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn old_unlocked_events_make_room_and_locked_ones_stay() {
        let d = std::env::temp_dir().join(format!("rw-evb-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let mut r = EventRecorder::new(settings(&d), EventMeta::default());
        // Five marks 5 s apart, one DANGER among them.
        for k in 0..5 {
            let t0 = k as f64 * 5.0;
            drive(&mut r, t0, 1.0, |_| Level::Ok);
            r.mark(((t0 + 1.0) * 1e9) as i64, "note");
            drive(&mut r, t0 + 1.0, 4.0, |t| {
                if k == 1 && t > t0 + 1.5 {
                    Level::Danger
                } else {
                    Level::Ok
                }
            });
        }
        r.finish();
        let l = list(&d);
        assert!(l.len() <= 3, "{l:?}");
        // The DANGER one (the second) is kept; the oldest unlocked went first.
        assert!(l.iter().any(|e| e.id == 2 && e.locked), "{l:?}");
        assert!(!l.iter().any(|e| e.id == 1), "{l:?}");
        assert!(r.counters.events_deleted >= 2);
        // Locked events alone over the budget: the next event is not written (the disk
        // stays bounded), counted; an overturn still is.
        let mut tight = settings(&d);
        tight.max_events = 1;
        let mut r = EventRecorder::new(tight, EventMeta::default());
        drive(&mut r, 100.0, 2.0, |_| Level::Ok);
        r.mark(101_000_000_000, "over budget");
        r.finish();
        // The unlocked ones made room; the locked one alone fills the budget.
        let l = list(&d);
        assert!(l.len() == 1 && l[0].locked, "{l:?}");
        assert_eq!(r.counters.events_lost, 1);
        let overturned = rollwatch_core::status::daemon_flags::OVERTURNED;
        for k in 0..200 {
            let mut s = status(Level::Danger);
            s.flags = overturned;
            r.handle(&Record::Status {
                t_ns: 200_000_000_000 + k * 10_000_000,
                status: s,
            });
        }
        r.finish();
        assert_eq!(list(&d).len(), 2, "the overturn is kept");
        unlock(&l.iter().find(|e| e.id == 2).unwrap().path).unwrap();
        assert!(
            list(&d).iter().any(|e| e.id == 2 && !e.locked),
            "exported: unlocked"
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
