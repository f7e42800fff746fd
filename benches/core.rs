//! The per-frame core (issue #5 target: one measurement through estimator + monitor
//! ≤ 1 µs median). `cargo bench --bench core`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rollwatch_core::can::input::SensorInput;
use rollwatch_core::envelope::{Envelope, EnvelopeRequest};
use rollwatch_core::estimator::{Estimator, EstimatorConfig};
use rollwatch_core::monitor::{Monitor, MonitorConfig};
use rollwatch_core::pipeline::Pipeline;
use rollwatch_io::can::candump::parse_frame;

fn core(c: &mut Criterion) {
    let cfg = rollwatch_io::config::load(std::path::Path::new("config/rollwatch.toml")).unwrap();
    let env = Envelope::generate(&cfg, &EnvelopeRequest::default()).unwrap();
    let mut input = SensorInput::new(&cfg.sensors);
    let mut est = Estimator::new(EstimatorConfig::default(), &cfg.sensors);
    // As the daemon runs it: the ground's slope with the tyre roll taken out.
    est.set_tyre_roll(
        rollwatch_core::tyre_roll::TyreRoll::for_envelope(&cfg, 0).map(std::sync::Arc::new),
    );
    let mut mon = Monitor::new(MonitorConfig::default(), vec![env.into()], 0);
    let frames: Vec<_> = [
        "0CF02AE2#007D007D407D0005",
        "0CF02DE2#107D007DD5800005",
        "0CF029E2#00807D00807D0005",
    ]
    .iter()
    .map(|s| parse_frame(s.as_bytes(), 0).unwrap())
    .collect();
    // Warm up the IMU filter.
    let mut t = 0i64;
    for i in 0..1000 {
        let mut f = frames[i % 3];
        t += 3_333_333;
        f.t_ns = t;
        for m in input.handle_frame(&f) {
            est.handle_measurement(&m);
        }
    }
    // The three sensors' measurements in turn, each source kept fresh (a gyro alone every
    // 10 ms would leave the accelerometer stale and time the blind path instead).
    let ms: Vec<_> = frames.iter().map(|f| input.handle_frame(f)[0]).collect();
    measurements(
        c,
        "measurement_through_estimator_and_monitor",
        &mut est,
        &mut mon,
        &ms,
        &mut t,
    );
    // The same with the error-state Kalman filter (`[estimator] attitude_filter = "eskf"`).
    let mut est_k = Estimator::new(
        EstimatorConfig {
            attitude_filter: rollwatch_core::estimator::AttitudeFilter::Eskf,
            ..EstimatorConfig::default()
        },
        &cfg.sensors,
    );
    est_k.set_tyre_roll(
        rollwatch_core::tyre_roll::TyreRoll::for_envelope(&cfg, 0).map(std::sync::Arc::new),
    );
    let mut mon_k = Monitor::new(
        MonitorConfig::default(),
        vec![
            Envelope::generate(&cfg, &EnvelopeRequest::default())
                .unwrap()
                .into(),
        ],
        0,
    );
    measurements(
        c,
        "measurement_through_eskf_estimator_and_monitor",
        &mut est_k,
        &mut mon_k,
        &ms,
        &mut t,
    );
    c.bench_function("frame_through_input_estimator_and_monitor", |b| {
        let mut i = 0usize;
        b.iter(|| {
            t += 3_333_333;
            let mut f = frames[i % 3];
            i += 1;
            f.t_ns = t;
            for m in input.handle_frame(black_box(&f)) {
                est.handle_measurement(&m);
            }
            let e = est.estimate(t);
            *mon.handle_estimate(&e, t)
        })
    });
}

/// Benchmarks `ms` fed in turn, 3.3 ms apart, through `est` and `mon`.
fn measurements(
    c: &mut Criterion,
    name: &str,
    est: &mut Estimator,
    mon: &mut Monitor,
    ms: &[rollwatch_core::can::input::Measurement],
    t: &mut i64,
) {
    c.bench_function(name, |b| {
        let mut i = 0usize;
        b.iter(|| {
            *t += 3_333_333;
            let mut m = ms[i % ms.len()];
            i += 1;
            m.t_ns = *t;
            est.handle_measurement(black_box(&m));
            let e = est.estimate(*t);
            *mon.handle_estimate(black_box(&e), *t)
        })
    });
}

/// A recorded drive's frames through the daemon's own [`Pipeline`] (issue #31's target:
/// ≤ 250 ns median a frame): the mounted sprayer's tractor with the sprayer on (its family
/// over hitch × fill, the tyre roll at the state its hitch and tank sensors report), every
/// source of `replay/raise-full-sprayer.log` fresh (SSI2, ARI and ACCS at 100 Hz, heading,
/// speed, hitch, fill), the log looped with its time carried on.
fn pipeline(c: &mut Criterion) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg =
        rollwatch_io::config::load(&root.join("config/examples/mounted-sprayer-tractor.toml"))
            .unwrap();
    let envelopes = rollwatch_core::envelope::implement_envelopes(&cfg, cfg.model).unwrap();
    let active = 1 + cfg
        .implements
        .iter()
        .position(|i| i.name == "mounted-sprayer")
        .unwrap();
    let mut p = Pipeline::new(&cfg, cfg.model, envelopes, active);
    let text = std::fs::read_to_string(root.join("replay/raise-full-sprayer.log")).unwrap();
    let frames: Vec<_> = text
        .lines()
        .filter_map(|l| match rollwatch_io::can::candump::parse_line(l) {
            Ok(rollwatch_io::can::candump::Record::Frame(f)) => Some(f.frame),
            _ => None,
        })
        .collect();
    let (t0, t1) = (frames[0].t_ns, frames[frames.len() - 1].t_ns);
    let period = t1 - t0 + 10_000_000;
    let mut statuses = 0u64;
    let mut n = 0u64;
    // One pass first: the estimator settled, the family's cells warm.
    for f in &frames {
        statuses += u64::from(p.handle_frame(f).is_some());
        n += 1;
    }
    eprintln!(
        "pipeline bench: {} frames a pass, {:.0} % of them yield a status",
        frames.len(),
        100.0 * statuses as f64 / n as f64
    );
    let mut i = 0usize;
    let mut offset = period;
    c.bench_function("frame_through_pipeline_mounted_sprayer_drive", |b| {
        b.iter(|| {
            let mut f = frames[i];
            f.t_ns += offset;
            i += 1;
            if i == frames.len() {
                i = 0;
                offset += period;
            }
            p.handle_frame(black_box(&f)).map(|o| o.status.sequence)
        })
    });
}

criterion_group!(benches, core, pipeline);
criterion_main!(benches);
