//! The envelope's CBOR blob round-trips bit-exactly; a tampered, truncated or
//! wrong-version blob is refused.

use crate::common;

use rollwatch_core::envelope::{CBOR_VERSION, CborError, Envelope, EnvelopeRequest};
use rollwatch_core::model::rigid::PivotCase;
use rollwatch_core::vehicle::ModelKind;

fn envelope(implement: Option<&str>) -> Envelope {
    let cfg = common::paper_config();
    let req = EnvelopeRequest {
        model: ModelKind::B,
        pivot: PivotCase::Stop,
        implement: implement.map(str::to_string),
        state: None,
        step_deg: 0.5,
    };
    Envelope::generate(&cfg, &req).unwrap()
}

#[test]
fn cbor_round_trips_bit_exactly() {
    let e = envelope(Some("sprayer"));
    let bytes = e.to_cbor();
    let back = Envelope::from_cbor(&bytes).unwrap();
    assert_eq!(back, e);
    for ((s1, a), (s2, b)) in e.nodes().zip(back.nodes()) {
        assert_eq!(s1.to_bits(), s2.to_bits());
        assert_eq!(a.beta1_deg.to_bits(), b.beta1_deg.to_bits());
        assert_eq!(a.beta2_deg.to_bits(), b.beta2_deg.to_bits());
    }
    assert_eq!(back.to_cbor(), bytes);
    // Lookups agree to the bit, including between nodes and at the jumps.
    for s in [-180.0, -0.01, 0.0, 0.01, 33.3, 179.99] {
        assert_eq!(e.limits_at(s), back.limits_at(s));
    }
}

#[test]
fn input_hash_depends_on_the_inputs() {
    let a = envelope(None);
    let b = envelope(Some("sprayer"));
    assert_ne!(a.meta.input_hash, b.meta.input_hash);
    assert_eq!(a.meta.input_hash, envelope(None).meta.input_hash);
    assert_eq!(a.input_hash_hex().len(), 64);
}

#[test]
fn any_flipped_byte_is_rejected() {
    let bytes = envelope(None).to_cbor();
    // Flip one bit at many places through the blob: every change must be refused
    // (checksum, structure or version), never decoded into a different envelope.
    for pos in (0..bytes.len()).step_by(97) {
        let mut t = bytes.clone();
        t[pos] ^= 0x01;
        match Envelope::from_cbor(&t) {
            Err(_) => {}
            Ok(e) => panic!(
                "byte {pos} flipped and still accepted: min β1 {:?}",
                e.min_beta1()
            ),
        }
    }
}

#[test]
fn truncated_blob_is_rejected() {
    let bytes = envelope(None).to_cbor();
    assert!(matches!(
        Envelope::from_cbor(&bytes[..bytes.len() / 2]),
        Err(CborError::Malformed(_))
    ));
    assert!(Envelope::from_cbor(&[]).is_err());
}

/// Re-wraps a body with a chosen format and version, with a valid checksum.
fn rewrap(bytes: &[u8], format: &str, version: u32) -> Vec<u8> {
    use ciborium::Value;
    let v: Value = ciborium::from_reader(bytes).unwrap();
    let Value::Map(entries) = v else {
        panic!("map expected")
    };
    let entries = entries
        .into_iter()
        .map(|(k, val)| match k.as_text() {
            Some("format") => (k, Value::Text(format.into())),
            Some("version") => (k, Value::Integer(version.into())),
            _ => (k, val),
        })
        .collect();
    let mut out = Vec::new();
    ciborium::into_writer(&Value::Map(entries), &mut out).unwrap();
    out
}

#[test]
fn wrong_version_is_rejected_by_name() {
    let bytes = envelope(None).to_cbor();
    let err = Envelope::from_cbor(&rewrap(&bytes, "rollwatch.envelope", 99)).unwrap_err();
    assert_eq!(
        err,
        CborError::WrongVersion {
            found: 99,
            expected: CBOR_VERSION
        }
    );
    assert!(err.to_string().contains("version 99"));
}

/// Version 1 blobs came from the generator before the first-lift guard, which could keep
/// a too-high β1 past a fold: a cache of one is rebuilt, not believed.
#[test]
fn blobs_of_the_generator_before_the_first_lift_guard_are_refused() {
    assert_eq!(CBOR_VERSION, 2);
    let bytes = envelope(None).to_cbor();
    let err = Envelope::from_cbor(&rewrap(&bytes, "rollwatch.envelope", 1)).unwrap_err();
    assert_eq!(
        err,
        CborError::WrongVersion {
            found: 1,
            expected: 2
        }
    );
}

#[test]
fn foreign_blob_is_rejected() {
    let bytes = envelope(None).to_cbor();
    let err = Envelope::from_cbor(&rewrap(&bytes, "something.else", 1)).unwrap_err();
    assert!(matches!(err, CborError::NotAnEnvelope(_)));
}

/// Regression of a cargo-fuzz finding: a CBOR semantic tag (0xC6) inserted before the
/// wrapper's input hash decoded as if it were not there, so a blob that differs from
/// anything rollwatch wrote was accepted. Non-canonical encodings are refused now.
#[test]
fn a_tag_inserted_into_the_wrapper_is_rejected() {
    let blob = envelope(None).to_cbor();
    let key = b"input_hash";
    let at = blob.windows(key.len()).position(|w| w == key).unwrap() + key.len();
    let mut tagged = blob.clone();
    tagged.insert(at, 0xC6);
    let e = Envelope::from_cbor(&tagged).unwrap_err();
    assert!(e.to_string().contains("canonical"), "{e}");
    assert!(Envelope::from_cbor(&blob).is_ok());
}

/// The crash input itself, kept in fuzz/regressions/.
#[test]
fn the_fuzz_crash_input_is_rejected() {
    let bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fuzz/regressions/envelope_cbor-tag-before-input-hash.cbor"
    ))
    .unwrap();
    assert!(Envelope::from_cbor(&bytes).is_err());
}
