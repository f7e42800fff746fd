//! The envelope family of a stateful implement (#18.1): the lookup at a live (σ, h, f)
//! against a direct solve at that state.

use rollwatch_core::envelope::{Envelope, EnvelopeFamily, EnvelopeRequest, KnownState};
use rollwatch_core::vehicle::{ImplementState, ModelKind, VehicleConfig};

/// The mounted sprayer on the paper's tractor (config/examples/): 400 kg at 1.0 m
/// behind the rear axle, 0.5 m high lowered, rising 0.7 m with the rear hitch; a 600 kg
/// tank on it.
pub fn sprayer_config(model: ModelKind) -> VehicleConfig {
    let mut cfg = rollwatch_io::config::load(std::path::Path::new(
        "config/examples/mounted-sprayer-tractor.toml",
    ))
    .unwrap();
    cfg.model = model;
    cfg
}

/// splitmix64: the same "random" states on every run.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Lookup minus direct solve of β1 at `n` pseudo-random (σ, h, f): (max |Δ|, max Δ).
fn lookup_error(cfg: &VehicleConfig, fam: &EnvelopeFamily, n: usize, seed: u64) -> (f64, f64) {
    let mut rng = Rng(seed);
    let (mut max_abs, mut max_above) = (0.0f64, f64::MIN);
    for _ in 0..n {
        let (h, f, s) = (
            100.0 * rng.next(),
            100.0 * rng.next(),
            -180.0 + 360.0 * rng.next(),
        );
        let got = fam.limits_at(
            s,
            KnownState {
                hitch_pct: Some(h),
                fill_pct: Some(f),
            },
        );
        let req = EnvelopeRequest {
            model: cfg.model,
            implement: Some("mounted-sprayer".into()),
            state: Some(ImplementState {
                hitch_pct: h,
                fill_pct: f,
            }),
            ..Default::default()
        };
        let want = Envelope::solve_cold(cfg, &req, s).unwrap();
        let d = got.beta1_deg - want.beta1_deg;
        assert!(
            d <= 0.05,
            "{:?} at h {h:.2} % f {f:.2} % σ {s:.3}°: β1 {:.4} looked up, {:.4} solved ({:?})",
            cfg.model,
            got.beta1_deg,
            want.beta1_deg,
            want.first
        );
        max_abs = max_abs.max(d.abs());
        max_above = max_above.max(d);
    }
    (max_abs, max_above)
}

fn family(cfg: &VehicleConfig) -> EnvelopeFamily {
    EnvelopeFamily::for_implement(cfg, cfg.model, "mounted-sprayer").unwrap()
}

#[test]
fn a_known_state_is_looked_up_within_0_1_deg_of_a_direct_solve_and_never_0_05_above() {
    for model in [ModelKind::A, ModelKind::B] {
        let cfg = sprayer_config(model);
        let (max_abs, max_above) = lookup_error(&cfg, &family(&cfg), 400, 7);
        eprintln!("{model:?}: max |Δβ1| {max_abs:.4}°, max above {max_above:.4}°");
        assert!(max_abs <= 0.1, "{model:?}: |Δβ1| up to {max_abs}°");
    }
}

#[test]
fn model_c_family_never_lies_above_a_direct_solve() {
    // Model C blends nothing: between grid states it takes the lowest of the states
    // around (its limit folds in the state), so it errs below, by up to a few degrees.
    let cfg = sprayer_config(ModelKind::C);
    let (max_abs, max_above) = lookup_error(&cfg, &family(&cfg), 150, 11);
    eprintln!("C: max |Δβ1| {max_abs:.4}°, max above {max_above:.4}°");
}

#[test]
fn the_family_at_a_grid_state_is_that_states_envelope() {
    let cfg = sprayer_config(ModelKind::B);
    let fam = family(&cfg);
    let g = fam.grid();
    assert_eq!((g.hitch_nodes, g.fill_nodes), (6, 5));
    for (i, j) in [(0, 0), (5, 4), (3, 2)] {
        let state = g.state(i, j);
        let req = EnvelopeRequest {
            model: ModelKind::B,
            implement: Some("mounted-sprayer".into()),
            state: Some(state),
            step_deg: fam.step_deg(),
            ..Default::default()
        };
        let direct = Envelope::generate(&cfg, &req).unwrap();
        let known = KnownState {
            hitch_pct: Some(state.hitch_pct),
            fill_pct: Some(state.fill_pct),
        };
        // At the nodes (between them the family blends each wheel's limit apart, which
        // is closer to the truth than the single table's blend across a change of wheel).
        for (s, n) in direct.nodes() {
            let a = fam.limits_at(s, known);
            // Stored as f32, rounded down.
            for (x, y) in [(a.beta1_deg, n.beta1_deg), (a.beta2_deg, n.beta2_deg)] {
                assert!(x <= y && y - x < 1e-4, "({i},{j}) σ {s}: {a:?} {n:?}");
            }
        }
        // Seeded from its neighbour, the member's march took other brackets: the same
        // answers to the solver's tolerance.
        let (m, d) = (fam.member_minima(i, j).0, direct.min_beta1());
        assert!(
            (m.beta_deg - d.beta_deg).abs() < 1e-6 && m.sigma_deg == d.sigma_deg,
            "{m:?} {d:?}"
        );
    }
}

#[test]
fn an_unknown_state_is_the_worst_state() {
    let cfg = sprayer_config(ModelKind::B);
    let fam = family(&cfg);
    let mut rng = Rng(3);
    for _ in 0..2000 {
        let (h, f, s) = (
            100.0 * rng.next(),
            100.0 * rng.next(),
            -180.0 + 360.0 * rng.next(),
        );
        let known = |h: Option<f64>, f: Option<f64>| {
            fam.limits_at(
                s,
                KnownState {
                    hitch_pct: h,
                    fill_pct: f,
                },
            )
            .beta1_deg
        };
        let both = known(Some(h), Some(f));
        let no_fill = known(Some(h), None);
        let no_hitch = known(None, Some(f));
        let neither = known(None, None);
        assert!(
            no_fill <= both + 1e-9,
            "fill unknown at h {h} σ {s}: {no_fill} > {both}"
        );
        assert!(
            no_hitch <= both + 1e-9,
            "hitch unknown at f {f} σ {s}: {no_hitch} > {both}"
        );
        assert!(neither <= no_fill + 1e-9 && neither <= no_hitch + 1e-9);
        // NaN is unknown.
        assert_eq!(known(Some(f64::NAN), Some(f)), no_hitch);
    }
    // Raised and full is the worst state here: the minimum is that state's minimum.
    let worst = fam.member_minima(5, 4).0.beta_deg;
    assert!((fam.min_envelope().min_beta1().beta_deg - worst).abs() < 0.2);
    let lowered_empty = fam.member_minima(0, 0).0.beta_deg;
    assert!(
        lowered_empty - worst > 5.0,
        "raising a full sprayer costs {}°",
        lowered_empty - worst
    );
}

#[test]
fn the_envelope_of_a_state_is_what_the_lookup_uses() {
    let cfg = sprayer_config(ModelKind::B);
    let fam = family(&cfg);
    let mut rng = Rng(5);
    for known in [
        KnownState {
            hitch_pct: Some(37.0),
            fill_pct: Some(81.0),
        },
        KnownState {
            hitch_pct: Some(37.0),
            fill_pct: None,
        },
        KnownState {
            hitch_pct: None,
            fill_pct: Some(12.0),
        },
        KnownState::default(),
    ] {
        let e = fam.envelope_at(known);
        for (s, n) in e.nodes() {
            let b = fam.limits_at(s, known);
            assert!(
                (n.beta1_deg - b.beta1_deg).abs() < 1e-9,
                "{known:?} σ {s}: table {n:?}, lookup {b:?}"
            );
            assert!(
                (n.beta2_deg - b.beta2_deg).abs() < 1e-9,
                "{known:?} σ {s}: table {n:?}, lookup {b:?}"
            );
        }
        // Between the nodes the table blends β1 itself, the lookup each wheel's limit
        // apart: the table (what a display draws) is at most a little lower.
        for _ in 0..500 {
            let s = -180.0 + 360.0 * rng.next();
            let (a, b) = (e.limits_at(s).beta1_deg, fam.limits_at(s, known).beta1_deg);
            assert!(
                a <= b + 1e-9 && b - a < 0.05,
                "{known:?} σ {s}: table {a}, lookup {b}"
            );
        }
    }
}

/// The safe-heading ring's β1-only lookup is the full lookup's β1 to the bit: random σ
/// and states (each known, unknown or NaN), σ on grid nodes and outside ±180°.
#[test]
fn the_beta1_only_lookup_is_the_full_lookups_beta1_to_the_bit() {
    for model in [ModelKind::B, ModelKind::C] {
        let cfg = sprayer_config(model);
        let fam = family(&cfg);
        let mut rng = Rng(3);
        for i in 0..20_000 {
            let sigma = match i % 4 {
                0 => (rng.next() * 360.0 - 180.0).round(),
                1 => rng.next() * 1000.0 - 500.0,
                _ => rng.next() * 360.0 - 180.0,
            };
            let pct = |r: f64| match (r * 10.0) as u32 {
                0 => None,
                1 => Some(f64::NAN),
                _ => Some(r * 110.0 - 5.0),
            };
            let state = KnownState {
                hitch_pct: pct(rng.next()),
                fill_pct: pct(rng.next()),
            };
            let full = fam.limits_at(sigma, state).beta1_deg;
            let alone = fam.beta1_at(sigma, state);
            assert_eq!(
                full.to_bits(),
                alone.to_bits(),
                "{model:?} σ {sigma} {state:?}"
            );
        }
    }
}
