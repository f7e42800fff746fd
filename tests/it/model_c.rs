//! Model C (suspended front axle, paper section 5 and Appendix) on the paper's tractor:
//! the acceptance numbers, whole-vehicle equilibrium of every accepted state, C against
//! B over the σ grid, and the same properties as model B. The reading is in
//! docs/models.md; `cargo test --test it model_c:: -- --nocapture` prints the figures.

use crate::common;

use std::path::Path;

use proptest::prelude::*;
use rollwatch_core::envelope::{Envelope, EnvelopeRequest, NodeLimits};
use rollwatch_core::model::suspended::{SuspendedModel, SuspendedState, SuspendedWarmStart};
use rollwatch_core::model::suspension::Heave;
use rollwatch_core::model::{Orientation, Tilt, Wheel};
use rollwatch_core::vehicle::{GRAVITY_MPS2, MassProperties, ModelKind, VehicleConfig};

fn with_heave(heave: Heave) -> VehicleConfig {
    let mut cfg = common::paper_config();
    cfg.suspension.as_mut().expect("[suspension]").heave = heave;
    cfg
}

fn envelope(cfg: &VehicleConfig, model: ModelKind, implement: Option<&str>) -> Envelope {
    let pivot = EnvelopeRequest::default().pivot;
    common::envelope(cfg, model, pivot, implement)
}

fn model_c(cfg: &VehicleConfig, implement: Option<&str>) -> SuspendedModel {
    let imp = implement.map(|n| cfg.implement(n).expect("implement"));
    let mass = MassProperties::combine(&cfg.tractor, imp);
    SuspendedModel::for_vehicle(
        &cfg.tractor,
        cfg.tyres.as_ref().expect("tyres"),
        cfg.suspension.as_ref().expect("suspension"),
        &mass,
    )
}

fn assert_near(what: &str, got: f64, want: f64, tol: f64) {
    println!("{what}: {got:.2}° (paper {want}°)");
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got:.3}, paper {want} ± {tol}"
    );
}

#[test]
fn c_min_beta1_is_within_1_deg_of_34_0() {
    let e = envelope(&common::paper_config(), ModelKind::C, None);
    assert_near("C min β1", e.min_beta1().beta_deg, 34.0, 1.0);
}

#[test]
fn c_min_beta2_is_within_1_deg_of_38_2() {
    let e = envelope(&common::paper_config(), ModelKind::C, None);
    assert_near("C min β2", e.min_beta2().beta_deg, 38.2, 1.0);
}

#[test]
fn c_with_implement_min_beta1_is_within_1_deg_of_26_1() {
    let e = envelope(&common::paper_config(), ModelKind::C, Some("sprayer"));
    assert_near("C+implement min β1", e.min_beta1().beta_deg, 26.1, 1.0);
}

/// The paper's 37.7° is above what any equilibrium-keeping reading of its data reaches
/// (paper-reading.md: ≤ 35.75°): a documented discrepancy, so this pins our figure and
/// that bound rather than the paper's number.
#[test]
fn c_with_implement_min_beta2_is_below_the_equilibrium_bound() {
    let e = envelope(&common::paper_config(), ModelKind::C, Some("sprayer"));
    let got = e.min_beta2().beta_deg;
    println!("C+implement min β2: {got:.2}° (paper 37.7°, bound 35.75°)");
    assert!(got <= 35.75, "{got}");
    assert!((got - 34.08).abs() < 0.05, "{got}");
}

/// Both readings of the heave, all four numbers, for the docs table.
#[test]
fn both_heave_readings_are_reported() {
    for heave in [Heave::Free, Heave::Blocked] {
        let cfg = with_heave(heave);
        let bare = envelope(&cfg, ModelKind::C, None);
        let imp = envelope(&cfg, ModelKind::C, Some("sprayer"));
        println!(
            "heave {:8}: C β1 {:.2} at {:+.1}, β2 {:.2} at {:+.1}; C+i β1 {:.2} at {:+.1}, β2 {:.2} at {:+.1}",
            heave.label(),
            bare.min_beta1().beta_deg,
            bare.min_beta1().sigma_deg,
            bare.min_beta2().beta_deg,
            bare.min_beta2().sigma_deg,
            imp.min_beta1().beta_deg,
            imp.min_beta1().sigma_deg,
            imp.min_beta2().beta_deg,
            imp.min_beta2().sigma_deg,
        );
        // Both keep the paper's β2 and C+implement β1 within the tolerance.
        assert!((bare.min_beta2().beta_deg - 38.2).abs() <= 1.0);
        assert!((imp.min_beta1().beta_deg - 26.1).abs() <= 1.0);
        // And without the front tyres' lateral deflection.
        let minima = |implement: Option<&str>| {
            let mut m = model_c(&cfg, implement);
            m.front_lateral_deflection = false;
            let meta = Envelope::generate(
                &cfg,
                &EnvelopeRequest {
                    model: ModelKind::C,
                    implement: implement.map(str::to_string),
                    ..EnvelopeRequest::default()
                },
            )
            .unwrap()
            .meta;
            let e = Envelope::tabulate(&m, 3600, 0.1, meta).unwrap();
            (e.min_beta1(), e.min_beta2())
        };
        let ((b1, b2), (i1, i2)) = (minima(None), minima(Some("sprayer")));
        println!(
            "heave {:8}, no front lateral deflection: C β1 {:.2} at {:+.1}, β2 {:.2} at {:+.1}; C+i β1 {:.2} at {:+.1}, β2 {:.2} at {:+.1}",
            heave.label(),
            b1.beta_deg,
            b1.sigma_deg,
            b2.beta_deg,
            b2.sigma_deg,
            i1.beta_deg,
            i1.sigma_deg,
            i2.beta_deg,
            i2.sigma_deg
        );
        assert!(
            b1.beta_deg > bare.min_beta1().beta_deg,
            "the lateral deflection lowers β1"
        );
    }
}

/// Sums forces and moments on the whole tractor from the state's own loads, contact
/// points and CG: contact forces are parallel to gravity (eq. 4), contacts on the ground
/// at x = 0 (rear) and x = p (front).
fn equilibrium_residuals(
    m: &SuspendedModel,
    beta: f64,
    o: &Orientation,
    s: &SuspendedState,
) -> [f64; 3] {
    let c = &m.chassis;
    let tilt = Tilt::new(beta, o);
    let g = tilt.g;
    let weight = c.weight_n();
    let xs = [c.wheelbase_m, c.wheelbase_m, 0.0, 0.0];
    let force = s.loads_n.iter().sum::<f64>() + c.mass_kg * g.z;
    // Moment about the y axis through the origin: −x F_z for ground contacts.
    let pitch: f64 = (0..4).map(|i| -xs[i] * s.loads_n[i]).sum::<f64>()
        + c.mass_kg * (s.cg_height_m * g.x - c.b_m * g.z);
    // About the x axis: y F_z.
    let roll: f64 = (0..4).map(|i| s.contact_y_m[i] * s.loads_n[i]).sum::<f64>()
        + c.mass_kg * (s.cg_y_m * g.z - s.cg_height_m * g.y);
    [force / weight, pitch / weight, roll / weight]
}

/// The front wheels' own roll balance about the roll centre, with the suspension moment.
fn wheel_balance(m: &SuspendedModel, beta: f64, o: &Orientation, s: &SuspendedState) -> f64 {
    let k = Tilt::new(beta, o).lateral_ratio;
    let hf = m.suspension.roll_centre_height_m;
    (s.loads_n[0] * (s.contact_y_m[0] + k * hf)
        + s.loads_n[1] * (s.contact_y_m[1] + k * hf)
        + s.suspension_moment_nm)
        / m.chassis.weight_n()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn every_accepted_state_is_in_whole_vehicle_equilibrium(
        sigma_deg in -180.0f64..180.0,
        share in 0.02f64..0.98,
        implement in prop::bool::ANY,
        blocked in prop::bool::ANY,
    ) {
        let cfg = with_heave(if blocked { Heave::Blocked } else { Heave::Free });
        let imp = implement.then_some("sprayer");
        let m = model_c(&cfg, imp);
        let req = EnvelopeRequest { model: ModelKind::C, implement: imp.map(str::to_string), ..EnvelopeRequest::default() };
        let limits = Envelope::solve_cold(&cfg, &req, sigma_deg).expect("limits");
        let o = Orientation::new(sigma_deg.to_radians());
        // Four wheels below β1.
        let beta = (share * limits.beta1_deg).to_radians();
        let s = m.four_wheel_state(beta, &o, &mut SuspendedWarmStart::default()).expect("four-wheel state");
        for r in equilibrium_residuals(&m, beta, &o, &s) {
            prop_assert!(r.abs() <= 1e-6, "σ {sigma_deg}, β {}: residual {r}", beta.to_degrees());
        }
        prop_assert!(wheel_balance(&m, beta, &o, &s).abs() <= 1e-6);
        prop_assert!(s.loads_n.iter().all(|&f| f > 0.0));
        // Three wheels between β1 and β2.
        if let Some(lifted) = limits.first.lifted_rear() && limits.beta2_deg > limits.beta1_deg + 0.01 {
            let beta = (limits.beta1_deg + share * (limits.beta2_deg - limits.beta1_deg)).to_radians();
            // As the limit search does: from the four-wheel state at β1.
            let mut warm = SuspendedWarmStart::default();
            m.four_wheel_state(limits.beta1_deg.to_radians(), &o, &mut warm).expect("state at β1");
            let s = m.three_wheel_state(beta, &o, lifted, &mut warm).expect("three-wheel state");
            for r in equilibrium_residuals(&m, beta, &o, &s) {
                prop_assert!(r.abs() <= 1e-6, "3 wheels σ {sigma_deg}, β {}: residual {r}", beta.to_degrees());
            }
            prop_assert!(wheel_balance(&m, beta, &o, &s).abs() <= 1e-6);
            prop_assert_eq!(s.loads_n[lifted.index()], 0.0);
            prop_assert!(s.lifted_tyre_load_n <= 1e-6 * m.chassis.weight_n(), "the lifted wheel is off the ground: {}", s.lifted_tyre_load_n);
        }
    }
}

/// The paper's Figure 18: C ≥ B over the whole grid, except narrow bands. Where C < B it
/// is printed (docs/models.md lists them). Within 1° of σ = ±180° the w/6 contact shift
/// (its jump at 180°) makes the stiff front axle hand a roll moment to the rear pair,
/// which then lifts a wheel up to 1.56° earlier than model B's; elsewhere C ≥ B − 0.4°.
#[test]
fn model_c_is_at_least_model_b_but_for_narrow_bands() {
    let cfg = common::paper_config();
    let b = envelope(&cfg, ModelKind::B, None);
    let c = envelope(&cfg, ModelKind::C, None);
    let mut worst = [(0.0f64, 0.0f64); 2];
    let mut worst_near_180 = 0.0f64;
    for ((sigma, lb), (_, lc)) in b.nodes().zip(c.nodes()) {
        for (k, (vb, vc)) in [(lb.beta1_deg, lc.beta1_deg), (lb.beta2_deg, lc.beta2_deg)]
            .into_iter()
            .enumerate()
        {
            let d = vc - vb;
            if sigma.abs() > 179.0 && sigma.abs() < 180.0 {
                worst_near_180 = worst_near_180.min(d);
                continue;
            }
            if d < worst[k].0 {
                worst[k] = (d, sigma);
            }
            assert!(
                d >= -0.4,
                "β{} at σ {sigma}: C {vc:.3} < B {vb:.3} − 0.4",
                k + 1
            );
        }
    }
    println!(
        "C − B, worst: β1 {:.3}° at {:+.1}°, β2 {:.3}° at {:+.1}°; within 1° of ±180°: {:.3}°",
        worst[0].0, worst[0].1, worst[1].0, worst[1].1, worst_near_180
    );
    assert!(worst_near_180 >= -1.6, "{worst_near_180}");
}

/// To 1e-5°: model C's nested solves leave ~1e-6° of rounding where the limits sit close
/// together (|σ| ≈ 36°, β2 − β1 = 0.002°, front almost unloaded); models A and B hold 1e-6°.
/// β1 and β2 at σ and −σ agree to `tol_deg` at every node.
fn assert_symmetric(e: &Envelope, tol_deg: f64, what: &str) {
    let nodes: Vec<_> = e.nodes().collect();
    let n = nodes.len();
    for i in 0..n {
        let (s, a) = nodes[i];
        let (s2, b) = nodes[n - 1 - i];
        assert!((s + s2).abs() < 1e-9);
        assert!(
            (a.beta1_deg - b.beta1_deg).abs() < tol_deg,
            "{what}: β1 at ±{s}: {} vs {}",
            a.beta1_deg,
            b.beta1_deg
        );
        assert!(
            (a.beta2_deg - b.beta2_deg).abs() < tol_deg,
            "{what}: β2 at ±{s}: {} vs {}",
            a.beta2_deg,
            b.beta2_deg
        );
    }
}

#[test]
fn the_symmetric_tractor_has_a_symmetric_envelope() {
    for heave in [Heave::Free, Heave::Blocked] {
        let e = envelope(&with_heave(heave), ModelKind::C, None);
        assert_symmetric(&e, 1e-5, &format!("{heave:?}"));
    }
}

/// Each of these generated nodes equals the cold full scan at its σ (β1, β2 to 1e-6°, and
/// the first lifted wheel).
fn assert_equals_cold_scan<'a>(
    cfg: &VehicleConfig,
    req: &EnvelopeRequest,
    nodes: impl Iterator<Item = (f64, &'a NodeLimits)>,
    what: &str,
) {
    for (sigma, warm) in nodes {
        let cold = Envelope::solve_cold(cfg, req, sigma).unwrap();
        assert!(
            (warm.beta1_deg - cold.beta1_deg).abs() < 1e-6,
            "{what}: β1 at {sigma}: warm {warm:?} cold {cold:?}"
        );
        assert!(
            (warm.beta2_deg - cold.beta2_deg).abs() < 1e-6,
            "{what}: β2 at {sigma}: warm {warm:?} cold {cold:?}"
        );
        assert_eq!(warm.first, cold.first, "{what} at {sigma}");
    }
}

#[test]
fn warm_started_generator_equals_the_cold_scan() {
    let cfg = common::paper_config();
    for imp in [None, Some("sprayer")] {
        let req = EnvelopeRequest {
            model: ModelKind::C,
            implement: imp.map(str::to_string),
            ..EnvelopeRequest::default()
        };
        let e = Envelope::generate(&cfg, &req).unwrap();
        assert_equals_cold_scan(&cfg, &req, e.nodes().step_by(10), &format!("{imp:?}"));
    }
}

#[test]
fn the_limiting_wheel_of_the_three_wheel_state_is_the_uphill_front_one() {
    // paper-reading.md: the tractor tips about its downhill edge.
    let cfg = common::paper_config();
    let m = model_c(&cfg, None);
    let e = envelope(&cfg, ModelKind::C, None);
    let min = e.min_beta2();
    let o = Orientation::new(min.sigma_deg.to_radians());
    let limits = e.limits_at(min.sigma_deg);
    let lifted = if min.sigma_deg > 0.0 {
        Wheel::RearLeft
    } else {
        Wheel::RearRight
    };
    let s = m
        .three_wheel_state(
            (limits.beta2_deg - 0.01).to_radians(),
            &o,
            lifted,
            &mut SuspendedWarmStart::default(),
        )
        .unwrap();
    let uphill_front = if min.sigma_deg > 0.0 { 0 } else { 1 };
    let least = (0..4)
        .filter(|&i| i != lifted.index())
        .min_by(|&a, &b| s.loads_n[a].total_cmp(&s.loads_n[b]))
        .unwrap();
    assert_eq!(least, uphill_front, "{:?}", s.loads_n);
}

#[test]
fn envelope_cbor_round_trips_and_the_cache_key_covers_the_suspension() {
    let cfg = common::paper_config();
    let req = EnvelopeRequest {
        model: ModelKind::C,
        ..EnvelopeRequest::default()
    };
    let e = Envelope::generate(&cfg, &req).unwrap();
    let back = Envelope::from_cbor(&e.to_cbor()).unwrap();
    assert_eq!(back, e);
    let mut stiffer = cfg.clone();
    stiffer.suspension.as_mut().unwrap().tank_precharge_pa *= 1.5;
    let h1 = Envelope::expected_input_hash(&cfg, &req).unwrap();
    let h2 = Envelope::expected_input_hash(&stiffer, &req).unwrap();
    assert_ne!(h1, h2);
    // Model B's key ignores the suspension.
    let req_b = EnvelopeRequest::default();
    assert_eq!(
        Envelope::expected_input_hash(&cfg, &req_b).unwrap(),
        Envelope::expected_input_hash(&stiffer, &req_b).unwrap()
    );
    let _ = GRAVITY_MPS2;
}

/// Found by CI's random symmetric tractors (2026-12-13): light, tall, on soft tyres, heave
/// blocked. Its first-lift margin is not monotone in β: for |σ| above ~49° it dips below
/// zero near 19–22° (the uphill front wheel lifts) and comes back before the final lift at
/// 23.6°. A σ march coming from σ = 0 kept following the 23.6° crossing past the fold
/// where the lower one appears: β1 4.8° too high at σ = +50°, on the unsafe side, and not
/// on the mirrored side, which the march enters from ±180°.
fn tractor_whose_margin_dips_before_beta1() -> VehicleConfig {
    rollwatch_io::config::load(Path::new("tests/data/model_c_dipping_margin.toml"))
        .expect("config loads")
}

/// The same family, from the seed's own case: the fold lies near |σ| = 43° and the lower
/// first lift is 10° below the higher one.
fn second_tractor_whose_margin_dips_before_beta1() -> VehicleConfig {
    let mut cfg = tractor_whose_margin_dips_before_beta1();
    cfg.tractor.cg_x_from_rear_axle_m = 0.6446725167541688;
    cfg.tractor.rear_tyre_width_m = 0.3819448930246326;
    let t = cfg.tyres.as_mut().unwrap();
    t.front_vertical_n_per_m = 975553.2826237314;
    t.front_lateral_n_per_m = 201014.5662409209;
    t.rear_lateral_n_per_m = 570173.4194713103;
    let s = cfg.suspension.as_mut().unwrap();
    s.piston_area_m2 = 0.002;
    s.rod_area_m2 = 0.0009167805996275716;
    s.gas_exponent = 1.0;
    cfg
}

/// The generated envelope equals the cold scan where the fold is and is symmetric
/// everywhere (β1 and β2); `higher`/`lower` are β1 just inside and outside the fold.
fn assert_fold_found(cfg: &VehicleConfig, step_deg: f64, higher: (f64, f64), lower: (f64, f64)) {
    let req = EnvelopeRequest {
        model: ModelKind::C,
        step_deg,
        ..EnvelopeRequest::default()
    };
    let e = Envelope::generate(cfg, &req).unwrap();
    let at = |sigma: f64| e.nodes().find(|(s, _)| *s == sigma).unwrap().1.beta1_deg;
    // The fold is really there: one crossing inside it, a lower one outside.
    for side in [-1.0, 1.0] {
        assert!(
            at(side * higher.0) > higher.1,
            "σ {}: {}",
            side * higher.0,
            at(side * higher.0)
        );
        assert!(
            at(side * lower.0) < lower.1,
            "σ {}: {}",
            side * lower.0,
            at(side * lower.0)
        );
    }
    let around = (higher.0 - 4.0)..=(lower.0 + 6.0);
    let near_the_fold = e.nodes().filter(|(s, _)| around.contains(&s.abs()));
    assert_equals_cold_scan(cfg, &req, near_the_fold, &format!("step {step_deg}"));
    assert_symmetric(&e, 1e-6, &format!("step {step_deg}"));
}

#[test]
fn a_lower_first_lift_appearing_along_sigma_is_found_from_either_side() {
    let first = tractor_whose_margin_dips_before_beta1();
    let second = second_tractor_whose_margin_dips_before_beta1();
    // Fine and coarse grids: one guard probe per node, or all eight at each.
    for step in [0.1, 0.5, 2.0] {
        assert_fold_found(&first, step, (48.0, 23.0), (50.0, 19.0));
        assert_fold_found(&second, step, (42.0, 31.0), (44.0, 22.0));
    }
}

/// Found by a 600-case run of the symmetry property (2026-12-13): heavy, tall, a wide
/// front axle on a narrow rear one. Just above β1 the roll balance of the three-wheel
/// state has, beside the branch that starts at β1, a root whose "lifted" tyre would be
/// pressed into the ground by 5 kN; the secant from the four-wheel seed landed on it at
/// some β on one side only (rounding), which read as "no three-wheel state": β2 18.911°
/// at σ = +60° against 18.930° at −60°.
fn tractor_with_a_spurious_three_wheel_root() -> VehicleConfig {
    rollwatch_io::config::load(Path::new("tests/data/model_c_spurious_root.toml"))
        .expect("config loads")
}

#[test]
fn the_three_wheel_state_follows_its_branch_from_beta1_not_a_spurious_root() {
    let cfg = tractor_with_a_spurious_three_wheel_root();
    let m = model_c(&cfg, None);
    for (sigma_deg, lifted) in [(60.0f64, Wheel::RearLeft), (-60.0, Wheel::RearRight)] {
        let o = Orientation::new(sigma_deg.to_radians());
        let limits = Envelope::solve_cold(
            &cfg,
            &EnvelopeRequest {
                model: ModelKind::C,
                ..EnvelopeRequest::default()
            },
            sigma_deg,
        )
        .unwrap();
        assert_eq!(limits.first.lifted_rear(), Some(lifted));
        let mut warm = SuspendedWarmStart::default();
        m.four_wheel_state(limits.beta1_deg.to_radians(), &o, &mut warm)
            .expect("state at β1");
        // Where the direct solve found the spurious root at σ = +60°.
        for beta_deg in [18.8950f64, 18.9125, 18.9275] {
            let s = m
                .three_wheel_state(beta_deg.to_radians(), &o, lifted, &mut warm)
                .expect("three-wheel state");
            assert!(
                s.lifted_tyre_load_n < 0.0,
                "σ {sigma_deg}, β {beta_deg}: lifted tyre load {} N",
                s.lifted_tyre_load_n
            );
            for r in equilibrium_residuals(&m, beta_deg.to_radians(), &o, &s) {
                assert!(r.abs() <= 1e-6, "σ {sigma_deg}, β {beta_deg}: residual {r}");
            }
        }
    }
    assert_symmetric(&envelope(&cfg, ModelKind::C, None), 1e-6, "spurious root");
}
