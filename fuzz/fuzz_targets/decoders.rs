//! Every CAN message decoder on arbitrary payloads (0–8 bytes), chosen by the first
//! byte, and the id-based dispatcher on an arbitrary 29-bit id: no panic, and every
//! decoded number is finite.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rollwatch_core::can::j1939::J1939Id;
use rollwatch_core::can::message::{self, FieldValue, MessageKind};
use rollwatch_core::can::signal::Signal;

fn check(m: &message::Message) {
    for f in m.fields() {
        if let FieldValue::Number(Signal::Value(v)) = f.value {
            assert!(v.is_finite(), "{} {}: {v}", m.kind().name(), f.name);
        }
    }
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 5 {
        return;
    }
    let kind = MessageKind::ALL[data[0] as usize % MessageKind::ALL.len()];
    let payload = &data[5..data.len().min(13)];
    check(&kind.decode(payload));
    let id = u32::from_le_bytes([data[1], data[2], data[3], data[4]]) & 0x1FFF_FFFF;
    if let Some(m) = message::decode(&J1939Id::from_raw(id), payload) {
        check(&m);
    }
});
