//! Offline replay throughput (issue #8 target: ≥ 2 million frames/s end to end — decode +
//! estimate + monitor + CSV output to a sink — on one core), beside python-can +
//! cantools decoding the same log (a typical user's tool), when those are installed
//! (`pip install python-can cantools`). `cargo bench --bench replay_throughput`.

use std::io::Write;
use std::time::Instant;

use rollwatch::can::candump::{LogReader, Record, write_frame};
use rollwatch::replay::{TimelineFormat, TimelineWriter, pipeline_for, replay};

fn main() {
    let root = env!("CARGO_MANIFEST_DIR");
    let cfg = rollwatch::config::load(std::path::Path::new(&format!(
        "{root}/config/rollwatch.toml"
    )))
    .unwrap();
    // About a million frames: the fast-turn scenario (sensors + 200 frames/s of unrelated
    // traffic) end to end, again and again, time shifted.
    let base = std::fs::read(format!("{root}/replay/fast-turn-flat.log")).unwrap();
    let mut frames = vec![];
    let mut r = LogReader::new(&base[..]);
    while let Some(rec) = r.next_record() {
        if let Ok(Record::Frame(f)) = rec.unwrap() {
            frames.push(f);
        }
    }
    let span = frames.last().unwrap().frame.t_ns - frames[0].frame.t_ns + 10_000_000;
    let mut log = Vec::new();
    let reps = 1_000_000 / frames.len() + 1;
    for k in 0..reps {
        for f in &frames {
            let mut f = f.clone();
            f.frame.t_ns += k as i64 * span;
            write_frame(&mut log, &f).unwrap();
        }
    }
    let n = (frames.len() * reps) as f64;
    let mut runs = vec![];
    for _ in 0..5 {
        let mut p = pipeline_for(&cfg, None).unwrap();
        let mut w = TimelineWriter::new(
            std::io::BufWriter::with_capacity(1 << 16, std::io::sink()),
            TimelineFormat::Csv,
        );
        let t = Instant::now();
        replay(
            &mut p,
            &log[..],
            100_000_000,
            |o, t| w.write(&o.status, t),
            |_, _| {},
        )
        .unwrap();
        w.finish().unwrap();
        runs.push(n / t.elapsed().as_secs_f64());
    }
    runs.sort_by(f64::total_cmp);
    let median = runs[2];
    println!(
        "offline replay, {:.0} frames ({:.1} MB of candump text), decode + estimate + monitor + CSV to a sink, one core:",
        n,
        log.len() as f64 / 1e6
    );
    println!(
        "  median of 5: {:.2} M frames/s (target ≥ 2 M frames/s); runs {:?}",
        median / 1e6,
        runs.iter()
            .map(|r| format!("{:.2}", r / 1e6))
            .collect::<Vec<_>>()
    );

    // The same log's first 100 000 frames through python-can + cantools.
    let sub: Vec<u8> = log
        .split(|&b| b == b'\n')
        .take(100_000)
        .flat_map(|l| l.iter().copied().chain([b'\n']))
        .collect();
    let path =
        std::env::temp_dir().join(format!("rollwatch-throughput-{}.log", std::process::id()));
    std::fs::File::create(&path)
        .unwrap()
        .write_all(&sub)
        .unwrap();
    let o = std::process::Command::new("python3")
        .arg(format!("{root}/benches/python/decode_log.py"))
        .arg(format!("{root}/benches/python/rollwatch.dbc"))
        .arg(&path)
        .output();
    let _ = std::fs::remove_file(&path);
    match o {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            let f: Vec<f64> = text
                .split_whitespace()
                .map(|x| x.parse().unwrap())
                .collect();
            let py = f[0] / f[2];
            println!(
                "python-can + cantools, decoding only ({} of {} frames in the DBC): {:.3} M frames/s",
                f[1],
                f[0],
                py / 1e6
            );
            println!(
                "  ratio: rollwatch end to end is {:.0}× python-can + cantools decoding alone",
                median / py
            );
        }
        _ => println!(
            "python-can + cantools not installed: pip install python-can cantools (comparison skipped)"
        ),
    }
}
