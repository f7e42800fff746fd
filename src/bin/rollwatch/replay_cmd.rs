//! `rollwatch replay`: a candump log offline through the daemon's core, or onto a (v)CAN
//! interface with its recorded timing.

use std::collections::HashMap;
use std::io::{BufRead, IsTerminal, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rollwatch::can::candump::{LogReader, Record};
use rollwatch::can::socket::CanSender;
use rollwatch::replay::{TimelineFormat, TimelineWriter, pipeline_for, replay};
use rollwatch::vehicle::VehicleConfig;

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

fn open(log: &Path) -> Result<(Box<dyn BufRead>, u64), String> {
    if log.as_os_str() == "-" {
        return Ok((Box::new(std::io::BufReader::new(std::io::stdin())), 0));
    }
    let f = std::fs::File::open(log).map_err(|e| format!("{}: {e}", log.display()))?;
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    Ok((Box::new(std::io::BufReader::with_capacity(1 << 16, f)), len))
}

/// Counts bytes read, for the progress bar.
struct Counting<R> {
    inner: R,
    bar: Option<indicatif::ProgressBar>,
    n: u64,
}

impl<R: std::io::Read> std::io::Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let k = self.inner.read(buf)?;
        self.n += k as u64;
        if let Some(b) = &self.bar {
            if self.n & 0xFFFFF < k as u64 {
                b.set_position(self.n);
            }
        }
        Ok(k)
    }
}

impl<R: BufRead> BufRead for Counting<R> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        self.inner.fill_buf()
    }
    fn consume(&mut self, amt: usize) {
        self.n += amt as u64;
        if let Some(b) = &self.bar {
            if self.n & 0xFFFFF < amt as u64 {
                b.set_position(self.n);
            }
        }
        self.inner.consume(amt)
    }
}

/// Where the offline timeline goes and in which format: `--format` when given, else the
/// file's extension (.csv, .jsonl, .cbor), else CSV (`-`, /dev/null, a name without one).
fn timeline_sink(
    out: Option<&Path>,
    format: Option<TimelineFormat>,
) -> Result<(TimelineFormat, Box<dyn Write>, String), String> {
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
        None => (
            format,
            Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
            "standard output".into(),
        ),
        Some(p) => {
            let file = std::fs::File::create(p).map_err(|e| format!("{}: {e}", p.display()))?;
            (
                format,
                Box::new(std::io::BufWriter::with_capacity(1 << 16, file)),
                p.display().to_string(),
            )
        }
    })
}

/// The implement of the scenario a log comes with (`X.toml` beside `X.log`), if any.
fn scenario_implement(log: &Path) -> Option<(String, std::path::PathBuf)> {
    let sc_path = log.with_extension("toml");
    if log.as_os_str() == "-" || !sc_path.is_file() {
        return None;
    }
    let sc = rollwatch::simulate::Scenario::load(&sc_path).ok()?;
    Some((
        sc.scenario.implement.unwrap_or_else(|| "none".into()),
        sc_path,
    ))
}

pub fn offline(
    cfg: &VehicleConfig,
    log: &Path,
    out: Option<&Path>,
    format: Option<TimelineFormat>,
    implement: Option<&str>,
) -> Result<(), String> {
    let (input, len) = open(log)?;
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
    let input = Counting {
        inner: input,
        bar: bar.clone(),
        n: 0,
    };
    // The implement: --implement, else the scenario's the log comes with, else the
    // configuration's.
    let from_scenario = implement
        .is_none()
        .then(|| scenario_implement(log))
        .flatten();
    let (implement, why) = match (implement, &from_scenario) {
        (Some(i), _) => (Some(i), "--implement".to_string()),
        (None, Some((i, p))) => (Some(i.as_str()), format!("from {}", p.display())),
        (None, None) => (
            cfg.active_implement.as_deref(),
            "the configuration's".to_string(),
        ),
    };
    let mut pipeline = pipeline_for(cfg, implement)?;
    let (format, sink, sink_name) = timeline_sink(out, format)?;
    let mut w = TimelineWriter::new(sink, format);
    let started = Instant::now();
    let mut shown = 0;
    let name = log.display().to_string();
    // An error of the output is the output's, not the log's.
    let mut sink_error: Option<std::io::Error> = None;
    let result = replay(
        &mut pipeline,
        input,
        cfg.daemon.heartbeat_ms as i64 * 1_000_000,
        |o, t| {
            w.write(&o.status, t).map_err(|e| {
                let kind = e.kind();
                sink_error = Some(e);
                std::io::Error::from(kind)
            })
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
        Err(e) => match sink_error.take() {
            Some(s) => Err(s),
            None => return Err(format!("{name}: {e}")),
        },
    };
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let sum = match finished {
        Ok(sum) => sum,
        // The reader of our output has seen enough (`| head`): end quietly, as cat does.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
        Err(e) => return Err(format!("{sink_name}: {e}")),
    };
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
        "rollwatch: implement {} ({why}), model {}; {}",
        implement.unwrap_or("none"),
        cfg.model.label(),
        sum.levels_text()
    );
    Ok(())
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
) -> Result<(), String> {
    // SAFETY: the handler only stores to an atomic.
    unsafe {
        libc::signal(libc::SIGINT, on_sigint as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_sigint as *const () as libc::sighandler_t);
    }
    let mut map: HashMap<String, String> = HashMap::new();
    for m in maps {
        let (from, to) = m
            .split_once('=')
            .ok_or_else(|| format!("--map {m}: expected FROM=TO, e.g. can0=vcan0"))?;
        map.insert(from.to_string(), to.to_string());
    }
    let mut senders: HashMap<String, CanSender> = HashMap::new();
    let mut sent = 0u64;
    let mut late_max = Duration::ZERO;
    let mut late_sum = Duration::ZERO;
    let started = Instant::now();
    'outer: loop {
        let (input, _) = open(log)?;
        let mut reader = LogReader::new(input);
        let mut t0: Option<(i64, Instant)> = None;
        while let Some(rec) = reader.next_record() {
            if STOP.load(Ordering::Relaxed) {
                break 'outer;
            }
            let lf = match rec.map_err(|e| e.to_string())? {
                Ok(Record::Frame(lf)) => lf,
                Ok(_) => continue,
                Err(e) => {
                    eprintln!(
                        "rollwatch: {}:{}: skipped: {}",
                        log.display(),
                        e.line,
                        e.reason
                    );
                    continue;
                }
            };
            if lf.frame.kind == rollwatch::can::frame::FrameKind::Error {
                continue;
            }
            let (lt0, w0) = *t0.get_or_insert((lf.frame.t_ns, Instant::now()));
            if speed > 0.0 {
                // Absolute deadlines from the start: no drift accumulates.
                let due = w0
                    + Duration::from_secs_f64((lf.frame.t_ns - lt0).max(0) as f64 * 1e-9 / speed);
                let now = Instant::now();
                if due > now {
                    std::thread::sleep(due - now);
                }
                let late = Instant::now().saturating_duration_since(due);
                late_max = late_max.max(late);
                late_sum += late;
            }
            let target =
                map.get(lf.iface.as_str())
                    .map(String::as_str)
                    .unwrap_or(if map.is_empty() {
                        iface
                    } else {
                        lf.iface.as_str()
                    });
            let target = if map.is_empty() { iface } else { target };
            if !senders.contains_key(target) {
                let s = CanSender::open(target).map_err(|e| format!("{target}: {e}"))?;
                senders.insert(target.to_string(), s);
            }
            senders[target]
                .send(&lf.frame)
                .map_err(|e| format!("{target}: send: {e}"))?;
            sent += 1;
        }
        if !looping {
            break;
        }
        // The log's end is not its start: a silence between the loops, so a monitor
        // listening on the bus sees a dropout, not the end's speed and heading jumping
        // to the start's (a brake and a turn that never happened).
        let pause_end = Instant::now() + LOOP_PAUSE;
        while Instant::now() < pause_end && !STOP.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let mut err = std::io::stderr().lock();
    let _ = writeln!(
        err,
        "rollwatch: {sent} frames sent in {:.3} s{}; timing error: mean {:.1} µs, max {:.1} µs",
        started.elapsed().as_secs_f64(),
        if STOP.load(Ordering::Relaxed) {
            " (stopped)"
        } else {
            ""
        },
        if sent > 0 {
            late_sum.as_secs_f64() * 1e6 / sent as f64
        } else {
            0.0
        },
        late_max.as_secs_f64() * 1e6
    );
    Ok(())
}
