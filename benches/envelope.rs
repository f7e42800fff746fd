//! Envelope generation and lookup speed (issue #2 targets: full model B envelope, 3601 σ
//! points, ≤ 25 ms on the 2-core machine; one lookup ≤ 20 ns; issue #3: full model C
//! envelope ≤ 100 ms).
//!
//! `cargo bench --bench envelope`; criterion prints the median-centred estimates.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use rollwatch_core::envelope::{Envelope, EnvelopeRequest};
use rollwatch_core::model::rigid::PivotCase;
use rollwatch_core::vehicle::ModelKind;

fn generation(c: &mut Criterion) {
    let cfg = rollwatch_io::config::load(Path::new("config/rollwatch.toml")).unwrap();
    let mut g = c.benchmark_group("generate_0.1deg");
    g.sample_size(30);
    for (name, model, implement) in [
        ("model_B", ModelKind::B, None),
        ("model_B_sprayer", ModelKind::B, Some("sprayer".to_string())),
        ("model_A", ModelKind::A, None),
        ("triangle", ModelKind::Triangle, None),
        ("model_C", ModelKind::C, None),
        ("model_C_sprayer", ModelKind::C, Some("sprayer".to_string())),
    ] {
        let req = EnvelopeRequest {
            model,
            pivot: PivotCase::Stop,
            implement,
            state: None,
            step_deg: 0.1,
        };
        g.bench_function(name, |b| {
            b.iter(|| Envelope::generate(black_box(&cfg), black_box(&req)).unwrap())
        });
    }
    // The other reading of the suspension's heave (docs/models.md).
    let mut blocked = cfg.clone();
    blocked.suspension.as_mut().unwrap().heave = rollwatch_core::model::suspension::Heave::Blocked;
    let req = EnvelopeRequest {
        model: ModelKind::C,
        ..EnvelopeRequest::default()
    };
    g.bench_function("model_C_heave_blocked", |b| {
        b.iter(|| Envelope::generate(black_box(&blocked), black_box(&req)).unwrap())
    });
    g.finish();
}

fn lookup(c: &mut Criterion) {
    let cfg = rollwatch_io::config::load(Path::new("config/rollwatch.toml")).unwrap();
    let env = Envelope::generate(&cfg, &EnvelopeRequest::default()).unwrap();
    // A spread of orientations so the branch predictor and cache see real use.
    let sigmas: Vec<f64> = (0..1024)
        .map(|i| -180.0 + (i as f64 * 137.507_764) % 360.0)
        .collect();
    let mut i = 0usize;
    c.bench_function("lookup_one_sigma", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(env.limits_at(black_box(sigmas[i])))
        })
    });
}

criterion_group!(benches, generation, lookup);
criterion_main!(benches);
