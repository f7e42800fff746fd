//! The per-frame core as the daemon runs it: after a sleep, with whatever the kernel and
//! other processes left in the caches and TLB (issue #6: the daemon's own share of the
//! frame → status latency). `cargo bench --bench core` measures the same work warm
//! (0.3 µs); on this VM every stage costs about a microsecond after a 3 ms sleep.
//!
//!   cargo bench --bench cold_path -- [--frames N] [--sleep-us U]
//!
//! Prints p50/p90/p99 per stage — input stage, estimator update, estimate, monitor
//! assessment — and of the ring refresh the pipeline runs after the send
//! (`Pipeline::after_publish`), which is off the frame → status path.

use std::time::{Duration, Instant};

use rollwatch_core::can::input::SensorInput;
use rollwatch_core::envelope::{Envelope, EnvelopeRequest};
use rollwatch_core::estimator::{Estimator, EstimatorConfig};
use rollwatch_core::monitor::{Monitor, MonitorConfig};
use rollwatch_io::can::candump::parse_frame;

fn arg(name: &str, default: u64) -> u64 {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("{name} {v}: not a number"))
        })
        .unwrap_or(default)
}

fn quantiles(name: &str, mut v: Vec<u64>) {
    v.sort_unstable();
    let q = |p: f64| v[((v.len() as f64 * p) as usize).min(v.len() - 1)] as f64 / 1e3;
    println!(
        "  {name:<30} p50 {:6.2} µs  p90 {:6.2} µs  p99 {:6.2} µs  (n = {})",
        q(0.5),
        q(0.9),
        q(0.99),
        v.len()
    );
}

fn main() {
    let frames = arg("--frames", 3000) as usize;
    let sleep = Duration::from_micros(arg("--sleep-us", 3000));
    let cfg = rollwatch_io::config::load(std::path::Path::new("config/rollwatch.toml")).unwrap();
    let env = Envelope::generate(&cfg, &EnvelopeRequest::default()).unwrap();
    let mut input = SensorInput::new(&cfg.sensors);
    let mut est = Estimator::new(EstimatorConfig::default(), &cfg.sensors);
    let mut mon = Monitor::new(MonitorConfig::default(), vec![env.into()], 0);
    // Gyro, accelerometer, inclinometer, as the daemon's SSI2/ARI/ACCS traffic.
    let lines = [
        "0CF02AE2#007D007D407D0005",
        "0CF02DE2#107D007DD5800005",
        "0CF029E2#00807D00807D0005",
    ];
    let templates: Vec<_> = lines
        .iter()
        .map(|s| parse_frame(s.as_bytes(), 0).unwrap())
        .collect();
    let warm_up = 300;
    let mut stages = [vec![], vec![], vec![], vec![], vec![]];
    let mut path = vec![];
    let mut t_ns = 0i64;
    for i in 0..frames + warm_up {
        std::thread::sleep(sleep);
        let mut f = templates[i % templates.len()];
        t_ns += sleep.as_nanos() as i64;
        f.t_ns = t_ns;
        let t0 = Instant::now();
        let ms = input.handle_frame(&f);
        let t1 = Instant::now();
        for m in &ms {
            est.handle_measurement(m);
        }
        let t2 = Instant::now();
        let e = est.estimate(t_ns);
        let t3 = Instant::now();
        std::hint::black_box(mon.assess(&e, t_ns));
        let t4 = Instant::now();
        let deferred = mon.ring_pending();
        mon.refresh_ring();
        let t5 = Instant::now();
        if i < warm_up {
            continue;
        }
        for (k, (a, b)) in [(t0, t1), (t1, t2), (t2, t3), (t3, t4)].iter().enumerate() {
            stages[k].push((*b - *a).as_nanos() as u64);
        }
        if deferred {
            stages[4].push((t5 - t4).as_nanos() as u64);
        }
        path.push((t4 - t0).as_nanos() as u64);
    }
    println!(
        "per-frame core after a {} µs sleep, {frames} frames (release):",
        sleep.as_micros()
    );
    let names = [
        "input stage",
        "estimator update",
        "estimate",
        "monitor assessment",
        "ring refresh (after the send)",
    ];
    for (name, v) in names.iter().zip(stages) {
        if !v.is_empty() {
            quantiles(name, v);
        }
    }
    quantiles("frame → assessment", path);
}
