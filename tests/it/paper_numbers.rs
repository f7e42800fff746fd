//! The paper's headline numbers (Previati, Gobbi & Mastinu 2014), each a test, on the
//! default 0.1° grid with the paper's tractor (config/rollwatch.toml = Tables 1–3).
//! Tolerances are those of the acceptance list; paper-reading.md explains the reading.

use crate::common;

use rollwatch_core::envelope::Envelope;
use rollwatch_core::model::rigid::PivotCase;
use rollwatch_core::vehicle::ModelKind;

fn envelope(model: ModelKind, pivot: PivotCase, implement: Option<&str>) -> Envelope {
    common::envelope(&common::paper_config(), model, pivot, implement)
}

fn assert_near(what: &str, got: f64, want: f64, tol: f64) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got:.3}, paper {want} ± {tol}"
    );
}

#[test]
fn model_a_min_beta1_is_30_8_deg_at_105_deg() {
    let e = envelope(ModelKind::A, PivotCase::Stop, None);
    assert_near("A min β1", e.min_beta1().beta_deg, 30.8, 0.2);
    assert_near("A min β1 |σ|", e.min_beta1().sigma_deg.abs(), 105.0, 1.5);
}

#[test]
fn model_a_min_beta2_without_pivot_is_41_4_deg_at_88_deg() {
    let e = envelope(ModelKind::A, PivotCase::Zero, None);
    assert_near("A min β2 (no pivot)", e.min_beta2().beta_deg, 41.4, 0.2);
    assert_near(
        "A min β2 (no pivot) |σ|",
        e.min_beta2().sigma_deg.abs(),
        88.0,
        1.5,
    );
}

#[test]
fn model_a_min_beta2_at_bump_stop_is_36_3_deg_at_86_deg() {
    let e = envelope(ModelKind::A, PivotCase::Stop, None);
    assert_near("A min β2 (stop)", e.min_beta2().beta_deg, 36.3, 0.2);
    assert_near(
        "A min β2 (stop) |σ|",
        e.min_beta2().sigma_deg.abs(),
        86.0,
        1.5,
    );
}

#[test]
fn model_a_beta1_at_90_deg_is_31_5_deg() {
    let e = envelope(ModelKind::A, PivotCase::Stop, None);
    assert_near("A β1(90°)", e.limits_at(90.0).beta1_deg, 31.5, 0.2);
    assert_near("A β1(−90°)", e.limits_at(-90.0).beta1_deg, 31.5, 0.2);
}

#[test]
fn model_a_zone_one_front_pair_lifts_at_atan_b_over_h() {
    // Zone I: both front wheels lift together for |σ| < ~30°, at β1 = atan(b/h_G) at σ = 0.
    let e = envelope(ModelKind::A, PivotCase::Stop, None);
    let at0 = e.nodes().find(|(s, _)| *s == 0.0).unwrap().1;
    assert_eq!(at0.first, rollwatch_core::model::FirstLift::FrontPair);
    assert_near(
        "A β1(0°)",
        at0.beta1_deg,
        (1.0f64 / 0.8).atan().to_degrees(),
        1e-6,
    );
    assert_eq!(at0.beta2_deg, at0.beta1_deg);
    assert!(at0.beta1_deg > 50.0);
}

#[test]
fn model_a_pivoted_beta2_dips_below_beta1_between_30_and_60_deg() {
    // The paper's "strange situation": the dangerous zone where the second wheel lifts
    // at a lower slope than the first.
    let e = envelope(ModelKind::A, PivotCase::Stop, None);
    let l = e.limits_at(45.0);
    assert!(l.beta2_deg < l.beta1_deg, "{l:?}");
}

#[test]
fn stability_triangle_min_is_28_5_deg_at_100_deg() {
    let e = envelope(ModelKind::Triangle, PivotCase::Stop, None);
    assert_near("triangle min", e.min_beta1().beta_deg, 28.5, 0.2);
    assert_near(
        "triangle min |σ|",
        e.min_beta1().sigma_deg.abs(),
        100.0,
        1.5,
    );
}

#[test]
fn model_b_min_beta1_is_26_8_deg() {
    let e = envelope(ModelKind::B, PivotCase::Stop, None);
    assert_near("B min β1", e.min_beta1().beta_deg, 26.8, 0.3);
}

#[test]
fn model_b_min_beta2_is_32_3_deg() {
    let e = envelope(ModelKind::B, PivotCase::Stop, None);
    assert_near("B min β2", e.min_beta2().beta_deg, 32.3, 0.2);
}

#[test]
fn model_b_with_table_3_implement_min_beta1_is_15_deg() {
    let e = envelope(ModelKind::B, PivotCase::Stop, Some("sprayer"));
    assert_near("B+implement min β1", e.min_beta1().beta_deg, 15.0, 0.3);
}

#[test]
fn model_b_with_table_3_implement_min_beta2_is_29_2_deg() {
    let e = envelope(ModelKind::B, PivotCase::Stop, Some("sprayer"));
    assert_near("B+implement min β2", e.min_beta2().beta_deg, 29.2, 0.3);
}

#[test]
fn model_b_is_below_model_a_wherever_a_rear_wheel_lifts_first() {
    // Paper Figure 14 (left): tyre deformation lowers the first-lift limit. Where the
    // front pair lifts (zone I) the two agree within 0.1°: there B's body roll lowers
    // the CG slightly (eq. 17) and B may sit a few hundredths above A.
    let a = envelope(ModelKind::A, PivotCase::Stop, None);
    let b = envelope(ModelKind::B, PivotCase::Stop, None);
    for (s, nb) in b.nodes() {
        let na = a.limits_at(s);
        if nb.first.lifted_rear().is_some() {
            assert!(
                nb.beta1_deg <= na.beta1_deg + 1e-6,
                "σ {s}: B {} > A {}",
                nb.beta1_deg,
                na.beta1_deg
            );
        } else {
            assert!(
                (nb.beta1_deg - na.beta1_deg).abs() < 0.1,
                "σ {s}: B {} vs A {}",
                nb.beta1_deg,
                na.beta1_deg
            );
        }
    }
}

#[test]
fn front_straight_downhill_lifts_the_rear_pair_together() {
    // σ = 180°: the tractor pitches forward over its front axle; both rear wheels unload
    // at once, at tan β = a / h_G for the rigid model.
    let e = envelope(ModelKind::A, PivotCase::Stop, None);
    let at180 = e.nodes().last().unwrap().1;
    assert_eq!(at180.first, rollwatch_core::model::FirstLift::RearPair);
    assert_eq!(at180.beta2_deg, at180.beta1_deg);
    assert_near(
        "A β1(180°)",
        at180.beta1_deg,
        (1.2f64 / 0.8).atan().to_degrees(),
        1e-6,
    );
}
