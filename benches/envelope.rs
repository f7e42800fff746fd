//! Envelope generation and lookup speed (issue #2 targets: full model B envelope, 3601 σ
//! points, ≤ 25 ms on the 2-core machine; one lookup ≤ 20 ns; issue #3: full model C
//! envelope ≤ 100 ms; issue #18: the envelope family of one stateful implement, 11 × 5
//! states, model B ≤ 250 ms, model C reported; a lookup at (σ, h, f) ≤ 50 ns).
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

/// The example vehicle with the mounted sprayer (hitch and tank).
fn sprayer_config() -> rollwatch_core::vehicle::VehicleConfig {
    rollwatch_io::config::load(Path::new("config/examples/mounted-sprayer-tractor.toml")).unwrap()
}

fn family(c: &mut Criterion) {
    use rollwatch_core::envelope::{EnvelopeFamily, StateGrid, family_step_deg};
    let mut cfg = sprayer_config();
    let mut g = c.benchmark_group("family");
    g.sample_size(10);
    // The grid for both models (the daemon uses 11 × 9 for model C).
    for model in [ModelKind::B, ModelKind::C] {
        cfg.model = model;
        let grid = StateGrid {
            hitch_nodes: 11,
            fill_nodes: 5,
        };
        g.bench_function(format!("generate_11x5_model_{}", model.label()), |b| {
            b.iter(|| {
                EnvelopeFamily::generate(
                    black_box(&cfg),
                    model,
                    "mounted-sprayer",
                    grid,
                    family_step_deg(model),
                )
                .unwrap()
            })
        });
    }
    // The daemon's grids: 6 × 5 (A, B), 6 × 9 (C).
    for model in [ModelKind::B, ModelKind::C] {
        cfg.model = model;
        g.bench_function(
            format!("generate_daemon_grid_model_{}", model.label()),
            |b| {
                b.iter(|| {
                    EnvelopeFamily::for_implement(black_box(&cfg), model, "mounted-sprayer")
                        .unwrap()
                })
            },
        );
    }
    g.finish();
}

fn family_lookup(c: &mut Criterion) {
    use rollwatch_core::envelope::{EnvelopeFamily, KnownState};
    let cfg = sprayer_config();
    let fam = EnvelopeFamily::for_implement(&cfg, ModelKind::B, "mounted-sprayer").unwrap();
    let q: Vec<(f64, KnownState)> = (0..1024)
        .map(|i| {
            let x = i as f64;
            (
                -180.0 + (x * 137.507_764) % 360.0,
                KnownState {
                    hitch_pct: Some((x * 61.803) % 100.0),
                    fill_pct: Some((x * 38.196) % 100.0),
                },
            )
        })
        .collect();
    let mut i = 0usize;
    c.bench_function("lookup_sigma_hitch_fill", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            let (s, k) = q[i];
            black_box(fam.limits_at(black_box(s), black_box(k)))
        })
    });
    // A drive: σ sweeping 1° per lookup, the hitch and the fill drifting (the daemon's
    // access pattern: each lookup near the last one).
    let drive: Vec<(f64, KnownState)> = (0..1024)
        .map(|i| {
            let x = i as f64;
            (
                -180.0 + (x * 0.9) % 360.0,
                KnownState {
                    hitch_pct: Some(50.0 + 40.0 * (x / 200.0).sin()),
                    fill_pct: Some(100.0 - x / 10.24),
                },
            )
        })
        .collect();
    c.bench_function("lookup_sigma_hitch_fill_drive", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            let (s, k) = drive[i];
            black_box(fam.limits_at(black_box(s), black_box(k)))
        })
    });
    c.bench_function("lookup_sigma_hitch_unknown", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            let (s, k) = q[i];
            let k = KnownState {
                hitch_pct: None,
                ..k
            };
            black_box(fam.limits_at(black_box(s), black_box(k)))
        })
    });
}

criterion_group!(benches, generation, lookup, family, family_lookup);
criterion_main!(benches);
