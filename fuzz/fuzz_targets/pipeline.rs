//! The whole per-frame core — input stage, estimator, monitor — on arbitrary frame
//! sequences with the configured sensors' ids (so decoding reaches the estimator),
//! arbitrary payloads, and timestamps that jump back and forth: no panic, and every
//! status stays in physical range or says it does not know (NaN with FAULT).
#![no_main]
use libfuzzer_sys::fuzz_target;
use rollwatch_core::can::frame::{Frame, FrameKind};
use std::sync::OnceLock;

static CORE: OnceLock<(
    rollwatch_core::vehicle::VehicleConfig,
    Vec<rollwatch_core::envelope::ImplementEnvelope>,
)> = OnceLock::new();
const IDS: [u32; 8] = [
    0x0CF029E2, 0x0CF02AE2, 0x0CF02DE2, 0x09F1121C, 0x0CFE49F0, 0x18FEF100,
    // RHS and a tank level sensor: the mounted sprayer's live state.
    0x0CFE45F0, 0x18FF0180,
];

/// The default configuration with the mounted sprayer (hitch and tank) active.
fn config_text() -> String {
    let sprayer = include_str!("../../config/implements/mounted-sprayer.toml")
        .replace("[payload]", "[implement.payload]");
    format!(
        "{}\n{}\n[[implement]]\n{sprayer}",
        include_str!("../../config/rollwatch.toml"),
        "[[sensor]]\nname = \"tank\"\nrole = \"fill_level\"\nsource_address = 0x80\nmessage = \"tank\"\n\n\
         [[can_layout]]\nname = \"tank\"\npgn = 65281\n\n[[can_layout.signal]]\nquantity = \"fill_pct\"\n\
         byte_offset = 0\nbit_length = 8\nscale = 0.4\n"
    )
}

fn in_range(s: &rollwatch_core::status::StabilityStatus) {
    if let Err(e) = s.check_physical() {
        panic!("unphysical status: {e}: {s:?}");
    }
}

fuzz_target!(|data: &[u8]| {
    let (cfg, envs) = CORE.get_or_init(|| {
        let cfg =
            rollwatch_io::config::parse(&config_text(), std::path::Path::new("fuzz.toml")).unwrap();
        let envs = rollwatch_core::envelope::implement_envelopes(&cfg, cfg.model).unwrap();
        (cfg, envs)
    });
    let mut p = rollwatch_core::pipeline::Pipeline::new(cfg, cfg.model, envs.clone(), 2);
    let mut t_ns: i64 = 1_700_000_000_000_000_000;
    for chunk in data.chunks_exact(11) {
        // Time moves by a signed step (ms), sometimes backwards.
        t_ns = t_ns.wrapping_add(i64::from(i16::from_le_bytes([chunk[0], chunk[1]])) * 1_000_000);
        let mut d = [0u8; 8];
        d.copy_from_slice(&chunk[3..11]);
        if chunk[2] == 0xFF {
            in_range(
                &p.handle_tick(rollwatch_core::time::Timestamp::from_ns(t_ns))
                    .status,
            );
            continue;
        }
        let f = Frame {
            id: IDS[chunk[2] as usize % IDS.len()],
            extended: true,
            kind: FrameKind::Data,
            len: if chunk[2] & 0x80 != 0 {
                chunk[2] % 9
            } else {
                8
            },
            data: d,
            t_ns,
        };
        if let Some(out) = p.handle_frame(&f) {
            in_range(&out.status);
        }
    }
});
