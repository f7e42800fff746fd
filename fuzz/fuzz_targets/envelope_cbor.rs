//! The CBOR envelope decoder on arbitrary bytes: refused or accepted, never a panic; an
//! accepted envelope re-encodes to the same bytes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(env) = rollwatch_core::envelope::Envelope::from_cbor(data) {
        assert_eq!(env.to_cbor(), data);
        let _ = env.limits_at(12.3);
    }
});
