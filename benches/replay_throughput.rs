//! Offline replay throughput (issue #16.12 targets, on the 2-core CI machine: ≥ 2.5 M
//! frames/s with CSV output, ≥ 1.5 M frames/s with JSON lines, `rollwatch replay`
//! end to end with process start), on a log where every sensor frame yields a status:
//! the fast-turn scenario of `rollwatch simulate` (100 Hz SSI2 + ARI + ACCS, 10 Hz
//! heading and speed, engine traffic) repeated to half a million frames. Beside it, the
//! same log's stages in process (reading, the core, each format into a sink), and
//! python-can + cantools decoding it (a typical user's tool) when installed
//! (`pip install python-can cantools`). Then issue #31's workload, a recorded drive where
//! every frame is a status, with a stateful implement. `cargo bench --bench replay_throughput`.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use rollwatch_io::can::candump::{LogReader, Record, write_frame};
use rollwatch_io::replay::{pipeline_for, replay};
use rollwatch_io::timeline::{TimelineFormat, TimelineWriter};

const FRAMES: usize = 500_000;
const RUNS: usize = 7;

/// Median and spread of `RUNS` runs of `f`, in M frames/s.
fn measure(frames: usize, mut f: impl FnMut()) -> (f64, f64, f64) {
    let mut rates: Vec<f64> = (0..RUNS)
        .map(|_| {
            let t = Instant::now();
            f();
            frames as f64 / t.elapsed().as_secs_f64() / 1e6
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    (rates[RUNS / 2], rates[0], rates[RUNS - 1])
}

fn line(what: &str, (median, lo, hi): (f64, f64, f64), target: Option<f64>) {
    let verdict = match target {
        Some(t) if median >= t => format!("   target ≥ {t} M: met"),
        Some(t) => format!("   target ≥ {t} M: NOT MET"),
        None => String::new(),
    };
    println!("  {what:<58} {median:>5.2} M frames/s  ({lo:.2}–{hi:.2}){verdict}");
}

/// The log at `path` again and again, each time later by its length (and a gap shorter
/// than a heartbeat), to [`FRAMES`] frames, as candump text.
fn repeated_log(path: &str) -> Vec<u8> {
    let base = std::fs::read(path).unwrap();
    let mut frames = vec![];
    let mut r = LogReader::new(&base[..]);
    while let Some(rec) = r.next_record() {
        if let Ok(Record::Frame(f)) = rec.unwrap() {
            frames.push(f);
        }
    }
    let span = frames.last().unwrap().frame.t_ns - frames[0].frame.t_ns + 10_000_000;
    let mut log = Vec::new();
    for (k, f) in frames.iter().cycle().take(FRAMES).enumerate() {
        let mut f = f.clone();
        f.frame.t_ns += (k / frames.len()) as i64 * span;
        write_frame(&mut log, &f).unwrap();
    }
    log
}

/// How many statuses the offline replay of `log` makes with `implement` on.
fn statuses_of(
    cfg: &rollwatch_core::vehicle::VehicleConfig,
    implement: Option<&str>,
    log: &[u8],
) -> usize {
    let mut statuses = 0;
    let mut p = pipeline_for(cfg, implement).unwrap();
    replay(
        &mut p,
        log,
        |_, _| {
            statuses += 1;
            Ok(())
        },
        |_, _| {},
    )
    .unwrap();
    statuses
}

fn main() {
    let root = env!("CARGO_MANIFEST_DIR");
    let cfg_path = format!("{root}/config/rollwatch.toml");
    let cfg = rollwatch_io::config::load(Path::new(&cfg_path)).unwrap();
    let log = repeated_log(&format!("{root}/replay/fast-turn-flat.log"));
    let dir = std::env::temp_dir().join(format!("rollwatch-throughput-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log_path = dir.join("drive.log");
    std::fs::write(&log_path, &log).unwrap();

    let statuses = statuses_of(&cfg, None, &log);
    println!(
        "offline replay of {FRAMES} frames ({:.1} MB of candump text, {statuses} statuses), median of {RUNS} runs (slowest–fastest):",
        log.len() as f64 / 1e6
    );

    println!("rollwatch replay LOG --offline, one process each (start-up included):");
    let bin = env!("CARGO_BIN_EXE_rollwatch");
    let run = |out: &Path, format: &str| {
        let o = std::process::Command::new(bin)
            .args([
                "replay",
                "--offline",
                "--config",
                &cfg_path,
                "--format",
                format,
            ])
            .arg(&log_path)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let csv_file = dir.join("timeline.csv");
    let jsonl_file = dir.join("timeline.jsonl");
    let csv_end_to_end = measure(FRAMES, || run(&csv_file, "csv"));
    line("--out FILE.csv", csv_end_to_end, Some(2.5));
    line(
        "--out FILE.jsonl",
        measure(FRAMES, || run(&jsonl_file, "jsonl")),
        Some(1.5),
    );
    let null = Path::new("/dev/null");
    line(
        "--format csv --out /dev/null",
        measure(FRAMES, || run(null, "csv")),
        None,
    );
    line(
        "--format jsonl --out /dev/null",
        measure(FRAMES, || run(null, "jsonl")),
        None,
    );
    let (csv_size, jsonl_size) = (
        std::fs::metadata(&csv_file).unwrap().len(),
        std::fs::metadata(&jsonl_file).unwrap().len(),
    );
    println!(
        "  (the timelines: {:.0} MB of CSV, {:.0} MB of JSON lines)",
        csv_size as f64 / 1e6,
        jsonl_size as f64 / 1e6
    );

    println!("its stages, in process, the log in memory (no start-up):");
    line(
        "reading and parsing the log",
        measure(FRAMES, || {
            let mut r = LogReader::new(&log[..]);
            let mut n = 0u64;
            while let Some(rec) = r.next_record() {
                n += u64::from(matches!(rec, Ok(Ok(Record::Frame(_)))));
            }
            assert_eq!(n as usize, FRAMES);
        }),
        None,
    );
    line(
        "+ input stage, estimator, monitor (no output)",
        measure(FRAMES, || {
            let mut p = pipeline_for(&cfg, None).unwrap();
            replay(&mut p, &log[..], |_, _| Ok(()), |_, _| {}).unwrap();
        }),
        None,
    );
    for (name, format) in [
        ("+ CSV into a sink", TimelineFormat::Csv),
        ("+ JSON lines into a sink", TimelineFormat::Jsonl),
        ("+ CBOR into a sink", TimelineFormat::Cbor),
    ] {
        line(
            name,
            measure(FRAMES, || {
                let mut p = pipeline_for(&cfg, None).unwrap();
                let mut w = TimelineWriter::new(std::io::sink(), format);
                replay(&mut p, &log[..], |o, t| w.write(&o.status, t), |_, _| {}).unwrap();
                w.finish().unwrap();
            }),
            None,
        );
    }

    every_frame_a_status(root, &dir);

    // The first 100 000 frames through python-can + cantools.
    let sub: Vec<u8> = log
        .split(|&b| b == b'\n')
        .take(100_000)
        .flat_map(|l| l.iter().copied().chain([b'\n']))
        .collect();
    let sub_path = dir.join("first-100k.log");
    std::fs::File::create(&sub_path)
        .unwrap()
        .write_all(&sub)
        .unwrap();
    let o = std::process::Command::new("python3")
        .arg(format!("{root}/benches/python/decode_log.py"))
        .arg(format!("{root}/benches/python/rollwatch.dbc"))
        .arg(&sub_path)
        .output();
    let _ = std::fs::remove_dir_all(&dir);
    match o {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            let f: Vec<f64> = text
                .split_whitespace()
                .map(|x| x.parse().unwrap())
                .collect();
            let py = f[0] / f[2] / 1e6;
            println!(
                "python-can + cantools, decoding only ({} of {} frames in the DBC): {py:.3} M frames/s",
                f[1], f[0],
            );
            println!(
                "  ratio: `rollwatch replay --out FILE.csv` end to end is {:.0}× python-can + cantools decoding alone",
                csv_end_to_end.0 / py
            );
        }
        _ => println!(
            "python-can + cantools not installed: pip install python-can cantools (comparison skipped)"
        ),
    }
}

/// The workload of issue #31: a recorded drive where every sensor frame yields a status
/// (`replay/raise-full-sprayer.log`: SSI2, ARI and ACCS at 100 Hz, heading, speed, hitch
/// and tank level), the mounted sprayer on (its family, four tyre roll tables), repeated
/// to [`FRAMES`] frames; end to end and the core in process.
fn every_frame_a_status(root: &str, dir: &Path) {
    let cfg_path = format!("{root}/config/examples/mounted-sprayer-tractor.toml");
    let cfg = rollwatch_io::config::load(Path::new(&cfg_path)).unwrap();
    let log = repeated_log(&format!("{root}/replay/raise-full-sprayer.log"));
    let log_path = dir.join("sprayer-drive.log");
    std::fs::write(&log_path, &log).unwrap();
    let implement = Some("mounted-sprayer");
    let statuses = statuses_of(&cfg, implement, &log);
    println!(
        "a drive where every frame is a status: replay/raise-full-sprayer.log, mounted sprayer on, {FRAMES} frames, {statuses} statuses ({:.0} %):",
        100.0 * statuses as f64 / FRAMES as f64
    );
    let bin = env!("CARGO_BIN_EXE_rollwatch");
    let run = |out: &Path, format: &str| {
        let o = std::process::Command::new(bin)
            .args(["replay", "--offline", "--config", &cfg_path])
            .args(["--implement", "mounted-sprayer", "--format", format])
            .arg(&log_path)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    line(
        "--out FILE.csv",
        measure(FRAMES, || run(&dir.join("sprayer.csv"), "csv")),
        Some(2.5),
    );
    line(
        "--out FILE.jsonl",
        measure(FRAMES, || run(&dir.join("sprayer.jsonl"), "jsonl")),
        Some(1.5),
    );
    line(
        "in process: + input stage, estimator, monitor (no output)",
        measure(FRAMES, || {
            let mut p = pipeline_for(&cfg, implement).unwrap();
            replay(&mut p, &log[..], |_, _| Ok(()), |_, _| {}).unwrap();
        }),
        None,
    );
}
