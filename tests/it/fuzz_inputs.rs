//! Arbitrary-input fuzzing with proptest: every decoder, the candump parser, the input
//! stage, the configuration loader and the envelope CBOR decoder take any bytes without
//! panicking, and what they accept is consistent. CI runs a short pass (seconds); set
//! ROLLWATCH_FUZZ_CASES for a long run (figures in the issue notes).

use crate::common;

use proptest::prelude::*;
use rollwatch_core::can::frame::{Frame, FrameKind};
use rollwatch_core::can::input::SensorInput;
use rollwatch_core::can::message::{FieldValue, MessageKind};
use rollwatch_core::can::signal::Signal;
use rollwatch_io::can::candump::{Record, format_frame, parse_line};

fn cases() -> u32 {
    std::env::var("ROLLWATCH_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000)
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: cases(),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Text that looks like candump lines often enough to reach deep into the parser.
fn candumpish() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<String>(),
        "\\([0-9]{1,12}\\.[0-9]{0,10}\\) [a-z0-9]{0,17} [0-9A-Fa-f]{0,9}#[0-9A-FRr_#.]{0,20}",
        "\\([0-9]{10}\\.[0-9]{6}\\) can0 [0-9A-F]{8}#[0-9A-F]{0,18}",
    ]
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn decoders_take_any_payload(kind_i in 0usize..MessageKind::ALL.len(), payload in proptest::collection::vec(any::<u8>(), 0..=64)) {
        let kind = MessageKind::ALL[kind_i];
        let m = kind.decode(&payload);
        for f in m.fields() {
            if let FieldValue::Number(Signal::Value(v)) = f.value {
                prop_assert!(v.is_finite(), "{} {}: {}", kind.name(), f.name, v);
            }
        }
    }

    #[test]
    fn candump_parser_takes_any_line(line in candumpish()) {
        if let Ok(Record::Frame(f)) = parse_line(&line) {
            // Whatever parses, prints and re-parses to the same frame.
            let mut text = String::new();
            format_frame(&mut text, &f).unwrap();
            let again = parse_line(&text).unwrap();
            // Sub-microsecond digits are not printed by candump -l.
            let mut want = f.clone();
            want.frame.t_ns -= want.frame.t_ns.rem_euclid(1000);
            prop_assert_eq!(again, Record::Frame(want));
        }
    }

    #[test]
    fn input_stage_takes_any_frame(id in any::<u32>(), extended in any::<bool>(), kind in 0u8..3, len in 0u8..=8, data in any::<[u8; 8]>(), t_ns in any::<i64>()) {
        let cfg = common::paper_config();
        let mut input = SensorInput::new(&cfg.sensors);
        let f = Frame {
            id: if extended { id & 0x1FFF_FFFF } else { id & 0x7FF },
            extended,
            kind: [FrameKind::Data, FrameKind::Remote, FrameKind::Error][kind as usize],
            len,
            data,
            t_ns,
        };
        for m in input.handle_frame(&f) {
            prop_assert_eq!(m.t_ns, t_ns);
        }
        let c = input.counters;
        prop_assert_eq!(c.frames, 1);
        prop_assert_eq!(c.bucket_total(), 1);
    }

    #[test]
    fn configuration_loader_takes_any_text(text in any::<String>()) {
        let _ = rollwatch_io::config::parse(&text, std::path::Path::new("fuzz.toml"));
    }

    #[test]
    fn envelope_cbor_decoder_takes_any_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = rollwatch_core::envelope::Envelope::from_cbor(&bytes);
    }
}

/// Mutations of the real default configuration reach the validators, not just the TOML
/// syntax errors.
#[test]
fn configuration_loader_survives_mutated_default() {
    let base = include_str!("../../config/rollwatch.toml");
    let mut runner = proptest::test_runner::TestRunner::new(config());
    runner
        .run(&(0..base.len(), any::<u8>()), |(pos, byte)| {
            let mut b = base.as_bytes().to_vec();
            b[pos] = byte;
            if let Ok(text) = String::from_utf8(b) {
                let _ = rollwatch_io::config::parse(&text, std::path::Path::new("fuzz.toml"));
            }
            Ok(())
        })
        .unwrap();
}
