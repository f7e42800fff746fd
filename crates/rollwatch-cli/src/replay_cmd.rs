//! `rollwatch replay`: a candump log offline through the daemon's core, or onto a (v)CAN
//! interface with its recorded timing.

use std::collections::HashMap;
use std::io::{IsTerminal, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use rollwatch_io::can::candump::{BadRun, LogReader, Record};
use rollwatch_io::can::socket::CanSender;
use rollwatch_io::replay::{ReplayError, pipeline_for};
use rollwatch_io::simulate::Scenario;

use crate::Failure;
use rollwatch_core::vehicle::VehicleConfig;
use rollwatch_io::exit;
use rollwatch_io::timeline::{TimelineFormat, TimelineWriter};

/// The log (`-`: standard input) and its length when known. A `BufReader` of its own
/// type, so that reading a line is inlined; only refills go through the `dyn Read`.
fn open(log: &Path) -> Result<(std::io::BufReader<Counting>, u64), String> {
    let (inner, len): (Box<dyn std::io::Read>, u64) = if log.as_os_str() == "-" {
        (Box::new(std::io::stdin()), 0)
    } else {
        let f = std::fs::File::open(log).map_err(|e| format!("{}: {e}", log.display()))?;
        let len = f.metadata().map(|m| m.len()).unwrap_or(0);
        (Box::new(f), len)
    };
    let input = Counting {
        inner,
        bar: None,
        n: 0,
    };
    Ok((std::io::BufReader::with_capacity(1 << 16, input), len))
}

/// Counts bytes read, for the progress bar.
struct Counting {
    inner: Box<dyn std::io::Read>,
    bar: Option<indicatif::ProgressBar>,
    n: u64,
}

impl std::io::Read for Counting {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let k = self.inner.read(buf)?;
        self.n += k as u64;
        if let Some(b) = &self.bar {
            b.set_position(self.n);
        }
        Ok(k)
    }
}

/// Where the offline timeline goes, in which format.
struct TimelineSink {
    format: TimelineFormat,
    /// Unbuffered: the [`TimelineWriter`] gathers its rows itself, on a thread of its own.
    out: Box<dyn Write + Send>,
    /// For messages: the path or "standard output".
    name: String,
    /// The file the output replaces, being deleted.
    _discard: Option<Discard>,
}

/// `--format` when given, else the file's extension (.csv, .jsonl, .cbor), else CSV
/// (`-`, /dev/null, a name without one).
fn timeline_sink(
    out: Option<&Path>,
    format: Option<TimelineFormat>,
) -> Result<TimelineSink, String> {
    let named = out.filter(|p| p.as_os_str() != "-");
    let format = match (format, named.and_then(|p| p.extension())) {
        (Some(f), _) => f,
        (None, None) => TimelineFormat::Csv,
        (None, Some(_)) => {
            let p = named.unwrap_or(Path::new(""));
            TimelineFormat::of_path(p).ok_or_else(|| {
                format!(
                    "{}: --out must end in .csv, .jsonl or .cbor, or give --format",
                    p.display()
                )
            })?
        }
    };
    Ok(match named {
        None => TimelineSink {
            format,
            out: Box::new(std::io::stdout()),
            name: "standard output".into(),
            _discard: None,
        },
        Some(p) => {
            let (file, discard) =
                create_replacing(p).map_err(|e| format!("{}: {e}", p.display()))?;
            TimelineSink {
                format,
                out: Box::new(file),
                name: p.display().to_string(),
                _discard: discard,
            }
        }
    })
}

/// The previous file at an output's path, being deleted on a thread of its own; waited
/// for when dropped, so that none is left behind however the replay ends.
struct Discard(Option<std::thread::JoinHandle<()>>);

impl Drop for Discard {
    fn drop(&mut self) {
        if let Some(h) = self.0.take() {
            let _ = h.join();
        }
    }
}

/// `File::create(path)`, except that a previous timeline there (a regular file of ours,
/// with no other link) is renamed aside and deleted on a thread of its own: truncating
/// a 200 MB file in place blocks for 0.1–0.15 s on ext4 (its blocks are discarded), a
/// third of a whole replay. What a reader sees is the same as with truncation: the path
/// holds the new, growing timeline from the start; its permissions are the old file's.
/// Anything else (a symlink, a device like /dev/null, a file of another user, a folder
/// we may not write in) is opened and truncated as usual.
fn create_replacing(path: &Path) -> std::io::Result<(std::fs::File, Option<Discard>)> {
    use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
    let old = std::fs::symlink_metadata(path).ok().filter(|m| {
        // SAFETY: geteuid has no preconditions.
        m.file_type().is_file() && m.nlink() == 1 && m.uid() == unsafe { libc::geteuid() }
    });
    if let Some(m) = old {
        let mut aside = path.as_os_str().to_owned();
        aside.push(format!(".rollwatch-old-{}", std::process::id()));
        let aside = std::path::PathBuf::from(aside);
        if std::fs::rename(path, &aside).is_ok() {
            let mode = m.permissions().mode() & 0o7777;
            let created = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(mode)
                .open(path);
            let file = match created {
                Ok(f) => f,
                Err(e) => {
                    // Put the old file back: nothing changed.
                    let _ = std::fs::rename(&aside, path);
                    return Err(e);
                }
            };
            // The umask may have narrowed the mode: the old file's, exactly.
            let _ = file.set_permissions(std::fs::Permissions::from_mode(mode));
            let discard = std::thread::Builder::new().name("discard".into()).spawn({
                let aside = aside.clone();
                move || {
                    let _ = std::fs::remove_file(aside);
                }
            });
            return Ok(match discard {
                Ok(h) => (file, Some(Discard(Some(h)))),
                Err(_) => {
                    let _ = std::fs::remove_file(aside);
                    (file, None)
                }
            });
        }
    }
    Ok((std::fs::File::create(path)?, None))
}

/// The scenario a log comes with (`X.toml` beside `X.log`), if any, read once for both
/// what it says of the vehicle and of the implement.
fn scenario_beside(log: &Path) -> Option<(Scenario, std::path::PathBuf)> {
    let sc_path = log.with_extension("toml");
    if log.as_os_str() == "-" || !sc_path.is_file() {
        return None;
    }
    Scenario::load(&sc_path).ok().map(|sc| (sc, sc_path))
}

/// The configuration a log is judged against, and its name for the summary: `--config`;
/// else the vehicle of the scenario the log comes with (its `config`); else the usual
/// search (`$ROLLWATCH_CONFIG`, the system's, the built-in paper tractor).
fn replay_config(
    flag: Option<&Path>,
    beside: Option<&(Scenario, std::path::PathBuf)>,
) -> Result<(VehicleConfig, String), Failure> {
    use rollwatch_io::builtin_scenarios::{
        ScenarioOrigin, ScenarioVehicle, load_vehicle, vehicle_of,
    };
    if let (None, Some((sc, sc_path))) = (flag, beside) {
        let v = vehicle_of(sc, &ScenarioOrigin::File(sc_path.clone()));
        if v != ScenarioVehicle::PaperTractor {
            let cfg = load_vehicle(&v).map_err(|e| Failure::new(exit::CONFIG, e.to_string()))?;
            return Ok((
                cfg,
                format!("{} (the vehicle of {})", v.describe(), sc_path.display()),
            ));
        }
    }
    crate::failure::load_named_config(flag)
}

/// `replay --offline`: the log judged against `config` (or what [`replay_config`] finds).
pub fn offline(
    config: Option<&Path>,
    log: &Path,
    out: Option<&Path>,
    format: Option<TimelineFormat>,
    implement: Option<&str>,
    events: Option<&Path>,
    plot: Option<&Path>,
) -> Result<(), Failure> {
    // A chart that cannot be written is said before any work.
    if let Some(p) = plot {
        crate::plot::chart_format(p).map_err(|e| Failure::new(2, e.to_string()))?;
    }
    let beside = scenario_beside(log);
    let (cfg, judged_by) = replay_config(config, beside.as_ref())?;
    let cfg = &cfg;
    let (mut input, len) = open(log)?;
    let bar = (std::io::stderr().is_terminal() && len > 8 << 20).then(|| {
        let b = indicatif::ProgressBar::new(len);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {bytes}/{total_bytes} {bytes_per_sec} eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    input.get_mut().bar = bar.clone();
    // The implement: --implement, else the scenario's the log comes with, else the
    // configuration's.
    let from_scenario = beside
        .as_ref()
        .filter(|_| implement.is_none())
        .map(|(sc, p)| {
            (
                sc.scenario
                    .implement
                    .clone()
                    .unwrap_or_else(|| "none".into()),
                p,
            )
        });
    let (implement, why) = match (implement, &from_scenario) {
        (Some(i), _) => (Some(i), "--implement".to_string()),
        (None, Some((i, p))) => (Some(i.as_str()), format!("from {}", p.display())),
        (None, None) => (
            cfg.active_implement.as_deref(),
            "the configuration's".to_string(),
        ),
    };
    let mut pipeline = pipeline_for(cfg, implement)?;
    // `--events DIR`: the daemon's event recorder, fed the same frames and statuses.
    let recorder_cell = std::cell::RefCell::new(events.map(|dir| {
        rollwatch_io::event_file::EventRecorder::new(
            rollwatch_io::event_file::RecorderSettings::of(&cfg.daemon.recorder, dir.to_path_buf()),
            rollwatch_io::event_file::EventMeta::of(cfg, &pipeline),
        )
    }));
    // `_discard` lives to the end: the file replaced is gone when the replay returns.
    let TimelineSink {
        format,
        out: sink,
        name: sink_name,
        _discard,
    } = timeline_sink(out, format)?;
    let mut w = TimelineWriter::new(sink, format)
        .with_implement_names(rollwatch_io::timeline::ImplementNames::of(cfg))
        .in_background()
        .map_err(|e| format!("cannot start the writing thread: {e}"))?;
    let started = Instant::now();
    let mut shown = 0;
    let name = log.display().to_string();
    let mut chart = plot.map(|_| ReplayChart::new(rollwatch_io::timeline::ImplementNames::of(cfg)));
    // An error of the output is the output's, not the log's.
    let mut sink_error: Option<std::io::Error> = None;
    use rollwatch_core::recorder::record::Record as EventRecord;
    // The pipeline's state once a second, as the daemon keeps it.
    let mut state_clock = rollwatch_core::recorder::state_clock::StateClock::default();
    let result = rollwatch_io::replay::replay_observed(
        &mut pipeline,
        input,
        |f| {
            if let Some(r) = recorder_cell.borrow_mut().as_mut() {
                r.handle(&EventRecord::Frame(*f));
            }
        },
        |o, t| {
            if let Some(r) = recorder_cell.borrow_mut().as_mut() {
                r.handle(&EventRecord::Status {
                    t_ns: t,
                    status: o.status,
                });
            }
            if let Some(c) = chart.as_mut() {
                c.add(&o.status, t);
            }
            w.write(&o.status, t).map_err(|e| {
                let kind = e.kind();
                sink_error = Some(e);
                std::io::Error::from(kind)
            })
        },
        |o, pipeline| {
            if let Some(r) = recorder_cell.borrow_mut().as_mut() {
                if state_clock.due(o.t_ns) {
                    r.handle(&EventRecord::State {
                        t_ns: o.t_ns,
                        cbor: pipeline.snapshot().to_cbor(),
                    });
                }
            }
        },
        |line, reason| {
            if shown < 20 {
                eprintln!("rollwatch: {name}:{line}: skipped: {reason}");
            }
            shown += 1;
        },
    );
    let finished = match result {
        Ok(sum) => w.finish().map(|_| sum),
        Err(e) => match (sink_error.take(), e) {
            (Some(s), _) => Err(s),
            (None, ReplayError::NotALog(n)) => {
                return Err(Failure::new(exit::DATA_ERROR, format!("{name}: {n}")));
            }
            (None, e) => return Err(format!("{name}: {e}").into()),
        },
    };
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let sum = match finished {
        Ok(sum) => sum,
        // The reader of our output has seen enough (`| head`): end quietly, as cat does.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
        Err(e) => return Err(format!("{sink_name}: {e}").into()),
    };
    if let (Some(mut r), Some(dir)) = (recorder_cell.into_inner(), events) {
        r.finish();
        let c = &r.counters;
        eprintln!(
            "rollwatch: {} events → {} ({} write errors, {} deleted to make room)",
            c.events_written,
            dir.display(),
            c.write_errors,
            c.events_deleted
        );
    }
    if let (Some(c), Some(path)) = (chart, plot) {
        let title = format!(
            "Replay of {} — {} — model {}",
            log.display(),
            implement.map_or("no implement".to_string(), |i| format!("implement {i}")),
            cfg.model.label()
        );
        crate::plot::write_event_chart(&c.series(title), path)
            .map_err(|e| Failure::new(1, e.to_string()))?;
        eprintln!("rollwatch: chart written to {}", path.display());
    }
    let secs = started.elapsed().as_secs_f64();
    eprintln!(
        "rollwatch: {} frames ({} bad lines) → {} statuses + {} heartbeats in {:.3} s ({:.2} M frames/s)",
        sum.frames,
        sum.bad_lines,
        sum.statuses,
        sum.heartbeats,
        secs,
        sum.frames as f64 / secs / 1e6,
    );
    eprintln!(
        "rollwatch: judged against {judged_by}: implement {} ({why}), model {}; {}",
        implement.unwrap_or("none"),
        cfg.model.label(),
        sum.levels_text()
    );
    Ok(())
}

/// What `replay --plot` draws, gathered as the statuses come: the series of the event
/// chart (`rollwatch events plot` draws the same), each change of level, implement and
/// flags as a named mark. At most [`ReplayChart::MAX_ROWS`] rows: a long log is thinned
/// evenly (a change is always kept).
struct ReplayChart {
    rows: Vec<rollwatch_io::event_file::EventRow>,
    marks: Vec<(f64, String)>,
    t0_ns: Option<i64>,
    last: Option<(u8, u8, u32)>,
    names: rollwatch_io::timeline::ImplementNames,
    seen: u64,
}

impl ReplayChart {
    const MAX_ROWS: usize = 20_000;

    fn new(names: rollwatch_io::timeline::ImplementNames) -> ReplayChart {
        ReplayChart {
            rows: Vec::new(),
            marks: Vec::new(),
            t0_ns: None,
            last: None,
            names,
            seen: 0,
        }
    }

    fn add(&mut self, s: &rollwatch_core::status::StabilityStatus, t_ns: i64) {
        let t_s = (t_ns - *self.t0_ns.get_or_insert(t_ns)) as f64 * 1e-9;
        let now = (
            s.level,
            s.implement,
            s.flags & !rollwatch_core::status::daemon_flags::HEARTBEAT,
        );
        let changed = self.last != Some(now);
        if changed {
            let (was_level, was_implement, was_flags) = self.last.unwrap_or((u8::MAX, u8::MAX, 0));
            if s.level != was_level {
                self.marks.push((t_s, s.level().name().to_string()));
            }
            if s.implement != was_implement {
                let name = self
                    .names
                    .name_of(s)
                    .map_or_else(|| format!("#{}", s.implement), str::to_string);
                self.marks.push((t_s, format!("implement {name}")));
            }
            let added = now.2 & !was_flags;
            for w in rollwatch_core::status::flag_words(added) {
                self.marks.push((t_s, format!("+{w}")));
            }
            let gone = was_flags & !now.2;
            for w in rollwatch_core::status::flag_words(gone) {
                self.marks.push((t_s, format!("−{w}")));
            }
            self.last = Some(now);
        }
        self.seen += 1;
        // Thinning: halve what is kept each time the rows fill up.
        let keep_every = (self.seen as usize / Self::MAX_ROWS)
            .next_power_of_two()
            .max(1) as u64;
        if changed || self.seen % keep_every == 0 {
            if self.rows.len() >= Self::MAX_ROWS {
                let mut i = 0;
                self.rows.retain(|_| {
                    i += 1;
                    i % 2 == 0
                });
            }
            self.rows.push((
                t_s,
                s.beta_deg,
                s.beta_eff_deg,
                s.beta1_deg,
                s.margin1_deg,
                s.level,
            ));
        }
    }

    fn series(self, title: String) -> rollwatch_io::event_file::EventSeries {
        rollwatch_io::event_file::EventSeries {
            title,
            rows: self.rows,
            triggers: self.marks,
        }
    }
}

/// The bus's silence between two loops of `--onto --loop`: longer than the estimator's
/// 2 s window for differentiating speed, so nothing spans the break.
pub const LOOP_PAUSE: Duration = Duration::from_millis(2500);

pub fn onto(
    log: &Path,
    iface: &str,
    speed: f64,
    looping: bool,
    maps: &[String],
) -> Result<(), Failure> {
    rollwatch_io::stop_signal::install_signal_handlers();
    let mut map: HashMap<String, String> = HashMap::new();
    for m in maps {
        let (from, to) = m
            .split_once('=')
            .ok_or_else(|| format!("--map {m}: expected FROM=TO, e.g. can0=vcan0"))?;
        map.insert(from.to_string(), to.to_string());
    }
    // The sockets the log's frames go to, opened before the clock starts: opening one at
    // the first frame made every frame after it late by the opening's time.
    let mut senders: HashMap<String, CanSender> = HashMap::new();
    let known_targets: Vec<&str> = if map.is_empty() {
        vec![iface]
    } else {
        map.values().map(String::as_str).collect()
    };
    for target in known_targets {
        if !senders.contains_key(target) {
            let s = CanSender::open(target).map_err(|e| format!("{target}: {e}"))?;
            senders.insert(target.to_string(), s);
        }
    }
    let mut sent = 0u64;
    let mut late_max = Duration::ZERO;
    // Where in the log the latest frame was (s from the log's first frame).
    let mut late_max_at_s = 0.0;
    let mut late_sum = Duration::ZERO;
    let started = Instant::now();
    'outer: loop {
        let (input, _) = open(log)?;
        let mut reader = LogReader::new(input);
        let mut t0: Option<(i64, Instant)> = None;
        let mut bad_run = BadRun::default();
        let mut shown = 0;
        while let Some(rec) = reader.next_record() {
            if rollwatch_io::stop_signal::stop_requested() {
                break 'outer;
            }
            let lf = match rec.map_err(|e| format!("{}: {e}", log.display()))? {
                Ok(Record::Frame(lf)) => lf,
                Ok(_) => continue,
                Err(e) => {
                    if shown < 20 {
                        eprintln!(
                            "rollwatch: {}:{}: skipped: {}",
                            log.display(),
                            e.line,
                            e.reason
                        );
                    }
                    shown += 1;
                    bad_run.bad(e).map_err(|n| {
                        Failure::new(exit::DATA_ERROR, format!("{}: {n}", log.display()))
                    })?;
                    continue;
                }
            };
            bad_run.good();
            if lf.frame.kind == rollwatch_core::can::frame::FrameKind::Error {
                continue;
            }
            // The clock starts once the first frame is on the bus (below): the log's
            // timing is kept from there, not from before the first send's own cost.
            if let (Some((lt0, w0)), true) = (t0, speed > 0.0) {
                // Absolute deadlines from the start: no drift accumulates.
                let due = w0
                    + Duration::from_secs_f64((lf.frame.t_ns - lt0).max(0) as f64 * 1e-9 / speed);
                let now = Instant::now();
                if due > now {
                    std::thread::sleep(due - now);
                }
                let late = Instant::now().saturating_duration_since(due);
                if late > late_max {
                    late_max = late;
                    late_max_at_s = (lf.frame.t_ns - lt0) as f64 * 1e-9;
                }
                late_sum += late;
            }
            // Without --map everything goes to IFACE; with it, an unmapped interface's
            // frames go to the interface of that name.
            let target = if map.is_empty() {
                iface
            } else {
                map.get(lf.iface.as_str())
                    .map_or(lf.iface.as_str(), String::as_str)
            };
            if !senders.contains_key(target) {
                let s = CanSender::open(target).map_err(|e| format!("{target}: {e}"))?;
                senders.insert(target.to_string(), s);
            }
            senders[target]
                .send(&lf.frame)
                .map_err(|e| format!("{target}: send: {e}"))?;
            t0.get_or_insert((lf.frame.t_ns, Instant::now()));
            sent += 1;
        }
        if !looping {
            break;
        }
        // The log's end is not its start: a silence between the loops, so a monitor
        // listening on the bus sees a dropout, not the end's speed and heading jumping
        // to the start's (a brake and a turn that never happened).
        let pause_end = Instant::now() + LOOP_PAUSE;
        while Instant::now() < pause_end && !rollwatch_io::stop_signal::stop_requested() {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let mut err = std::io::stderr().lock();
    let _ = writeln!(
        err,
        "rollwatch: {sent} frames sent in {:.3} s{}; timing error: mean {:.1} µs, max {:.1} µs (at {:.3} s of the log)",
        started.elapsed().as_secs_f64(),
        if rollwatch_io::stop_signal::stop_requested() {
            " (stopped)"
        } else {
            ""
        },
        if sent > 0 {
            late_sum.as_secs_f64() * 1e6 / sent as f64
        } else {
            0.0
        },
        late_max.as_secs_f64() * 1e6,
        late_max_at_s
    );
    Ok(())
}
